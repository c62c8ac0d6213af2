"""The relative pose of two views of general cameras from ray correspondences (sections 4-6).

``estimate(corr)`` is the library call behind ``gencam estimate``: it picks each view's camera
class (classifying that view's rays, or a forced model, or given fits), moves the rays into
the classes' canonical frames, estimates the reduced essential matrix linearly
(:mod:`essential`), extracts R and t (:mod:`extract`), and expresses the pose in the input
frames, saying what the data determine and why.

``estimate_linear(corr, fit1, fit2)`` is its linear core, for callers that choose the classes
themselves or work on subsets (robust estimation): one pass over the rays, no side effects.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .. import classes, essential, extract, plucker
from ..classes import ClassFit
from ..errors import DegenerateError, InputError
from ..rays import CorrespondenceSet, Pose

#: Relative singular value of the design matrix (over the largest) at or below which a
#: direction is a null direction: noise-free data put structural null directions at ~1e-15
#: and the smallest genuine one well above 1e-8 (after conditioning).
NULL_TOL = 1e-8
#: Singular values within this factor of the smallest make the system *nearly* degenerate:
#: the pose is then also sought in the larger candidate space (see :func:`estimate_linear`).
NEAR_GAP = 10.0
# Largest null-space dimension from which larger candidate spaces are also tried.
_NEAR_MAX = 3
#: A scene thinner than this (smallest over largest extent of the triangulated points) is
#: planar.
PLANAR_TOL = 1e-3

# Correspondences used by the cheirality test (a seeded subsample beyond this).
_FRONT_SAMPLE = 1000
# Correspondences of the homography test of two central views (the first ones).
_HOMOGRAPHY_ROWS = 20000


@dataclass(frozen=True, eq=False)
class LinearEstimate:
    """The linear estimate of the pose and its evidence.

    Attributes
    ----------
    pose : Pose
        ``X_2 = R_2_1 X_1 + t_2_1`` in the input frames. When the scale is undetermined, t is
        the member of the one-parameter family at unit baseline (file units) from the
        degenerate member where every ray pair meets at its origins (the centres of two
        central views coincide; a locally-central rig does not move): for central views with
        centres at the view origins, a unit vector.
    determined : dict
        ``{"rotation", "translation", "scale"}`` booleans (CONVENTIONS.md).
    fit1, fit2 : ClassFit
        The classes used, with their canonical frames.
    n, n_min, unknowns : int
        Correspondences used, the minimum for these classes (``unknowns - 1``) and the rank of
        the map from the pose vector to the reduced matrix.
    null_dim : int
        Dimension of the solution space the pose was extracted from: the design matrix's exact
        null space (1 for a unique matrix; more for a rig's or a too-general model's), or under
        noise a larger near-null space when that fits the data better (see
        ``extraction.evidence["null_dim_exact"]`` and ``["null_dim_tried"]``).
    singular_values : ndarray
        Of the design matrix, descending, relative to the largest.
    E : ndarray, shape (k2, k1)
        The reduced essential matrix of the pose, canonical frames and file units
        (``B2^T E_n(R_c, t_c) B1``).
    E_linear : ndarray, shape (k2, k1)
        The linear estimate in the same frames, scaled to match E.
    extraction : extract.Extraction
        Normalised-frame pose and the evidence of the extraction.
    """

    pose: Pose
    determined: dict
    fit1: ClassFit
    fit2: ClassFit
    n: int
    n_min: int
    unknowns: int
    null_dim: int
    singular_values: np.ndarray
    E: np.ndarray
    E_linear: np.ndarray
    extraction: extract.Extraction

    def to_json(self) -> dict:
        k2, k1 = self.E.shape
        names1 = [essential.COORD_NAMES[i] for i in self.fit1.coords]
        names2 = [essential.COORD_NAMES[i] for i in self.fit2.coords]
        rel = float(np.linalg.norm(self.E_linear - self.E) / max(np.linalg.norm(self.E),
                                                                 1e-300))
        return {
            "essential": {
                "matrix": self.E.tolist(), "shape": [k2, k1],
                "rows": names2, "columns": names1,
                "frames": "canonical (frames.view1, frames.view2), file units",
                "note": "l2^T E l1 = 0 for the reduced coordinates l = L_c[coords] "
                        "(E = B2^T E_n B1, eq. 5)",
                "linear": self.E_linear.tolist(), "linear_relative_difference": rel,
            },
            "frames": {"view1": self.fit1.to_json(), "view2": self.fit2.to_json()},
            "n_correspondences": self.n, "n_min": self.n_min,
            "linear_system": {
                "unknowns": self.unknowns, "rank": self.unknowns - self.null_dim,
                "null_dim": self.null_dim,
                "null_dim_exact": self.extraction.evidence.get("null_dim_exact", self.null_dim),
                "smallest_singular_values": self.singular_values[-4:].tolist(),
                "singular_values": self.singular_values.tolist(),
                "relative_to": "the largest singular value of the conditioned design matrix",
            },
            "extraction": self.extraction.evidence,
        }


def _class_label(fit1: ClassFit, fit2: ClassFit) -> str:
    n1, n2 = fit1.name, fit2.name
    return n1 if n1 == n2 else f"{n1}/{n2}"


def _origins(rays, fit: ClassFit, cond: essential.Conditioning, idx):
    """Where rays ``idx`` are observed from, in the normalised frame: the centre (the origin)
    for a central view, else the given origins."""
    if fit.name == "central":
        return np.zeros((len(idx), 3))
    return cond.points(rays.origins[idx])


def _slack(rays, fit: ClassFit, cond: essential.Conditioning):
    """Cheirality's slack of a view in the normalised frame (:class:`extract.Cheirality`):
    None for observation points or a central view (its centre is known)."""
    slack = None if fit.name == "central" else rays.front_slack()
    return None if slack is None else slack / cond.scale


def estimate_linear(corr: CorrespondenceSet, fit1: ClassFit, fit2: ClassFit,
                    R_init=None, seed: int = 0, search: bool = True) -> LinearEstimate:
    """The linear estimate of the pose for given classes of the two views.

    Parameters
    ----------
    corr : CorrespondenceSet
        N correspondences (view frames, file units).
    fit1, fit2 : ClassFit
        The classes of view 1 and view 2 with their canonical frames (``classes.fit_class``,
        ``classes.classify(...).fit``, or constructors such as ``classes.axial(p, u)``).
    R_init : ndarray, shape (3, 3), optional
        A rotation ``R_2_1`` to start the extraction from besides its own search.
    seed : int
        Seeds the cheirality subsample.
    search : bool
        With ``R_init``: False skips the rotation grid and polishes from ``R_init`` only
        (for a robust stage re-fitting its hypothesis on inliers: ~10x faster).

    Returns
    -------
    LinearEstimate

    Raises
    ------
    InputError
        Fewer correspondences than the classes need.
    """
    emap_c = essential.factor_map(fit1.basis, fit2.basis)
    n = len(corr)
    if n < emap_c.n_min:
        where = f"{corr.name}: " if corr.name else ""
        raise InputError(f"{where}model {_class_label(fit1, fit2)} needs at least "
                         f"{emap_c.n_min} correspondences, got {n}")
    cond1, cond2 = essential.conditioning(fit1, fit2, corr.view1.plucker, corr.view2.plucker)
    emap = essential.factor_map(cond1.basis, cond2.basis)
    sol = essential.solve_rays(corr.view1.plucker, corr.view2.plucker, cond1, cond2, emap)

    s = sol.singular_values
    rel = s / s[0] if s[0] > 0 else s
    # Through the normal matrix the smallest singular values have a floor of ~sqrt(eps).
    null_exact = max(1, int(np.count_nonzero(rel <= max(NULL_TOL, 4.0 * sol.floor))))

    rng = np.random.default_rng(seed)
    # A random order, so that any prefix of it is a random sample too (extract uses one).
    idx = rng.choice(n, _FRONT_SAMPLE, replace=False) if n > _FRONT_SAMPLE \
        else rng.permutation(n)
    cheirality = extract.Cheirality(cond1.lines(corr.view1.plucker[idx]),
                                    _origins(corr.view1, fit1, cond1, idx),
                                    cond2.lines(corr.view2.plucker[idx]),
                                    _origins(corr.view2, fit2, cond2, idx),
                                    _slack(corr.view1, fit1, cond1),
                                    _slack(corr.view2, fit2, cond2))
    R_init_n = None
    if R_init is not None:
        R_init_n = fit2.R_c_v @ np.asarray(R_init, float) @ fit1.R_c_v.T

    # The null space's dimension is exact only without noise. Under noise a degenerate
    # configuration (a rig whose pairs stay within a camera, a model more general than the
    # rays) leaves the next singular values close to the smallest: then the pose is also
    # extracted from the 2- and 3-dimensional candidate spaces, and the pose whose structured
    # matrix best fits the data (smallest algebraic residual |D w|) is kept.
    dims = [null_exact]
    if null_exact > _NEAR_MAX:
        pass  # a model far more general than the data (estimate() re-classifies): no more
    elif null_exact > 1 and null_exact + 1 <= emap.rank - 2:
        # An exact multi-dimensional null space in noisy data is structural and may hold only
        # spurious solutions (a locally-central rig's, where rays meet at the camera centres):
        # the true one is then the next singular vector.
        dims.append(null_exact + 1)
    base = dims[-1]
    for m in range(base + 1, min(base + 2, emap.rank - 2, _NEAR_MAX + 1) + 1):
        if s[-m] <= NEAR_GAP * s[-base]:
            dims.append(m)
    tried = []
    for m in dims:
        # A free scale is reported as a unit baseline in file units: 1 / scale normalised.
        ext = extract.extract(emap, sol.vectors[:, -m:], cheirality, R_init_n,
                              unit=1.0 / cond1.scale, search=search)
        w = emap.Mw @ essential.pose_vector(ext.R, ext.t)
        # Residuals at the rounding level (noise-free data) are all equal: the smallest m wins.
        tried.append((max(sol.residual(w), 1e-12 * s[0]) * (1.0 + 1e-9 * m), m, ext))
    # Poses whose rays meet in front first, then the smallest algebraic residual.
    _, null_dim, ext = min(tried, key=lambda T: (T[2].evidence.get("in_front", 1.0) < 0.5,
                                                 T[0]))
    W = sol.vectors[:, -null_dim:]
    ext.evidence["null_dim_tried"] = {str(m): r for r, m, _ in tried}
    ext.evidence["near_degenerate"] = len(dims) > 1 or null_exact > 1
    ext.evidence["null_dim_exact"] = null_exact
    ext.evidence["planarity"] = _planarity(cheirality, ext.R, ext.t)
    determined = dict(ext.determined)
    if fit1.name == fit2.name == "central":
        rows = slice(0, _HOMOGRAPHY_ROWS)
        ext.evidence["homography"] = _homography_test(
            cond1.lines(corr.view1.plucker[rows])[:, :3],
            cond2.lines(corr.view2.plucker[rows])[:, :3],
            float(s[-1] / s[-2]) if s[-2] > 0 else 1.0)
        if ext.evidence["homography"]["planar"]:
            # Every pose of the homography's decompositions fits: none is determined linearly.
            determined.update(rotation=False, translation=False, scale=False)
    R, t = essential.similarity_pose(ext.R, ext.t, fit1, cond1, fit2, cond2)
    R_c, t_c = essential.canonical_pose(R, t, fit1, fit2)
    E = essential.reduced_essential(R_c, t_c, fit1.basis, fit2.basis)
    E_lin = (emap.U @ W[:, -1]).reshape(emap.shape)
    E_lin = cond2.reduce_map().T @ E_lin @ cond1.reduce_map()
    E_lin *= np.vdot(E_lin, E) / max(np.vdot(E_lin, E_lin), 1e-300)
    return LinearEstimate(Pose(R, t), determined, fit1, fit2, n, emap.n_min,
                          emap.rank, null_dim, rel, E, E_lin, ext)


def _homography_test(a1, a2, e_gap: float) -> dict:
    """Whether two central views' rays are related by a homography (a planar scene, e.g. a
    calibration board, or negligible parallax): ``a2 x (H a1) = 0`` fitted linearly.

    Scale-free evidence: the gap ``h9 / h8`` between the homography system's two smallest
    singular values against the gap ``e_gap = e[-1] / e[-2]`` of the essential system's. A
    homography fits exactly (up to noise) while the 8-point system keeps three near-null
    directions, so h9 / h8 is small and e_gap near 1; with parallax, the reverse.
    """
    rows = np.einsum("nkj,nl->nkjl", plucker.skew(a2), a1).reshape(-1, 9)
    s = np.linalg.svd(rows, compute_uv=False)
    h_gap = float(s[-1] / s[-2]) if s[-2] > 0 else 1.0
    return {"homography_gap": h_gap, "essential_gap": float(e_gap),
            "rms": float(s[-1] / np.sqrt(len(a1))), "planar": bool(h_gap < 0.5 * e_gap)}


def _planarity(cheirality: extract.Cheirality, R, t) -> float:
    """Thickness of the scene the pose triangulates: the smallest over the largest singular
    value of the centred meeting points (0 for a plane, a calibration board)."""
    L1 = plucker.transform(cheirality.L1, R, t)
    p1, p2 = plucker.closest_points(L1, cheirality.L2)
    X = 0.5 * (p1 + p2)
    X = X[np.all(np.isfinite(X), axis=1)]
    if len(X) < 4:
        return float("nan")
    sv = np.linalg.svd(X - np.median(X, axis=0), compute_uv=False)
    return float(sv[2] / sv[0]) if sv[0] > 0 else float("nan")


@dataclass(frozen=True, eq=False)
class EstimateResult:
    """What ``gencam estimate`` reports.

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
        (see :func:`_noise_ladder`).
    robust : dict or None
        What robust estimation and refinement add (:meth:`robust.RobustEstimate.to_json`:
        ``n_inliers``, ``inlier_mask``, ``robust``, ``refine``, ...) when they ran; the pose,
        ``determined`` and the essential matrix are then theirs, the residuals are over the
        inliers.
    """

    pose: Pose
    determined: dict
    model: dict
    linear: LinearEstimate
    residuals: dict | None = None
    warnings: list = field(default_factory=list)
    selection: dict | None = None
    robust: dict | None = None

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
        if self.residuals is not None:
            out["residuals"] = self.residuals
        out["warnings"] = list(self.warnings)
        return out


def _model_name(fit: ClassFit) -> str:
    return "non_central" if fit.name == classes.LINEAR_COMPLEX else fit.name


def _fits_for(corr, model, model1, model2, fits, tol):
    """(fit1, fit2, how): the classes of both views and how they were chosen."""
    if fits is not None:
        fit1, fit2 = fits
        return fit1, fit2, "given"
    names = (model1 or model, model2 or model)
    out = []
    for rays, name, view in ((corr.view1, names[0], 1), (corr.view2, names[1], 2)):
        if name is not None:
            out.append(classes.non_central() if name == "non_central"
                       else classes.fit_class(rays, name))
            continue
        c = classes.classify(rays, tol)
        if c.fit is None:
            raise classes.degenerate_error(c, view, corr.name)
        out.append(c.fit)
    how = "forced" if any(names) else "classified"
    return out[0], out[1], how


def estimate(corr: CorrespondenceSet, model: str | None = None, fits=None, strict=False,
             model1: str | None = None, model2: str | None = None, tol: float | None = None,
             seed: int = 0, robust: bool | None = False, refine: bool = False,
             confidence: float = 0.999, max_iterations: int = 10_000,
             threshold: float | None = None,
             threshold_deg: float | None = None, max_rotation_std_deg: float | None = None,
             max_t_std: float | None = None) -> EstimateResult:
    """Estimate the pose ``X_2 = R X_1 + t`` of two views from ray correspondences.

    Parameters
    ----------
    corr : CorrespondenceSet
        N correspondences, each view in its own frame (file units).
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

    Returns
    -------
    EstimateResult
    """
    from .. import residuals as residuals_mod

    robust_options = dict(robust=robust, refine=refine, seed=seed, confidence=confidence,
                          max_iterations=max_iterations, threshold=threshold,
                          threshold_deg=threshold_deg,
                          bounds={"rotation_std_deg": max_rotation_std_deg,
                                  "t_std_relative": max_t_std})

    fit1, fit2, how = _fits_for(corr, model, model1, model2, fits, tol)
    warnings = []
    lin = estimate_linear(corr, fit1, fit2, seed=seed)
    selection = None
    if how == "classified" and tol is None and (
            "non_central" in (fit1.name, fit2.name)
            or lin.extraction.evidence.get("near_degenerate")
            or {k for k, v in lin.determined.items() if not v} - _expected_undetermined(lin)):
        lin, selection, notes = _noise_ladder(corr, lin, seed, residuals_mod)
        warnings.extend(notes)
        fit1, fit2 = lin.fit1, lin.fit2
    elif how == "classified" and tol is None:
        _refuse_degenerate(corr, seed)

    rob = None
    if how != "classified":
        # Section 3: a class's estimator on rays of a sub-class has a multi-dimensional
        # solution space, exact without noise, only near under noise (where the exact null
        # space is 1-dimensional and any pose extracted from it may be far off). Wrong
        # matches would blur the comparison: it is made on the robust stage's inliers.
        rob = _robust_stage(corr, lin, robust_options)
        inliers = None if rob is None or rob.inliers.all() or not rob.inliers.any() \
            else rob.inliers
        specific = _forced_too_general(corr, lin, tol, seed, residuals_mod, inliers)
        if specific is not None:
            lin2, selection, msg = specific
            result = _result(corr, lin2, [msg], residuals_mod, selection, robust_options)
            if strict:
                where = f"{corr.name}: " if corr.name else ""
                raise DegenerateError(where + msg, evidence={**_evidence(lin),
                                                     "model_selection": selection},
                                      result=result.to_json())
            return result

    ev = lin.extraction.evidence
    planarity = ev.get("planarity", np.nan)
    if ev.get("homography", {}).get("planar"):
        h = ev["homography"]
        warnings.append(
            f"the rays of the two central views are related by a homography (a planar scene, "
            f"e.g. a calibration board, or too little parallax; gap of its smallest singular "
            f"values {h['homography_gap']:.2g} against the 8-point system's "
            f"{h['essential_gap']:.2g}): the 8-point system is degenerate on it (null space "
            f"of dimension {lin.null_dim}, smallest singular values "
            f"{_fmt(lin.singular_values[-3:])}); the pose is not determined linearly, a "
            f"robust/nonlinear estimate solves it")
    elif planarity < PLANAR_TOL and ev.get("near_degenerate"):
        warnings.append(
            f"the scene is planar (thickness {planarity:.2g} of its extent) and the linear "
            f"system nearly degenerate on it (smallest singular values "
            f"{_fmt(lin.singular_values[-3:])}): check the estimate (a robust/nonlinear "
            f"estimate is better conditioned)")

    if not all(lin.determined.values()) or lin.null_dim > 1:
        undetermined = [k for k, v in lin.determined.items() if not v]
        exact = lin.extraction.evidence.get("null_dim_exact", lin.null_dim)
        outcome = ("the pose was recovered from that solution space" if not undetermined
                   else "the data do not fix the pose")
        if lin.null_dim > 1 and exact >= lin.null_dim:
            warnings.append(f"the linear system has a null space of dimension {lin.null_dim} "
                            f"(rank {lin.unknowns - lin.null_dim} of {lin.unknowns}): {outcome}")
        elif lin.null_dim > 1:
            warnings.append(f"the linear system is nearly degenerate (its {lin.null_dim} "
                            f"smallest singular values {_fmt(lin.singular_values[-lin.null_dim:])} "
                            f"are within a factor {NEAR_GAP:g}; exact null space of dimension "
                            f"{exact}): the pose was "
                            f"taken from that {lin.null_dim}-dimensional candidate space, where "
                            f"it fits the data best" + ("" if not undetermined
                                                        else "; the data do not fix the pose"))
        if undetermined and _expected_undetermined(lin) != set(undetermined):
            msg = (f"the data do not determine the {', '.join(undetermined)} of the pose "
                   f"(model {_class_label(fit1, fit2)})")
            warnings.append(msg)
            cause = next((w for w in warnings if "homography" in w or "planar" in w), None)
            if cause is not None:
                msg = f"{msg}: {cause}"
            if strict:
                result = _result(corr, lin, warnings, residuals_mod, selection,
                                 robust_options, rob)
                # A nonlinear solve may fix what the linear system could not.
                if result.robust is None or {k for k, v in result.determined.items()
                                             if not v} - _expected_undetermined(lin):
                    raise DegenerateError(msg, evidence=_evidence(lin),
                                          result=result.to_json())
                return result
    result = _result(corr, lin, warnings, residuals_mod, selection, robust_options, rob)
    loose = {k for k, v in result.determined.items() if not v} - _expected_undetermined(lin)
    if strict and loose and result.robust is not None:
        where = f"{corr.name}: " if corr.name else ""
        precision = result.robust.get("refine", {}).get("precision")
        raise DegenerateError(f"{where}the data do not determine the {', '.join(sorted(loose))} "
                              f"of the pose to the required precision (model "
                              f"{_class_label(lin.fit1, lin.fit2)})",
                              evidence={**_evidence(lin), "precision": precision},
                              result=result.to_json())
    return result


def _expected_undetermined(lin: LinearEstimate) -> set:
    """What no data can determine for these classes: the scale of two central views, the
    rotation and translation of two central_infinite views, ..."""
    names = {lin.fit1.name, lin.fit2.name}
    if names == {"central"}:
        return {"scale"}
    return {k for k, v in _structural(lin.fit1, lin.fit2).items() if not v}


def _robust_stage(corr, lin: LinearEstimate, robust_options: dict):
    """:func:`robust.from_linear` on ``lin``, unless the classes leave the rotation
    undetermined whatever the data (two central_infinite views: a one-parameter family):
    then no refinement can choose a member, and it only wanders along the family (its
    angular error is not even suited to parallel rays), so None and the linear estimate
    stands."""
    from .. import robust as robust_mod

    if _rotation_free(lin):
        return None
    return robust_mod.from_linear(corr, lin, **robust_options)


def _rotation_free(lin: LinearEstimate) -> bool:
    """Two centres at infinity (orthographic views): their reduced matrix (Table 3, E_ci)
    holds R only up to a rotation family, whatever the data."""
    return lin.fit1.name == lin.fit2.name == "central_infinite"


def _structural(fit1: ClassFit, fit2: ClassFit) -> dict:
    """What an exact reduced matrix of these classes determines (a random pose, no noise)."""
    rng = np.random.default_rng(1)
    emap = essential.factor_map(fit1.basis, fit2.basis)
    from scipy.spatial.transform import Rotation
    R = Rotation.random(random_state=rng).as_matrix()
    t = rng.normal(size=3)
    w = emap.Mw @ essential.pose_vector(R, t)
    ext = extract.extract(emap, (w / np.linalg.norm(w))[:, None], None, R[None])
    return ext.determined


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
    from scipy.special import fdtri

    dfn = max(p_general - p_specific, 1)
    dfd = max(n - p_general, 1)
    rss_g = n * max(rms_general, _RMS_FLOOR) ** 2
    rss_s = n * max(rms_specific, _RMS_FLOOR) ** 2
    F = (rss_s - rss_g) / dfn / (rss_g / dfd)
    critical = float(fdtri(dfn, dfd, 1.0 - alpha))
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


def _rms_angle_deg(corr, pose: Pose, residuals_mod) -> float:
    """RMS angular residual (degrees, scale-free) of a pose: how model selection compares
    candidate classes."""
    a = residuals_mod.residuals(corr, pose).angle_deg
    return float(np.sqrt(np.mean(a[np.isfinite(a)] ** 2)))


def _forced_too_general(corr, lin0: LinearEstimate, tol, seed: int, residuals_mod,
                        inliers=None):
    """Whether the forced (or given) classes of ``lin0`` are more general than the rays.

    Each view's rays are fitted with every sub-class of its class (:data:`SUBCLASSES`), the
    pose is estimated with each candidate pair, and the model-selection rule of
    :func:`_noise_ladder` decides: the most specific pair whose estimate fits (RMS angular
    residual) as well as the best by :func:`nested_test`. With ``tol`` the views are instead
    classified at it and only that classification is a candidate. With ``inliers`` (bool,
    shape (N,): a robust stage's), the candidates, the forced classes included, are
    estimated and compared on those correspondences only. The forced classes are kept
    unless a sub-class passes the nested test against the best fit: a model the data
    determine is never swapped for another.

    Returns None when the forced classes are kept, else (LinearEstimate of the specific
    classes on all correspondences, selection dict for the JSON, warning).
    """
    fit1, fit2 = lin0.fit1, lin0.fit2
    rng = np.random.default_rng(seed)
    n = len(corr)
    idx = np.flatnonzero(inliers) if inliers is not None else np.arange(n)
    if len(idx) > _LADDER_SAMPLE:
        idx = np.sort(rng.choice(idx, _LADDER_SAMPLE, replace=False))
    sub = corr if len(idx) == n else corr.subset(idx)
    lin_forced = lin0
    if sub is not corr:
        try:
            lin_forced = estimate_linear(sub, fit1, fit2, seed=seed)
        except (InputError, DegenerateError):
            return None  # too few inliers to compare classes on
    views = (corr.view1, corr.view2) if n <= _LADDER_CLASSIFY else \
        tuple(v.subset(rng.choice(n, _LADDER_CLASSIFY, replace=False))
              for v in (corr.view1, corr.view2))
    if tol is not None:
        pairs = [tuple(classes.classify(v, tol).fit for v in views)]
    else:
        subs = (SUBCLASSES.get(fit1.name, ()), SUBCLASSES.get(fit2.name, ()))
        pairs = []
        for name in dict.fromkeys(subs[0] + subs[1]):
            try:
                pairs.append(tuple(classes.fit_class(v, name, seed) if name in s else f
                                   for v, s, f in zip(views, subs, (fit1, fit2))))
            except (InputError, DegenerateError):
                continue  # these rays cannot be fitted with this class at all
    cands = [(lin_forced, _rms_angle_deg(sub, lin_forced.pose, residuals_mod))]
    for b1, b2 in pairs:
        if b1 is None or b2 is None or not (b1.dim <= fit1.dim and b2.dim <= fit2.dim
                                            and b1.dim + b2.dim < fit1.dim + fit2.dim):
            continue
        try:
            lin = estimate_linear(sub, b1, b2, seed=seed)
        except (InputError, DegenerateError):
            continue
        cands.append((lin, _rms_angle_deg(sub, lin.pose, residuals_mod)))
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
    label0, label = _class_label(fit1, fit2), _class_label(lin.fit1, lin.fit2)
    s0 = lin0.singular_values
    selection = {
        "forced": {"view1": _model_name(fit1), "view2": _model_name(fit2)},
        "rms_angle_deg": rms, "forced_rms_angle_deg": cands[0][1],
        "forced_smallest_singular_values": s0[-4:].tolist(),
        "forced_null_dim": lin0.null_dim,
        "forced_null_dim_exact": lin0.extraction.evidence.get("null_dim_exact",
                                                              lin0.null_dim),
        "candidates": [
            {"model": {"view1": _model_name(c[0].fit1), "view2": _model_name(c[0].fit2)},
             "rms_angle_deg": c[1], "unknowns": c[0].unknowns, "nested_test": test,
             "class_residuals": {"view1": c[0].fit1.residuals, "view2": c[0].fit2.residuals}}
            for c, test in zip(cands, tests)]}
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
    msg = (f"model {label0} is more general than the data (section 3: its linear system has "
           f"{system}, smallest singular values {_fmt(s0[-3:])}): the rays are {label} "
           f"within the noise (RMS angular residual {rms:.3g} deg against {cands[0][1]:.3g} "
           f"for {label0} on {len(sub)} correspondences, F = {test['F']:.3g} within "
           f"{test['critical']:.3g} of F{tuple(test['dof'])} at {test['alpha']:g}); estimated "
           f"with that model")
    return lin, selection, msg


def _degenerate(lin: LinearEstimate) -> bool:
    """The linear system does not fix the pose of these classes: a multi-dimensional (exact
    or near) null space, or parts undetermined beyond what the classes leave free."""
    return (lin.null_dim > 1 or lin.extraction.evidence.get("null_dim_exact", 1) > 1
            or bool(lin.extraction.evidence.get("near_degenerate"))
            or bool({k for k, v in lin.determined.items() if not v}
                    - _expected_undetermined(lin)))


def _fmt(values) -> str:
    return "[" + ", ".join(f"{v:.2g}" for v in values) + "]"


def _evidence(lin: LinearEstimate) -> dict:
    return {"null_dim": lin.null_dim, "unknowns": lin.unknowns,
            "smallest_singular_values": lin.singular_values[-4:].tolist(),
            "determined": dict(lin.determined)}


#: Beyond this many correspondences the residual summary is computed on a seeded random
#: sample of this size (``"sampled"`` in the JSON says so; ``gencam check`` gives all).
RESIDUAL_SAMPLE = 200_000


def _result(corr, lin: LinearEstimate, warnings, residuals_mod, selection=None,
            robust_options=None, rob=None) -> EstimateResult:
    """The result of ``lin``, with robust estimation and refinement when ``robust_options``
    ask for them (``rob``: already run on ``lin``)."""
    if rob is None and robust_options:
        rob = _robust_stage(corr, lin, robust_options)
        if rob is None and _rotation_free(lin):
            warnings = list(warnings) + [
                f"{_class_label(lin.fit1, lin.fit2)}: the rotation is not determined by any "
                "method, so robust estimation and refinement do not apply: the linear "
                "estimate stands (one member of the solution family)"]
    pose, determined, extra = lin.pose, dict(lin.determined), None
    if rob is not None:
        pose, determined = rob.pose, dict(rob.determined)
        extra = {**rob.to_json(), "essential_matrix": _essential_of(pose, lin).tolist()}
        warnings = list(warnings) + list(rob.notes)
        if rob.inliers.any() and not rob.inliers.all():
            corr = corr.subset(rob.inliers)
    sample = corr
    if len(corr) > RESIDUAL_SAMPLE:
        idx = np.sort(np.random.default_rng(0).choice(len(corr), RESIDUAL_SAMPLE, replace=False))
        sample = corr.subset(idx)
    res = residuals_mod.check(sample, pose, determined=determined)
    if sample is not corr:
        res = {**res, "sampled": True, "n_sampled": RESIDUAL_SAMPLE,
               "n_correspondences": len(corr)}
    if rob is not None and rob.ransac is not None:
        res = {**res, "on": "inliers"}
    model = {"view1": _model_name(lin.fit1), "view2": _model_name(lin.fit2)}
    return EstimateResult(pose, determined, model, lin, res, list(warnings), selection, extra)


def _essential_of(pose: Pose, lin: LinearEstimate) -> np.ndarray:
    """The reduced essential matrix of ``pose`` in the linear estimate's canonical frames."""
    R_c, t_c = essential.canonical_pose(pose.R_2_1, pose.t_2_1, lin.fit1, lin.fit2)
    return essential.reduced_essential(R_c, t_c, lin.fit1.basis, lin.fit2.basis)


#: Tolerances, relative to each view's extent, at which the views are classified again when
#: the noise-free default leaves one non-central (or the system nearly degenerate): measured
#: rays are noisy, and a model more general than the rays is degenerate (section 3).
LADDER = (1e-4, 1e-3, 1e-2)
# Correspondences on which the candidates' residuals are compared, and rays per view
# classified again.
_LADDER_SAMPLE = 2000
_LADDER_CLASSIFY = 20000


def _noise_ladder(corr, lin0: LinearEstimate, seed: int, residuals_mod):
    """Model selection for rays that may be noisy: classify both views at the tolerances of
    :data:`LADDER`, estimate with each new pair of classes, and keep the most specific pair
    whose estimate fits (RMS angular residual, scale-free) as well as the best by
    :func:`nested_test` (the sampling scatter at this N, not a fixed factor). Rays that are a degenerate class of Table 1 within 1e-2 of their extent raise
    :class:`DegenerateError`.

    Rays that form an elliptic linear congruence at some tolerance are reported
    (``selection["congruence"]`` and a warning): the 17-point system is degenerate on them.

    Returns (LinearEstimate, selection dict for the JSON, list of warnings).
    """
    rng = np.random.default_rng(seed)
    n = len(corr)
    sub = corr.subset(rng.choice(n, _LADDER_SAMPLE, replace=False)) if n > _LADDER_SAMPLE \
        else corr

    def score(lin):
        return _rms_angle_deg(sub, lin.pose, residuals_mod)

    # A camera's class does not need a million rays: classify a seeded sample of each view.
    views = (corr.view1, corr.view2) if n <= _LADDER_CLASSIFY else \
        tuple(v.subset(rng.choice(n, _LADDER_CLASSIFY, replace=False))
              for v in (corr.view1, corr.view2))
    extents = [classes.extent(v) for v in views]
    cands = [(0.0, lin0, score(lin0))]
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
        cands.append((k, lin, score(lin)))
    (k, lin, rms), tests = _select(cands, len(sub), lambda c: -c[0])
    selection = {"tolerance_relative": k, "rms_angle_deg": rms, "candidates": [
        {"model": {"view1": _model_name(c[1].fit1), "view2": _model_name(c[1].fit2)},
         "tolerance_relative": c[0], "rms_angle_deg": c[2], "unknowns": c[1].unknowns,
         "nested_test": test} for c, test in zip(cands, tests)]}
    notes = []
    if lin is not lin0:
        notes.append(
            f"the rays are {_class_label(lin0.fit1, lin0.fit2)} at the noise-free default "
            f"tolerance but {_class_label(lin.fit1, lin.fit2)} within {k:g} of their extent, "
            f"whose estimate fits as well (RMS angular residual {rms:.3g} deg, against "
            f"{cands[0][2]:.3g}): estimated with it (--tol or --classify1 decide instead)")
    if congruence is not None and "non_central" in (_model_name(lin.fit1),
                                                    _model_name(lin.fit2)):
        selection["congruence"] = congruence
        notes.append(
            f"the rays of view {congruence['view']} form an elliptic linear congruence within "
            f"{congruence['tolerance_relative']:g} of their extent (classify: null space of "
            f"dimension {congruence['null_dim']}, smallest singular values "
            f"{_fmt(congruence['singular_values'][-3:])}; pencil form eigenvalues "
            f"{_fmt(congruence['form_eigenvalues'])} of one sign: no real line meets every "
            f"ray): non-central, but they span only 4 dimensions of line space, so the "
            f"17-point system is degenerate on them (no reduced system exists for this "
            f"class)" + ("" if lin.extraction.misfit <= _EXACT_MISFIT else
                         ": the linear estimate determines none of the pose, it is one "
                         "member of that solution space (a robust/nonlinear estimate may "
                         "fix it)"))
        # Whatever the extraction's algebra said of its candidate space: a 4-dimensional
        # span of line space leaves the 17-point system without a unique solution, unless
        # the pose fits the exact null space exactly (noise-free rays: misfit ~1e-14).
        if lin.extraction.misfit > _EXACT_MISFIT:
            lin = replace(lin, determined={"rotation": False, "translation": False,
                                           "scale": False})
    return lin, selection, notes


# Misfit of a pose to its candidate space at or below which the fit is exact (rounding).
_EXACT_MISFIT = 1e-8


def _refuse_degenerate(corr, seed: int):
    """Raise, as :func:`_noise_ladder` does, when either view's rays are a degenerate class
    of Table 1 within the loosest tolerance of :data:`LADDER`: also when the noise-free
    classes needed no ladder (noisy coplanar rays through one centre are central at the
    default tolerance, and their 8-point estimate looks determined but is not)."""
    rng = np.random.default_rng(seed)
    n, k = len(corr), LADDER[-1]
    for view, rays in enumerate((corr.view1, corr.view2), 1):
        if n > _LADDER_CLASSIFY:
            rays = rays.subset(rng.choice(n, _LADDER_CLASSIFY, replace=False))
        c = classes.classify(rays, k * classes.extent(rays))
        if c.fit is None:
            raise classes.degenerate_error(c, view, corr.name, rel_tol=k)


def _congruence_evidence(c: classes.Classification, view: int, k: float) -> dict:
    """Why the 17-point system is degenerate on an elliptic linear congruence: the
    classification's null space and the pencil's definite form (JSON-ready)."""
    return {"view": view, "type": c.pencil, "tolerance_relative": k, "null_dim": c.null_dim,
            "singular_values": c.singular_values.tolist(),
            "form_eigenvalues": c.pencil_form.tolist()}


def fit_from_json(obj: dict, where: str = "") -> ClassFit:
    """The ClassFit of a ``gencam classify`` result: :meth:`classes.ClassFit.from_json`."""
    return ClassFit.from_json(obj, where)
