r"""How well a pose makes ray correspondences meet: per-correspondence residuals and ``check``.

For correspondence i, ray 1 ``L1 = (a1, b1)`` (view-1 frame) and ray 2 ``L2 = (a2, b2)``
(view-2 frame) are scaled to unit directions (``|a| = 1``, :func:`plucker.normalize`), and ray 1
is moved into view 2 by the pose ``X_2 = R X_1 + t`` (section 2):
``L1' = (a1', b1') = (R a1, R b1 - [t]x R a1)``, its origin ``o1' = R o1 + t``.

Algebraic residual (eq. 5), signed, one per correspondence::

    r_alg = L2^T E_n L1 = a2 . b1' + b2 . a1'      with  E_n = [[-[t]x R, R], [R, 0]]

(the reciprocal product of eq. 2 of L1' and L2). It is ``sin(phi) * d`` up to sign, where phi
is the angle between the two lines and d their distance: in file units, and weak for
near-parallel rays, which is why it is reported but not the residual to set limits on.

Metric distance (CONVENTIONS' ``"distance"``), file units: the length of the common
perpendicular of L1' and L2, :func:`plucker.distance`::

    d = |a2 . b1' + b2 . a1'| / |a1' x a2|          (skew lines)
    d = |(o2 - o1') x a1'|                            (parallel lines, sin(phi) < 1e-10)

Angular residual, degrees: the one angular residual of gencam (robust scoring, refinement,
``--threshold-deg`` and ``check --max-angle`` all measure it: the ray layer computes it,
:func:`raypairs.ray_residuals`, batched over poses, as ``r_i = sqrt(2) theta_i`` in radians,
and ``check`` takes its angles, depths and cheirality from there).
Real rays come from pixels, so their noise is an angle about where each ray is observed.
Let ``lambda_i`` be the distance from that place on ray i to its foot ``p_i`` of the common
perpendicular (the depth along the ray, counted only in front: a negative depth is 0). The
point on the common perpendicular that both rays miss by the smallest squared angles sum
(first order) is at ``u = d lambda1^2 / rho^2`` from ray 1, ``rho^2 = lambda1^2 +
lambda2^2``, and each ray misses it by::

    theta_i = d lambda_i / rho^2        (i = 1, 2, radians)
    theta   = sqrt((theta_1^2 + theta_2^2) / 2) = d / (rho sqrt 2)

``theta`` is the correspondence's angular residual: the RMS over its two rays of their angle
to the optimal point, the per-ray angle a pixel-noise user thinks in (direction noise sigma
per axis on both rays gives an RMS theta of about sigma / sqrt(2) for points seen from
similar distances: 0.04 deg for the 0.057 deg of 0.5 px at f = 500 px; tests/make_expected.py
has the general formula). Nearly parallel rays meet far away: there the point at infinity
on their bisector is the better meeting point, and each ray misses it by half the angle
between the two lines, ``theta_inf = phi / 2``, ``phi = atan2(|a1' x a2|, |a1' . a2|)``; the
smaller of ``theta`` and ``theta_inf`` is kept (``at_infinity`` says which; parallel rays,
``sin(phi) <= 1e-12``, meet only at infinity). It is a ratio of
lengths, so it is unchanged when the scene, the ray origins and t are scaled together (from
metres to millimetres, or an estimate's unit t for a central camera whose ray origins are its
centre); it is the residual to judge by when the pose's scale is undetermined.

Where the rays are observed: the file's origins (``RaySet.origins``). Rays given as Plücker
lines carry no observation point (``RaySet.points_derived``): then ``lambda_i^2 = depth^2 +
q_i`` is the squared distance from the view's viewpoint (the point nearest all its rays,
``RaySet.viewpoint``) to the foot ``p_i``, ``q_i`` the squared distance from the viewpoint to
the ray, whatever the side: only the lines are used.

Lines are undirected in eq. 5, and so are the algebraic and distance residuals. The ray
directions of the file enter the angle (depths count in front only) and ``behind``: the
correspondences whose foot of the common perpendicular lies behind the origin of either ray
(``a_i . (p_i - o_i) <= 0``: not strictly in front; at infinity: ``a1' . a2 <= 0``),
evidence of a pose on the wrong side (cheirality), reported and not judged; for a view whose
points are derived (Plücker input) only a foot behind the derived point by more than
``RaySet.front_slack`` counts (behind wherever the camera observed the ray).

Summaries (``rms``, ``median``, ``p90``, ``p99``, ``max``) are over |r_alg|, d and theta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import plucker
from .errors import InputError
from .raypairs import RayPairs, in_front_depths, ray_residuals, reach
from .rays import CorrespondenceSet, Pose, front_slack

#: Percentiles reported in every summary besides the median and the max.
PERCENTILES = (90, 99)

# Rows per pass of :func:`residuals`: the ~30 temporaries of a chunk this size stay in the CPU
# cache, which makes 1e6 correspondences about 1.6x faster than one pass over whole arrays
# (4096 to 16384 rows time alike; 32768 and more fall out of cache).
_CHUNK_ROWS = 8192

_UNDETERMINED_SCALE_NOTE = (
    "the pose's scale is undetermined (free: t is then the member of its family whose "
    "baseline between the centres has unit length; or fixed only loosely, see the estimate's "
    "precision): the distance residual, which depends on it, is reported as null, the "
    "algebraic residual is in units of |t|; judge with the angular residual")


@dataclass(frozen=True, eq=False)
class Residuals:
    """Per-correspondence residuals of a pose, all arrays of shape (N,).

    Attributes
    ----------
    algebraic : ndarray
        Signed ``L2^T E_n L1`` with unit directions (eq. 5), file units.
    distance : ndarray
        Shortest distance between ray 1 moved into view 2 and ray 2, file units.
    angle1_deg, angle2_deg : ndarray
        Angle, seen from where each ray is observed, between the ray and the optimal meeting
        point, degrees.
    angle_deg : ndarray
        The angular residual: the RMS of ``angle1_deg, angle2_deg`` (module docstring), the
        quantity that robust scoring, refinement and ``--threshold-deg`` use too.
    at_infinity : ndarray of bool
        The best meeting point is the point at infinity of the rays' bisector.
    behind : ndarray of bool
        The meeting point lies behind the origin of ray 1 or ray 2 (directed rays).
    """

    algebraic: np.ndarray
    distance: np.ndarray
    angle1_deg: np.ndarray
    angle2_deg: np.ndarray
    angle_deg: np.ndarray
    at_infinity: np.ndarray
    behind: np.ndarray

    def __len__(self) -> int:
        return len(self.distance)


def residuals(corr: CorrespondenceSet, pose: Pose) -> Residuals:
    """Every residual of the module docstring for each correspondence, vectorised.

    Parameters
    ----------
    corr : CorrespondenceSet
        N correspondences, view 1 and view 2 each in its own frame.
    pose : Pose
        ``X_2 = R_2_1 @ X_1 + t_2_1``.

    Returns
    -------
    Residuals
        Arrays of shape (N,).
    """
    n = len(corr)
    columns = [np.empty(n) for _ in range(5)] + [np.empty(n, dtype=bool) for _ in range(2)]
    q1, q2 = corr.view1.viewpoint_distance2(), corr.view2.viewpoint_distance2()
    slack1, slack2 = front_slack(q1), front_slack(q2)
    for start in range(0, n, _CHUNK_ROWS):
        rows = slice(start, start + _CHUNK_ROWS)
        parts = line_residuals(corr.view1.plucker[rows], corr.view1.origins[rows],
                               corr.view2.plucker[rows], corr.view2.origins[rows],
                               pose.R_2_1, pose.t_2_1, None if q1 is None else q1[rows],
                               None if q2 is None else q2[rows], slack1, slack2)
        for column, part in zip(columns, parts):
            column[rows] = part
    return Residuals(*columns)


def line_residuals(L1_1, o1_1, L2_2, o2_2, R_2_1, t_2_1, q1=None, q2=None, slack1=None,
                   slack2=None):
    """The residuals of :class:`Residuals` from arrays, in its field order.

    Parameters
    ----------
    L1_1, L2_2 : ndarray, shape (N, 6)
        Rays of view 1 (view-1 frame) and view 2 (view-2 frame), paper Plücker (a, b).
    o1_1, o2_2 : ndarray, shape (N, 3)
        Where each ray is observed (a point on it), in its view's frame.
    R_2_1 : ndarray, shape (3, 3)
    t_2_1 : ndarray, shape (3,)
        The pose, ``X_2 = R_2_1 @ X_1 + t_2_1``.
    q1, q2 : ndarray, shape (N,), optional
        For a view whose points are derived (:attr:`RaySet.points_derived`): the squared
        distance from its viewpoint to each ray (``o`` is then the foot of that
        perpendicular). Depths are then measured from the viewpoint, and "behind" needs a
        foot behind the derived point by more than ``slack1`` / ``slack2`` (default
        :func:`rays.front_slack` of q: give the whole view's when passing chunks).

    Returns
    -------
    tuple of ndarray, shape (N,)
        algebraic, distance, angle1_deg, angle2_deg, angle_deg, at_infinity, behind.
    """
    L1_1 = plucker.normalize(L1_1)
    L2_2 = plucker.normalize(L2_2)
    # Ray 1 in view 2. Rotation keeps |a| = 1, so L2^T E_n L1 is the reciprocal product.
    L1_2 = plucker.transform(L1_1, R_2_1, t_2_1)
    algebraic = plucker.reciprocal(L1_2, L2_2)
    distance = plucker.distance(L1_2, L2_2)
    # The angles and depths of the ray layer, the same as robust scoring and refinement use.
    pairs = RayPairs(L1_1[:, :3], L1_1[:, 3:], o1_1, L2_2[:, :3], L2_2[:, 3:], o2_2, q1, q2)
    r, parts = ray_residuals(pairs, R_2_1, t_2_1, "angular", with_parts=True)
    at_infinity = parts["at_infinity"]
    # r = +-delta / rho; each ray misses the meeting point by delta reach_i / rho^2, and
    # theta = |r| / sqrt(2) is their RMS (at infinity each misses it by half the rays' angle).
    theta = np.abs(r) / math.sqrt(2.0)
    theta1 = np.where(at_infinity, theta, np.abs(r) * reach(parts["lambda1"], q1) / parts["rho"])
    theta2 = np.where(at_infinity, theta, np.abs(r) * reach(parts["lambda2"], q2) / parts["rho"])
    if q1 is not None and slack1 is None:
        slack1 = front_slack(q1)
    if q2 is not None and slack2 is None:
        slack2 = front_slack(q2)
    # Behind: not in front of both rays' observation points by any margin (the one cheirality
    # test with eps = 0), or at infinity, rays pointing apart.
    behind = np.where(at_infinity, parts["cosine"] <= 0,
                      ~in_front_depths(parts["lambda1"], parts["lambda2"], 0.0, slack1, slack2))
    return (algebraic, distance, np.degrees(theta1), np.degrees(theta2), np.degrees(theta),
            at_infinity, behind)


def summarize(values: np.ndarray, percentiles=PERCENTILES) -> dict:
    """``{"rms", "median", "p90", "p99", "max"}`` of ``values`` (N,), N >= 1."""
    values = np.asarray(values, dtype=float)
    q = np.percentile(values, [50, *percentiles, 100])
    summary = {"rms": float(np.sqrt(np.mean(values ** 2))), "median": float(q[0])}
    summary.update({f"p{p:g}": float(v) for p, v in zip(percentiles, q[1:-1])})
    summary["max"] = float(q[-1])
    return summary


def inliers(res: Residuals, max_distance=None, max_angle_deg=None) -> np.ndarray:
    """Boolean (N,): the correspondences within every given per-correspondence limit
    (all True when none is given). A NaN residual is never within."""
    inlier = np.ones(len(res), dtype=bool)
    if max_distance is not None:
        inlier &= res.distance <= max_distance
    if max_angle_deg is not None:
        inlier &= res.angle_deg <= max_angle_deg
    return inlier


def per_ray_table(res: Residuals, inlier: np.ndarray, scale_determined: bool = True) -> dict:
    """The per-correspondence table written by ``gencam check --per-ray``: column name ->
    array (N,), in column order. ``distance`` is left out when the scale is undetermined."""
    table = {"index": np.arange(len(res)), "algebraic": res.algebraic}
    if scale_determined:
        table["distance"] = res.distance
    table.update({"angle1_deg": res.angle1_deg, "angle2_deg": res.angle2_deg,
                  "angle_deg": res.angle_deg, "at_infinity": res.at_infinity.astype(np.int64),
                  "behind": res.behind.astype(np.int64), "inlier": inlier.astype(np.int64)})
    return table


def _notes(determined: dict) -> list[str]:
    notes = [] if determined["scale"] else [_UNDETERMINED_SCALE_NOTE]
    for part in ("rotation", "translation"):
        if not determined[part]:
            notes.append(f"the pose's {part} is undetermined: one member of a family of "
                         f"poses that fit the data equally, or fixed only loosely (see the "
                         f"estimate's precision)")
    return notes


def check(corr: CorrespondenceSet, pose: Pose | str, max_rms=None, max_distance=None,
          max_angle_deg=None, max_rms_angle_deg=None, min_inliers=None,
          determined: dict | None = None, percentiles=PERCENTILES,
          return_per_ray: bool = False):
    """Residual statistics of ``pose`` on ``corr``, judged against the given limits.

    Parameters
    ----------
    corr : CorrespondenceSet
        N >= 1 correspondences.
    pose : Pose or "truth"
        ``X_2 = R_2_1 @ X_1 + t_2_1``, t in file units (or, see ``determined``, the member
        of its family with a unit baseline); ``"truth"`` checks the set's own ``corr.truth``.
    max_rms : float, optional
        Limit on the RMS of the distance residual, file units.
    max_distance : float, optional
        Limit on every correspondence's distance residual, file units.
    max_angle_deg : float, optional
        Limit on every correspondence's angular residual, degrees.
    max_rms_angle_deg : float, optional
        Limit on the RMS of the angular residual, degrees.
    min_inliers : float in (0, 1], optional
        With ``max_distance`` and/or ``max_angle_deg``: pass when at least this share of the
        correspondences is within every per-correspondence limit (data with wrong matches),
        instead of all of them (the default). The RMS limits (``max_rms``,
        ``max_rms_angle_deg``) are then judged over those inliers (``"over": "inliers"`` in
        their entries), so that a few wrong matches, already bounded by this share, do not
        decide them; without it they are over all correspondences (``"over": "all"``).
    determined : dict, optional
        What the data fixed about ``pose``, as an ``estimate`` result says it:
        ``{"rotation": bool, "translation": bool, "scale": bool}``; missing keys (or None)
        mean determined. With ``"scale": False`` (t is only a direction, e.g. two central
        views) the distance is meaningless: it is reported as ``null``, and a distance limit
        (``max_rms``, ``max_distance``) is an ``InputError`` rather than a verdict on a
        number that means nothing. An undetermined rotation or translation adds a note (the
        pose is one member of a family that fits the data equally).
    percentiles : sequence of float
        Reported in each summary besides the median and the max.
    return_per_ray : bool
        Also return the :func:`per_ray_table` (with the inlier flag of the given limits).

    Returns
    -------
    dict or (dict, dict)
        JSON-ready: ``n_correspondences``, ``pose``, ``determined``, the summaries
        ``algebraic``, ``distance`` (null when the scale is undetermined), ``angle_deg``,
        the counts ``at_infinity`` and ``behind``, ``limits`` (for each given limit its
        ``limit``, the ``value`` judged, ``within`` for per-correspondence limits, ``over``
        and ``n`` (the rows judged) for RMS limits, ``pass``), ``inliers`` (within every
        per-correspondence limit), ``inlier_distance`` and ``inlier_angle_deg`` (the
        summaries over those inliers, given a per-correspondence limit; null when none is
        within), ``pass`` (every limit holds; true when none is given) and ``notes``.

    Raises
    ------
    InputError
        No correspondences, no truth for ``"truth"``, ``determined`` not a dict, a negative
        or non-finite limit, ``min_inliers`` outside (0, 1] or without a per-correspondence
        limit, or a distance limit on a pose of undetermined scale.
    """
    limits_given = {"max_rms": max_rms, "max_distance": max_distance,
                    "max_angle_deg": max_angle_deg, "max_rms_angle_deg": max_rms_angle_deg}
    pose, determined = _checked_request(corr, pose, determined, limits_given, min_inliers)
    res = residuals(corr, pose)
    inlier = inliers(res, max_distance, max_angle_deg)
    result = _check_result(res, pose, determined, inlier, limits_given, min_inliers,
                           percentiles)
    if return_per_ray:
        return result, per_ray_table(res, inlier, determined["scale"])
    return result


def _check_result(res: Residuals, pose: Pose, determined: dict, inlier, limits_given: dict,
                  min_inliers, percentiles) -> dict:
    """Step 2 of :func:`check`: its JSON-ready result (the summaries, the judged limits
    (:func:`_judged_limits`), the counts and the notes)."""
    scale_determined = determined["scale"]
    distance = summarize(res.distance, percentiles) if scale_determined else None
    angle = summarize(res.angle_deg, percentiles)
    n_inliers = int(np.count_nonzero(inlier))
    limits = _judged_limits(res, inlier, limits_given, min_inliers, distance, angle)
    result = {
        "n_correspondences": len(res),
        "pose": pose.to_json(),
        "determined": determined,
        "algebraic": summarize(np.abs(res.algebraic), percentiles),
        "distance": distance,
        "angle_deg": angle,
        "at_infinity": int(np.count_nonzero(res.at_infinity)),
        "behind": int(np.count_nonzero(res.behind)),
        "limits": limits,
        "inliers": n_inliers,
        "pass": all(v["pass"] for v in limits.values()),
        "notes": _notes(determined),
    }
    if limits_given["max_distance"] is not None or limits_given["max_angle_deg"] is not None:
        some = n_inliers > 0
        result["inlier_distance"] = (summarize(res.distance[inlier], percentiles)
                                     if some and scale_determined else None)
        result["inlier_angle_deg"] = summarize(res.angle_deg[inlier], percentiles) if some \
            else None
    return result


def _checked_request(corr: CorrespondenceSet, pose, determined, limits_given: dict,
                     min_inliers):
    """Step 1 of :func:`check`: the pose to check (``"truth"`` resolved) and ``determined``
    with every key, after checking the request (the InputErrors of :func:`check`)."""
    where = f"{corr.name}: " if corr.name else ""
    if isinstance(pose, str):
        if pose != "truth":
            raise InputError(f"pose must be a Pose or \"truth\", got {pose!r}")
        if corr.truth is None:
            raise InputError(f"{where}no truth to check against (an HDF5 'truth' group, or "
                             f"NAME.truth.json beside a CSV file)")
        pose = corr.truth
    if determined is not None and not isinstance(determined, dict):
        raise InputError(f"{where}the pose's \"determined\" must be a dict like "
                         f"{{\"scale\": False}}, got {determined!r}")
    determined = {key: bool((determined or {}).get(key, True))
                  for key in ("rotation", "translation", "scale")}
    if len(corr) == 0:
        raise InputError(f"{where}no correspondences to check")
    for key, value in limits_given.items():
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InputError(f"{where}{key} must be a finite number >= 0, got {value}")
    per_row = limits_given["max_distance"] is not None or limits_given["max_angle_deg"] \
        is not None
    if min_inliers is not None:
        if not (0 < min_inliers <= 1):
            raise InputError(f"{where}min_inliers must be a share in (0, 1], got {min_inliers}")
        if not per_row:
            raise InputError(f"{where}min_inliers needs a per-correspondence limit "
                             f"(max-distance or max-angle) to count inliers by")
    if not determined["scale"] and (limits_given["max_rms"] is not None
                                    or limits_given["max_distance"] is not None):
        raise InputError(
            f"{where}a distance limit (max-rms, max-distance) cannot be judged: the pose's scale "
            "is undetermined (\"determined\": {\"scale\": false}: t only has a unit "
            "baseline); "
            "use an angular limit (max-angle) instead")
    return pose, determined


def _judged_limits(res: Residuals, inlier, limits_given: dict, min_inliers, distance, angle):
    """Step 3 of :func:`check`: each given limit's entry (``limit``, ``value``, ``within`` or
    ``over`` and ``n``, ``pass``). A per-correspondence limit must hold for all rows, or for
    ``min_inliers`` of them; the RMS limits are over all rows, or over the inliers when their
    share is gated (``min_inliers``)."""
    n_inliers = int(np.count_nonzero(inlier))
    required = len(res) if min_inliers is None else min_inliers * len(res)
    judged = inlier if min_inliers is not None else np.ones(len(res), dtype=bool)

    def rms_limit(values, limit):
        n = int(np.count_nonzero(judged))
        value = float(np.sqrt(np.mean(values[judged] ** 2))) if n else None
        return {"limit": limit, "value": value, "over": "inliers" if min_inliers else "all",
                "n": n, "pass": value is not None and value <= limit}

    def within_limit(values, limit, summary):
        within = int(np.count_nonzero(values <= limit))
        return {"limit": limit, "value": summary["max"], "within": within,
                "pass": within >= required}

    given = {k: v for k, v in limits_given.items() if v is not None}
    limits = {}
    if "max_rms" in given:
        limits["max_rms"] = rms_limit(res.distance, given["max_rms"])
    if "max_distance" in given:
        limits["max_distance"] = within_limit(res.distance, given["max_distance"], distance)
    if "max_angle_deg" in given:
        limits["max_angle_deg"] = within_limit(res.angle_deg, given["max_angle_deg"], angle)
    if "max_rms_angle_deg" in given:
        limits["max_rms_angle_deg"] = rms_limit(res.angle_deg, given["max_rms_angle_deg"])
    if min_inliers is not None:
        limits["min_inliers"] = {"limit": min_inliers, "value": n_inliers / len(res),
                                 "within": n_inliers, "pass": n_inliers >= required}
    return limits


def failed_limits(limits: dict, n: int) -> list[str]:
    """What each failed limit of a :func:`check` result says, one phrase per limit, for the
    one line on stderr: ``max_angle_deg 3.6 > 0.5 (3 of 100 over)``, ``min_inliers 0.81 <
    0.95 (81 of 100 within the limits)``, ``max_rms_angle_deg 0.12 > 0.1 (over the 97
    inliers)``."""
    phrases = []
    for key, limit in limits.items():
        if not isinstance(limit, dict) or limit.get("pass") is not False:
            continue
        value = limit.get("value")
        shown = "none" if not isinstance(value, (int, float)) else f"{value:.4g}"
        if key == "min_inliers":
            phrases.append(f"{key} {shown} < {limit['limit']:.4g} ({limit.get('within')} of "
                           f"{n} within the limits)")
        elif "within" in limit:
            phrases.append(f"{key} {shown} > {limit['limit']:.4g} ({n - limit['within']} of {n} "
                           f"over)")
        elif limit.get("over") == "inliers":
            phrases.append(f"{key} {shown} > {limit['limit']:.4g} (over the {limit['n']} "
                           f"inliers)")
        else:
            phrases.append(f"{key} {shown} > {limit['limit']:.4g}")
    return phrases
