"""Lines in the paper's Plücker convention (section 2), vectorised over N lines.

A line through points A and B has ``L = (a, b)`` with ``a = B - A`` and ``b = B x A``
(eq. 1); for a ray with origin o and direction d, ``a = d`` and ``b = d x o``. This ``b`` is
the NEGATIVE of the usual moment ``o x d``. Arrays have shape (N, 6) (or (6,) for one line);
columns 0:3 are ``a``, columns 3:6 are ``b``.
"""

from __future__ import annotations

import numpy as np

#: The 6x6 matrix of eq. 2: two lines meet iff ``L2 @ OMEGA @ L1 == 0``.
OMEGA = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])

# Below this sine of the angle between two lines they are treated as parallel by `distance`:
# the skew-line formula divides by the sine, whose rounding error is ~1e-16, so at 1e-10 the
# distance keeps ~6 correct digits, and the parallel formula's error (sine x separation along
# the lines) is far smaller still.
_PARALLEL_SINE = 1e-10

# Rows of one block of `cross` on long (N, 3) arrays (its six products and three differences
# then run on strided columns that stay in cache).
_CROSS_BLOCK = 16384


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[v]x`` with ``[v]x @ u == v x u``; v shape (3,) or (N, 3)."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def cross(u: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``u x v`` over the last axis, shapes (..., 3) broadcast: the same numbers as
    ``np.cross`` (same products and differences), ~4x faster on (N, 3) arrays because it
    writes into one output instead of copying its inputs (``out``, if given, e.g. a column
    block of a larger array)."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    if out is None:
        out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    if out.ndim == 2 and len(out) > _CROSS_BLOCK:
        # Row blocks that stay in cache: 0.047 against 0.086 s for 1e6 rows (bit-identical).
        n = len(out)
        for start in range(0, n, _CROSS_BLOCK):
            rows = slice(start, start + _CROSS_BLOCK)
            cross(u[rows] if u.ndim == 2 and len(u) == n else u,
                  v[rows] if v.ndim == 2 and len(v) == n else v, out[rows])
        return out
    np.multiply(u[..., 1], v[..., 2], out=out[..., 0])
    out[..., 0] -= u[..., 2] * v[..., 1]
    np.multiply(u[..., 2], v[..., 0], out=out[..., 1])
    out[..., 1] -= u[..., 0] * v[..., 2]
    np.multiply(u[..., 0], v[..., 1], out=out[..., 2])
    out[..., 2] -= u[..., 1] * v[..., 0]
    return out


def tangent_basis(u: np.ndarray) -> np.ndarray:
    """Two orthonormal vectors orthogonal to each unit 3-vector u, as the columns of a
    (..., 3, 2) array from u (..., 3): the tangent plane of the unit sphere at u (t on the
    sphere |t| = const in refinement; the central eigensolver's unit t)."""
    helper = np.where((np.abs(u[..., :1]) < 0.9), [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return np.stack([e1, np.cross(u, e1)], axis=-1)


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis, (..., k) -> (...): ``np.linalg.norm(v, axis=-1)``
    computed as ``sqrt(v . v)``, about 3x faster on (N, 3) arrays."""
    v = np.asarray(v, dtype=float)
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def from_origins(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Plücker coordinates ``(d, d x o)`` of rays; origins, directions shape (N, 3) -> (N, 6)."""
    origins = np.asarray(origins, dtype=float)
    directions = np.asarray(directions, dtype=float)
    lines = np.empty(np.broadcast_shapes(origins.shape, directions.shape)[:-1] + (6,))
    lines[..., :3] = directions
    cross(directions, origins, out=lines[..., 3:])
    return lines


def to_origins(lines: np.ndarray):
    """Origins and directions of lines, shape (N, 6) -> two (N, 3) arrays.

    The direction is ``a``; the origin is the point of the line closest to the world origin,
    ``o = (b x a) / |a|^2`` (from ``b = a x o`` with ``o . a = 0``).
    """
    lines = np.asarray(lines, dtype=float)
    a, b = lines[..., :3], lines[..., 3:]
    origins = cross(b, a) / np.einsum("...i,...i->...", a, a)[..., None]
    return origins, a.copy()


def transform(lines: np.ndarray, R_b_a: np.ndarray, t_b_a: np.ndarray) -> np.ndarray:
    """Lines of frame a expressed in frame b, where points map as ``X_b = R_b_a X_a + t_b_a``.

    Section 2: ``a_b = R a_a``, ``b_b = R b_a - [t]x R a_a``. One pose (R (3, 3), t (3,)):
    lines (..., 6) -> (..., 6); a stack of poses (R (H, 3, 3), t (H, 3)): lines (N, 6) ->
    (H, N, 6).
    """
    lines = np.asarray(lines, dtype=float)
    R_b_a, t_b_a = np.asarray(R_b_a, dtype=float), np.asarray(t_b_a, dtype=float)
    if R_b_a.ndim > 2:       # each pose's t against each of its lines
        t_b_a = t_b_a[..., None, :]
    R_t = np.swapaxes(R_b_a, -1, -2)
    Ra = lines[..., :3] @ R_t
    Rb = lines[..., 3:] @ R_t
    return np.concatenate([Ra, Rb - cross(t_b_a, Ra)], axis=-1)


def line_motion(R_b_a: np.ndarray, t_b_a: np.ndarray) -> np.ndarray:
    """The 6x6 matrix that maps Plücker vectors of frame a to frame b (section 2)."""
    M = np.zeros((6, 6))
    M[:3, :3] = R_b_a
    M[3:, 3:] = R_b_a
    M[3:, :3] = -skew(t_b_a) @ R_b_a
    return M


def reciprocal(L1: np.ndarray, L2: np.ndarray) -> np.ndarray:
    """The reciprocal product ``a2 . b1 + b2 . a1`` of eq. 2 (zero iff the lines meet)."""
    L1 = np.asarray(L1, dtype=float)
    L2 = np.asarray(L2, dtype=float)
    return (np.einsum("...i,...i->...", L2[..., :3], L1[..., 3:])
            + np.einsum("...i,...i->...", L2[..., 3:], L1[..., :3]))


def normalize(lines: np.ndarray) -> np.ndarray:
    """Lines scaled so that ``|a| = 1`` (the sign is kept). Lines at infinity (a = 0) are
    scaled to ``|b| = 1`` instead."""
    lines = np.asarray(lines, dtype=float)
    na = norm(lines[..., :3])
    nb = norm(lines[..., 3:])
    scale = np.where(na > 0, na, nb)
    return lines / scale[..., None]


def plucker_residual(lines: np.ndarray) -> np.ndarray:
    """``a . b / (|a| |b|)``: zero for a valid line (the Plücker constraint, section 2)."""
    lines = np.asarray(lines, dtype=float)
    a, b = lines[..., :3], lines[..., 3:]
    den = norm(a) * norm(b)
    return np.einsum("...i,...i->...", a, b) / np.where(den > 0, den, 1.0)


def distance(L1: np.ndarray, L2: np.ndarray) -> np.ndarray:
    """Shortest distance between finite lines, shape (N, 6) x (N, 6) -> (N,), file units.

    Skew lines: ``|a2.b1 + b2.a1| / |a1 x a2|`` with unit directions. Parallel lines (sine of
    their angle below 1e-10): the distance from line 2's closest-to-origin point to line 1.
    """
    L1 = normalize(L1)
    L2 = normalize(L2)
    a1, a2 = L1[..., :3], L2[..., :3]
    n = cross(a1, a2)
    sine = norm(n)
    skew_d = np.abs(reciprocal(L1, L2)) / np.where(sine > _PARALLEL_SINE, sine, 1.0)
    o1, _ = to_origins(L1)
    o2, _ = to_origins(L2)
    parallel_d = norm(cross(o2 - o1, a1))
    return np.where(sine > _PARALLEL_SINE, skew_d, parallel_d)


def closest_points(L1: np.ndarray, L2: np.ndarray):
    """The points of line 1 and line 2 closest to each other, two (N, 3) arrays.

    For parallel lines (see :func:`distance`) line 1's closest-to-origin point and its
    projection on line 2 are returned.
    """
    o1, d1 = to_origins(L1)
    o2, d2 = to_origins(L2)
    d1 = d1 / norm(d1)[..., None]
    d2 = d2 / norm(d2)[..., None]
    w = o1 - o2
    b = np.einsum("...i,...i->...", d1, d2)
    d = np.einsum("...i,...i->...", d1, w)
    e = np.einsum("...i,...i->...", d2, w)
    den = 1.0 - b * b
    ok = den > _PARALLEL_SINE ** 2
    safe = np.where(ok, den, 1.0)
    s = np.where(ok, (b * e - d) / safe, 0.0)
    u = np.where(ok, (e - b * d) / safe, e)
    return o1 + s[..., None] * d1, o2 + u[..., None] * d2
