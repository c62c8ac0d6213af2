"""Minimal and non-minimal pose solvers for sampling: the generalized eigensolver.

Why this solver
---------------
A RANSAC sample must be small: at 50 % outliers a 17-ray sample (the paper's linear minimum,
Table 3) is all-inlier with probability 0.5^17 ~ 8e-6, an 8-ray one with 0.5^8 ~ 4e-3. The
true minimal problem has 6 rays (Stewenius et al. 2005) but 64 complex solutions from a large
Groebner-basis elimination template, which then need disambiguating on more data. We use
instead the 8-ray *generalized eigensolver* of Kneip and Li (CVPR 2014, as in OpenGV and
COLMAP): with 8 rays the pose is generically unique, so one local minimum is the answer, the
solver is a few lines of batched numpy, and the same code serves a minimal sample and a whole
inlier set (local optimisation in LO-RANSAC, the nonlinear solve of degenerate rig data).

The maths in this project's convention
--------------------------------------
With the paper's Plücker lines ``L = (a, b)``, ``b = d x o`` (CONVENTIONS.md), eq. 5
``L2^T [[-[t]x R, R], [R, 0]] L1 = 0`` expands to::

    -a2 . (t x R a1) + a2 . R b1 + b2 . R a1 = 0
    t . (a2 x R a1) + (a2 . R b1 + b2 . R a1) = 0        (a2.(t x p) = -t.(a2 x p))
    [g_i(R); h_i(R)] . [t; 1] = 0,   g_i = a2 x R a1,   h_i = a2 . R b1 + b2 . R a1.

``w_i = [g_i; h_i]`` is linear in ``r = vec(R)`` (row-major): ``w_i = C_i r`` with ``C_i``
4 x 9 (:func:`constraint_coefficients`). At the true R every ``w_i`` is orthogonal to
``[t; 1]``, so ``M(R) = sum_i w_i w_i^T`` (4 x 4) is singular. We minimise its smallest
eigenvalue over R (rotation vector increments) by Levenberg-Marquardt: with ``v`` the unit
eigenvector of the smallest eigenvalue, ``lambda = v^T M v = r^T Q_v r`` with
``Q_v = sum_jk v_j v_k Q_jk`` and ``Q_jk = sum_i C_ij^T C_ik`` (9 x 9, precomputed once per
ray set, so an iteration costs the same for 8 rays or 100,000). The gradient is exact
(envelope theorem), the Hessian is the Gauss-Newton one with ``v`` held fixed (Kaufman's
variable-projection approximation). Then ``t = v[:3] / v[3]``.

When every ray of both views passes through its frame's origin (two central cameras in their
canonical frames) all ``h_i`` vanish, the scale of t is undetermined, and the same machinery
runs on the 3 x 3 block ``sum_i g_i g_i^T`` (Kneip's central eigensolver) with ``t`` a unit
vector; its sign and the twisted-pair rotation are left for cheirality to decide, so that
case returns four candidates per start.

Starting rotations: the eigenvalue has local minima, so each problem starts from several
rotations at once (all solved in one batch): the two rotations of the direction-only essential
matrix (the classic 8-point algorithm on ``a1, a2``, exact for central rays and close when the
rays' origins are small against the scene depth), the identity, and any the caller adds (the
best pose so far, a linear estimate, a grid of rotations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rotations
from .plucker import skew, tangent_basis
from .rays import Pose

#: Rays per RANSAC sample.
SAMPLE_SIZE = 8

# Levenberg-Marquardt settings of the eigenvalue minimisation: a step is accepted when it
# lowers the eigenvalue; the damping then shrinks by 3, otherwise it grows by 10. 25 iterations
# take a start within ~30 degrees of the answer to machine precision in the tests.
_LM_ITERATIONS = 25
_LM_DAMPING0 = 1e-3
_LM_RTOL = 1e-10

# Up to this many rays per set the solver forms residuals directly; above, it works on the
# 9 x 9 quadratic forms, whose cost does not grow with the number of rays.
_DIRECT_MAX_RAYS = 48


def constraint_coefficients(L1: np.ndarray, L2: np.ndarray) -> np.ndarray:
    """The matrices ``C_i`` with ``[g_i; h_i] = C_i @ vec(R)`` (eq. 5, module docstring).

    Parameters
    ----------
    L1, L2 : ndarray, shape (..., 6)
        Corresponding lines of view 1 and view 2, each in its own view frame.

    Returns
    -------
    ndarray, shape (..., 4, 9)
        Rows 0-2 give ``g = a2 x R a1``, row 3 gives ``h = a2 . R b1 + b2 . R a1``; columns
        index ``R`` row-major (``R[j, k]`` is column ``3 j + k``).
    """
    a1, b1 = L1[..., :3], L1[..., 3:]
    a2, b2 = L2[..., :3], L2[..., 3:]
    C = np.empty(L1.shape[:-1] + (4, 3, 3))
    # g_m = sum_jk [a2]x[m, j] R[j, k] a1[k]
    C[..., :3, :, :] = skew(a2)[..., :, :, None] * a1[..., None, None, :]
    # h = sum_jk R[j, k] (a2[j] b1[k] + b2[j] a1[k])
    C[..., 3, :, :] = a2[..., :, None] * b1[..., None, :] + b2[..., :, None] * a1[..., None, :]
    return C.reshape(L1.shape[:-1] + (4, 9))


def quadratic_forms(C: np.ndarray, dim: int = 4) -> np.ndarray:
    """``Q_jk = sum_i C_ij^T C_ik``, so that ``M(R)_jk = r^T Q_jk r``.

    Parameters
    ----------
    C : ndarray, shape (..., n, 4, 9)
        From :func:`constraint_coefficients`; the sum runs over the ray axis ``n``.
    dim : int
        4 for the full system, 3 for the central one (rows g only).

    Returns
    -------
    ndarray, shape (..., dim, dim, 9, 9)
    """
    C = C[..., :dim, :]
    return np.einsum("...ijn,...ikm->...jknm", C, C, optimize=True)


def _system(Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``M(R) = sum_i w_i w_i^T``: Q (S, d, d, 9, 9) with R (S, K, 3, 3) -> (S, K, d, d), or
    Q (P, d, d, 9, 9) with R (P, 3, 3) -> (P, d, d)."""
    if R.ndim == 3:
        r = R.reshape(-1, 9)
        return np.einsum("pjknm,pn,pm->pjk", Q, r, r)
    r = R.reshape(R.shape[:-2] + (9,))
    return np.einsum("sjknm,sKn,sKm->sKjk", Q, r, r)


def minimise_eigenvalue(Q_or_C: np.ndarray, R0: np.ndarray, iterations: int = _LM_ITERATIONS,
                        dim: int = 4):
    """Minimise the algebraic cost ``y^T M(R) y`` over R and y, all problems at once.

    For d = 4, ``y = [t; 1]``; for d = 3 (central), ``y = t`` with ``|t| = 1``. At the
    minimum over y alone the cost is (up to the normalisation of y) the smallest eigenvalue
    of ``M(R)``. Levenberg-Marquardt runs jointly on the rotation increment and t: holding
    the eigenvector fixed while stepping R (variable projection with Kaufman's Hessian)
    converges only linearly here, because t and R are strongly coupled; the joint
    Gauss-Newton step converges quadratically on noise-free data.

    Parameters
    ----------
    Q_or_C : ndarray, shape (S, n, 4, 9) or (S, d, d, 9, 9)
        Either the coefficients of S small ray sets (:func:`constraint_coefficients`; the
        residuals are formed directly, cheapest for n up to a few dozen) or their quadratic
        forms (:func:`quadratic_forms`; an iteration then costs the same for any n).
    R0 : ndarray, shape (S, K, 3, 3)
        K starting rotations (view 1 to view 2) per ray set; y starts at the smallest
        eigenvector of ``M(R0)``.
    iterations : int
        Levenberg-Marquardt iterations.
    dim : int
        4, or 3 for the central system (used with coefficients; quadratic forms carry it).

    Returns
    -------
    R : ndarray, shape (S, K, 3, 3)
    eigenvalue : ndarray, shape (S, K)
        The smallest eigenvalue of ``M(R)`` (0 for noise-free data at the true R).
    eigenvector : ndarray, shape (S, K, d)
        Its unit eigenvector, ``[t; 1]`` up to scale (d = 4) or the direction of t (d = 3).
    """
    R0 = np.asarray(R0, dtype=float)
    S, K = R0.shape[:2]
    # One flat axis of S*K problems; each problem's coefficients are gathered once.
    owner = np.repeat(np.arange(S), K)
    if Q_or_C.ndim == 5:
        model = _FormModel(Q_or_C[owner])
    else:
        C = Q_or_C[..., :dim, :]
        model = _DirectModel(np.ascontiguousarray(C[owner].reshape(S * K, -1, 9)), C.shape[-2])
    d = model.d
    R = R0.reshape(S * K, 3, 3).copy()
    y = _initial_y(model, R)
    cost = model.cost(R, y)
    damping = np.full(S * K, _LM_DAMPING0)
    active = np.arange(S * K)
    eye = np.eye(6 if d == 4 else 5)
    sub = model      # the active problems' model, gathered again only when some finish
    for _ in range(iterations):
        Ra, ya, ca, da = R[active], y[active], cost[active], damping[active]
        R_new, y_new = _damped_step(sub, Ra, ya, da, eye)
        cost_new = sub.cost(R_new, y_new)
        better = cost_new < ca
        small = better & (ca - cost_new <= _LM_RTOL * ca)
        R[active] = np.where(better[:, None, None], R_new, Ra)
        y[active] = np.where(better[:, None], y_new, ya)
        cost[active] = np.where(better, cost_new, ca)
        da = np.minimum(np.where(better, da / 3.0, da * 10.0), 1e12)
        damping[active] = da
        # A problem is done when its last step gained almost nothing, its steps keep
        # failing, or its cost is at rounding level.
        done = small | (da > 1e5) | (cost[active] <= 1e-28)
        if done.any():
            active = active[~done]
            if len(active) == 0:
                break
            sub = sub.take(np.flatnonzero(~done))
    w, V = np.linalg.eigh(model.system(R))
    return R.reshape(S, K, 3, 3), w[:, 0].reshape(S, K), V[:, :, 0].reshape(S, K, d)


def _initial_y(model, R: np.ndarray) -> np.ndarray:
    """The starting y of each problem (P, d): the smallest eigenvector of ``M(R)``, scaled
    to ``[t; 1]`` for d = 4 (``[0, 0, 0, 1]`` where its last entry vanishes)."""
    _, y = np.linalg.eigh(model.system(R))
    y = y[..., :, 0]
    if model.d == 4:
        with np.errstate(divide="ignore", invalid="ignore"):
            y = y / y[..., 3:]
        y = np.where(np.isfinite(y), y, [0.0, 0.0, 0.0, 1.0])
    return y


def _damped_step(sub, R: np.ndarray, y: np.ndarray, damping: np.ndarray, eye: np.ndarray):
    """One Levenberg-Marquardt step of every active problem jointly in the rotation
    increment and y (R (P, 3, 3), y (P, d), damping (P,)): the Gauss-Newton normal equations
    of ``sub`` damped by their diagonal; returns the moved ``(R, y)`` (y back on the unit
    sphere for d = 3), not yet judged."""
    d = sub.d
    # Free directions of y: t itself (d = 4), the tangent plane of the sphere (d = 3).
    P = np.broadcast_to(np.eye(4)[:, :3], (len(R), 4, 3)) if d == 4 else tangent_basis(y)
    dr = _rotation_derivatives(R)
    H, grad = sub.normal_equations(R, y, dr, P)
    diag = np.einsum("...ll->...l", H)
    A = H + damping[:, None, None] * (diag[..., None] * eye + 1e-300 * eye)
    with np.errstate(invalid="ignore"):
        step = -np.linalg.solve(A, grad[..., None])[..., 0]
    step = np.where(np.isfinite(step), step, 0.0)
    R_new = rotations.exp(step[:, :3]) @ R
    y_new = y + (P @ step[:, 3:, None])[..., 0]
    if d == 3:
        y_new /= np.linalg.norm(y_new, axis=-1, keepdims=True)
    return R_new, y_new


def _rotation_derivatives(R: np.ndarray) -> np.ndarray:
    """``vec([e_l]x R)`` (row-major) for l = 0, 1, 2: R (P, 3, 3) -> (P, 3, 9), the derivative
    of ``vec(exp([w]x) R)`` in ``w_l`` at 0 (``[e_l]x R`` stacks ``e_l x`` of R's columns:
    rows (0, -R_2, R_1), (R_2, 0, -R_0), (-R_1, R_0, 0)), by copying rows instead of 3 P
    products with the generators ``[e_l]x``."""
    out = np.zeros((len(R), 3, 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -R[:, 2], R[:, 1]
    out[:, 1, 0], out[:, 1, 2] = R[:, 2], -R[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -R[:, 1], R[:, 0]
    return out.reshape(-1, 3, 9)


class _DirectModel:
    """Residuals ``e_i = y . C_i r`` of small ray sets; C (P, n d, 9), one per problem."""

    def __init__(self, C, d):
        self.C, self.d = C, d
        self.n = C.shape[1] // d

    def take(self, index):
        return _DirectModel(self.C[index], self.d)

    def _w(self, R):
        return (self.C @ R.reshape(-1, 9, 1)).reshape(len(R), self.n, self.d)

    def system(self, R):
        w = self._w(R)
        return np.swapaxes(w, -1, -2) @ w

    def cost(self, R, y):
        e = (self._w(R) @ y[..., None])[..., 0]
        return np.einsum("pn,pn->p", e, e)

    def normal_equations(self, R, y, dr, P):
        n, d = self.n, self.d
        # One product gives w_i = C_i r (last column) and its derivatives C_i dr_l.
        basis = np.concatenate([dr, R.reshape(-1, 1, 9)], axis=1)           # (P, 4, 9)
        X = (self.C @ np.swapaxes(basis, -1, -2)).reshape(-1, n, d, 4)      # (P, n, d, 4)
        ej = (y[:, None, None, :] @ X)[:, :, 0]      # (P, n, 4): d e_i / d w_l, then e_i
        # d e_i / d y along P's columns: (C_i r) P (for d = 4, P picks t's entries).
        J_y = X[:, :, :3, 3] if d == 4 else X[..., 3] @ P
        A = np.concatenate([ej[..., :3], J_y, ej[..., 3:]], axis=-1)       # (P, n, p + 1)
        G = np.swapaxes(A, -1, -2) @ A               # [J e]^T [J e]: H and the gradient
        return G[:, :-1, :-1], G[:, :-1, -1]


class _FormModel:
    """The same normal equations from the 9 x 9 quadratic forms; Q (P, d, d, 9, 9)."""

    def __init__(self, Q):
        self.Q = Q
        self.d = Q.shape[1]

    def take(self, index):
        return _FormModel(self.Q[index])

    def system(self, R):
        return _system(self.Q, R)

    def cost(self, R, y):
        return np.einsum("pj,pjk,pk->p", y, _system(self.Q, R), y)

    def normal_equations(self, R, y, dr, P):
        Q = self.Q
        r = R.reshape(-1, 9)
        M = _system(Q, R)
        Qy = np.einsum("pjknm,pj,pk->pnm", Q, y, y)
        Qr = np.einsum("pjknm,pm->pjkn", Q, r)                    # Q_jk r
        grad = np.concatenate([np.einsum("pn,pnm,plm->pl", r, Qy, dr),
                               (np.swapaxes(P, -1, -2) @ (M @ y[..., None]))[..., 0]], axis=-1)
        H_rr = np.einsum("pln,pnm,pqm->plq", dr, Qy, dr)
        # d e_i / d w_l = y . C_i dr_l and d e_i / d y_q = (C_i r) . P_q, so their products
        # summed over i are y_j (dr_l . Q_jm r) P_mq.
        H_ry = np.einsum("pj,pjmn,pln,pmq->plq", y, Qr, dr, P)
        H_yy = np.swapaxes(P, -1, -2) @ M @ P
        H = np.concatenate([np.concatenate([H_rr, H_ry], axis=-1),
                            np.concatenate([np.swapaxes(H_ry, -1, -2), H_yy], axis=-1)],
                           axis=-2)
        return H, grad


# The rotation by 90 degrees about z of the essential matrix's decomposition.
_W_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def essential_decomposition(E: np.ndarray):
    """The classic decomposition of essential matrices ``E = [t]x R`` (up to scale and sign;
    Hartley and Zisserman, result 9.19), vectorised over leading axes.

    Parameters
    ----------
    E : ndarray, shape (..., 3, 3)

    Returns
    -------
    R_a, R_b : ndarray, shape (..., 3, 3)
        The two rotations (a twisted pair): ``U W V^T`` and ``U W^T V^T``.
    t : ndarray, shape (..., 3)
        The unit direction of t up to sign (the last left singular vector).
    singular_values : ndarray, shape (..., 3)
        Of E (two equal and one zero for an exact essential matrix).
    """
    U, s, Vt = np.linalg.svd(E)
    # E is known up to sign, so U and V can be made proper rotations independently.
    U = U * np.sign(np.linalg.det(U))[..., None, None]
    Vt = Vt * np.sign(np.linalg.det(Vt))[..., None, None]
    return U @ _W_Z @ Vt, U @ _W_Z.T @ Vt, U[..., :, 2], s


def essential_rotations(a1: np.ndarray, a2: np.ndarray) -> np.ndarray:
    """The two rotations of the direction-only essential matrix, one per ray set.

    Solves ``a2^T E a1 = 0`` (E = [t]x R, the central case of eq. 5) by least squares over the
    rays, then decomposes E (:func:`essential_decomposition`).

    Parameters
    ----------
    a1, a2 : ndarray, shape (S, n, 3)
        Directions of corresponding rays, n >= 8.

    Returns
    -------
    ndarray, shape (S, 2, 3, 3)
    """
    A = (a2[..., :, None] * a1[..., None, :]).reshape(a1.shape[:-1] + (9,))
    # The null vector of A from the 9 x 9 normal matrix: cheap for any number of rays.
    _, V = np.linalg.eigh(np.einsum("...ni,...nj->...ij", A, A))
    R_a, R_b, _, _ = essential_decomposition(V[..., :, 0].reshape(a1.shape[:-2] + (3, 3)))
    return np.stack([R_a, R_b], axis=-3)


def solve(L1: np.ndarray, L2: np.ndarray, R_starts: np.ndarray | None = None,
          central: bool = False, iterations: int = _LM_ITERATIONS, best_only: bool = True,
          essential_starts: bool = True):
    """Candidate poses of S ray sets (minimal samples or whole inlier sets), batched.

    Parameters
    ----------
    L1, L2 : ndarray, shape (S, n, 6)
        Corresponding lines (view 1, view 2), n >= 8, each in its view frame. Scale the
        moments ``b`` to a length unit near 1 for conditioning (t comes back in that unit).
    R_starts : ndarray, shape (K, 3, 3) or (S, K, 3, 3), optional
        Starting rotations added to the two essential-matrix rotations and the identity.
    central : bool
        Every ray of both views passes through its origin (``b = 0``): solve the 3 x 3
        system, t is a unit vector.
    iterations : int
        Levenberg-Marquardt iterations per start.
    essential_starts : bool
        Start from the two rotations of the direction-only essential matrix too (exact for
        central rays; for others a guess that costs two more starts per set).
    best_only : bool
        Return only the start with the smallest eigenvalue. Otherwise every start's
        solution is a candidate: the eigenvalue cannot tell the true pose from a spurious
        exact solution with t at infinity (``v[3] = 0``, e.g. a locally central rig above a
        plane), which the geometric score of the caller can.

    Returns
    -------
    R : ndarray, shape (S, K', 3, 3)
        Candidate rotations ``R_2_1``: the best start per set (K' = 1) or every start
        (K' = K); for ``central`` each rotation and its twisted pair, each with +t and -t
        (4 times as many).
    t : ndarray, shape (S, K', 3)
        Candidate translations ``t_2_1`` (``inf``/``nan`` where the system has no finite t).
    eigenvalue : ndarray, shape (S, K')
        The minimised smallest eigenvalue (the algebraic cost of the candidate).
    """
    L1 = np.asarray(L1, dtype=float)
    L2 = np.asarray(L2, dtype=float)
    S = L1.shape[0]
    starts = [np.broadcast_to(np.eye(3), (S, 1, 3, 3))]
    if essential_starts or central:
        starts.insert(0, essential_rotations(L1[..., :3], L2[..., :3]))
    if R_starts is not None:
        R_starts = np.asarray(R_starts, dtype=float)
        if R_starts.ndim == 3:
            R_starts = np.broadcast_to(R_starts, (S,) + R_starts.shape)
        starts.append(R_starts)
    R0 = np.concatenate(starts, axis=1)
    dim = 3 if central else 4
    C = constraint_coefficients(L1, L2)
    system = C if L1.shape[1] <= _DIRECT_MAX_RAYS else quadratic_forms(C, dim)
    R, lam, v = minimise_eigenvalue(system, R0, iterations, dim)
    if best_only:
        best = np.argmin(lam, axis=1)
        pick = np.arange(S)
        R, lam, v = R[pick, best][:, None], lam[pick, best][:, None], v[pick, best][:, None]
    if central:
        t = v / np.linalg.norm(v, axis=-1, keepdims=True)
        # The twisted pair: rotate by pi about t (Hartley and Zisserman, result 9.19).
        Rt = rotations.exp(np.pi * t.reshape(-1, 3)).reshape(R.shape) @ R
        R_all = np.concatenate([R, R, Rt, Rt], axis=1)
        t_all = np.concatenate([t, -t, t, -t], axis=1)
        return R_all, t_all, np.tile(lam, (1, 4))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = v[..., :3] / v[..., 3:4]
    return R, t, lam


@dataclass(frozen=True, eq=False)
class Candidate:
    """One candidate pose of a solver with its evidence.

    Attributes
    ----------
    pose : Pose
        ``X_2 = R_2_1 X_1 + t_2_1`` in the frames of the rays the solver was given (t in
        their file units; ``inf``/``nan`` where the system has no finite t).
    eigenvalue : float
        The minimised smallest eigenvalue of ``M(R)`` (the candidate's algebraic cost).
    """

    pose: Pose
    eigenvalue: float


@dataclass(frozen=True, eq=False)
class Candidates:
    """The candidates of S ray sets, K each, as arrays (what a batched solver returns).

    Attributes
    ----------
    R_2_1 : ndarray, shape (S, K, 3, 3)
    t_2_1 : ndarray, shape (S, K, 3)
        File units of the rays given (the solver undoes its conditioning scale).
    eigenvalue : ndarray, shape (S, K)
    """

    R_2_1: np.ndarray
    t_2_1: np.ndarray
    eigenvalue: np.ndarray

    def flat(self):
        """``(R (S K, 3, 3), t (S K, 3), eigenvalue (S K,))``: every set's candidates in one
        list, set by set."""
        return (self.R_2_1.reshape(-1, 3, 3), self.t_2_1.reshape(-1, 3),
                self.eigenvalue.reshape(-1))

    def as_list(self) -> list[Candidate]:
        """The candidates of every set as :class:`Candidate` objects (finite t only)."""
        R, t, lam = self.flat()
        return [Candidate(Pose(R[k], t[k]), float(lam[k])) for k in range(len(R))
                if np.all(np.isfinite(t[k]))]


class GeneralizedEigensolver:
    """The generalized eigensolver as a solver object: ``solve(sample) -> Candidates``.

    It holds the paired rays of both views (unit lines, in their view frames) with the
    moments divided by a length scale for conditioning (1 for central views, else the rays'
    size), and returns poses in the rays' own units. Cheirality and determinacy are not
    judged here: the caller scores every candidate (the central case's four per start
    included).

    Parameters
    ----------
    pairs : raypairs.RayPairs
        N correspondences; a sample indexes them.
    R_starts : ndarray, shape (K, 3, 3), optional
        Starting rotations added for every sample (a prior, a linear estimate's, a grid).
    """

    sample_size = SAMPLE_SIZE

    def __init__(self, pairs, R_starts=None):
        self.central = pairs.central()
        self.scale = 1.0 if self.central else pairs.size()
        # The lines are made per sample (its 8 rows), not for all N rows at once: a copy of
        # a million rows is most of what RANSAC's set-up cost.
        self.pairs, self.n = pairs, len(pairs)
        self.R_starts = None if R_starts is None else np.asarray(
            R_starts, dtype=float).reshape(-1, 3, 3)

    def solve(self, sample: np.ndarray, R_hint=None, essential_starts: bool = True
              ) -> Candidates:
        """Every start's candidate for each sample.

        Parameters
        ----------
        sample : ndarray of int, shape (S, n)
            S sets of n >= 8 row indices (minimal samples, or all rows as one set).
        R_hint : ndarray, shape (3, 3), optional
            One more start after :attr:`R_starts` (the best pose so far).
        essential_starts : bool
            As in :func:`solve`.
        """
        starts = self.R_starts
        if R_hint is not None:
            starts = R_hint[None] if starts is None else np.concatenate([starts, R_hint[None]])
        p = self.pairs
        L1 = np.concatenate([p.a1[sample], p.b1[sample] / self.scale], axis=-1)
        L2 = np.concatenate([p.a2[sample], p.b2[sample] / self.scale], axis=-1)
        R, t, lam = solve(L1, L2, starts, central=self.central, best_only=False,
                          essential_starts=essential_starts)
        return Candidates(R, t * self.scale, lam)
