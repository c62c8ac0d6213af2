r"""R and t from an estimated reduced essential matrix, and what the data determine.

The linear solve (:mod:`essential`) gives the reduced matrix E, or a subspace of candidates
``span(W)`` when the design matrix has a multi-dimensional null space (a locally-central rig, a
planar scene), in the coordinates ``w`` of M's range (``w = Mw v``). The pose is the rotation R
and translation t whose structured matrix ``lambda Mw v(R, t)`` is nearest that estimate, with
``v = (vec(-[t]x R), vec(R))``: the paper's section 6.5 (R by SVD from the block holding R, its
scale lambda, then t by linear least squares) generalised to every class and mixed pair.

For a fixed R the structured matrix is linear in ``(tau, lambda) = (lambda t, lambda)``::

    Mw v(R, t) lambda = J(R) tau + c(R) lambda,   J(R)[:, k] = Mw vec(-[e_k]x R),  c(R) = Mw (0, vec R)

so the misfit, minimised over ``(tau, lambda)`` and over the unit ``y`` of ``W y``, is a
function of R alone (variable projection)::

    f(R)^2 = lambda_min( W^T (I - P(R)) W ),    P(R) the projector on the columns of [J(R), c(R)]

f is evaluated on a fixed grid of rotations at once (batched SVDs), the best few distinct
minima are polished by Levenberg-Marquardt on the exact Jacobian (rotation and y), and the best
is kept; minima that fit equally well (two central views: the twisted pair and the sign of t;
a locally-central rig: the identity motion, which makes every ray of a camera meet its twin at
the camera centre) are told apart by cheirality (rays must meet in front of both views).

Then the null space of ``[J(R), c(R), -W]`` says what is determined: its dimension and its
``tau`` and ``lambda`` components give the free directions of t and whether its length is
fixed; the Jacobian of the polished misfit says whether R is (a one-parameter family for two
central_infinite views).

Two central views are the classic case (the paper's ``E_cf = -[t]x R``): E is decomposed by
SVD into its four (R, t) candidates and cheirality picks one; t is a unit vector.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import minimal, plucker, raypairs, rotations
from .essential import EssentialMap

# Rotations of the search grid (deterministic: a fixed seed), the number of distinct minima
# polished, and how far apart (radians) two minima must be to count as distinct.
_GRID_SIZE = 2048
_N_POLISH = 5
# Of each batch, at most this many rough minima are polished to convergence.
_N_FULL = 2
_MAX_STARTS = 15
# Grid minima whose rough pose is tested for cheirality, on this many correspondences.
_FRONT_CHECKED = 150
# Largest misfit (relative to the estimate) of a minimum preferred for its cheirality.
_FRONT_MISFIT = 0.1
_FRONT_SUBSAMPLE = 64
# Share of correspondences in front of both views above which a minimum is accepted without
# searching further.
_IN_FRONT = 0.6
# Relative misfit of the depths' linear vanishing below which a one-parameter family of
# translations is a free scale (noise-free: ~1e-15; a free translation along an orthographic
# viewing direction: O(1)).
_SCALE_LINE = 0.05
_DISTINCT_START = np.radians(25.0)
_SAME_SOLUTION = 1e-6
# Function evaluations of the first, rough polish of every start.
_ROUGH_NFEV = 24
# Function evaluations of a full polish at most (converged problems take ~5-30).
_MAX_NFEV = 400
# The polish's convergence tolerances (MINPACK's xtol, ftol and gtol, as least_squares had).
_TOL = 1e-12
# Relative singular value below which a direction is undetermined (noise-free data gives
# ~1e-15; a determined direction of noisy data is O(1)).
_RANK_TOL = 1e-7


@lru_cache(maxsize=1)
def _grid() -> np.ndarray:
    """The search grid, (_GRID_SIZE, 3, 3) rotations (uniform over SO(3), fixed seed)."""
    return rotations.random(_GRID_SIZE, np.random.default_rng(20050124))


@dataclass(frozen=True, eq=False)
class Extraction:
    """The pose recovered from an estimated reduced matrix, in the normalised frames.

    Attributes
    ----------
    R, t : ndarray, shapes (3, 3), (3,)
        ``X_n2 = R X_n1 + t``; t is a unit vector when ``determined["scale"]`` is false.
    determined : dict
        ``rotation``, ``translation`` (its direction), ``scale`` (its length), booleans.
    misfit : float
        ``min |lambda Mw v(R, t) - W y|`` with ``|y| = 1``: 0 for an exact essential matrix.
    evidence : dict
        JSON-ready: singular values behind each verdict, free directions of t (normalised
        frame of view 2), the number of equally good solutions and how they were told apart.
    """

    R: np.ndarray
    t: np.ndarray
    determined: dict
    misfit: float
    evidence: dict = field(default_factory=dict)


class _Structure:
    """J(R), c(R) of the module docstring, batched over rotations."""

    def __init__(self, emap: EssentialMap):
        Mw = emap.Mw
        self.Mw = Mw
        # vec(-[e_k]x R) = kron(-[e_k]x, I3) vec(R) for row-major vec.
        self.G = np.stack([Mw[:, :9] @ np.kron(-plucker.skew(np.eye(3)[k]), np.eye(3))
                           for k in range(3)])  # (3, r, 9)
        self.Mr = Mw[:, 9:]  # (r, 9)
        H = self.H(rotations.random(1, np.random.default_rng(7)))[0]
        s = np.linalg.svd(H, compute_uv=False)
        # The rank of [J, c] at a generic rotation (3 for two central views: c = 0).
        self.q = int(np.count_nonzero(s > 1e-10 * s[0]))
        self._grid_basis = None

    def H(self, Rs: np.ndarray) -> np.ndarray:
        """[J(R), c(R)], shape (n, r, 4), for rotations (n, 3, 3)."""
        Rv = Rs.reshape(len(Rs), 9)
        J = np.einsum("kri,ni->nrk", self.G, Rv)
        c = Rv @ self.Mr.T
        return np.concatenate([J, c[:, :, None]], axis=2)

    def misfit(self, Rs: np.ndarray, W: np.ndarray):
        """f(R) for rotations (n, 3, 3) and the best unit y (n, m) of each."""
        return _misfit(self.basis(Rs), W)

    def grid_misfit(self, W: np.ndarray):
        """:meth:`misfit` of the search grid's rotations (:func:`_grid`): their bases, the
        costly part, are computed once per structure (every candidate space W shares them)."""
        if self._grid_basis is None:
            self._grid_basis = self.basis(_grid())
        return _misfit(self._grid_basis, W)

    def basis(self, Rs: np.ndarray) -> np.ndarray:
        """Orthonormal bases (n, r, q) of the column spaces of H(R) for rotations (n, 3, 3)."""
        U, _, _ = np.linalg.svd(self.H(Rs), full_matrices=False)
        return U[:, :, :self.q]

    def translation(self, R: np.ndarray, W: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The least-squares ``t = tau / lambda`` for R and the candidate ``W y`` (rough: a
        unit direction when lambda vanishes)."""
        x, *_ = np.linalg.lstsq(self.H(R[None])[0], W @ y, rcond=1e-10)
        return _tau_over_lambda(x)

    def translations(self, Rs: np.ndarray, W: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """:meth:`translation` for rotations (n, 3, 3) and their y (n, m) at once: (n, 3)
        (the pseudo-inverse at the same relative cut-off as its least squares)."""
        x = np.einsum("nkr,nr->nk", np.linalg.pinv(self.H(Rs), rcond=1e-10), Y @ W.T)
        return _tau_over_lambda(x)

    def residual(self, R: np.ndarray, W: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``(I - P(R)) W y`` (r,) for one rotation R (3, 3) and y (m,)."""
        return self.residuals(R[None], W, np.asarray(y, float)[None])[0]

    def residuals(self, Rs: np.ndarray, W: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """:meth:`residual` of rotations Rs (n, 3, 3) and their y (n, m) at once: (n, r)."""
        U, _, _ = np.linalg.svd(self.H(Rs), full_matrices=False)
        Uq = U[:, :, :self.q]
        Wy = Y @ W.T
        return Wy - np.einsum("nrq,nq->nr", Uq, np.einsum("nrq,nr->nq", Uq, Wy))

    def residual_jacobian(self, R: np.ndarray, W: np.ndarray, y: np.ndarray):
        """The residual ``r = (I - P) W y`` (P the projector onto the rank-q column space of
        H(R)) and its exact derivatives: (r, D_w (r, 3), D_y (r, m)), w the rotation vector
        of ``exp([w]x) R`` at w = 0 (:meth:`residual_jacobians` of one rotation)."""
        r, D_w, D_y = self.residual_jacobians(R[None], W, np.asarray(y, float)[None])
        return r[0], D_w[0], D_y[0]

    def residual_jacobians(self, Rs: np.ndarray, W: np.ndarray, Y: np.ndarray):
        """:meth:`residual_jacobian` of rotations Rs (n, 3, 3) and their y (n, m) at once:
        r (n, r), D_w (n, r, 3), D_y (n, r, m).

        With ``v = H^+ W y``: ``dP W y = (I - P) dH v + H^+^T dH^T r`` (the derivative of a
        projector of constant rank), and H is linear in R: ``dH_k = H([e_k]x R)``.
        """
        n, q = len(Rs), self.q
        U, s, Vt = np.linalg.svd(self.H(Rs), full_matrices=False)
        Uq, sq, Vq = U[:, :, :q], s[:, :q], np.swapaxes(Vt[:, :q], 1, 2)   # Vq (n, 4, q)
        Wy = Y @ W.T                                                     # (n, r)
        c = np.einsum("nrq,nr->nq", Uq, Wy)
        r = Wy - np.einsum("nrq,nq->nr", Uq, c)
        v = np.einsum("niq,nq->ni", Vq, c / sq)                          # H^+ W y
        dH = self.H((plucker.skew(np.eye(3))[None] @ Rs[:, None]).reshape(3 * n, 3, 3))
        dH = dH.reshape(n, 3, -1, 4)                                     # (n, 3, r, 4)
        dHv = np.einsum("nkri,ni->nkr", dH, v)
        first = dHv - np.einsum("nkq,nrq->nkr", np.einsum("nkr,nrq->nkq", dHv, Uq), Uq)
        back = np.einsum("nkri,nr->nki", dH, r) @ Vq / sq[:, None, :]     # H^+^T dH^T r
        second = np.einsum("nkq,nrq->nkr", back, Uq)
        D_y = W[None] - Uq @ np.einsum("nrq,rm->nqm", Uq, W)
        return r, -np.swapaxes(first + second, 1, 2), D_y


def _misfit(Uq: np.ndarray, W: np.ndarray):
    """f (n,) and the best unit y (n, m) of each rotation from its basis Uq (n, r, q) of H(R):
    ``f^2 = lambda_min(W^T (I - P) W)``."""
    perp = W[None] - Uq @ np.einsum("nrq,rm->nqm", Uq, W)
    gram = np.einsum("nrm,nrp->nmp", perp, perp)
    vals, vecs = np.linalg.eigh(gram)
    return np.sqrt(np.maximum(vals[:, 0], 0.0)), vecs[:, :, 0]


@lru_cache(maxsize=8)
def _structure(emap: EssentialMap) -> _Structure:
    """The :class:`_Structure` of ``emap`` (hashed by identity: :func:`essential.factor_map`
    gives one object per class pair), so that every extraction of a class pair shares its
    grid bases (1.2 MB each): the candidate spaces of one linear estimate, the candidate
    class pairs of model selection, the fits of the robust stage, the pairs of a batch."""
    return _Structure(emap)


def _polish(struct: _Structure, W: np.ndarray, R0: np.ndarray, y0: np.ndarray,
            max_nfev: int | None = None):
    """:func:`_polishes` of one start: (R, y, misfit, Jacobian)."""
    return _polishes(struct, W, np.asarray(R0, float)[None],
                     np.asarray(y0, float).reshape(1, -1), max_nfev)[0]


def _polishes(struct: _Structure, W: np.ndarray, R0s: np.ndarray, Y0: np.ndarray,
              max_nfev: int | None = None) -> list:
    """Levenberg-Marquardt on (rotation, y) from each start R0s (n, 3, 3), Y0 (n, m), all at
    once: per start the polished R (3, 3), unit y (m,), misfit and the Jacobian (rows r
    [+ 1], columns 3 [+ m]) at the polished point.

    The unknowns are a rotation ``exp([w]x) R`` about the current R (w = 0 at every step, so
    the rotation columns of the Jacobian are :meth:`_Structure.residual_jacobians`' D_w) and,
    for m > 1, y with the extra residual ``y . y - 1``. Each evaluation takes the residual
    and its Jacobian together (they share one SVD), so a trial step costs one evaluation;
    every start takes one trial a round until it converges (MINPACK's xtol, ftol, gtol:
    ``_TOL``) or has used ``max_nfev`` evaluations (default MINPACK's rule). The starts are
    independent: each ends as it would alone.
    """
    m = W.shape[1]
    R, Y = np.array(R0s, float), (np.array(Y0, float) if m > 1 else np.ones((len(R0s), 1)))
    budget = max_nfev or min(100 * (3 + (m if m > 1 else 0) + 1), _MAX_NFEV)
    r, J = _evaluate(struct, W, R, Y)
    mu, nu = np.full(len(R), np.nan), np.full(len(R), 2.0)
    active = np.ones(len(R), bool)
    for _ in range(budget - 1):
        i = np.flatnonzero(active)
        cost, g = np.einsum("nk,nk->n", r[i], r[i]), np.einsum("nkp,nk->np", J[i], r[i])
        A = np.swapaxes(J[i], 1, 2) @ J[i]
        d = np.diagonal(A, axis1=1, axis2=2)
        scale = np.sqrt(np.maximum(d, 1e-300))
        done = (cost == 0.0) | (np.max(np.abs(g) / (scale * np.sqrt(np.maximum(cost, 1e-300))
                                                     [:, None]), axis=1) <= _TOL)
        active[i[done]] = False
        i, cost, g, A, d = i[~done], cost[~done], g[~done], A[~done], d[~done]
        if len(i) == 0:
            break
        mu[i] = np.where(np.isnan(mu[i]), 1e-3, mu[i])
        step = _lm_steps(J[i], r[i], scale[~done], mu[i])
        R_new = rotations.exp(step[:, :3]) @ R[i]
        Y_new = Y[i] + step[:, 3:] if m > 1 else Y[i]
        r_new, J_new = _evaluate(struct, W, R_new, Y_new)
        cost_new = np.einsum("nk,nk->n", r_new, r_new)
        predicted = -(2.0 * np.einsum("np,np->n", g, step)
                      + np.einsum("np,npq,nq->n", step, A, step))
        ok = cost_new < cost
        R[i[ok]], Y[i[ok]], r[i[ok]], J[i[ok]] = R_new[ok], Y_new[ok], r_new[ok], J_new[ok]
        rho = (cost - cost_new) / np.maximum(predicted, 1e-300)
        mu[i] = np.where(ok, mu[i] * np.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3),
                         mu[i] * nu[i])
        nu[i] = np.where(ok, 2.0, 2.0 * nu[i])
        flat = ok & (cost - cost_new <= _TOL * cost) & (predicted <= _TOL * cost)
        sq = step * step
        tiny = (sq[:, :3].sum(axis=1) <= _TOL ** 2) & (
            sq[:, 3:].sum(axis=1) <= _TOL ** 2 * np.einsum("nm,nm->n", Y[i], Y[i]))
        active[i[flat | tiny]] = False
    if m > 1:
        Y = Y / np.linalg.norm(Y, axis=1, keepdims=True)
    f = np.linalg.norm(struct.residuals(R, W, Y), axis=1)
    return [(R[k], Y[k], float(f[k]), J[k]) for k in range(len(R))]


def _lm_steps(J: np.ndarray, r: np.ndarray, scale: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Levenberg-Marquardt steps (n, p) for Jacobians J (n, k, p), residuals r (n, k), column
    norms ``scale`` (n, p) and damping mu (n,): ``min |J p + r|^2 + mu |scale * p|^2``, by the
    SVD of the column-scaled J. Directions whose singular value is at most ``_RANK_TOL`` of the
    largest (those :func:`_verdict` calls undetermined, e.g. the rotation family of two
    central_infinite views) get no step: rounding cannot walk the pose along them.
    """
    U, s, Vt = np.linalg.svd(J / scale[:, None, :], full_matrices=False)
    kept = s > _RANK_TOL * s[:, :1]
    gain = np.where(kept, s / (s ** 2 + mu[:, None]), 0.0)
    return -np.einsum("nqp,nq->np", Vt, gain * np.einsum("nkq,nk->nq", U, r)) / scale


def _evaluate(struct: _Structure, W: np.ndarray, Rs: np.ndarray, Y: np.ndarray):
    """The polish's residuals and Jacobians at rotations Rs (n, 3, 3) and Y (n, m):
    ``(I - P(R)) W y`` and, for m > 1, the norm constraint ``y . y - 1`` appended (n, k); the
    Jacobians (n, k, 3 [+ m]) against the rotation ``exp([w]x) R`` at w = 0 and (m > 1) y."""
    r, D_w, D_y = struct.residual_jacobians(Rs, W, Y)
    if W.shape[1] == 1:
        return r, D_w
    n, k, m = r.shape[0], r.shape[1], Y.shape[1]
    J = np.zeros((n, k + 1, 3 + m))
    J[:, :-1, :3], J[:, :-1, 3:], J[:, -1, 3:] = D_w, D_y, 2.0 * Y
    return np.concatenate([r, np.einsum("nm,nm->n", Y, Y)[:, None] - 1.0], axis=1), J


def _rough_fronts(struct, W, rough: list, cheirality) -> np.ndarray:
    """Cheirality (n,) of roughly polished minima ``[(R, y, ...)]``, on a small sample, all at
    once (batched translations and depths; 1 without cheirality)."""
    if cheirality is None:
        return np.ones(len(rough))
    Rs, Y = np.stack([S[0] for S in rough]), np.stack([S[1] for S in rough])
    return cheirality.subset(_FRONT_SUBSAMPLE).fronts(Rs, struct.translations(Rs, W, Y))


def _score(solutions, struct, W, cheirality, unit, cache):
    """The solutions (R, y, misfit, jac) with their translations and cheirality, best first.

    Among those whose rays meet in front (share >= 0.5) the smallest misfit wins, and equally
    small misfits go to the larger share in front; when none meets in front (e.g. ray
    directions that carry no orientation), the smallest misfit. The spurious minima of rigs
    fit exactly yet meet at the camera centres, so under noise they out-fit the true pose:
    cheirality comes first.
    """
    rows = []
    for R, y, f, jac in solutions:
        key = id(R)
        if key not in cache:
            t, det_t, ev_t = _translation(struct, W, R, cheirality, unit)
            cache[key] = (_front(cheirality, R, t), t, det_t, ev_t)
        front, t, det_t, ev_t = cache[key]
        rows.append((front, -f, R, t, det_t, ev_t, jac))
    # In front only counts for minima that fit (a misfit of at most 10% of the estimate):
    # rays whose directions carry no orientation put even the true pose "behind".
    ok = [S for S in rows if S[0] >= 0.5 and -S[1] <= _FRONT_MISFIT] or rows
    best = max(S[1] for S in ok)
    tie = 2.0 * -best + 1e-10
    head = sorted((S for S in ok if -S[1] <= tie), key=lambda S: (S[0], S[1]), reverse=True)
    rest = sorted((S for S in rows if not any(S is H for H in head)),
                  key=lambda S: (S[0] >= 0.5, S[1]), reverse=True)
    return head + rest


def _starts(struct, W, R_init, cheirality=None):
    """The given initial rotations and the grid's distinct minima (best first), to polish.

    With ``cheirality``, the best grid rotations whose rough translation puts the rays in
    front come first: a rig's spurious minima (a continuum of rotations where every ray pair
    meets at a camera centre) fit the data exactly and would otherwise crowd them out.
    """
    inits = np.zeros((0, 3, 3)) if R_init is None else np.asarray(R_init, float).reshape(-1, 3, 3)
    grid = np.concatenate([inits, _grid()])
    f, Y = (np.concatenate(parts) for parts in zip(struct.misfit(inits, W),
                                                    struct.grid_misfit(W)))
    order = list(range(len(inits))) + list(np.argsort(f[len(inits):]) + len(inits))
    if cheirality is not None:
        head = order[len(inits):len(inits) + _FRONT_CHECKED]
        sample = cheirality.subset(_FRONT_SUBSAMPLE)
        fronts = sample.fronts(grid[head], struct.translations(grid[head], W, Y[head]))
        ok = dict(zip(head, fronts >= 0.5))
        order = order[:len(inits)] + sorted(head, key=lambda i: not ok[i]) \
            + order[len(inits) + _FRONT_CHECKED:]
    chosen = _distinct(grid, order[len(inits):], list(range(len(inits))),
                       len(inits) + _MAX_STARTS)
    return [(grid[i], Y[i]) for i in chosen]


# Candidates of the greedy choice of distinct starts whose angles are taken at once.
_DISTINCT_CHUNK = 64


def _distinct(Rs: np.ndarray, order, chosen: list, limit: int) -> list:
    """``chosen`` (indices into the rotations Rs (n, 3, 3)) and, greedily in ``order``, each
    rotation more than ``_DISTINCT_START`` from every one chosen before it, up to ``limit``
    in all. The angles are taken a chunk of candidates at a time (against those chosen and
    within the chunk), the greedy choice then runs on their verdicts."""
    chosen = list(chosen)
    order = np.asarray(order, dtype=int)
    for lo in range(0, len(order), _DISTINCT_CHUNK):
        if len(chosen) >= limit:
            break
        chunk = Rs[order[lo:lo + _DISTINCT_CHUNK]]
        far_old = np.all(rotations.angles(chunk[:, None], Rs[chosen][None]) > _DISTINCT_START,
                         axis=1)
        far_new = rotations.angles(chunk[:, None], chunk[None]) > _DISTINCT_START
        picked = []
        for a in np.flatnonzero(far_old):
            if len(chosen) + len(picked) >= limit:
                break
            if far_new[a, picked].all():
                picked.append(a)
        chosen += [int(order[lo + a]) for a in picked]
    return chosen


def _tau_over_lambda(x: np.ndarray) -> np.ndarray:
    """``t = tau / lambda`` of solutions ``x = (tau, lambda)`` (..., 4), or the unit direction
    of tau where lambda vanishes (``|lambda| <= 1e-9 |x|``): (..., 3)."""
    lam = x[..., 3]
    finite = np.abs(lam) > 1e-9 * np.linalg.norm(x, axis=-1)
    scale = np.where(finite, lam, np.maximum(np.linalg.norm(x[..., :3], axis=-1), 1e-300))
    return x[..., :3] / scale[..., None]


class Cheirality:
    """Depths of the point where each pair of rays meets, along both rays, under a pose.

    Parameters
    ----------
    L1, L2 : ndarray, shape (N, 6)
        The rays of view 1 and view 2 (in the frames the poses relate, unit directions).
    o1, o2 : ndarray, shape (N, 3)
        Where each ray is observed from (its origin; a central camera's centre).
    slack1, slack2 : float or None
        For a view whose points are derived (Plücker input, ``RaySet.points_derived``, other
        than a central view's centre): the depth behind them beyond which a point is behind
        the camera (``RaySet.front_slack``, normalised units); None for observation points.
    """

    def __init__(self, L1, o1, L2, o2, slack1=None, slack2=None):
        self.L1, self.o1, self.L2, self.o2 = L1, o1, L2, o2
        self.slack1, self.slack2 = slack1, slack2

    def meeting(self, R, t):
        """Ray 1 moved into view 2 by the poses ``X_2 = R X_1 + t`` (R (3, 3) or (H, 3, 3),
        t (3,) or (H, 3)), its origins there, and the closest points of the two rays:
        (L1 (..., N, 6), o1 (..., N, 3), p1 (..., N, 3), p2 (..., N, 3))."""
        R, t = np.asarray(R, dtype=float), np.asarray(t, dtype=float)
        L1 = plucker.transform(self.L1, R, t)
        o1 = self.o1 @ np.swapaxes(R, -1, -2) + (t if R.ndim == 2 else t[..., None, :])
        p1, p2 = plucker.closest_points(L1, self.L2)
        return L1, o1, p1, p2

    def depths(self, R, t):
        """(..., N), (..., N): signed distances along ray 1 and ray 2 from their origins to
        their closest points, for the poses of :meth:`meeting`."""
        L1, o1, p1, p2 = self.meeting(R, t)
        return (np.einsum("...ij,...ij->...i", p1 - o1, L1[..., :3]),
                np.einsum("...ij,...ij->...i", p2 - self.o2, self.L2[:, :3]))

    def subset(self, n: int) -> "Cheirality":
        """The first n correspondences (the caller's sample is already random)."""
        return Cheirality(self.L1[:n], self.o1[:n], self.L2[:n], self.o2[:n], self.slack1,
                          self.slack2)

    def front(self, R, t) -> float:
        """The share of correspondences meeting in front of both origins, by the ray layer's
        one test (:func:`raypairs.in_front_depths`, at ``FRONT_EPS`` of the normalised unit
        length). Meeting at an origin (depth ~0) is not in front: the identity motion of a
        locally-central rig makes every pair of rays meet at its camera's centre. Derived
        points count as in front unless the point is behind them by more than their slack."""
        return float(self.fronts(R, t))

    def fronts(self, R, t) -> np.ndarray:
        """:meth:`front` of the poses R (..., 3, 3), t (..., 3): shape (...)."""
        d1, d2 = self.depths(R, t)
        return np.mean(raypairs.in_front_depths(d1, d2, raypairs.FRONT_EPS, self.slack1,
                                                self.slack2), axis=-1)


def _front(cheirality, R, t) -> float:
    return cheirality.front(R, t) if cheirality is not None else 1.0


def _translation(struct: _Structure, W: np.ndarray, R: np.ndarray, cheirality, unit: float):
    """t for R from the null space of ``H = [J, c, -W]`` (unknowns tau, lambda, y), and what
    of it is determined.

    Each null vector with lambda != 0 is a translation ``tau / lambda`` that fits as well: one
    null vector, one t. More make a family, an affine subspace of translations. A line along
    which every depth scales linearly to zero at one member is a free *scale*: that member is
    the degenerate configuration (the two centres of central views coincide; a locally-central
    rig does not move) and the reported member is at unit baseline (``unit``) from it, on the
    side cheirality prefers. Any other family leaves the translation undetermined along its
    directions (e.g. along the viewing direction of an orthographic view).
    """
    if struct.q < 4:
        return _central_translation(struct, W, R, cheirality, unit)
    H = np.concatenate([struct.H(R[None])[0], -W], axis=1)  # (r, 4 + m)
    _, s, Vt = np.linalg.svd(H)
    s_full = np.concatenate([s, np.zeros(H.shape[1] - len(s))])
    tol = max(_RANK_TOL * s_full[0], 10.0 * s_full[-1])
    Z = Vt[s_full <= tol].T if np.any(s_full <= tol) else Vt[-1:].T  # (4 + m, d)
    TL = Z[:4]
    st = np.linalg.svd(TL, compute_uv=False)
    rank_h = int(np.count_nonzero(st > 1e-6 * max(st[0], 1e-300)))
    # A member of the family: the null vector with the largest lambda.
    zb = Z[:, np.argmax(np.abs(Z[3]))]
    evidence = {"singular_values": s_full.tolist(), "null_dim": int(Z.shape[1])}
    if abs(zb[3]) <= 1e-9 * np.linalg.norm(zb):
        return np.zeros(3), {"translation": False, "scale": False}, evidence
    p = zb[:3] / zb[3]
    if rank_h <= 1:
        return p, {"translation": True, "scale": True}, evidence
    # Directions of the family: tau_i - lambda_i p is a translation direction for each vector.
    Ud, sd, _ = np.linalg.svd(TL[:3] - np.outer(p, TL[3]))
    dirs = Ud[:, :rank_h - 1]
    if rank_h == 2 and cheirality is not None:
        d = dirs[:, 0]
        da, db = (np.concatenate(x) for x in (cheirality.depths(R, p), cheirality.depths(R, p + d)))
        slope = db - da
        gamma = -float(slope @ da) / max(float(slope @ slope), 1e-300)
        rel = np.linalg.norm(da + gamma * slope) / max(np.linalg.norm(da), np.linalg.norm(db),
                                                       1e-300)
        evidence["scale_line_misfit"] = float(rel)
        if rel < _SCALE_LINE:
            t0 = p + gamma * d
            t = max((t0 + unit * d, t0 - unit * d), key=lambda x: cheirality.front(R, x))
            return t, {"translation": True, "scale": False}, evidence
    evidence["free_directions"] = dirs.T.tolist()
    # With a free direction, the length of t is not fixed either.
    return p, {"translation": False, "scale": False}, evidence


def _central_translation(struct: _Structure, W: np.ndarray, R: np.ndarray, cheirality,
                         unit: float):
    """t for R when the structured matrix does not depend on lambda (two central views,
    ``c(R) = 0``: E = -[t]x R is linear in t alone, so no length of t is fixed).

    The null space of ``[J, -W]`` (unknowns tau, y) gives the direction of t; it is reported
    at length ``unit`` on the side cheirality prefers, ``"scale": false`` always, and the
    direction is determined only when that null space is one-dimensional.
    """
    H = np.concatenate([struct.H(R[None])[0][:, :3], -W], axis=1)  # (r, 3 + m)
    _, s, Vt = np.linalg.svd(H)
    s_full = np.concatenate([s, np.zeros(H.shape[1] - len(s))])
    tol = max(_RANK_TOL * s_full[0], 10.0 * s_full[-1])
    Z = Vt[s_full <= tol].T if np.any(s_full <= tol) else Vt[-1:].T  # (3 + m, d)
    st = np.linalg.svd(Z[:3], compute_uv=False)
    rank_t = int(np.count_nonzero(st > 1e-6 * max(st[0], 1e-300)))
    evidence = {"singular_values": s_full.tolist(), "null_dim": int(Z.shape[1]),
                "scale_free": True}
    tau = Z[:3, np.argmax(np.linalg.norm(Z[:3], axis=0))]
    norm = float(np.linalg.norm(tau))
    if norm <= 1e-12:
        return np.zeros(3), {"translation": False, "scale": False}, evidence
    t = unit * tau / norm
    if cheirality is not None:
        t = max((t, -t), key=lambda x: cheirality.front(R, x))
    return t, {"translation": rank_t == 1, "scale": False}, evidence


def extract(emap: EssentialMap, W: np.ndarray, cheirality: Cheirality | None = None,
            R_init=None, unit: float = 1.0, search: bool = True) -> Extraction:
    """The pose nearest the estimated reduced matrix (or subspace of them) ``span(W)``.

    Parameters
    ----------
    emap : EssentialMap
        The factored map v -> E of the two (normalised) classes.
    W : ndarray, shape (r, m)
        Orthonormal basis of the estimated solutions, in M's range coordinates (m = 1: the
        estimated matrix itself).
    cheirality : Cheirality, optional
        The rays in the normalised frames: breaks ties between equally good minima (rays must
        meet in front of both views) and tells a free scale from a free translation.
    R_init : ndarray, shape (3, 3) or (n, 3, 3), optional
        Extra starting rotations (normalised frames), e.g. a robust stage's hypothesis.
    unit : float
        The length of the baseline reported when the scale is free (normalised units).
    search : bool
        Search the rotation grid besides ``R_init``; False polishes from ``R_init`` only (a
        robust stage refitting a hypothesis it trusts), much faster.

    Returns
    -------
    Extraction
    """
    W = np.asarray(W, dtype=float).reshape(emap.rank, -1)
    struct = _structure(emap)
    if not emap.rotation_visible and W.shape[1] == 1:
        return _extract_central(emap, struct, W, cheirality, unit)
    starts = _extraction_starts(emap, struct, W, cheirality, R_init, search)
    solutions, scored = _polish_starts(struct, W, starts, cheirality, unit)
    return _verdict(solutions, scored)


def _extraction_starts(emap: EssentialMap, struct: _Structure, W: np.ndarray, cheirality,
                       R_init, search: bool) -> list:
    """The starts ``[(R0 (3, 3), y0 (m,))]`` of the polish, normalised frames, best first.

    Where E sees all of R (its block in v is untouched by M's null space), the minimum-norm
    pose vector holds lambda R itself: the nearest rotation (section 6.5) is the only start.
    Without ``search``, the given ``R_init``; elsewhere the given ones and the grid's
    distinct minima (:func:`_starts`).
    """
    starts = None
    if W.shape[1] == 1 and R_init is None and np.abs(emap.null[9:]).max(initial=0.0) < 1e-12:
        starts = [(rotations.nearest((np.linalg.pinv(emap.Mw) @ W[:, 0])[9:].reshape(3, 3)),
                   np.ones(1))]
    if starts is None and not search and R_init is not None:
        starts = [(R0, np.ones(W.shape[1]) / np.sqrt(W.shape[1]))
                  for R0 in np.asarray(R_init, float).reshape(-1, 3, 3)]
    starts = starts or _starts(struct, W, R_init, cheirality)
    if W.shape[1] > 3:
        # A large solution space (a model far more general than the data): its minima form
        # continua; a few starts say as much as many.
        starts = starts[:_N_POLISH]
    return starts


def _polish_starts(struct: _Structure, W: np.ndarray, starts: list, cheirality, unit: float):
    """(solutions, scored): the distinct polished minima ``(R, y, misfit, jac)`` by misfit,
    and the same scored by :func:`_score` (with t, cheirality; best first).

    The starts go in batches of ``_N_POLISH``: a few steps from each (the first batch's
    polished alone, the others' together when it does not settle the search), then to
    convergence from those that lead, until an equally good minimum has its rays meeting in
    front (the spurious minima of rigs, where rays meet at the camera centres, fit as well as
    the true one and are told apart only by cheirality).
    """
    solutions, scored, lead, scored_cache, roughs = [], [], np.inf, {}, []
    for first in range(0, len(starts), _N_POLISH):
        if first >= len(roughs):
            # The first batch alone (it often settles the search), then all the rest at once.
            span = starts[first:first + _N_POLISH] if first == 0 else starts[first:]
            roughs += _polishes(struct, W, np.stack([R0 for R0, _ in span]),
                                np.stack([y0 for _, y0 in span]), max_nfev=_ROUGH_NFEV)
        rough = roughs[first:first + _N_POLISH]
        # Rough poses whose rays meet in front lead, then the smallest misfits (see _score).
        front_ok = list(_rough_fronts(struct, W, rough, cheirality) >= 0.5)
        lead = min([lead] + [S[2] for S, ok in zip(rough, front_ok) if ok or
                             cheirality is None])
        order = sorted(range(len(rough)), key=lambda i: (not front_ok[i], rough[i][2]))
        leaders = [rough[i] for i in order[:_N_FULL]
                   if not (rough[i][2] > 10.0 * lead + 1e-8 and not front_ok[i])
                   and not any(rotations.angle(rough[i][0], S[0]) < 1e-3 for S in solutions)]
        full = _polishes(struct, W, np.stack([S[0] for S in leaders]),
                         np.stack([S[1] for S in leaders])) if leaders else []
        for (R0, _, _, _), (R, y, f, jac) in zip(leaders, full):
            # (A leader near the one polished before it is not kept: as polished one by one.)
            if any(rotations.angle(R0, S[0]) < 1e-3 for S in solutions):
                continue
            if not any(rotations.angle(R, S[0]) < _SAME_SOLUTION for S in solutions):
                solutions.append((R, y, f, jac))
        solutions.sort(key=lambda S: S[2])
        scored = _score(solutions, struct, W, cheirality, unit, scored_cache)
        if scored[0][0] >= _IN_FRONT:
            break
    return solutions, scored


def _verdict(solutions: list, scored: list) -> Extraction:
    """The best scored minimum as an :class:`Extraction`, with what is determined: R unless
    an equally good minimum that cheirality cannot tell apart turns it, or the Jacobian of the
    polished misfit has a null direction that turns it; t and its length as
    :func:`_translation` found them."""
    score, neg_f, R, t, det_t, ev_t, jac = scored[0]
    # Equally good minima that cheirality cannot tell apart leave R ambiguous.
    tie = 2.0 * -neg_f + 1e-10
    rivals = [S for S in scored[1:] if -S[1] <= tie and S[0] >= score - 0.02
              and rotations.angle(S[2], R) > 1e-3]
    ties = [S for S in scored if -S[1] <= tie]

    # R is free along the Jacobian's null directions that turn it (not those that only mix
    # the candidate solutions y).
    _, sj, Vj = np.linalg.svd(jac)
    sj_full = np.concatenate([sj, np.zeros(jac.shape[1] - len(sj))])
    null_j = Vj[sj_full <= _RANK_TOL * max(sj_full[0], 1e-300)]
    rotation = not rivals and not any(np.linalg.norm(v[:3]) > 0.1 for v in null_j)
    determined = {"rotation": bool(rotation), "translation": bool(det_t["translation"]),
                  "scale": bool(det_t["scale"])}
    evidence = {"misfit": float(-neg_f), "jacobian_singular_values": sj.tolist(),
                "translation_system": ev_t, "minima": len(solutions),
                "equal_minima": len(ties), "in_front": float(score),
                "ambiguous_rotations": len(rivals)}
    return Extraction(R, t, determined, float(-neg_f), evidence)


def _extract_central(emap: EssentialMap, struct: _Structure, W: np.ndarray, cheirality, unit):
    """Two central views: E = -[t]x R up to scale; the classic SVD decomposition."""
    R_a, R_b, t_dir, s = minimal.essential_decomposition((emap.U @ W[:, 0]).reshape(3, 3))
    candidates = []
    for R in (R_a, R_b):
        for t in (unit * t_dir, -unit * t_dir):
            candidates.append((_front(cheirality, R, t), R, t))
    candidates.sort(key=lambda C: C[0], reverse=True)
    score, R, t = candidates[0]
    f = np.linalg.norm(struct.residual(R, W, np.ones(1)))
    rivals = [C for C in candidates[1:] if C[0] >= score - 0.02]
    return Extraction(R, t, {"rotation": not rivals, "translation": not rivals, "scale": False},
                      float(f), {"misfit": float(f), "essential_singular_values": s.tolist(),
                                 "in_front": float(score), "equal_minima": 4,
                                 "ambiguous_rotations": len(rivals)})
