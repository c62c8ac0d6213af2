"""The mixture model of the final refinement: inliers ~ N(0, sigma^2) plus outliers uniform
over the residuals' window, fitted by EM and refined on its likelihood; hidden outliers
(leverage), the uniformity test of the outliers, and the depth odds.
"""

from __future__ import annotations

import math

import numpy as np

from ..raypairs import ray_residuals, residuals_and_depths
from ..refine import _LOSSES, refine, residual_jacobian
from ..stats import normal_quantile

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
#: this many (all rows, so the window's inlier share is that of the whole), and the final
#: inliers and their least squares are on every row, from the sample's pose.
REFINE_ROWS = 50_000


def _mixture_refinement(rays, pose, inliers, kind, widen: bool, seed: int = 0,
                        test_width: float | None = None):
    """Refine on the likelihood of inliers ~ N(0, sigma^2) plus outliers uniform over the
    residuals' window, fitted by EM (:func:`fit_mixture`).

    Outliers that happen to fall within a threshold are indistinguishable one by one, but
    not as a population. The window starts at RANSAC's inliers (their largest residual)
    and, with ``widen``, grows to ``WINDOW_SIGMAS`` fitted sigmas when that is wider. Returns
    the refinement, the final inlier mask (residual within the window where an inlier is the
    likelier explanation), the mixture's parameters (``"holding_rows"``: final inliers over
    :data:`LEVERAGE_LIMIT` of a direction of the pose, kept for not being suspect) and the
    final inliers' residual bound (N,) (None without uniform outliers).

    Large N (more than :data:`REFINE_ROWS` rows): the rounds (EM fits, depth evidence and
    refinements) run on a seeded uniform sample of ``REFINE_ROWS`` of all rows (``seed``);
    then the window, the depth evidence, the final mask and its refinement are on all rows,
    with the sample's (share, sigma). ``mixture["fitted_on"]`` says how many rows the rounds
    used; ``refinement.n_used`` counts the final refinement's.

    With uniform outliers, the answer is least squares on the final inliers (converged):
    those within the window where an inlier is the likelier explanation, without the hidden
    outliers (:func:`_without_hidden`). Both sizes of input end in the same estimator.

    When RANSAC rejected nothing, or the residuals within ``test_width`` (RANSAC's
    threshold, default the window) show no uniform outliers (:func:`_outliers_uniform`),
    the tail is the inliers' own: the
    answer is least squares on RANSAC's inliers and the window, all of them inliers
    (``mixture["outliers_uniform"]`` false).
    """
    all_rays, n = rays, len(rays)
    r, parts = _rows_residuals(rays, pose, kind)
    half_width = float(np.max(np.abs(r[inliers])))
    sampled = n > REFINE_ROWS
    if sampled:
        sample = np.sort(np.random.default_rng(seed).choice(n, REFINE_ROWS, replace=False))
        rays = all_rays.subset(sample)
        r, parts = ray_residuals(rays, pose.R_2_1, pose.t_2_1, kind, with_parts=True)
    refinement, (share, sigma, half_width), (pose, r, parts) = _em_rounds(
        rays, pose, kind, half_width, widen, r, parts)
    if refinement is None:
        refinement = refine(all_rays.subset(inliers), pose, residual=kind)
    jacobian = None     # (r, J) of every row at the sample's pose, for the leverage test
    if sampled:   # every row at the sample's pose and mixture (docstring)
        r, parts, J = _rows_jacobian(all_rays, pose, kind)
        jacobian = (r, J)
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
    odds = _depth_odds(parts, window)
    final = window
    hidden = np.zeros(0, dtype=np.int64)
    bound, holding = None, np.zeros(0, dtype=np.int64)
    if uniform:
        bound = _likelier_inlier(share, sigma, half_width, odds)
        final = window & (np.abs(r) <= bound)
        refinement, final, hidden, holding = _without_hidden(
            all_rays, refinement, final, kind, sigma, _depth_suspects(parts, odds, window),
            jacobian)
        if not len(hidden):
            # The rounds stop after a few evaluations each (they follow a moving model), and
            # a sample's pose is not every row's: the answer is least squares on the final
            # inliers, converged.
            refinement = refine(all_rays.subset(final), refinement.pose, residual=kind)
    mixture = {"inlier_share": share, "sigma": sigma, "half_width": half_width,
               "outliers_uniform": uniform, "hidden_outliers": int(len(hidden)),
               "depth_evidence": bool(np.any(odds != 1.0)),
               "unit": "radians" if kind == "angular" else "file units",
               "fitted_on": len(rays), "holding_rows": holding.tolist()}
    return refinement, final, mixture, bound


def _em_rounds(rays, pose, kind: str, half_width: float, widen: bool, r, parts):
    """The EM-and-refine rounds (at most :data:`_MIXTURE_ROUNDS`): fit (share, sigma) by EM on
    the residuals within the window (with their depth odds), refine on the mixture's
    likelihood for a few evaluations (:data:`_MIXTURE_NFEV`), widen the window to
    :data:`WINDOW_SIGMAS` sigmas with ``widen``; stop when the model no longer moves.

    ``r, parts``: :func:`ray_residuals` of ``pose`` on ``rays`` (``kind``'s unit: radians or
    file units). Returns ``(refinement or None, (share, sigma, half_width), (pose, r,
    parts))``, the last the final pose and its residuals on ``rays``."""
    refinement, share, sigma = None, None, None
    for _ in range(_MIXTURE_ROUNDS):
        window = np.abs(r) <= half_width
        odds = _depth_odds(parts, window)
        fitted = fit_mixture(r[window], half_width, outlier_odds=odds[window],
                             share=1.0 - window_outlier_share(r, half_width))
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
    return refinement, (share, sigma, half_width), (pose, r, parts)


#: Rows with ``w < |r| <= OUTLIER_BAND w`` (just beyond the window of half width w) measure
#: the outliers' density near zero (:func:`window_outlier_share`).
OUTLIER_BAND = 4.0


def window_outlier_share(r: np.ndarray, half_width: float) -> float:
    """The share of the rows within the window ``|r| <= half_width`` that are outliers,
    measured by the outliers' density just beyond it.

    Within a window a few sigmas wide, a Gaussian's tail and a uniform component trade off
    (EM finds "outliers" among inliers' tails, and sigma too small). Beyond the window every
    row is an outlier, and outliers spread far wider than the window are locally uniform in
    ``|r|``: the ``n_band`` rows of the band ``(w, OUTLIER_BAND w]`` predict
    ``n_band / (OUTLIER_BAND - 1)`` of them within the window. ``r``: every row's residual.
    """
    a = np.abs(r)
    n_window = np.count_nonzero(a <= half_width)
    n_band = np.count_nonzero((a > half_width) & (a <= OUTLIER_BAND * half_width))
    if n_window == 0:
        return 0.0
    return float(min(n_band / (OUTLIER_BAND - 1.0) / n_window, 1.0 - 1e-6))


def _rows_residuals(rays, pose, kind: str):
    """The residuals of ``pose`` on every row and the parts of them this stage reads (the
    depth scale ``rho`` of :func:`_depth_odds`), in blocks of rows
    (:func:`raypairs.residuals_and_depths`): the mixture stage sees all N rows of large
    inputs, where a dozen N-long parts would dominate the memory."""
    r, rho = residuals_and_depths(rays, pose.R_2_1, pose.t_2_1, kind)
    return r, ({} if rho is None else {"rho": rho})


def _rows_jacobian(rays, pose, kind: str):
    """:func:`_rows_residuals` with the Jacobian of every row, (N, 6), in the same pass
    (blocks of :data:`raypairs.BLOCK_ROWS` rows): the leverage test reads it instead of
    evaluating its rows again. Returns ``(r (N,), parts, J (N, 6))``."""
    n = len(rays)
    r, J = np.empty(n), np.empty((n, 6))
    rho = np.empty(n) if kind == "angular" else None
    R, t = pose.R_2_1, pose.t_2_1
    for rows, block in rays.blocks():
        evaluated = ray_residuals(block, R, t, kind, with_parts=True)
        r[rows], J[rows] = residual_jacobian(block, R, t, kind, evaluated=evaluated)
        if rho is not None:
            rho[rows] = evaluated[1]["rho"]
    return r, ({} if rho is None else {"rho": rho}), J


def _likelier_inlier(share: float, sigma: float, half_width: float, odds) -> np.ndarray:
    """The residual bound (N,) within which an inlier is the likelier explanation,
    ``g N(r; sigma) > (1 - g) odds / (2 w)``, at most the window's half width."""
    e = (1.0 - share) * sigma * math.sqrt(2.0 * math.pi) / (2.0 * half_width) * odds
    with np.errstate(divide="ignore"):
        crossing = np.where(e > 0, sigma * np.sqrt(2.0 * np.log(np.maximum(share / e, 1.0))),
                            half_width)
    return np.minimum(crossing, half_width)


#: An inlier whose externally studentized residual exceeds this is an outlier that pulls
#: the pose onto itself (:func:`_hidden_outliers`); genuine rows pass it with probability
#: 1 - 6e-5 each.
STUDENTIZED_LIMIT = 4.0
#: With uniform outliers present, no inlier may carry more than this share of the
#: information of a direction of the pose (its hat-matrix diagonal, :func:`_hidden_outliers`).
LEVERAGE_LIMIT = 0.5


#: Rounds of :func:`_without_hidden` (at most): removing a wrong match that pulled the pose
#: onto itself lets the next one's leverage and residual show.
HIDDEN_ROUNDS = 4


#: A row whose log depth is farther than this many robust sigmas (1.4826 MAD) from the
#: median of the window's is atypical of the inliers (:func:`_depth_suspects`).
DEPTH_SIGMAS = 3.0


def _depth_suspects(parts, odds, window) -> np.ndarray | None:
    """The rows (N,) whose triangulated depth makes them suspect: typical of the outliers
    (``odds > 1``, :func:`_depth_odds`) or atypical of the window's rows (log depth
    ``rho`` beyond :data:`DEPTH_SIGMAS` robust sigmas of their median). A wrong match that
    nearly meets near a camera is consistent with the pose and pulls it; the depths of the
    true scene points are elsewhere. None without depths (distance residuals): every row
    is suspect."""
    rho = parts.get("rho")
    if rho is None:
        return None
    logd = np.log(np.maximum(rho, 1e-300))
    centre = np.median(logd[window])
    spread = 1.4826 * np.median(np.abs(logd[window] - centre))
    return (np.asarray(odds) > 1.0) | (np.abs(logd - centre) > DEPTH_SIGMAS * spread)


def _without_hidden(rays, refinement, final, kind: str, sigma: float, suspect,
                    jacobian=None):
    """Remove :func:`_hidden_outliers` from ``final`` and refine without them, round after
    round until none is left (at most :data:`HIDDEN_ROUNDS`); ``(refinement, final,
    indices removed, indices holding)``, the last the final rows over
    :data:`LEVERAGE_LIMIT` that were kept (:func:`_hidden_outliers`' last round). Two wrong
    matches near a camera share their pull: each one's leverage shows only once the other is
    gone. ``jacobian``: every row's ``(r, J)`` at
    ``refinement.pose`` if already evaluated (the first round reads it)."""
    final = final.copy()
    removed, holding = [], np.zeros(0, dtype=np.int64)
    for _ in range(HIDDEN_ROUNDS):
        if final.sum() <= 12:
            break
        hidden, holding = _hidden_outliers(rays, refinement.pose, final, kind, sigma,
                                           suspect, jacobian)
        if not len(hidden):
            break
        removed.append(hidden)
        final[hidden] = False
        refinement = refine(rays.subset(final), refinement.pose, residual=kind)
        jacobian = None     # evaluated at the pose before
    return refinement, final, (np.concatenate(removed) if removed else
                               np.zeros(0, dtype=np.int64)), holding


def _hidden_outliers(rays, pose, mask, kind, sigma, suspect=None,
                     jacobian=None) -> np.ndarray:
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
    rows rarely do: the others' leverages are ~p / N). With depths known, that distrust is
    only for the ``suspect`` rows (N,) (:func:`_depth_suspects`): a genuine row seen from
    an unusual direction also carries a large share of the information, and the pose
    needs it.

    ``jacobian``: ``(r (N,), J (N, 6))`` of every row at ``pose`` when already evaluated
    (:func:`_rows_jacobian`); else the rows of ``mask`` are evaluated here.

    Returns the indices of the hidden outliers, and of the rows over ``LEVERAGE_LIMIT`` that
    are not (not suspect: the pose rests on them, unverified by the others).
    """
    idx = np.flatnonzero(mask)
    if jacobian is not None:
        r, J = jacobian[0][idx], jacobian[1][idx]
    else:
        # Block by block (the Jacobian's temporaries are a dozen arrays of a block's length).
        r, J = np.empty(len(idx)), np.empty((len(idx), 6))
        for at, block in rays.blocks(idx):
            r[at], J[at] = residual_jacobian(block, pose.R_2_1, pose.t_2_1, kind)
    h = np.clip(leverages(J, J), 0.0, 1.0 - 1e-12)
    scaled = np.abs(r) / np.sqrt(1.0 - h)
    # The rows' own scale (1.4826 MAD of the leverage-scaled residuals), not the mixture's
    # sigma: the wrong matches this looks for inflate a fitted sigma and hide behind it.
    studentized = scaled / (1.4826 * float(np.median(scaled)) or sigma)
    suspect = np.ones(len(idx), bool) if suspect is None else suspect[idx]
    high = h > LEVERAGE_LIMIT
    hidden = (studentized > STUDENTIZED_LIMIT) | (high & suspect)
    return idx[hidden], idx[high & ~hidden]


def leverages(J_fit: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``h_i = J_i (J_fit^T J_fit)^+ J_i^T`` for each row of J (M, 6): the hat-matrix
    diagonal of the least squares of ``J_fit`` (N, 6) for its own rows, a row's predictive
    leverage for others. Computed on columns scaled to unit norm (the pseudo-inverse's cut
    at 1e-10 of the largest singular value must not depend on whether t is in metres or
    millimetres)."""
    A = J_fit.T @ J_fit
    norms = np.sqrt(np.diag(A))
    inv = 1.0 / np.where(norms > 0, norms, 1.0)
    scale = np.outer(inv, inv)                      # D A D: A with unit-norm columns
    A_inv = np.linalg.pinv(A * scale, rcond=1e-10) * scale
    # J_i A^+ J_i^T as one (M, 6) product and a row-wise dot (a three-operand einsum
    # loops without BLAS: 4x slower at 1e6 rows).
    return np.einsum("ij,ij->i", J @ A_inv, J)


def _outliers_uniform(r_window, sigma: float, half_width: float) -> bool:
    """Whether the mixture's outlier component is what it claims, uniform over the window.

    Beyond ``OUTLIER_SIGMAS`` fitted sigmas, and beyond where fewer than half a Gaussian
    inlier of the window's n rows is expected (``P(|z| > z_n) = 0.5 / n``: at 10,000 rows
    3 sigmas still leave 27 inliers, which read as a heavy tail), uniform outliers fall into
    the window's outer half in proportion to its width; fewer there by more than
    :data:`UNIFORM_TEST_DEVIATIONS` binomial deviations reject it: the residuals have a
    heavy-tailed inlier distribution (as measured corners do), and the mixture would throw
    good rows away. (Three, not two: wrongly rejecting uniform outliers keeps every one
    within the window, up to its edge, as an inlier; wrongly accepting them drops a few
    inliers of the tail.)
    """
    z_n = -normal_quantile(0.25 / max(len(r_window), 1))
    inner = max(OUTLIER_SIGMAS, z_n) * sigma
    if not half_width > 2.0 * inner:
        return True
    r = np.abs(r_window)
    tail = r > inner
    n = int(tail.sum())
    if n < UNIFORM_TEST_MIN:
        return True     # too few rows beyond the inliers to tell a tail from outliers
    outer = np.count_nonzero(r > 0.5 * half_width)
    p = 0.5 * half_width / (half_width - inner)
    return not outer < n * p - UNIFORM_TEST_DEVIATIONS * math.sqrt(n * p * (1.0 - p))


#: Residuals beyond this many fitted sigmas are the outliers' (for :func:`_outliers_uniform`).
OUTLIER_SIGMAS = 3.0
#: Rows beyond OUTLIER_SIGMAS that :func:`_outliers_uniform` needs to reject uniformity.
UNIFORM_TEST_MIN = 10
#: Binomial deviations below the expected outer count that reject uniform outliers.
UNIFORM_TEST_DEVIATIONS = 3.0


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


def mixture_loss(inlier_share: float, sigma: float, half_width: float, outlier_odds=1.0):
    """The negative log-likelihood of residuals drawn from a mixture of inliers,
    Gaussian N(0, sigma^2), and outliers, uniform on [-half_width, half_width], as a robust
    loss of ``z = (r / sigma)^2``::

        rho(z) = -2 log((g exp(-z / 2) + e) / (g + e)),   e = (1 - g) sigma sqrt(2 pi) / (2 w)

    ``rho'(z)`` is the posterior probability that the residual is an inlier (up to the
    normalisation at 0), so Gauss-Newton on it is EM's reweighting. With no outliers
    (g = 1) it is the plain least squares of the Gaussian model. ``outlier_odds`` (scalar or
    one per residual) multiplies e: other evidence on each correspondence, such as how much
    likelier its triangulated depth is for an outlier than for an inlier.

    Returns
    -------
    (rho, rho') : callables of z, for :func:`refine` with ``f_scale=sigma``.
    """
    g = float(np.clip(inlier_share, 1e-6, 1.0))
    e = (1.0 - g) * sigma * math.sqrt(2.0 * math.pi) / (2.0 * half_width) * np.asarray(
        outlier_odds, dtype=float)
    if np.all(e == 0.0):
        return _LOSSES["linear"]

    def rho(z, rows=slice(None)):   # rows: the block of residuals z is (per-row odds)
        e_r = e[rows] if e.ndim else e
        return -2.0 * np.log((g * np.exp(-0.5 * z) + e_r) / (g + e_r))

    def drho(z, rows=slice(None)):
        e_r = e[rows] if e.ndim else e
        q = g * np.exp(-0.5 * z)
        return q / (q + e_r) * (g + e_r) / g

    rho.per_row = drho.per_row = bool(e.ndim)
    return rho, drho


def fit_mixture(r: np.ndarray, half_width: float, iterations: int = 30, outlier_odds=1.0,
                share: float | None = None):
    """EM estimate of (inlier share, sigma) of residuals ``r`` under :func:`mixture_loss`'s
    model, starting from sigma = 1.4826 median |r| (the MAD) and an inlier share of 0.9, or
    of sigma alone at a known inlier ``share`` (:func:`window_outlier_share`).

    The residuals are those within ``[-half_width, half_width]``, so the Gaussian is taken
    as truncated there: its density is renormalised in the E-step and the M-step's variance
    corrected by the truncated normal's ``1 - 2 c phi(c) / (2 Phi(c) - 1)``, c = w / sigma
    (otherwise a window of 1.5 sigma would report sigma 26 % too small). ``outlier_odds``
    as in :func:`mixture_loss`.
    """
    r = np.asarray(r, dtype=float)
    sigma = max(1.4826 * float(np.median(np.abs(r))), 1e-300)
    g = 0.9 if share is None else float(np.clip(share, 1e-6, 1.0))
    r2 = r * r
    for _ in range(iterations):
        c = half_width / sigma
        mass = math.erf(c / math.sqrt(2.0))                   # 2 Phi(c) - 1
        dens_in = g * np.exp(-0.5 * r2 / sigma ** 2) / (sigma * math.sqrt(2 * math.pi)
                                                        * max(mass, 1e-300))
        dens_out = (1.0 - g) / (2.0 * half_width) * np.asarray(outlier_odds, dtype=float)
        p = dens_in / np.maximum(dens_in + dens_out, 1e-300)
        if share is None:
            g = float(np.clip(p.mean(), 1e-6, 1.0))
        var = float(p @ r2) / max(float(p.sum()), 1e-300)
        ratio = 1.0 - 2.0 * c * math.exp(-0.5 * c * c) / (math.sqrt(2 * math.pi)
                                                           * max(mass, 1e-300))
        sigma = max(math.sqrt(var / max(ratio, 0.05)), 1e-300)
    return g, sigma
