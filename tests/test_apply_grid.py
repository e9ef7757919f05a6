"""apply, verify and the report with a survey in a map grid (issue 23, section 6): with the
result's grid block (or --crs), fixes are georeferenced in true metres about the survey and
given back in the grid; positioning and the checks are true metres.

Truths: the simulated transponder's grid position (``survey_in_grid``: pyproj's projection
of the truth) and the noise-free fixes, which georeference onto it exactly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from grid_places import LEVER, MIS, PLACES

from usblcal.api import apply_calibration, calibrate
from usblcal.calibration import Calibration
from usblcal.simulate.grid import survey_in_grid
from usblcal.simulate.survey import NOISE_FREE, LinePlan, Scenario, simulate_survey


def _survey(epsg: int, lat: float, lon: float, noise=NOISE_FREE, seed: int = 1):
    courses = (0.0, 180.0, 90.0, 270.0, 45.0, 225.0)
    offsets = (8.0, -6.0, 12.0, -9.0, 5.0, 4.0)
    lines = [LinePlan(f"L{i + 1}", c, d, half_length_m=300.0, wander_m=3.0) for i, (c, d) in
             enumerate(zip(courses, offsets))]
    sc = Scenario(lines=lines, noise=noise, transponder_n=(0.0, 0.0, -297.09), misalignment_deg=MIS,
                  lever_arm_b=LEVER)
    return survey_in_grid(simulate_survey(sc, np.random.default_rng(seed)), epsg, lat, lon)


@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_apply_georeferences_in_true_metres_back_in_the_grid(name, epsg, lat, lon):
    """Noise-free: every fix georeferenced with the calibration lands on the transponder's
    grid position within 1 cm; the calibration's positioning is the fit's (true metres)."""
    sim = _survey(epsg, lat, lon)
    T = np.asarray(sim.truth["transponder_grid"])
    run = calibrate(sim.survey, T, LEVER, crs=epsg)
    cal = run.calibration
    assert cal.grid is not None and cal.grid["crs"] == f"EPSG:{epsg}"
    P = apply_calibration(sim.survey, cal)
    assert np.max(np.abs(P - T)) < 0.01
    assert cal.positioning(sim.survey).drms_m == pytest.approx(run.after.drms_m, abs=1e-9)
    assert cal.positioning(sim.survey, calibrated=False).drms_m == pytest.approx(run.before.drms_m, abs=1e-9)


def test_apply_without_the_grid_is_off_by_k():
    """The same calibration taken as true metres in the grid (the old way) misses by metres
    at 84.5 N (k 0.972): each fix's horizontal reach is off by 2.8 %."""
    sim = _survey(3413, 84.5, 10.0)
    T = np.asarray(sim.truth["transponder_grid"])
    cal = calibrate(sim.survey, T, LEVER, crs=3413).calibration
    old = Calibration(misalignment_deg=cal.misalignment_deg, transponder_n=cal.transponder_n, lever_arm_b=LEVER)
    P_old = apply_calibration(sim.survey, old)
    assert np.max(np.hypot(*(P_old - T)[:, :2].T)) > 5.0
    assert old.positioning(sim.survey).drms_m > 4.0
    with_crs = old.with_grid(3413, sim.survey)
    assert np.max(np.abs(apply_calibration(sim.survey, with_crs) - T)) < 0.01
    with pytest.raises(ValueError, match="made in grid EPSG:3413, not EPSG:32631"):
        cal.with_grid(32631, sim.survey)


def test_verify_checks_in_true_metres():
    """verify() with the grid gives the checks of the same survey and calibration in the
    plane, and keeps the transponder as given (in the grid); without it, the spreads differ."""
    from usblcal.verify import VerifyThresholds, verify
    noise = dataclasses.replace(NOISE_FREE, sigma_range_m=0.05)
    sim = _survey(3413, 84.5, 10.0, noise=noise, seed=4)
    T = np.asarray(sim.truth["transponder_grid"])
    cal = calibrate(sim.survey, T, LEVER, crs=3413).calibration
    th = VerifyThresholds()
    res = verify(sim.survey, cal, th)
    cal_p, plane = cal.in_plane(sim.survey)
    ref = verify(plane, cal_p, th)
    assert res.checks and [c.to_dict() for c in res.checks] == [c.to_dict() for c in ref.checks]
    assert np.allclose(res.transponder_n, T)
    old = verify(sim.survey, Calibration(misalignment_deg=cal.misalignment_deg, transponder_n=cal.transponder_n,
                                         lever_arm_b=LEVER), th)
    assert [c.to_dict() for c in old.checks] != [c.to_dict() for c in res.checks]


def test_result_grid_block_round_trip_and_bad_block():
    sim = _survey(32651, 22.5, 120.03)
    T = sim.truth["transponder_grid"]
    d = calibrate(sim.survey, T, LEVER, crs=32651).to_dict()
    cal = Calibration.from_dict(d)
    assert cal.grid == d["grid"]
    g = cal.survey_grid()
    assert (g.centre_lat_deg, g.centre_lon_deg) == (d["grid"]["centre_lat_deg"], d["grid"]["centre_lon_deg"])
    with pytest.raises(ValueError, match="grid.centre_lat_deg"):
        Calibration.from_dict({**d, "grid": {**d["grid"], "centre_lat_deg": "north"}}, source="r.json")
    assert Calibration.from_dict({k: v for k, v in d.items() if k != "grid"}).grid is None


def test_cli_apply_verify_report_in_a_grid(tmp_path, capsys):
    import polars as pl

    from usblcal.cli import main
    from usblcal.read.survey import write_survey
    sim = _survey(3413, 84.5, 10.0)
    T = sim.truth["transponder_grid"]
    s = tmp_path / "s.csv"
    write_survey(sim.survey, s)
    r = tmp_path / "r.json"
    tp, la = ",".join(f"{v:.4f}" for v in T), ",".join(str(v) for v in LEVER)
    assert main(["calibrate", str(s), "--transponder", tp, "--lever-arm", la, "--crs", "3413", "--json", str(r)]) == 0
    capsys.readouterr()
    out = tmp_path / "o.csv"
    assert main(["apply", str(s), "--calibration", str(r), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "grid EPSG:3413" in text and "positions back in EPSG:3413" in text
    o = pl.read_csv(out)
    assert np.max(np.abs(o["easting"].to_numpy() - T[0])) < 0.01
    assert np.max(np.abs(o["northing"].to_numpy() - T[1])) < 0.01
    # a result with no grid block: --crs gives it; the wrong grid is refused
    d = json.loads(r.read_text())
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps({k: v for k, v in d.items() if k != "grid"}))
    assert main(["apply", str(s), "--calibration", str(bare), "--out", str(out)]) == 0
    capsys.readouterr()
    assert np.max(np.abs(pl.read_csv(out)["easting"].to_numpy() - T[0])) > 1.0
    assert main(["apply", str(s), "--calibration", str(bare), "--crs", "3413", "--out", str(out)]) == 0
    capsys.readouterr()
    assert np.max(np.abs(pl.read_csv(out)["easting"].to_numpy() - T[0])) < 0.01
    assert main(["apply", str(s), "--calibration", str(r), "--crs", "32631"]) == 2
    assert "made in grid EPSG:3413, not EPSG:32631" in capsys.readouterr().err
    v = tmp_path / "v.json"
    rep = tmp_path / "rep.html"
    main(["verify", str(s), "--calibration", str(r), "--json", str(v), "--report", str(rep)])
    text = capsys.readouterr().out
    assert "grid EPSG:3413" in text
    assert np.allclose(json.loads(v.read_text())["transponder_n"], T)
    assert json.loads(v.read_text())["grid"]["crs"] == "EPSG:3413"
    page = rep.read_text(encoding="utf-8")
    assert "are in true metres, in the local tangent plane about the survey centre" in page
    assert "Each course and offset d is in true metres" in page and "grid is EPSG:3413" in page
    # report: the result's grid, or --crs with --survey for a result without one
    rep2 = tmp_path / "rep2.html"
    assert main(["report", str(bare), "--survey", str(s), "--crs", "3413", "--out", str(rep2)]) == 0
    capsys.readouterr()
    assert "grid is EPSG:3413" in rep2.read_text(encoding="utf-8")
    assert main(["report", str(bare), "--crs", "3413", "--out", str(rep2)]) == 2
    assert "give --survey SURVEY too" in capsys.readouterr().err


def test_verify_spin_in_a_grid_centre_back_in_the_grid():
    """A spin over the transponder at 84.5 N: its radii and offsets are true metres (as in
    the plane), its centre is back in the grid, near the transponder's grid position."""
    from usblcal.simulate.survey import spin
    from usblcal.verify import VerifyThresholds, verify
    sc = Scenario(lines=[spin(fixes_per_heading=40)], noise=dataclasses.replace(NOISE_FREE, sigma_range_m=0.05),
                  transponder_n=(0.0, 0.0, -297.09), misalignment_deg=MIS, lever_arm_b=LEVER)
    sim = survey_in_grid(simulate_survey(sc, np.random.default_rng(3)), 3413, 84.5, 10.0)
    T = np.asarray(sim.truth["transponder_grid"])
    cal = Calibration(misalignment_deg=MIS, transponder_n=tuple(T), lever_arm_b=LEVER).with_grid(3413, sim.survey)
    res = verify(sim.survey, cal, VerifyThresholds())
    cal_p, plane = cal.in_plane(sim.survey)
    ref = verify(plane, cal_p, VerifyThresholds())
    spin_checks = [c for c in res.checks if c.check.startswith("spin")]
    assert spin_checks and res.passed
    for c, r in zip(res.checks, ref.checks):
        assert c.measured == pytest.approx(r.measured, rel=1e-9)
        if "centre_e_n" in c.detail:
            assert np.hypot(*(np.subtract(c.detail["centre_e_n"], T[:2]))) < 0.05
            assert np.hypot(*(np.subtract(r.detail["centre_e_n"], cal_p.transponder_n[:2]))) < 0.05   # the plane's
            assert np.hypot(*(np.subtract(r.detail["centre_e_n"], T[:2]))) > 1000.0
