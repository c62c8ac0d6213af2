"""gencam_cli.stats against scipy.special, which it replaces on the estimate path (to keep
its 0.2-0.3 s import out of every process)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import betainc, fdtri, ndtri

from gencam_cli.stats import beta_cdf, f_quantile, normal_quantile

EPS = 2.2e-16


def _lgamma_scale(a: float, b: float) -> float:
    """The size of the lgamma terms whose difference normalises Beta(a, b): their rounding,
    times this, bounds the relative error of the density (see f_quantile's docstring)."""
    return abs(math.lgamma(a)) + abs(math.lgamma(b)) + abs(math.lgamma(a + b))


@pytest.mark.parametrize("dfn", [1, 2, 3, 5, 9, 17, 30])
@pytest.mark.parametrize("dfd", [1, 2, 5, 37, 1000, 1e5, 1e7])
@pytest.mark.parametrize("q", [1e-6, 0.5, 0.9, 0.999, 0.999999])
def test_f_quantile_is_scipys_fdtri(dfn, dfd, q):
    """Every quantile of the nested-model test, from the far left tail to the far right one
    (F near 1e12 at dfd = 1), to rounding of the normalising lgamma terms."""
    expected = fdtri(dfn, dfd, q)
    tol = 1e-12 + 8 * EPS * _lgamma_scale(dfn / 2, dfd / 2)
    assert f_quantile(dfn, dfd, q) == pytest.approx(expected, rel=tol)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(a=st.floats(0.05, 1e4), b=st.floats(0.05, 1e4),
       x=st.floats(0.0, 1.0, allow_subnormal=False))
def test_beta_cdf_is_scipys_betainc(a, b, x):
    """(Subnormal x carry too few bits for a relative comparison: at x = 5e-324, a = 0.5,
    b = 0.25 the exact value x^a / (a B(a, b)) is 8.477e-163 and scipy says 8.307e-163.)"""
    tol = 1e-12 + 8 * EPS * _lgamma_scale(a, b)
    assert beta_cdf(x, a, b) == pytest.approx(betainc(a, b, x), rel=tol, abs=1e-300)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(dfn=st.integers(1, 40), dfd=st.integers(1, 10**6), q=st.floats(1e-9, 1 - 1e-9))
def test_f_quantile_inverts_the_cdf(dfn, dfd, q):
    """The quantile's tail probability is q's, to 1e-9 of the smaller tail: F's CDF at f is
    I_x(dfn / 2, dfd / 2) with x = dfn f / (dfn f + dfd), its upper tail I_y(dfd / 2,
    dfn / 2) with y = 1 - x = dfd / (dfn f + dfd) (computed so: 1 - x itself would round
    to 0 in the far right tail, F near 4e17 for dfn = dfd = 1)."""
    f = f_quantile(dfn, dfd, q)
    if q < 0.5:
        assert beta_cdf(dfn * f / (dfn * f + dfd), dfn / 2, dfd / 2) == pytest.approx(
            q, rel=1e-9)
    else:
        assert beta_cdf(dfd / (dfn * f + dfd), dfd / 2, dfn / 2) == pytest.approx(
            1.0 - q, rel=1e-9)


@pytest.mark.parametrize("p", [1e-300, 1e-10, 0.25 / 7, 0.5, 0.99])
def test_normal_quantile_is_scipys_ndtri(p):
    assert normal_quantile(p) == pytest.approx(ndtri(p), rel=1e-14, abs=1e-300)


@pytest.mark.parametrize("args", [(1, 10, 0.0), (1, 10, 1.0), (0, 10, 0.5), (1, -1, 0.5)])
def test_f_quantile_refuses_what_has_none(args):
    with pytest.raises(ValueError, match="F quantile"):
        f_quantile(*args)
