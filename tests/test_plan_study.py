"""Survey design (Cramer-Rao bounds) and the Monte Carlo study."""

import dataclasses
import json
import math

import numpy as np
import pytest

from usblcal.design.plan import cramer_rao, parse_pattern, plan_scenario, truth_vector
from usblcal.design.study import (ANGLES, VARIATIONS, StudyConfig, StudyResult, markdown_table, run_study,
                                  study_scenario, summarize, trial)
from usblcal.estimate.lsq import LsqCalibrator
from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey, usbl_noise


def test_parse_patterns():
    assert len(parse_pattern("chen2013", 297.09)) == 8
    assert parse_pattern("chen2013", 297.09)[0].offset_m == pytest.approx(8.67)
    assert parse_pattern("chen2013", 594.18)[0].offset_m == pytest.approx(17.34)
    (ln,) = parse_pattern("line:30,8,250", 300)
    assert (ln.course_deg, ln.offset_m, ln.half_length_m) == (30.0, 8.0, 250.0)
    lines = parse_pattern("lines:4,10", 300)
    assert [p.course_deg for p in lines] == [0.0, 90.0, 180.0, 270.0] and lines[1].offset_m == -10.0
    assert len(parse_pattern("cardinal:150", 300)) == 4
    assert parse_pattern("circle:150,2", 300)[0].turns == 2.0
    assert len(parse_pattern("box:100", 300)) == 4
    assert parse_pattern("spin:20", 300)[0].fixes_per_heading == 20
    for bad in ("lines:2.5", "line:30", "circle:x", "hexagon:3", "spin:1,2"):
        with pytest.raises(ValueError):
            parse_pattern(bad, 300)
    sc = plan_scenario(["spin", "circle:150"], 500.0)
    assert sc.transponder_n == (0.0, 0.0, -500.0) and len(sc.lines) == 2
    assert len({p.label for p in sc.lines}) == 2


def test_crb_matches_monte_carlo_on_fixed_geometry():
    """60 trials of USBL noise on one geometry: the LSQ's SD over its CRB is 1 within the
    sampling error of an SD (1/sqrt(2*59) = 9.2 %): 0.70-1.30 is a 3.3-sigma band."""
    sc = dataclasses.replace(chen2013_trial(noise=NOISE_FREE), lines=chen2013_trial().lines[:4])
    base = simulate_survey(sc, np.random.default_rng(7)).survey
    crb = cramer_rao(sc, LsqCalibrator(), seed=7)
    rng = np.random.default_rng(11)
    E = []
    for _ in range(60):
        r = base.r_t + usbl_noise(base.r_t, 0.2, math.radians(0.25), rng)
        E.append(LsqCalibrator().fit(dataclasses.replace(base, r_t=r), sc.transponder_n, sc.lever_arm_b).misalignment_)
    sd = np.array(E).std(axis=0, ddof=1)
    ratio = sd / np.array([crb.sigma[a] for a in ANGLES])
    assert np.all((ratio > 0.70) & (ratio < 1.30)), ratio


def test_crb_reflects_geometry():
    one = cramer_rao(plan_scenario("line:30,8"))
    eight = cramer_rao(plan_scenario("chen2013"))
    assert eight.sigma["gamma_deg"] < 0.05 * one.sigma["gamma_deg"]
    assert any("not separable" in w for w in one.warnings) and not eight.warnings
    fixed = cramer_rao(plan_scenario("line:30,8"), LsqCalibrator(estimate_transponder="fixed"))
    assert fixed.sigma["gamma_deg"] < 0.1 * one.sigma["gamma_deg"]
    # twice the angular noise: twice the bound (angular noise dominates at 300 m)
    noisy = cramer_rao(plan_scenario("chen2013"), LsqCalibrator(sigma_angle_deg=0.5))
    assert noisy.sigma["alpha_deg"] == pytest.approx(2 * eight.sigma["alpha_deg"], rel=0.05)
    # priors only tighten
    prior = cramer_rao(plan_scenario("line:30,8"), LsqCalibrator(estimate_transponder="prior", sigma_transponder_m=0.5))
    assert fixed.sigma["gamma_deg"] <= prior.sigma["gamma_deg"] <= one.sigma["gamma_deg"]
    d = one.to_dict()
    assert set(d["crb_sigma"]) == set(one.names)


def test_truth_vector():
    sc = dataclasses.replace(plan_scenario("chen2013"), latency_s=0.02)
    x = truth_vector(sc, 1.01)
    assert x[0] == pytest.approx(math.radians(sc.misalignment_deg[0])) and x[6] == 1.01 and x[10] == 0.02


def test_trial_reproducible_and_parallel_equals_serial():
    cfg = StudyConfig(n_lines=2, lsq=(("lsq", ()), ("lsq (transponder fixed)", (("estimate_transponder", "fixed"),))))
    a, b, c = trial(3, cfg), trial(3, cfg), trial(4, cfg)
    for m in a:
        np.testing.assert_array_equal(a[m][0], b[m][0])
    assert not np.array_equal(a["lsq"][0], c["lsq"][0])
    serial = run_study(cfg, 6, workers=1, crb=False)
    parallel = run_study(cfg, 6, workers=2, crb=False)
    for m in serial.estimates:
        np.testing.assert_array_equal(serial.estimates[m], parallel.estimates[m])
        np.testing.assert_array_equal(serial.sigma[m], parallel.sigma[m])
    np.testing.assert_array_equal(serial.estimates["lsq"][3], trial(3, cfg)["lsq"][0])


def test_summarize_statistics():
    truth = (1.0, 2.0, 3.0)
    est = np.array([[1.1, 2.0, 3.0], [0.9, 2.2, 3.0], [1.0, 2.1, 2.7]])
    sig = np.full((3, 3), 0.15)
    res = StudyResult(StudyConfig(), 3, truth, {"m": est}, {"m": sig}, {"m": np.zeros(3)}, {"m": np.zeros(3)},
                      {"m": np.array([0.1, 0.1, 0.2])})
    rows = {r["angle"]: r for r in summarize(res)}
    err = est - np.array(truth)
    assert rows["alpha"]["bias"] == pytest.approx(0.0, abs=1e-12)
    assert rows["beta"]["sd"] == pytest.approx(err[:, 1].std(ddof=1))
    assert rows["gamma"]["rmse"] == pytest.approx(math.sqrt(0.09 / 3))
    assert rows["gamma"]["sd_over_crb"] == pytest.approx(err[:, 2].std(ddof=1) / 0.2)
    assert rows["beta"]["coverage"] == pytest.approx(2 / 3)
    assert "| m | alpha |" in markdown_table(summarize(res))


def test_study_scenarios():
    assert study_scenario(StudyConfig()) == chen2013_trial()
    deep = study_scenario(StudyConfig(depth_m=2000.0))
    assert deep.transponder_n[2] == -2000.0 and deep.lines[0].half_length_m == pytest.approx(300 * 2000 / 297.09)
    assert study_scenario(StudyConfig(d_ratio=0.1)).lines[3].offset_m == pytest.approx(-29.709)
    assert len(study_scenario(StudyConfig(n_lines=1)).lines) == 1
    assert {"chen2013", "depth", "d_ratio", "angular_noise", "outliers", "sound_speed", "latency",
            "transponder_error", "lines"} <= set(VARIATIONS)


@pytest.mark.slow
def test_chen2013_trial_lsq_sd_near_crb_small_sample():
    """100 trials of the Chen (2013) trial: SD/CRB of each angle within 0.80-1.25 (the sampling
    error of an SD from 100 trials is 7.1 %, so this is a ~3-sigma band around the
    required <= 1.10; the 1000-trial check is in benchmarks/bench_study.py)."""
    res = run_study(StudyConfig(lsq=(("lsq", ()),)), 100, workers=2)
    for r in summarize(res):
        if r["method"] == "lsq":
            assert 0.80 < r["sd_over_crb"] < 1.25, r
            assert 0.55 <= r["coverage"] <= 0.82, r


def test_outlier_variation_line_vs_lsq():
    cfg = VARIATIONS["outliers"][0]
    res = run_study(dataclasses.replace(cfg, lsq=cfg.lsq[:1]), 4, workers=1, crb=False)
    lsq_err = np.abs(res.estimates["lsq (huber)"] - res.truth_deg).max()
    line_err = np.abs(res.estimates["line (roll from X)"] - res.truth_deg).max()
    assert lsq_err < 0.06 < line_err
    assert res.missed["lsq (huber)"].sum() == 0


def test_simulator_latency_and_lsq_latency():
    """latency_s leaves the recorded navigation unchanged (same random draws) and moves
    only the fixes; with 0.5 s between fixes the linearised latency model recovers 20 ms
    from noise-free data to within 1.5 ms (at 2 s between fixes the finite-difference
    rates of 8 s waves are too low and it over-estimates; see docs/least-squares.md)."""
    sc = chen2013_trial(noise=NOISE_FREE)
    a = simulate_survey(sc, np.random.default_rng(2)).survey
    lat = dataclasses.replace(sc, latency_s=0.02, fix_interval_s=0.5)
    b0 = simulate_survey(dataclasses.replace(sc, fix_interval_s=0.5), np.random.default_rng(2)).survey
    b = simulate_survey(lat, np.random.default_rng(2)).survey
    np.testing.assert_array_equal(b0.p_n, b.p_n)
    np.testing.assert_array_equal(b0.heading, b.heading)
    assert np.abs(b0.r_t - b.r_t).max() > 0.01
    assert simulate_survey(sc, np.random.default_rng(2)).survey.r_t.tobytes() == a.r_t.tobytes()
    est = LsqCalibrator(solve_latency=True).fit(b, sc.transponder_n, sc.lever_arm_b)
    assert abs(est.result_.latency_s - 0.02) < 1.5e-3
    np.testing.assert_allclose(est.misalignment_, sc.misalignment_deg, atol=2e-4)


def test_cli_plan_and_study(tmp_path, capsys):
    from usblcal.cli import main
    assert main(["plan", "--pattern", "chen2013", "--depth", "300", "--solve-range-scale",
                 "--json", str(tmp_path / "p.json")]) == 0
    d = json.loads((tmp_path / "p.json").read_text())
    assert "range_scale" in d["crb_sigma"] and d["patterns"] == ["chen2013"]
    assert main(["plan", "--pattern", "line:0,5"]) == 0
    assert "not separable" in capsys.readouterr().out
    assert main(["plan", "--pattern", "nonsense:1"]) == 2
    assert main(["study", "--variation", "lines", "--trials", "3", "--workers", "1",
                 "--markdown", str(tmp_path / "s.md"), "--json", str(tmp_path / "s.json")]) == 0
    text = (tmp_path / "s.md").read_text()
    assert "### 1 line" in text and "### 8 lines" in text and "| lsq | gamma |" in text
    rows = json.loads((tmp_path / "s.json").read_text())["8 lines"]["rows"]
    assert {r["method"] for r in rows} >= {"lsq", "line (roll from X)"}
