"""Robust pose estimation: LO-RANSAC with MSAC scoring over the generalized eigensolver.

Algorithm
---------
Hypotheses come in batches: ``batch_size`` random 8-ray samples (:data:`minimal.SAMPLE_SIZE`)
are solved at once by :func:`minimal.solve` (batched numpy, no Python loop over samples or
rays), every candidate pose is scored on every correspondence at once with the MSAC score
``sum_i min(r_i^2, threshold^2)`` (lower is better), and the best is kept. Each time the best
improves, local optimisation (LO) refines it by a few Gauss-Newton steps of
:func:`refine.refine` on (up to ``LO_MAX_RAYS`` of) its inliers and re-scores, twice. Sampling
stops when ``k >= log(1 - confidence) / log(1 - w^8)`` samples have been drawn, w being the
best inlier share so far (the chance of having missed an all-inlier sample is below
``1 - confidence``), or at ``max_iterations``.

Residual and threshold: ``threshold`` (file units) bounds the ray-to-ray distance after
moving ray 1 into view 2 (CONVENTIONS' ``"distance"``); ``threshold_deg`` (degrees) bounds
``r_i / sqrt(2)`` of :mod:`refine` (the RMS over both rays of their angle to the optimal
point). Both views central in frames with the centre at the origin (every moment 0): t is a
unit vector.

Cheirality: a correspondence whose meeting point (the feet of the common perpendicular) lies
behind the origin of either directed ray counts as an outlier. This picks the right one of
the four (R, +-t) candidates of central views, and it rejects a degenerate family of
hypotheses: for rays whose directions are all nearly parallel to one plane (axial_infinite,
x_slit_infinite, push-brooms), a huge translation within that plane makes every pair of rays
meet far away at a tiny angle. It assumes ray directions point from the camera into the
scene and origins lie on the camera side (as every physical model and the simulator give
them); pass ``cheirality=False`` for rays given as undirected lines.

Large N: with more than :data:`SCORE_ROWS` correspondences, hypotheses are scored (and
locally optimised, and the stopping rule's inlier share counted) on a seeded uniform sample
of ``SCORE_ROWS`` of them, which estimates an inlier share to about ``1 / sqrt(SCORE_ROWS)``;
only the final inlier mask and score are computed on all rows (``scored_on`` in the JSON says
how many rows the hypotheses were scored on).

Everything is seeded: ``numpy.random.default_rng(seed)`` draws the samples, so the same
input and seed give the same output bit for bit on one machine and configuration (the same
library versions and BLAS thread count: those change the last bits; see the README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import minimal
from .plucker import skew
from .blas import single_threaded_blas
from .errors import DegenerateError, InputError
from .rays import CorrespondenceSet, Pose, RaySet, front_slack
from .refine import (RayArrays, fit_mixture, mixture_loss, ray_residuals, refine,
                     residual_jacobian)
from .serialize import mask_json

#: Default angular threshold when none is given (degrees): about 3 sigma for 1 px of noise
#: at a focal length of 500 px.
DEFAULT_THRESHOLD_DEG = 0.35

#: Local optimisation refines on at most this many inliers (a random subset beyond).
LO_MAX_RAYS = 2000

#: Correspondences of the preemptive probe set, and candidates per batch scored on all.
PROBE_SIZE = 256
FULL_SCORES = 8

#: Inlier share of the best hypothesis beyond which non-central samples no longer start from
#: the direction-only essential matrix's rotations (only from the identity and the best).
ESSENTIAL_STARTS_UNTIL = 0.25

#: Distinct hypotheses kept (and locally optimised at the end).
POOL_SIZE = 3

# Hypotheses whose rotations differ by less than ~0.8 deg are the same for the pool.
_SAME_ROTATION_COS = np.cos(np.radians(0.8))

# Depths below this share of the rays' size count as at the origin, not in front.
_FRONT_EPS = 1e-6

#: Above this many correspondences, hypotheses are scored on a seeded sample of this many
#: (module docstring); the final inliers are always judged on all rows.
SCORE_ROWS = 20_000

# Residual evaluations per scoring chunk (hypotheses x correspondences): bounds memory.
_CHUNK = 1_500_000


@dataclass(frozen=True, eq=False)
class RansacResult:
    """The result of :func:`ransac`.

    Attributes
    ----------
    pose : Pose
        The best hypothesis after local optimisation.
    inliers : ndarray of bool, shape (N,)
        Correspondences within the threshold of ``pose``.
    n_inliers : int
    iterations : int
        Minimal samples drawn.
    score : float
        MSAC score of ``pose`` (sum of truncated squared residuals).
    residual : str
        "angular" or "distance".
    threshold : float
        In the residual's unit: degrees (angular) or file units (distance).
    central : bool
        Both views central with the centre at the origin: t is a unit vector.
    lo_runs : int
        Local optimisations run.
    scored_on : int
        Correspondences the hypotheses were scored on (all, or ``SCORE_ROWS``).
    """

    pose: Pose
    inliers: np.ndarray
    n_inliers: int
    iterations: int
    score: float
    residual: str
    threshold: float
    central: bool
    lo_runs: int
    scored_on: int = 0

    def to_json(self, with_mask: bool = True) -> dict:
        out = {"n_inliers": self.n_inliers, "iterations": self.iterations,
               "score": self.score, "residual": self.residual,
               ("threshold_deg" if self.residual == "angular" else "threshold"): self.threshold,
               "lo_runs": self.lo_runs, "scored_on": self.scored_on}
        if with_mask:
            out["inlier_mask"] = self.inliers.astype(int).tolist()
        return out


def _in_front(parts, rays) -> np.ndarray:
    """Meeting point strictly in front of both rays' origins. A point at an origin (depth
    ~0) is not in front: a motion that makes every pair of rays meet at a camera's centre
    (t = 0 with a rotation about a rig's axis) explains nothing."""
    eps = _FRONT_EPS * rays.size()
    # A view whose points are derived (Plücker input: RayArrays.q1, q2) votes only on points
    # clearly behind (rays.front_slack).
    s1, s2 = (eps if q is None else eps - front_slack(q) for q in (rays.q1, rays.q2))
    finite = (parts["lambda1"] > s1) & (parts["lambda2"] > s2)
    # A pair explained by the point at infinity is in front when the rays point alike.
    return finite | (parts["at_infinity"] & (parts["cosine"] > 0))


def _front_share(rays, R, t) -> np.ndarray:
    """Share of correspondences in front of both rays for each pose, (H,)."""
    _, parts = ray_residuals(rays, R, t, "distance", with_parts=True)
    return np.mean(_in_front(parts, rays), axis=-1)


def required_iterations(inlier_share: float, confidence: float,
                        sample_size: int = minimal.SAMPLE_SIZE) -> float:
    """Samples needed to draw one all-inlier sample with probability ``confidence``."""
    good = inlier_share ** sample_size
    if good >= 1.0:
        return 0.0
    if good <= 0.0:
        return math.inf
    return math.log(1.0 - confidence) / math.log1p(-good)


def _draw_samples(rng, n: int, count: int, size: int) -> np.ndarray:
    """``count`` samples of ``size`` distinct indices in [0, n), shape (count, size)."""
    idx = rng.integers(0, n, (count, size))
    while True:
        s = np.sort(idx, axis=1)
        bad = np.any(s[:, 1:] == s[:, :-1], axis=1)
        if not bad.any():
            return idx
        idx[bad] = rng.integers(0, n, (int(bad.sum()), size))


class _Scorer:
    """Residuals of many hypotheses on all correspondences, in memory-bounded chunks."""

    def __init__(self, rays: RayArrays, kind: str, threshold: float, cheirality: bool):
        self.rays, self.kind, self.cheirality = rays, kind, cheirality
        self.thr2 = threshold * threshold

    def residuals(self, R, t):
        """Absolute residuals (H, N) in the threshold's unit; behind a ray's origin = inf."""
        r, parts = ray_residuals(self.rays, R, t, self.kind, with_parts=True)
        r = np.abs(r)
        if self.kind == "angular":
            r = r / math.sqrt(2.0)
        if self.cheirality:
            r = np.where(_in_front(parts, self.rays), r, np.inf)
        return np.where(np.isfinite(r), r, np.inf)

    def scores(self, R, t):
        """MSAC scores (H,) and inlier counts (H,)."""
        H, N = len(R), len(self.rays)
        step = max(1, _CHUNK // max(N, 1))
        score = np.empty(H)
        count = np.empty(H, dtype=np.int64)
        for i in range(0, H, step):  # chunks of hypotheses, each vectorised over rays
            r2 = self.residuals(R[i:i + step], t[i:i + step]) ** 2
            score[i:i + step] = np.minimum(r2, self.thr2).sum(axis=1)
            count[i:i + step] = np.count_nonzero(r2 < self.thr2, axis=1)
        return score, count

    def inliers(self, pose: Pose):
        r = self.residuals(pose.R_2_1[None], pose.t_2_1[None])[0]
        return r * r < self.thr2, float(np.minimum(r * r, self.thr2).sum())


@single_threaded_blas
def ransac(corr: CorrespondenceSet, threshold: float | None = None,
           threshold_deg: float | None = None, confidence: float = 0.999,
           max_iterations: int = 10_000, seed: int = 0, batch_size: int = 128,
           local_optimization: bool = True, cheirality: bool = True,
           R_starts=None) -> RansacResult:
    """Robust relative pose from correspondences with outliers (module docstring).

    Parameters
    ----------
    corr : CorrespondenceSet
        N >= 8 correspondences, each view in its own frame.
    threshold : float, optional
        Inlier limit on the ray-to-ray distance, file units.
    threshold_deg : float, optional
        Inlier limit on the angular residual, degrees. Default :data:`DEFAULT_THRESHOLD_DEG`
        when neither is given. Give at most one.
    confidence : float in (0, 1)
        Adaptive stopping confidence.
    max_iterations : int
        Upper bound on minimal samples.
    seed : int
        Seeds the sampler.
    batch_size : int
        Samples solved and scored per batch.
    local_optimization : bool
        Run LO on each new best.
    cheirality : bool
        Count correspondences that meet behind a ray's origin as outliers (module docstring).
    R_starts : ndarray, shape (K, 3, 3), optional
        Extra starting rotations for every sample (e.g. a prior or a linear estimate).

    Returns
    -------
    RansacResult

    Raises
    ------
    InputError
        Fewer than 8 correspondences, both thresholds given, or bad parameters.
    """
    where = f"{corr.name}: " if corr.name else ""
    n = len(corr)
    m = minimal.SAMPLE_SIZE
    if n < m:
        raise InputError(f"{where}robust estimation needs at least {m} correspondences, got {n}")
    if threshold is not None and threshold_deg is not None:
        raise InputError(f"{where}give either a distance threshold or an angular one, not both")
    if not 0 < confidence < 1:
        raise InputError(f"{where}confidence must be in (0, 1), got {confidence}")
    if max_iterations < 1 or batch_size < 1:
        raise InputError(f"{where}max_iterations and batch_size must be >= 1")
    if threshold is None and threshold_deg is None:
        threshold_deg = DEFAULT_THRESHOLD_DEG
    value = threshold if threshold is not None else threshold_deg
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{where}the threshold must be a finite number > 0, got {value}")

    rays = RayArrays.from_correspondences(corr)
    central = rays.central()
    kind = "distance" if threshold is not None else "angular"
    thr = threshold if threshold is not None else math.radians(threshold_deg)
    full_scorer = _Scorer(rays, kind, thr, cheirality or central)
    # The solver sees moments in units of the scene size, for conditioning; t scales back.
    size = 1.0 if central else rays.size()
    L1 = np.concatenate([rays.a1, rays.b1 / size], axis=1)
    L2 = np.concatenate([rays.a2, rays.b2 / size], axis=1)
    extra = None if R_starts is None else np.asarray(R_starts, dtype=float).reshape(-1, 3, 3)

    rng = np.random.default_rng(seed)
    # Large N: hypotheses are scored on a seeded sample of the rows (module docstring).
    scored = rays
    if n > SCORE_ROWS:
        scored = rays.subset(np.sort(rng.choice(n, SCORE_ROWS, replace=False)))
        scorer = _Scorer(scored, kind, thr, cheirality or central)
    else:
        scorer = full_scorer
    n_scored = len(scored)
    # Preemptive scoring: every candidate is scored on a fixed random subset first, and only
    # the most promising few of each batch on all correspondences.
    probe = scorer if n_scored <= PROBE_SIZE else _Scorer(
        scored.subset(np.sort(rng.choice(n_scored, PROBE_SIZE, replace=False))), kind, thr,
        cheirality or central)
    pool = []                     # the best distinct hypotheses: (score, count, pose)
    best_count = 0
    drawn, lo_runs = 0, 0
    needed = math.inf
    while drawn < min(needed, max_iterations):
        count = int(min(batch_size, max_iterations - drawn))
        idx = _draw_samples(rng, n, count, m)
        starts = extra
        if pool:
            starts = pool[0][2].R_2_1[None] if starts is None else np.concatenate(
                [starts, pool[0][2].R_2_1[None]])
        # Once a hypothesis explains a good share (ESSENTIAL_STARTS_UNTIL), it is a better
        # start for non-central samples than the direction-only essential matrix's guesses.
        R, t, _ = minimal.solve(L1[idx], L2[idx], starts, central=central, best_only=False,
                                essential_starts=(best_count
                                                  < ESSENTIAL_STARTS_UNTIL * n_scored))
        R, t = R.reshape(-1, 3, 3), t.reshape(-1, 3) * size
        ok = np.all(np.isfinite(t), axis=1)
        drawn += count
        if not ok.any():
            continue
        R, t = R[ok], t[ok]
        if probe is not scorer:
            top = np.argsort(probe.scores(R, t)[0], kind="stable")[:FULL_SCORES]
            R, t = R[top], t[top]
        scores, counts = scorer.scores(R, t)
        for k in np.argsort(scores, kind="stable")[:POOL_SIZE]:
            if pool and len(pool) >= POOL_SIZE and scores[k] >= pool[-1][0]:
                break
            improves = not pool or scores[k] < pool[0][0]
            pose = Pose(R[k], t[k])
            entry = (float(scores[k]), int(counts[k]), pose)
            if improves and local_optimization and counts[k] >= m:
                entry = _local_optimization(scored, scorer, *entry, kind, rng)
                lo_runs += 1
            pool = _add_to_pool(pool, entry)
        best_count = pool[0][1] if pool else 0
        needed = required_iterations(best_count / n_scored, confidence)
    if not pool:
        raise InputError(f"{where}no finite pose from any of {drawn} samples")
    # The runners-up get their local optimisation too: on degenerate data (a locally central
    # rig above a plane) a spurious solution can score close to the true one until refined.
    if local_optimization:
        pool = [_local_optimization(scored, scorer, *e, kind, rng) if i else e
                for i, e in enumerate(pool)]
        lo_runs += len(pool) - 1
        pool.sort(key=lambda e: e[0])
    best_pose = pool[0][2]
    inliers, score = full_scorer.inliers(best_pose)
    return RansacResult(best_pose, inliers, int(inliers.sum()), drawn, score, kind,
                        float(value), central, lo_runs, n_scored)


def _add_to_pool(pool, entry):
    """Insert ``(score, count, pose)``, keeping the POOL_SIZE best with distinct rotations."""
    R = entry[2].R_2_1
    for i, (_, _, other) in enumerate(pool):
        cos = (np.trace(other.R_2_1.T @ R) - 1.0) / 2.0
        if cos > _SAME_ROTATION_COS:
            if entry[0] < pool[i][0]:
                pool = pool[:i] + pool[i + 1:]
                break
            return pool
    pool = sorted(pool + [entry], key=lambda e: e[0])
    return pool[:POOL_SIZE]


def _local_optimization(rays, scorer, score, count, pose, kind, rng, rounds: int = 2):
    """Refine the hypothesis on its inliers (Gauss-Newton, few steps) and re-score;
    ``(score, count, pose)`` in and out."""
    for _ in range(rounds):
        inl, _ = scorer.inliers(pose)
        idx = np.flatnonzero(inl)
        if len(idx) < minimal.SAMPLE_SIZE:
            break
        if len(idx) > LO_MAX_RAYS:
            idx = np.sort(rng.choice(idx, LO_MAX_RAYS, replace=False))
        try:
            new = refine(rays.subset(idx), pose, residual=kind, max_nfev=8).pose
        except InputError:
            break
        new_inl, new_score = scorer.inliers(new)
        if not new_score < score:
            break
        pose, score, count = new, new_score, int(new_inl.sum())
    return score, count, pose


def to_canonical(corr: CorrespondenceSet, fit1, fit2) -> CorrespondenceSet:
    """The correspondences in the canonical frames of two fitted classes.

    Rays of a central view are projected onto its class (through the centre: ``b = 0``), so
    that both views central means every moment is exactly 0 and the scale is fixed on the
    sphere; other views keep their rays and origins, moved rigidly.

    Parameters
    ----------
    corr : CorrespondenceSet
        View frames.
    fit1, fit2 : classes.ClassFit
        The classes of view 1 and view 2 (``R_c_v, t_c_v``: ``X_c = R_c_v X_v + t_c_v``).
    """
    views = []
    for rays, fit in ((corr.view1, fit1), (corr.view2, fit2)):
        moved = rays.transformed(fit.R_c_v, fit.t_c_v)
        if fit.name == "central":
            L = moved.plucker.copy()
            L[:, 3:] = 0.0
            moved = RaySet.from_plucker(L, rays.camera, derived=False)  # the centre
        views.append(moved)
    truth = None
    if corr.truth is not None:
        truth = Pose(*canonical_pose(corr.truth.R_2_1, corr.truth.t_2_1, fit1, fit2))
    return CorrespondenceSet(views[0], views[1], truth, corr.name)


def canonical_pose(R_2_1, t_2_1, fit1, fit2):
    """``(R_c, t_c)`` with ``X_c2 = R_c X_c1 + t_c`` from the view-frame pose."""
    R_c = fit2.R_c_v @ R_2_1 @ fit1.R_c_v.T
    return R_c, fit2.R_c_v @ t_2_1 + fit2.t_c_v - R_c @ fit1.t_c_v


def view_pose(R_c, t_c, fit1, fit2) -> Pose:
    """The view-frame pose ``X_2 = R X_1 + t`` from the canonical one (inverse of
    :func:`canonical_pose`): ``R = R2^T R_c R1``, ``t = R2^T (t_c + R_c t1 - t2)``."""
    R = fit2.R_c_v.T @ R_c @ fit1.R_c_v
    return Pose(R, fit2.R_c_v.T @ (t_c + R_c @ fit1.t_c_v - fit2.t_c_v))


#: A distinct solution whose cost is within this factor of the best's fits as well.
AMBIGUITY_RATIO = 1.5
# Costs below this per correspondence are rounding noise (0.5 r^2, radians^2).
_COST_FLOOR = 1e-24

#: Candidates of :func:`solve_global` refined geometrically (the distinct ones with the
#: smallest algebraic cost).
GLOBAL_CANDIDATES = 6
#: The multi-start search of :func:`solve_global` runs on a seeded sample of this many
#: correspondences (48 eigensolver starts and up to 6 refinements on all of 160,000 inliers
#: took 24 s); only the chosen solutions are then refined on every correspondence.
GLOBAL_SEARCH_ROWS = 5000


def global_starts(R_extra=None) -> np.ndarray:
    """Starting rotations that cover SO(3): the 24 rotations of the cube, each also turned
    by 45 degrees about (1, 1, 1), plus any given, shape (K, 3, 3)."""
    from scipy.spatial.transform import Rotation

    cube = Rotation.create_group("O")
    turn = Rotation.from_rotvec(np.radians(45.0) * np.ones(3) / np.sqrt(3.0))
    starts = [cube.as_matrix(), (cube * turn).as_matrix()]
    if R_extra is not None:
        starts.append(np.asarray(R_extra, dtype=float).reshape(-1, 3, 3))
    return np.concatenate(starts)


@single_threaded_blas
def solve_global(corr: CorrespondenceSet, R_extra=None, residual: str = "angular",
                 cheirality: bool = True):
    """The pose from all correspondences (assumed inliers) without a linear estimate.

    For data whose linear system is rank-deficient although the pose is unique (a rig whose
    correspondences are all within one camera, or all across cameras, above a plane): the
    generalized eigensolver runs on every correspondence at once from 48 rotations spread over
    SO(3) (plus ``R_extra``), the distinct solutions with the smallest algebraic cost are
    refined on the geometric error (:func:`refine.refine`), and the one with the smallest
    cost among those with most correspondences in front of both rays wins. Beyond
    :data:`GLOBAL_SEARCH_ROWS` correspondences that search runs on a seeded sample and the
    winners are refined on all. What the data determine is then read off the refined
    Jacobian.

    Parameters
    ----------
    corr : CorrespondenceSet
        N >= 8 correspondences.
    R_extra : ndarray, shape (K, 3, 3), optional
        More starting rotations (a linear estimate's, a prior).
    residual : {"angular", "distance"}
    cheirality : bool
        Prefer solutions that put the meeting points in front of the rays (module docstring).

    Returns
    -------
    GlobalSolution
        The winner with its determinacy evidence, and any distinct solution that fits as
        well.
    """
    where = f"{corr.name}: " if corr.name else ""
    if len(corr) < minimal.SAMPLE_SIZE:
        raise InputError(f"{where}the nonlinear solve needs at least {minimal.SAMPLE_SIZE} "
                         f"correspondences, got {len(corr)}")
    all_rays = RayArrays.from_correspondences(corr)
    if len(corr) > GLOBAL_SEARCH_ROWS:
        rays = all_rays.subset(np.sort(np.random.default_rng(0).choice(
            len(corr), GLOBAL_SEARCH_ROWS, replace=False)))
    else:
        rays = all_rays
    central = rays.central()
    size = 1.0 if central else rays.size()
    L1 = np.concatenate([rays.a1, rays.b1 / size], axis=1)[None]
    L2 = np.concatenate([rays.a2, rays.b2 / size], axis=1)[None]
    R, t, lam = minimal.solve(L1, L2, global_starts(R_extra), central=central,
                              best_only=False)
    R, t, lam = R[0], t[0] * size, lam[0]
    finite = np.all(np.isfinite(t), axis=1)
    R, t, lam = R[finite], t[finite], lam[finite]
    # Candidates in order of the share of correspondences in front of both rays (spurious
    # exact solutions make every pair meet at a ray origin, e.g. t = 0 and a rotation about
    # a stereo rig's axis), then of algebraic cost.
    front = _front_share(rays, R, t) if (cheirality or central) else np.ones(len(R))
    chosen = []
    for k in np.lexsort((lam, -np.round(front, 2))):
        if any((np.trace(R[j].T @ R[k]) - 1) / 2 > _SAME_ROTATION_COS for j in chosen):
            continue
        chosen.append(k)
        if len(chosen) == GLOBAL_CANDIDATES:
            break
    if not chosen:
        raise InputError(f"{where}no finite pose from the nonlinear solve")
    solved = []
    for k in chosen:
        try:
            ref = refine(rays, Pose(R[k], t[k]), residual=residual)
        except InputError:
            continue
        share = float(_front_share(rays, ref.pose.R_2_1[None], ref.pose.t_2_1[None])[0])
        key = (-round(share, 2) if (cheirality or central) else 0.0, ref.cost_after)
        solved.append((key, ref))
    if not solved:
        raise InputError(f"{where}no finite pose from the nonlinear solve")
    solved.sort(key=lambda e: e[0])
    (front_key, cost), best = solved[0]
    # Other local minima that fit as well (within AMBIGUITY_RATIO of the cost, as many rays
    # in front, a distinct rotation): the data do not choose between them, e.g. the
    # two-fold ambiguity of central views of a plane.
    alternatives = []
    for (fk, c), ref in solved[1:]:
        if fk <= front_key + 0.01 and c <= AMBIGUITY_RATIO * cost + _COST_FLOOR * len(rays):
            if all((np.trace(a.pose.R_2_1.T @ ref.pose.R_2_1) - 1) / 2 <= _SAME_ROTATION_COS
                   for a in [best] + alternatives):
                alternatives.append(ref)
    if rays is not all_rays:
        best, *alternatives = [refine(all_rays, r.pose, residual=residual)
                               for r in [best] + alternatives]
    return GlobalSolution(best, alternatives)


@dataclass(frozen=True, eq=False)
class GlobalSolution:
    """The result of :func:`solve_global`.

    Attributes
    ----------
    refinement : refine.Refinement
        The best solution, with its Jacobian evidence (a continuum of solutions shows as a
        null space there).
    alternatives : list of refine.Refinement
        Distinct solutions that fit as well (a discrete ambiguity the Jacobian cannot show).
    """

    refinement: "object"
    alternatives: list

    @property
    def unique(self) -> bool:
        return not self.alternatives and self.refinement.null_space_dim == 0

    def to_json(self) -> dict:
        return {"unique": self.unique,
                "null_space_dim": self.refinement.null_space_dim,
                "alternatives": [{**a.pose.to_json(), "cost": a.cost_after,
                                  "rms": a.rms_after} for a in self.alternatives]}


# ---------------------------------------------------------------------------------------------
# The robust pipeline behind ``estimate(..., robust=..., refine=...)``
# ---------------------------------------------------------------------------------------------

#: Classes whose rays are all nearly parallel to one plane or to one direction: the angular
#: error has a degenerate valley there (a huge translation makes every pair meet far away at
#: a tiny angle), so RANSAC scores them by the ray-ray distance.
PLANE_PARALLEL_CLASSES = ("central_infinite", "axial_infinite", "x_slit_infinite")
# Confidence of the first, depth-scale pass of RANSAC for rays near one plane.
_DEPTH_PASS_CONFIDENCE = 0.95

#: Rays of other classes count as nearly parallel to a plane within this angle (degrees).
PLANE_PARALLEL_DEG = 2.0

#: The scene depth that turns an angular threshold into a distance one for rays near one
#: plane stays within these multiples of the rays' size (:meth:`refine.RayArrays.size`).
DEPTH_BOUNDS = (0.1, 20.0)

#: RANSAC found a good hypothesis when its inliers are at least this share of the
#: correspondences (and three minimal samples' worth): only otherwise does a rank-deficient
#: linear system send the pose to the 48-start nonlinear solve (:func:`solve_global`). Two
#: central views keep it (their rank deficiency is a planar scene's two-fold ambiguity,
#: which only the solve's alternatives show).
GOOD_SHARE = 0.2


def found_good_hypothesis(result: "RansacResult", n: int) -> bool:
    """Whether ``result`` explains enough of ``n`` correspondences to stand (GOOD_SHARE)."""
    return result.n_inliers >= max(3 * minimal.SAMPLE_SIZE, GOOD_SHARE * n)


@dataclass(frozen=True, eq=False)
class RobustEstimate:
    """The result of :func:`estimate_robust`, in the view frames.

    Attributes
    ----------
    pose : Pose
    determined : dict
        ``{"rotation", "translation", "scale"}`` from the refined Jacobian's null space (or
        the caller's linear verdict when nothing was refined).
    inliers : ndarray of bool, shape (N,)
        The correspondences used (all of them without ``robust``).
    ransac : RansacResult or None
    refinement : refine.Refinement or None
        Its covariance is in the canonical frames; ``std``/``covariance`` below are in the
        view frames.
    covariance : ndarray, shape (6, 6) or None
        Of ``(w, t)`` with ``R_true = exp([w]x) R`` in view 2's frame (radians) and t in file
        units, view frames.
    global_solution : GlobalSolution or None
        When the linear system was rank-deficient and the pose came from
        :func:`solve_global`.
    mixture : dict or None
        ``{"inlier_share", "sigma", "half_width"}`` of the final refinement's likelihood
        (``loss="auto"`` after RANSAC).
    notes : list of str
    """

    pose: Pose
    determined: dict
    inliers: np.ndarray
    ransac: RansacResult | None
    refinement: object
    covariance: np.ndarray | None
    global_solution: GlobalSolution | None
    mixture: dict | None
    notes: list
    precision: dict | None = None
    hypotheses: dict | None = None

    def to_json(self, with_mask: bool = True) -> dict:
        out = {"n_inliers": int(self.inliers.sum()), "n_correspondences": len(self.inliers)}
        if self.ransac is not None:
            out["robust"] = self.ransac.to_json(with_mask=False)
            if self.hypotheses is not None:
                out["robust"]["hypotheses"] = self.hypotheses["solver"]
                out["robust"]["hypotheses_choice"] = dict(self.hypotheses)
        if self.refinement is not None:
            ref = self.refinement.to_json()
            ref.pop("covariance")
            ref.pop("std")
            std = np.sqrt(np.maximum(np.diag(self.covariance), 0.0))
            ref["std"] = {"rotation_deg": np.degrees(std[:3]).tolist(), "t": std[3:].tolist(),
                          "frame": "view 2 (rotation vector of R_true R^T), file units"}
            ref["covariance"] = self.covariance.tolist()
            if self.mixture is not None:
                ref["mixture"] = dict(self.mixture)
            if self.precision is not None:
                ref["precision"] = dict(self.precision)
            out["refine"] = ref
        if self.global_solution is not None:
            out["nonlinear_solve"] = self.global_solution.to_json()
        if with_mask:   # a list of 0/1 up to 10,000 rows, the outliers' indices above
            out.update(mask_json(self.inliers))
        out["notes"] = list(self.notes)
        return out


def _view_covariance(cov_c, R_c, fit1, fit2):
    """Covariance of (w, t) moved from the canonical frames to the view frames."""
    R2t = fit2.R_c_v.T
    A = np.zeros((6, 6))
    A[:3, :3] = R2t
    A[3:, 3:] = R2t
    A[3:, :3] = -R2t @ skew(R_c @ fit1.t_c_v)
    return A @ cov_c @ A.T


def directions_near_plane(rays: RayArrays, angle_deg: float = PLANE_PARALLEL_DEG) -> bool:
    """True when the ray directions of each view lie within about ``angle_deg`` of one plane
    (the RMS sine to the best plane), whatever class the views were given."""
    def rms_sine(a):
        return math.sqrt(max(np.linalg.eigvalsh(a.T @ a / len(a))[0], 0.0))
    limit = math.sin(math.radians(angle_deg))
    return rms_sine(rays.a1) < limit and rms_sine(rays.a2) < limit


def _depth_scale(rays: RayArrays, pose: Pose) -> float:
    """Median distance from the ray origins to the meeting points under ``pose``."""
    _, parts = ray_residuals(rays, pose.R_2_1, pose.t_2_1, "distance", with_parts=True)
    depth = np.abs(np.concatenate([parts["lambda1"], parts["lambda2"]]))
    depth = depth[np.isfinite(depth)]
    return float(np.median(depth)) if len(depth) else rays.size()


def hypothesis_choice(fit1, fit2, inlier_share: float, confidence: float) -> dict:
    """Which minimal solver the classes' hypotheses come from, and why: the one that needs
    fewer samples for an all-inlier draw at ``inlier_share`` (:func:`required_iterations`).

    The candidates are the generalized eigensolver on 8 rays (:mod:`minimal`, valid for every
    class: it solves eq. 5 on the full E_n, with cheirality and the fixed thresholds keeping
    it off the plane-parallel classes' degenerate valley) and the reduced linear estimate at
    the class pair's own minimal count (Table 3: 17, 16, 14, 13, 11, 10, 8). Both draw 8 rays
    at best, so the eigensolver is chosen for every pair, the central pair included (a tie:
    the eigensolver's two-rotation search needs no decomposition of E).
    """
    from . import essential

    n_min = essential.factor_map(fit1.basis, fit2.basis).n_min
    share = min(max(inlier_share, 1e-9), 1.0)
    eig = required_iterations(share, confidence, minimal.SAMPLE_SIZE)
    lin = required_iterations(share, confidence, n_min)
    solver = "generalized_eigensolver_8" if eig <= lin else f"reduced_linear_{n_min}"
    return {"solver": solver, "inlier_share": share,
            "samples_needed": {"generalized_eigensolver_8": eig,
                               f"reduced_linear_{n_min}": lin}}


#: Default precision a part of the pose needs to count as determined (README, "determined"):
#: the largest rotation standard deviation about any axis (degrees), and the standard
#: deviation of t along t (the scale) and across it (the direction of the translation) as a
#: share of |t|. ``gencam estimate --max-rotation-std-deg / --max-t-std`` change them.
DETERMINED_BOUNDS = {"rotation_std_deg": 1.0, "t_std_relative": 0.2}


def precision_verdict(determined: dict, covariance, pose: Pose, bounds: dict | None = None,
                      c1=None, c2=None):
    """What the data determine *to a usable precision*: the algebra's verdict (the refined
    Jacobian's null space) and the refined covariance within ``bounds``.

    The translation is judged by the camera's displacement ``d = R c1 + t - c2`` (``c1``,
    ``c2``: the centroids of each view's ray origins, e.g. the centres of two pinholes; d is
    then the baseline between them), which unlike t does not depend on where the files put
    their frames: its standard deviation across d (the direction) and along d (the scale),
    as a share of |d|.

    Parameters
    ----------
    determined : dict
        ``{"rotation", "translation", "scale"}`` from the algebra.
    covariance : ndarray, shape (6, 6)
        Of ``(w, t)`` with ``R_true = exp([w]x) R`` (radians, file units), view frames.
    pose : Pose
        The estimate, view frames.
    bounds : dict, optional
        Overrides of :data:`DETERMINED_BOUNDS` (None values keep the default).
    c1, c2 : ndarray, shape (3,), optional
        The centroids in view 1's and view 2's frames (default the frames' origins).

    Returns
    -------
    (dict, dict)
        The verdict, and the evidence for the JSON (standard deviations and bounds).
    """
    b = {**DETERMINED_BOUNDS, **{k: v for k, v in (bounds or {}).items() if v is not None}}
    cov = np.asarray(covariance, dtype=float)
    c1 = np.zeros(3) if c1 is None else np.asarray(c1, dtype=float)
    c2 = np.zeros(3) if c2 is None else np.asarray(c2, dtype=float)
    rot_std = float(np.degrees(np.sqrt(max(np.max(np.diag(cov)[:3]), 0.0))))
    Rc1 = pose.R_2_1 @ c1
    d = Rc1 + pose.t_2_1 - c2
    J = np.hstack([-skew(Rc1), np.eye(3)])         # d(d) / d(w, t)
    C_d = J @ cov @ J.T
    d_norm = float(np.linalg.norm(d))
    u = d / d_norm if d_norm > 0 else np.zeros(3)
    along = float(np.sqrt(max(u @ C_d @ u, 0.0)))
    across = float(np.sqrt(max(np.trace(C_d) - u @ C_d @ u, 0.0)))
    limit = b["t_std_relative"] * d_norm
    finite = bool(np.all(np.isfinite(cov)))
    out = dict(determined)
    out["rotation"] = bool(determined.get("rotation") and finite
                           and rot_std <= b["rotation_std_deg"])
    out["translation"] = bool(determined.get("translation") and finite and across <= limit)
    out["scale"] = bool(determined.get("scale") and finite and along <= limit)
    evidence = {"rotation_std_deg": rot_std, "displacement": d.tolist(),
                "displacement_norm": d_norm, "t_std_along": along, "t_std_across": across,
                "bounds": b, "algebra": dict(determined),
                "note": "determined: fixed by the algebra and within the bounds: the largest "
                        "rotation std about any axis; the std of the displacement "
                        "d = R c1 + t - c2 of the ray origins' centroids across d "
                        "(translation) and along d (scale), as a share of |d|"}
    return out, evidence


@single_threaded_blas
def estimate_robust(corr: CorrespondenceSet, fit1, fit2, start: Pose | None = None,
                    start_determined: dict | None = None, robust: bool = True,
                    refine_pose: bool = True, seed: int = 0, confidence: float = 0.999,
                    max_iterations: int = 10_000, threshold: float | None = None,
                    threshold_deg: float | None = None, loss: str = "auto",
                    rank_deficient: bool = False,
                    bounds: dict | None = None) -> RobustEstimate:
    """Robust estimation and refinement of the pose for two fitted classes.

    Parameters
    ----------
    corr : CorrespondenceSet
        View frames, file units.
    fit1, fit2 : classes.ClassFit
        The views' classes (their canonical frames are where the work is done).
    start : Pose, optional
        A starting pose in the view frames (the linear estimate): it seeds the sampler and is
        refined directly without ``robust``.
    start_determined : dict, optional
        What the linear estimate determined (reported when nothing is refined).
    robust : bool
        Run LO-RANSAC (:func:`ransac`) to find the inliers.
    refine_pose : bool
        Refine on the inliers (:func:`refine.refine`, angular error; ray-ray distance when
        both views have every ray parallel to one direction).
    seed, confidence, max_iterations, threshold, threshold_deg
        As in :func:`ransac`. For classes of :data:`PLANE_PARALLEL_CLASSES` an angular
        threshold is turned into a distance one with the median depth of the meeting points
        under ``start``.
    loss : str
        Loss of the refinement: a name of :func:`refine.refine` (scaled by the residuals'
        MAD), or "auto": after RANSAC, the Gaussian-inliers-plus-uniform-outliers likelihood
        fitted by EM (:func:`refine.mixture_loss`; plain least squares when it finds no
        outliers), without RANSAC plain least squares.
    bounds : dict, optional
        ``{"rotation_std_deg", "t_std_relative"}``: the precision a part needs to count as
        determined (:data:`DETERMINED_BOUNDS` for what is not given; :func:`precision_verdict`).
    rank_deficient : bool
        The linear system did not fix the pose (a null space beyond the structural one): the
        pose comes from :func:`solve_global` on the inliers, seeded with ``start``.

    Returns
    -------
    RobustEstimate
    """
    corr_c = to_canonical(corr, fit1, fit2)
    rays = RayArrays.from_correspondences(corr_c)
    n = len(corr)
    notes = []
    hypotheses = None
    start_c = None
    if start is not None:
        start_c = Pose(*canonical_pose(start.R_2_1, start.t_2_1, fit1, fit2))
    names = {fit1.name, fit2.name}
    parallel = bool(names & set(PLANE_PARALLEL_CLASSES)) or directions_near_plane(rays)
    refine_kind = "distance" if names == {"central_infinite"} else "angular"

    inliers = np.ones(n, dtype=bool)
    result = None
    pose_c = start_c
    if robust and names == {"central_infinite"}:
        robust = False
        notes.append("no robust estimation for two central_infinite views (orthographic: no "
                     "minimal solver, the rotation is not fixed by two views): all "
                     "correspondences used")
    if robust:
        thr, thr_deg = threshold, threshold_deg
        R_starts = None if start_c is None else start_c.R_2_1[None]
        if parallel and thr is None:
            # Judge by distance, at the angular threshold seen from the scene's depth: a
            # first pass with the rays' size as the depth finds a pose, whose inliers' median
            # depth sets the threshold of the second pass.
            deg = thr_deg if thr_deg is not None else DEFAULT_THRESHOLD_DEG
            # The first pass only sets the depth scale: a lower confidence does.
            first = ransac(corr_c, threshold=math.tan(math.radians(deg)) * rays.size(),
                           confidence=min(confidence, _DEPTH_PASS_CONFIDENCE),
                           max_iterations=max_iterations, seed=seed, R_starts=R_starts)
            # The depth is bounded by the rays' own geometry: a wrong first pose (a huge
            # translation in the plane) must not blow the threshold up.
            depth = float(np.clip(_depth_scale(rays.subset(first.inliers), first.pose),
                                  DEPTH_BOUNDS[0] * rays.size(), DEPTH_BOUNDS[1] * rays.size()))
            thr, thr_deg = math.tan(math.radians(deg)) * depth, None
            R_starts = first.pose.R_2_1[None]
            notes.append(f"rays nearly parallel to one plane ({'/'.join(sorted(names))}): "
                         f"inliers judged by the ray-ray distance, {thr:.3g} file units "
                         f"({deg:g} deg at the inliers' median depth {depth:.3g})")
        result = ransac(corr_c, threshold=thr, threshold_deg=thr_deg, confidence=confidence,
                        max_iterations=max_iterations, seed=seed, R_starts=R_starts)
        inliers = result.inliers
        pose_c = result.pose
        hypotheses = hypothesis_choice(fit1, fit2, result.n_inliers / max(n, 1), confidence)
    global_solution = None
    if rank_deficient and inliers.sum() >= minimal.SAMPLE_SIZE and not (
            result is not None and found_good_hypothesis(result, n)
            and names != {"central"}):
        extra = [p.R_2_1 for p in (pose_c, start_c) if p is not None]
        global_solution = solve_global(corr_c.subset(inliers), np.array(extra) if extra
                                       else None, residual=refine_kind)
        pose_c = global_solution.refinement.pose
        notes.append("the linear system is rank-deficient: the pose comes from the nonlinear "
                     "solve on all inliers from 48 starting rotations")
        if global_solution.alternatives:
            notes.append(f"{len(global_solution.alternatives)} other pose(s) fit as well: "
                         "the data do not choose between them (see nonlinear_solve)")
    if pose_c is None:
        raise InputError("no starting pose: give a linear estimate or use robust")
    refinement, covariance = None, None
    determined = dict(start_determined) if start_determined else {
        "rotation": True, "translation": True, "scale": not rays.central()}
    mixture = None
    if not np.any(inliers):
        # A threshold below every residual: no consensus to refine on, an answer, not a crash.
        where = f"{corr.name}: " if corr.name else ""
        limit = (f"{threshold:g} file units" if threshold is not None else
                 f"{threshold_deg:g} deg" if threshold_deg is not None else "the default")
        raise DegenerateError(f"{where}no correspondence is within the inlier threshold "
                              f"({limit}): no pose to refine", evidence={"inliers": 0, "n": n})
    if refine_pose:
        used = rays.subset(inliers)
        if robust and loss == "auto":
            # The outliers' uniformity is judged over RANSAC's own window when it measured
            # the same residual (its angular one is r / sqrt(2)).
            test_width = None
            if result is not None and result.residual == refine_kind:
                test_width = (math.sqrt(2.0) * math.radians(result.threshold)
                              if refine_kind == "angular" else result.threshold)
            refinement, inliers, mixture = _mixture_refinement(
                rays, pose_c, inliers, refine_kind,
                widen=threshold is None and threshold_deg is None, seed=seed,
                test_width=test_width)
        else:
            plain = "linear" if loss == "auto" else loss
            refinement = refine(used, pose_c, residual=refine_kind, loss=plain,
                                f_scale=_loss_scale(used, pose_c, refine_kind))
        pose_c = refinement.pose
        covariance = _view_covariance(refinement.covariance, pose_c.R_2_1, fit1, fit2)
        determined = dict(refinement.determined)
        if refinement.null_space_dim:
            notes.append(f"the refined Jacobian has a null space of dimension "
                         f"{refinement.null_space_dim}: the data do not fix the pose there")
        if robust and mixture is None:  # the final inliers are those of the refined pose
            scorer = _Scorer(rays, result.residual, math.radians(result.threshold)
                             if result.residual == "angular" else result.threshold,
                             True)
            inliers, _ = scorer.inliers(pose_c)
    if global_solution is not None and global_solution.alternatives:
        determined = {"rotation": False, "translation": False,
                      "scale": determined.get("scale", False)}
    if start_determined and refinement is not None:
        fixed = [k for k, v in determined.items() if v and not start_determined.get(k, True)]
        if fixed:
            notes.append(f"the refined estimate determines the {', '.join(fixed)} that the "
                         f"linear estimate did not (refined Jacobian: null space of dimension "
                         f"{refinement.null_space_dim}, smallest singular value "
                         f"{refinement.singular_values[-1]:.3g} of "
                         f"{refinement.singular_values[0]:.3g})")
    pose = view_pose(pose_c.R_2_1, pose_c.t_2_1, fit1, fit2)
    precision = None
    if covariance is not None:
        # Centroids of the final inliers; of every row when the refined pose keeps none (a
        # threshold below every residual), so that the verdict still has its displacement.
        rows = inliers if np.any(inliers) else slice(None)
        determined, precision = precision_verdict(
            determined, covariance, pose, bounds, np.mean(corr.view1.origins[rows], axis=0),
            np.mean(corr.view2.origins[rows], axis=0))
        loose = [k for k in ("rotation", "translation", "scale")
                 if refinement.determined.get(k) and not determined[k]]
        if loose:
            notes.append(f"the data fix the {', '.join(loose)} only loosely (rotation std "
                         f"{precision['rotation_std_deg']:.3g} deg, t std "
                         f"{precision['t_std_along']:.3g} along and "
                         f"{precision['t_std_across']:.3g} across the displacement "
                         f"of {precision['displacement_norm']:.3g}; bounds "
                         f"{precision['bounds']['rotation_std_deg']:g} deg and "
                         f"{precision['bounds']['t_std_relative']:.0%} of it): not determined")
    return RobustEstimate(pose, determined, inliers, result, refinement, covariance,
                          global_solution, mixture, notes, precision, hypotheses)


#: Without a threshold from the user, the final refinement's window is widened until it
#: holds at least this many fitted sigmas: the default threshold cuts into the inliers'
#: distribution when the noise is larger than it assumes (2 px at 500 px). Widening further
#: only lets in outliers whose residuals are not uniform near 0, which biases the fit.
WINDOW_SIGMAS = 3.0

# EM-and-refine rounds of the final refinement (at most), and the residual evaluations of
# each (the model moves between rounds, so each needs only to follow it; LM on the
# reweighted residuals creeps at the end, where a round would spend most of its work).
_MIXTURE_ROUNDS = 4
_MIXTURE_NFEV = 8

#: Above this many correspondences, the EM-and-refine rounds run on a seeded uniform sample of
#: this many (all rows, so the window's inlier share is that of the whole), and one final
#: refinement on every row in the window starts from their pose (at most
#: ``FINAL_NFEV`` residual evaluations: it starts within the sample's noise of the optimum).
REFINE_ROWS = 50_000
FINAL_NFEV = 4


def _mixture_refinement(rays, pose, inliers, kind, widen: bool, seed: int = 0,
                        test_width: float | None = None):
    """Refine on the likelihood of inliers ~ N(0, sigma^2) plus outliers uniform over the
    residuals' window, fitted by EM (:func:`refine.fit_mixture`).

    Outliers that happen to fall within a threshold are indistinguishable one by one, but
    not as a population. The window starts at RANSAC's inliers (their largest residual)
    and, with ``widen``, grows to ``WINDOW_SIGMAS`` fitted sigmas when that is wider. Returns
    the refinement, the final inlier mask (residual within the window where an inlier is the
    likelier explanation) and the mixture's parameters.

    Large N (more than :data:`REFINE_ROWS` rows): the rounds (EM fits, depth evidence and
    refinements) run on a seeded uniform sample of ``REFINE_ROWS`` of all rows (``seed``);
    then the window, the depth evidence and one refinement of at most :data:`FINAL_NFEV`
    residual evaluations are on all rows, with the sample's (share, sigma), and so is the
    final mask. ``mixture["fitted_on"]`` says how many rows the rounds used;
    ``refinement.n_used`` counts the final refinement's.

    When RANSAC rejected nothing, or the residuals within ``test_width`` (RANSAC's
    threshold, default the window) show no uniform outliers (:func:`_outliers_uniform`),
    the tail is the inliers' own: the
    answer is least squares on RANSAC's inliers and the window, all of them inliers
    (``mixture["outliers_uniform"]`` false).
    """
    all_rays, n = rays, len(rays)
    r, parts = ray_residuals(rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
    half_width = float(np.max(np.abs(r[inliers])))
    sampled = n > REFINE_ROWS
    if sampled:
        sample = np.sort(np.random.default_rng(seed).choice(n, REFINE_ROWS, replace=False))
        rays = all_rays.subset(sample)
        r, parts = ray_residuals(rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
    refinement, share, sigma = None, None, None
    for _ in range(_MIXTURE_ROUNDS):
        window = np.abs(r) <= half_width
        odds = _depth_odds(parts, window)
        fitted = fit_mixture(r[window], half_width, outlier_odds=odds[window])
        if refinement is not None and np.allclose(fitted, (share, sigma), rtol=0.02):
            break   # the model no longer moves: another round would not either
        share, sigma = fitted
        if not (sigma > 0) or window.sum() <= 6:
            break
        refinement = refine(rays.subset(window), pose, residual=kind,
                            loss=mixture_loss(share, sigma, half_width, odds[window]),
                            f_scale=sigma, max_nfev=_MIXTURE_NFEV)
        pose = refinement.pose
        r, parts = ray_residuals(rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
        if widen:
            half_width = max(half_width, WINDOW_SIGMAS * sigma)
    if refinement is None:
        refinement = refine(all_rays.subset(inliers), pose, residual=kind)
    elif sampled:   # every row, from the sample's pose and mixture (docstring)
        r, parts = ray_residuals(all_rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
        window = np.abs(r) <= half_width
        odds = _depth_odds(parts, window)
        refinement = refine(all_rays.subset(window), pose, residual=kind,
                            loss=mixture_loss(share, sigma, half_width, odds[window]),
                            f_scale=sigma, max_nfev=FINAL_NFEV)
        pose = refinement.pose
    if sampled:
        r, parts = ray_residuals(all_rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
    window = np.abs(r) <= half_width
    width = max(half_width, test_width or 0.0)
    # No correspondence beyond RANSAC's window: no outlier was seen, so none is assumed
    # within it either (outliers spread far wider than a threshold).
    uniform = bool(not inliers.all() and _outliers_uniform(r[np.abs(r) <= width], sigma,
                                                           width))
    if not uniform:
        # The "outliers" are the inliers' own heavy tail (measured data): least squares on
        # RANSAC's inliers and the window is the maximum-likelihood answer, every row in
        # them an inlier.
        window = window | inliers
        refinement = refine(all_rays.subset(window), pose, residual=kind)
    # Inlier where g N(r; sigma) > (1 - g) odds / (2 w): the likelier explanation.
    odds = _depth_odds(parts, window)
    e = (1.0 - share) * sigma * math.sqrt(2.0 * math.pi) / (2.0 * half_width) * odds
    with np.errstate(divide="ignore"):
        crossing = np.where(e > 0, sigma * np.sqrt(2.0 * np.log(np.maximum(share / e, 1.0))),
                            half_width)
    final = window & (np.abs(r) <= np.minimum(crossing, half_width)) if uniform else window
    hidden = np.zeros(0, dtype=np.int64)
    if uniform and final.sum() > 12:
        hidden = _hidden_outliers(all_rays, refinement.pose, final, kind, sigma)
        if len(hidden):
            final[hidden] = False
            refinement = refine(all_rays.subset(final), refinement.pose, residual=kind)
    mixture = {"inlier_share": share, "sigma": sigma, "half_width": half_width,
               "outliers_uniform": uniform, "hidden_outliers": int(len(hidden)),
               "depth_evidence": bool(np.any(odds != 1.0)),
               "unit": "radians" if kind == "angular" else "file units",
               "fitted_on": len(rays)}
    return refinement, final, mixture


#: An inlier whose externally studentized residual exceeds this is an outlier that pulls
#: the pose onto itself (:func:`_hidden_outliers`); genuine rows pass it with probability
#: 1 - 6e-5 each.
STUDENTIZED_LIMIT = 4.0
#: With uniform outliers present, no inlier may carry more than this share of the
#: information of a direction of the pose (its hat-matrix diagonal, :func:`_hidden_outliers`).
LEVERAGE_LIMIT = 0.5


def _hidden_outliers(rays, pose, mask, kind, sigma) -> np.ndarray:
    """Indices of ``mask``'s rows whose residual, corrected for their leverage, is too large:
    ``|r_i| / (sigma sqrt(1 - h_i)) > STUDENTIZED_LIMIT`` with ``h_i`` the diagonal of the hat
    matrix ``J (J^T J)^+ J^T`` of the refined pose.

    A wrong match whose rays pass close to each other near a camera fits inside any
    threshold (every angle is small seen from close by) and has a leverage near 1: the
    refinement moves the pose until its residual nearly vanishes. Its leverage-corrected
    residual shows it; a genuine row of high leverage has the same N(0, 1) distribution as
    any other. A wrong match can also be consistent (its rays nearly meet, near a camera):
    then only its leverage shows it, and where outliers are known to be present no single
    row is trusted to fix more than ``LEVERAGE_LIMIT`` of a direction of the pose (genuine
    rows rarely do: the others' leverages are ~p / N).
    """
    idx = np.flatnonzero(mask)
    r, J = residual_jacobian(rays.subset(idx), pose.R_2_1, pose.t_2_1, kind)
    A_inv = np.linalg.pinv(J.T @ J, rcond=1e-10)
    h = np.clip(np.einsum("ij,jk,ik->i", J, A_inv, J), 0.0, 1.0 - 1e-12)
    studentized = np.abs(r) / (sigma * np.sqrt(1.0 - h))
    return idx[(studentized > STUDENTIZED_LIMIT) | (h > LEVERAGE_LIMIT)]


def _outliers_uniform(r_window, sigma: float, half_width: float) -> bool:
    """Whether the mixture's outlier component is what it claims, uniform over the window.

    Beyond ``OUTLIER_SIGMAS`` fitted sigmas (where inliers are negligible) uniform outliers
    fall into the window's outer half in proportion to its width; fewer there by more than
    two binomial deviations reject it: the residuals have a heavy-tailed inlier distribution
    (as measured corners do), and the mixture would throw good rows away.
    """
    inner = OUTLIER_SIGMAS * sigma
    if not half_width > 2.0 * inner:
        return True
    r = np.abs(r_window)
    tail = r > inner
    n = int(tail.sum())
    if n < UNIFORM_TEST_MIN:
        return True     # too few rows beyond the inliers to tell a tail from outliers
    outer = np.count_nonzero(r > 0.5 * half_width)
    p = 0.5 * half_width / (half_width - inner)
    return not outer < n * p - 2.0 * math.sqrt(n * p * (1.0 - p))


#: Residuals beyond this many fitted sigmas are the outliers' (for :func:`_outliers_uniform`).
OUTLIER_SIGMAS = 3.0
#: Rows beyond OUTLIER_SIGMAS that :func:`_outliers_uniform` needs to reject uniformity.
UNIFORM_TEST_MIN = 10


#: Correspondences clearly rejected (beyond the window) needed to estimate the outliers'
#: depth distribution; below, depth is no evidence.
DEPTH_MIN_OUTLIERS = 50
_DEPTH_BINS = 24


def _depth_odds(parts, window) -> np.ndarray:
    """How much likelier each correspondence's triangulated depth is for an outlier than
    for an inlier, (N,).

    A wrong match whose rays pass close to each other near the cameras has a small residual
    (any angle is small seen from close by) and a large leverage on the pose; true scene
    points are rarely there. The two depth distributions are histograms of log depth
    (``rho``, the distances from the origins to the meeting point combined) of the
    correspondences inside the window (mostly inliers) and of those clearly outside it
    (outliers), each smoothed by one count per bin.
    """
    n = len(window)
    rho = parts.get("rho")
    out = ~window
    if rho is None or out.sum() < DEPTH_MIN_OUTLIERS or window.sum() < DEPTH_MIN_OUTLIERS:
        return np.ones(n)
    logd = np.log(np.maximum(rho, 1e-300))
    lo, hi = np.percentile(logd, [0.5, 99.5])
    if not hi > lo:
        return np.ones(n)
    # Bins: about half the square root of the smaller count (4 to 24).
    bins = int(np.clip(np.sqrt(min(out.sum(), window.sum())) / 2, 4, _DEPTH_BINS))
    edges = np.linspace(lo, hi, bins + 1)
    idx = np.clip(np.searchsorted(edges, logd) - 1, 0, bins - 1)
    h_in = np.bincount(idx[window], minlength=bins) + 1.0
    h_out = np.bincount(idx[out], minlength=bins) + 1.0
    # Only as suspicion: depths typical of inliers do not vouch for a correspondence (the
    # window's own outliers mostly have such depths), those typical of outliers count against.
    ratio = np.maximum((h_out / h_out.sum()) / (h_in / h_in.sum()), 1.0)
    return ratio[idx]


def _loss_scale(rays, pose, kind) -> float:
    """A robust loss's inlier scale: 1.4826 times the median absolute residual (the MAD)."""
    r = ray_residuals(rays, pose.R_2_1, pose.t_2_1, kind)
    s = 1.4826 * float(np.median(np.abs(r)))
    return s if s > 0 else 1.0


#: ``robust=None`` runs RANSAC when there are at least this many times the linear minimum of
#: correspondences (and at least ``AUTO_ROBUST_MIN`` in all): enough redundancy for outliers
#: to be outvoted.
AUTO_ROBUST_FACTOR = 2
AUTO_ROBUST_MIN = 3 * minimal.SAMPLE_SIZE


def from_linear(corr: CorrespondenceSet, linear, robust: bool | None = None,
                refine: bool = True, seed: int = 0, confidence: float = 0.999,
                max_iterations: int = 10_000, threshold: float | None = None,
                threshold_deg: float | None = None,
                bounds: dict | None = None) -> RobustEstimate | None:
    """What ``estimate(..., robust=, refine=)`` adds to a linear estimate
    (:class:`estimate.LinearEstimate`): LO-RANSAC, the nonlinear solve when the linear system
    is rank-deficient, and the refinement, in the linear estimate's canonical frames.

    Parameters
    ----------
    robust : bool, optional
        Default: when ``len(corr)`` is at least ``AUTO_ROBUST_FACTOR`` times the linear
        minimum and at least ``AUTO_ROBUST_MIN``.
    refine : bool
        Refine on the inliers.
    seed, confidence, max_iterations, threshold, threshold_deg
        As in :func:`ransac`.
    bounds : dict, optional
        Precision bounds of ``determined`` (:func:`precision_verdict`).

    Returns
    -------
    RobustEstimate or None
        None for ``robust=False, refine=False`` (the plain linear estimate stands).
    """
    n = len(corr)
    if robust is None:
        robust = n >= max(AUTO_ROBUST_FACTOR * linear.n_min, AUTO_ROBUST_MIN)
    if not robust and not refine:
        if threshold is not None or threshold_deg is not None:
            raise InputError("a threshold needs robust estimation (--robust)")
        return None
    if robust and n < minimal.SAMPLE_SIZE:
        raise InputError(f"{corr.name + ': ' if corr.name else ''}robust estimation needs "
                         f"at least {minimal.SAMPLE_SIZE} correspondences, got {n}")
    return estimate_robust(corr, linear.fit1, linear.fit2, start=linear.pose,
                           start_determined=linear.determined, robust=robust,
                           refine_pose=refine, seed=seed, confidence=confidence,
                           max_iterations=max_iterations, threshold=threshold,
                           threshold_deg=threshold_deg, bounds=bounds,
                           rank_deficient=linear.null_dim > 1 and n >= minimal.SAMPLE_SIZE)
