"""Sound-velocity profiles bounded in cost and never extrapolated silently (docs/limits.md,
"Sound-velocity profiles"; docs/sound-speed.md, "Long profiles" and "Depths the profile
does not reach")."""

import json
import tracemalloc

import numpy as np
import pytest

from usblcal.cli import main
from usblcal.correct.refraction import FixModel, predict_fixes, straight_line_fixes
from usblcal.correct.soundspeed import RayTrace, eigenray, layers_of
from usblcal.frames import attitude2C_nb
from usblcal.read.svp import (
    MAX_EXTRAPOLATION_M,
    MAX_LAYERS,
    MAX_SAMPLES,
    MAX_THIN_TOL_MPS,
    ProfileError,
    SoundSpeedProfile,
)

T_N = np.array([0.0, 0.0, -500.0])


def smooth_c(z):
    """A smooth, strongly layered profile: mixed layer into a thermocline, a channel, pressure."""
    return 1500.0 + 25.0 * np.exp(-z / 150.0) + 0.016 * z - 12.0 * np.exp(-((z - 800.0) / 150.0) ** 2)


def dense(n, depth_m=600.0, source="<dense cast>"):
    z = np.linspace(0.0, depth_m, n)
    return SoundSpeedProfile(z, smooth_c(z), source=source)


def _fixes(n, seed=0):
    """n transceiver poses 5 m deep at up to 900 m off a transponder 500 m deep."""
    rng = np.random.default_rng(seed)
    r, az = rng.uniform(0.0, 900.0, n), rng.uniform(0.0, 2 * np.pi, n)
    P = np.column_stack([r * np.sin(az), r * np.cos(az), rng.uniform(-6.0, -4.0, n)])
    C = attitude2C_nb(rng.uniform(0, 360, n), rng.normal(0, 3, n), rng.normal(0, 3, n))
    return P, C


def _as_given(profile):
    """A FixModel that traces the profile as given, every sample a layer (the reference the
    thinned form is held to; not what the package does with a long profile)."""
    from usblcal.correct.soundspeed import Layers
    model = FixModel(profile)
    z, c = profile.depth_m, profile.speed_mps
    model.__dict__["layers"] = Layers(np.r_[-1e5, z], np.r_[z, 1e5], np.r_[c[0], c],
                                      np.r_[0.0, np.diff(c) / np.diff(z), 0.0])
    return model


def _angle_deg(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1)))


# ---- thinning: bounded layers, the same fixes within the stated bound ------------------------

@pytest.mark.parametrize("n", [10_000, 100_000])
def test_a_long_smooth_profile_is_modelled_with_few_layers_within_its_tolerance(n):
    prof = dense(n)
    used = prof.modelled
    assert len(used) <= MAX_LAYERS < n and used is prof.modelled          # thinned once
    tol = used.meta["thin_tol_mps"]
    assert tol <= MAX_THIN_TOL_MPS
    assert used.depth_m[0] == prof.depth_m[0] and used.depth_m[-1] == prof.depth_m[-1]
    assert np.max(np.abs(used.speed_at(prof.depth_m) - prof.speed_mps)) <= tol + 1e-12
    assert len(layers_of(prof).top) == len(used) + 1
    short = dense(MAX_LAYERS)
    assert short.modelled is short                                       # a short profile is traced as given


@pytest.mark.slow
def test_thinned_model_gives_the_same_fixes_as_the_full_profile_to_a_millimetre():
    prof = dense(10_000)
    P, C = _fixes(300)
    fast, full = FixModel(prof), _as_given(prof)
    assert len(fast.layers.top) <= MAX_LAYERS + 1 < len(full.layers.top)
    mis = (0.7, -0.4, 0.25)
    a, b = predict_fixes(fast, T_N, P, C, mis), predict_fixes(full, T_N, P, C, mis)
    assert a.ok.all() and b.ok.all()
    assert np.max(np.linalg.norm(a.r_t - b.r_t, axis=1)) < 1e-3          # m
    assert np.max(_angle_deg(a.r_t, b.r_t)) < 1e-4                       # deg
    assert np.max(np.abs(a.travel_time_s - b.travel_time_s)) < 1e-6      # s
    # and the inverse (the line method's straight-line fixes)
    C_bt = np.eye(3)
    sa, sb = straight_line_fixes(fast, b.r_t, T_N, P, C, C_bt), straight_line_fixes(full, b.r_t, T_N, P, C, C_bt)
    assert sa.ok.all() and sb.ok.all()
    assert np.max(np.linalg.norm(sa.r_t - sb.r_t, axis=1)) < 1e-3
    assert np.max(_angle_deg(sa.r_t, sb.r_t)) < 1e-4
    # the box-in's travel times (ray table) through the thinned layers against the full ones
    rt = RayTrace(prof)
    za, zb, X = -P[:, 2], np.full(len(P), 500.0), np.hypot(P[:, 0], P[:, 1])
    _, Ta, oka, _ = rt.eigenray(za, zb, X)
    _, Tb, okb, _ = eigenray(full.layers, za, zb, X)
    assert oka.all() and okb.all() and np.max(np.abs(Ta - Tb)) < 1e-6


def _peak_bytes(fn):
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_does_not_grow_with_samples_times_fixes():
    P, C = _fixes(6000, seed=1)
    peaks = {}
    for n in (300, 100_000):
        model = FixModel(dense(n))
        assert len(model.layers.top) <= MAX_LAYERS + 1     # the thinning, once (O(samples), not x fixes)
        peaks[n] = _peak_bytes(lambda m=model: predict_fixes(m, T_N, P, C, derivatives=True))
    # a profile of 100,000 samples costs what one of a few hundred does: not samples x fixes
    # (that would be 6000 x 100,000 x 8 bytes = 4.8 GB for one array)
    assert peaks[100_000] < 1.5 * peaks[300]
    assert peaks[100_000] < 200e6
    # and the thinning itself is bounded by the samples (a few arrays of them)
    prof = dense(100_000)
    assert _peak_bytes(lambda: prof.modelled) < 20 * 8 * 100_000


def test_a_million_samples_give_no_memory_error():
    prof = dense(1_000_000, depth_m=3000.0)
    P, C = _fixes(2000, seed=2)
    out = predict_fixes(FixModel(prof), T_N, P, C)
    assert out.ok.all() and len(prof.modelled) <= MAX_LAYERS


def test_a_profile_too_rough_to_thin_is_refused_clearly():
    z = np.linspace(0.0, 600.0, 20_000)
    rough = SoundSpeedProfile(z, smooth_c(z) + np.random.default_rng(0).normal(0.0, 2.0, z.size), source="rough.csv")
    with pytest.raises(ProfileError, match=r"rough\.csv: 20000 samples too rough to thin to 500 layers within "
                                           r"0\.256 m/s .*average it in depth bins"):
        layers_of(rough)
    # a cast with an instrument's noise (0.05 m/s) is thinned, at a tolerance above its noise
    noisy = SoundSpeedProfile(z, smooth_c(z) + np.random.default_rng(0).normal(0.0, 0.05, z.size))
    used = noisy.modelled
    assert len(used) <= MAX_LAYERS and 0.05 < used.meta["thin_tol_mps"] <= MAX_THIN_TOL_MPS
    assert np.max(np.abs(used.speed_at(z) - noisy.speed_mps)) <= used.meta["thin_tol_mps"] + 1e-12


def test_more_samples_than_the_limit_are_refused():
    z = np.arange(MAX_SAMPLES + 1, dtype=float) * 1e-3
    with pytest.raises(ProfileError, match=f"{MAX_SAMPLES + 1} samples, more than the {MAX_SAMPLES}"):
        SoundSpeedProfile(z, np.full(z.size, 1500.0), source="huge.csv")


# ---- coverage: refuse, or extend only when asked, and say so ---------------------------------

@pytest.mark.parametrize("depth, speed, where", [
    ([0.0, 10.0, 50.0], [1530.0, 1525.0, 1510.0], r"down to 500\.0 m, 450\.0 m below its last sample"),
    ([1480.0], None, r"one sample, at 0 m"),
    ([20.0, 600.0], [1520.0, 1500.0], r"up to 4\.\d m, 1[56]\.\d m above its first sample"),
])
def test_a_profile_that_does_not_reach_the_fixes_is_refused(depth, speed, where):
    if speed is None:
        prof = SoundSpeedProfile(np.array([0.0]), np.array(depth), source="cast.csv")
    else:
        prof = SoundSpeedProfile(np.array(depth), np.array(speed), source="cast.csv")
    P, C = _fixes(50)
    for call in (lambda m: predict_fixes(m, T_N, P, C),
                 lambda m: straight_line_fixes(m, np.tile([0.0, 0.0, -500.0], (len(P), 1)), T_N, P, C, np.eye(3))):
        with pytest.raises(ProfileError, match=r"sound-velocity profile cast\.csv .* does not reach the depths") as ei:
            call(FixModel(prof))
        assert pytest.approx(MAX_EXTRAPOLATION_M) == 5.0 and "--svp-extend" in str(ei.value)
        assert __import__("re").search(where, str(ei.value)), str(ei.value)
    model = FixModel(prof, extend_profile=True)
    assert predict_fixes(model, T_N, P, C).ok.any()
    note = model.extension_note()
    assert note is not None and "extended as asked (--svp-extend)" in note
    assert model.describe()["extend_profile"] is True and max(model.describe()["extended_m"].values()) > 5.0


def test_within_the_limit_and_uniform_profiles_are_taken_as_they_are():
    P, C = _fixes(50)
    near = SoundSpeedProfile(np.array([0.0, 497.0]), np.array([1520.0, 1500.0]))      # 3 m short: held
    model = FixModel(near)
    assert predict_fixes(model, T_N, P, C).ok.all() and model.extension_note() is None
    assert predict_fixes(FixModel(SoundSpeedProfile.constant(1500.0)), T_N, P, C).ok.all()


@pytest.fixture(scope="module")
def survey_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("svpb")
    full = d / "full.csv"
    z = np.linspace(0.0, 320.0, 20_001)                 # a 1.6 cm cast: 20,001 samples
    full.write_text("depth,speed\n" + "\n".join(f"{a:.4f},{b:.5f}" for a, b in zip(z, smooth_c(z))) + "\n")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "4", "--svp", str(full)]) == 0
    (d / "short.csv").write_text("depth,speed\n0,1530\n25,1524\n50,1519\n")
    (d / "one.csv").write_text("depth,speed\n0,1520\n")
    zr = np.linspace(0.0, 320.0, 20_000)
    cr = smooth_c(zr) + np.random.default_rng(5).normal(0.0, 2.0, zr.size)
    (d / "rough.csv").write_text("depth,speed\n" + "\n".join(f"{a:.4f},{b:.4f}" for a, b in zip(zr, cr)) + "\n")
    return d, json.loads((d / "s.truth.json").read_text())


def _args(truth):
    return [f"--transponder={','.join(map(str, truth['transponder_n']))}",
            f"--lever-arm={','.join(map(str, truth['lever_arm_b']))}"]


@pytest.mark.parametrize("cast", ["short.csv", "one.csv"])
@pytest.mark.parametrize("method", ["line", "lsq"])
def test_calibrate_refuses_a_profile_short_of_the_transponder_without_a_traceback(survey_dir, capsys, cast, method):
    d, truth = survey_dir
    rc = main(["calibrate", str(d / "s.csv"), *_args(truth), "--svp", str(d / cast), "--method", method])
    err = capsys.readouterr().err
    assert rc != 0 and "Traceback" not in err
    assert cast in err and "does not reach the depths of the transceiver and the transponder" in err
    assert "below its last sample" in err and "--svp-extend" in err


@pytest.mark.parametrize("command", ["line", "lsq", "boxin"])
def test_a_profile_too_rough_to_thin_stops_the_command_clearly(survey_dir, tmp_path, capsys, command):
    d, truth = survey_dir
    if command == "boxin":
        pings = tmp_path / "p.csv"
        assert main(["simulate-pings", "--out", str(pings), "--svp-out", str(tmp_path / "v.csv"), "--seed", "3"]) == 0
        argv = ["boxin", str(pings), "--svp", str(d / "rough.csv")]
    else:
        argv = ["calibrate", str(d / "s.csv"), *_args(truth), "--svp", str(d / "rough.csv"), "--method", command]
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc != 0 and "Traceback" not in err
    assert "rough.csv: 20000 samples too rough to thin to 500 layers within 0.256 m/s" in err


def test_calibrate_extends_only_when_asked_and_says_so_everywhere(survey_dir, capsys):
    d, truth = survey_dir
    out = d / "ext.json"
    assert main(["calibrate", str(d / "s.csv"), *_args(truth), "--svp", str(d / "short.csv"), "--svp-extend",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "end speeds are held beyond" in text and "extended as asked (--svp-extend)" in text
    r = json.loads(out.read_text())
    assert any("extended as asked (--svp-extend)" in w for w in r["warnings"])
    model = r["calibration"]["sound_speed"]
    assert model["extend_profile"] is True and model["extended_m"]["below"] > 200.0
    assert "--svp-extend" in r["calibration"]["provenance"]["command"]


def test_calibrate_with_a_long_cast_says_how_it_was_modelled_and_stores_what_it_used(survey_dir, capsys):
    d, truth = survey_dir
    out = d / "long.json"
    assert main(["calibrate", str(d / "s.csv"), *_args(truth), "--svp", str(d / "full.csv"), "--json",
                 str(out)]) == 0
    text = capsys.readouterr().out
    assert "20001 samples modelled as" in text
    model = json.loads(out.read_text())["calibration"]["sound_speed"]
    assert model["n_samples"] == 20001 and model["n_layers"] == len(model["depth_m"]) <= MAX_LAYERS
    assert 0 < model["thin_tol_mps"] <= MAX_THIN_TOL_MPS
    # the result JSON applies the same model as the fit used
    assert main(["apply", str(d / "s.csv"), "--calibration", str(out), "--out", str(d / "applied.csv")]) == 0


def test_boxin_refuses_a_profile_short_of_the_transponder(tmp_path, capsys):
    pings, svp = tmp_path / "p.csv", tmp_path / "svp.csv"
    assert main(["simulate-pings", "--out", str(pings), "--svp-out", str(svp), "--seed", "3"]) == 0
    short = tmp_path / "short.csv"
    short.write_text("depth,speed\n0,1530\n25,1524\n50,1519\n")
    capsys.readouterr()
    rc = main(["boxin", str(pings), "--svp", str(short)])
    err = capsys.readouterr().err
    assert rc != 0 and "Traceback" not in err and "short.csv" in err and "below its last sample" in err
    assert main(["boxin", str(pings), "--svp", str(short), "--svp-extend"]) == 0
    assert "the last speed was held constant below the profile (--svp-extend)" in capsys.readouterr().out


@pytest.mark.parametrize("profile, extend", [(SoundSpeedProfile.constant(1500.0), False),
                                             (SoundSpeedProfile(np.array([0.0, 50.0]), np.array([1530.0, 1519.0])),
                                              True), (dense(10_000), False)])
def test_the_calibration_json_repeats_the_fits_model(profile, extend):
    from usblcal.calibration import Calibration
    model = FixModel(profile, extend_profile=extend)
    cal = Calibration(misalignment_deg=(0.5, -0.2, 0.1), transponder_n=tuple(T_N), fix_model=model)
    back = Calibration.from_dict({"calibration": json.loads(json.dumps(cal.to_dict()))})
    m2 = back.fix_model
    assert m2.extend_profile is extend and m2.profile.uniform is profile.uniform
    assert len(m2.profile) == len(profile.modelled) <= MAX_LAYERS
    P, C = _fixes(100)
    a, b = predict_fixes(model, T_N, P, C), predict_fixes(m2, T_N, P, C)
    np.testing.assert_allclose(b.r_t, a.r_t, rtol=0, atol=1e-9)


def test_lsq_with_pings_refuses_a_short_profile_and_extends_when_asked(tmp_path, capsys):
    from usblcal.read.pings import write_pings
    from usblcal.read.survey import write_survey
    from usblcal.simulate import CHEN2013_TRANSPONDER_N, NOISE_FREE, chen2013_trial, simulate_survey
    from usblcal.simulate.pings import PingScenario, PingTransponder, simulate_pings
    lever = (3.5, -2.0, -7.0)
    uniform = SoundSpeedProfile(np.array([0.0, 400.0]), np.array([1500.0, 1500.0]))
    survey = simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(0)).survey
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.0)], radii_m=(0.0, 150.0, 300.0),
                      pings_per_circle=20, lever_arm_b=lever, sigma_travel_time_s=0.0, outlier_fraction=0.0)
    s, p, v = tmp_path / "s.csv", tmp_path / "p.csv", tmp_path / "short.csv"
    write_survey(survey, s)
    write_pings(simulate_pings(sc, uniform, np.random.default_rng(1)).pings, p)
    v.write_text("depth,speed\n0,1500\n50,1500\n")       # the same water, measured to 50 m only
    argv = ["calibrate", str(s), "--method", "lsq", "--transponder", ",".join(map(str, CHEN2013_TRANSPONDER_N)),
            "--lever-arm", ",".join(map(str, lever)), "--pings", str(p), "--svp", str(v), "--fixes-raytraced"]
    capsys.readouterr()
    assert main(argv) != 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "short.csv" in err and "below its last sample" in err
    out = tmp_path / "cal.json"
    assert main(argv + ["--svp-extend", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert any("extended as asked (--svp-extend)" in w for w in r["warnings"])
    np.testing.assert_allclose(r["transponder_n"], CHEN2013_TRANSPONDER_N, atol=1e-3)


@pytest.mark.parametrize("k", [1, 2, 6, 37, 500])
def test_the_largest_speed_between_two_depths_equals_the_brute_force_one(k):
    """The inverse's turning check takes the range maximum from a sparse table, not a
    (fixes, samples) mask: the same numbers, exactly."""
    from usblcal.correct.refraction import _max_speed_between
    rng = np.random.default_rng(k)
    z = np.unique(rng.uniform(0.0, 400.0, k))
    c = rng.uniform(1480.0, 1540.0, len(z))
    prof = SoundSpeedProfile(z, c)
    z1, z2 = rng.uniform(-20.0, 420.0, 3000), rng.uniform(-20.0, 420.0, 3000)
    z1[:50], z2[:50] = z[rng.integers(0, len(z), 50)], z[rng.integers(0, len(z), 50)]   # ends on samples
    c1, c2 = prof.speed_at(z1), prof.speed_at(z2)
    lo, hi = np.minimum(z1, z2), np.maximum(z1, z2)
    inside = (z[None, :] > lo[:, None]) & (z[None, :] < hi[:, None])
    want = np.maximum(np.maximum(c1, c2), np.where(inside, c[None, :], -np.inf).max(axis=1))
    np.testing.assert_array_equal(_max_speed_between(layers_of(prof), c1, c2, z1, z2), want)
