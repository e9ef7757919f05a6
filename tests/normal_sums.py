"""A check shared by the tests of the least squares' short cut: a FixBlock's normal equations
against the general path's (the Jacobian of FixBlock.residuals)."""

import numpy as np

from usblcal.estimate.backbone import ResidualBlock


def assert_short_cut_matches(fb, x, idx, free, w):
    """fb.normal_terms gives the squared norms, J^T W J and J^T W r of the general path, with
    and without the per-fix weights ``w``; returns the short cut's squared norms."""
    s_fast, prod_fast = fb.normal_terms(x, idx, free)
    s_gen, prod_gen = ResidualBlock.normal_terms(fb, x, idx, free)
    np.testing.assert_allclose(s_fast, s_gen, rtol=1e-11)
    for weights in (None, w):
        A1, g1 = prod_fast(weights)
        A2, g2 = prod_gen(weights)
        np.testing.assert_allclose(A1, A2, rtol=1e-10, atol=1e-10 * np.abs(A2).max())
        np.testing.assert_allclose(g1, g2, rtol=1e-10, atol=1e-10 * np.abs(g2).max())
    return s_fast
