"""Nonlinear refinement of a relative pose, its covariance and what the data determine.

The error minimised
-------------------
Real rays come from pixels: their noise is angular, about each ray's origin (the pixel's
centre of projection). The maximum-likelihood pose under i.i.d. Gaussian angular noise
minimises, over the pose and one 3-D point per correspondence, the sum of the squared angles
between each ray and the direction from its origin to the point. Eliminating the point to
first order gives one residual per correspondence, in radians::

    r_i = delta_i / sqrt(lambda1_i^2 + lambda2_i^2)

where ``delta_i`` is the signed distance between ray 1 moved into view 2 and ray 2 (their
reciprocal product, eq. 2 and 5, over the sine of their angle) and ``lambda1, lambda2`` are
the distances from each ray's origin to its foot of the common perpendicular. (Put the point
on the common perpendicular at distance u from ray 1: the angles are u / lambda1 and
(delta - u) / lambda2, whose sum of squares is smallest, ``delta^2 / (lambda1^2 +
lambda2^2)``, at ``u = delta lambda1^2 / (lambda1^2 + lambda2^2)``.) Only depths in front
count (a negative lambda is taken as 0: the point cannot lie behind a ray's origin), and as in
:mod:`residuals`, nearly parallel rays may be better explained by the point at infinity on
their bisector, which each ray misses by half their angle phi: the residual is then
``phi / sqrt(2)`` whenever that is smaller. This is the
two-view analogue of the Sampson error: a closed form, one residual per correspondence, no
3-D points to carry, and it is unchanged when the scene, the ray origins and t are scaled
together, so it is also the right error when the scale of t is undetermined. The ray-ray
distance ``delta_i`` itself (``residual="distance"``, file units) weighs far rays more than
near ones; it is available where a metric error is wanted and the scale is determined.
``angle_rms`` below is ``r_i / sqrt(2)``: the RMS over the two rays of their angle to the
optimal point, the per-ray angle a pixel-noise user thinks in.

This is gencam's one angular residual (:mod:`residuals` defines it for ``check``: ``r_i /
sqrt(2)`` is its ``angle_deg``, in radians; ``--threshold-deg`` bounds the same). Origins are
the file's (``RaySet.origins``). Rays given as Plücker lines have no observation points: for
such a view ``lambda`` is the distance from its viewpoint (``RaySet.viewpoint``, the point
nearest all its rays) to the foot, ``lambda^2 = depth^2 + q`` with ``q`` the squared distance
from the viewpoint to the ray (``RayArrays.q1, q2``), on either side of it.

Parametrisation: ``R = exp([w]x) R0`` (a rotation vector, scipy's ``Rotation``) and
``t = t0 + tau``. When the scale of t is undetermined (both views central in frames with the
centre at the origin: every ray's moment is 0) t moves on the sphere ``|t| = |t0|``
(two tangent coordinates), so |t| is kept. The Jacobian is analytic and exact, weights
included (holding them fixed biases the stationary point by terms of the order of the
residual squared, measurable against the optimum).

Covariance
----------
First order, ``cov = sigma^2 (J^T J)^+`` at the solution, for the local parameters
``(w, t)`` with ``R_true = exp([w]x) R_hat`` (w in radians, view-2 frame) and t in file
units. Noise model: the residuals ``r_i`` are independent, zero-mean Gaussian with one
standard deviation sigma (i.e. the same angular noise on every ray of both views, inliers
only), sigma estimated from the residuals as ``sqrt(sum r^2 / (m - p))``. It ignores the
bias of the first-order elimination of the points and any outlier left in the set.

Determinacy
-----------
The singular values of the column-normalised Jacobian at the solution are the evidence:
directions with a singular value below ``NULL_TOL`` times the largest are undetermined by the
data (the null space), and the result says which of rotation, translation and scale they
touch. An undetermined pose is returned with that evidence, never presented as determined.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from . import lm, plucker
from .blas import single_threaded_blas
from .errors import InputError
from .rays import CorrespondenceSet, Pose

#: A singular value of the column-normalised Jacobian below this share of the largest marks an
#: undetermined direction. Exact invariances give ~1e-15; a genuinely determined but weak
#: direction (a near-planar scene) stays well above 1e-8.
NULL_TOL = 1e-7

#: Rays whose moments are all below this share of the scene size pass through their frame's
#: origin: a central view in its canonical frame.
CENTRAL_TOL = 1e-12

# Depth scale (share of the rays' size) below which a meeting point is at the origins.
_MIN_RHO = 1e-12

# Sines below this are treated as parallel rays (their distance is ill-conditioned).
_MIN_SINE = 1e-12


@dataclass(frozen=True, eq=False)
class RayArrays:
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

    a1: np.ndarray
    b1: np.ndarray
    o1: np.ndarray
    a2: np.ndarray
    b2: np.ndarray
    o2: np.ndarray
    q1: np.ndarray | None = None
    q2: np.ndarray | None = None

    @classmethod
    def from_correspondences(cls, corr: CorrespondenceSet) -> "RayArrays":
        L1 = plucker.normalize(corr.view1.plucker)
        L2 = plucker.normalize(corr.view2.plucker)
        return cls(L1[:, :3], L1[:, 3:], corr.view1.origins, L2[:, :3], L2[:, 3:],
                   corr.view2.origins, corr.view1.viewpoint_distance2(),
                   corr.view2.viewpoint_distance2())

    def __len__(self) -> int:
        return len(self.a1)

    def subset(self, index) -> "RayArrays":
        return RayArrays(*(None if x is None else x[index]
                           for x in (self.a1, self.b1, self.o1, self.a2, self.b2, self.o2,
                                     self.q1, self.q2)))

    def size(self) -> float:
        """A length scale of the rays' geometry: the RMS distance of origins from the frames'
        origins (1 when every origin is at its frame's origin)."""
        cached = self.__dict__.get("_size")
        if cached is None:
            s = float(np.sqrt(np.mean(np.concatenate([self.o1, self.o2]) ** 2) * 3.0))
            cached = self.__dict__["_size"] = s if s > 0 else 1.0
        return cached

    def tables(self) -> dict:
        """Per-ray coefficients that make residuals bilinear in ``(vec(R), t)`` (row-major
        vec): ``g`` (N, 3, 9) with ``a2 x R a1 = g @ vec(R)``; ``h`` (N, 9) with
        ``a2 . R b1 + b2 . R a1 = h @ vec(R)``; ``cos``: ``a2 . R a1``; ``po2``:
        ``o2 . R a1``; ``o1a2``: ``a2 . R o1``; and the invariants ``a1o1 = a1 . o1``,
        ``o2a2 = o2 . a2`` (N,). Computed once and cached."""
        cached = self.__dict__.get("_tables")
        if cached is None:
            def outer(u, v):  # vec(u v^T): coefficient of R[j, k] is u[j] v[k]
                return (u[:, :, None] * v[:, None, :]).reshape(len(u), 9)
            g = (plucker.skew(self.a2)[:, :, :, None] * self.a1[:, None, None, :]).reshape(
                len(self), 3, 9)
            cached = {"g": g, "h": outer(self.a2, self.b1) + outer(self.b2, self.a1),
                      "cos": outer(self.a2, self.a1), "po2": outer(self.o2, self.a1),
                      "o1a2": outer(self.a2, self.o1),
                      "a1o1": np.einsum("ij,ij->i", self.a1, self.o1),
                      "o2a2": np.einsum("ij,ij->i", self.o2, self.a2)}
            self.__dict__["_tables"] = cached
        return cached

    def central(self) -> bool:
        """True when every ray of both views passes through its frame's origin."""
        tol = CENTRAL_TOL * max(self.size(), 1.0)
        return bool(np.all(np.abs(self.b1) <= tol) and np.all(np.abs(self.b2) <= tol))


def ray_residuals(rays: RayArrays, R: np.ndarray, t: np.ndarray, kind: str = "angular",
                  with_parts: bool = False):
    """Residuals of poses, broadcast over leading axes of R and t.

    Every quantity is bilinear in ``(vec(R), [t; 1])`` with per-ray coefficient tables
    (:meth:`RayArrays.tables`), so many hypotheses are scored with a few matrix products.

    Parameters
    ----------
    rays : RayArrays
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
        numerator, cosine, e1, e2 = _one_pose_terms(rays, Rf[0].reshape(3, 3), tf[0])
    else:
        T = rays.tables()
        # numerator = a2 . (R b1 - t x R a1) + b2 . R a1 = h + t . g   (eq. 5, minimal.py)
        g = (T["g"].reshape(n * 3, 9) @ Rf.T).reshape(n, 3, -1)           # (N, 3, H)
        numerator = (T["h"] @ Rf.T + np.einsum("nmh,hm->nh", g, tf)).T    # (H, N)
        cosine = Rf @ T["cos"].T                                          # a2 . R a1
        # w = R o1 + t - o2; e1 = (R a1) . w, e2 = a2 . w
        Rt_t = np.einsum("hji,hj->hi", Rf.reshape(-1, 3, 3), tf)          # R^T t
        e1 = T["a1o1"] + Rt_t @ rays.a1.T - Rf @ T["po2"].T
        e2 = Rf @ T["o1a2"].T + tf @ rays.a2.T - T["o2a2"]
    sine = np.sqrt(np.maximum(1.0 - cosine * cosine, 0.0))
    sine = np.maximum(sine, _MIN_SINE)
    den = sine * sine
    lam1 = (cosine * e2 - e1) / den
    lam2 = (e2 - cosine * e1) / den
    at_infinity = np.zeros(numerator.shape, dtype=bool)
    if kind == "angular":
        # Only depths in front count (a point behind a ray's origin is moved to it); from a
        # derived point, the distance from the view's viewpoint (RayArrays.q1, q2).
        rho = np.sqrt(_reach2(lam1, rays.q1) + _reach2(lam2, rays.q2))
        rho = np.maximum(rho, _MIN_RHO * rays.size())
        weight = 1.0 / (sine * rho)
        r = numerator * weight
        # The point at infinity on the bisector: each ray misses it by half their angle.
        r_inf = np.arctan2(sine, np.abs(cosine)) / math.sqrt(2.0)
        at_infinity = np.abs(r) > r_inf
        r = np.where(at_infinity, r_inf, r)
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


def _one_pose_terms(rays: RayArrays, R: np.ndarray, t: np.ndarray):
    """:func:`ray_residuals`' bilinear terms for one pose, each (1, N): the numerator
    ``a2 . (R b1 - t x R a1) + b2 . R a1``, the cosine ``a2 . R a1`` and, with
    ``w = R o1 + t - o2``, ``e1 = (R a1) . w``, ``e2 = a2 . w``."""
    p, q, w = rays.a1 @ R.T, rays.b1 @ R.T, rays.o1 @ R.T + (t - rays.o2)

    def dot(u, v):
        return np.einsum("ij,ij->i", u, v)[None, :]

    numerator = dot(rays.a2, q) + dot(rays.b2, p) + dot(_cross(rays.a2, p), np.broadcast_to(
        t, p.shape))
    return numerator, dot(rays.a2, p), dot(p, w), dot(rays.a2, w)


def _reach2(lam, q):
    """Squared distance from where a ray is observed to its foot at depth ``lam``: the depth
    in front (``max(lam, 0)^2``), or from the viewpoint (``lam^2 + q``) for derived points."""
    return np.maximum(lam, 0.0) ** 2 if q is None else lam * lam + q


def _cross(a, b):
    """Row-wise cross products of (N, 3) arrays (or one (3,) with (N, 3)), without
    np.cross's per-call axis juggling, which dominates at these sizes."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def residual_jacobian(rays: RayArrays, R: np.ndarray, t: np.ndarray, kind: str = "angular",
                      evaluated=None):
    """Residuals and their exact Jacobian with respect to ``(w, t)``, ``R = exp([w]x) R``
    at w = 0.

    Parameters
    ----------
    evaluated : (r, parts), optional
        ``ray_residuals(rays, R, t, kind, with_parts=True)`` when already computed.

    Returns
    -------
    r : ndarray, shape (N,)
    J : ndarray, shape (N, 6)
        Columns: rotation vector (radians, view-2 frame), then t (file units).
    """
    r, P = evaluated if evaluated is not None else ray_residuals(rays, R, t, kind,
                                                                  with_parts=True)
    a2, b2 = rays.a2, rays.b2
    p, q, m = rays.a1 @ R.T, rays.b1 @ R.T, rays.o1 @ R.T        # R a1, R b1, R o1
    W = m + t - rays.o2
    n = len(r)
    zeros = np.zeros((n, 3))

    def both(rot, trans):
        return np.concatenate([rot, trans], axis=1)              # (N, 6)

    # With dp = w x p (and likewise q, m): d(u . p)/dw = p x u for a fixed u.
    # numerator = a2 . (q - t x p) + b2 . p
    d_num = both(_cross(q, a2) + _cross(p, b2) - _cross(p, _cross(a2, t)),
                 _cross(a2, p))
    weight = P["weight"]
    c, s = P["cosine"], P["sine"]
    d_c = both(_cross(p, a2), zeros)                           # c = a2 . p
    free = s > _MIN_SINE                                         # not clamped
    d_s = np.where(free[:, None], -c[:, None] * d_c / s[:, None], 0.0)
    d_logw = d_s / s[:, None]                                    # d(log sine)
    if kind == "angular":
        e1, e2 = P["e1"], P["e2"]
        lam1, lam2, rho = P["lambda1"], P["lambda2"], P["rho"]
        d_e1 = both(_cross(p, W) + _cross(m, p), p)          # e1 = p . W
        d_e2 = both(_cross(m, a2), np.broadcast_to(a2, (n, 3)))  # e2 = a2 . W
        den = s * s
        d_den = 2.0 * s[:, None] * d_s
        d_lam1 = (d_c * e2[:, None] + c[:, None] * d_e2 - d_e1 - lam1[:, None] * d_den) \
            / den[:, None]
        d_lam2 = (d_e2 - d_c * e1[:, None] - c[:, None] * d_e1 - lam2[:, None] * d_den) \
            / den[:, None]
        # d(rho^2) / 2 = lam+ d lam (in front only), or lam d lam from a viewpoint.
        lam1p = np.maximum(lam1, 0.0) if rays.q1 is None else lam1
        lam2p = np.maximum(lam2, 0.0) if rays.q2 is None else lam2
        floored = rho <= _MIN_RHO * rays.size()
        d_rho = np.where(floored[:, None], 0.0,
                         (lam1p[:, None] * d_lam1 + lam2p[:, None] * d_lam2)
                         / np.where(floored, 1.0, rho)[:, None])
        d_logw = d_logw + d_rho / rho[:, None]
    # r = numerator * weight, d weight = -weight d(log(1 / weight))
    J = weight[:, None] * d_num - (r[:, None]) * d_logw
    if kind == "angular":
        # At infinity r = arccos(|c|) / sqrt(2): dr = -sign(c) dc / (sine sqrt(2)).
        inf = P["at_infinity"]
        J_inf = -np.sign(c)[:, None] * d_c / (s[:, None] * math.sqrt(2.0))
        J = np.where(inf[:, None], J_inf, J)
    return r, J


def tangent_basis(u: np.ndarray) -> np.ndarray:
    """Two orthonormal vectors orthogonal to the unit vector u, as the columns of (3, 2)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(u, e1)])


@dataclass(frozen=True, eq=False)
class Refinement:
    """The result of :func:`refine`.

    Attributes
    ----------
    pose : Pose
        The refined pose.
    residual : str
        "angular" (radians) or "distance" (file units).
    cost_before, cost_after : float
        The minimised cost at the start and at the solution: ``0.5 * sum r_i^2``, or with a
        robust loss ``0.5 * s^2 * sum rho((r_i / s)^2)`` (least_squares' convention).
    rms_before, rms_after : float
        RMS of ``r_i / sqrt(2)`` in degrees (angular), or of ``r_i`` (distance).
    n_used : int
        Correspondences in the problem.
    scale_fixed : bool
        t was refined on the sphere ``|t| = |t0|`` (scale undetermined).
    covariance : ndarray, shape (6, 6)
        Of ``(w [rad], t [file units])`` (module docstring); zero rows for fixed directions.
    std_rotation_deg, std_t : ndarray, shape (3,)
        Square roots of the diagonal (rotation in degrees).
    sigma : float
        Estimated residual standard deviation (same unit as ``r_i``).
    singular_values : ndarray
        Of the column-normalised Jacobian at the solution (largest first).
    null_space_dim : int
        How many of them are below ``NULL_TOL`` times the largest.
    determined : dict
        ``{"rotation", "translation", "scale"}`` booleans from the null space.
    nfev : int
        Passes over the rows (residuals and Jacobian at one pose each).
    status : int
        :func:`lm.minimize`'s status (> 0 converged; 0 out of passes).
    """

    pose: Pose
    residual: str
    cost_before: float
    cost_after: float
    rms_before: float
    rms_after: float
    n_used: int
    scale_fixed: bool
    covariance: np.ndarray
    std_rotation_deg: np.ndarray
    std_t: np.ndarray
    sigma: float
    singular_values: np.ndarray
    null_space_dim: int
    determined: dict
    nfev: int
    status: int

    def to_json(self) -> dict:
        unit = "deg" if self.residual == "angular" else "file units"
        return {
            "residual": self.residual,
            "cost_before": self.cost_before,
            "cost_after": self.cost_after,
            "rms_before": self.rms_before,
            "rms_after": self.rms_after,
            "rms_unit": unit,
            "n_used": self.n_used,
            "scale_fixed": self.scale_fixed,
            "std": {"rotation_deg": self.std_rotation_deg.tolist(), "t": self.std_t.tolist()},
            "covariance": self.covariance.tolist(),
            "sigma": self.sigma,
            "jacobian_singular_values": self.singular_values.tolist(),
            "null_space_dim": self.null_space_dim,
            "determined": dict(self.determined),
            "nfev": self.nfev,
        }


def _rms(sum_r2: float, n: int, kind: str) -> float:
    """RMS of ``r_i / sqrt(2)`` in degrees (angular) or of ``r_i`` (distance), from the sum
    of squares of n residuals."""
    if n == 0:
        return float("nan")
    if kind == "angular":
        return float(np.degrees(np.sqrt(sum_r2 / n / 2.0)))
    return float(np.sqrt(sum_r2 / n))


#: Rows per block of the refinement's passes over the correspondences: the Jacobian exists
#: one block at a time (N x 6 floats for all rows was 3 GB at a million rows).
CHUNK_ROWS = 16384

_MAX_PASSES = 100


def _accumulate(rays: RayArrays, R, t, kind, rho, f_scale, t_basis) -> lm.Factor:
    """Residuals and Jacobians block by block (:data:`CHUNK_ROWS`), folded into the
    triangular factor of ``[J_w | r_w]``, the robustified Jacobian beside the robustified
    residuals (:mod:`lm`). ``t_basis`` (3, 2): t moves on the sphere, columns
    ``J_t @ t_basis``. ``extra["sum_r2"]``: the raw residuals' sum of squares."""
    factor = lm.empty_factor(5 if t_basis is not None else 6)
    cost = sum_r2 = 0.0
    for start in range(0, len(rays), CHUNK_ROWS):
        rows = slice(start, start + CHUNK_ROWS)
        # One block is the rays themselves, whose coefficient tables stay cached.
        block = rays if len(rays) <= CHUNK_ROWS else rays.subset(rows)
        block.__dict__["_size"] = rays.size()   # the floors scale with all the rays
        r, J = residual_jacobian(block, R, t, kind)
        if t_basis is not None:
            J = np.concatenate([J[:, :3], J[:, 3:] @ t_basis], axis=1)
        r_w, J_w = _robustified(r, J, _rows_of(rho, rows), f_scale)
        if not (np.all(np.isfinite(r_w)) and np.all(np.isfinite(J_w))):
            return lm.Factor((R, t), factor, math.inf, finite=False)
        cost += 0.5 * float(r_w @ r_w)
        sum_r2 += float(r @ r)
        factor = lm.fold(factor, J_w, r_w)
    return lm.Factor((R, t), factor, cost, extra={"sum_r2": sum_r2})


def _moved(pose, dx, norm_t0):
    """The pose ``(R, t)`` after the step ``dx = (w, tau)``: ``R' = exp([w]x) R``;
    ``t' = t + tau``, or on the sphere ``t' = |t0| (t + B tau) / |t + B tau|`` (B the
    tangent basis at t)."""
    R, t = pose
    R_new = Rotation.from_rotvec(dx[:3]).as_matrix() @ R
    if norm_t0 is None:
        return R_new, t + dx[3:]
    v = t + tangent_basis(t / np.linalg.norm(t)) @ dx[3:]
    return R_new, norm_t0 * v / np.linalg.norm(v)


@single_threaded_blas
def refine(corr: CorrespondenceSet | RayArrays, pose: Pose, residual: str = "angular",
           loss: str = "linear", f_scale: float = 1.0, fix_scale: bool | None = None,
           max_nfev: int | None = None) -> Refinement:
    """Refine ``pose`` by nonlinear least squares on the geometric error of the module
    docstring, with its covariance and determinacy.

    Levenberg-Marquardt on the manifold (``R = exp([w]x) R``) with the exact Jacobian of
    :func:`residual_jacobian`, whose normal equations are accumulated in blocks of rows
    (:func:`_accumulate`): memory O(1) in N besides the rays, time O(N) per pass. A robust
    loss enters as the residuals ``s sign(r) sqrt(rho((r / s)^2))`` and their exact Jacobian
    (the square-rooted form of iteratively reweighted least squares), whose least squares is
    the loss's minimum; the covariance comes from the same sums at the solution.

    Parameters
    ----------
    corr : CorrespondenceSet or RayArrays
        The correspondences to fit (the inliers; N >= 1).
    pose : Pose
        Starting pose ``X_2 = R_2_1 X_1 + t_2_1``.
    residual : {"angular", "distance"}
        The error (module docstring).
    loss : {"linear", "soft_l1", "cauchy", "huber"} or (callable, callable)
        Robust loss, as ``scipy.optimize.least_squares`` defines them, or ``(rho, rho')``
        as functions of ``z = (r / f_scale)^2`` with ``rho(0) = 0``, ``rho'(0) = 1``
        (e.g. :func:`mixture_loss`).
    f_scale : float
        Inlier scale of a robust loss, in the residual's unit (r_i: radians for angular).
    fix_scale : bool, optional
        Keep |t| (refine t on the sphere). Default: when both views are central in frames
        with the centre at the origin (all moments 0), where the scale is undetermined.
    max_nfev : int, optional
        Limit on the passes over the rows (residual and Jacobian evaluations).

    Returns
    -------
    Refinement
    """
    rays = corr if isinstance(corr, RayArrays) else RayArrays.from_correspondences(corr)
    if len(rays) == 0:
        raise InputError("no correspondences to refine on")
    R0 = np.asarray(pose.R_2_1, dtype=float)
    t0 = np.asarray(pose.t_2_1, dtype=float)
    if fix_scale is None:
        fix_scale = rays.central()
    norm_t0 = float(np.linalg.norm(t0))
    if fix_scale and norm_t0 <= 1e-9 * rays.size():
        raise InputError("cannot refine t on the sphere |t| = |t0|: the starting t is zero "
                         f"(|t0| = {norm_t0:.3g}), so its direction is undetermined")
    rho = loss if isinstance(loss, tuple) else _LOSSES.get(loss)
    if rho is None:
        raise InputError(f"unknown loss {loss!r}; expected one of {', '.join(_LOSSES)}")
    if not (np.isfinite(f_scale) and f_scale > 0):
        raise InputError(f"the loss scale must be a finite number > 0, got {f_scale}")

    def evaluate(pose_rt):
        R, t = pose_rt
        basis = tangent_basis(t / np.linalg.norm(t)) if fix_scale else None
        return _accumulate(rays, R, t, residual, rho, f_scale, basis)

    start = evaluate((R0, t0))
    if not start.finite:
        raise InputError("the starting pose gives non-finite residuals (rays parallel to "
                         "their counterparts or at infinity)")
    p = 5 if fix_scale else 6
    if len(rays) >= p:
        end, nfev, status = lm.minimize(
            start, evaluate, lambda pose_rt, dx: _moved(pose_rt, dx,
                                                        norm_t0 if fix_scale else None),
            _MAX_PASSES if max_nfev is None else max(int(max_nfev), 1), dof=len(rays) - p)
    else:  # fewer equations than unknowns: nothing to refine, only the evidence below
        end, nfev, status = start, 1, 0
    R_end, t_end = end.state
    R = Rotation.from_matrix(R_end).as_matrix()  # re-orthonormalise
    # With a robust loss the covariance is that of the reweighted problem (first order,
    # outliers down-weighted as the loss does).
    evidence = _determinacy(end.factor[:p, :p], len(rays), fix_scale)
    sigma2 = _sigma2(2.0 * end.cost, len(rays), p - evidence["null_space_dim"])
    cov_local = evidence.pop("covariance_unit") * sigma2
    if fix_scale:
        T = np.zeros((6, 5))
        T[:3, :3] = np.eye(3)
        T[3:, 3:] = tangent_basis(t_end / np.linalg.norm(t_end))
        cov = T @ cov_local @ T.T
    else:
        cov = cov_local
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return Refinement(
        pose=Pose(R, t_end), residual=residual,
        cost_before=start.cost, cost_after=end.cost,
        rms_before=_rms(start.extra["sum_r2"], len(rays), residual),
        rms_after=_rms(end.extra["sum_r2"], len(rays), residual), n_used=len(rays),
        scale_fixed=bool(fix_scale), covariance=cov,
        std_rotation_deg=np.degrees(std[:3]), std_t=std[3:], sigma=float(np.sqrt(sigma2)),
        singular_values=evidence["singular_values"], null_space_dim=evidence["null_space_dim"],
        determined=evidence["determined"], nfev=nfev, status=status)


# Robust losses rho(z) of z = (r / s)^2 and their derivatives, as scipy.optimize names them.
_LOSSES = {
    "linear": (lambda z: z, lambda z: np.ones_like(z)),
    "soft_l1": (lambda z: 2.0 * (np.sqrt(1.0 + z) - 1.0), lambda z: 1.0 / np.sqrt(1.0 + z)),
    "cauchy": (np.log1p, lambda z: 1.0 / (1.0 + z)),
    "huber": (lambda z: np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0),
              lambda z: np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))),
}


def mixture_loss(inlier_share: float, sigma: float, half_width: float, outlier_odds=1.0):
    """The negative log-likelihood of residuals drawn from a mixture of inliers,
    Gaussian N(0, sigma^2), and outliers, uniform on [-half_width, half_width], as a robust
    loss of ``z = (r / sigma)^2``::

        rho(z) = -2 log((g exp(-z / 2) + e) / (g + e)),   e = (1 - g) sigma sqrt(2 pi) / (2 w)

    ``rho'(z)`` is the posterior probability that the residual is an inlier (up to the
    normalisation at 0), so Gauss-Newton on it is EM's reweighting. With no outliers
    (g = 1) it is the plain least squares of the Gaussian model. ``outlier_odds`` (scalar or
    one per residual) multiplies e: other evidence on each correspondence, such as how much
    likelier its triangulated depth is for an outlier than for an inlier.

    Returns
    -------
    (rho, rho') : callables of z, for :func:`refine` with ``f_scale=sigma``.
    """
    g = float(np.clip(inlier_share, 1e-6, 1.0))
    e = (1.0 - g) * sigma * math.sqrt(2.0 * math.pi) / (2.0 * half_width) * np.asarray(
        outlier_odds, dtype=float)
    if np.all(e == 0.0):
        return _LOSSES["linear"]

    def rho(z, rows=slice(None)):   # rows: the block of residuals z is (per-row odds)
        e_r = e[rows] if e.ndim else e
        return -2.0 * np.log((g * np.exp(-0.5 * z) + e_r) / (g + e_r))

    def drho(z, rows=slice(None)):
        e_r = e[rows] if e.ndim else e
        q = g * np.exp(-0.5 * z)
        return q / (q + e_r) * (g + e_r) / g

    rho.per_row = drho.per_row = bool(e.ndim)
    return rho, drho


def _rows_of(loss, rows: slice):
    """The loss of the residuals in ``rows`` (a block of :func:`_accumulate`): the loss
    itself unless its parameters are one per correspondence (``per_row``)."""
    f, df = loss
    if not getattr(f, "per_row", False):
        return loss
    return (lambda z: f(z, rows)), (lambda z: df(z, rows))


def fit_mixture(r: np.ndarray, half_width: float, iterations: int = 30, outlier_odds=1.0):
    """EM estimate of (inlier share, sigma) of residuals ``r`` under :func:`mixture_loss`'s
    model, starting from sigma = 1.4826 median |r| (the MAD) and an inlier share of 0.9.

    The residuals are those within ``[-half_width, half_width]``, so the Gaussian is taken
    as truncated there: its density is renormalised in the E-step and the M-step's variance
    corrected by the truncated normal's ``1 - 2 c phi(c) / (2 Phi(c) - 1)``, c = w / sigma
    (otherwise a window of 1.5 sigma would report sigma 26 % too small). ``outlier_odds``
    as in :func:`mixture_loss`.
    """
    from scipy.special import erf

    r = np.asarray(r, dtype=float)
    sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-300)
    g = 0.9
    r2 = r * r
    for _ in range(iterations):
        c = half_width / sigma
        mass = float(erf(c / math.sqrt(2.0)))                   # 2 Phi(c) - 1
        dens_in = g * np.exp(-0.5 * r2 / sigma ** 2) / (sigma * math.sqrt(2 * math.pi)
                                                        * max(mass, 1e-300))
        dens_out = (1.0 - g) / (2.0 * half_width) * np.asarray(outlier_odds, dtype=float)
        p = dens_in / np.maximum(dens_in + dens_out, 1e-300)
        g = float(np.clip(p.mean(), 1e-6, 1.0))
        var = float(p @ r2) / max(float(p.sum()), 1e-300)
        ratio = 1.0 - 2.0 * c * math.exp(-0.5 * c * c) / (math.sqrt(2 * math.pi)
                                                           * max(mass, 1e-300))
        sigma = max(math.sqrt(var / max(ratio, 0.05)), 1e-300)
    return g, sigma


def _robustified(r, J, rho, s):
    """Residuals ``s sign(r) sqrt(rho((r / s)^2))`` (and their Jacobian from J), whose sum of
    squares is ``s^2 sum rho``: the robust loss as a plain least-squares problem."""
    f, df = rho
    if f is _LOSSES["linear"][0]:
        return (r, J) if J is not None else (r, None)
    z = (r / s) ** 2
    fz = f(z)
    rr = s * np.sign(r) * np.sqrt(fz)
    if J is None:
        return rr, None
    # d rr / d r = rho'(z) |r| / (s sqrt(rho(z))), which tends to 1 as r -> 0.
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(fz > 0, df(z) * np.abs(r) / (s * np.sqrt(fz)), 1.0)
    return rr, J * g[:, None]


def _sigma2(sum_r2: float, m: int, p: int) -> float:
    dof = m - p
    return float(sum_r2 / dof) if dof > 0 else float("nan")


def _determinacy(factor: np.ndarray, m: int, scale_fixed: bool) -> dict:
    """Null space of the Jacobian (columns: 3 rotation, then 3 or 2 translation) from its
    p x p triangular factor (``J = Q factor``: the same singular values and right singular
    vectors, from an SVD of p x p instead of N x p), over m rows.

    Columns are normalised first so that the verdict does not depend on units (radians
    against metres or millimetres).
    """
    p = factor.shape[1]
    norms = np.linalg.norm(factor, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    _, s, Vt = np.linalg.svd(factor / safe)
    s = s[:min(m, p)]          # an m < p Jacobian has only m singular values
    top = s[0] if len(s) and s[0] > 0 else 1.0
    null = np.concatenate([s < NULL_TOL * top, np.ones(p - len(s), dtype=bool)])
    n_null = int(np.count_nonzero(null))
    null_vectors = Vt[null]
    rot_free = bool(np.any(np.linalg.norm(null_vectors[:, :3], axis=1) > 1e-3))
    t_free = bool(np.any(np.linalg.norm(null_vectors[:, 3:], axis=1) > 1e-3))
    # Covariance of the determined part: pseudo-inverse over the non-null singular values,
    # undoing the column normalisation.
    keep = ~null
    inv = (Vt[keep].T / s[keep[:len(s)]] ** 2) @ Vt[keep]
    cov_unit = inv / np.outer(safe, safe)
    determined = {"rotation": not rot_free and m >= p,
                  "translation": not t_free and m >= p,
                  "scale": not scale_fixed and not t_free and m >= p}
    return {"singular_values": s, "null_space_dim": n_null, "determined": determined,
            "covariance_unit": cov_unit}
