"""The regularized incomplete gamma function, for chi-square tests without scipy.

``P(a, x) = gamma(a, x) / Gamma(a)`` and ``Q(a, x) = 1 - P(a, x)``, the lower and upper
tails of a gamma(a) variable at x; for a chi-square on k degrees of freedom at c, a = k/2
and x = c/2. Computed as Numerical Recipes does (the series of P for x < a + 1, the
continued fraction of Q, modified Lentz, beyond), each tail directly where it is the
smaller one, with the common factor x^a e^-x / Gamma(a) taken from Stirling's series and
``t - log(1 + t)`` for a >= 10, so that it keeps its relative precision for large a (many
degrees of freedom) and in the far tails. tests/test_special.py checks both tails and
:func:`gamma_median` against scipy.special to 1e-12 relative over degrees of freedom 1 to
2e6 and tails down to 1e-300. Pure Python: importing it costs nothing, and a chi-square
test of a box-in need not import scipy (docs/benchmarks.md).
"""

from __future__ import annotations

import math

__all__ = ["regularized_gamma", "gamma_median"]

_EPS = 1e-16                 # relative size of the last term kept
_TINY = 1e-300               # Lentz's floor for a zero denominator
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
# Stirling's series of log Gamma(a) - ((a - 1/2) log a - a + log(2 pi) / 2): B_2k / (2k (2k - 1)),
# to the a^-15 term (below 1e-16 from a = 10 on)
_STIRLING = (1.0 / 12.0, -1.0 / 360.0, 1.0 / 1260.0, -1.0 / 1680.0, 1.0 / 1188.0, -691.0 / 360360.0, 1.0 / 156.0,
             -3617.0 / 122400.0)


def _log1pmx(t: float) -> float:
    """t - log(1 + t) for -1/2 < t < 1, to full relative precision also for small t."""
    # log(1 + t) = 2 atanh(u), u = t / (2 + t): t - log(1 + t) = t u - 2 (u^3/3 + u^5/5 + ...)
    u = t / (2.0 + t)
    u2 = u * u
    term, s, k = u * u2, 0.0, 3
    while True:
        d = term / k
        s += d
        if abs(d) <= _EPS * abs(s):
            return t * u - 2.0 * s
        term *= u2
        k += 2


def _log_factor(a: float, x: float) -> float:
    """log(x^a e^-x / Gamma(a)), x > 0."""
    if a < 10.0:
        return a * math.log(x) - x - math.lgamma(a)
    inv, inv2 = 1.0 / a, 1.0 / (a * a)
    corr, p = 0.0, inv
    for c in _STIRLING:
        corr += c * p
        p *= inv2
    # a log x - x - log Gamma(a) = a log(x / a) - (x - a) + log(a) / 2 - log(2 pi) / 2 - corr, where
    # a log(x / a) - (x - a) = -a (t - log(1 + t)), t = (x - a) / a, is summed as a series near x = a
    t = (x - a) / a
    if -0.5 < t < 1.0:
        main = -a * _log1pmx(t)
    else:
        r = x / a           # log(x / a) to a relative 1e-16 (log x - log a would lose a digit or two)
        main = a * (math.log(r) if 0.0 < r < math.inf else math.log(x) - math.log(a)) - (x - a)
    return main + 0.5 * math.log(a) - _HALF_LOG_2PI - corr


def _max_terms(a: float, x: float) -> int:
    # the series and the fraction need of the order of sqrt(a) terms near x = a, few elsewhere
    return 1000 + int(30.0 * math.sqrt(max(a, x)))


def _lower_series(a: float, x: float, log_factor: float) -> float:
    """P(a, x) = x^a e^-x / Gamma(a + 1) * sum_n x^n / ((a + 1) ... (a + n)), for x < a + 1."""
    term = s = 1.0
    ap = a
    for _ in range(_max_terms(a, x)):
        ap += 1.0
        term *= x / ap
        s += term
        if term <= _EPS * s:
            return s * math.exp(log_factor) / a
    raise ArithmeticError(f"the series of the incomplete gamma function did not converge (a={a!r}, x={x!r})")


def _upper_fraction(a: float, x: float, log_factor: float) -> float:
    """Q(a, x) by its continued fraction (modified Lentz), for x >= a + 1."""
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _max_terms(a, x) + 1):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        if abs(d) < _TINY:
            d = _TINY
        c = b + an / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) <= _EPS:
            return math.exp(log_factor) * h
    raise ArithmeticError(f"the continued fraction of the incomplete gamma function did not converge "
                          f"(a={a!r}, x={x!r})")


def regularized_gamma(a: float, x: float) -> tuple[float, float]:
    """(P(a, x), Q(a, x)): the regularized lower and upper incomplete gamma functions,
    a > 0, x >= 0 (x may be inf); the smaller of the two to full relative precision (about
    1e-13 and better; a tail below 1e-308 is 0)."""
    a, x = float(a), float(x)
    if not (a > 0.0 and math.isfinite(a)) or not x >= 0.0:
        raise ValueError(f"the incomplete gamma function needs a > 0 finite and x >= 0, got a={a!r}, x={x!r}")
    if x == 0.0:
        return 0.0, 1.0
    if math.isinf(x):
        return 1.0, 0.0
    lf = _log_factor(a, x)
    if x < a + 1.0:
        p = _lower_series(a, x, lf)
        return p, 1.0 - p
    q = _upper_fraction(a, x, lf)
    return 1.0 - q, q


def gamma_median(a: float) -> float:
    """The median of a gamma(a) variable: x with P(a, x) = 1/2 (twice it is the median of
    a chi-square on 2a degrees of freedom); Newton's method from Wilson and Hilferty's
    approximation, to a relative 4e-16."""
    a = float(a)
    if not (a > 0.0 and math.isfinite(a)):
        raise ValueError(f"the gamma median needs a > 0 finite, got {a!r}")
    x = a * (1.0 - 1.0 / (9.0 * a)) ** 3 if a >= 0.2 else 0.5 ** (1.0 / a)
    for _ in range(100):
        p, q = regularized_gamma(a, x)
        excess = p - 0.5 if p < 0.5 else 0.5 - q
        step = excess / math.exp(_log_factor(a, x)) * x      # dP/dx = x^(a-1) e^-x / Gamma(a)
        x_new = x - step
        if x_new <= 0.0:
            x_new = 0.5 * x
        if abs(x_new - x) <= 4e-16 * x_new:
            return x_new
        x = x_new
    raise ArithmeticError(f"the gamma median did not converge (a={a!r})")
