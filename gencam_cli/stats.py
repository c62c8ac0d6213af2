"""The distribution functions of model selection and of the robust mixture, from the standard
library.

``gencam estimate`` needs three numbers from probability theory: a quantile of the F
distribution (the nested-model test of :mod:`gencam_cli.estimate.selection`), a quantile of
the normal distribution and ``erf`` (the mixture of :mod:`gencam_cli.robust.mixture`).
``scipy.special`` has them, but importing it costs 0.2-0.3 s of every process (its array-API
machinery), more than the whole estimate at N = 1,000. ``math.erf`` and
``statistics.NormalDist`` are exact to rounding; the F quantile is the inverse of the
regularised incomplete beta function, computed here by its continued fraction and Newton's
method, and tested against ``scipy.special.fdtri`` in ``tests/test_stats.py``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from statistics import NormalDist

#: Relative accuracy of :func:`beta_cdf`'s continued fraction and of :func:`f_quantile`.
_EPS = 1e-15
#: Continued-fraction terms before giving up; it needs O(sqrt(max(a, b))) of them, so this
#: covers a and b up to about 1e9 (F degrees of freedom up to 2e9).
_MAX_TERMS = 100_000


def normal_quantile(p: float) -> float:
    """The p-quantile of the standard normal distribution, p in (0, 1)."""
    return NormalDist().inv_cdf(p)


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz's method),
    converging fast for ``x < (a + 1) / (a + b + 2)``."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    f = d
    for m in range(1, _MAX_TERMS):
        for num in (m * (b - m) * x / ((a + 2 * m - 1.0) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1.0))):
            d = 1.0 + num * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + num / c
            c = c if abs(c) > tiny else tiny
            f *= c * d
        if abs(c * d - 1.0) < _EPS:
            return f
    raise ArithmeticError(f"incomplete beta fraction did not converge (a={a}, b={b}, x={x})")


def _log_beta(a: float, b: float) -> float:
    return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)


def beta_cdf(x: float, a: float, b: float) -> float:
    """The regularised incomplete beta function I_x(a, b): the CDF at x of Beta(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(a * math.log(x) + b * math.log1p(-x) - _log_beta(a, b))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_fraction(a, b, x) / a
    return 1.0 - front * _beta_fraction(b, a, 1.0 - x) / b


def _beta_quantile(a: float, b: float, q: float, x: float) -> float:
    """The q-quantile of Beta(a, b) by Newton's method on :func:`beta_cdf` from x, inside a
    shrinking bracket (a bisection step wherever Newton would leave it)."""
    lo, hi = 0.0, 1.0
    log_norm = _log_beta(a, b)
    for _ in range(200):
        err = beta_cdf(x, a, b) - q
        if err > 0.0:
            hi = x
        else:
            lo = x
        density = math.exp((a - 1.0) * math.log(x) + (b - 1.0) * math.log1p(-x) - log_norm)
        new = x - err / density if density > 0.0 else math.inf
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - x) <= _EPS * new or hi - lo <= _EPS * hi:
            return new
        x = new
    return x


@lru_cache(maxsize=1024)
def f_quantile(dfn: float, dfd: float, q: float) -> float:
    """The q-quantile of the F distribution with (dfn, dfd) degrees of freedom, q in (0, 1).

    F = dfd x / (dfn (1 - x)) for the q-quantile x of Beta(dfn / 2, dfd / 2), started from
    the Wilson-Hilferty approximation of dfn F as chi-square. Above the mean the complement
    y = 1 - x is solved for instead (the quantile of Beta(dfd / 2, dfn / 2) at 1 - q), so
    that 1 - x keeps its digits in the far tail.

    Accuracy: to about 1e-12 relative, less for large degrees of freedom, where the
    normalising ``log B(a, b)`` is a difference of ``lgamma`` values near ``b log b`` and
    loses their rounding (about 1e-8 relative at dfd = 1e7), far below what a test at
    significance 1e-3 can feel.
    """
    if not (0.0 < q < 1.0 and dfn > 0 and dfd > 0):
        raise ValueError(f"F quantile needs 0 < q < 1 and positive degrees of freedom, got "
                         f"q={q}, dfn={dfn}, dfd={dfd}")
    a, b = 0.5 * dfn, 0.5 * dfd
    k = 2.0 / (9.0 * dfn)
    chi2 = dfn * max(1.0 - k + normal_quantile(q) * math.sqrt(k), 1e-3) ** 3
    x = chi2 / (chi2 + dfd)
    if x <= a / (a + b):
        x = _beta_quantile(a, b, q, x)
        return dfd * x / (dfn * (1.0 - x))
    y = _beta_quantile(b, a, 1.0 - q, 1.0 - x)
    return dfd * (1.0 - y) / (dfn * y)
