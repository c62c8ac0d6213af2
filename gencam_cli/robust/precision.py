"""What the data determine, and whether the model fits: the precision verdict of the refined
pose (``determined`` within bounds), the same of a pose that was not refined
(:func:`unrefined_precision`), and the check that central views' rays, projected
through their centres for the refinement (:func:`.frames.to_canonical`), fit as well as
the rays given.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .. import rotations
from ..errors import InputError
from ..essential import canonical_pose
from ..plucker import skew
from ..raypairs import RayPairs, ray_residuals
from ..rays import CorrespondenceSet, Pose
from ..refine import refine
from ..stats import f_quantile
from .alternatives import APART_SIGMAS
from .frames import to_canonical, view_pose


#: Default precision a part of the pose needs to count as determined (README, "determined"):
#: the largest rotation standard deviation about any axis (degrees), and the standard
#: deviation of t along t (the scale) and across it (the direction of the translation) as a
#: share of |t|. ``gencam estimate --max-rotation-std-deg / --max-t-std`` change them.
DETERMINED_BOUNDS = {"rotation_std_deg": 1.0, "t_std_relative": 0.2}


def precision_verdict(determined: dict, covariance, pose: Pose, bounds: dict | None = None,
                      c1=None, c2=None, R_out=None):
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
    R_out : ndarray, shape (3, 3), optional
        The rotation from view 2's frame of ``pose`` to the frame the evidence is reported in
        (the rotation std about its axes, the displacement); default the identity. The
        verdict is the same in every frame, but its arithmetic is not: frames far from the
        rays (coordinates of 1e10) make ``[R c1]x`` cancel against the covariance's
        coupling of w and t, so :func:`estimate_robust` judges in the canonical frames and
        reports in the view frames.

    Returns
    -------
    (dict, dict)
        The verdict, and the evidence for the JSON (standard deviations and bounds).
    """
    b = {**DETERMINED_BOUNDS, **{k: v for k, v in (bounds or {}).items() if v is not None}}
    cov = np.asarray(covariance, dtype=float)
    c1 = np.zeros(3) if c1 is None else np.asarray(c1, dtype=float)
    c2 = np.zeros(3) if c2 is None else np.asarray(c2, dtype=float)
    R_out = np.eye(3) if R_out is None else np.asarray(R_out, dtype=float)
    cov_w = R_out @ cov[:3, :3] @ R_out.T
    rot_std = float(np.degrees(np.sqrt(max(np.max(np.diag(cov_w)), 0.0))))
    d, C_d = displacement(pose, cov, c1, c2)
    d, C_d = R_out @ d, R_out @ C_d @ R_out.T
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


def displacement(pose: Pose, covariance: np.ndarray, c1: np.ndarray, c2: np.ndarray):
    """The camera's displacement ``d = R c1 + t - c2`` (3,) under ``pose`` and its covariance
    (3, 3) from ``covariance`` (6, 6) of ``(w, t)``, ``R_true = exp([w]x) R``; view 2's frame
    of ``pose``."""
    Rc1 = pose.R_2_1 @ c1
    J = np.hstack([-skew(Rc1), np.eye(3)])         # d(d) / d(w, t)
    return Rc1 + pose.t_2_1 - c2, J @ covariance @ J.T


def judged_precision(corr, inliers, determined, refinement, fit1, fit2, bounds, notes,
                     where: str = "", alternatives=()):
    """Step 4: :func:`precision_verdict` with the centroids of the final inliers' origins (bool,
    shape (N,), or None; of every row when the refined pose keeps none: a threshold below
    every residual), judged in
    the canonical frames of the refinement (near the rays, whatever the files' origins) and
    reported in the view frames, and a note on what the data fix only loosely (``where``
    begins it, e.g. "at the unrefined pose, "); ``(determined, precision)``. With
    ``alternatives`` (:class:`.alternatives.Alternative`, canonical frames), the parts they
    move by more than :data:`.alternatives.APART_SIGMAS` are not determined either
    (:func:`_not_chosen`)."""
    rows = inliers if inliers is not None and np.any(inliers) and not np.all(inliers) \
        else slice(None)                    # (every row: no copy of a million origins)
    c1, c2 = (fit.R_c_v @ np.mean(view.origins[rows], axis=0) + fit.t_c_v
              for fit, view in ((fit1, corr.view1), (fit2, corr.view2)))
    determined, precision = precision_verdict(
        determined, refinement.covariance, refinement.pose, bounds, c1, c2,
        R_out=fit2.R_c_v.T)
    loose = [k for k in ("rotation", "translation", "scale")
             if refinement.determined.get(k) and not determined[k]]
    if loose:
        notes.append(f"{where}the data fix the {', '.join(loose)} only loosely (rotation std "
                     f"{precision['rotation_std_deg']:.3g} deg, t std "
                     f"{precision['t_std_along']:.3g} along and "
                     f"{precision['t_std_across']:.3g} across the displacement "
                     f"of {precision['displacement_norm']:.3g}; bounds "
                     f"{precision['bounds']['rotation_std_deg']:g} deg and "
                     f"{precision['bounds']['t_std_relative']:.0%} of it): not determined")
    if len(alternatives):
        determined, precision["alternatives"] = _not_chosen(
            determined, alternatives, refinement, c1, c2, fit1, fit2, notes)
    return determined, precision


def _not_chosen(determined: dict, alternatives, refinement, c1, c2, fit1, fit2, notes: list):
    """What the data do not choose between the refined pose and ``alternatives`` (canonical
    frames, as ``refinement`` and the centroids ``c1``, ``c2``): the parts an alternative
    about as likely (:attr:`.alternatives.Alternative.as_likely`) moves by more than
    :data:`APART_SIGMAS` standard deviations (:func:`apart`) are not determined, noted.
    Returns ``(determined, evidence)``, the evidence (every alternative) in the view
    frames."""
    out, evidence = dict(determined), []
    for alt in alternatives:
        sigmas = apart(refinement.pose, alt.refinement.pose, refinement.covariance, c1, c2)
        moved = [k for k in ("rotation", "translation", "scale")
                 if alt.as_likely and out.get(k) and sigmas[k] > APART_SIGMAS]
        for k in moved:
            out[k] = False
        angle = math.degrees(rotations.angle(alt.refinement.pose.R_2_1,
                                             refinement.pose.R_2_1))
        pose = view_pose(alt.refinement.pose.R_2_1, alt.refinement.pose.t_2_1, fit1, fit2)
        evidence.append({**pose.to_json(), "row": alt.row, "leverage": alt.leverage,
                         "admitted": alt.admitted.tolist(), "log_odds": alt.log_odds,
                         "as_likely": alt.as_likely, "rotation_deg": angle, "sigmas": sigmas,
                         "undetermines": moved})
        if moved:
            steps = ", ".join(f"{k} {sigmas[k]:.1f}" for k in moved)
            notes.append(f"row {alt.row} holds {alt.leverage:.0%} of a direction of the pose "
                         f"alone: taken as a wrong match"
                         f"{_admitted_words(alt.admitted)}, the rows are explained about as "
                         f"well (log-likelihood {alt.log_odds:+.2f}) by a pose "
                         f"{angle:.3g} deg away ({steps} std apart): the data do not choose "
                         f"the {', '.join(moved)} (precision.alternatives)")
    return out, evidence


def apart(pose: Pose, other: Pose, covariance: np.ndarray, c1: np.ndarray,
          c2: np.ndarray) -> dict:
    """How far ``other`` is from ``pose`` in standard deviations of ``covariance`` (of
    ``(w, t)``, ``R_true = exp([w]x) R``), along the line between them, for each part: the
    rotation, and the displacement ``d = R c1 + t - c2`` across d (translation) and along d
    (scale), as :func:`.precision.precision_verdict` judges them. Same frames for all."""
    cov = np.asarray(covariance, dtype=float)
    dw = rotations.log(other.R_2_1 @ pose.R_2_1.T)
    d, C_d = displacement(pose, cov, c1, c2)
    dd = (other.R_2_1 @ c1 + other.t_2_1 - c2) - d
    u = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.zeros(3)
    along = float(u @ dd)
    return {"rotation": _sigmas(dw, cov[:3, :3]), "translation": _sigmas(dd - along * u, C_d),
            "scale": _sigmas(along * u, C_d)}


def _sigmas(delta: np.ndarray, C: np.ndarray) -> float:
    """``|delta|`` in standard deviations of ``C`` along ``delta`` (0 for a null step)."""
    n = float(np.linalg.norm(delta))
    if n == 0.0:
        return 0.0
    u = delta / n
    var = float(u @ C @ u)
    return n / math.sqrt(var) if var > 0 else math.inf


def _admitted_words(admitted) -> str:
    """``" and rows 3, 9 as inliers"`` (the first five), or "" for none."""
    if not len(admitted):
        return ""
    rows = ", ".join(str(int(i)) for i in admitted[:5]) + (", ..." if len(admitted) > 5 else "")
    s = "s" if len(admitted) > 1 else ""
    return f" and row{s} {rows} as inlier{s}"


#: Inliers the precision of an unrefined pose is taken on at most (a seeded sample beyond;
#: the covariance is then scaled to all of them).
UNREFINED_ROWS = 20_000


def unrefined_precision(corr: CorrespondenceSet, fit1, fit2, pose: Pose, determined: dict,
                        inliers=None, bounds: dict | None = None, seed: int = 0,
                        rays: RayPairs | None = None):
    """What a pose that was not refined (``--no-refine``) is worth, judged as a refined pose's
    is (:func:`.precision.judged_precision`, the algebra being ``determined`` and the
    Jacobian's null space there) on its mean squared error: the covariance of the
    refinement's least squares taken at ``pose`` without moving it, plus the outer product
    of the Gauss-Newton step from ``pose`` to that least squares' optimum
    (:attr:`refine.Refinement.step`: the pose is not at it, and the step says how far, to
    first order). Its sigma comes from the pose's own residuals, so a pose pulled by wrong
    matches gets a large one; a linear estimate off the data's optimum (its algebraic
    error's bias) gets a large step. Beyond :data:`UNREFINED_ROWS` inliers (bool, shape
    (N,); all rows without), a seeded sample of them, its covariance scaled by the sample's
    share. ``rays``: every row in the canonical frames, when the caller has them. Returns
    ``(determined, precision, notes)``; view frames. Where no least squares can be posed at
    ``pose`` (:func:`refine.refine` refuses it), the algebra's verdict stands and the
    precision says why."""
    rows = np.flatnonzero(inliers) if inliers is not None else np.arange(len(corr))
    total = len(rows)
    if total > UNREFINED_ROWS:
        rows = np.sort(np.random.default_rng(seed).choice(rows, UNREFINED_ROWS, replace=False))
    share = len(rows) / max(total, 1)
    rays = (rays.subset(rows) if rays is not None else
            RayPairs.from_correspondences(to_canonical(corr.subset(rows), fit1, fit2)))
    kind = "distance" if fit1.name == fit2.name == "central_infinite" else "angular"
    try:
        at_pose = refine(rays, Pose(*canonical_pose(pose.R_2_1, pose.t_2_1, fit1, fit2)),
                         residual=kind, max_nfev=1)
    except InputError as e:   # no least squares at this pose (t = 0 on the sphere, ...)
        return dict(determined), {"at": "the unrefined pose", "unavailable": str(e)}, [
            f"the precision of the unrefined pose was not assessed ({e}): what is "
            f"determined is the algebra's verdict alone"]
    algebra = {k: bool(v and at_pose.determined.get(k, True)) for k, v in determined.items()}
    step = at_pose.step
    at_pose = replace(at_pose, covariance=at_pose.covariance * share + np.outer(step, step),
                      determined=algebra)
    notes = []
    verdict, precision = judged_precision(corr, inliers, algebra, at_pose, fit1, fit2, bounds,
                                          notes, where="at the unrefined pose, ")
    precision = {**precision, "at": "the unrefined pose: the covariance of the least squares "
                                    "there (sigma from its residuals) plus the outer product "
                                    "of the Gauss-Newton step to its optimum",
                 "step_to_optimum": {"rotation_deg": float(np.degrees(np.linalg.norm(step[:3]))),
                                     "t": float(np.linalg.norm(fit2.R_c_v.T @ step[3:]))},
                 "sigma": at_pose.sigma, "rows": len(rows)}
    return verdict, precision, notes


#: Significance of :func:`central_misfit`'s test: central rays fitting this much worse than
#: the rays as given would be this unlikely under the noise alone.
MISFIT_ALPHA = 1e-3
#: Final inliers the test compares at most (a seeded sample beyond).
MISFIT_ROWS = 20_000
#: RMS angular residual (radians) at or below which a fit is exact: noise-free rays.
_EXACT_RMS = 1e-10


def central_misfit(corr: CorrespondenceSet, rays: RayPairs, fits, inliers, refinement,
                   seed: int = 0) -> dict | None:
    """Whether the central views of ``fits`` contradict their rays: evidence (JSON-ready)
    when the final ``inliers`` fit significantly worse through the centres than as given.

    A central class projects its view's rays through the centre (``b = 0``): that is the
    model, and with two central views it fixes the scale. Rays that do not pass through one
    point (an axial camera forced central, ``--model central``) then fit only a wrong pose:
    0.6 deg off on noise-free axial rays, with 40 of their 200 rows rejected and a small
    reported std. Refined from the same pose on the same rows, the rays as given (moved
    rigidly into the canonical frames) reach the residuals of the general model; the ratio
    of the two residual sums is tested against the F quantile of (m, m - p) degrees of
    freedom at :data:`MISFIT_ALPHA`, m rows, p the general refinement's unknowns.

    ``rays``: the canonical, projected rays the refinement used; ``corr``: the view
    frames. None when no view is central, the fit is exact or the rays as given fit no
    better.
    """
    fit1, fit2 = fits
    if "central" not in (fit1.name, fit2.name) or refinement is None \
            or refinement.residual != "angular":
        return None
    idx = np.flatnonzero(inliers)
    if len(idx) > MISFIT_ROWS:
        idx = np.sort(np.random.default_rng(seed).choice(idx, MISFIT_ROWS, replace=False))
    if len(idx) <= 6:
        return None
    pose = refinement.pose
    r = ray_residuals(rays.subset(idx), pose.R_2_1, pose.t_2_1, "angular")
    rss_central = float(r @ r)
    m = len(idx)
    if math.sqrt(rss_central / m) <= _EXACT_RMS:
        return None
    given = RayPairs.from_correspondences(CorrespondenceSet(
        corr.view1.subset(idx).transformed(fit1.R_c_v, fit1.t_c_v),
        corr.view2.subset(idx).transformed(fit2.R_c_v, fit2.t_c_v)))
    general = refine(given, pose, residual="angular")
    rss_given = 2.0 * general.cost_after
    p = 5 if general.scale_fixed else 6
    critical = f_quantile(m, m - p, 1.0 - MISFIT_ALPHA)
    ratio = rss_central / max(rss_given, 1e-300)
    if not ratio > critical:
        return None
    return {"rms_angle_deg_central": math.degrees(math.sqrt(rss_central / m / 2.0)),
            "rms_angle_deg_as_given": math.degrees(math.sqrt(rss_given / m / 2.0)),
            "F": ratio, "critical": critical, "dof": [m, m - p], "alpha": MISFIT_ALPHA,
            "rows": m}


def misfit_note(misfit: dict, fits) -> str:
    """The warning of :func:`central_misfit`'s evidence."""
    views = " and ".join(f"view {k}" for k, f in zip((1, 2), fits) if f.name == "central")
    return (f"the rays of {views} do not pass through one point: through the fitted "
            f"centre they fit with an RMS angle of {misfit['rms_angle_deg_central']:.3g} deg "
            f"against {misfit['rms_angle_deg_as_given']:.3g} as given (F = "
            f"{misfit['F']:.3g} beyond {misfit['critical']:.3g} of F{tuple(misfit['dof'])} at "
            f"{misfit['alpha']:g}): the central model does not fit them and its pose is biased "
            f"(classify the rays, or leave --model out)")
