"""Levenberg-Marquardt from a triangular factor of the normal equations, for problems whose
rows are too many to hold their Jacobian at once.

A caller's ``evaluate(state)`` makes one pass over its rows (in blocks) and returns a
:class:`Factor`: the (p + 1) x (p + 1) upper-triangular factor of ``[J | r]``, whose Gram
matrix holds the normal equations' sums ``J^T J``, ``J^T r`` and ``r^T r``. Blocks fold in
with :func:`fold` (TSQR: the QR of the previous factor stacked on the next block). The sums
are kept as a QR factor, not squared, because squaring J halves the digits of its singular
values: an exact invariance (1e-16 of the largest) would read 1e-8.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

#: Converged when the Gauss-Newton step would move the solution by less than this many of its
#: own standard deviations (the step's length in the metric of J^T J against the residuals'
#: estimated sigma): the rest is far below what the data can tell apart. A rule on the
#: relative decrease of the cost (MINPACK's ftol) stops too early where Gauss-Newton
#: converges linearly, as it does on problems with large residuals (outliers).
STEP_SIGMAS = 1e-6
#: The largest cosine between the residual vector and a column of the Jacobian at a
#: stationary point (MINPACK's gtol).
GTOL = 1e-12
#: Relative resolution of a cost summed over many rows: a predicted decrease below it cannot
#: be told from rounding, so that last step is taken without comparing costs.
ROUNDING = 1e-13
#: Consecutive rejected trials after which the cost is taken as at its rounding floor.
MAX_REJECTED = 5


@dataclass
class Factor:
    """One pass over every row at ``state``.

    Attributes
    ----------
    state : any
        The caller's point (for a pose: ``(R, t)``).
    factor : ndarray, shape (p + 1, p + 1)
        Upper triangular, ``factor^T factor = [J | r]^T [J | r]``.
    cost : float
        ``0.5 * r^T r``.
    finite : bool
        Every residual and Jacobian entry was finite.
    extra : dict
        Whatever else the caller summed in the same pass.
    """

    state: Any
    factor: np.ndarray
    cost: float
    finite: bool = True
    extra: dict | None = None


def empty_factor(p: int) -> np.ndarray:
    return np.zeros((p + 1, p + 1))


def fold(factor: np.ndarray, J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The factor of the rows so far with the block ``[J | r]`` (m x p, m) appended."""
    return np.linalg.qr(np.vstack([factor, np.column_stack([J, r])]), mode="r")


def minimize(start: Factor, evaluate: Callable[[Any], Factor],
             retract: Callable[[Any, np.ndarray], Any], max_passes: int, dof: int,
             ftol: float | None = None):
    """Minimise ``0.5 |r|^2`` from ``start`` by Levenberg-Marquardt with Marquardt's scaling
    (the Jacobian's column norms, as least_squares' ``x_scale="jac"``) and Nielsen's update
    of the damping.

    ``retract(state, dx)`` is the state after the local step ``dx`` (p,), at which the
    Jacobian's columns are derivatives at dx = 0 (a manifold's tangent coordinates).
    Each trial costs one ``evaluate`` (one pass); ``max_passes`` bounds them, the starting
    pass included. ``dof``: rows minus unknowns, for the residuals' sigma. ``ftol``: also
    stop when an accepted step lowers the cost by less than this share (MINPACK's rule: for
    fits that need no more than a few digits, such as a candidate that does not fit at all).

    Returns
    -------
    (Factor at the solution, passes, status): status 1 the Gauss-Newton step is below
    :data:`STEP_SIGMAS` standard deviations or its decrease below :data:`ROUNDING`, 2 the
    cost is at its rounding floor (:data:`MAX_REJECTED` trials failed), 3 the
    gradient is zero (:data:`GTOL`), 4 the decrease is below ``ftol``, 0 out of passes.
    """
    cur, passes, lam, rejected = start, 1, 1e-3, 0
    p = start.factor.shape[0] - 1
    while passes < max_passes:
        Rp, g = cur.factor[:p, :p], cur.factor[:p, p]
        scale = np.linalg.norm(Rp, axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        r_norm = math.sqrt(2.0 * cur.cost)
        if r_norm == 0.0 or np.max(np.abs(Rp.T @ g) / scale) <= GTOL * r_norm:
            return cur, passes, 3
        # |g| is the length of the Gauss-Newton step in the metric of J^T J (Rp dx = -g).
        if np.linalg.norm(g) <= STEP_SIGMAS * r_norm / math.sqrt(max(dof, 1)):
            return cur, passes, 1
        # min |Rp dx + g|^2 + lam |diag(scale) dx|^2, as one stacked least-squares problem
        # in the scaled unknowns z = scale dx: its columns are then of unit length whatever
        # the units (lstsq's cut-off is relative to the largest singular value, so columns
        # 1e30 apart, t in file units of 1e-15 against radians, would lose the small ones).
        M = np.vstack([Rp / scale, math.sqrt(lam) * np.eye(p)])
        dx = np.linalg.lstsq(M, np.concatenate([-g, np.zeros(p)]), rcond=None)[0] / scale
        predicted = 0.5 * (g @ g - np.sum((Rp @ dx + g) ** 2))
        trial = evaluate(retract(cur.state, dx))
        passes += 1
        if trial.finite and predicted <= ROUNDING * cur.cost:
            return trial, passes, 1
        gain = ((cur.cost - trial.cost) / predicted if trial.finite and predicted > 0
                else -1.0)
        if gain > 0:
            decrease = cur.cost - trial.cost
            cur, rejected = trial, 0
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            if ftol is not None and decrease <= ftol * cur.cost:
                return cur, passes, 4
        else:
            lam, rejected = lam * 10.0, rejected + 1
            if rejected >= MAX_REJECTED:
                return cur, passes, 2
    return cur, passes, 0
