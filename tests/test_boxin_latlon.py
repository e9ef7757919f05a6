"""Box-in from a real ranging log (issue 23, section 5): latitude and longitude, no attitude,
duplicate replies, and the pings used and rejected in the result.

Truths: the simulated pings are true metres about a site; they are written in latitude and
longitude by pyproj's inverse of a transverse Mercator (k = 1) at that site, so the true
transponder's latitude and longitude are that inverse of its simulated position."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pyproj
import pytest

from usblcal.correct.soundspeed import ConstantSpeed
from usblcal.estimate.boxin import BoxIn
from usblcal.estimate.boxin_pings import duplicate_replies, row_ranges
from usblcal.read.pings import PingTableError, read_pings, write_pings
from usblcal.simulate.pings import PingScenario, PingTransponder, simulate_pings

SPEED = 1490.0
SITE = (22.5, 120.25)          # the site of the simulated pings' origin (lat, lon)
M_PER_DEG = 111_000.0          # metres per degree of latitude (about; for a tolerance)


def _site_tm(lat0: float, lon0: float) -> pyproj.Transformer:
    tm = pyproj.CRS.from_proj4(f"+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k=1 +x_0=0 +y_0=0 +ellps=WGS84")
    return pyproj.Transformer.from_crs(tm, "EPSG:4326", always_xy=True)


def _latlon_sim(seed: int = 3, site=SITE, lever=(0.0, 0.0, 0.0)):
    """Simulated pings (no noise) in latitude and longitude, and the true transponder's
    (lat, lon, U). Zero lever arm: without attitude; else with true headings (the plane's
    heading plus its meridian convergence at each point)."""
    sc = PingScenario([PingTransponder("B1", (100.0, -50.0, -300.0), 0.008)], radii_m=(0.0, 300.0, 600.0),
                      pings_per_circle=36, lever_arm_b=lever)
    sim = simulate_pings(sc, None, np.random.default_rng(seed), model=ConstantSpeed(SPEED))
    inv = _site_tm(*site)
    p = sim.pings
    attitude = any(v != 0.0 for v in lever)
    plane = pyproj.Proj(inv.source_crs)

    def ll(q):
        lon, lat = inv.transform(q[:, 0], q[:, 1])
        return np.column_stack([lat, lon])

    def true_attitude(a, q):
        if not attitude:
            return np.zeros_like(a)
        g = ll(q)
        a = np.array(a, float)
        a[:, 0] = np.mod(a[:, 0] + plane.get_factors(g[:, 1], g[:, 0]).meridian_convergence, 360.0)
        return a

    nan = np.full_like(p.p_tx, np.nan)
    nan[:, 2] = p.p_tx[:, 2]
    nan_rx = np.full_like(p.p_rx, np.nan)
    nan_rx[:, 2] = p.p_rx[:, 2]
    pings = replace(p, p_tx=nan, p_rx=nan_rx, attitude_tx=true_attitude(p.attitude_tx, p.p_tx),
                    attitude_rx=true_attitude(p.attitude_rx, p.p_rx), latlon_tx=ll(p.p_tx),
                    latlon_rx=ll(p.p_rx) if p.meta.get("receive_pose_given", True) else None,
                    meta={**p.meta, "attitude_given": attitude})
    T = np.asarray(sim.truth["transponders"][0]["transponder_n"], float)
    lon, lat = inv.transform(T[0], T[1])
    return pings, (float(lat), float(lon), float(T[2])), sim.truth["transponders"][0]["travel_time_bias_s"]


def _fit(pings, **kw):
    return BoxIn(sound_model="constant", speed_mps=SPEED, solve_travel_time_bias=True, **kw)


def _table(tmp_path, pings, name="log.csv"):
    path = tmp_path / name
    write_pings(pings, path)
    return path


def _error_m(fix, truth) -> float:
    lat, lon, _ = truth
    dn = (fix.latitude_deg - lat) * M_PER_DEG
    de = (fix.longitude_deg - lon) * M_PER_DEG * np.cos(np.radians(lat))
    return float(np.hypot(de, dn))


def test_a_ranging_log_in_latitude_and_longitude_without_attitude_recovers_the_transponder(tmp_path):
    """Noise-free: the transponder within 1 mm in latitude and longitude, its height within
    1 mm, the local plane at the data's centre said in the result."""
    pings, truth, bias = _latlon_sim()
    path = _table(tmp_path, pings)
    header = path.read_text().splitlines()[0].split(",")
    assert "latitude_tx" in header and "easting_tx" not in header and "heading_tx" not in header
    got = read_pings(path)
    assert got.latlon_tx is not None and not got.meta["attitude_given"]
    est = _fit(got).fit(got, None)
    r = est.result_
    f = r.transponder("B1")
    assert _error_m(f, truth) < 1e-3
    assert abs(f.transponder_n[2] - truth[2]) < 1e-3
    assert abs(f.travel_time_bias_s - bias) < 1e-7
    assert r.projection["kind"] == "local-tm" and "transverse Mercator" in r.projection["crs"]
    lat0 = r.projection["centre_lat_deg"]
    assert lat0 == pytest.approx(np.mean(got.latlon_tx[:, 0]), abs=0.01)
    assert r.settings["attitude"].startswith("absent")
    d = json.loads(json.dumps(r.to_dict()))
    assert d["transponders"][0]["latitude_deg"] == pytest.approx(truth[0], abs=1e-8)
    assert d["projection"]["heights"].startswith("height_tx as the table gives it")
    # the plane's position of the transponder is the local projection of its latitude/longitude
    x, y = pyproj.Transformer.from_crs("EPSG:4326", est.grid_.crs, always_xy=True).transform(truth[1], truth[0])
    assert np.hypot(x - f.transponder_n[0], y - f.transponder_n[1]) < 1e-3


def test_the_circular_mean_centres_a_log_across_the_antimeridian(tmp_path):
    pings, truth, _ = _latlon_sim(site=(-16.0, 179.999))
    assert (pings.latlon_tx[:, 1] > 180.0).any() or (pings.latlon_tx[:, 1] < -179.0).any()
    r = _fit(pings).fit(pings, None).result_
    assert abs(abs(r.projection["centre_lon_deg"]) - 180.0) < 0.01
    f = r.transponder("B1")
    lon_true = (truth[1] + 180.0) % 360.0 - 180.0
    assert _error_m(f, (truth[0], lon_true, truth[2])) < 1e-3


def test_a_ranging_log_projected_with_crs(tmp_path):
    """--crs 3826 (TWD97 TM2): the transponder in that grid is pyproj's projection of the
    truth (1 mm), and its latitude and longitude within 1 mm too."""
    pings, truth, _ = _latlon_sim()
    got = read_pings(_table(tmp_path, pings))
    est = _fit(got).fit(got, None, crs=3826)
    r = est.result_
    f = r.transponder("B1")
    e, n = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:3826", always_xy=True).transform(truth[1], truth[0])
    assert np.hypot(f.transponder_n[0] - e, f.transponder_n[1] - n) < 1e-3
    assert _error_m(f, truth) < 1e-3
    assert r.projection["kind"] == "epsg" and r.projection["crs"].startswith("EPSG:3826")
    assert r.grid["crs"] == "EPSG:3826"


def test_the_cli_says_the_projection_and_writes_the_ping_lists(tmp_path, capsys):
    from usblcal.cli import main
    pings, truth, _ = _latlon_sim()
    path = _table(tmp_path, pings)
    out = tmp_path / "r.json"
    assert main(["boxin", str(path), "--model", "constant", "--sound-speed", str(SPEED), "--solve-turnaround",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "latitude and longitude projected into local transverse Mercator" in text
    assert "attitude taken as 0" in text and "latitude 22." in text
    d = json.loads(out.read_text())
    assert d["pings"]["used"] == f"1-{len(pings)}" and d["pings"]["rejected"] == []


def test_the_cli_takes_crs_and_a_duplicates_policy(tmp_path, capsys):
    from usblcal.cli import main
    pings, truth, _ = _latlon_sim()
    dup, second = _with_duplicates(pings, np.array([7]))
    path = _table(tmp_path, dup)
    out = tmp_path / "r.json"
    assert main(["boxin", str(path), "--model", "constant", "--sound-speed", str(SPEED), "--solve-turnaround",
                 "--crs", "3826", "--duplicates", "drop", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "projected into EPSG:3826" in text and "grid EPSG:3826: point scale factor" in text
    assert "duplicate_reply: 2" in text
    d = json.loads(out.read_text())
    rows = [int(second[0]), int(second[0]) + 1]
    assert [e["row"] for e in d["pings"]["rejected"]] == rows and d["pings"]["duplicates"]["policy"] == "drop"
    assert d["projection"]["kind"] == "epsg" and d["settings"]["duplicates"] == "drop"
    assert abs(d["transponders"][0]["latitude_deg"] - truth[0]) * M_PER_DEG < 1e-3


def _with_duplicates(pings, rows, shift_s=0.0004, extra_s=0.002):
    """``pings`` with a second reply after each of ``rows`` (same transmit time + shift_s, a
    travel time extra_s longer: a late echo)."""
    idx = np.sort(np.r_[np.arange(len(pings)), rows])
    dup = pings.subset(idx)
    second = np.flatnonzero(np.r_[False, np.diff(idx) == 0])
    dup.time_tx[second] += shift_s
    dup.travel_time[second] += extra_s
    return dup, second


@pytest.mark.parametrize("policy", ["first", "drop", "keep"])
def test_duplicate_replies_under_each_policy(tmp_path, policy):
    pings, truth, _ = _latlon_sim()
    rows = np.array([5, 17, 40])
    dup, second = _with_duplicates(pings, rows)
    got = read_pings(_table(tmp_path, dup))
    est = _fit(got, duplicates=policy, reject_sigma=None if policy == "keep" else 4.0).fit(got, None)
    r = est.result_
    d = r.pings["duplicates"]
    assert d["groups"] == 3 and d["pings"] == 6 and d["policy"] == policy
    assert d["examples"][0]["rows"] == [int(second[0]), int(second[0]) + 1]      # 1-based rows
    assert any("duplicate replies in 3 groups" in w for w in r.warnings)
    n_dup = r.rejected["by_reason"].get("duplicate_reply", 0)
    if policy == "first":
        assert n_dup == 3 and set(np.flatnonzero(est.reject_reason_ == "duplicate_reply")) == set(second)
        assert _error_m(r.transponder("B1"), truth) < 1e-3
    elif policy == "drop":
        assert n_dup == 6 and set(np.flatnonzero(est.reject_reason_ == "duplicate_reply")) == \
            set(second) | set(second - 1)
        assert _error_m(r.transponder("B1"), truth) < 1e-3
    else:
        assert n_dup == 0 and r.n_used == len(dup)       # both used: the echoes bias the fix
        assert r.rms_m > 0.1                               # the echoes' 2 ms: 1.5 m two-way, spread
        assert any("policy keep" in w for w in r.warnings)


def test_replies_further_apart_than_the_tolerance_are_not_duplicates():
    ids = np.array(["A", "A", "A", "B", "A"])
    t = np.array([10.0, 10.0009, 10.0025, 10.0, 20.0])
    rej, rep = duplicate_replies(ids, t, "first")
    assert rep["groups"] == 1 and rep["pings"] == 2 and rej.tolist() == [False, True, False, False, False]
    rej, rep = duplicate_replies(ids, t, "drop", tolerance_s=0.002)
    assert rep["groups"] == 1 and rep["pings"] == 3 and rej.tolist() == [True, True, True, False, False]
    with pytest.raises(ValueError, match="first, drop, keep"):
        duplicate_replies(ids, t, "last")


def test_the_result_lists_the_used_and_rejected_pings(tmp_path):
    """Outliers and duplicates: every rejected ping listed with its row and reason, the used
    ones in compact ranges, the lists adding up to the table."""
    pings, truth, _ = _latlon_sim()
    pings.travel_time[[3, 30]] += 0.01          # late replies: rejected by their residuals
    dup, second = _with_duplicates(pings, np.array([50]))
    r = _fit(dup).fit(dup, None).result_
    b = r.pings
    rejected = {e["row"]: e["reason"] for e in b["rejected"]}
    shift = lambda i: i + (i >= second[0])      # noqa: E731 (row after the inserted duplicate)
    assert rejected == {shift(3) + 1: "residual", shift(30) + 1: "residual", int(second[0]) + 1: "duplicate_reply"}
    used = set()
    for part in b["used"].split(","):
        a, _, z = part.partition("-")
        used |= set(range(int(a), int(z or a) + 1))
    assert used.isdisjoint(rejected) and len(used) + len(rejected) == len(dup) == b["n_pings"]
    assert b["n_used"] == r.n_used and b["rejected_not_listed"] == 0
    assert row_ranges(np.array([0, 1, 2, 4, 6, 7])) == "1-3,5,7-8" and row_ranges(np.array([], int)) == ""


def test_the_rejected_list_is_bounded(monkeypatch):
    from usblcal.estimate import boxin_pings
    monkeypatch.setattr(boxin_pings, "MAX_REJECTED_LISTED", 2)
    b = boxin_pings.pings_block(np.array(["", "residual", "", "duplicate_reply", "residual"], dtype=object), None)
    assert [e["row"] for e in b["rejected"]] == [2, 4] and b["rejected_not_listed"] == 1 and b["used"] == "1,3"


def _csv(tmp_path, text: str, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


HEAD = "transponder,time_tx,travel_time,latitude_tx,longitude_tx,height_tx\n"


def test_a_latitude_out_of_range_is_refused_naming_file_row_and_column(tmp_path):
    p = _csv(tmp_path, HEAD + "B1,0,0.5,22.5,120.2,3\nB1,4,0.5,95.0,120.2,3\n")
    with pytest.raises(PingTableError) as e:
        read_pings(p)
    assert e.value.column == "latitude_tx" and e.value.row == 1 and "bad.csv" in str(e.value)


def test_both_latitude_and_easting_are_refused(tmp_path):
    p = _csv(tmp_path, "transponder,time_tx,travel_time,latitude_tx,longitude_tx,easting_tx,northing_tx,height_tx\n"
                       "B1,0,0.5,22.5,120.2,1,2,3\n")
    with pytest.raises(PingTableError, match="not both") as e:
        read_pings(p)
    assert "bad.csv" in str(e.value)


@pytest.mark.parametrize("head, says", [
    ("transponder,time_tx,travel_time,latitude_tx,height_tx\n", "all of .*longitude_tx"),
    ("transponder,time_tx,travel_time,height_tx\n", "found neither"),
    ("transponder,time_tx,travel_time,latitude_tx,longitude_tx,height_tx,heading_tx\n", "pitch_tx"),
])
def test_half_a_pair_is_refused(tmp_path, head, says):
    n = head.count(",") + 1
    p = _csv(tmp_path, head + ",".join(["B1"] + ["1"] * (n - 1)) + "\n")
    with pytest.raises(PingTableError, match=says):
        read_pings(p)


@pytest.mark.parametrize("lever, solve", [((0.0, 0.0, -2.0), False), ((0.0, 0.0, 0.0), True)])
def test_no_attitude_with_a_lever_arm_is_refused_naming_the_file_and_columns(tmp_path, lever, solve):
    pings, _, _ = _latlon_sim()
    got = read_pings(_table(tmp_path, pings))
    with pytest.raises(PingTableError) as e:
        _fit(got, solve_lever_arm=solve).fit(got, None, lever)
    msg = str(e.value)
    assert "log.csv" in msg and "heading_tx, pitch_tx, roll_tx" in msg and e.value.column == "heading_tx"


def test_no_attitude_with_a_lever_arm_is_one_line_on_the_cli(tmp_path, capsys):
    from usblcal.cli import main
    pings, _, _ = _latlon_sim()
    path = _table(tmp_path, pings)
    rc = main(["boxin", str(path), "--model", "constant", "--sound-speed", str(SPEED), "--lever-arm", "0,0,-2"])
    err = capsys.readouterr().err
    assert rc != 0 and "log.csv" in err and "heading_tx" in err and "Traceback" not in err


def test_the_joint_fit_refuses_pings_in_latitude_and_longitude(tmp_path):
    from usblcal.estimate.joint import JointCalibrator
    from usblcal.simulate import CHEN2013_TRANSPONDER_N, NOISE_FREE, chen2013_trial, simulate_survey
    pings, _, _ = _latlon_sim()
    got = read_pings(_table(tmp_path, pings))
    survey = simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(0)).survey
    with pytest.raises(PingTableError, match="easting and northing") as e:
        JointCalibrator().fit(survey, CHEN2013_TRANSPONDER_N, pings=got)
    assert "log.csv" in str(e.value) and e.value.column == "latitude_tx"


@pytest.mark.parametrize("crs", [None, 3826])
def test_true_headings_are_turned_into_the_grid(tmp_path, crs):
    """With a lever arm of 6 m and attitude: true headings turned by the grid's convergence
    (TM2 at 120.25 E: about -0.29 deg; not turned, the residual RMS is 1.2 mm, measured);
    the residual RMS under 0.01 mm and the transponder within 1 mm in latitude and longitude."""
    lever = (1.5, -2.0, -6.0)
    pings, truth, _ = _latlon_sim(lever=lever)
    got = read_pings(_table(tmp_path, pings))
    assert got.meta["attitude_given"]
    r = _fit(got).fit(got, None, lever, crs=crs).result_
    assert r.rms_m < 1e-5
    assert _error_m(r.transponder("B1"), truth) < 1e-3
    assert abs(r.transponder("B1").transponder_n[2] - truth[2]) < 1e-3


def test_a_log_with_transmit_positions_only(tmp_path):
    """No receive columns: the table is written and read so, and the receive pose is
    interpolated from the projected transmit ones (the transponder within 1 cm)."""
    pings, truth, _ = _latlon_sim()
    tx_only = replace(pings, latlon_rx=None, p_rx=pings.p_tx.copy(), meta={**pings.meta, "receive_pose_given": False})
    path = _table(tmp_path, tx_only)
    assert "latitude_rx" not in path.read_text().splitlines()[0]
    got = read_pings(path)
    assert not got.meta["receive_pose_given"] and np.array_equal(got.latlon_rx, got.latlon_tx)   # as for E, N
    r = _fit(got).fit(got, None).result_
    assert r.settings["receive_pose"] == "interpolated"
    assert _error_m(r.transponder("B1"), truth) < 0.01


@pytest.mark.parametrize("head, row, says, column", [
    (HEAD, "B1,4,0.5,22.5,400,3", "outside the plausible range", "longitude_tx"),
    (HEAD.strip() + ",latitude_rx,longitude_rx,height_rx\n", "B1,4,0.5,22.5,120.2,3,-91,120.2,3",
     "outside the plausible range", "latitude_rx"),
    (HEAD.strip() + ",easting_rx,northing_rx,height_rx\n", "B1,4,0.5,22.5,120.2,3,1,2,3", "the same way",
     "easting_rx"),
    (HEAD.strip() + ",latitude_rx,longitude_rx\n", "B1,4,0.5,22.5,120.2,3,22.5,120.2", "height_rx", "height_rx"),
    (HEAD.strip() + ",heading_rx,pitch_rx,roll_rx,latitude_rx,longitude_rx,height_rx\n",
     "B1,4,0.5,22.5,120.2,3,0,0,0,22.5,120.2,3", "attitude at receive as at transmit", "heading_rx"),
])
def test_other_bad_position_columns_are_refused(tmp_path, head, row, says, column):
    p = _csv(tmp_path, head + row + "\n")
    with pytest.raises(PingTableError, match=says) as e:
        read_pings(p)
    assert e.value.column == column and "bad.csv" in str(e.value)


def test_the_joint_fit_rejects_the_duplicates_its_box_in_start_rejected():
    """calibrate --method lsq --pings: the duplicate replies are rejected in the joint fit's
    ping block too (reason duplicate_reply), and said in its warnings."""
    from usblcal.estimate.joint import JointCalibrator
    from usblcal.simulate import CHEN2013_TRANSPONDER_N, NOISE_FREE, chen2013_trial, simulate_survey
    from usblcal.simulate.pings import layered_profile
    profile = layered_profile("strong")
    lever = (3.5, -2.0, -7.0)
    survey = simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(0)).survey
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0, 450.0),
                      pings_per_circle=30, lever_arm_b=lever)
    pings = simulate_pings(sc, profile, np.random.default_rng(1)).pings
    dup, second = _with_duplicates(pings, np.array([4, 50]))
    est = JointCalibrator(solve_travel_time_bias=True).fit(survey, CHEN2013_TRANSPONDER_N, lever, pings=dup,
                                                            svp=profile)
    r = est.result_
    assert r.rejected["pings"]["by_reason"] == {"duplicate_reply": 2}
    assert set(np.flatnonzero(~est.ping_used_)) == set(second)
    assert any("duplicate replies in 2 groups" in w for w in r.warnings)
    np.testing.assert_allclose(r.transponder_n, CHEN2013_TRANSPONDER_N, atol=1e-3)
