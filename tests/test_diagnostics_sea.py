"""The diagnostics read after a calibration (usblcal.verify.diagnostics), against surveys
with a known fault: one heading sector with 3x the noise (aeration astern), a transceiver
that slips 0.3 deg halfway, a GNSS height that follows (or not) a tide, a solved lever arm
away from the measured one. Clean surveys are not flagged, within 3x the nominal level."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from usblcal.calibration import Calibration
from usblcal.frames import misalignment2C_bt
from usblcal.read import SurveyError, read_tide
from usblcal.read.tide import TideTable
from usblcal.simulate.survey import chen2013_trial, simulate_survey, usbl_noise
from usblcal.verify.diagnostics import block_misalignment, diagnostics, equal_spread, heading_sectors
from usblcal.verify.thresholds import CalibrationThresholds

NOISE = chen2013_trial().noise
SEEDS = range(50)


def _survey(seed: int, fault: str = "", angle: int = 2):
    """The Chen 2013 sea trial simulated with ``seed``, with a fault, and its true calibration."""
    rng = np.random.default_rng(seed)
    sim = simulate_survey(chen2013_trial(), rng)
    s, t = sim.survey, sim.truth
    mis = (t["alpha_deg"], t["beta_deg"], t["gamma_deg"])
    r = s.r_t.copy()
    if fault == "aerated":           # astern (sector 180 deg): 3x the USBL noise, sqrt(1 + 8) = 3
        sel = heading_sectors(s.heading) == 4
        r[sel] += usbl_noise(r[sel], NOISE.sigma_range_m * np.sqrt(8.0),
                             np.deg2rad(NOISE.sigma_angle_deg) * np.sqrt(8.0), rng)
    if fault == "slip":              # the second half of the survey with 0.3 deg more of one angle
        late = s.time >= np.median(s.time)
        slipped = list(mis)
        slipped[angle] += 0.3
        r[late] = r[late] @ (misalignment2C_bt(*slipped).T @ misalignment2C_bt(*mis)).T
    cal = Calibration(misalignment_deg=mis, transponder_n=tuple(t["transponder_n"]),
                      lever_arm_b=tuple(t["lever_arm_b"]))
    return replace(s, r_t=r), cal


def _row(d, name):
    return next(c for c in d.checks if c.check == name)


def test_heading_sectors_are_45_deg_centred_on_the_cardinal_points():
    got = heading_sectors(np.array([0.0, 22.4, 22.6, 359.0, 337.4, 180.0, 202.4, 315.0, -45.0]))
    assert got.tolist() == [0, 0, 1, 0, 7, 4, 4, 7, 7]


def test_equal_spread_against_truths():
    rng = np.random.default_rng(3)
    g = np.repeat([0, 1, 2], 400)
    same = rng.standard_normal((1200, 2))
    r = equal_spread(same, g, 20)
    assert r["p_value"] > 0.001 and r["sd_ratio"] < 1.3
    assert all(abs(v - 1.0) < 0.15 for v in r["sd"].values())          # robust SD: the SD of one axis
    wide = same * np.where(g == 1, 2.0, 1.0)[:, None]
    r = equal_spread(wide, g, 20)
    assert r["p_value"] < 1e-10 and r["sd_ratio"] == pytest.approx(2.0, rel=0.15)
    r = equal_spread(same[:30], g[:30], 20)                            # one group only: no test
    assert np.isnan(r["p_value"]) and r["left_out"] == {}


def test_outliers_do_not_make_a_sector_noisy():
    s, cal = _survey(4)
    idx = np.flatnonzero(heading_sectors(s.heading) == 2)[::20]       # 5 % gross outliers in one sector
    r = s.r_t.copy()
    r[idx, 0] += 60.0
    d = diagnostics(replace(s, r_t=r), cal)
    assert _row(d, "residual noise: heading sectors").passed
    assert d.figures["outliers_left_out"] >= len(idx)


def test_aeration_in_one_sector_is_flagged_and_named():
    s, cal = _survey(1, "aerated")
    d = diagnostics(s, cal)
    row = _row(d, "residual noise: heading sectors")
    assert not row.passed and row.advisory and row.measured < 1e-6
    assert row.detail["largest"] == "180 deg" and row.detail["sd_ratio"] == pytest.approx(3.0, rel=0.25)
    assert "aeration" in row.criterion
    sd = {g["group"]: g["sd_pct"] for g in d.figures["heading_sectors"]["groups"]}
    assert max(sd, key=lambda k: sd[k]) == "180 deg"
    assert not _row(d, "residual noise: lines").passed


def test_clean_surveys_are_not_flagged_false_alarm_rate():
    th = CalibrationThresholds()
    p_sector, p_blocks = [], []
    for seed in SEEDS:
        s, cal = _survey(seed)
        d = diagnostics(s, cal, th)
        p_sector.append(_row(d, "residual noise: heading sectors").measured)
        p_blocks.append(_row(d, "misalignment: constant").measured)
    for p in (np.array(p_sector), np.array(p_blocks)):
        assert np.mean(p < 0.05) <= 3 * 0.05            # the rate at a 5 % level, within 3x
        assert np.mean(p < 0.2) <= 3 * 0.2
        assert np.mean(p < th.residual_variance_p_min) <= 0.05


def test_misalignment_check_false_alarms_near_nominal_over_200_clean_surveys():
    """The F reference (each block's covariance estimated from its own fixes) keeps the rate
    near nominal. On these seeds the chi-square reference gave 2.5 % below p = 0.01; the F
    reference gives 1.5 % (0.5 % below 0.001: one survey, seed 32, all 200 surveys resolve)."""
    from usblcal._special import regularized_gamma
    th = CalibrationThresholds()
    p, p_chi2 = [], []
    for seed in range(200):
        s, cal = _survey(seed)
        row, fig = block_misalignment(s, cal, th)
        assert row is not None and fig["dof_covariance"] >= 100
        p.append(row.measured)
        p_chi2.append(regularized_gamma(fig["dof"] / 2.0, fig["chi2"] / 2.0)[1])
    p, p_chi2 = np.array(p), np.array(p_chi2)
    assert np.mean(p < 0.01) <= 3 * 0.01 and np.sum(p < 0.001) <= 1
    assert np.mean(p < 0.05) == pytest.approx(0.05, abs=0.035)      # not made blind: near 5 % at 5 %
    tail = p_chi2 < 0.05
    assert tail.any() and np.all(p[tail] >= p_chi2[tail])             # F's tail is the heavier one


@pytest.mark.parametrize("angle", [0, 1, 2])
def test_a_transceiver_that_slips_03_deg_halfway_is_flagged(angle):
    s, cal = _survey(2, "slip", angle)
    row, fig = block_misalignment(s, cal, CalibrationThresholds())
    assert row is not None and not row.passed and not row.advisory and row.measured < 1e-6
    late = [b for b in fig["blocks"] if b["block"] in ("L5", "L6", "L7", "L8")]
    early = [b for b in fig["blocks"] if b["block"] in ("L1", "L2", "L3", "L4")]
    name = ("alpha_deg", "beta_deg", "gamma_deg")[angle]
    step = np.mean([b[name] for b in late]) - np.mean([b[name] for b in early])
    assert step == pytest.approx(0.3, abs=0.06)                  # the figure shows the slip
    assert "slipped" in row.criterion


def test_blocks_by_hour():
    s, cal = _survey(5)
    row, fig = block_misalignment(s, cal, CalibrationThresholds(), "hour")
    assert row is not None and row.passed and [b["block"] for b in fig["blocks"]] == ["hour 1", "hour 2"]
    with pytest.raises(ValueError, match="'line' or 'hour'"):
        block_misalignment(s, cal, CalibrationThresholds(), "day")


def _solved(lever, sigma):
    names = ("alpha_deg", "beta_deg", "gamma_deg", "lever_x_m", "lever_y_m", "lever_z_m", "range_scale")
    cov = np.diag([1e-4, 1e-4, 1e-4, sigma ** 2, sigma ** 2, sigma ** 2, 1e-8])
    return Calibration(misalignment_deg=(1.0, 2.0, 3.0), transponder_n=(0.0, 0.0, -300.0), lever_arm_b=lever,
                       range_scale=1.0003, parameter_names=names, covariance=cov)


def test_solved_lever_arm_and_range_scale_against_given_in_sigmas():
    s, _ = _survey(6)
    cal = _solved((3.5, -2.0, -7.0), 0.05)
    given = {"lever_x_m": 3.5, "lever_y_m": -2.3, "lever_z_m": -7.0, "range_scale": 1.0}
    d = diagnostics(s, cal, given=given)
    rows = {c.check: c for c in d.checks if c.check.startswith("solved")}
    assert set(rows) == {"solved: lever arm x (starboard)", "solved: lever arm y (forward)",
                         "solved: lever arm z (up)", "solved: range scale"}
    y = rows["solved: lever arm y (forward)"]
    assert y.measured == pytest.approx(0.3 / 0.05) and not y.passed and y.unit == "sigma" and not y.advisory
    assert rows["solved: lever arm x (starboard)"].measured == pytest.approx(0.0) and rows[
        "solved: lever arm x (starboard)"].passed
    assert rows["solved: range scale"].measured == pytest.approx(3.0, rel=1e-6)
    assert rows["solved: range scale"].passed              # 3 sigma: at the limit, not over it
    tight = diagnostics(s, cal, CalibrationThresholds(solved_vs_given_sigmas=2.5), given=given)
    scale = next(c for c in tight.checks if c.check == "solved: range scale")
    assert not scale.passed and scale.advisory and "sound speed" in scale.criterion
    # not solved (no covariance), or no given value: no row
    assert not [c for c in diagnostics(s, replace(cal, covariance=None), given=given).checks
                if c.check.startswith("solved")]
    assert not [c for c in diagnostics(s, cal).checks if c.check.startswith("solved")]


def _tidal(s, rate_m_per_h=1.2, period_h=12.42):
    """The survey's GNSS heights riding a tide, and the tide table (every 10 min)."""
    t0 = float(s.time.min())

    def tide(t):
        return rate_m_per_h * period_h / (2 * np.pi) * np.sin(2 * np.pi * (t - t0) / (period_h * 3600.0))
    p = s.p_n.copy()
    p[:, 2] += tide(s.time)
    tt = np.arange(t0 - 600.0, float(s.time.max()) + 1200.0, 600.0)
    return replace(s, p_n=p), TideTable(tt, tide(tt), source="tide.csv")


def test_gnss_height_against_a_tide_table(tmp_path):
    s, cal = _survey(7)
    tidal, table = _tidal(s)
    bare = diagnostics(tidal, cal)                           # no table: the tide is a drift
    drift = _row(bare, "GNSS height: drift")
    want = np.polyfit((s.time - s.time.min()) / 3600.0, table.height_at(s.time), 1)[0]     # the tide's own slope
    assert not drift.passed and drift.advisory and drift.measured == pytest.approx(want, abs=0.02) and want > 1.0
    assert "--tide" in drift.criterion
    good = diagnostics(tidal, cal, tide=table)
    assert _row(good, "GNSS height: drift").passed and _row(good, "GNSS height: drift").measured < 0.05
    assert _row(good, "GNSS height: spread").passed
    assert good.figures["gnss_height"]["tide"] == "tide.csv" and len(good.figures["gnss_height"]["tide_m"]) > 10
    wrong = replace(table, height_m=-table.height_m)          # the table's sign the wrong way round
    assert not _row(diagnostics(tidal, cal, tide=wrong), "GNSS height: drift").passed
    # a GNSS height that jumps by 3 m for a while: the spread
    p = s.p_n.copy()
    p[300:500, 2] += 3.0
    assert not _row(diagnostics(replace(s, p_n=p), cal), "GNSS height: spread").passed
    # a table read from a file, and one that does not span the survey
    f = tmp_path / "tide.csv"
    f.write_text("time,height\n" + "".join(f"{t:.1f},{h:.4f}\n" for t, h in zip(table.time, table.height_m)))
    read = read_tide(f)
    assert _row(diagnostics(tidal, cal, tide=read), "GNSS height: drift").passed
    short = TideTable(table.time[:3], table.height_m[:3], source="short.csv")
    with pytest.raises(ValueError, match=r"tide table short.csv covers .* lie outside it"):
        diagnostics(tidal, cal, tide=short)


@pytest.mark.parametrize("text, match", [
    ("time,height\n0,1\n60,x\n", r"bad.csv.*row 2.*height"),
    ("time,height\n0,1\n60,1.2\n30,1.3\n", r"bad.csv, row 3 \(file line 4\), column 'time': time 30 does not increase"),
    ("time,level\n0,1\n60,1.2\n", r"bad.csv.*height"),
    ("time,height\n0,1\n60,120\n", r"bad.csv.*row 2.*height"),
    ("time,height\n0,1\n", r"at least two rows"),
])
def test_bad_tide_tables_are_refused_naming_file_row_and_column(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    before = f.read_bytes()
    with pytest.raises(SurveyError, match=match):
        read_tide(f)
    assert f.read_bytes() == before


@pytest.fixture(scope="module")
def sea(tmp_path_factory):
    """The simulated Chen 2013 sea trial as a table, its truth, and a tide table riding it."""
    import json

    from usblcal.cli import main
    d = tmp_path_factory.mktemp("sea")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "4"]) == 0
    truth = json.loads((d / "s.truth.json").read_text())
    t0 = 1271736000.0
    rows = "".join(f"{t0 + k * 600.0:.0f},{0.2 * k:.3f}\n" for k in range(-1, 20))      # rising 1.2 m/h
    (d / "tide.csv").write_text("time,height\n" + rows)
    return d, truth


def test_calibrate_shows_the_diagnostics_in_console_json_and_report(sea, capsys):
    import json

    from usblcal.cli import main
    d, truth = sea
    tp, la = ",".join(map(str, truth["transponder_n"])), ",".join(map(str, truth["lever_arm_b"]))
    rc = main(["calibrate", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--tide",
               str(d / "tide.csv"), "--json", str(d / "r.json"), "--report", str(d / "r.html")])
    out = capsys.readouterr().out
    assert rc == 0 and "Diagnostics" in out and "residual noise: heading sectors" in out
    r = json.loads((d / "r.json").read_text())
    names = [c["check"] for c in r["diagnostics"]["checks"]]
    assert names == ["residual noise: heading sectors", "residual noise: lines", "GNSS height: drift",
                     "GNSS height: spread", "misalignment: constant"]
    assert set(names) <= {c["check"] for c in r["verdict"]["qc"]}
    # the survey's heights do not follow this table (it rises 1.2 m/h, the sea did not): flagged, advisory
    drift = r["diagnostics"]["checks"][2]
    assert not drift["passed"] and drift["advisory"] and drift["measured"] == pytest.approx(1.2, abs=0.05)
    assert r["diagnostics"]["figures"]["gnss_height"]["tide"].endswith("tide.csv")
    assert r["verdict"]["exit_status"] == 0 and "only advisory failed" in r["verdict"]["line"]
    page = (d / "r.html").read_text()
    for fig in ("noise-by-sector", "gnss-height", "misalignment-blocks"):
        assert f'-{fig}"' in page
    assert "misalignment: constant" in page and "gnss_height_drift_m_per_h" not in page.split("id=checks")[0]


def test_a_bad_tide_table_is_refused_before_the_fit_naming_its_row(sea, capsys):
    from usblcal.cli import main
    d, truth = sea
    bad = d / "bad_tide.csv"
    bad.write_text("time,height\n1271736000,0.1\n1271736600,abc\n")
    tp, la = ",".join(map(str, truth["transponder_n"])), ",".join(map(str, truth["lever_arm_b"]))
    rc = main(["calibrate", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--tide", str(bad)])
    err = capsys.readouterr().err
    assert rc != 0 and "bad_tide.csv" in err and "row 2" in err and "Traceback" not in err


def test_a_solved_face_speed_against_the_given_one():
    from usblcal.correct.refraction import FixModel
    from usblcal.read.svp import SoundSpeedProfile
    from usblcal.verify.diagnostics import given_values, solved_against_given
    names = ("alpha_deg", "beta_deg", "gamma_deg", "array_sound_speed_mps")
    cal = Calibration(misalignment_deg=(1.0, 2.0, 3.0), transponder_n=(0.0, 0.0, -300.0),
                      fix_model=FixModel(SoundSpeedProfile.constant(1500.0), array_sound_speed_mps=1507.0),
                      parameter_names=names, covariance=np.diag([1e-4, 1e-4, 1e-4, 2.0 ** 2]))
    th = CalibrationThresholds()
    (row,) = solved_against_given(cal, given_values((0.0, 0.0, 0.0), 1500.0), th)
    assert row.check == "solved: array-face sound speed" and row.measured == pytest.approx(3.5)
    assert not row.passed and row.advisory and row.detail["given"] == 1500.0
    (row,) = solved_against_given(cal, given_values((0.0, 0.0, 0.0), 1505.0), th)
    assert row.passed and row.measured == pytest.approx(1.0)
    assert solved_against_given(cal, given_values((0.0, 0.0, 0.0)), th) == []     # no given face speed


def test_the_diagnostic_figures_draw_what_was_measured():
    from usblcal.report.qcfigures import blocks_figure, diagnostic_figures, gnss_height_figure
    s, cal = _survey(2, "slip", 2)
    d = diagnostics(s, cal)
    kinds = [k for k, _, _ in diagnostic_figures(d.figures)]
    assert kinds == ["noise-by-sector", "gnss-height", "misalignment-blocks"]
    fig = blocks_figure(d.figures["misalignment_blocks"])
    gamma = fig.axes[2]
    y = np.asarray(gamma.lines[0].get_ydata(), float)                  # the points drawn: the blocks' gamma
    assert np.allclose(y, [b["gamma_deg"] for b in d.figures["misalignment_blocks"]["blocks"]])
    assert y[4:].mean() - y[:4].mean() == pytest.approx(0.3, abs=0.06)
    # a figures block whose series disagree in length draws nothing (never a traceback)
    g = dict(d.figures["gnss_height"], height_m=d.figures["gnss_height"]["height_m"][:-1])
    assert gnss_height_figure(g) is None
    assert diagnostic_figures({}) == []


def test_noise_free_data_pass_and_compare_no_spread():
    from usblcal.simulate.survey import NOISE_FREE
    # one pose a fix: georeferenced two-leg fixes keep up to 0.3 m of the ship's motion
    sim = simulate_survey(replace(chen2013_trial(), noise=NOISE_FREE, ship_motion=False), np.random.default_rng(1))
    t = sim.truth
    cal = Calibration(misalignment_deg=(t["alpha_deg"], t["beta_deg"], t["gamma_deg"]),
                      transponder_n=tuple(t["transponder_n"]), lever_arm_b=tuple(t["lever_arm_b"]))
    d = diagnostics(sim.survey, cal)
    names = [c.check for c in d.checks]
    assert "residual noise: heading sectors" not in names and d.figures["heading_sectors"]["below_resolution"]
    assert _row(d, "misalignment: constant").passed


def test_with_least_squares_own_fit_faults_are_flagged_and_clean_surveys_not():
    """The same checks on the calibration least squares fitted (its transponder and angles,
    not the truth): 10 clean seeds pass the default limits; aeration and a slip are flagged."""
    from usblcal import calibrate
    th = CalibrationThresholds()

    def fitted(seed, fault="", angle=2):
        s, cal = _survey(seed, fault, angle)
        assert cal.transponder_n is not None
        return s, calibrate(s, cal.transponder_n, cal.lever_arm_b, method="lsq").calibration
    for seed in range(10):
        d = diagnostics(*fitted(seed), th)
        assert _row(d, "residual noise: heading sectors").passed and _row(d, "misalignment: constant").passed
    assert not _row(diagnostics(*fitted(11, "aerated"), th), "residual noise: heading sectors").passed
    assert not _row(diagnostics(*fitted(12, "slip", 1), th), "misalignment: constant").passed


def test_with_the_line_method_own_fit_a_slip_is_flagged_and_clean_surveys_not():
    """The default method: the line method (Chen 2013)."""
    from usblcal import calibrate
    th = CalibrationThresholds()

    def fitted(seed, fault=""):
        s, cal = _survey(seed, fault)
        assert cal.transponder_n is not None
        return s, calibrate(s, cal.transponder_n, cal.lever_arm_b).calibration
    for seed in range(5):
        assert _row(diagnostics(*fitted(seed), th), "misalignment: constant").passed
    assert not _row(diagnostics(*fitted(13, "slip"), th), "misalignment: constant").passed
