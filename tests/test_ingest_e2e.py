"""End to end: a simulated survey written as telegram logs and ingested back calibrates the same."""

import numpy as np
import pytest

from ingest_sim import LEVER, MIS, T_N, simulate_logs
from usblcal.align import IngestConfig, ProjectionSpec, ingest
from usblcal.estimate.seed import SeedEstimator
from usblcal.read.survey import survey_from_frame
from usblcal.read.telegrams import ReadSettings


def _calibrate(df):
    r = SeedEstimator().fit(survey_from_frame(df), T_N, LEVER).result_
    return np.array([r.alpha_deg, r.beta_deg, r.gamma_deg])


@pytest.mark.parametrize("attitude,layout", [("tss1", "navipac"), ("pashr", "iso")])
def test_logs_calibrate_like_the_table(tmp_path, attitude, layout):
    paths, truth = simulate_logs(tmp_path, attitude=attitude, layout=layout)
    res = ingest(paths, IngestConfig(read=ReadSettings(layout=layout, policy="raise"),
                                     projection=ProjectionSpec("epsg", epsg=3826)))
    s = res.survey
    assert res.summary.n_bad == 0
    assert s.get_column("line").unique().sort().to_list() == ["L1", "L2", "L3", "L4"]
    # the survey crosses midnight: times before and after 2026-12-14T00:00Z
    assert s.get_column("time").min() < 1797206400.0 < s.get_column("time").max()
    j = truth.join(s, on="time", suffix="_i")
    assert j.height == s.height > 1000
    assert (j.get_column("line") == j.get_column("line_i")).all()
    # telegram resolution: GGA 1e-8 min, heights 1 mm, angles 0.01 deg, fixes 1 mm
    for c, tol in (("easting", 1e-4), ("northing", 1e-4), ("height", 1e-3), ("heading", 0.0051),
                   ("pitch", 0.0051), ("roll", 0.0051)):
        assert np.abs(j.get_column(c) - j.get_column(c + "_i")).max() < tol, c
    for c in ("x", "y", "z"):   # 0.005 deg of attitude at ~300 m slant range
        assert np.abs(j.get_column(c) - j.get_column(c + "_i")).max() < 0.04, c
    a_truth = _calibrate(truth)
    a_logs = _calibrate(s)
    np.testing.assert_allclose(a_truth, MIS, atol=1e-5)
    np.testing.assert_allclose(a_logs, a_truth, atol=2e-3)
