"""The ray layer of two views: paired unit lines, where they are observed, and the one angular
residual and the one cheirality test on top of them.

A :class:`RayPairs` holds N correspondences ``(L1_i, L2_i)`` prepared once: view 1's unit
lines ``(a1, b1)`` and observation points ``o1`` in view 1's frame, view 2's in view 2's
(paper convention, ``b = a x o``, :mod:`plucker`), and for a view whose points are derived
(Plücker input, ``RaySet.points_derived``) the squared distances ``q`` from its viewpoint to
its rays. Every residual of a pose ``X_2 = R_2_1 X_1 + t_2_1`` is bilinear in
``(vec(R), [t; 1])`` with per-ray coefficient tables (:meth:`RayPairs.tables`), so many
hypotheses are scored with a few matrix products (:func:`ray_residuals`).

The angular residual (radians, one per correspondence) is ``r_i = delta_i / sqrt(lambda1^2 +
lambda2^2)``, or ``phi / sqrt(2)`` (the point at infinity on the bisector) when smaller:
:mod:`refine`'s module docstring derives it; ``r_i / sqrt(2)`` is ``check``'s ``angle_deg``
(:mod:`residuals`, in degrees) and what ``--threshold-deg`` bounds.

Cheirality (:func:`in_front`): a correspondence is in front when the feet of the common
perpendicular lie beyond ``FRONT_EPS`` times the rays' size (:meth:`RayPairs.size`) in front
of both observation points (a point at an origin explains nothing: a motion that makes every
pair of rays meet at a camera's centre), or, explained by the point at infinity, when the two
rays point alike. For a view whose points are derived the test is relaxed by
``RaySet.front_slack`` (only points clearly behind the camera vote).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import plucker
from .rays import CorrespondenceSet, front_slack

#: Rays whose moments are all below this share of the scene size pass through their frame's
#: origin: a central view in its canonical frame.
CENTRAL_TOL = 1e-12

# Depth scale (share of the rays' size) below which a meeting point is at the origins.
_MIN_RHO = 1e-12

# Sines below this are treated as parallel rays (their distance is ill-conditioned).
_MIN_SINE = 1e-12

_SQRT_HALF = math.sqrt(0.5)


@dataclass(frozen=True, eq=False)
class RayPairs:
    """Corresponding rays prepared once for repeated residual evaluation.

    Attributes
    ----------
    a1, b1, o1 : ndarray, shape (N, 3)
        View 1: unit directions, moments (paper convention, ``b = a x o``), origins.
    a2, b2, o2 : ndarray, shape (N, 3)
        The same for view 2.
    q1, q2 : ndarray, shape (N,), or None
        For a view whose points are derived (Plücker input, ``RaySet.points_derived``): the
        squared distance from its viewpoint to each ray, whose foot ``o`` is then. Depths are
        measured from the viewpoint, ``lambda^2 = depth^2 + q``, on either side, and no
        cheirality is judged for that view. None: ``o`` are observation points.
    """

    # View 1, in its frame.
    a1: np.ndarray
    b1: np.ndarray
    o1: np.ndarray
    # View 2, in its frame.
    a2: np.ndarray
    b2: np.ndarray
    o2: np.ndarray
    # Derived points only (else None).
    q1: np.ndarray | None = None
    q2: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.a1)

    @classmethod
    def from_correspondences(cls, corr: CorrespondenceSet) -> "RayPairs":
        """The rays of ``corr``. The normalised arrays are computed once per correspondence
        set and kept on ``corr`` (they are never written), so the stages that each start
        from the same set (the robust pipeline, RANSAC) share one copy instead of one each
        (144 MB at a million rows); each call returns a new RayPairs over them, whose own
        caches (:meth:`tables`, :meth:`size`) start empty as before."""
        arrays = corr.__dict__.get("_ray_pair_arrays")
        if arrays is None:
            L1 = plucker.normalize(corr.view1.plucker)
            L2 = plucker.normalize(corr.view2.plucker)
            arrays = (L1[:, :3], L1[:, 3:], corr.view1.origins, L2[:, :3], L2[:, 3:],
                      corr.view2.origins, corr.view1.viewpoint_distance2(),
                      corr.view2.viewpoint_distance2())
            corr.__dict__["_ray_pair_arrays"] = arrays
        return cls(*arrays)

    def subset(self, index) -> "RayPairs":
        return RayPairs(*(None if x is None else x[index]
                           for x in (self.a1, self.b1, self.o1, self.a2, self.b2, self.o2,
                                     self.q1, self.q2)))

    def size(self) -> float:
        """A length scale of the rays' geometry: the RMS distance of origins from the frames'
        origins (1 when every origin is at its frame's origin)."""
        cached = self.__dict__.get("_size")
        if cached is None:
            cached = self.__dict__["_size"] = _size_of(self.o1, self.o2)
        return cached

    def blocks(self, index=None, rows: int | None = None):
        """The rows ``index`` (default all) in blocks of ``rows`` (default
        :data:`BLOCK_ROWS`): pairs ``(positions, RayPairs)``, the positions within ``index``
        of each block's rows, and the block, whose :meth:`size` is the whole selection's, so
        that evaluating block by block gives the numbers of one evaluation of the selection,
        with temporaries of a block's length."""
        rows = rows or BLOCK_ROWS
        if index is None:
            n, size = len(self), self.size()
        else:
            n, size = len(index), _size_of(self.o1[index], self.o2[index])
        for start in range(0, n, rows):
            at = slice(start, min(start + rows, n))
            block = self.subset(at if index is None else index[at])
            block.__dict__["_size"] = size
            yield at, block

    def tables(self) -> dict:
        """Per-ray coefficients that make residuals bilinear in ``(vec(R), t)`` (row-major
        vec): ``g`` (N, 3, 9) with ``a2 x R a1 = g @ vec(R)``; ``h`` (N, 9) with
        ``a2 . R b1 + b2 . R a1 = h @ vec(R)``; ``cos``: ``a2 . R a1``; ``po2``:
        ``o2 . R a1``; ``o1a2``: ``a2 . R o1``; and the invariants ``a1o1 = a1 . o1``,
        ``o2a2 = o2 . a2`` (N,). Computed once and cached."""
        cached = self.__dict__.get("_tables")
        if cached is None:
            cached = self.__dict__["_tables"] = _bilinear_tables(self)
        return cached

    def central(self) -> bool:
        """True when every ray of both views passes through its frame's origin."""
        tol = CENTRAL_TOL * self.size()
        return bool(np.all(np.abs(self.b1) <= tol) and np.all(np.abs(self.b2) <= tol))


def _bilinear_tables(rays: RayPairs) -> dict:
    """:meth:`RayPairs.tables`, built in one (9, 7, N) array ``stack``: for each ray the seven
    coefficient vectors of vec(R) (row-major), g's three rows, h, cos, po2, o1a2, written
    in place as columns (no per-table temporaries); the named tables are views of it."""
    n = len(rays)
    S = np.empty((9, 7, n))

    def outer(k, u, v):  # column k: vec(u v^T), the coefficient of R[j, k] is u[j] v[k]
        return np.multiply(u.T[:, None, :], v.T[None, :, :], out=S[:, k].reshape(3, 3, n))

    skew2 = plucker.skew(rays.a2)                     # row m of [a2]x gives g_m = (a2 x R a1)_m
    for m in range(3):
        outer(m, skew2[:, m, :], rays.a1)
    outer(3, rays.a2, rays.b1)
    S[:, 3] += (rays.b2.T[:, None, :] * rays.a1.T[None, :, :]).reshape(9, n)
    outer(4, rays.a2, rays.a1)
    outer(5, rays.o2, rays.a1)
    outer(6, rays.a2, rays.o1)
    return {"g": S[:, :3].transpose(2, 1, 0), "h": S[:, 3].T, "cos": S[:, 4].T,
            "po2": S[:, 5].T, "o1a2": S[:, 6].T,
            "a1o1": np.einsum("ij,ij->i", rays.a1, rays.o1),
            "o2a2": np.einsum("ij,ij->i", rays.o2, rays.a2),
            # Every R-linear term of H poses from one product Rf (H, 9) @ stack (9, 7 N).
            "stack": S.reshape(9, 7 * n)}


def _size_of(o1: np.ndarray, o2: np.ndarray) -> float:
    """:meth:`RayPairs.size` of the rays observed at ``o1``, ``o2`` (N, 3)."""
    # The sums of squares without the (2N, 3) copy and its square: each RayPairs of a
    # million rows asks once (17 times in a default estimate), 29 against 4 ms a call.
    total = float(np.einsum("ij,ij->", o1, o1) + np.einsum("ij,ij->", o2, o2))
    s = float(np.sqrt(total / max(len(o1) + len(o2), 1)))
    return s if s > 0 else 1.0


def ray_residuals(rays: RayPairs, R: np.ndarray, t: np.ndarray, kind: str = "angular",
                  with_parts: bool = False):
    """Residuals of poses, broadcast over leading axes of R and t.

    Every quantity is bilinear in ``(vec(R), [t; 1])`` with per-ray coefficient tables
    (:meth:`RayPairs.tables`), so many hypotheses are scored with a few matrix products.

    Parameters
    ----------
    rays : RayPairs
        N correspondences.
    R : ndarray, shape (..., 3, 3)
        ``R_2_1``.
    t : ndarray, shape (..., 3)
        ``t_2_1``, file units.
    kind : {"angular", "distance"}
        ``r_i`` of the module docstring (radians) or the signed ray-ray distance (file units).
    with_parts : bool
        Also return the weights and depths.

    Returns
    -------
    r : ndarray, shape (..., N)
    parts : dict, only with ``with_parts``
        ``weight = 1 / (sine rho)`` (or ``1 / sine``), the depths ``lambda1, lambda2`` of the
        feet of the common perpendicular along each ray from its origin (negative = behind).
    """
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    lead = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    Rf = np.broadcast_to(R, lead + (3, 3)).reshape(-1, 9)            # (H, 9)
    tf = np.broadcast_to(t, lead + (3,)).reshape(-1, 3)              # (H, 3)
    n = len(rays)
    if len(Rf) == 1 and "_tables" not in rays.__dict__:
        # One pose: the same terms directly, without building the tables (N x 63 floats).
        numerator, cosine, sine, e1, e2 = _one_pose_terms(rays, Rf[0].reshape(3, 3), tf[0])
    else:
        numerator, cosine, sine, e1, e2 = _tabled_terms(rays, Rf, tf)
    # The sine from the cross product, not sqrt(1 - cos^2): that loses digits at small angles.
    sine_exact, sine = sine, np.maximum(sine, _MIN_SINE)
    den = sine * sine
    # lam1 = (cosine e2 - e1) / den, lam2 = (e2 - cosine e1) / den, in place (the same ops).
    lam1 = cosine * e2
    lam1 -= e1
    lam1 /= den
    lam2 = cosine * e1
    np.subtract(e2, lam2, out=lam2)
    lam2 /= den
    at_infinity = np.zeros(numerator.shape, dtype=bool)
    if kind == "angular":
        r, weight, rho, at_infinity = _angular(rays, numerator, sine, sine_exact, cosine,
                                               lam1, lam2)
    elif kind == "distance":
        weight = 1.0 / sine
        r = numerator * weight
    else:
        raise ValueError(f"Expected `kind` 'angular' or 'distance', got {kind!r}")
    shape = lead + (n,)
    r = r.reshape(shape)
    if with_parts:
        parts = {"weight": weight, "lambda1": lam1, "lambda2": lam2, "numerator": numerator,
                 "cosine": cosine, "sine": sine, "e1": e1, "e2": e2,
                 "at_infinity": at_infinity}
        if kind == "angular":
            parts["rho"] = rho
        return r, {k: v.reshape(shape) for k, v in parts.items()}
    return r


def _tabled_terms(rays: RayPairs, Rf: np.ndarray, tf: np.ndarray):
    """:func:`ray_residuals`' bilinear terms of H poses (Rf (H, 9) row-major vec(R), tf (H, 3))
    from the cached tables (:meth:`RayPairs.tables`), each (H, N): the numerator, cosine,
    sine, e1 and e2 of :func:`_one_pose_terms`. One product ``Rf @ stack`` (H, 7 N) gives
    every R-linear term; the rest are row-wise sums of contiguous (H, N) arrays."""
    T = rays.tables()
    n = len(rays)
    Y = (Rf @ T["stack"]).reshape(-1, 7, n)
    g0, g1, g2 = Y[:, 0], Y[:, 1], Y[:, 2]                            # a2 x R a1, (H, N) each
    tx, ty, tz = tf[:, 0:1], tf[:, 1:2], tf[:, 2:3]
    # numerator = a2 . (R b1 - t x R a1) + b2 . R a1 = h + t . g   (eq. 5, minimal.py)
    numerator = Y[:, 3] + tx * g0
    numerator += ty * g1
    numerator += tz * g2
    sine = g0 * g0
    sine += g1 * g1
    sine += g2 * g2
    np.sqrt(sine, out=sine)                                           # |a2 x R a1|
    # w = R o1 + t - o2; e1 = (R a1) . w, e2 = a2 . w
    Rt_t = np.einsum("hji,hj->hi", Rf.reshape(-1, 3, 3), tf)          # R^T t
    e1 = Rt_t @ rays.a1.T
    e1 += T["a1o1"]
    e1 -= Y[:, 5]
    e2 = tf @ rays.a2.T
    e2 += Y[:, 6]
    e2 -= T["o2a2"]
    return numerator, Y[:, 4], sine, e1, e2


def _angular(rays: RayPairs, numerator, sine, sine_exact, cosine, lam1, lam2):
    """The angular residual ``r`` (module docstring) from :func:`ray_residuals`' terms, with
    its weight ``1 / (sine rho)``, the depth scale ``rho`` and where the point at infinity is
    the better meeting point."""
    # Only depths in front count (a point behind a ray's origin is moved to it); from a
    # derived point, the distance from the view's viewpoint (RayPairs.q1, q2).
    # (In place: the same operations as sqrt(reach2 + reach2), max, 1 / (sine rho).)
    rho = _reach2(lam1, rays.q1)
    rho += _reach2(lam2, rays.q2)
    np.sqrt(rho, out=rho)
    np.maximum(rho, _MIN_RHO * rays.size(), out=rho)
    weight = sine * rho
    np.divide(1.0, weight, out=weight)
    r = numerator * weight
    # The point at infinity on the bisector: each ray misses it by half their angle. Parallel
    # rays meet only there (their depths are ill-conditioned). The angle is at least its sine,
    # so only rows with |r| beyond sine / sqrt(2) (less a rounding margin) can be explained
    # better there: the arctangent is taken on those alone.
    sine_exact = np.broadcast_to(sine_exact, r.shape)
    maybe = ((np.abs(r) > sine_exact * (_SQRT_HALF * (1.0 - 1e-12)))
             | (sine_exact <= _MIN_SINE))
    at_infinity = np.zeros(r.shape, dtype=bool)
    if maybe.any():
        abs_cos = np.abs(np.broadcast_to(cosine, r.shape)[maybe])
        r_inf = np.arctan2(sine_exact[maybe], abs_cos) / math.sqrt(2.0)
        r_maybe = r[maybe]
        inf = (np.abs(r_maybe) > r_inf) | (sine_exact[maybe] <= _MIN_SINE)
        at_infinity[maybe] = inf
        r[maybe] = np.where(inf, r_inf, r_maybe)
    return r, weight, rho, at_infinity


def _one_pose_terms(rays: RayPairs, R: np.ndarray, t: np.ndarray):
    """:func:`ray_residuals`' bilinear terms for one pose, each (1, N): the numerator
    ``a2 . (R b1 - t x R a1) + b2 . R a1``, the cosine ``a2 . R a1``, the sine
    ``|a2 x R a1|`` and, with ``w = R o1 + t - o2``, ``e1 = (R a1) . w``, ``e2 = a2 . w``.
    Computed in the columns layout (3, N): each row of a product is one contiguous array
    (2x faster than row-wise (N, 3) products at a million rows)."""
    t = np.asarray(t, dtype=float).reshape(3, 1)
    a2 = rays.a2.T     # a strided view: a copy would cost memory on every row at once
    p, q = R @ rays.a1.T, R @ rays.b1.T
    w = R @ rays.o1.T
    w += t
    w -= rays.o2.T
    c = cross_columns(a2, p)
    numerator = dot_columns(a2, q) + dot_columns(rays.b2.T, p) + dot_columns(c, t)
    return (numerator[None, :], dot_columns(a2, p)[None, :],
            np.sqrt(dot_columns(c, c))[None, :], dot_columns(p, w)[None, :],
            dot_columns(a2, w)[None, :])


def cross_columns(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``u x v`` of column vectors, (3, N) each (or (3, 1), broadcast) -> (3, N), written
    row by row into one output (no stacking copy)."""
    out = np.empty((3, max(u.shape[1], v.shape[1])))
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        np.multiply(u[j], v[k], out=out[i])
        out[i] -= u[k] * v[j]
    return out


def dot_columns(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``u . v`` of column vectors, (3, N) each (or (3, 1), broadcast) -> (N,)."""
    out = u[0] * v[0]
    out += u[1] * v[1]
    out += u[2] * v[2]
    return out


#: Rows per block of :func:`residuals_and_depths` and :meth:`RayPairs.blocks`: bounds their
#: temporaries (~15 arrays of a block's length) whatever N, and keeps them in cache: per row,
#: residuals took 151 ns in blocks of 16384 against 210 ns in blocks of 131072, and
#: residuals with their Jacobian 307 against 534 ns (5e5 rows, one BLAS thread).
BLOCK_ROWS = 1 << 14


def residuals_and_depths(rays: RayPairs, R: np.ndarray, t: np.ndarray,
                         kind: str = "angular"):
    """:func:`ray_residuals` of one pose with only the depth scale ``rho`` of its parts
    (what the mixture stage needs of every row), computed in blocks of :data:`BLOCK_ROWS`
    rows: two arrays of N floats, whatever N, instead of a dozen.

    Returns (r (N,), rho (N,) or None for ``kind="distance"``)."""
    n = len(rays)
    r = np.empty(n)
    rho = np.empty(n) if kind == "angular" else None
    for rows, block in rays.blocks():
        r[rows], parts = ray_residuals(block, R, t, kind, with_parts=True)
        if rho is not None:
            rho[rows] = parts["rho"]
    return r, rho


def reach(lam, q):
    """Distance from where a ray is observed to its foot at depth ``lam`` (:func:`_reach2`):
    the terms of ``rho`` each ray contributes."""
    return np.sqrt(_reach2(lam, q))


def _reach2(lam, q):
    """Squared distance from where a ray is observed to its foot at depth ``lam``: the depth
    in front (``max(lam, 0)^2``), or from the viewpoint (``lam^2 + q``) for derived points."""
    if q is not None:
        return lam * lam + q
    front = np.maximum(lam, 0.0)
    front *= front
    return front


#: Depths below this share of the rays' size count as at the origin, not in front.
FRONT_EPS = 1e-6


def in_front(parts: dict, rays: RayPairs) -> np.ndarray:
    """The one cheirality test: meeting point strictly in front of both rays' observation
    points (module docstring), broadcast like ``parts``.

    Parameters
    ----------
    parts : dict
        :func:`ray_residuals`' parts (``lambda1``, ``lambda2``, ``at_infinity``, ``cosine``).
    rays : RayPairs
        The correspondences the parts are of (their size and derived-point slack).

    Returns
    -------
    ndarray of bool, the shape of ``parts["lambda1"]``
    """
    finite = in_front_depths(parts["lambda1"], parts["lambda2"], FRONT_EPS * rays.size(),
                             front_slack(rays.q1), front_slack(rays.q2))
    # A pair explained by the point at infinity is in front when the rays point alike.
    return finite | (parts["at_infinity"] & (parts["cosine"] > 0))


def in_front_depths(depth1, depth2, eps: float, slack1=None, slack2=None) -> np.ndarray:
    """The depth part of the one cheirality test: both feet of the common perpendicular more
    than ``eps`` in front of their observation points, ``depth > eps - slack``.

    Parameters
    ----------
    depth1, depth2 : ndarray
        Signed distances along each ray from where it is observed to its foot (same shape).
    eps : float
        The least depth in front (:data:`FRONT_EPS` times the rays' length scale).
    slack1, slack2 : float or None
        For a view whose points are derived (Plücker input), how far behind them a point may
        lie and still count (``RaySet.front_slack``: only points clearly behind the camera
        vote); None (or 0) for observation points.
    """
    return (depth1 > eps - (slack1 or 0.0)) & (depth2 > eps - (slack2 or 0.0))


def front_share(rays: RayPairs, R, t) -> np.ndarray:
    """Share of correspondences in front of both rays (:func:`in_front`) for each pose:
    R (H, 3, 3), t (H, 3) -> (H,)."""
    _, parts = ray_residuals(rays, R, t, "distance", with_parts=True)
    return np.mean(in_front(parts, rays), axis=-1)

