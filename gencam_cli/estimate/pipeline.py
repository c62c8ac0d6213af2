"""``estimate(corr)``: the relative pose of two views of general cameras (sections 4-6).

The library call behind ``gencam estimate``, as steps: choose each view's camera class
(classifying that view's rays, a forced model, or given fits: :func:`_fits_for`), estimate
linearly (:func:`linear.estimate_linear`), select the model the data support
(:mod:`selection`), run the robust stage and refinement when asked (:func:`robust.from_linear`),
say in warnings what the data do not determine and why (:func:`_planarity_warnings`,
:func:`_undetermined_warnings`), and report the pose in the input frames
(:class:`EstimateResult`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

# robust (LO-RANSAC, refinement) is imported like any module: it adds ~50 ms to this
# package's ~1 s import (measured), and nothing it imports imports estimate.
from .. import classes, essential, residuals, robust
from ..classes import ClassFit
from ..errors import DegenerateError
from ..rays import CorrespondenceSet, Pose
from .linear import (NEAR_GAP, PLANAR_TOL, LinearEstimate, _class_label, _evidence,
                     _expected_undetermined, _fmt, _loose, _model_name, _rotation_free,
                     estimate_linear)
from .selection import (_forced_too_general, _noise_ladder, _refuse_degenerate,
                        centres_fit_as_well, centres_note, scattered_centres)

#: Beyond this many correspondences the residual summary is computed on a seeded random
#: sample of this size (``"sampled"`` in the JSON says so; ``gencam check`` gives all): its
#: percentiles then scatter by about ``sqrt(p (1 - p) / n)`` in probability (under 0.05
#: percentage points at the 99th), while it took 0.17 s of a million-row estimate at 200,000.
RESIDUAL_SAMPLE = 50_000


@dataclass(frozen=True)
class EstimateOptions:
    """What :func:`estimate` is asked: the keywords of ``estimate(corr, ...)``.

    Attributes
    ----------
    model : str, optional
        Force this class (:data:`classes.MODEL_CLASSES`) for both views.
    fits : (ClassFit, ClassFit), optional
        The views' classes with their canonical frames (e.g. from a classify result of the
        whole camera); overrides ``model``.
    strict : bool
        Raise :class:`DegenerateError` (exit 1) instead of answering with a warning when the
        data cannot determine what the model asks (a model more general than the data, a
        degenerate configuration).
    model1, model2 : str, optional
        Force a class per view (mixed pairs).
    tol : float, optional
        Tolerance of :func:`classes.classify` (file units) when classifying the views.
    seed : int
        Seeds the subsamples and the RANSAC sampler.
    robust : bool or None
        LO-RANSAC against wrong matches (:func:`robust.from_linear`); None: when there are
        at least twice the linear minimum of correspondences (what ``gencam estimate``
        does).
    refine : bool
        Refine the pose on the inliers (:mod:`refine`: angular error, covariance, the
        Jacobian's verdict on what is determined); a rank-deficient linear system is then
        solved nonlinearly.
    confidence, max_iterations, threshold, threshold_deg
        RANSAC's stopping confidence, its sample limit, and the inlier limit on the ray-ray
        distance (file units) or on the angular residual (degrees): :func:`robust.ransac`.
    max_rotation_std_deg, max_t_std : float, optional
        With ``refine``: a part of the pose is determined only when its refined standard
        deviation is within these bounds (rotation in degrees, t as a share of |t|; defaults
        :data:`robust.DETERMINED_BOUNDS`); with ``strict`` a part the classes can determine
        but the data do not raises :class:`DegenerateError`.
    """

    model: str | None = None
    fits: tuple | None = None
    strict: bool = False
    model1: str | None = None
    model2: str | None = None
    tol: float | None = None
    seed: int = 0
    robust: bool | None = False
    refine: bool = False
    confidence: float = 0.999
    max_iterations: int = 10_000
    threshold: float | None = None
    threshold_deg: float | None = None
    max_rotation_std_deg: float | None = None
    max_t_std: float | None = None

    def robust_keywords(self) -> dict:
        """The keywords of :func:`robust.from_linear`."""
        return dict(robust=self.robust, refine=self.refine, seed=self.seed,
                    confidence=self.confidence, max_iterations=self.max_iterations,
                    threshold=self.threshold, threshold_deg=self.threshold_deg,
                    bounds=self.bounds())

    def bounds(self) -> dict:
        """The precision bounds of ``determined`` (:func:`robust.precision_verdict`)."""
        return {"rotation_std_deg": self.max_rotation_std_deg, "t_std_relative": self.max_t_std}


@dataclass(frozen=True, eq=False)
class EstimateResult:
    """What ``gencam estimate`` reports: :func:`estimate`'s answer, its JSON ``to_json()``
    (CONVENTIONS.md).

    Attributes
    ----------
    pose : Pose
    determined : dict
        ``{"rotation", "translation", "scale"}`` (CONVENTIONS.md).
    model : dict
        ``{"view1": class, "view2": class}``.
    linear : LinearEstimate
        The estimate and its evidence.
    residuals : dict or None
        ``residuals.check`` of the pose on the correspondences.
    warnings : list of str
    selection : dict or None
        How the classes were chosen when the rays were classified again at looser tolerances
        (see :func:`selection._noise_ladder`).
    robust : dict or None
        What robust estimation and refinement add (:meth:`robust.RobustEstimate.to_json`:
        ``n_inliers``, ``inlier_mask``, ``robust``, ``refine``, ...) when they ran; the pose,
        ``determined`` and the essential matrix are then theirs, the residuals are over the
        inliers.
    precision : dict or None
        Without robust estimation and refinement, what the linear pose is worth as it is
        (:func:`robust.unrefined_precision`: the standard deviations, the bounds).
    """

    pose: Pose
    determined: dict
    model: dict
    linear: LinearEstimate
    residuals: dict | None = None
    warnings: list = field(default_factory=list)
    selection: dict | None = None
    robust: dict | None = None
    precision: dict | None = None

    def to_json(self) -> dict:
        out = {**self.pose.to_json(), "model": dict(self.model),
               "determined": dict(self.determined)}
        out.update(self.linear.to_json())
        if self.selection is not None:
            out["model_selection"] = self.selection
        if self.robust is not None:
            extra = dict(self.robust)
            out["essential"] = {**out["essential"], "matrix": extra.pop("essential_matrix")}
            out.update(extra)
        if self.precision is not None:
            out["precision"] = dict(self.precision)
        if self.residuals is not None:
            out["residuals"] = self.residuals
        out["warnings"] = list(self.warnings)
        return out


def estimate(corr: CorrespondenceSet, options: EstimateOptions | None = None, /,
             **keywords) -> EstimateResult:
    """Estimate the pose ``X_2 = R X_1 + t`` of two views from ray correspondences.

    Parameters
    ----------
    corr : CorrespondenceSet
        N correspondences, each view in its own frame (file units).
    options : EstimateOptions, optional
        What is asked (defaults: classify both views, the linear estimate alone).
    **keywords
        Fields of :class:`EstimateOptions` (``model``, ``fits``, ``strict``, ``model1``,
        ``model2``, ``tol``, ``seed``, ``robust``, ``refine``, ``confidence``,
        ``max_iterations``, ``threshold``, ``threshold_deg``, ``max_rotation_std_deg``,
        ``max_t_std``), over ``options``: ``estimate(corr, model="axial", robust=True)``.

    Returns
    -------
    EstimateResult

    Raises
    ------
    InputError
        Fewer correspondences than the classes need, rays a class cannot fit.
    DegenerateError
        Rays of a degenerate class; with ``strict``, a model more general than the data or a
        pose the data do not determine (the error carries the evidence and the result).
    """
    if options is not None and not isinstance(options, EstimateOptions):
        raise TypeError(f"estimate(corr, options): options must be EstimateOptions, got "
                        f"{type(options).__name__} (give the other settings as keywords)")
    opts = replace(options or EstimateOptions(), **keywords)
    fit1, fit2, how = _fits_for(corr, opts)
    lin = estimate_linear(corr, fit1, fit2, seed=opts.seed,
                          near_spaces=not _ransac_follows(corr, fit1, fit2, opts))
    selection, warnings, rob = None, [], None
    if how == "classified" and opts.tol is None:
        lin, selection, warnings = _classified_selection(corr, lin, opts.seed, opts.refine)
    elif how != "classified":
        # Section 3: a class's estimator on rays of a sub-class has a multi-dimensional
        # solution space, exact without noise, only near under noise (where the exact null
        # space is 1-dimensional and any pose extracted from it may be far off). Wrong
        # matches would blur the comparison: it is made on the robust stage's inliers.
        rob = _robust_stage(corr, lin, opts)
        inliers = None if rob is None or rob.inliers.all() or not rob.inliers.any() \
            else rob.inliers
        specific = _forced_too_general(corr, lin, opts.tol, opts.seed, inliers,
                                       None if rob is None else rob.pose.R_2_1,
                                       given=how == "given")
        if specific is not None:
            swapped = _too_general_result(corr, lin, specific, opts)
            if swapped is not None:
                return swapped
            warnings.append(_refused_swap_message(lin, specific))
    ladder_notes = list(warnings)
    warnings += _planarity_warnings(lin)
    notes, failure = _undetermined_warnings(lin, warnings)
    rob = _robust_stage(corr, lin, opts) if rob is None else rob
    result = _result(corr, lin, warnings, opts, rob, selection, linear_notes=notes)
    if how == "classified" and opts.tol is None and scattered_centres(lin, result.determined):
        result, lin, failure = _centred(corr, lin, rob, ladder_notes, opts, selection,
                                        (result, lin, failure))
    if opts.strict:
        _raise_if_misfit(corr, lin, result)
        _raise_if_undetermined(corr, lin, result, failure)
    return result


def _centred(corr, lin: LinearEstimate, rob, ladder_notes, opts: EstimateOptions, selection,
             as_classified: tuple) -> tuple:
    """``(result, LinearEstimate, failure)`` with both views central when the rays through
    their centres fit as well (:func:`selection.centres_fit_as_well`, on the robust stage's
    inliers), else ``as_classified`` (the same triple), its selection then carrying the
    test's evidence."""
    inliers = None if rob is None or rob.inliers.all() or not rob.inliers.any() \
        else rob.inliers
    fits, evidence = centres_fit_as_well(corr, lin.pose if rob is None else rob.pose,
                                         inliers, opts.seed)
    if evidence is None:
        return as_classified
    selection = {**(selection or {}), "centres": evidence}
    if not evidence["nested_test"]["pass"]:
        return (replace(as_classified[0], selection=selection),) + as_classified[1:]
    central = estimate_linear(corr, *fits, seed=opts.seed,
                              near_spaces=not _ransac_follows(corr, *fits, opts))
    warnings = ladder_notes + [centres_note(lin, evidence)] + _planarity_warnings(central)
    notes, failure = _undetermined_warnings(central, warnings)
    return _result(corr, central, warnings, opts, _robust_stage(corr, central, opts),
                   selection, linear_notes=notes), central, failure


def _central_misfit(result: EstimateResult) -> dict | None:
    """The evidence of :func:`robust.central_misfit` in ``result``, or None."""
    return (result.robust or {}).get("refine", {}).get("central_misfit")


def _raise_if_misfit(corr, lin: LinearEstimate, result: EstimateResult):
    """``strict``: raise :class:`DegenerateError` when a central view's rays do not pass
    through one point (:func:`robust.central_misfit`), with the evidence and the result."""
    misfit = _central_misfit(result)
    if misfit:
        where = f"{corr.name}: " if corr.name else ""
        raise DegenerateError(where + robust.misfit_note(misfit, (lin.fit1, lin.fit2)),
                              evidence={"central_misfit": misfit}, result=result.to_json())


def _fits_for(corr, opts: EstimateOptions):
    """(fit1, fit2, how): the classes of both views and how they were chosen (``"given"``
    fits, ``"forced"`` model names fitted to the rays, or ``"classified"`` at ``opts.tol``)."""
    if opts.fits is not None:
        fit1, fit2 = opts.fits
        return fit1, fit2, "given"
    names = (opts.model1 or opts.model, opts.model2 or opts.model)
    out = []
    for rays, name, view in ((corr.view1, names[0], 1), (corr.view2, names[1], 2)):
        if name is not None:
            out.append(classes.non_central() if name == "non_central"
                       else classes.fit_class(rays, name))
            continue
        c = classes.classify(rays, opts.tol)
        if c.fit is None:
            raise classes.degenerate_error(c, view, corr.name)
        out.append(c.fit)
    how = "forced" if any(names) else "classified"
    return out[0], out[1], how


def _ransac_follows(corr, fit1, fit2, opts: EstimateOptions) -> bool:
    """Whether the robust stage will run RANSAC (:func:`robust.ransac_runs`; never for two
    central_infinite views, :func:`_robust_stage`). The linear estimate of every row then
    only seeds it, and is extracted from its exact null space alone: wrong matches make the
    system look nearly degenerate, and searching its larger candidate spaces was the largest
    cost of a 200-row pair. (Its rank deficiency still calls the nonlinear solve when RANSAC
    finds no good hypothesis: :attr:`LinearEstimate.rank_deficient`.)"""
    if fit1.name == fit2.name == "central_infinite":
        return False
    n_min = essential.factor_map(fit1.basis, fit2.basis).n_min
    return robust.ransac_runs(opts.robust, len(corr), n_min)


def _classified_selection(corr, lin: LinearEstimate, seed: int, refined: bool = False):
    """(lin, selection, warnings) for views classified at the noise-free default tolerance:
    the noise ladder (:func:`selection._noise_ladder`; ``refined``: the pose will be
    refined) when a view is non-central or the system is degenerate for these classes;
    otherwise the estimate stands once neither view is a degenerate class at the ladder's
    loosest tolerance (else :class:`DegenerateError`)."""
    if ("non_central" in (lin.fit1.name, lin.fit2.name)
            or lin.extraction.evidence.get("near_degenerate")
            or _loose(lin, lin.determined)):
        return _noise_ladder(corr, lin, seed, refined)
    _refuse_degenerate(corr, seed)
    return lin, None, []


def _too_general_result(corr, lin0: LinearEstimate, specific, opts: EstimateOptions):
    """The result with the specific classes ``specific`` (:func:`_forced_too_general`'s
    (LinearEstimate, selection, message)) found for the forced classes of ``lin0``; with
    ``strict`` a :class:`DegenerateError` carrying it. None when those classes make a view
    central whose rays then miss one point (:func:`robust.central_misfit`): the linear
    estimates they were compared by fitted no better than the forced one, which is kept
    (an axial model forced on a noise-free rig was swapped for central, 1.07 deg off,
    where the forced model gives the exact pose)."""
    lin, selection, msg = specific
    result = _result(corr, lin, [msg], opts, _robust_stage(corr, lin, opts), selection)
    if _central_misfit(result):
        return None
    if opts.strict:
        where = f"{corr.name}: " if corr.name else ""
        raise DegenerateError(where + msg, evidence={**_evidence(lin0),
                                                     "model_selection": selection},
                              result=result.to_json())
    return result


def _refused_swap_message(lin0: LinearEstimate, specific) -> str:
    """The warning of a sub-class that :func:`_too_general_result` did not take."""
    lin = specific[0]
    forced, other = _class_label(lin0.fit1, lin0.fit2), _class_label(lin.fit1, lin.fit2)
    return (f"model {forced} looked more general than the data ({other}'s linear estimate "
            f"fits as well), but under {other} the rays of a central view do not pass through "
            f"one point (refined, they fit far worse through the centre than as given): the "
            f"forced model is kept")


def _planarity_warnings(lin: LinearEstimate) -> list:
    """The warning of a planar scene: two central views related by a homography, or a thin
    scene on which the system is nearly degenerate (``lin``'s extraction evidence)."""
    ev = lin.extraction.evidence
    planarity = ev.get("planarity", np.nan)
    if ev.get("homography", {}).get("planar"):
        h = ev["homography"]
        return [
            f"the rays of the two central views are related by a homography (a planar scene, "
            f"e.g. a calibration board, or too little parallax; gap of its smallest singular "
            f"values {h['homography_gap']:.2g} against the 8-point system's "
            f"{h['essential_gap']:.2g}): the 8-point system is degenerate on it (null space "
            f"of dimension {lin.null_dim}, smallest singular values "
            f"{_fmt(lin.singular_values[-3:])}); the pose is not determined linearly, a "
            f"robust/nonlinear estimate solves it"]
    if planarity < PLANAR_TOL and ev.get("near_degenerate"):
        return [
            f"the scene is planar (thickness {planarity:.2g} of its extent) and the linear "
            f"system nearly degenerate on it (smallest singular values "
            f"{_fmt(lin.singular_values[-3:])}): check the estimate (a robust/nonlinear "
            f"estimate is better conditioned)"]
    return []


def _undetermined_warnings(lin: LinearEstimate, warnings: list):
    """(new warnings, failure): what the linear system says of a multi-dimensional (exact or
    near) solution space and of parts of the pose the data leave free beyond what the classes
    do; ``failure`` is the message a ``strict`` estimate raises (None when nothing the classes
    could determine is free), naming its cause among ``warnings`` (a homography, a plane)."""
    skipped = lin.extraction.evidence.get("near_spaces_skipped")
    if all(lin.determined.values()) and lin.null_dim <= 1 and not skipped:
        return [], None
    notes = []
    undetermined = [k for k, v in lin.determined.items() if not v]
    exact = lin.extraction.evidence.get("null_dim_exact", lin.null_dim)
    outcome = ("the pose was recovered from that solution space" if not undetermined
               else "the data do not fix the pose")
    if lin.null_dim > 1 and exact >= lin.null_dim:
        notes.append(f"the linear system has a null space of dimension {lin.null_dim} "
                     f"(rank {lin.unknowns - lin.null_dim} of {lin.unknowns}): {outcome}")
    elif lin.null_dim > 1:
        notes.append(f"the linear system is nearly degenerate (its {lin.null_dim} "
                     f"smallest singular values {_fmt(lin.singular_values[-lin.null_dim:])} "
                     f"are within a factor {NEAR_GAP:g}; exact null space of dimension "
                     f"{exact}): the pose was "
                     f"taken from that {lin.null_dim}-dimensional candidate space, where "
                     f"it fits the data best" + ("" if not undetermined
                                                 else "; the data do not fix the pose"))
    elif skipped:
        k = skipped[-1]
        notes.append(f"the linear system is nearly degenerate (its {k} smallest singular "
                     f"values {_fmt(lin.singular_values[-k:])} are within a factor "
                     f"{NEAR_GAP:g}; exact null space of dimension {exact}): robust "
                     f"estimation started from its exact null space, without searching the "
                     f"larger candidate spaces")
    if not undetermined or _expected_undetermined(lin) == set(undetermined):
        return notes, None
    msg = (f"the data do not determine the {', '.join(undetermined)} of the pose "
           f"(model {_class_label(lin.fit1, lin.fit2)})")
    notes.append(msg)
    cause = next((w for w in warnings + notes if "homography" in w or "planar" in w), None)
    return notes, msg if cause is None else f"{msg}: {cause}"


def _raise_if_undetermined(corr, lin: LinearEstimate, result: EstimateResult, failure):
    """``strict``: raise :class:`DegenerateError` when the pose leaves free a part the classes
    can determine: ``failure`` (the linear system's verdict) unless robust estimation or
    refinement fixed it, or the final verdict (the precision, refined or of the pose
    unrefined, and the alternatives) when it leaves free a part the linear system fixed."""
    loose = _loose(lin, result.determined)
    rob = result.robust or {}
    precision = rob.get("refine", {}).get("precision", rob.get("precision", result.precision))
    if failure is not None and (precision is None or (loose and loose <= _loose(
            lin, lin.determined))):
        raise DegenerateError(failure, evidence=_evidence(lin), result=result.to_json())
    if loose:
        where = f"{corr.name}: " if corr.name else ""
        raise DegenerateError(f"{where}the data do not determine the {', '.join(sorted(loose))} "
                              f"of the pose to the required precision (model "
                              f"{_class_label(lin.fit1, lin.fit2)})",
                              evidence={**_evidence(lin), "precision": precision},
                              result=result.to_json())


def _result(corr, lin: LinearEstimate, warnings, opts: EstimateOptions, rob, selection=None,
            linear_notes=()) -> EstimateResult:
    """The result of ``lin``, with what robust estimation and refinement added when ``opts``
    asked for them (``rob``: :func:`_robust_stage` run on ``lin``, None when they do not
    apply), and the residuals of its pose (over the inliers when robust estimation ran).

    ``linear_notes`` (:func:`_undetermined_warnings`) follow ``warnings``; they judge the
    linear system of every row, and when the robust stage then rejected rows they say so:
    wrong matches alone make that system look degenerate (its smallest singular values
    alike), while the pose and what it determines are the robust stage's."""
    rejected = 0 if rob is None or rob.ransac is None else int(np.count_nonzero(~rob.inliers))
    if rejected:
        linear_notes = [f"linear estimate on all {len(corr)} correspondences, {rejected} of "
                        f"which robust estimation then rejected: {note}"
                        for note in linear_notes]
    warnings = list(warnings) + list(linear_notes)
    if rob is None and _rotation_free(lin):
        warnings.append(f"{_class_label(lin.fit1, lin.fit2)}: the rotation is not determined "
                        "by any method, so robust estimation and refinement do not apply: "
                        "the linear estimate stands (one member of the solution family)")
    pose, determined, extra, rows, precision = lin.pose, dict(lin.determined), None, None, None
    if rob is None and not _rotation_free(lin):
        determined, precision, notes = robust.unrefined_precision(
            corr, lin.fit1, lin.fit2, lin.pose, determined, bounds=opts.bounds(),
            seed=opts.seed)
        warnings += notes
    if rob is not None:
        pose, determined = rob.pose, dict(rob.determined)
        extra = {**rob.to_json(), "essential_matrix": _essential_of(pose, lin).tolist()}
        warnings = list(warnings) + list(rob.notes)
        if rob.inliers.any() and not rob.inliers.all():
            rows = np.flatnonzero(rob.inliers)
    res = _residual_summary(corr, pose, determined, rows)
    if rob is not None and rob.ransac is not None:
        res = {**res, "on": "inliers"}
    model = {"view1": _model_name(lin.fit1), "view2": _model_name(lin.fit2)}
    return EstimateResult(pose, determined, model, lin, res, list(warnings), selection, extra,
                          precision)


def _residual_summary(corr, pose: Pose, determined: dict, rows=None) -> dict:
    """:func:`residuals.check` of ``pose`` on the correspondences ``rows`` (indices into
    ``corr``; all without), on a seeded sample of :data:`RESIDUAL_SAMPLE` of them beyond
    that many (the JSON says so). The sample is drawn among the indices: a million-row
    estimate's inliers are not copied to be sampled."""
    n = len(corr) if rows is None else len(rows)
    idx = rows
    if n > RESIDUAL_SAMPLE:
        pick = np.sort(np.random.default_rng(0).choice(n, RESIDUAL_SAMPLE, replace=False))
        idx = pick if rows is None else rows[pick]
    res = residuals.check(corr if idx is None else corr.subset(idx), pose,
                          determined=determined)
    if n > RESIDUAL_SAMPLE:
        res = {**res, "sampled": True, "n_sampled": RESIDUAL_SAMPLE, "n_correspondences": n}
    return res


def _essential_of(pose: Pose, lin: LinearEstimate) -> np.ndarray:
    """The reduced essential matrix of ``pose`` in the linear estimate's canonical frames."""
    R_c, t_c = essential.canonical_pose(pose.R_2_1, pose.t_2_1, lin.fit1, lin.fit2)
    return essential.reduced_essential(R_c, t_c, lin.fit1.basis, lin.fit2.basis)


def _robust_stage(corr, lin: LinearEstimate, opts: EstimateOptions):
    """:func:`robust.from_linear` on ``lin``, unless the classes leave the rotation
    undetermined whatever the data (two central_infinite views: a one-parameter family):
    then no refinement can choose a member, and it only wanders along the family (its
    angular error is not even suited to parallel rays), so None and the linear estimate
    stands."""
    if _rotation_free(lin):
        return None
    return robust.from_linear(corr, lin, **opts.robust_keywords())


def fit_from_json(obj: dict, where: str = "") -> ClassFit:
    """The ClassFit of a ``gencam classify`` result: :meth:`classes.ClassFit.from_json`."""
    return ClassFit.from_json(obj, where)
