"""The linear estimate of the pose for given classes of two views (paper sections 5-6).

:func:`estimate_linear` runs the paper's linear algorithm as steps: condition both views'
lines and solve the reduced system ``D w = 0`` (:mod:`essential`), read the dimension of its
null space off the singular values, extract R and t from that space or, under noise, from a
larger near-null one (:mod:`extract`), and express the pose in the input frames. Its evidence
includes the scene's planarity and, for two central views, the homography test.

Also here: what a pair of classes determines whatever the data (:func:`_structural`), the
verdicts model selection and the orchestrator read off a linear estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import classes, essential, extract, plucker, rotations
from ..classes import ClassFit
from ..errors import InputError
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


@dataclass(frozen=True, eq=False)
class LinearEstimate:
    """The linear estimate of the pose and its evidence (:func:`estimate_linear`), with the
    JSON of ``gencam estimate``'s linear part (``to_json()``).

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

    @property
    def rank_deficient(self) -> bool:
        """Whether the system leaves the pose to a nonlinear search: a multi-dimensional
        solution space (exact, or near and fitting better), or a nearly degenerate system
        whose larger candidate spaces were not searched (``near_spaces=False``)."""
        return self.null_dim > 1 or bool(self.extraction.evidence.get("near_spaces_skipped"))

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
    """``"axial"`` for two views of one class, ``"central/axial"`` for a mixed pair."""
    n1, n2 = fit1.name, fit2.name
    return n1 if n1 == n2 else f"{n1}/{n2}"


def _model_name(fit: ClassFit) -> str:
    """The model name a class is reported under (a linear complex is non_central)."""
    return "non_central" if fit.name == classes.LINEAR_COMPLEX else fit.name


def _fmt(values) -> str:
    """Singular values and the like for a message: ``[1.2e-05, 0.0031]``."""
    return "[" + ", ".join(f"{v:.2g}" for v in values) + "]"


def estimate_linear(corr: CorrespondenceSet, fit1: ClassFit, fit2: ClassFit,
                    R_init=None, seed: int = 0, search: bool = True,
                    near_spaces: bool = True) -> LinearEstimate:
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
    near_spaces : bool
        Under noise, also extract from the larger candidate spaces of a nearly degenerate
        system (:func:`_candidate_dims`). False extracts from the exact null space alone (and
        a multi-dimensional one's next singular vector) and lists the dimensions left out
        in ``evidence["near_spaces_skipped"]``: for the start of a robust stage, which
        estimates again on its inliers (wrong matches alone make the system of every row
        look nearly degenerate, and each space costs an extraction).

    Returns
    -------
    LinearEstimate

    Raises
    ------
    InputError
        Fewer correspondences than the classes need.
    """
    cond1, cond2, emap, sol = _system(corr, fit1, fit2)
    rel, null_exact = _null_dim_exact(sol.singular_values, sol.floor)
    cheirality = _cheirality_sample(corr, fit1, fit2, cond1, cond2, seed)
    R_init_n = None
    if R_init is not None:
        R_init_n = fit2.R_c_v @ np.asarray(R_init, float) @ fit1.R_c_v.T
    exact_dims, near_dims = _candidate_dims(sol.singular_values, null_exact, emap.rank)
    dims = exact_dims + near_dims if near_spaces else exact_dims
    # A free scale is reported as a unit baseline in file units: 1 / scale normalised.
    null_dim, ext = _best_extraction(emap, sol, dims, cheirality, R_init_n,
                                     unit=1.0 / cond1.scale, search=search)
    ext.evidence["near_degenerate"] = bool(near_dims) or null_exact > 1
    if near_dims and not near_spaces:
        ext.evidence["near_spaces_skipped"] = near_dims
    ext.evidence["null_dim_exact"] = null_exact
    ext.evidence["planarity"] = _planarity(cheirality, ext.R, ext.t)
    determined = dict(ext.determined)
    if fit1.name == fit2.name == "central":
        ext.evidence["homography"] = _central_homography(corr, cond1, cond2,
                                                         sol.singular_values)
        if ext.evidence["homography"]["planar"]:
            # Every pose of the homography's decompositions fits: none is determined linearly.
            determined.update(rotation=False, translation=False, scale=False)
    pose, E, E_lin = _in_input_frames(ext, emap, sol.vectors[:, -null_dim:], fit1, cond1,
                                      fit2, cond2)
    return LinearEstimate(pose, determined, fit1, fit2, len(corr), emap.n_min,
                          emap.rank, null_dim, rel, E, E_lin, ext)


def _system(corr: CorrespondenceSet, fit1: ClassFit, fit2: ClassFit):
    """(cond1, cond2, emap, solution): the normalised frames, the essential map of the classes
    and the solved design matrix of ``corr`` (:func:`essential.solve_rays`); InputError for
    fewer correspondences than the classes need."""
    _check_count(corr, fit1, fit2)
    cond1, cond2 = essential.conditioning(fit1, fit2, corr.view1.plucker, corr.view2.plucker)
    emap = essential.factor_map(cond1.basis, cond2.basis)
    return cond1, cond2, emap, essential.solve_rays(corr.view1.plucker, corr.view2.plucker,
                                                    cond1, cond2, emap)


def system_gap(corr: CorrespondenceSet, fit1: ClassFit, fit2: ClassFit) -> bool:
    """Whether the linear system of these classes on ``corr`` has a clear gap: an exact null
    space of dimension 1 and no singular value within ``NEAR_GAP`` of its smallest, the
    sign that the data determine the classes (section 3: rays of a sub-class leave a
    multi-dimensional, or under noise nearly multi-dimensional, solution space). The system
    alone, without extracting a pose: what :func:`_degenerate` reads off it."""
    _, _, emap, sol = _system(corr, fit1, fit2)
    _, null_exact = _null_dim_exact(sol.singular_values, sol.floor)
    _, near = _candidate_dims(sol.singular_values, null_exact, emap.rank)
    return null_exact == 1 and not near


def _check_count(corr: CorrespondenceSet, fit1: ClassFit, fit2: ClassFit) -> None:
    """Raise :class:`InputError` when ``corr`` has fewer correspondences than the classes'
    minimum (Table 3: the rank of their essential map, less one)."""
    n_min = essential.factor_map(fit1.basis, fit2.basis).n_min
    n = len(corr)
    if n < n_min:
        where = f"{corr.name}: " if corr.name else ""
        # Noisy rays of a more specific camera (a pinhole calibrated as a general camera)
        # are non-central at the default tolerance: say how to ask for fewer.
        hint = ("; a more specific class needs fewer (--model, or --tol to classify the rays "
                "more loosely)" if "non_central" in (fit1.name, fit2.name) else "")
        raise InputError(f"{where}model {_class_label(fit1, fit2)} needs at least "
                         f"{n_min} correspondences, got {n}{hint}")


def _null_dim_exact(s: np.ndarray, floor: float):
    """(singular values relative to the largest, dimension of the exact null space >= 1) of
    the design matrix with singular values ``s`` (descending), ``floor`` the relative level
    its solver cannot resolve below (:class:`essential.LinearSolution`)."""
    rel = s / s[0] if s[0] > 0 else s
    # Through the normal matrix the smallest singular values have a floor of ~sqrt(eps).
    return rel, max(1, int(np.count_nonzero(rel <= max(NULL_TOL, 4.0 * floor))))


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


# Correspondences used by the cheirality test (a seeded subsample beyond this).
_FRONT_SAMPLE = 1000


def _cheirality_sample(corr, fit1, fit2, cond1, cond2, seed: int) -> extract.Cheirality:
    """The cheirality test on a seeded sample of at most ``_FRONT_SAMPLE`` correspondences,
    lines and observation points in the normalised frames (``cond1``, ``cond2``)."""
    n = len(corr)
    rng = np.random.default_rng(seed)
    # A random order, so that any prefix of it is a random sample too (extract uses one).
    idx = rng.choice(n, _FRONT_SAMPLE, replace=False) if n > _FRONT_SAMPLE \
        else rng.permutation(n)
    return extract.Cheirality(cond1.lines(corr.view1.plucker[idx]),
                              _origins(corr.view1, fit1, cond1, idx),
                              cond2.lines(corr.view2.plucker[idx]),
                              _origins(corr.view2, fit2, cond2, idx),
                              _slack(corr.view1, fit1, cond1),
                              _slack(corr.view2, fit2, cond2))


def _candidate_dims(s: np.ndarray, null_exact: int, rank: int) -> tuple:
    """(exact, near): the dimensions of the candidate spaces (the last singular vectors of the
    design matrix, singular values ``s`` descending) the pose is extracted from, the exact
    null space first.

    The null space's dimension is exact only without noise. Under noise a degenerate
    configuration (a rig whose pairs stay within a camera, a model more general than the
    rays) leaves the next singular values close to the smallest: then the pose is also
    extracted from the larger candidate spaces within ``NEAR_GAP`` (``near``).
    """
    dims = [null_exact]
    if null_exact > _NEAR_MAX:
        pass  # a model far more general than the data (estimate() re-classifies): no more
    elif null_exact > 1 and null_exact + 1 <= rank - 2:
        # An exact multi-dimensional null space in noisy data is structural and may hold only
        # spurious solutions (a locally-central rig's, where rays meet at the camera centres):
        # the true one is then the next singular vector.
        dims.append(null_exact + 1)
    base = dims[-1]
    near = [m for m in range(base + 1, min(base + 2, rank - 2, _NEAR_MAX + 1) + 1)
            if s[-m] <= NEAR_GAP * s[-base]]
    return dims, near


def _best_extraction(emap, sol, dims, cheirality, R_init_n, unit: float, search: bool):
    """(m, Extraction): the pose extracted from each candidate space of dimension m in
    ``dims`` (normalised frames), keeping the one whose rays meet in front and whose
    structured matrix best fits the data (smallest algebraic residual ``|D w|``).
    ``evidence["null_dim_tried"]`` records every residual."""
    s = sol.singular_values
    tried = []
    for m in dims:
        ext = extract.extract(emap, sol.vectors[:, -m:], cheirality, R_init_n,
                              unit=unit, search=search)
        w = emap.Mw @ essential.pose_vector(ext.R, ext.t)
        # Residuals at the rounding level (noise-free data) are all equal: the smallest m wins.
        tried.append((max(sol.residual(w), 1e-12 * s[0]) * (1.0 + 1e-9 * m), m, ext))
    # Poses whose rays meet in front first, then the smallest algebraic residual.
    _, null_dim, ext = min(tried, key=lambda T: (T[2].evidence.get("in_front", 1.0) < 0.5,
                                                 T[0]))
    ext.evidence["null_dim_tried"] = {str(m): r for r, m, _ in tried}
    return null_dim, ext


# Correspondences of the homography test of two central views (the first ones).
_HOMOGRAPHY_ROWS = 20000


def _central_homography(corr, cond1, cond2, s: np.ndarray) -> dict:
    """:func:`_homography_test` of two central views on their first ``_HOMOGRAPHY_ROWS``
    ray directions (normalised frames), against the gap of the 8-point system's singular
    values ``s``."""
    rows = slice(0, _HOMOGRAPHY_ROWS)
    return _homography_test(cond1.lines(corr.view1.plucker[rows])[:, :3],
                            cond2.lines(corr.view2.plucker[rows])[:, :3],
                            float(s[-1] / s[-2]) if s[-2] > 0 else 1.0)


def _in_input_frames(ext, emap, W, fit1, cond1, fit2, cond2):
    """(Pose, E, E_lin) from the normalised-frame extraction: the pose in the input frames
    (file units), the reduced matrix of that pose in the canonical frames, and the linear
    estimate (the last column of ``W``, M's range coordinates) in the same frames, scaled to
    match E."""
    R, t = essential.similarity_pose(ext.R, ext.t, fit1, cond1, fit2, cond2)
    R_c, t_c = essential.canonical_pose(R, t, fit1, fit2)
    E = essential.reduced_essential(R_c, t_c, fit1.basis, fit2.basis)
    E_lin = (emap.U @ W[:, -1]).reshape(emap.shape)
    E_lin = cond2.reduce_map().T @ E_lin @ cond1.reduce_map()
    E_lin *= np.vdot(E_lin, E) / max(np.vdot(E_lin, E_lin), 1e-300)
    return Pose(R, t), E, E_lin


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
    _, _, p1, p2 = cheirality.meeting(R, t)
    X = 0.5 * (p1 + p2)
    X = X[np.all(np.isfinite(X), axis=1)]
    if len(X) < 4:
        return float("nan")
    sv = np.linalg.svd(X - np.median(X, axis=0), compute_uv=False)
    return float(sv[2] / sv[0]) if sv[0] > 0 else float("nan")


# --- what a linear estimate determines -----------------------------------------------------

def _expected_undetermined(lin: LinearEstimate) -> set:
    """What no data can determine for these classes: the scale of two central views, the
    rotation and translation of two central_infinite views, ..."""
    names = {lin.fit1.name, lin.fit2.name}
    if names == {"central"}:
        return {"scale"}
    return {k for k, v in _structural(lin.fit1, lin.fit2).items() if not v}


def _structural(fit1: ClassFit, fit2: ClassFit) -> dict:
    """What an exact reduced matrix of these classes determines (a random pose, no noise)."""
    return dict(_structural_of(essential.factor_map(fit1.basis, fit2.basis)))


@lru_cache(maxsize=16)
def _structural_of(emap) -> dict:
    """:func:`_structural` of a class pair's map (one object per pair of bases,
    :func:`essential.factor_map`): one extraction per pair, not one per question."""
    rng = np.random.default_rng(1)
    R = rotations.random(1, rng)[0]
    t = rng.normal(size=3)
    w = emap.Mw @ essential.pose_vector(R, t)
    ext = extract.extract(emap, (w / np.linalg.norm(w))[:, None], None, R[None])
    return ext.determined


def _rotation_free(lin: LinearEstimate) -> bool:
    """Two centres at infinity (orthographic views): their reduced matrix (Table 3, E_ci)
    holds R only up to a rotation family, whatever the data."""
    return lin.fit1.name == lin.fit2.name == "central_infinite"


def _loose(lin: LinearEstimate, determined: dict) -> set:
    """The parts of the pose ``determined`` leaves free beyond what the classes of ``lin``
    leave free whatever the data (:func:`_expected_undetermined`)."""
    return {k for k, v in determined.items() if not v} - _expected_undetermined(lin)


def _degenerate(lin: LinearEstimate) -> bool:
    """The linear system does not fix the pose of these classes: a multi-dimensional (exact
    or near) null space, or parts undetermined beyond what the classes leave free."""
    return (lin.null_dim > 1 or lin.extraction.evidence.get("null_dim_exact", 1) > 1
            or bool(lin.extraction.evidence.get("near_degenerate"))
            or bool(_loose(lin, lin.determined)))


def _evidence(lin: LinearEstimate) -> dict:
    """The linear system's evidence a :class:`DegenerateError` carries (JSON-ready)."""
    return {"null_dim": lin.null_dim, "unknowns": lin.unknowns,
            "smallest_singular_values": lin.singular_values[-4:].tolist(),
            "determined": dict(lin.determined)}
