"""One finite-or-None number for every result that reports one (usblcal._check.finite_or_none):
None, nan and inf give None (JSON has no nan), a number its float, a slip raises."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from usblcal._check import finite_or_none
from usblcal.estimate.backbone import VarianceTest


@pytest.mark.parametrize("value, want", [
    (None, None), (float("nan"), None), (float("inf"), None), (-math.inf, None), (np.float64("nan"), None),
    (np.float32(np.inf), None), (2.5, 2.5), (-0.0, -0.0), (3, 3.0), (np.int64(-7), -7.0), (np.float64(1e-300), 1e-300),
    (np.float32(0.5), 0.5), (np.array(4.25), 4.25), (1.7976931348623157e308, 1.7976931348623157e308),
])
def test_numbers_and_none(value, want):
    got = finite_or_none(value)
    assert got == want and (got is None or type(got) is float)
    if want == 0.0 and want is not None:
        assert math.copysign(1.0, got) == math.copysign(1.0, want)


@pytest.mark.parametrize("value", [True, False, np.bool_(True), "1.5", b"2", "nan"])
def test_a_bool_or_a_text_is_a_slip_not_a_number(value):
    with pytest.raises(TypeError, match="finite_or_none takes a number or None"):
        finite_or_none(value)


def test_a_result_with_non_finite_numbers_is_valid_json():
    """The variance test's dict (one of the callers) holds None where its numbers are not
    finite, and plain floats elsewhere, so json.dumps(allow_nan=False) takes it."""
    vt = VarianceTest(chi2=float("nan"), dof=12.0, variance_factor=float("inf"), p_upper=np.float64(0.25),
                      p_lower=None, alpha=0.01, verdict="no_redundancy")
    d = vt.to_dict()
    assert d["chi2"] is None and d["variance_factor"] is None and d["p_lower"] is None
    assert d["dof"] == 12.0 and d["p_upper"] == 0.25 and type(d["p_upper"]) is float
    json.dumps(d, allow_nan=False)
