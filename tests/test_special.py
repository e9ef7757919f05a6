"""usblcal._special: the regularized incomplete gamma function (the chi-square test of the
variance factor without scipy), against scipy.special where scipy is itself accurate, and
against a 50-digit evaluation (decimal) for many degrees of freedom and the far tails,
where scipy's own error reaches 1e-11 (dof 1e4, tails of 1e-300) and 3e-7 (dof 2e6)."""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

import numpy as np
import pytest
from scipy.special import gammainc, gammaincc, gammaincinv
from scipy.stats import chi2

from usblcal._special import gamma_median, regularized_gamma
from usblcal.estimate.backbone import robust_spread, variance_test

REL = 1e-12
TAILS = (1e-50, 1e-20, 1e-10, 1e-5, 1e-3, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 0.999)


def _grid(dof, tails):
    """x (= chi-square / 2) at each lower and upper tail probability, and near a and a + 1
    (where the series gives way to the continued fraction)."""
    a = dof / 2
    xs = {float(chi2.isf(q, dof)) / 2 for q in tails} | {float(chi2.ppf(q, dof)) / 2 for q in tails}
    xs |= {a, a + 1, a + 1 - 1e-9 * a, a + 1 + 1e-9 * a, 0.5 * a, 2 * a}
    return sorted(x for x in xs if x > 0 and math.isfinite(x))


def _rel(mine, ref):
    return abs(mine - ref) / ref


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 7, 10, 19, 20, 21, 30, 50, 99, 100, 333, 1000, 3584, 10_000, 12_345,
                                 100_000, 300_000])
def test_both_tails_match_scipy(dof):
    for x in _grid(dof, TAILS):
        p, q = regularized_gamma(dof / 2, x)
        for mine, ref in ((p, gammainc(dof / 2, x)), (q, gammaincc(dof / 2, x))):
            if ref >= 1e-50:            # (scipy's own error is larger beyond: the next test)
                assert _rel(mine, ref) < REL, (dof, x, mine, ref)


# ---------------------------------------------------------------- a 50-digit reference
def _pi() -> Decimal:
    """pi to the context's precision (the decimal module's recipe)."""
    three = Decimal(3)
    lasts, t, s, n, na, d, da = 0, three, 3, 1, 0, 0, 24
    while s != lasts:
        lasts = s
        n, na = n + na, na + 8
        d, da = d + da, da + 32
        t = (t * n) / d
        s += t
    return +s


def _bernoulli(n: int) -> list[Fraction]:
    a, out = [Fraction(0)] * (n + 1), []
    for m in range(n + 1):
        a[m] = Fraction(1, m + 1)
        for j in range(m, 0, -1):
            a[j - 1] = j * (a[j - 1] - a[j])
        out.append(a[0])
    return out


_B = _bernoulli(40)


def _lgamma(a: Decimal) -> Decimal:
    shift = Decimal(0)
    while a < 60:
        shift += a.ln()
        a += 1
    s = (a - Decimal("0.5")) * a.ln() - a + (2 * _pi()).ln() / 2
    for k in range(1, 20):
        b = _B[2 * k]
        s += Decimal(b.numerator) / Decimal(b.denominator) / (2 * k * (2 * k - 1)) / a ** (2 * k - 1)
    return s - shift


def _reference(a: float, x: float) -> float:
    """The smaller tail, P or Q, of gamma(a) at x to about 45 digits: the series of P for
    x < a, the continued fraction of Q (modified Lentz) beyond, in decimal arithmetic."""
    with localcontext() as ctx:
        ctx.prec = 60
        A, X = Decimal(a), Decimal(x)
        factor = (A * X.ln() - X - _lgamma(A)).exp()
        eps = Decimal("1e-50")
        if x < a:
            term = s = Decimal(1)
            ap = A
            while term > s * eps:
                ap += 1
                term *= X / ap
                s += term
            return float(s * factor / A)
        tiny = Decimal("1e-300")
        b = X + 1 - A
        c, d = 1 / tiny, 1 / b
        h, i = d, 0
        while True:
            i += 1
            an = -i * (i - A)
            b += 2
            d = an * d + b
            c = b + an / c
            d = 1 / d
            delta = d * c
            h *= delta
            if abs(delta - 1) < eps:
                return float(factor * h)


@pytest.mark.parametrize("dof", [1, 30, 1000, 3584, 10_000, 1_000_000, 2_000_000])
def test_far_tails_and_many_degrees_of_freedom_match_a_50_digit_evaluation(dof):
    a = dof / 2
    tails = (1e-300, 1e-200, 1e-100, 1e-20, 1e-10, 1e-3, 0.3)
    for x in _grid(dof, tails):
        p, q = regularized_gamma(a, x)
        mine, ref = (p if x < a else q), _reference(a, x)
        if ref >= 1e-300:
            assert _rel(mine, ref) < REL, (dof, x, mine)
        else:
            assert mine < 1e-290


def test_special_points_and_bad_arguments():
    assert regularized_gamma(3.0, 0.0) == (0.0, 1.0)
    assert regularized_gamma(3.0, math.inf) == (1.0, 0.0)
    assert regularized_gamma(1.0, 2.0)[1] == pytest.approx(math.exp(-2.0), rel=1e-15)     # Q(1, x) = e^-x
    assert regularized_gamma(0.5, 2.0)[1] == pytest.approx(math.erfc(math.sqrt(2.0)), rel=1e-14)
    for a, x in ((0.0, 1.0), (-1.0, 1.0), (math.nan, 1.0), (math.inf, 1.0), (1.0, -1.0), (1.0, math.nan)):
        with pytest.raises(ValueError, match="incomplete gamma"):
            regularized_gamma(a, x)
    with pytest.raises(ValueError, match="gamma median"):
        gamma_median(0.0)


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 5, 6, 7, 10, 33, 100, 1000, 10_000, 100_000, 1_000_000])
def test_median_matches_scipy(dof):
    assert _rel(gamma_median(dof / 2), gammaincinv(dof / 2, 0.5)) < REL


def test_the_variance_test_and_the_robust_spread_are_unchanged():
    for chi, dof in ((576.0, 3584), (3584.0, 3584), (3700.0, 3584), (12.0, 3.0), (1e-3, 2.5), (5e5, 1e5)):
        t = variance_test(chi, dof)
        assert math.isclose(t.p_upper, gammaincc(dof / 2, chi / 2), rel_tol=REL, abs_tol=1e-300)
        assert math.isclose(t.p_lower, gammainc(dof / 2, chi / 2), rel_tol=REL, abs_tol=1e-300)
    s = np.random.default_rng(3).chisquare(5, 1001)
    want = math.sqrt(float(np.median(s)) / (2.0 * float(gammaincinv(2.5, 0.5))))
    assert _rel(robust_spread(s, 5), want) < REL
