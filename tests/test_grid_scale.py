"""The grid is not the world (issue 23, section 6): a survey whose positions are in a map grid
(scale factor not 1, convergence not 0) is fitted in true metres about the survey, and its
transponder comes back in the grid; the survey's centre longitude is a circular mean.

Truths: the simulated survey's truth is true metres (``usblcal.simulate.grid``); the local
plane is checked against pyproj's geodesic distances and azimuths (``pyproj.Geod``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pyproj
import pytest
from grid_places import LEVER, MIS, PLACES

from usblcal.align.grid import SurveyGrid, survey_centre
from usblcal.align.project import ProjectionSpec, make_projector
from usblcal.api import calibrate
from usblcal.simulate.grid import survey_in_grid
from usblcal.simulate.survey import NOISE_FREE, LinePlan, Scenario, simulate_survey


def _lines():
    courses = (358.5, 180.0, 90.0, 270.0, 45.0, 225.0, 135.0, 315.0)
    offsets = (8.67, 3.71, 13.03, -7.56, 5.38, 5.33, 4.25, 16.99)
    return [LinePlan(f"L{i + 1}", c, d, half_length_m=300.0, wander_m=4.0, crab_deg=2.0 if i % 2 == 0 else -1.5)
            for i, (c, d) in enumerate(zip(courses, offsets))]


def _survey(epsg: int, lat: float, lon: float, seed: int = 1):
    sc = Scenario(lines=_lines(), noise=NOISE_FREE, transponder_n=(500.0, -300.0, -297.09), misalignment_deg=MIS,
                  lever_arm_b=LEVER)
    return survey_in_grid(simulate_survey(sc, np.random.default_rng(seed)), epsg, lat, lon)


def test_survey_centre_is_a_circular_mean():
    lat, lon = survey_centre(np.array([-10.0, -10.2]), np.array([179.9, -179.94]))
    assert lat == pytest.approx(-10.1)
    assert abs(lon) == pytest.approx(179.98, abs=1e-9)
    assert survey_centre(np.array([1.0, np.nan]), np.array([2.0, np.nan])) == pytest.approx((1.0, 2.0))
    with pytest.raises(ValueError, match="no finite position"):
        survey_centre(np.array([np.nan]), np.array([np.nan]))


def test_projection_across_the_antimeridian_picks_the_zone_and_centre():
    """The old arithmetic mean of 179.95 and -179.99 is about 0: zone 31S, a local TM at 0.03
    deg. The circular mean is 179.98: zone 60S, the local TM there."""
    lat = np.array([-10.0, -10.01, -10.02])
    lon = np.array([179.95, -179.99, 179.98])
    utm = make_projector(ProjectionSpec("utm"), lat, lon)
    assert utm.crs.to_epsg() == 32760
    tm = make_projector(ProjectionSpec("local-tm"), lat, lon)
    e0, _ = tm.forward(np.array([-10.01]), np.array([179.98]))       # the central meridian: easting 0
    assert abs(float(e0[0])) < 1e-3
    e, n = tm.forward(lat, lon)
    assert np.all(np.abs(e) < 5000.0) and np.all(np.abs(n) < 5000.0)      # metres from the survey, not 20,000 km


@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_plane_is_true_metres_and_true_north(name, epsg, lat, lon):
    """Distances in the plane are geodesic distances (within 1e-6 relative), and a short
    segment's direction at the centre is its true azimuth; a grid heading along a grid
    segment turns into the plane direction of that segment."""
    grid = SurveyGrid.at(epsg, lat, lon)
    geod = pyproj.Geod(ellps="WGS84")
    to_geo = pyproj.Transformer.from_crs(grid.plane, "EPSG:4326", always_xy=True)
    rng = np.random.default_rng(3)
    p = rng.uniform(-800.0, 800.0, (20, 2))
    lo, la = to_geo.transform(p[:, 0], p[:, 1])
    az, _, dist = geod.inv(lo[:-1], la[:-1], lo[1:], la[1:])
    d_plane = np.hypot(*(p[1:] - p[:-1]).T)
    assert np.allclose(d_plane, dist, rtol=1e-6)
    lo2, la2 = to_geo.transform(np.array([0.0, 30.0]), np.array([0.0, 40.0]))
    az0, _, _ = geod.inv(lo2[0], la2[0], lo2[1], la2[1])
    assert math.degrees(math.atan2(30.0, 40.0)) == pytest.approx(az0 % 360.0, abs=1e-5)
    # a grid segment, its grid heading, and the same segment in the plane
    g0 = np.array(grid.centre_grid) + np.array([200.0, -100.0])
    g1 = g0 + np.array([3.0, 4.0])
    h_grid = math.degrees(math.atan2(3.0, 4.0))
    q0, q1 = grid.to_plane(g0), grid.to_plane(g1)
    h_plane = math.degrees(math.atan2(*(q1 - q0)[:2]))
    assert float(grid.heading_to_plane(np.array([h_grid]), np.array([g0]))[0]) == pytest.approx(h_plane % 360.0,
                                                                                                 abs=2e-4)
    assert np.allclose(grid.to_grid(grid.to_plane(g0)), g0, atol=1e-6)


@pytest.mark.parametrize("method", ["line", "lsq"])
@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_noise_free_recovery_in_a_grid(name, epsg, lat, lon, method):
    """Noise-free: the angles within 1e-3 deg of the truth, DRMS after under 0.02 m (true
    metres), the transponder back in the grid within 1 cm (least squares solves it)."""
    sim = _survey(epsg, lat, lon)
    T = np.array(sim.truth["transponder_grid"])
    start = T + (np.array([2.0, -1.5, 0.5]) if method == "lsq" else 0.0)
    run = calibrate(sim.survey, start, LEVER, method=method, crs=epsg)
    assert np.allclose(run.calibration.misalignment_deg, MIS, atol=1e-3)
    assert run.after.drms_m < 0.02
    assert np.allclose(run.calibration.transponder_n, T, atol=0.01)
    assert np.allclose(run.result.transponder_n, T, atol=0.01)
    d = run.to_dict()
    assert d["grid"]["crs"] == f"EPSG:{epsg}" and "tangent plane" in d["grid"]["worked_in"]
    assert d["grid"]["scale_factor"] == pytest.approx(sim.truth["grid"]["scale_factor"], rel=1e-4)
    if method == "lsq":
        assert d["parameters"]["transponder_e_m"] == pytest.approx(T[0], abs=0.01)
        assert d["parameters"]["transponder_n_m"] == pytest.approx(T[1], abs=0.01)


def test_the_issues_before_figures_are_fixed():
    """EPSG:3413 at 84.5 N (k 0.972): taking the grid as true metres gives DRMS after near
    4.8 m and gamma off by over 0.01 deg; with the grid known, noise level."""
    sim = _survey(3413, 84.5, 10.0)
    T = sim.truth["transponder_grid"]
    assert sim.truth["grid"]["scale_factor"] == pytest.approx(0.9721, abs=1e-4)
    for method in ("line", "lsq"):
        old = calibrate(sim.survey, T, LEVER, method=method)
        assert old.after.drms_m > 4.0
        assert abs(old.calibration.gamma_deg - MIS[2]) > 0.01
        new = calibrate(sim.survey, T, LEVER, method=method, crs=3413)
        assert new.after.drms_m < 0.02 and abs(new.calibration.gamma_deg - MIS[2]) < 1e-3
    # a UTM zone's edge (k 1.0008): 0.13 m DRMS after taken as true metres, noise level now
    sim = _survey(32651, 22.5, 120.03)
    T = sim.truth["transponder_grid"]
    assert calibrate(sim.survey, T, LEVER).after.drms_m > 0.1
    assert calibrate(sim.survey, T, LEVER, crs="EPSG:32651").after.drms_m < 0.02


def test_covariance_comes_back_through_the_grid():
    """The least squares' transponder covariance in the grid is J C J^T: its horizontal
    sigmas are k times those in true metres (the rotation keeps their sum of squares)."""
    sc = Scenario(lines=_lines(), transponder_n=(0.0, 0.0, -297.09), misalignment_deg=MIS, lever_arm_b=LEVER)
    sim = survey_in_grid(simulate_survey(sc, np.random.default_rng(5)), 3413, 84.5, 10.0)
    T = sim.truth["transponder_grid"]
    run = calibrate(sim.survey, T, LEVER, method="lsq", crs=3413)
    plane = calibrate(run.grid.survey_to_plane(sim.survey), run.grid.to_plane(T), LEVER, method="lsq")
    k = run.grid.scale_factor
    names = list(run.calibration.parameter_names)
    i = [names.index("transponder_e_m"), names.index("transponder_n_m")]
    C_g, C_p = run.calibration.covariance[np.ix_(i, i)], plane.calibration.covariance[np.ix_(i, i)]
    assert np.trace(C_g) == pytest.approx(k ** 2 * np.trace(C_p), rel=1e-3)
    assert np.allclose(run.calibration.misalignment_deg, plane.calibration.misalignment_deg, atol=1e-9)


def test_bad_crs_is_refused_with_its_name():
    sim = _survey(3413, 84.5, 10.0)
    T = sim.truth["transponder_grid"]
    with pytest.raises(ValueError, match="not a projected CRS"):
        calibrate(sim.survey, T, LEVER, crs=4326)
    with pytest.raises(ValueError, match="not a known CRS"):
        calibrate(sim.survey, T, LEVER, crs="EPSG:999999")


def test_cli_calibrate_crs_works_in_true_metres(tmp_path, capsys):
    from usblcal.cli import main
    from usblcal.read.survey import write_survey
    sim = _survey(3413, 84.5, 10.0)
    T = sim.truth["transponder_grid"]
    write_survey(sim.survey, tmp_path / "s.csv")
    out = tmp_path / "r.json"
    args = ["calibrate", str(tmp_path / "s.csv"), "--transponder", ",".join(f"{v:.4f}" for v in T),
            "--lever-arm", ",".join(str(v) for v in LEVER), "--crs", "3413", "--heading-reference", "grid",
            "--json", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "grid EPSG:3413: point scale factor 0.97" in text and "true metres" in text
    assert "courses and d are in the local plane: true metres, clockwise from true north" in text
    import re
    # the fixes' form check fits in true metres too (4.74 m RMS when it fitted the grid as metres)
    assert re.search(r"^raw +0\.00\d +0\.000 ", text, re.M), text
    d = json.loads(out.read_text())
    assert d["grid"]["crs"] == "EPSG:3413"
    assert d["positioning"]["after"]["drms_m"] < 0.02
    assert abs(d["calibration"]["misalignment_deg"][2] - MIS[2]) < 1e-3
    assert np.allclose(d["calibration"]["transponder_n"], T, atol=0.01)
    from usblcal._result import read_result
    assert read_result(out)["grid"]["scale_factor"] == pytest.approx(0.9721, abs=1e-4)


def test_true_headings_with_crs_turn_through_the_grid(tmp_path, capsys):
    """--heading-reference true with --crs: true headings become grid headings (the existing
    step), then plane headings; noise-free recovery at 84.5 N, where the convergence is 55 deg."""
    import dataclasses

    from usblcal.align.project import Projector
    from usblcal.cli import main
    from usblcal.read.survey import write_survey
    sim = _survey(3413, 84.5, 10.0)
    s, T = sim.survey, sim.truth["transponder_grid"]
    proj = Projector(pyproj.CRS.from_epsg(3413), "EPSG:3413")
    lat, lon = proj.inverse(s.p_n[:, 0], s.p_n[:, 1])
    true = np.mod(s.heading + proj.convergence(lat, lon), 360.0)
    write_survey(dataclasses.replace(s, heading=true), tmp_path / "t.csv")
    out = tmp_path / "r.json"
    assert main(["calibrate", str(tmp_path / "t.csv"), "--transponder", ",".join(f"{v:.4f}" for v in T),
                 "--lever-arm", ",".join(str(v) for v in LEVER), "--crs", "3413", "--heading-reference", "true",
                 "--json", str(out)]) == 0
    capsys.readouterr()
    d = json.loads(out.read_text())
    assert np.allclose(d["calibration"]["misalignment_deg"], MIS, atol=1e-3)
    assert d["positioning"]["after"]["drms_m"] < 0.02


@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_position_fixes_in_a_grid_go_to_the_plane_first(name, epsg, lat, lon, tmp_path):
    """--fixes position in a grid: the navigation software's transponder positions are grid
    positions (true positions projected). Taken to the plane with the antenna before they
    are made fixes again, they give back the true raw fixes (within 1e-6 m), and the
    calibration its truth; formed in the grid (the old way), the fixes carry the grid's k."""
    import polars as pl

    from usblcal.frames import attitude2C_nb, georeference
    from usblcal.read.survey import read_survey, write_survey
    sim = _survey(epsg, lat, lon)
    s, T = sim.survey, np.asarray(sim.truth["transponder_grid"])
    made = SurveyGrid.at(epsg, lat, lon)            # the plane the simulation was made in
    plane = made.survey_to_plane(s)
    T_i = made.to_grid(georeference(plane.p_n, attitude2C_nb(plane.heading, plane.pitch, plane.roll), s.r_t,
                                    LEVER))          # an uncorrected system: no alignment applied
    write_survey(s, tmp_path / "raw.csv")
    df = pl.read_csv(tmp_path / "raw.csv").drop(["x", "y", "z"]).with_columns(
        pl.Series("fix_easting", T_i[:, 0]), pl.Series("fix_northing", T_i[:, 1]), pl.Series("fix_height", T_i[:, 2]))
    df.write_csv(tmp_path / "pos.csv")
    pos = read_survey(tmp_path / "pos.csv", fixes="position", position_lever_arm_b=LEVER)
    grid = SurveyGrid.about(epsg, pos.p_n[:, 0], pos.p_n[:, 1])
    back = grid.survey_to_plane(pos)
    assert np.max(np.abs(back.r_t - s.r_t)) < 1e-6
    if name == "84N":
        assert np.max(np.abs(pos.r_t - s.r_t)) > 1.0          # formed in the grid: 2.8 % of each reach
    run = calibrate(pos, T, LEVER, crs=epsg)
    assert np.allclose(run.calibration.misalignment_deg, MIS, atol=1e-3)
    assert run.after.drms_m < 0.02
