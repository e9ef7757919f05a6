"""Box-in from two-way travel times: recovery, rejection, Jacobian, files, CLI."""

import json

import numpy as np
import pytest

from usblcal.cli import main
from usblcal.correct.soundspeed import ConstantSpeed
from usblcal.estimate.boxin import BoxIn, load_boxin_transponder
from usblcal.read.pings import Pings, read_pings, write_pings
from usblcal.read.survey import SurveyError, write_survey
from usblcal.read.svp import SoundSpeedProfile
from usblcal.simulate import CHEN2013_TRANSPONDER_N, NOISE_FREE, chen2013_trial, simulate_survey
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings

PROFILE = layered_profile("strong")


def scenario(**kw):
    tps = [PingTransponder("DEEP", (431200.0, 6780300.0, -1500.0), 0.0125, radii_m=(0.0, 1000.0, 2000.0, 3000.0)),
           PingTransponder("MID", (433000.0, 6781000.0, -800.0), 0.0080, radii_m=(0.0, 500.0, 1000.0, 1600.0)),
           PingTransponder("SHALLOW", (430500.0, 6779000.0, -60.0), 0.0040, radii_m=(0.0, 60.0, 150.0))]
    kw.setdefault("speed_scale", 1.0042)
    kw.setdefault("pings_per_circle", 40)
    return PingScenario(tps, **kw)


@pytest.fixture(scope="module")
def noise_free():
    return simulate_pings(scenario(), PROFILE, np.random.default_rng(11))


def test_noise_free_raytrace_recovery_to_a_millimetre(noise_free):
    sim = noise_free
    est = BoxIn(sound_model="raytrace", solve_travel_time_bias=True, solve_sound_speed_scale=True).fit(
        sim.pings, PROFILE, sim.truth["lever_arm_b"])
    r = est.result_
    assert r.rejected["total"] == 0 and r.converged
    for t in sim.truth["transponders"]:
        f = r.transponder(t["id"])
        assert np.max(np.abs(np.subtract(f.transponder_n, t["transponder_n"]))) < 1e-3
        assert abs(f.travel_time_bias_s - t["travel_time_bias_s"]) < 1e-7
    assert abs(r.sound_speed_scale - sim.truth["sound_speed_scale"]) < 1e-7
    assert r.rms_s < 1e-9


def test_noise_free_recovery_with_lever_arm_free(noise_free):
    sim = noise_free
    lever = np.asarray(sim.truth["lever_arm_b"])
    est = BoxIn(solve_travel_time_bias=True, solve_lever_arm=True, solve_sound_speed_scale=True).fit(
        sim.pings, PROFILE, lever + [0.5, -0.4, 0.3])
    r = est.result_
    np.testing.assert_allclose(r.lever_arm_b, lever, atol=1e-3)
    for t in sim.truth["transponders"]:
        assert np.max(np.abs(np.subtract(r.transponder(t["id"]).transponder_n, t["transponder_n"]))) < 1e-3


def test_straight_line_models_are_biased_on_a_layered_profile(noise_free):
    """Harmonic mean with a free scale and bias still misses the deep transponder by more
    than ray tracing (what docs/box-in.md tabulates): the models differ, the test can fail."""
    sim = noise_free
    r = BoxIn(sound_model="harmonic", solve_travel_time_bias=True, solve_sound_speed_scale=True, reject_sigma=None).fit(
        sim.pings, PROFILE, sim.truth["lever_arm_b"]).result_
    err = np.abs(np.subtract(r.transponder("DEEP").transponder_n, sim.truth["transponders"][0]["transponder_n"]))
    assert err.max() > 0.01


def test_jacobian_matches_finite_differences(noise_free):
    sim = noise_free
    est = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True, solve_lever_arm=True)
    est.fit(sim.pings.subset(np.arange(0, len(sim.pings), 7)), PROFILE, sim.truth["lever_arm_b"])
    rows = np.arange(len(est._tt))
    x = est._start(sim.pings, PROFILE) + 0.0
    x[:9] += 3.0
    _, J, _ = est._predict(x, rows, True)
    # steps large enough that the eigenray's 1e-9 m landing tolerance is not amplified
    steps = np.r_[np.full(9, 0.05), np.full(3, 1e-4), 1e-5, np.full(3, 0.01)]
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = steps[k]
        fd = (est._predict(x + e, rows, False)[0] - est._predict(x - e, rows, False)[0]) / (2 * steps[k])
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-10)


def test_outliers_are_rejected_and_counted():
    sim = simulate_pings(scenario(sigma_travel_time_s=20e-6, outlier_fraction=0.05), PROFILE, np.random.default_rng(5))
    est = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=20e-6, loss="cauchy",
                reject_sigma=4.0)
    r = est.fit(sim.pings, PROFILE, sim.truth["lever_arm_b"]).result_
    assert r.rejected["by_reason"].get("residual", 0) == sim.truth["n_outliers"] == r.rejected["total"]
    np.testing.assert_array_equal(~est.used_, sim.outlier_mask)
    for t in sim.truth["transponders"]:
        f = r.transponder(t["id"])
        err = np.subtract(f.transponder_n, t["transponder_n"])
        assert np.all(np.abs(err) < 5 * np.asarray(f.sigma_n_m) + 1e-4)
    assert 0.7 < r.sigma0 < 1.3


def test_monte_carlo_sigmas_are_honest():
    """Seeded trials: the reported sigmas of the deep transponder's E and U and of its delay
    match the spread of the estimates."""
    seeds = np.random.SeedSequence(2024).spawn(12)
    sc = scenario(sigma_travel_time_s=30e-6, pings_per_circle=25)
    sc.transponders = sc.transponders[:1]
    truth = np.r_[sc.transponders[0].position_n[0], sc.transponders[0].position_n[2], sc.transponders[0].turnaround_s]
    errs, sig = [], []
    for s in seeds:
        sim = simulate_pings(sc, PROFILE, np.random.default_rng(s))
        r = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=30e-6).fit(
            sim.pings, PROFILE, sc.lever_arm_b).result_
        f = r.transponders[0]
        errs.append(np.r_[f.transponder_n[0], f.transponder_n[2], f.travel_time_bias_s] - truth)
        sig.append([f.sigma_n_m[0], f.sigma_n_m[2], f.travel_time_bias_sigma_s])
    ratio = np.sqrt(np.mean(np.square(errs), axis=0)) / np.mean(sig, axis=0)
    assert np.all((0.5 < ratio) & (ratio < 1.6)), ratio


def test_narrow_pattern_warns_depth_scale_correlation():
    sc = scenario(radii_m=(0.0, 200.0))
    sc.transponders = [PingTransponder("DEEP", (0.0, 0.0, -1500.0), 0.01)]
    sim = simulate_pings(sc, PROFILE, np.random.default_rng(1))
    r = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True).fit(sim.pings, PROFILE, sc.lever_arm_b).result_
    assert any("transponder_u_m" in w and "sound_speed_scale" in w for w in r.warnings)
    assert abs(r.correlation[r.correlation_names.index("transponder_u_m"),
                             r.correlation_names.index("sound_speed_scale")]) > 0.95


def test_result_json_and_loading(noise_free, tmp_path):
    sim = noise_free
    r = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True).fit(sim.pings, PROFILE,
                                                                             sim.truth["lever_arm_b"]).result_
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["method"] == "boxin" and len(d["transponders"]) == 3
    assert set(d["parameters"]) == set(d["sigma"]) == set(d["correlation"]["names"])
    assert "travel_time_bias_s[MID]" in d["parameters"] and d["rejected"] == {"total": 0, "by_reason": {}}
    path = tmp_path / "boxin.json"
    path.write_text(json.dumps(d))
    assert load_boxin_transponder(path, "MID") == pytest.approx(sim.truth["transponders"][1]["transponder_n"], abs=1e-3)
    with pytest.raises(ValueError, match="3 transponders"):
        load_boxin_transponder(path)
    with pytest.raises(ValueError, match="no transponder 'X'"):
        load_boxin_transponder(path, "X")


# ---- files ----------------------------------------------------------------------------------

def test_ping_table_round_trip(noise_free, tmp_path):
    for name in ("pings.csv", "pings.parquet"):
        p = write_pings(noise_free.pings, tmp_path / name)
        back = read_pings(p)
        np.testing.assert_array_equal(back.transponder, noise_free.pings.transponder)
        np.testing.assert_allclose(back.travel_time, noise_free.pings.travel_time, rtol=1e-15)
        np.testing.assert_allclose(back.attitude_rx, noise_free.pings.attitude_rx, rtol=1e-15)


def test_ping_table_without_receive_pose(tmp_path):
    p = tmp_path / "p.csv"
    p.write_text("transponder,time_tx,travel_time,easting_tx,northing_tx,height_tx,heading_tx,pitch_tx,roll_tx\n"
                 "A,0,1.2,10,20,3,90,1,-2\n")
    pg = read_pings(p)
    np.testing.assert_array_equal(pg.p_rx, pg.p_tx)
    assert np.isnan(pg.time_rx[0]) and not pg.meta["receive_pose_given"]


HEAD = "transponder,time_tx,time_rx,travel_time,easting_tx,northing_tx,height_tx,heading_tx,pitch_tx,roll_tx\n"


@pytest.mark.parametrize("body, row, column, words", [
    ("A,0,2,2.0,1,2,3,0,0,0\nA,5,7,-1.0,1,2,3,0,0,0\n", 1, "travel_time", "not positive"),
    ("A,0,2,2.0,1,2,3,0,0,0\nA,5,7,2.0,1,x,3,0,0,0\n", 1, "northing_tx", "not a number"),
    ("A,0,2,2.0,1,2,3,0,95,0\n", 0, "pitch_tx", "outside"),
    (",0,2,2.0,1,2,3,0,0,0\n", 0, "transponder", "empty transponder"),
    ("A,5,4,2.0,1,2,3,0,0,0\n", 0, "time_rx", "before the transmit"),
])
def test_bad_ping_rows_name_file_row_column(tmp_path, body, row, column, words):
    p = tmp_path / "bad.csv"
    p.write_text(HEAD + body)
    with pytest.raises(SurveyError) as e:
        read_pings(p)
    msg = str(e.value)
    assert e.value.row == row and e.value.column == column and str(p) in msg and words in msg
    assert f"file line {row + 2}" in msg


def test_partial_receive_pose_is_refused(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(HEAD.strip() + ",easting_rx\nA,0,2,2.0,1,2,3,0,0,0,1\n")
    with pytest.raises(SurveyError, match="all of"):
        read_pings(p)


# ---- command line ---------------------------------------------------------------------------

def test_cli_boxin_then_calibrate_from_it(tmp_path, capsys):
    """Box in the transponder of Chen's (2013) trial from pings, then calibrate its lines with it."""
    T = CHEN2013_TRANSPONDER_N
    sc = PingScenario([PingTransponder("B01", T, 0.01)], radii_m=(0.0, 150.0, 300.0, 450.0), pings_per_circle=30,
                      lever_arm_b=(3.5, -2.0, -7.0))
    sim = simulate_pings(sc, PROFILE, np.random.default_rng(2))
    pings = write_pings(sim.pings, tmp_path / "pings.csv")
    svp = tmp_path / "svp.csv"
    PROFILE.to_frame().write_csv(svp)
    out = tmp_path / "boxin.json"
    assert main(["boxin", str(pings), "--svp", str(svp), "--lever-arm", "3.5,-2,-7", "--solve-turnaround",
                 "--solve-sound-speed-scale",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "B01" in text and "rejected 0" in text
    d = json.loads(out.read_text())
    assert np.max(np.abs(np.subtract(d["transponder_n"], T))) < 1e-3
    survey = tmp_path / "survey.csv"
    write_survey(simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(0)).survey, survey)
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(survey), "--transponder-from", str(out), "--lever-arm", "3.5,-2,-7",
                 "--json", str(cal)]) == 0
    c = json.loads(cal.read_text())
    assert np.max(np.abs(np.subtract(c["transponder_n"], T))) < 1e-3
    assert abs(c["alpha_deg"] - 0.9908) < 1e-3


def test_cli_errors_are_clean(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text(HEAD + "A,0,2,abc,1,2,3,0,0,0\n")
    assert main(["boxin", str(p), "--model", "constant", "--sound-speed", "1500"]) == 2
    err = capsys.readouterr().err
    assert "bad.csv" in err and "travel_time" in err
    assert main(["boxin", str(p)]) == 2
    assert "--svp" in capsys.readouterr().err


def test_cli_simulate_pings_then_boxin(tmp_path, capsys):
    pings, svp, out = tmp_path / "p.parquet", tmp_path / "svp.csv", tmp_path / "b.json"
    assert main(["simulate-pings", "--out", str(pings), "--svp-out", str(svp), "--transponder", "100,200,-400",
                 "--radii", "0,200,400,800", "--turnaround", "0.009", "--seed", "4"]) == 0
    truth = json.loads((tmp_path / "p.truth.json").read_text())
    assert main(["boxin", str(pings), "--svp", str(svp), "--lever-arm", "1.5,-2,-6", "--solve-turnaround",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert np.max(np.abs(np.subtract(d["transponder_n"], truth["transponders"][0]["transponder_n"]))) < 1e-3
    assert abs(d["parameters"]["travel_time_bias_s"] - 0.009) < 1e-8


def test_pings_without_a_direct_ray_are_rejected_and_counted():
    prof = SoundSpeedProfile(np.array([0.0, 100.0]), np.array([1480.0, 1530.0]))   # strong upward refraction
    sc = PingScenario([PingTransponder("S", (0.0, 0.0, -60.0))], radii_m=(0.0, 50.0, 120.0), pings_per_circle=30)
    sim = simulate_pings(sc, prof, np.random.default_rng(0))
    far = sim.pings.subset(np.arange(3))
    far.p_tx = far.p_tx + [1500.0, 0.0, 0.0]     # 1.5 km off: beyond the limiting ray at 60 m
    far.p_rx = far.p_rx + [1500.0, 0.0, 0.0]
    far.time_tx = far.time_tx + 0.5             # later pings, not duplicate replies of the first three
    both = Pings(*(np.concatenate([getattr(sim.pings, f), getattr(far, f)]) for f in
                   ("transponder", "time_tx", "time_rx", "travel_time", "p_tx", "attitude_tx", "p_rx", "attitude_rx")))
    est = BoxIn(reject_sigma=None).fit(both, prof, sc.lever_arm_b)
    assert est.result_.rejected == {"total": 3, "by_reason": {"no_eigenray": 3}}
    assert np.max(np.abs(np.subtract(est.result_.transponders[0].transponder_n,
                                     (0.0, 0.0, -60.0)))) < 1e-3


def test_constant_model_recovers_in_uniform_water():
    prof = SoundSpeedProfile.constant(1493.0)
    sc = PingScenario([PingTransponder("C", (10.0, -20.0, -700.0), 0.005)], radii_m=(0.0, 400.0, 800.0))
    sim = simulate_pings(sc, prof, np.random.default_rng(9), model=ConstantSpeed(1493.0))
    r = BoxIn(sound_model="constant", speed_mps=1493.0, solve_travel_time_bias=True).fit(sim.pings, None,
                                                                                         sc.lever_arm_b).result_
    assert np.max(np.abs(np.subtract(r.transponders[0].transponder_n, (10.0, -20.0, -700.0)))) < 1e-3


def test_known_delay_is_subtracted(noise_free):
    sim = noise_free
    delays = {t["id"]: t["travel_time_bias_s"] for t in sim.truth["transponders"]}
    r = BoxIn(solve_sound_speed_scale=True, bias_s=delays).fit(sim.pings, PROFILE, sim.truth["lever_arm_b"]).result_
    for t in sim.truth["transponders"]:
        assert np.max(np.abs(np.subtract(r.transponder(t["id"]).transponder_n, t["transponder_n"]))) < 1e-3
    assert "travel_time_bias_s" not in " ".join(r.parameters)
    with pytest.raises(ValueError, match="not in"):
        BoxIn(bias_s={"NOPE": 0.01}).fit(sim.pings, PROFILE, sim.truth["lever_arm_b"])


def test_ray_table_box_in_equals_the_exact_box_in_to_a_tenth_of_a_millimetre():
    """The box-in by the profile's ray table (the default) against every eigenray traced
    exactly: the same transponders to 0.1 mm, on a small SAGA-like campaign (deep
    transponders, a 10 m cast to 3000 m, noisy times, biases free)."""
    z = np.arange(0.0, 3001.0, 10.0)
    prof = SoundSpeedProfile(z, layered_profile("strong", 3000.0).speed_at(z), source="<cast>")
    tps = [PingTransponder(f"M{i}", (e, n, -1650.0 + 15.0 * i), 0.013, radii_m=(0.0, 800.0, 1600.0))
           for i, (e, n) in enumerate([(-700.0, -700.0), (700.0, 700.0)])]
    sc = PingScenario(tps, pings_per_circle=60, sigma_travel_time_s=2e-5)
    sim = simulate_pings(sc, prof, np.random.default_rng(21))
    fits = {tab: BoxIn(solve_travel_time_bias=True, sigma_travel_time_s=2e-5, ray_table=tab).fit(sim.pings, prof,
                                                                                                 sc.lever_arm_b)
            for tab in (True, False)}
    a, b = fits[True].result_, fits[False].result_
    assert a.settings["ray_table"] and not b.settings["ray_table"]
    assert 0 < a.settings["ray_table_error_bound_s"] < 1e-8 and a.settings["ray_table_exact_rays"] == 0
    for fa, fb in zip(a.transponders, b.transponders):
        assert np.max(np.abs(np.subtract(fa.transponder_n, fb.transponder_n))) < 1e-4
        assert abs(fa.travel_time_bias_s - fb.travel_time_bias_s) < 1e-9
        np.testing.assert_allclose(fa.sigma_n_m, fb.sigma_n_m, rtol=1e-6)
    assert a.n_used == b.n_used and abs(a.rms_s - b.rms_s) < 1e-10
    # both near the truth: the comparison is of two good solutions
    for t in sim.truth["transponders"]:
        assert np.max(np.abs(np.subtract(a.transponder(t["id"]).transponder_n, t["transponder_n"]))) < 0.05


def test_boxin_cli_says_how_the_eigenrays_were_found(tmp_path, capsys):
    sc = PingScenario([PingTransponder("B01", (0.0, 0.0, -900.0), 0.01)], radii_m=(0.0, 500.0, 1000.0),
                      pings_per_circle=20)
    pings = write_pings(simulate_pings(sc, PROFILE, np.random.default_rng(2)).pings, tmp_path / "pings.csv")
    svp = tmp_path / "svp.csv"
    PROFILE.to_frame().write_csv(svp)
    out = {}
    for extra in ([], ["--exact-rays"]):
        js = tmp_path / f"b{len(extra)}.json"
        assert main(["boxin", str(pings), "--svp", str(svp), "--lever-arm", "1.5,-2,-6", "--solve-turnaround",
                     "--json", str(js), *extra]) == 0
        out[bool(extra)] = (capsys.readouterr().out, json.loads(js.read_text()))
    text, d = out[False]
    assert "ray table" in text and d["settings"]["ray_table"] is True and d["settings"]["ray_table_error_bound_s"] < 1e-8
    text, e = out[True]
    assert "ray table" not in text and e["settings"]["ray_table"] is False
    assert np.max(np.abs(np.subtract(d["transponder_n"], e["transponder_n"]))) < 1e-4
