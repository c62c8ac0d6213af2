"""The generic LO-RANSAC loop with MSAC scoring, over the generalized eigensolver.

Algorithm
---------
Hypotheses come in batches of random 8-ray samples (:data:`minimal.SAMPLE_SIZE`): first
:data:`FIRST_BATCH`, then as many as the stopping rule below still needs, at most
``batch_size``; a batch is solved at once by :func:`minimal.solve` (batched numpy, no Python
loop over samples or rays), every candidate pose is scored on every correspondence at once
with the MSAC score ``sum_i min(r_i^2, threshold^2)`` (lower is better), and the best is
kept. Each time the best improves, local optimisation (LO) refines it by a few Gauss-Newton
steps of :func:`refine.refine` on (up to ``LO_MAX_RAYS`` of) its inliers and re-scores, twice.
Sampling stops when ``k >= log(1 - confidence) / log(1 - w^8)`` samples have been drawn, w
being the best inlier share so far (the chance of having missed an all-inlier sample is below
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

from .. import minimal
from ..blas import single_threaded_blas
from ..errors import InputError
from ..raypairs import RayPairs, in_front, ray_residuals
from ..rays import CorrespondenceSet, Pose
from ..refine import refine

#: Default angular threshold when none is given (degrees): about 3 sigma for 1 px of noise
#: at a focal length of 500 px.
DEFAULT_THRESHOLD_DEG = 0.35

#: Local optimisation refines on at most this many inliers (a random subset beyond).
LO_MAX_RAYS = 2000

#: Correspondences of the preemptive probe set, and candidates per batch scored on all.
PROBE_SIZE = 256
FULL_SCORES = 8

#: Inlier share of the best hypothesis beyond which non-central samples no longer start from
#: the direction-only essential matrix's rotations (only from the identity and the best): 1,
#: so they always do while a row is unexplained. The best hypothesis is a start besides
#: them, not instead: at 0.25 a wrong minimum that explained 47 % of an x-slit pair's rows
#: (50 % outliers) was the only start left, no sample reached the truth again, and the
#: answer was 176 degrees off while saying it was determined.
ESSENTIAL_STARTS_UNTIL = 1.0

#: Samples of the first batch. The stopping rule needs ~12 samples at 10 % wrong matches and
#: ~120 at 30 %: a first batch of ``batch_size`` (128) solved ten times the samples a pair with
#: few wrong matches needs, two thirds of a 200-row batch pair's time. Later batches draw what
#: the rule still needs (:func:`_batch_count`).
FIRST_BATCH = 16

#: Distinct hypotheses kept (and locally optimised at the end).
POOL_SIZE = 3

# Hypotheses whose rotations differ by less than ~0.8 deg are the same for the pool.
_SAME_ROTATION_COS = np.cos(np.radians(0.8))

#: Above this many correspondences, hypotheses are scored on a seeded sample of this many
#: (module docstring); the final inliers are always judged on all rows.
SCORE_ROWS = 20_000

# Residual evaluations per scoring chunk (hypotheses x correspondences): bounds memory and
# keeps the dozen temporaries of a chunk in cache. 512 hypotheses on 200 rows scored in 23 ms
# (median) in chunks of 2^15 against 50 ms in one chunk of 1.5e6; 8 on 10,000 rows 25 against
# 47 ms (one BLAS thread, a busy 2-core machine).
_CHUNK = 1 << 15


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



class _Scorer:
    """Residuals of many hypotheses on all correspondences, in memory-bounded chunks."""

    def __init__(self, rays: RayPairs, kind: str, threshold: float, cheirality: bool):
        self.rays, self.kind, self.cheirality = rays, kind, cheirality
        self.threshold = threshold
        self.thr2 = threshold * threshold

    def on(self, rays: RayPairs) -> "_Scorer":
        """The same scoring on other rows."""
        return _Scorer(rays, self.kind, self.threshold, self.cheirality)

    def residuals(self, R, t):
        """Absolute residuals (H, N) in the threshold's unit; behind a ray's origin = inf."""
        r, parts = ray_residuals(self.rays, R, t, self.kind, with_parts=True)
        # In place on the fresh residuals: |r|, the angular unit, inf behind or undefined.
        np.abs(r, out=r)
        if self.kind == "angular":
            r /= math.sqrt(2.0)
        if self.cheirality:
            np.copyto(r, np.inf, where=~in_front(parts, self.rays))
        np.copyto(r, np.inf, where=np.isnan(r))
        return r

    def scores(self, R, t):
        """MSAC scores (H,) and inlier counts (H,)."""
        H, N = len(R), len(self.rays)
        step = max(1, _CHUNK // max(N, 1))
        score = np.empty(H)
        count = np.empty(H, dtype=np.int64)
        for i in range(0, H, step):  # chunks of hypotheses, each vectorised over rays
            r2 = self.residuals(R[i:i + step], t[i:i + step])
            r2 *= r2
            score[i:i + step] = np.minimum(r2, self.thr2).sum(axis=1)
            count[i:i + step] = np.count_nonzero(r2 < self.thr2, axis=1)
        return score, count

    def inliers(self, pose: Pose):
        """One pose's inlier mask (N,) and MSAC score, in blocks of rows
        (:meth:`RayPairs.blocks`): the residuals' parts are a dozen N-long arrays."""
        mask = np.empty(len(self.rays), dtype=bool)
        score = 0.0
        for rows, block in self.rays.blocks():
            r = self.on(block).residuals(pose.R_2_1[None], pose.t_2_1[None])[0]
            mask[rows] = r * r < self.thr2
            score += float(np.minimum(r * r, self.thr2).sum())
        return mask, score


@dataclass(frozen=True)
class LoopOptions:
    """How long :func:`lo_ransac` samples and what it does with a new best.

    Attributes
    ----------
    confidence : float in (0, 1)
        Adaptive stopping confidence (module docstring).
    max_iterations : int
        Upper bound on samples drawn.
    batch_size : int
        Most samples solved and scored per batch (:func:`_batch_count`).
    local_optimization : bool
        Run LO on each new best and on the pool's runners-up at the end.
    """

    confidence: float = 0.999
    max_iterations: int = 10_000
    batch_size: int = 128
    local_optimization: bool = True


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
    confidence, max_iterations, batch_size, local_optimization
        As in :class:`LoopOptions`.
    seed : int
        Seeds the sampler.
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
    options = LoopOptions(confidence, max_iterations, batch_size, local_optimization)
    kind, thr, value = _threshold(where, len(corr), threshold, threshold_deg, options)
    rays = RayPairs.from_correspondences(corr)
    central = rays.central()
    full_scorer = _Scorer(rays, kind, thr, cheirality or central)
    solver = minimal.GeneralizedEigensolver(rays, R_starts)
    rng = np.random.default_rng(seed)
    scorer, probe = _scoring_rows(rays, full_scorer, rng)
    pool, drawn, lo_runs = lo_ransac(solver, scorer, probe, options, rng)
    if not pool:
        raise InputError(f"{where}no finite pose from any of {drawn} samples")
    best_pose = pool[0][2]
    inliers, score = full_scorer.inliers(best_pose)
    return RansacResult(best_pose, inliers, int(inliers.sum()), drawn, score, kind,
                        float(value), central, lo_runs, len(scorer.rays))


def _threshold(where: str, n: int, threshold, threshold_deg, options: LoopOptions):
    """Check :func:`ransac`'s parameters; ``(kind, threshold in the residual's unit (radians
    for angular), the threshold as given (degrees or file units))``."""
    m = minimal.SAMPLE_SIZE
    if n < m:
        raise InputError(f"{where}robust estimation needs at least {m} correspondences, got {n}")
    if threshold is not None and threshold_deg is not None:
        raise InputError(f"{where}give either a distance threshold or an angular one, not both")
    if not 0 < options.confidence < 1:
        raise InputError(f"{where}confidence must be in (0, 1), got {options.confidence}")
    if options.max_iterations < 1 or options.batch_size < 1:
        raise InputError(f"{where}max_iterations and batch_size must be >= 1")
    if threshold is None and threshold_deg is None:
        threshold_deg = DEFAULT_THRESHOLD_DEG
    value = threshold if threshold is not None else threshold_deg
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{where}the threshold must be a finite number > 0, got {value}")
    if threshold is not None:
        return "distance", threshold, value
    return "angular", math.radians(threshold_deg), value


def _scoring_rows(rays: RayPairs, full_scorer: "_Scorer", rng):
    """The scorer of the hypotheses (all rows, or a seeded sample of :data:`SCORE_ROWS` of
    them: module docstring) and its preemptive probe (a fixed random :data:`PROBE_SIZE` of
    those rows, or the scorer itself), drawn from ``rng`` in that order."""
    n = len(rays)
    scorer = full_scorer
    if n > SCORE_ROWS:
        scorer = full_scorer.on(rays.subset(np.sort(rng.choice(n, SCORE_ROWS, replace=False))))
    n_scored = len(scorer.rays)
    if n_scored <= PROBE_SIZE:
        return scorer, scorer
    probe_rows = np.sort(rng.choice(n_scored, PROBE_SIZE, replace=False))
    return scorer, scorer.on(scorer.rays.subset(probe_rows))


def lo_ransac(solver, scorer: "_Scorer", probe: "_Scorer", options: LoopOptions, rng):
    """The generic LO-RANSAC loop (module docstring): draw ``solver.sample_size`` rows per
    sample, ``solver.solve`` a batch, keep the finite candidates, score the probe's best
    :data:`FULL_SCORES` of them (all when ``probe is scorer``) with ``scorer``, and pool the
    best distinct ones, locally optimising each new best; stop at the adaptive count.

    Parameters
    ----------
    solver
        ``sample_size`` (int), ``n`` (the N rows to sample from) and ``solve(sample (S, m),
        R_hint, essential_starts) -> minimal.Candidates`` (:class:`minimal.GeneralizedEigensolver`).
    scorer, probe : _Scorer
        MSAC scores of hypotheses on the scored rows, and on the probe rows.
    options : LoopOptions
    rng : numpy.random.Generator
        Draws the samples (and LO's subsets), in the loop's order.

    Returns
    -------
    (pool, drawn, lo_runs)
        ``pool``: up to :data:`POOL_SIZE` entries ``(score, count, pose)``, best first.
    """
    m, n = solver.sample_size, solver.n
    n_scored = len(scorer.rays)
    pool, best_count, drawn, lo_runs, needed = [], 0, 0, 0, math.inf
    while drawn < min(needed, options.max_iterations):
        count = _batch_count(drawn, needed, options)
        # Once a hypothesis explains a good share (ESSENTIAL_STARTS_UNTIL), it is a better
        # start for non-central samples than the direction-only essential matrix's guesses.
        R, t, _ = solver.solve(_draw_samples(rng, n, count, m),
                               pool[0][2].R_2_1 if pool else None,
                               best_count < ESSENTIAL_STARTS_UNTIL * n_scored).flat()
        ok = np.all(np.isfinite(t), axis=1)
        drawn += count
        if not ok.any():
            continue
        R, t = R[ok], t[ok]
        if probe is not scorer:
            top = np.argsort(probe.scores(R, t)[0], kind="stable")[:FULL_SCORES]
            R, t = R[top], t[top]
        pool, runs = _pool_batch(pool, scorer, R, t, options.local_optimization, m, rng)
        lo_runs += runs
        best_count = pool[0][1] if pool else 0
        needed = required_iterations(best_count / n_scored, options.confidence)
    # The runners-up get their local optimisation too: on degenerate data (a locally central
    # rig above a plane) a spurious solution can score close to the true one until refined.
    if pool and options.local_optimization:
        pool = [_local_optimization(scorer, *e, rng) if i else e for i, e in enumerate(pool)]
        lo_runs += len(pool) - 1
        pool.sort(key=lambda e: e[0])
    return pool, drawn, lo_runs


def _batch_count(drawn: int, needed: float, options: LoopOptions) -> int:
    """Samples in the next batch: :data:`FIRST_BATCH` first, then what the stopping rule
    still needs (``needed - drawn``, at least :data:`FIRST_BATCH`), at most
    ``options.batch_size`` and ``max_iterations - drawn``."""
    if drawn == 0:
        count = FIRST_BATCH
    elif math.isfinite(needed):
        count = max(FIRST_BATCH, math.ceil(needed - drawn))
    else:
        count = options.batch_size
    return int(min(count, options.batch_size, options.max_iterations - drawn))


def _pool_batch(pool, scorer, R, t, local_optimization: bool, m: int, rng):
    """Score a batch's candidates R (H, 3, 3), t (H, 3) and pool the best distinct ones,
    locally optimising each that improves on the best (with at least m inliers);
    ``(pool, LO runs)``."""
    runs = 0
    scores, counts = scorer.scores(R, t)
    for k in np.argsort(scores, kind="stable")[:POOL_SIZE]:
        if pool and len(pool) >= POOL_SIZE and scores[k] >= pool[-1][0]:
            break
        improves = not pool or scores[k] < pool[0][0]
        entry = (float(scores[k]), int(counts[k]), Pose(R[k], t[k]))
        if improves and local_optimization and counts[k] >= m:
            entry = _local_optimization(scorer, *entry, rng)
            runs += 1
        pool = _add_to_pool(pool, entry)
    return pool, runs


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


def _local_optimization(scorer, score, count, pose, rng, rounds: int = 2):
    """Refine the hypothesis on its inliers among ``scorer``'s rows (Gauss-Newton, few steps,
    ``scorer``'s residual) and re-score; ``(score, count, pose)`` in and out."""
    rays, kind = scorer.rays, scorer.kind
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

