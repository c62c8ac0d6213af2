"""A second explanation of the same rows: the pose when a final inlier that holds a direction
of the pose alone is a wrong match instead.

With wrong matches present, a final inlier over :data:`.mixture.LEVERAGE_LIMIT` of a direction
of the pose (its hat-matrix diagonal) is not checked by the other rows: the pose moves until
its residual is small, whether it is a true row or a wrong match that happens to be
consistent. Taken as an outlier, the direction it held is left to the others, and a true row
that its pull had pushed beyond the inlier bound may fit again. When that second explanation
is about as likely as the estimate, and its pose more than two standard deviations away, the
data do not choose the pose: the parts it moves are not determined.

Seen on the outlier bench (a telecentric scanner at 50 % outliers, seed 2): a wrong match of
leverage 0.75 kept the rotation 0.204 deg off (the optimum 0.065, reported std 0.035); taken
as an outlier, with the true row it had pushed out (5 sigma from the estimate) as an inlier,
the rows are explained slightly better by a pose 0.10 deg away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import minimal
from ..raypairs import RayPairs, residuals_and_depths
from ..rays import Pose
from ..refine import Refinement, refine
from .mixture import _rows_jacobian, leverages

#: An alternative is about as likely as the estimate when its log-likelihood is at most this
#: far below the estimate's (odds of 1 to 20).
AS_LIKELY_LOG = math.log(20.0)
#: An alternative this many standard deviations away (along the line to it) leaves a part of
#: the pose undetermined.
APART_SIGMAS = 2.0


@dataclass(frozen=True, eq=False)
class Alternative:
    """The pose with one final inlier taken as a wrong match (canonical frames).

    Attributes
    ----------
    row : int
        The final inlier taken as an outlier.
    leverage : float
        Its share of the information of the direction of the pose it holds (hat diagonal).
    admitted : ndarray of int
        Rows outside the final inliers that are inliers of the alternative.
    refinement : refine.Refinement
        Least squares on the alternative's inliers.
    log_odds : float
        Its log-likelihood minus the estimate's (:func:`explained_cost`): above 0 the
        alternative explains the rows better.
    """

    row: int
    leverage: float
    admitted: np.ndarray
    refinement: Refinement
    log_odds: float

    @property
    def as_likely(self) -> bool:
        """About as likely as the estimate: odds of at least 1 to 20 against it."""
        return self.log_odds >= -AS_LIKELY_LOG


def explained_cost(rays: RayPairs, pose: Pose, kind: str, sigma: float,
                   bound: np.ndarray) -> float:
    """Minus the log-likelihood of every row under the mixture of the final refinement, up to
    a constant, each row taken as its likelier component: ``min(r^2, bound^2) / (2 sigma^2)``
    with ``bound`` (N,) the residual where an outlier becomes the likelier explanation
    (:func:`.mixture._likelier_inlier`), so that both explanations pay the same for a row
    beyond it."""
    r, _ = residuals_and_depths(rays, pose.R_2_1, pose.t_2_1, kind)
    return 0.5 * float(np.sum(np.minimum(r * r, bound * bound))) / sigma ** 2


def alternatives(rays: RayPairs, refinement: Refinement, final: np.ndarray, holding,
                 kind: str, sigma: float, bound: np.ndarray,
                 half_width: float) -> list[Alternative]:
    """The alternatives to ``refinement``, one for each row of ``holding`` (indices of final
    inliers over the leverage limit), each taken as a wrong match (:func:`_as_outlier`):
    those about as likely (within :data:`AS_LIKELY_LOG`, :attr:`Alternative.as_likely`)
    can leave parts of the pose undetermined, the others are evidence that they do not.

    ``rays``: every row, canonical frames; ``final`` (N,): the final inliers of
    ``refinement``; ``sigma``, ``bound`` (N,), ``half_width``: the mixture's inlier scale,
    inlier bound and window (``kind``'s unit)."""
    if not len(holding):
        return []
    base = explained_cost(rays, refinement.pose, kind, sigma, bound)
    out = []
    for row in np.asarray(holding, dtype=np.int64):
        found = _as_outlier(rays, refinement, final, int(row), kind, bound, half_width)
        if found is None:
            continue
        other, admitted, leverage = found
        log_odds = base - explained_cost(rays, other.pose, kind, sigma, bound)
        out.append(Alternative(int(row), leverage, admitted, other, log_odds))
    return out


def _as_outlier(rays: RayPairs, refinement: Refinement, final: np.ndarray, row: int,
                kind: str, bound: np.ndarray, half_width: float):
    """The least squares of the final inliers without ``row``, with the rows outside them
    whose residual there is within the window ``half_width`` as *predicted*: scaled by
    ``sqrt(1 + h)``, ``h = J_j (J^T J)^+ J_j^T`` their leverage on the rows kept (a row that
    carries the direction ``row`` held is predicted only loosely). Its inliers are then
    taken again at its pose, within ``bound`` (``row`` kept out), and refined once more if
    they changed: the window then the bound, as the mixture's own rounds take them.
    Returns ``(refinement, admitted rows, row's leverage)``, or None on too few rows."""
    kept = final.copy()
    kept[row] = False
    if kept.sum() < minimal.SAMPLE_SIZE:
        return None
    _, _, J = _rows_jacobian(rays, refinement.pose, kind)
    leverage = float(leverages(J[final], J[row:row + 1])[0])
    first = refine(rays.subset(kept), refinement.pose, residual=kind)
    r, _, J = _rows_jacobian(rays, first.pose, kind)
    h = leverages(J[kept], J)
    trial = kept | (~final & (np.abs(r) <= half_width * np.sqrt(1.0 + np.maximum(h, 0.0))))
    trial[row] = False
    other = refine(rays.subset(trial), first.pose, residual=kind)
    r, _ = residuals_and_depths(rays, other.pose.R_2_1, other.pose.t_2_1, kind)
    again = np.abs(r) <= bound
    again[row] = False
    if again.sum() >= minimal.SAMPLE_SIZE and np.any(again != trial):
        other, trial = refine(rays.subset(again), other.pose, residual=kind), again
    return other, np.flatnonzero(trial & ~final), leverage
