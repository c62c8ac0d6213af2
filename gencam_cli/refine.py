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
from the viewpoint to the ray (``raypairs.RayPairs.q1, q2``), on either side of it.

Parametrisation: ``R = exp([w]x) R0`` (a rotation vector, :func:`rotations.exp`) and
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

from . import lm, rotations
from .blas import single_threaded_blas
from .errors import InputError
from .plucker import tangent_basis
from .rays import CorrespondenceSet, Pose
from .raypairs import _MIN_RHO, _MIN_SINE, RayPairs, cross_columns, ray_residuals

#: A singular value of the column-normalised Jacobian below this share of the largest marks an
#: undetermined direction. Exact invariances give ~1e-15; a genuinely determined but weak
#: direction (a near-planar scene) stays well above 1e-8.
NULL_TOL = 1e-7


def residual_jacobian(rays: RayPairs, R: np.ndarray, t: np.ndarray, kind: str = "angular",
                      evaluated=None):
    """Residuals and their exact Jacobian with respect to ``(w, t)``, ``R = exp([w]x) R``
    at w = 0.

    Every derivative is a combination, with one coefficient per row, of six 3-vectors per
    row (:func:`_jacobian_vectors`), so the Jacobian is built in the columns layout (3, N)
    without (N, 6) temporaries (:func:`_jacobian_coefficients`).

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
    r = r.reshape(-1)
    V = _jacobian_vectors(rays, R, t, kind)
    k_num, k_dc, k_e1, k_e2 = _jacobian_coefficients(rays, r, P, kind)
    J = np.empty((6, len(r)))
    rot, trans = J[:3], J[3:]
    # J_w = k_num A + k_dc DC + k_e1 E1 + k_e2 E2;  J_t = -k_num DC + k_e1 p + k_e2 a2
    np.multiply(V["A"], k_num, out=rot)
    rot += V["DC"] * k_dc
    np.multiply(V["DC"], -k_num, out=trans)
    if k_e1 is not None:
        rot += V["E1"] * k_e1
        rot += V["E2"] * k_e2
        trans += V["p"] * k_e1
        trans += V["a2"] * k_e2
    return r, J.T


def _jacobian_vectors(rays: RayPairs, R: np.ndarray, t: np.ndarray, kind: str) -> dict:
    """The 3-vectors (3, N) of :func:`residual_jacobian`'s derivatives, with ``p = R a1``,
    ``q = R b1``, ``m = R o1``: ``A = q x a2 + p x (b2 - a2 x t)`` (the numerator's
    rotation derivative; its t derivative is ``a2 x p = -DC``), ``DC = p x a2`` (the
    cosine's ``a2 . p``), and for the angular residual ``E1 = p x (t - o2)``, ``E2 = m x a2``
    (of ``e1 = p . W``, ``e2 = a2 . W``, ``W = m + t - o2``; their t derivatives are p and
    a2). With ``dp = w x p``: ``d(u . p)/dw = p x u`` for a fixed u."""
    a2 = np.ascontiguousarray(rays.a2.T)
    p, q = R @ rays.a1.T, R @ rays.b1.T
    tc = np.asarray(t, dtype=float).reshape(3, 1)
    A = cross_columns(p, rays.b2.T - cross_columns(a2, tc))
    A += cross_columns(q, a2)
    V = {"a2": a2, "p": p, "DC": cross_columns(p, a2), "A": A}
    if kind == "angular":
        V["E1"] = cross_columns(p, tc - rays.o2.T)
        V["E2"] = cross_columns(R @ rays.o1.T, a2)
    return V


def _jacobian_coefficients(rays: RayPairs, r: np.ndarray, P: dict, kind: str):
    """Per-row coefficients (N,) of :func:`residual_jacobian`'s vectors.

    ``r = numerator * weight`` with ``log(1 / weight) = log(sine) (+ log(rho))``, so
    ``dr = weight d(numerator) - r d(log(1 / weight))``. The sine's derivative is
    ``-(c / s) DC`` (0 where clamped); with ``den = s^2``, ``lambda1 = (c e2 - e1) / den`` and
    ``lambda2 = (e2 - c e1) / den``, ``d(rho) = (lam1+ d lam1 + lam2+ d lam2) / rho``
    (0 where floored), which collects into coefficients of DC, E1 (and p), E2 (and a2).
    Rows at infinity: ``r = arccos(|c|) / sqrt(2)``, ``dr = -sign(c) dc / (s sqrt(2))``.
    Returns ``(k_num, k_dc, k_e1, k_e2)``; the last two None for ``kind="distance"``."""
    c, s = P["cosine"].reshape(-1), P["sine"].reshape(-1)
    weight = P["weight"].reshape(-1)
    ds = np.where(s > _MIN_SINE, -c / s, 0.0)      # d(sine) = ds DC
    gamma = ds / s                                  # d(log sine) = gamma DC
    if kind != "angular":
        return weight, -r * gamma, None, None
    e1, e2 = P["e1"].reshape(-1), P["e2"].reshape(-1)
    lam1, lam2, rho = (P[k].reshape(-1) for k in ("lambda1", "lambda2", "rho"))
    lam1p = np.maximum(lam1, 0.0) if rays.q1 is None else lam1
    lam2p = np.maximum(lam2, 0.0) if rays.q2 is None else lam2
    floored = rho <= _MIN_RHO * rays.size()
    k = np.where(floored, 0.0, 1.0 / (np.where(floored, 1.0, rho) * rho * (s * s)))
    alpha = k * (lam1p * c + lam2p)                 # of E2 and a2 in d(log rho)
    beta = k * (lam1p + lam2p * c)                  # of -E1 and -p
    two_s_ds = 2.0 * s * ds                         # d(den) = two_s_ds DC
    gamma = gamma + k * (lam1p * (e2 - lam1 * two_s_ds) - lam2p * (e1 + lam2 * two_s_ds))
    inf = P["at_infinity"].reshape(-1)
    rr = np.where(inf, 0.0, r)
    k_num = np.where(inf, 0.0, weight)
    k_dc = np.where(inf, -np.sign(c) / (s * math.sqrt(2.0)), -rr * gamma)
    return k_num, k_dc, rr * beta, -rr * alpha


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
    step : ndarray, shape (6,)
        The Gauss-Newton step ``(w [rad], t)`` from ``pose`` towards the least-squares optimum
        (0 on fixed directions): about 0 at a converged solution; from a pose that was not
        refined (``max_nfev=1``), how far the data's optimum lies, to first order.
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
    step: np.ndarray | None = None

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


def _accumulate(rays: RayPairs, R, t, kind, rho, f_scale, t_basis) -> lm.Factor:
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
    R_new = rotations.exp(dx[:3]) @ R
    if norm_t0 is None:
        return R_new, t + dx[3:]
    v = t + tangent_basis(t / np.linalg.norm(t)) @ dx[3:]
    return R_new, norm_t0 * v / np.linalg.norm(v)


@single_threaded_blas
def refine(corr: CorrespondenceSet | RayPairs, pose: Pose, residual: str = "angular",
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
    corr : CorrespondenceSet or raypairs.RayPairs
        The correspondences to fit (the inliers; N >= 1).
    pose : Pose
        Starting pose ``X_2 = R_2_1 X_1 + t_2_1``.
    residual : {"angular", "distance"}
        The error (module docstring).
    loss : {"linear", "soft_l1", "cauchy", "huber"} or (callable, callable)
        Robust loss, as ``scipy.optimize.least_squares`` defines them, or ``(rho, rho')``
        as functions of ``z = (r / f_scale)^2`` with ``rho(0) = 0``, ``rho'(0) = 1``
        (e.g. :func:`robust.mixture_loss`).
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
    rays = corr if isinstance(corr, RayPairs) else RayPairs.from_correspondences(corr)
    if len(rays) == 0:
        raise InputError("no correspondences to refine on")
    R0 = np.asarray(pose.R_2_1, dtype=float)
    t0 = np.asarray(pose.t_2_1, dtype=float)
    if fix_scale is None:
        fix_scale = rays.central()
    rho = _checked_problem(rays, t0, loss, f_scale, fix_scale)
    norm_t0 = float(np.linalg.norm(t0))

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
    return _refinement(start, end, len(rays), residual, bool(fix_scale), nfev, status)


def _checked_problem(rays: RayPairs, t0: np.ndarray, loss, f_scale: float, fix_scale: bool):
    """Check :func:`refine`'s problem (a t to keep on the sphere, the loss and its scale) and
    return the loss as ``(rho, rho')``."""
    norm_t0 = float(np.linalg.norm(t0))
    if fix_scale and norm_t0 <= 1e-9 * rays.size():
        raise InputError("cannot refine t on the sphere |t| = |t0|: the starting t is zero "
                         f"(|t0| = {norm_t0:.3g}), so its direction is undetermined")
    rho = loss if isinstance(loss, tuple) else _LOSSES.get(loss)
    if rho is None:
        raise InputError(f"unknown loss {loss!r}; expected one of {', '.join(_LOSSES)}")
    if not (np.isfinite(f_scale) and f_scale > 0):
        raise InputError(f"the loss scale must be a finite number > 0, got {f_scale}")
    return rho


def _refinement(start: lm.Factor, end: lm.Factor, m: int, residual: str, fix_scale: bool,
                nfev: int, status: int) -> Refinement:
    """The :class:`Refinement` at the solution ``end`` (from ``start``) over m rows: the
    re-orthonormalised pose, the covariance ``sigma^2 (J^T J)^+`` of ``(w, t)`` (6 x 6; on
    the sphere lifted from its tangent basis) and the determinacy evidence. With a robust
    loss the covariance is that of the reweighted problem (first order, outliers
    down-weighted as the loss does)."""
    p = 5 if fix_scale else 6
    R_end, t_end = end.state
    R = rotations.nearest(R_end)  # re-orthonormalise
    evidence = _determinacy(end.factor[:p, :p], m, fix_scale)
    sigma2 = _sigma2(2.0 * end.cost, m, p - evidence["null_space_dim"])
    cov_local = evidence.pop("covariance_unit") * sigma2
    if fix_scale:
        T = np.zeros((6, 5))
        T[:3, :3] = np.eye(3)
        T[3:, 3:] = tangent_basis(t_end / np.linalg.norm(t_end))
        cov = T @ cov_local @ T.T
    else:
        cov = cov_local
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # In scaled unknowns, as lm.minimize steps (radians against file units of any size).
    scale = np.linalg.norm(end.factor[:p, :p], axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    step = np.linalg.lstsq(end.factor[:p, :p] / scale, -end.factor[:p, p], rcond=None)[0] / scale
    if fix_scale:
        step = T @ step
    return Refinement(
        pose=Pose(R, t_end), residual=residual,
        cost_before=start.cost, cost_after=end.cost,
        rms_before=_rms(start.extra["sum_r2"], m, residual),
        rms_after=_rms(end.extra["sum_r2"], m, residual), n_used=m,
        scale_fixed=fix_scale, covariance=cov,
        std_rotation_deg=np.degrees(std[:3]), std_t=std[3:], sigma=float(np.sqrt(sigma2)),
        singular_values=evidence["singular_values"], null_space_dim=evidence["null_space_dim"],
        determined=evidence["determined"], nfev=nfev, status=status, step=step)


# Robust losses rho(z) of z = (r / s)^2 and their derivatives, as scipy.optimize names them.
_LOSSES = {
    "linear": (lambda z: z, lambda z: np.ones_like(z)),
    "soft_l1": (lambda z: 2.0 * (np.sqrt(1.0 + z) - 1.0), lambda z: 1.0 / np.sqrt(1.0 + z)),
    "cauchy": (np.log1p, lambda z: 1.0 / (1.0 + z)),
    "huber": (lambda z: np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0),
              lambda z: np.where(z <= 1.0, 1.0, 1.0 / np.sqrt(np.maximum(z, 1.0)))),
}


def _rows_of(loss, rows: slice):
    """The loss of the residuals in ``rows`` (a block of :func:`_accumulate`): the loss
    itself unless its parameters are one per correspondence (``per_row``)."""
    f, df = loss
    if not getattr(f, "per_row", False):
        return loss
    return (lambda z: f(z, rows)), (lambda z: df(z, rows))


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
