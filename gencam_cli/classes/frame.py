"""The rays of a ray set in the normalised frame, where every fit of the package works.

Origin at the centroid c of the ray origins, lengths divided by the ray set's extent s (the
RMS distance of the rays from c), directions of unit length: ``X_n = (X_v - c) / s``. There,
Plücker lines are (a, b) with |a| = 1 and |b| ~ 1, so the moment matrix and its singular values
do not depend on where the origin is or on the units. Primitives are mapped back to the input
frame (p = s p_n + c) before the canonical constructors (:mod:`.canonical`) are called;
residuals are mapped back to file units (x s).

Speed: all rays are visited in a few vectorised passes over chunks of CHUNK rays (the
moments; the residuals of the candidates that can decide; one Gauss-Newton step for the chosen
class's lines), which keeps the temporaries in cache; the iterative fits use a seeded
subsample of FIT_SAMPLE rays (:mod:`.candidates`), and first a coarse one.
"""

from __future__ import annotations

import dataclasses
import weakref
from dataclasses import dataclass

import numpy as np

from .. import plucker
from ..errors import InputError
from .canonical import _unit

#: Rays per chunk of the vectorised passes over all rays.
CHUNK = 1 << 15
#: The rays in the normalised frame (48 bytes a ray) are kept between passes up to this
#: size, and recomputed for each pass beyond.
_CACHE_BYTES = 1 << 30
#: Smallest N that :func:`classify` accepts: one ray cannot tell any class from another.
MIN_RAYS = 2


@dataclass(frozen=True, eq=False)
class _Rays:
    """Some rays in the normalised frame: ``a`` (K, 3) unit directions, ``b`` (K, 3); and
    ``lines`` (K, 6), when a and b are its two halves (:func:`_normalised`), else None."""

    a: np.ndarray
    b: np.ndarray
    lines: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.a)

    @property
    def feet(self) -> np.ndarray:
        """Each ray's point closest to the normalised origin (the centroid): ``b x a``."""
        if "_feet" not in self.__dict__:
            object.__setattr__(self, "_feet", plucker.cross(self.b, self.a))
        return self.__dict__["_feet"]

    def moments(self) -> np.ndarray:
        L = np.concatenate([self.a, self.b], axis=1)
        return L.T @ L

    def subset(self, index) -> "_Rays":
        return _Rays(self.a[index], self.b[index])


@dataclass(frozen=True, eq=False)
class _Frame:
    """All N rays: their validated Plücker lines (input frame), the normalised frame
    ``X_n = (X_v - c) / s`` and the moments accumulated over every ray in it."""

    lines: np.ndarray
    c: np.ndarray
    s: float
    M: np.ndarray          # sum of L L^T, (6, 6)
    a_sum: np.ndarray      # sum of a, (3,)
    feet_sum: np.ndarray   # sum of the feet q = b x a, (3,)
    feet_scatter: np.ndarray  # sum of q q^T, (3, 3)
    cache: list | None = None  # the chunks in the normalised frame, when kept

    @property
    def n(self) -> int:
        return len(self.lines)

    def rays(self, index=slice(None)) -> _Rays:
        return _to_frame(self.lines[index], self.c, self.s)

    def chunks(self):
        if self.cache is not None:
            yield from self.cache
            return
        for start in range(0, self.n, CHUNK):
            yield self.rays(slice(start, start + CHUNK))

    # Normalised frame -> input frame.
    def point(self, p_n):
        return self.s * np.asarray(p_n, dtype=float) + self.c

    def line(self, p_n, u):
        return {"point": self.point(p_n), "direction": _unit(u)}

    def plane(self, n, delta):
        return {"point": self.point(delta * np.asarray(n)), "normal": _unit(n)}

def _to_frame(lines, c, s) -> _Rays:
    """Lines (K, 6) of the input frame in the normalised frame (unit a): the rays' a and b
    are the two halves of one new (K, 6) array (:func:`_normalised`)."""
    return _normalised(lines, c, s)[0]


def _normalised(lines, c, s):
    """Lines (K, 6) of the input frame moved to the origin c and lengths over s, with unit
    a: returns (:class:`_Rays` whose a and b are views of L, L (K, 6)). One array written in
    place: ``a = a_in / |a_in|``; moving the origin to c, ``b = b_in / |a_in| + c x a``
    (``a x (o - c)``), then over s."""
    inv = 1.0 / np.sqrt(np.einsum("ij,ij->i", lines[:, :3], lines[:, :3]))
    L = np.multiply(lines, inv[:, None])
    a, b = L[:, :3], L[:, 3:]
    b += plucker.cross(c, a)
    if s != 1.0:
        b *= 1.0 / s
    return _Rays(a, b, L), L


#: The frame of each ray set (a RaySet is immutable), for as long as the ray set lives:
#: estimate's noise ladder takes a view's extent and classifies it at three tolerances. The
#: chunks are kept with it only up to _MEMO_CACHE_BYTES (the ladder's 20,000-ray views), so
#: that a million-ray view does not hold 48 MB beyond its classification.
_FRAMES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_MEMO_CACHE_BYTES = 1 << 24


def _frame(rays) -> _Frame:
    """The rays' :class:`_Frame` (:func:`_new_frame`), made once per ray set."""
    try:
        fr = _FRAMES.get(rays)
    except TypeError:   # not weakly referenceable: no memo
        return _new_frame(rays)
    if fr is None:
        fr = _new_frame(rays)
        keep = fr.cache is None or fr.n * 48 <= _MEMO_CACHE_BYTES
        _FRAMES[rays] = fr if keep else dataclasses.replace(fr, cache=None)
    return fr


def _new_frame(rays) -> _Frame:
    """Validate the rays and accumulate their moments in the normalised frame (one pass)."""
    L = np.asarray(rays.plucker, dtype=float)
    if L.ndim != 2 or L.shape[1] != 6:
        raise InputError(f"expected rays as an (N, 6) Plücker array, got shape {L.shape}")
    n = len(L)
    if n < MIN_RAYS:
        raise InputError(f"{n} ray{'s' if n != 1 else ''}: at least {MIN_RAYS} are needed to "
                         f"tell any camera class from another")
    origins = np.asarray(rays.origins, dtype=float)
    # The column sums as einsum adds them (row after row, as mean does), 4x faster than
    # mean's reduction over the rows of an (N, 3) array: 5 against 20 ms at N = 1e6.
    c = np.einsum("ij->j", origins) / n
    if not np.isfinite(c).all():
        bad = ~np.isfinite(origins).all(axis=1)
        raise InputError(f"ray {int(np.argmax(bad))}: non-finite origin (NaN or inf); "
                         f"{int(bad.sum())} such rays")
    keep = n * 48 <= _CACHE_BYTES
    with np.errstate(divide="ignore", invalid="ignore"):
        M0, sums, f_sc, spread2, cache = _moments(L, origins, c, keep)
    if not (np.isfinite(M0).all() and np.isfinite(f_sc).all()):
        _raise_bad(L)
    s = max(float(np.sqrt(np.trace(M0[3:, 3:]) / n)), float(np.sqrt(spread2 / n)))
    if not s > 1e-10 * np.linalg.norm(c):
        # Every ray passes through one point and every origin is that point (s is rounding):
        # no spatial extent; measure lengths against the point's distance from the origin.
        s = float(np.linalg.norm(c)) or 1.0
    for ch in cache:
        np.multiply(ch.b, 1.0 / s, out=ch.b)
        ch.__dict__.pop("_feet", None)   # recomputed, in the scaled frame, when needed
    D = np.concatenate([np.ones(3), np.full(3, 1.0 / s)])
    # The feet q = b x a are linear in the products a_j b_k: their sum is read off M0.
    M_ab = M0[:3, 3:]
    f_sum = np.array([M_ab[2, 1] - M_ab[1, 2], M_ab[0, 2] - M_ab[2, 0],
                      M_ab[1, 0] - M_ab[0, 1]])
    return _Frame(L, c, s, M0 * np.outer(D, D), sums[:3], f_sum / s, f_sc / s**2,
                  cache if keep else None)


def _moments(L, origins, c, keep: bool):
    """One pass over the rays in chunks of :data:`CHUNK`, origin at c, unscaled: the moment
    matrix ``sum L L^T`` (6, 6), the sums of a and b (6,), the scatter of the feet
    ``sum q q^T`` (3, 3) (q = b x a), the origins' ``sum |o - c|^2`` and the chunks (a list
    of :class:`_Rays`, empty unless ``keep``). A NaN, an infinity or a zero direction makes
    the sums non-finite (checked by the caller)."""
    M0, sums, f_sc, spread2, cache = np.zeros((6, 6)), np.zeros(6), np.zeros((3, 3)), 0.0, []
    ones = np.ones(min(CHUNK, len(L)))
    feet = np.empty((len(ones), 3))
    for start in range(0, len(L), CHUNK):
        ch, Lc = _normalised(L[start:start + CHUNK], c, 1.0)
        k = ch.n
        if keep:
            cache.append(ch)
        M0 += Lc.T @ Lc
        sums += ones[:k] @ Lc
        q = plucker.cross(ch.b, ch.a, out=feet[:k])
        f_sc += q.T @ q
        d = origins[start:start + CHUNK] - c
        spread2 += float(np.einsum("ij,ij->", d, d))
    return M0, sums, f_sc, spread2, cache


def _raise_bad(L):
    """The InputError naming the first bad ray of L (N, 6): a non-finite coordinate or a zero
    direction, else an overflow of the moments."""
    bad = ~np.isfinite(L).all(axis=1)
    if bad.any():
        raise InputError(f"ray {int(np.argmax(bad))}: non-finite coordinate (NaN or "
                         f"inf); {int(bad.sum())} such rays")
    zero = ~(plucker.norm(L[:, :3]) > 0)
    if zero.any():
        raise InputError(f"ray {int(np.argmax(zero))}: zero direction; {int(zero.sum())} "
                         f"such rays")
    raise InputError("the rays' moments overflow: coordinates too large")


def _eigh(S):
    """Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix."""
    return np.linalg.eigh((S + S.T) / 2)
