"""End to end: a simulated survey written as telegram logs and ingested back calibrates the same."""

import numpy as np
import polars as pl
import pytest

from ingest_sim import LEVER, MIS, SEED_COURSES, T_N, simulate_logs, simulate_track_logs
from usblcal.align import IngestConfig, ProjectionSpec, ingest
from usblcal.estimate.line import LineMethodEstimator
from usblcal.read.survey import survey_from_frame
from usblcal.read.telegrams import ReadSettings


def _calibrate(df):
    r = LineMethodEstimator().fit(survey_from_frame(df), T_N, LEVER).result_
    return np.array([r.alpha_deg, r.beta_deg, r.gamma_deg])


@pytest.mark.parametrize("attitude,layout", [("tss1", "navipac"), ("pashr", "iso")])
def test_logs_calibrate_like_the_table(tmp_path, attitude, layout):
    paths, truth = simulate_logs(tmp_path, attitude=attitude, layout=layout)
    res = ingest(paths, IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0), read=ReadSettings(layout=layout, policy="raise"),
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


def _calibrate_with_sd(df):
    r = LineMethodEstimator().fit(survey_from_frame(df), T_N, LEVER).result_
    return (np.array([r.alpha_deg, r.beta_deg, r.gamma_deg]),
            np.array([r.alpha_std_deg, r.beta_std_deg, r.gamma_std_deg]) / np.sqrt(len(r.lines_used)))


SURVEY_COLUMNS = ["time", "line", "easting", "northing", "height", "heading", "pitch", "roll", "x", "y", "z"]


@pytest.mark.parametrize("wander,crab,extra", [(4.5, 2.0, []), (3.0, 10.0, ["--course-tol", "30"])],
                         ids=["wandering", "crabbing"])
@pytest.mark.slow
def test_wandering_track_through_usblcal_ingest(tmp_path, capsys, wander, crab, extra):
    """Issue 12: eight passes over the transponder with a wandering (or crabbing) track,
    joined by turns, with a loiter and two runs that never pass the transponder, written as
    raw logs and read back by ``usblcal ingest``: every pass keeps at least 99 % of its fixes
    (on the line of its own), nothing of the loiter or the other runs is on a line, what is
    left out is counted by reason and adds up, and the survey calibrates like the source table."""
    from usblcal.cli import main
    paths, truth = simulate_track_logs(tmp_path, wander=wander, crab=crab, sigma_range=0.0, sigma_angle_deg=0.0)
    out = tmp_path / "survey.csv"
    rc = main(["ingest", "--usbl-lever-arm", "0,0,0",
               *map(str, paths), "--out", str(out), "--layout", "navipac", "--epsg", "3826",
               "--policy", "raise", *extra])
    text = capsys.readouterr().out
    assert rc == 0
    s = pl.read_csv(out)
    assert s.columns == SURVEY_COLUMNS + ["hdop", "satellites"]          # GGA quality kept
    j = truth.join(s, on="time", how="left", suffix="_i")
    passes = j.filter(pl.col("kind") == "pass")
    kept = passes.group_by("line").agg((pl.col("line_i") == pl.col("line")).mean().alias("kept")).sort("line")
    assert kept.get_column("line").to_list() == [f"L{k}" for k in range(1, 9)]
    assert kept.get_column("kept").min() >= 0.99, kept
    on = j.filter(pl.col("line_i").is_not_null())
    assert on.filter(pl.col("kind").is_in(["loiter", "transit", "no_pass"])).height == 0
    turn_on = on.filter(pl.col("kind") == "turn").group_by("line_i").len()
    assert turn_on.height == 0 or turn_on.get_column("len").max() <= 16     # the first degrees of a turn, at most
    # counted by reason, adding up to every fix read
    refused = {}
    for ln in text.split("fixes refused by reason:")[1].splitlines()[1:]:
        if not ln.startswith("  "):
            break
        k, v = ln.split()
        refused[k] = int(v)
    n_in = int(text.split("fixes: ")[1].split(" read")[0])
    assert n_in == truth.height and n_in == s.height + sum(refused.values())
    assert set(refused) == {"not_on_line:turn", "not_on_line:loiter", "not_on_line:no_pass"}
    loiter = truth.filter(pl.col("kind") == "loiter").height
    assert 0.95 * loiter <= refused["not_on_line:loiter"] <= loiter
    runs = truth.filter(pl.col("kind").is_in(["transit", "no_pass"])).height
    assert refused["not_on_line:no_pass"] >= 0.95 * runs
    assert "automatic line split: 8 lines" in text
    lines = pl.read_csv(tmp_path / "survey.lines.csv")
    dc = (lines.get_column("course").to_numpy() - np.array(SEED_COURSES) + 180.0) % 360.0 - 180.0
    assert np.abs(dc).max() < 1.0 and lines.get_column("fixes").sum() == s.height
    # the same calibration as the source table, within the telegrams' resolution (measured:
    # 4e-5 deg wandering, 2e-4 deg crabbing, where the few turn fixes the passes take in weigh)
    src = truth.filter(pl.col("line") != "").select(SURVEY_COLUMNS)
    np.testing.assert_allclose(_calibrate(src), MIS, atol=1e-5)
    np.testing.assert_allclose(_calibrate(s), _calibrate(src), atol=5e-4)


def test_wandering_track_with_noisy_fixes_calibrates_like_the_source_table(tmp_path):
    """With USBL noise on the fixes, the few turn fixes a pass takes in at its ends move the
    estimate by less than its noise bound (the standard error of the mean over the lines;
    measured: at most 0.63 of it), where the 5 deg band moved alpha by 11 times that here."""
    paths, truth = simulate_track_logs(tmp_path, wander=4.5, crab=2.0, sigma_range=0.05, sigma_angle_deg=0.05)
    res = ingest(paths, IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="navipac", policy="raise"),
                                     projection=ProjectionSpec("epsg", epsg=3826)))
    a_src, se = _calibrate_with_sd(truth.filter(pl.col("line") != "").select(SURVEY_COLUMNS))
    a_logs, _ = _calibrate_with_sd(res.survey)
    assert (np.abs(a_logs - a_src) < se).all(), (a_logs - a_src, se)
