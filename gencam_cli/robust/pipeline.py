"""The robust pipeline behind ``estimate(robust=..., refine=...)``: RANSAC
(:mod:`.loop`), the global solve when the linear system is rank-deficient (:mod:`.global_solve`),
the mixture refinement (:mod:`.mixture`), and what the result determines to a usable precision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import minimal, rotations
from ..blas import single_threaded_blas
from ..errors import DegenerateError, InputError
from ..essential import canonical_pose
from ..plucker import skew
from ..raypairs import RayPairs, front_share, ray_residuals
from ..rays import CorrespondenceSet, Pose
from ..refine import refine
from ..serialize import mask_json
from .global_solve import GlobalSolution, solve_global
from .loop import DEFAULT_THRESHOLD_DEG, RansacResult, _Scorer, ransac, required_iterations
from .alternatives import alternatives
from .mixture import _mixture_refinement
from .frames import to_canonical, view_pose
from .precision import central_misfit, judged_precision, misfit_note, unrefined_precision

if TYPE_CHECKING:
    from ..estimate import LinearEstimate

#: Classes whose rays are all nearly parallel to one plane or to one direction: the angular
#: error has a degenerate valley there (a huge translation makes every pair meet far away at
#: a tiny angle), so RANSAC scores them by the ray-ray distance.
PLANE_PARALLEL_CLASSES = ("central_infinite", "axial_infinite", "x_slit_infinite")
# Confidence of the first, depth-scale pass of RANSAC for rays near one plane.
_DEPTH_PASS_CONFIDENCE = 0.95

#: Rays of other classes count as nearly parallel to a plane within this angle (degrees).
PLANE_PARALLEL_DEG = 2.0

#: The scene depth that turns an angular threshold into a distance one for rays near one
#: plane stays within these multiples of the rays' size (:meth:`raypairs.RayPairs.size`).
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
        ``X_2 = R_2_1 X_1 + t_2_1``, view frames, file units.
    determined : dict
        ``{"rotation", "translation", "scale"}`` from the refined Jacobian's null space (or
        the caller's linear verdict when nothing was refined), within the precision bounds.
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
    precision : dict or None
        The precision verdict's evidence (:func:`.precision.precision_verdict`; of the pose
        as it is when nothing was refined, :func:`unrefined_precision`).
    hypotheses : dict or None
        Which minimal solver RANSAC used, and why (:func:`hypothesis_choice`).
    misfit : dict or None
        Central views whose rays do not pass through one point
        (:func:`.precision.central_misfit`).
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
    misfit: dict | None = None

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
            if self.misfit is not None:
                ref["central_misfit"] = dict(self.misfit)
            out["refine"] = ref
        elif self.precision is not None:
            out["precision"] = dict(self.precision)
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


def directions_near_plane(rays: RayPairs, angle_deg: float = PLANE_PARALLEL_DEG) -> bool:
    """True when the ray directions of each view lie within about ``angle_deg`` of one plane
    (the RMS sine to the best plane), whatever class the views were given."""
    def rms_sine(a):
        return math.sqrt(max(np.linalg.eigvalsh(a.T @ a / len(a))[0], 0.0))
    limit = math.sin(math.radians(angle_deg))
    return rms_sine(rays.a1) < limit and rms_sine(rays.a2) < limit


def _depth_scale(rays: RayPairs, pose: Pose) -> float:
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
    from .. import essential

    n_min = essential.factor_map(fit1.basis, fit2.basis).n_min
    share = min(max(inlier_share, 1e-9), 1.0)
    eig = required_iterations(share, confidence, minimal.SAMPLE_SIZE)
    lin = required_iterations(share, confidence, n_min)
    solver = "generalized_eigensolver_8" if eig <= lin else f"reduced_linear_{n_min}"
    return {"solver": solver, "inlier_share": share,
            "samples_needed": {"generalized_eigensolver_8": eig,
                               f"reduced_linear_{n_min}": lin}}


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
    seed, confidence, max_iterations, threshold, threshold_deg, loss, bounds
        As in :class:`RobustOptions`.
    rank_deficient : bool
        The linear system did not fix the pose (a null space beyond the structural one): the
        pose comes from :func:`solve_global` on the inliers, seeded with ``start``.

    Returns
    -------
    RobustEstimate
    """
    options = RobustOptions(seed, confidence, max_iterations, threshold, threshold_deg, loss,
                            bounds)
    corr_c = to_canonical(corr, fit1, fit2)
    rays = RayPairs.from_correspondences(corr_c)
    n, notes = len(corr), []
    start_c = None if start is None else Pose(*canonical_pose(start.R_2_1, start.t_2_1, fit1,
                                                              fit2))
    names = {fit1.name, fit2.name}
    refine_kind = "distance" if names == {"central_infinite"} else "angular"
    result, hypotheses, pose_c = None, None, start_c
    if _robust_possible(robust, names, notes):
        result = _robust_inliers(corr_c, rays, names, start_c, options, notes)
        pose_c = result.pose
        hypotheses = hypothesis_choice(fit1, fit2, result.n_inliers / max(n, 1), confidence)
    inliers = result.inliers if result is not None else np.ones(n, dtype=bool)
    global_solution = None
    if rank_deficient and _global_solve_needed(inliers, result, names):
        global_solution = _global_pose(corr_c.subset(inliers), pose_c, start_c, refine_kind,
                                       notes)
        pose_c = global_solution.refinement.pose
    if pose_c is None:
        raise InputError("no starting pose: give a linear estimate or use robust")
    if not np.any(inliers):
        _no_consensus(corr.name, len(corr), options)
    # After RANSAC its inliers decide, not the linear system of every row (see _verdicts).
    determined = dict(start_determined) if start_determined and result is None else {
        "rotation": True, "translation": True, "scale": not rays.central()}
    refinement, covariance, mixture, others = None, None, None, []
    if refine_pose:
        refinement, inliers, mixture, others = _refined(rays, pose_c, inliers, refine_kind,
                                                        result, options, notes, start_c)
        pose_c = refinement.pose
        covariance = _view_covariance(refinement.covariance, pose_c.R_2_1, fit1, fit2)
        determined = dict(refinement.determined)
    if global_solution is not None and global_solution.alternatives:
        determined = {"rotation": False, "translation": False,
                      "scale": determined.get("scale", False)}
    if refinement is not None:
        _note_newly_fixed(determined, start_determined, refinement, notes)
    pose = view_pose(pose_c.R_2_1, pose_c.t_2_1, fit1, fit2)
    determined, precision, misfit = _verdicts(
        corr, rays, inliers, determined, refinement, (fit1, fit2), options, notes, pose,
        start_determined if result is not None else None, others)
    return RobustEstimate(pose, determined, inliers, result, refinement, covariance,
                          global_solution, mixture, notes, precision, hypotheses, misfit)


@dataclass(frozen=True)
class RobustOptions:
    """The options of :func:`estimate_robust` that travel together to its steps.

    Attributes
    ----------
    seed, confidence, max_iterations, threshold, threshold_deg
        As in :func:`ransac`. For classes of :data:`PLANE_PARALLEL_CLASSES` an angular
        threshold is turned into a distance one with the median depth of the meeting points
        under a first pass's pose (:func:`_robust_inliers`).
    loss : str
        Loss of the refinement: a name of :func:`refine.refine` (scaled by the residuals'
        MAD), or "auto": after RANSAC, the Gaussian-inliers-plus-uniform-outliers likelihood
        fitted by EM (:func:`.mixture.mixture_loss`; plain least squares when it finds no
        outliers), without RANSAC plain least squares.
    bounds : dict, optional
        ``{"rotation_std_deg", "t_std_relative"}``: the precision a part needs to count as
        determined (:data:`DETERMINED_BOUNDS` for what is not given; :func:`precision_verdict`).
    """

    seed: int = 0
    confidence: float = 0.999
    max_iterations: int = 10_000
    threshold: float | None = None
    threshold_deg: float | None = None
    loss: str = "auto"
    bounds: dict | None = None


def _verdicts(corr, rays: RayPairs, inliers, determined: dict, refinement, fits, options,
              notes: list, pose: Pose, linear_determined: dict | None = None,
              others=()):
    """Step 4, what the refined pose is worth: ``(determined, precision, misfit)``, the
    precision verdict (:func:`.precision.judged_precision`, with the ``others`` explanations
    of the rows, :func:`.alternatives.alternatives`) and the check of central views' rays
    against their centre (:func:`.precision.central_misfit`, noted); without a refinement
    the precision of ``pose`` (view frames) as it is
    (:func:`.precision.unrefined_precision`), noting what it fixes that the linear
    estimate of every row (``linear_determined``, after RANSAC) did not, which wrong
    matches alone make look degenerate; and no misfit check."""
    if refinement is None:
        determined, precision, more = unrefined_precision(
            corr, *fits, pose, determined, inliers, options.bounds, options.seed, rays)
        notes.extend(more)
        fixed = _newly_fixed(determined, linear_determined)
        if fixed:
            notes.append(f"robust estimation's pose, judged on its {int(inliers.sum())} "
                         f"inliers, determines the {', '.join(fixed)} that the linear "
                         f"estimate of every row did not")
        return determined, precision, None
    determined, precision = judged_precision(corr, inliers, determined, refinement, *fits,
                                             options.bounds, notes, alternatives=others)
    misfit = central_misfit(corr, rays, fits, inliers, refinement, options.seed)
    if misfit is not None:
        notes.append(misfit_note(misfit, fits))
    return determined, precision, misfit


def _robust_possible(robust: bool, names: set, notes: list) -> bool:
    """Whether RANSAC runs: asked for, and not two central_infinite views (noted)."""
    if robust and names == {"central_infinite"}:
        notes.append("no robust estimation for two central_infinite views (orthographic: no "
                     "minimal solver, the rotation is not fixed by two views): all "
                     "correspondences used")
        return False
    return robust


def _no_consensus(name: str, n: int, options: RobustOptions):
    """Raise the DegenerateError of a threshold below every residual: no consensus to refine
    on, an answer, not a crash."""
    threshold, threshold_deg = options.threshold, options.threshold_deg
    limit = (f"{threshold:g} file units" if threshold is not None else
             f"{threshold_deg:g} deg" if threshold_deg is not None else "the default")
    raise DegenerateError(f"{name + ': ' if name else ''}no correspondence is within the "
                          f"inlier threshold ({limit}): no pose to refine",
                          evidence={"inliers": 0, "n": n})


def _robust_inliers(corr_c: CorrespondenceSet, rays: RayPairs, names: set, start_c,
                    options: RobustOptions, notes: list) -> RansacResult:
    """Step 1: LO-RANSAC in the canonical frames, seeded with ``start_c``'s rotation. For rays
    nearly parallel to one plane (:data:`PLANE_PARALLEL_CLASSES`, :func:`directions_near_plane`)
    without a distance threshold, inliers are judged by the ray-ray distance at the angular
    threshold seen from the scene's depth: a first pass with the rays' size as the depth
    finds a pose, whose inliers' median depth sets the threshold of the second pass."""
    thr, thr_deg = options.threshold, options.threshold_deg
    R_starts = None if start_c is None else start_c.R_2_1[None]
    parallel = bool(names & set(PLANE_PARALLEL_CLASSES)) or directions_near_plane(rays)
    common = {"max_iterations": options.max_iterations, "seed": options.seed}
    if parallel and thr is None:
        deg = thr_deg if thr_deg is not None else DEFAULT_THRESHOLD_DEG
        # The first pass only sets the depth scale: a lower confidence does.
        first = ransac(corr_c, threshold=math.tan(math.radians(deg)) * rays.size(),
                       confidence=min(options.confidence, _DEPTH_PASS_CONFIDENCE),
                       R_starts=R_starts, **common)
        # The depth is bounded by the rays' own geometry: a wrong first pose (a huge
        # translation in the plane) must not blow the threshold up.
        depth = float(np.clip(_depth_scale(rays.subset(first.inliers), first.pose),
                              DEPTH_BOUNDS[0] * rays.size(), DEPTH_BOUNDS[1] * rays.size()))
        thr, thr_deg = math.tan(math.radians(deg)) * depth, None
        R_starts = first.pose.R_2_1[None]
        notes.append(f"rays nearly parallel to one plane ({'/'.join(sorted(names))}): "
                     f"inliers judged by the ray-ray distance, {thr:.3g} file units "
                     f"({deg:g} deg at the inliers' median depth {depth:.3g})")
    return ransac(corr_c, threshold=thr, threshold_deg=thr_deg, confidence=options.confidence,
                  R_starts=R_starts, **common)


def _global_solve_needed(inliers, result, names: set) -> bool:
    """With a rank-deficient linear system: whether the pose comes from :func:`solve_global`
    (enough inliers, and RANSAC found no good hypothesis, :func:`found_good_hypothesis`; two
    central views always: their rank deficiency is a planar scene's two-fold ambiguity,
    which only the solve's alternatives show)."""
    return bool(inliers.sum() >= minimal.SAMPLE_SIZE and not (
        result is not None and found_good_hypothesis(result, len(inliers))
        and names != {"central"}))


def _global_pose(inliers_c: CorrespondenceSet, pose_c, start_c, kind: str, notes: list):
    """Step 2 (a rank-deficient linear system): :func:`solve_global` on the inliers, seeded
    with RANSAC's and the linear estimate's rotations."""
    extra = [p.R_2_1 for p in (pose_c, start_c) if p is not None]
    solution = solve_global(inliers_c, np.array(extra) if extra else None, residual=kind)
    notes.append("the linear system is rank-deficient: the pose comes from the nonlinear "
                 "solve on all inliers from 48 starting rotations")
    if solution.alternatives:
        notes.append(f"{len(solution.alternatives)} other pose(s) fit as well: "
                     "the data do not choose between them (see nonlinear_solve)")
    return solution


def _refined(rays: RayPairs, pose_c: Pose, inliers, kind: str, result, options, notes,
             start_c: Pose | None = None):
    """Step 3: the refinement on the inliers, canonical frames: after RANSAC with
    ``loss="auto"`` the mixture likelihood (:func:`.mixture._mixture_refinement`), otherwise
    the named loss scaled by the residuals' MAD (plain least squares for "auto"); with
    ``loss="auto"`` also from the linear estimate's pose ``start_c`` (:func:`_lower_minimum`)
    and from the edges of its confidence region (:func:`_edge_restarts`), when it is plain
    least squares of the final inliers (:func:`_final_least_squares`); ``(refinement, final
    inliers, mixture or None, alternatives)``, the last the explanations of the rows with a
    final inlier that holds a direction of the pose alone taken as a wrong match
    (:func:`.alternatives.alternatives`; the mixture's ``holding_rows``)."""
    mixture = None
    if result is not None and options.loss == "auto":
        # The outliers' uniformity is judged over RANSAC's own window when it measured
        # the same residual (its angular one is r / sqrt(2)).
        test_width = None
        if result.residual == kind:
            test_width = (math.sqrt(2.0) * math.radians(result.threshold)
                          if kind == "angular" else result.threshold)
        refinement, inliers, mixture, bound = _mixture_refinement(
            rays, pose_c, inliers, kind,
            widen=options.threshold is None and options.threshold_deg is None,
            seed=options.seed, test_width=test_width)
    else:
        used = rays.subset(inliers)
        plain = "linear" if options.loss == "auto" else options.loss
        refinement = refine(used, pose_c, residual=kind, loss=plain,
                            f_scale=_loss_scale(used, pose_c, kind))
    if refinement.null_space_dim:
        notes.append(f"the refined Jacobian has a null space of dimension "
                     f"{refinement.null_space_dim}: the data do not fix the pose there")
    if result is not None and mixture is None:  # the final inliers are the refined pose's
        scorer = _Scorer(rays, result.residual, math.radians(result.threshold)
                         if result.residual == "angular" else result.threshold, True)
        inliers, _ = scorer.inliers(refinement.pose)
    if options.loss == "auto" and _final_least_squares(refinement, inliers, kind):
        used = rays.subset(inliers)
        if start_c is not None and inliers.all():
            refinement = _lower_minimum(used, refinement, start_c, kind, notes)
        refinement = _edge_restarts(used, refinement, kind, notes)
    others = [] if mixture is None or not mixture["holding_rows"] else alternatives(
        rays, refinement, inliers, mixture["holding_rows"], kind, mixture["sigma"], bound,
        mixture["half_width"])
    return refinement, inliers, mixture, others


#: Above this many final inliers the other starts of :func:`_lower_minimum` and
#: :func:`_edge_restarts` are skipped: each costs a refinement over every row, where local
#: minima of the angular cost are rare.
SECOND_START_ROWS = 50_000


def _final_least_squares(refinement, inliers, kind: str) -> bool:
    """Whether ``refinement`` is plain least squares of the final ``inliers`` (bool, (N,)),
    at most :data:`SECOND_START_ROWS` of them: then a refinement of the same rows from
    another start (:func:`_lower_minimum`, :func:`_edge_restarts`) has a cost to compare."""
    n = int(inliers.sum())
    return n <= SECOND_START_ROWS and refinement.n_used == n and refinement.residual == kind


def _lower_minimum(used: RayPairs, refinement, start_c: Pose, kind: str, notes):
    """The refinement of the final inliers ``used`` (every row: :func:`_refined` asks only
    then) from the linear estimate's pose too (canonical frames), kept when it reaches a
    lower cost: the angular cost has local minima (an x-slit
    pair at 1 px: RANSAC's pose led to one 1.4 % above the optimum, 2.3x its rotation
    error). Both are plain least squares on the same rows, so their costs compare.

    Only when every row is an inlier: the linear estimate then saw the same clean data,
    while with outliers it is a start from contaminated data, and for rays near one plane
    (push-brooms) a refinement from there can slide into the degenerate valley of poses
    whose rays all meet far away, at a lower cost and a wrong rotation. Nor when the other
    minimum puts fewer of the inliers' rays in front of their cameras: on the real stereo
    rig's two-camera files the linear start led to poses 77-166 deg off with every ray
    behind, fitting better than the truth."""
    other = refine(used, start_c, residual=kind)
    if not _lower_and_in_front(used, refinement, other):
        return refinement
    notes.append(f"the refinement from the linear estimate reached a lower minimum "
                 f"(cost {other.cost_after:.6g} against {refinement.cost_after:.6g} from "
                 f"RANSAC's pose): kept")
    return other


def _lower_and_in_front(used: RayPairs, refinement, other) -> bool:
    """Whether the refinement ``other`` of the same rows ``used`` reached a lower minimum than
    ``refinement`` by more than rounding (1e-4 of the cost, and more than residuals of
    1e-13 rad a row: noise-free data have both costs ~1e-29, one as good as the other)
    without putting fewer of their rays in front of the cameras."""
    floor = max(1e-4 * refinement.cost_after, 1e-26 * len(used))
    if not other.cost_after < refinement.cost_after - floor:
        return False
    fronts = front_share(used, np.stack([refinement.pose.R_2_1, other.pose.R_2_1]),
                         np.stack([refinement.pose.t_2_1, other.pose.t_2_1]))
    return not fronts[1] < fronts[0]


#: Restarts of :func:`_edge_restarts`: this many standard deviations along the least
#: determined direction of the rotation, both ways.
EDGE_SIGMAS = 2.0


def _edge_restarts(used: RayPairs, refinement, kind: str, notes):
    """The least squares of the final inliers ``used`` restarted from the edges of its own confidence
    region, the rotation turned by ``EDGE_SIGMAS`` standard deviations both ways along its
    least determined direction (the covariance's largest eigenvalue, where the cost is
    flattest); the lowest minimum is kept (by more than rounding, no fewer rays in front:
    :func:`_lower_and_in_front`).

    The angular cost can have two minima closer than the precision it reports: on a central
    / x-slit pair at 50 % outliers whose final inliers were exactly the true ones, RANSAC's
    pose led to one 0.6 % above the other, 0.096 deg off against the optimum's 0.030 with a
    reported std of 0.047 deg. (Restarts along all three directions found nothing more on
    480 seeds of the outlier bench, at three times the cost: ~15 ms a 200-row pair.) Not
    on fewer rows than a minimal sample, nor without a finite covariance."""
    cov = np.asarray(refinement.covariance)[:3, :3]
    if len(used) < minimal.SAMPLE_SIZE or not np.all(np.isfinite(cov)):
        return refinement
    lam, V = np.linalg.eigh(cov)
    if not lam[-1] > 0.0:
        return refinement
    step = EDGE_SIGMAS * math.sqrt(lam[-1]) * V[:, -1]
    steps = np.stack([step, -step])
    best = refinement
    for R in rotations.exp(steps) @ refinement.pose.R_2_1:
        other = refine(used, Pose(R, refinement.pose.t_2_1), residual=kind)
        if _lower_and_in_front(used, best, other):
            best = other
    if best is not refinement:
        notes.append(f"restarted within its confidence region, the refinement reached a "
                     f"lower minimum (cost {best.cost_after:.6g} against "
                     f"{refinement.cost_after:.6g}): kept")
    return best


def _newly_fixed(determined: dict, start_determined: dict | None) -> list:
    """The parts ``determined`` fixes that the linear estimate (``start_determined``, if
    given) did not."""
    return [k for k, v in determined.items()
            if start_determined and v and not start_determined.get(k, True)]


def _note_newly_fixed(determined: dict, start_determined: dict, refinement, notes: list):
    """Say what the refinement determines that the linear estimate did not."""
    fixed = _newly_fixed(determined, start_determined)
    if fixed:
        notes.append(f"the refined estimate determines the {', '.join(fixed)} that the "
                     f"linear estimate did not (refined Jacobian: null space of dimension "
                     f"{refinement.null_space_dim}, smallest singular value "
                     f"{refinement.singular_values[-1]:.3g} of "
                     f"{refinement.singular_values[0]:.3g})")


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


def ransac_runs(robust: bool | None, n: int, n_min: int) -> bool:
    """Whether :func:`from_linear` runs RANSAC on ``n`` correspondences of classes whose
    linear minimum is ``n_min``: as ``robust`` says, or for None when ``n`` is at least
    ``AUTO_ROBUST_FACTOR`` times ``n_min`` and at least ``AUTO_ROBUST_MIN``."""
    if robust is None:
        return n >= max(AUTO_ROBUST_FACTOR * n_min, AUTO_ROBUST_MIN)
    return bool(robust)


def from_linear(corr: CorrespondenceSet, linear: LinearEstimate, robust: bool | None = None,
                refine: bool = True, seed: int = 0, confidence: float = 0.999,
                max_iterations: int = 10_000, threshold: float | None = None,
                threshold_deg: float | None = None,
                bounds: dict | None = None) -> RobustEstimate | None:
    """What ``estimate(..., robust=, refine=)`` adds to a linear estimate
    (:class:`estimate.LinearEstimate`): LO-RANSAC, the nonlinear solve when the linear system
    is rank-deficient, and the refinement, in the linear estimate's canonical frames.

    Parameters
    ----------
    corr : CorrespondenceSet
        View frames, file units.
    linear : estimate.LinearEstimate
        Read (duck typing, any object with these attributes does): ``fit1``, ``fit2`` (the
        views' classes.ClassFit), ``pose`` (the starting Pose, view frames), ``determined``
        (dict), ``n_min`` (the linear minimum of correspondences, int) and
        ``rank_deficient`` (bool: the linear system leaves the pose to a nonlinear search).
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
    robust = ransac_runs(robust, n, linear.n_min)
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
                           rank_deficient=linear.rank_deficient and n >= minimal.SAMPLE_SIZE)
