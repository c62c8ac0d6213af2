"""Model selection: which camera classes the rays support (paper section 3, Table 1).

A class's estimator on rays of a sub-class has a multi-dimensional solution space (exactly
without noise, nearly under noise), so a model more general than the rays does not determine
the pose. Two selections share one rule, :func:`_select` (the most specific candidate whose
fit passes :func:`nested_test` against the best fit):

- :func:`_noise_ladder`: classified views, classified again at the looser tolerances of
  :data:`LADDER` (measured rays are noisy); also reports an elliptic linear congruence
  (:func:`_congruence_evidence`) and refuses rays near a degenerate class
  (:func:`_refuse_degenerate`).
- :func:`_forced_too_general`: a forced (or given) model, tested against its sub-classes
  (:data:`SUBCLASSES`).

Candidates are compared by their RMS angular residual (degrees, scale-free) on a seeded
sample of at most ``_LADDER_SAMPLE`` correspondences.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .. import classes, residuals
from ..errors import DegenerateError, InputError
from ..essential import canonical_pose
from ..rays import Pose
from ..refine import refine
from ..robust.frames import to_canonical, view_pose
from ..stats import f_quantile
from .linear import (NEAR_GAP, LinearEstimate, _class_label, _degenerate, _fmt, _model_name,
                     estimate_linear, system_gap)

#: Tolerances, relative to each view's extent, at which the views are classified again when
#: the noise-free default leaves one non-central (or the system nearly degenerate): measured
#: rays are noisy, and a model more general than the rays is degenerate (section 3).
LADDER = (1e-4, 1e-3, 1e-2)
# Correspondences on which the candidates' residuals are compared, and rays per view
# classified again.
_LADDER_SAMPLE = 2000
_LADDER_CLASSIFY = 20000

# Misfit of a pose to its candidate space at or below which the fit is exact (rounding).
_EXACT_MISFIT = 1e-8

#: The classes whose rays are all rays of a class (Table 1): the class's estimator has a
#: multi-dimensional solution space on them (section 3).
SUBCLASSES = {
    "non_central": ("axial", "axial_infinite", "x_slit", "x_slit_infinite", "central",
                    "central_infinite", classes.LINEAR_COMPLEX),
    classes.LINEAR_COMPLEX: ("axial", "axial_infinite", "x_slit", "x_slit_infinite",
                             "central", "central_infinite"),
    "axial": ("x_slit", "x_slit_infinite", "central"),
    "axial_infinite": ("x_slit_infinite", "central_infinite"),
}
# Relative floor of the RMS angular residual (deg) at which noise-free candidates tie.
_RMS_FLOOR = 1e-9


#: Significance level of the nested-model test of :func:`nested_test`: a more specific model
#: is rejected when its worse fit would be this unlikely under the noise alone.
SELECTION_ALPHA = 1e-3


def nested_test(rms_specific: float, p_specific: int, rms_general: float, p_general: int,
                n: int, alpha: float = SELECTION_ALPHA) -> dict:
    """F-test of a specific model against a more general one on the same n residuals.

    Under Gaussian angular noise the sums of squared angular residuals of the two fits,
    ``RSS = n rms^2``, are sigma^2 chi-square with ``n - p`` degrees of freedom, p the
    unknowns of each model's linear system (the rank of its essential map: 18 for two
    non-central views, 9 for two central ones). The specific model explains the data as well
    as the general one when ::

        F = ((RSS_s - RSS_g) / (p_g - p_s)) / (RSS_g / (n - p_g))

    is within the ``1 - alpha`` quantile of F(p_g - p_s, n - p_g): the sampling scatter of the
    RMS at this n (about ``1 / sqrt(2 n)``), not a fixed factor. RMS values below
    :data:`_RMS_FLOOR` tie (noise-free data). Returns the JSON-ready evidence with ``"pass"``.
    """
    dfn = max(p_general - p_specific, 1)
    dfd = max(n - p_general, 1)
    rss_g = n * max(rms_general, _RMS_FLOOR) ** 2
    rss_s = n * max(rms_specific, _RMS_FLOOR) ** 2
    F = (rss_s - rss_g) / dfn / (rss_g / dfd)
    critical = f_quantile(dfn, dfd, 1.0 - alpha)
    return {"F": float(F), "critical": critical, "dof": [dfn, dfd], "alpha": alpha,
            "pass": bool(F <= critical or rms_specific <= _RMS_FLOOR)}


def _select(cands, n: int, specificity) -> tuple:
    """The most specific of ``cands`` (tuples whose ``[-2]`` is a LinearEstimate and ``[-1]``
    its RMS angle on n residuals) that passes :func:`nested_test` against the best-fitting
    one; ``specificity`` orders them (smallest first). Returns (candidate, tests), ``tests``
    the evidence of each candidate in order."""
    best = min(cands, key=lambda c: c[-1])
    tests = [nested_test(c[-1], c[-2].unknowns, best[-1], best[-2].unknowns, n)
             for c in cands]
    chosen = min((c for c, t in zip(cands, tests) if t["pass"]), key=specificity)
    return chosen, tests


def _rms_angle_deg(corr, pose: Pose) -> float:
    """RMS angular residual (degrees, scale-free) of a pose: how model selection compares
    candidate classes."""
    a = residuals.residuals(corr, pose).angle_deg
    return float(np.sqrt(np.mean(a[np.isfinite(a)] ** 2)))


def _classified_views(corr, rng: np.random.Generator) -> tuple:
    """Both views' rays to classify again: all of them up to ``_LADDER_CLASSIFY``, else a
    sample of that many drawn from ``rng`` (view 1's first). A camera's class does not need
    a million rays."""
    n = len(corr)
    if n <= _LADDER_CLASSIFY:
        return corr.view1, corr.view2
    return tuple(v.subset(rng.choice(n, _LADDER_CLASSIFY, replace=False))
                 for v in (corr.view1, corr.view2))


def _pair_json(lin: LinearEstimate) -> dict:
    """``{"view1": model, "view2": model}`` of a candidate."""
    return {"view1": _model_name(lin.fit1), "view2": _model_name(lin.fit2)}


# --- classified views: the noise ladder ------------------------------------------------------

def _noise_ladder(corr, lin0: LinearEstimate, seed: int, refined: bool = False):
    """Model selection for rays that may be noisy: classify both views at the tolerances of
    :data:`LADDER`, estimate with each new pair of classes, and keep the most specific pair
    whose estimate fits (RMS angular residual, scale-free) as well as the best by
    :func:`nested_test` (the sampling scatter at this N, not a fixed factor). Rays that are a
    degenerate class of Table 1 within 1e-2 of their extent raise :class:`DegenerateError`.

    ``refined``: the pose will be refined on the rays as given (:func:`_refined_choice`):
    the most specific pair is kept unless it is two central views that fail the test.

    Rays that form an elliptic linear congruence at some tolerance are reported
    (``selection["congruence"]`` and a warning): the 17-point system is degenerate on them.

    Returns (LinearEstimate, selection dict for the JSON, list of warnings).
    """
    rng = np.random.default_rng(seed)
    n = len(corr)
    sub = corr.subset(rng.choice(n, _LADDER_SAMPLE, replace=False)) if n > _LADDER_SAMPLE \
        else corr
    cands, congruence = _ladder_candidates(corr, lin0, _classified_views(corr, rng), sub,
                                           seed)
    (k, lin, rms), tests = _select(cands, len(sub), lambda c: -c[0])
    rule = "nested_test"
    if refined:
        (k, lin, rms), rule = _refined_choice(cands, tests), "most_specific"
    selection = {"tolerance_relative": k, "rms_angle_deg": rms, "rule": rule, "candidates": [
        {"model": _pair_json(c[1]), "tolerance_relative": c[0], "rms_angle_deg": c[2],
         "unknowns": c[1].unknowns, "nested_test": test} for c, test in zip(cands, tests)]}
    notes = []
    if lin is not lin0:
        why = (f"whose estimate fits as well (RMS angular residual {rms:.3g} deg, against "
               f"{cands[0][2]:.3g})" if rule == "nested_test" else
               "the most specific class they fit (the refined pose fits the rays as given "
               f"whatever their class; linear RMS angular residual {rms:.3g} deg, against "
               f"{cands[0][2]:.3g})")
        notes.append(
            f"the rays are {_class_label(lin0.fit1, lin0.fit2)} at the noise-free default "
            f"tolerance but {_class_label(lin.fit1, lin.fit2)} within {k:g} of their extent, "
            f"{why}: estimated with it (--tol or --classify1 decide instead)")
    if congruence is not None and "non_central" in _pair_json(lin).values():
        selection["congruence"] = congruence
        notes.append(_congruence_note(congruence, lin.extraction.misfit))
        # Whatever the extraction's algebra said of its candidate space: a 4-dimensional
        # span of line space leaves the 17-point system without a unique solution, unless
        # the pose fits the exact null space exactly (noise-free rays: misfit ~1e-14).
        if lin.extraction.misfit > _EXACT_MISFIT:
            lin = replace(lin, determined={"rotation": False, "translation": False,
                                           "scale": False})
    return lin, selection, notes


def _refined_choice(cands, tests) -> tuple:
    """The rung of :func:`_noise_ladder` when the pose will be refined: the most specific
    (loosest tolerance), unless both its views are central and it fails
    :func:`nested_test`, then the next.

    The nested test compares the RMS angles of the candidates' linear poses. Where the
    classes leave the pose its 6 unknowns, the refinement then fits the same rays as given
    for every candidate, so that comparison measures only how well each linear estimator
    does: on 100 noisy rays of an axial rig the axial estimate was 11 % above the
    non-central one (F = 19) in two pairs of three, the single estimate said non_central,
    and a batch's shared classes differed from it. Refined from each linear pose instead,
    the fits differ only by the local minimum reached (on a noisy push-broom, one 87 deg
    off had the lowest cost, 111 of its 300 rays behind the cameras): no test of fits
    separates them.
    Two central views fix the scale (5 unknowns): that stays a nested model, tested."""
    def central(c):
        return c[1].fit1.name == c[1].fit2.name == "central"
    return max((c for c, t in zip(cands, tests) if t["pass"] or not central(c)),
               key=lambda c: c[0])


def _ladder_candidates(corr, lin0: LinearEstimate, views, sub, seed: int):
    """The rungs of the ladder: ``[(tolerance, LinearEstimate, RMS angle on sub)]``, the
    noise-free ``lin0`` first (tolerance 0), then one per new pair of classes the views'
    rays (``views``) fall in at a tolerance of :data:`LADDER` (relative to their extent);
    and the congruence evidence of the first elliptic congruence met (or None).

    Raises :class:`DegenerateError` at the first rung where a view is a degenerate class."""
    extents = [classes.extent(v) for v in views]
    cands = [(0.0, lin0, _rms_angle_deg(sub, lin0.pose))]
    seen = {(lin0.fit1.name, lin0.fit2.name)}
    congruence = None
    for k in LADDER:
        cs = [classes.classify(v, k * e) for v, e in zip(views, extents)]
        bad = [(view, c) for view, c in enumerate(cs, 1) if c.fit is None]
        if bad:
            # Rays this close to a degenerate configuration fit many poses about equally:
            # whatever the residuals say, no estimate of them is to be trusted.
            view, c = bad[0]
            raise classes.degenerate_error(c, view, corr.name, rel_tol=k)
        for view, c in enumerate(cs, 1):
            if congruence is None and c.pencil == "elliptic" and c.name == "non_central":
                congruence = _congruence_evidence(c, view, k)
        key = (cs[0].fit.name, cs[1].fit.name)
        if key in seen:
            continue
        seen.add(key)
        try:
            lin = estimate_linear(corr, cs[0].fit, cs[1].fit, seed=seed)
        except (InputError, DegenerateError):
            continue
        cands.append((k, lin, _rms_angle_deg(sub, lin.pose)))
    return cands, congruence


def _congruence_note(congruence: dict, misfit: float) -> str:
    """The warning of non-central rays that form an elliptic linear congruence."""
    return (
        f"the rays of view {congruence['view']} form an elliptic linear congruence within "
        f"{congruence['tolerance_relative']:g} of their extent (classify: null space of "
        f"dimension {congruence['null_dim']}, smallest singular values "
        f"{_fmt(congruence['singular_values'][-3:])}; pencil form eigenvalues "
        f"{_fmt(congruence['form_eigenvalues'])} of one sign: no real line meets every "
        f"ray): non-central, but they span only 4 dimensions of line space, so the "
        f"17-point system is degenerate on them (no reduced system exists for this "
        f"class)" + ("" if misfit <= _EXACT_MISFIT else
                     ": the linear estimate determines none of the pose, it is one "
                     "member of that solution space (a robust/nonlinear estimate may "
                     "fix it)"))


def _refuse_degenerate(corr, seed: int):
    """Raise, as :func:`_noise_ladder` does, when either view's rays are a degenerate class
    of Table 1 within the loosest tolerance of :data:`LADDER`: also when the noise-free
    classes needed no ladder (noisy coplanar rays through one centre are central at the
    default tolerance, and their 8-point estimate looks determined but is not)."""
    k = LADDER[-1]
    views = _classified_views(corr, np.random.default_rng(seed))
    for view, rays in enumerate(views, 1):
        c = classes.classify(rays, k * classes.extent(rays))
        if c.fit is None:
            raise classes.degenerate_error(c, view, corr.name, rel_tol=k)


def _congruence_evidence(c: classes.Classification, view: int, k: float) -> dict:
    """Why the 17-point system is degenerate on an elliptic linear congruence: the
    classification's null space and the pencil's definite form (JSON-ready)."""
    return {"view": view, "type": c.pencil, "tolerance_relative": k, "null_dim": c.null_dim,
            "singular_values": c.singular_values.tolist(),
            "form_eigenvalues": c.pencil_form.tolist()}


# --- rays of a centre, scattered ----------------------------------------------------------

#: Rows beyond this many robust standard deviations (1.4826 x the median absolute angular
#: residual) of the pose asked about are left out of :func:`centres_fit_as_well`'s test: its
#: Gaussian rows (angles within ~5 sigma) stay, the tails of a robust stage's window go.
_CENTRES_TRIM_SIGMAS = 3.0
#: The share of rows that must stay: more beyond says wrong matches among them (without a
#: robust stage, or one that failed), which would inflate both sums alike and pass any test.
_CENTRES_MIN_KEPT = 0.9


def scattered_centres(lin: LinearEstimate, determined: dict) -> bool:
    """Whether :func:`centres_fit_as_well` should be asked of a classified estimate: its
    classes are central or non-central only, one at least non-central, and its pose leaves
    the scale undetermined.

    The ladder's tolerances are relative to a view's extent, which for rays of one centre
    is the scatter of their origins: a pinhole calibrated as a general camera, its origins
    within noise of the centre, is non-central at every rung. The non-central fit then
    takes the scatter for parallax and drifts to where it no longer matters (|t| ~ 1e10,
    translation and scale undetermined), where rays through the centres would fix the
    translation's direction."""
    names = {lin.fit1.name, lin.fit2.name}
    return "non_central" in names and names <= {"central", "non_central"} \
        and not determined.get("scale", True)


def centres_fit_as_well(corr, pose: Pose, inliers=None, seed: int = 0):
    """Both views as central cameras, each through the point nearest its rays: ``(fits,
    evidence)``, ``evidence["nested_test"]["pass"]`` when the rays through those centres
    fit the correspondences (``inliers``: bool (N,), e.g. the robust stage's; all by
    default) as well as the rays as given.

    Both are refined to their maximum-likelihood poses (:func:`refine.refine`, angular):
    the rays through the centres (:func:`robust.frames.to_canonical`) from their linear
    estimate with the scale fixed (5 unknowns), the rays as given with it free (6) from
    ``pose`` and from the centres' pose, the better kept, on up to ``_LADDER_SAMPLE`` rows
    within :data:`_CENTRES_TRIM_SIGMAS` of ``pose``'s residuals, and weighed by
    :func:`nested_test`; it fails when fewer than :data:`_CENTRES_MIN_KEPT` of the rows
    stay (``"rows_clean"`` false). Linear estimates cannot decide this: where the rays are
    nearly central the non-central system is nearly degenerate, and any centre looks better
    than its pose (an elliptic congruence's rays, 0.6 from any point, fitted at 0.57 deg
    through centres against 4.7 for the 17-point pose; refined, 0.04).
    ``(None, None)`` when the rays admit no central estimate, or too few rows stay to
    compare. JSON-ready evidence.
    """
    sub = _comparison_sample(corr, inliers, np.random.default_rng(seed))
    a = np.abs(residuals.residuals(sub, pose).angle_deg)
    a[~np.isfinite(a)] = np.inf
    keep = a <= _CENTRES_TRIM_SIGMAS * 1.4826 * np.median(a)
    m = int(keep.sum())
    try:
        fits = [classes.fit_class(v, "central", seed) for v in (sub.view1, sub.view2)]
        if m < _CENTRES_MIN_KEPT * len(keep):
            return fits, _unclean(fits, m, len(keep))
        sub = sub.subset(keep)
        central = estimate_linear(sub, *fits, seed=seed)
        if m < 2 * central.n_min:
            return None, None
        through = to_canonical(sub, *fits)
        start = Pose(*canonical_pose(central.pose.R_2_1, central.pose.t_2_1, *fits))
        central = refine(through, start, fix_scale=True)
        # The rays as given from both poses: from a poor one the non-central fit can slide
        # to where the offsets no longer matter (|t| -> inf) and match the centres' there.
        rms_general = min(_rms_angle_deg(sub, refine(sub, p).pose) for p in (
            pose, view_pose(central.pose.R_2_1, central.pose.t_2_1, *fits)))
    except (InputError, DegenerateError):
        return None, None
    rms_central = _rms_angle_deg(through, central.pose)
    return fits, {"rms_angle_deg_through_centres": rms_central,
                  "rms_angle_deg_as_given": rms_general, "rows": m,
                  "rows_trimmed": len(keep) - m, "rows_clean": True,
                  "rms_distance": [f.residuals["rms"] for f in fits],
                  "nested_test": nested_test(rms_central, 5, rms_general, 6, m)}


def _unclean(fits, m: int, rows: int) -> dict:
    """:func:`centres_fit_as_well`'s evidence when only ``m`` of ``rows`` stay (fewer than
    :data:`_CENTRES_MIN_KEPT`): the test is refused, the fits not compared."""
    return {"rows": m, "rows_trimmed": rows - m, "rows_clean": False,
            "rms_distance": [f.residuals["rms"] for f in fits],
            "nested_test": {"pass": False, "refused": "wrong matches among the rows"}}


def centres_note(lin: LinearEstimate, evidence: dict) -> str:
    """The note of an estimate made central by :func:`centres_fit_as_well` instead of the
    classes of ``lin``."""
    d1, d2 = evidence["rms_distance"]
    test = evidence["nested_test"]
    return (f"the rays were classified {_class_label(lin.fit1, lin.fit2)}, whose pose "
            f"leaves the scale undetermined; but each view's rays "
            f"pass within an RMS distance of {d1:.3g} and {d2:.3g} of a centre (the "
            f"scatter of their origins), and through the centres they fit as well as given "
            f"(refined: RMS angular residual {evidence['rms_angle_deg_through_centres']:.3g} "
            f"deg against {evidence['rms_angle_deg_as_given']:.3g} on "
            f"{evidence['rows']} correspondences, F = {test['F']:.3g} within "
            f"{test['critical']:.3g} of F{tuple(test['dof'])} at {test['alpha']:g}): "
            f"estimated as central cameras, the translation's direction determined, its "
            f"scale not (--model or --classify1 decide instead)")


# --- forced models: more general than the data? ---------------------------------------------

def _forced_too_general(corr, lin0: LinearEstimate, tol, seed: int, inliers=None,
                        R_init=None, given: bool = False):
    """Whether the forced (or given) classes of ``lin0`` are more general than the rays.

    Each view's rays are fitted with every sub-class of its class (:data:`SUBCLASSES`), the
    pose is estimated with each candidate pair, and the model-selection rule of
    :func:`_noise_ladder` decides: the most specific pair whose estimate fits (RMS angular
    residual) as well as the best by :func:`nested_test`. With ``tol`` the views are instead
    classified at it and only that classification is a candidate. With ``inliers`` (bool,
    shape (N,): a robust stage's), the candidates, the forced classes included, are
    estimated and compared on those correspondences only; with ``R_init`` (that stage's
    rotation, view frames) each candidate's pose is extracted from its linear
    estimate starting there, without the rotation search: every candidate is judged by the
    pose of its model nearest the one the data chose (``estimate_linear(..., search=False)``,
    ~10x faster; a batch sharing a rig's classes pays this check on every pair); without a
    robust stage, from the forced model's own pose when its system fixes it (not
    :func:`linear._degenerate`), else with the search. The forced classes are kept unless a
    sub-class passes the nested test against the best fit: a model the data determine is
    never swapped for another.

    ``given`` classes (a classification of the camera: ``--classify1``, a batch's
    ``--same-rig``) were chosen with the noise in view; the sub-classes are then tried only
    when this set's linear system for them (on the inliers) is degenerate
    (:func:`linear._degenerate`: a multi-dimensional or near null space, parts left free),
    the sign of rays of a sub-class (section 3). A clear gap says the data determine them.

    Returns None when the forced classes are kept, else (LinearEstimate of the specific
    classes on all correspondences, selection dict for the JSON, warning).
    """
    fit1, fit2 = lin0.fit1, lin0.fit2
    rng = np.random.default_rng(seed)
    sub = _comparison_sample(corr, inliers, rng)
    if given:
        try:
            if system_gap(sub, fit1, fit2):
                return None   # the system alone says so: no pose to extract (a batch's
                #               every pair asks)
        except InputError:
            return None  # too few inliers to compare classes on
    start = {} if R_init is None else {"R_init": R_init, "search": False}
    lin_forced = lin0
    if sub is not corr or start:
        try:
            lin_forced = estimate_linear(sub, fit1, fit2, seed=seed, **start)
        except (InputError, DegenerateError):
            return None  # too few inliers to compare classes on
    if given and not _degenerate(lin_forced):
        return None
    if not start and not _degenerate(lin_forced):
        # The forced model fixes the pose: the candidates start from it, as from a robust
        # stage's (a sub-class that fits as well has its optimum there).
        start = {"R_init": lin_forced.pose.R_2_1, "search": False}
    pairs = _candidate_pairs(_classified_views(corr, rng), fit1, fit2, tol, seed)
    cands = [(lin_forced, _rms_angle_deg(sub, lin_forced.pose))]
    for b1, b2 in pairs:
        if b1 is None or b2 is None or not (b1.dim <= fit1.dim and b2.dim <= fit2.dim
                                            and b1.dim + b2.dim < fit1.dim + fit2.dim):
            continue
        try:
            lin = estimate_linear(sub, b1, b2, seed=seed, **start)
        except (InputError, DegenerateError):
            continue
        cands.append((lin, _rms_angle_deg(sub, lin.pose)))
    # Most specific: the smallest reduced coordinates, then the fewest sub-classes (an axis
    # before a linear complex, both of dimension 5), then the best fit.
    (lin, rms), tests = _select(cands, len(sub), lambda c: (
        c[0].fit1.dim + c[0].fit2.dim, len(SUBCLASSES.get(c[0].fit1.name, ()))
        + len(SUBCLASSES.get(c[0].fit2.name, ())), c[1]))
    # A forced model is kept unless the data cannot determine it: a sub-class explains them
    # as well (its extra parameters fit only the noise; section 3: its system is degenerate
    # on rays of a sub-class, exactly without noise).
    if lin is lin_forced:
        return None
    test = next(t for c, t in zip(cands, tests) if c[0] is lin)
    if sub is not corr:
        lin = estimate_linear(corr, lin.fit1, lin.fit2, seed=seed)
    selection = _forced_selection(lin0, rms, cands, tests)
    return lin, selection, _too_general_message(lin0, lin_forced, lin, selection, test,
                                                len(sub))


def _comparison_sample(corr, inliers, rng: np.random.Generator):
    """The correspondences the candidates are compared on: the inliers (all without), a
    sorted sample of ``_LADDER_SAMPLE`` of them drawn from ``rng`` beyond that; ``corr``
    itself when that is all of it."""
    n = len(corr)
    idx = np.flatnonzero(inliers) if inliers is not None else np.arange(n)
    if len(idx) > _LADDER_SAMPLE:
        idx = np.sort(rng.choice(idx, _LADDER_SAMPLE, replace=False))
    return corr if len(idx) == n else corr.subset(idx)


def _candidate_pairs(views, fit1, fit2, tol, seed: int) -> list:
    """The pairs of classes ``(b1, b2)`` to test against the forced ``(fit1, fit2)``: the
    views' rays classified at ``tol`` when given (a class may be None: degenerate), else,
    per name among both views' :data:`SUBCLASSES`, that sub-class fitted to each view whose
    class has it (the other view keeps its forced class)."""
    if tol is not None:
        return [tuple(classes.classify(v, tol).fit for v in views)]
    subs = (SUBCLASSES.get(fit1.name, ()), SUBCLASSES.get(fit2.name, ()))
    pairs = []
    for name in dict.fromkeys(subs[0] + subs[1]):
        try:
            pairs.append(tuple(classes.fit_class(v, name, seed) if name in s else f
                               for v, s, f in zip(views, subs, (fit1, fit2))))
        except (InputError, DegenerateError):
            continue  # these rays cannot be fitted with this class at all
    return pairs


def _forced_selection(lin0: LinearEstimate, rms: float, cands, tests) -> dict:
    """The ``model_selection`` JSON of a forced model found too general: the forced model's
    system, and every candidate ``(LinearEstimate, RMS angle)`` (the forced one first) with
    its nested test."""
    s0 = lin0.singular_values
    return {
        "forced": _pair_json(lin0),
        "rms_angle_deg": rms, "forced_rms_angle_deg": cands[0][1],
        "forced_smallest_singular_values": s0[-4:].tolist(),
        "forced_null_dim": lin0.null_dim,
        "forced_null_dim_exact": lin0.extraction.evidence.get("null_dim_exact",
                                                              lin0.null_dim),
        "candidates": [
            {"model": _pair_json(c[0]), "rms_angle_deg": c[1], "unknowns": c[0].unknowns,
             "nested_test": test,
             "class_residuals": {"view1": c[0].fit1.residuals, "view2": c[0].fit2.residuals}}
            for c, test in zip(cands, tests)]}


def _too_general_message(lin0, lin_forced, lin, selection: dict, test: dict, n: int) -> str:
    """The warning (or, with ``strict``, the error) that the forced model of ``lin0`` is more
    general than the data, which are ``lin``'s classes within the noise (compared on n
    correspondences, ``lin_forced`` the forced model's estimate on them)."""
    label0, label = _class_label(lin0.fit1, lin0.fit2), _class_label(lin.fit1, lin.fit2)
    s0 = lin0.singular_values
    exact = selection["forced_null_dim_exact"]
    if exact > 1:
        system = (f"a multi-dimensional solution space on them, exact null space of "
                  f"dimension {exact}")
    elif _degenerate(lin_forced):
        system = (f"a nearly degenerate system on them, its {lin_forced.null_dim} smallest "
                  f"singular values within a factor {NEAR_GAP:g}")
    else:
        system = ("parameters the data do not support: a sub-class explains them as well, "
                  "so its extra unknowns fit only the noise")
    return (f"model {label0} is more general than the data (section 3: its linear system has "
            f"{system}, smallest singular values {_fmt(s0[-3:])}): the rays are {label} "
            f"within the noise (RMS angular residual {selection['rms_angle_deg']:.3g} deg "
            f"against {selection['forced_rms_angle_deg']:.3g} for {label0} on {n} "
            f"correspondences, F = {test['F']:.3g} within {test['critical']:.3g} of "
            f"F{tuple(test['dof'])} at {test['alpha']:g}); estimated with that model")
