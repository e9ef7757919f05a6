"""Sound speed that changes while the survey runs (docs/sound-speed.md, "Sound speed that
changes in time"): casts with their times read from one table, interpolated in time per
depth, and the fix model tracing each fix through the water of its time. The simulated
Chen 2013 trial whose water warms by 0.3 % over the survey is biased through its first cast
alone and recovered through the casts at its start and end."""

from __future__ import annotations

import numpy as np
import pytest

from usblcal.api import calibrate
from usblcal.calibration import Calibration
from usblcal.correct.refraction import FixModel, predict_fixes
from usblcal.correct.timed import TimedProfiles
from usblcal.read.svp import ProfileTableError, SoundSpeedProfile, read_svp, read_svp_casts
from usblcal.simulate import NOISE_FREE, simulate_survey
from usblcal.simulate.survey import chen2013_trial

Z = np.array([0.0, 25.0, 70.0, 140.0, 210.0, 330.0])
C = np.array([1541.0, 1539.0, 1503.0, 1492.0, 1499.0, 1504.0])
#: the USBL's own settings: it forms ranges and reads its face with one speed each, as set at the start
USBL = dict(usbl_sound_speed_mps=1541.0, array_assumed_speed_mps=1541.0)
WARMING = 1.003


def _csv(path, rows):
    path.write_text("\n".join(rows) + "\n")
    return path


def test_casts_are_read_by_their_time_column_in_seconds_and_iso(tmp_path):
    secs = _csv(tmp_path / "s.csv", ["time,depth,speed", "100,0,1500", "100,50,1490", "100,90,1485",
                                     "700,0,1503", "700,60,1492"])
    casts = read_svp_casts(secs)
    assert [c.time_s for c in casts] == [100.0, 700.0]
    np.testing.assert_array_equal(casts[0].profile.depth_m, [0, 50, 90])
    np.testing.assert_array_equal(casts[1].profile.speed_mps, [1503, 1492])
    iso = _csv(tmp_path / "i.csv", ["time,depth,speed", "2026-01-02T10:00:00Z,0,1500", "2026-01-02T10:00:00Z,80,1490",
                                    "2026-01-02T11:30:00Z,0,1502", "2026-01-02T11:30:00Z,80,1491"])
    c2 = read_svp_casts(iso)
    t0 = 1767348000.0          # 2026-01-02T10:00:00Z, epoch seconds
    assert [c.time_s for c in c2] == [t0, t0 + 5400.0] and c2[0].time_is_utc
    # one file, no time column: one cast whose time is given otherwise (--svp FILE@TIME)
    plain = _csv(tmp_path / "p.csv", ["depth,speed", "0,1500", "80,1490"])
    (only,) = read_svp_casts(plain)
    assert np.isnan(only.time_s) and len(only.profile) == 2


def test_a_table_of_several_casts_is_not_taken_as_one_profile(tmp_path):
    p = _csv(tmp_path / "s.csv", ["time,depth,speed", "100,0,1500", "100,50,1490", "700,0,1503", "700,60,1492"])
    with pytest.raises(ProfileTableError, match="2 casts .*read_svp_casts"):
        read_svp(p)
    one = _csv(tmp_path / "one.csv", ["time,depth,speed", "100,0,1500", "100,50,1490"])
    assert len(read_svp(one)) == 2


@pytest.mark.parametrize("rows, words", [
    (["time,depth,speed", "700,0,1503", "700,60,1492", "100,0,1500", "100,50,1490"],
     r"row 3 \(file line 4\).*a cast at time 100"),
    (["time,depth,speed", "100,0,1500", "100,50,1490", "100,40,1490"],
     r"row 3 \(file line 4\).*depth 40 m does not increase"),
])
def test_bad_cast_tables_name_the_row(tmp_path, rows, words):
    with pytest.raises(ProfileTableError, match=words) as ei:
        read_svp_casts(_csv(tmp_path / "bad.csv", rows))
    assert "bad.csv" in str(ei.value)


def test_profiles_interpolate_per_depth_in_time_and_hold_the_nearest_cast_outside():
    a = SoundSpeedProfile(np.array([0.0, 100.0]), np.array([1500.0, 1480.0]))
    b = SoundSpeedProfile(np.array([0.0, 50.0, 120.0]), np.array([1510.0, 1500.0, 1490.0]))
    tp = TimedProfiles.of([(1000.0, b), (0.0, a)])          # any order
    mid = tp.profile_at(250.0)
    np.testing.assert_allclose(mid.depth_m, [0.0, 50.0, 100.0])    # the depths both casts cover
    np.testing.assert_allclose(mid.speed_at([0.0, 50.0, 100.0]),
                               0.75 * a.speed_at([0, 50, 100]) + 0.25 * b.speed_at([0, 50, 100]))
    assert tp.profile_at(-5.0) is a and tp.profile_at(2000.0) is b
    assert tp.outside_note() is None
    k = tp.bin_of(np.array([-60.0, 10.0, 999.0, 1300.0]))
    assert k.tolist() == [-1, 0, tp.n_bins - 1, tp.n_bins]
    note = tp.outside_note()
    assert "60 s before the first cast" in note and "300 s after the last cast" in note
    with pytest.raises(ValueError, match="increase strictly"):
        TimedProfiles(np.array([5.0, 5.0]), (a, b))


@pytest.fixture(scope="module")
def warming():
    """The Chen 2013 trial, noise-free, in water warming linearly by 0.3 % from the first fix to
    the last (traced in 1000 time bins: the truth), with the casts at its start and end."""
    sc0 = chen2013_trial(noise=NOISE_FREE)
    t = simulate_survey(sc0, np.random.default_rng(1)).survey.time
    first = SoundSpeedProfile(Z, C, source="first cast")
    last = SoundSpeedProfile(Z, C * WARMING, source="last cast")
    casts = [(float(t.min()), first), (float(t.max()), last)]
    truth = FixModel.timed(TimedProfiles.of(casts, n_bins=1000), **USBL)
    sc = chen2013_trial(noise=NOISE_FREE, refraction=truth)
    return sc, simulate_survey(sc, np.random.default_rng(1)).survey, first, casts


def _error(sc, survey, model, method):
    run = calibrate(survey, sc.transponder_n, sc.lever_arm_b, method=method, refraction=model)
    return np.abs(np.subtract(run.calibration.misalignment_deg, sc.misalignment_deg)).max(), run


@pytest.mark.parametrize("method", ["line", "lsq"])
def test_one_cast_is_biased_by_warming_water_and_the_casts_in_time_are_not(warming, method):
    sc, survey, first, casts = warming
    biased, _ = _error(sc, survey, FixModel(first, **USBL), method)
    assert biased > 0.01                       # measured: 0.0121 deg (line), 0.0116 deg (lsq), in pitch
    timed, run = _error(sc, survey, FixModel.timed(TimedProfiles.of(casts), **USBL), method)
    assert timed < 0.001                       # measured: 4e-5 deg; the issue asks for 0.01 deg
    model = run.calibration.fix_model
    assert [c["time_s"] for c in model.describe()["casts"]] == [casts[0][0], casts[1][0]]


def test_time_bins_trace_each_fix_through_the_water_of_its_time(warming):
    sc, survey, first, casts = warming
    C_nb = survey.C_nb
    p_tr = survey.p_n + np.einsum("nij,j->ni", C_nb, sc.lever_arm_b)
    fine = predict_fixes(FixModel.timed(TimedProfiles.of(casts, n_bins=1000), **USBL), sc.transponder_n, p_tr, C_nb,
                         sc.misalignment_deg, time_s=survey.time).r_t
    np.testing.assert_allclose(fine, survey.r_t, atol=1e-9)         # the simulator traced the same
    binned = predict_fixes(FixModel.timed(TimedProfiles.of(casts), **USBL), sc.transponder_n, p_tr, C_nb,
                           sc.misalignment_deg, time_s=survey.time).r_t
    one = predict_fixes(FixModel(first, **USBL), sc.transponder_n, p_tr, C_nb, sc.misalignment_deg).r_t
    err20, err1 = (np.linalg.norm(x - survey.r_t, axis=1).max() for x in (binned, one))
    assert err20 < err1 / 15                  # 20 bins: within 1/40 of the change, against all of it
    with pytest.raises(ValueError, match="needs the fixes' times"):
        predict_fixes(FixModel.timed(TimedProfiles.of(casts), **USBL), sc.transponder_n, p_tr, C_nb)


def test_the_casts_in_time_survive_the_result_json(warming):
    sc, survey, first, casts = warming
    run = calibrate(survey, sc.transponder_n, sc.lever_arm_b, refraction=FixModel.timed(TimedProfiles.of(casts),
                                                                                       **USBL))
    back = Calibration.from_dict(run.to_dict())
    assert back.fix_model.casts is not None and back.fix_model.casts.n_bins == 20
    np.testing.assert_allclose(back.fix_model.casts.times_s, [casts[0][0], casts[1][0]])
    np.testing.assert_allclose(back.fix_model.casts.profiles[1].speed_mps, C * WARMING)
    # apply: the same fixes georeferenced through the casts in time, from the result alone
    np.testing.assert_allclose(back.georeference(survey)[0], run.calibration.georeference(survey)[0], atol=1e-9)


@pytest.fixture(scope="module")
def warming_files(warming, tmp_path_factory):
    from usblcal.read.survey import write_survey
    sc, survey, first, casts = warming
    d = tmp_path_factory.mktemp("warm")
    write_survey(survey, d / "s.csv")
    for i, (_, p) in enumerate(casts):
        _csv(d / f"c{i}.csv", ["depth,speed"] + [f"{z!r},{c!r}" for z, c in zip(p.depth_m.tolist(),
                                                                                p.speed_mps.tolist())])
    _csv(d / "both.csv", ["time,depth,speed"] + [f"{t!r},{z!r},{c!r}" for t, p in casts
                                                 for z, c in zip(p.depth_m.tolist(), p.speed_mps.tolist())])
    T, la = (",".join(repr(float(v)) for v in x) for x in (sc.transponder_n, sc.lever_arm_b))
    opts = [str(d / "s.csv"), f"--transponder={T}", f"--lever-arm={la}", "--usbl-sound-speed", "1541",
            "--usbl-array-sound-speed", "1541"]
    return sc, d, casts, opts


def _cli_error(d, opts, svp, method="line"):
    import json

    from usblcal.cli import main
    js = d / f"r{abs(hash(tuple(svp)))}.json"
    # 0, or 3 when a noise-free survey fails a QC test of the noise (the numbers are what is checked)
    assert main(["calibrate", *opts, *svp, "--method", method, "--json", str(js)]) in (0, 3)
    r = json.loads(js.read_text())
    got = np.array([r[k] for k in ("alpha_deg", "beta_deg", "gamma_deg")])
    return np.abs(got - np.array(CHEN2013)).max(), r


CHEN2013 = chen2013_trial().misalignment_deg


@pytest.mark.parametrize("method", ["line", "lsq"])
def test_calibrate_takes_casts_as_file_at_time_or_as_a_table_with_times(warming_files, method, capsys):
    sc, d, casts, opts = warming_files
    (t0, _), (t1, _) = casts
    one, _ = _cli_error(d, opts, ["--svp", str(d / "c0.csv")], method)
    assert one > 0.01
    at, r = _cli_error(d, opts, ["--svp", f"{d / 'c0.csv'}@{t0!r}", "--svp", f"{d / 'c1.csv'}@{t1!r}"], method)
    assert at < 0.001
    assert [c["time_s"] for c in r["sound_speed"]["model"]["casts"]] == [t0, t1]
    table, r2 = _cli_error(d, opts, ["--svp", str(d / "both.csv")], method)
    assert table < 0.001 and r2["sound_speed"]["model"]["time_bins"] == 20
    assert "2 casts in time" in capsys.readouterr().out


def test_casts_given_by_iso_time_and_outside_the_survey_are_warned(warming_files):
    import datetime as dt
    sc, d, casts, opts = warming_files
    iso = [dt.datetime.fromtimestamp(t, dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ") for t, _ in casts]
    late = dt.datetime.fromtimestamp(casts[1][0] + 3600, dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    err, r = _cli_error(d, opts, ["--svp", f"{d / 'c0.csv'}@{iso[0]}", "--svp", f"{d / 'c1.csv'}@{iso[1]}"])
    assert err < 0.001 and not any("cast" in w for w in r["warnings"])
    _, r = _cli_error(d, opts, ["--svp", f"{d / 'c0.csv'}@{late}", "--svp", f"{d / 'c1.csv'}@2099-01-01T00:00:00Z"])
    span = casts[1][0] - casts[0][0] + 3600
    assert any(f"fixes up to {span:.0f} s before the first cast" in w and "nearest cast" in w for w in r["warnings"])


@pytest.mark.parametrize("svp, words", [
    (["c0.csv", "c1.csv"], "give each cast as FILE@TIME"),
    (["both.csv@100", "c1.csv@200"], "has a time column of its own"),
    (["c1.csv@200", "c0.csv@200"], "increase strictly"),
])
def test_bad_casts_on_the_command_line_are_one_line_errors(warming_files, svp, words, capsys):
    from usblcal.cli import main
    sc, d, casts, opts = warming_files
    args = [a for s in svp for a in ("--svp", str(d / s))]
    assert main(["calibrate", *opts, *args]) != 0
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


def test_casts_in_parquet_and_columns_named_otherwise(tmp_path):
    import polars as pl
    df = pl.DataFrame({"UTC": ["2026-01-02T10:00:00Z"] * 2 + ["2026-01-02T11:00:00Z"] * 2,
                       "Depth (m)": [0.0, 80.0, 0.0, 80.0], "SV": [1500.0, 1490.0, 1503.0, 1492.0]})
    df.write_parquet(tmp_path / "c.parquet")
    casts = read_svp_casts(tmp_path / "c.parquet", columns={"time": "UTC", "depth": "Depth (m)", "speed": "SV"})
    assert [c.time_s for c in casts] == [1767348000.0, 1767351600.0]
    np.testing.assert_array_equal(casts[1].profile.speed_mps, [1503.0, 1492.0])


def test_calibrate_reads_a_cast_table_with_its_columns_named_otherwise(warming_files):
    sc, d, casts, opts = warming_files
    rows = (d / "both.csv").read_text().replace("time,depth,speed", "UTC;Depth;SV").replace(",", ";")
    (d / "named.csv").write_text(rows)
    err, r = _cli_error(d, opts, ["--svp", str(d / "named.csv"), "--svp-columns", "time=UTC,depth=Depth,speed=SV"])
    assert err < 0.001 and len(r["sound_speed"]["model"]["casts"]) == 2
