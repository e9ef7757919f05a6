"""Alignment and geometry: gaps, interpolation on the rotation, projection, convergence, line split."""

import numpy as np
import polars as pl
import pytest

from usblcal.align import (LineSplit, ProjectionSpec, bracket, interp_attitude, interp_heading, line_table,
                           make_projector, plot_lines, split_lines, utm_epsg, windows_lines)
from usblcal.frames import attitude2C_nb


def test_bracket_reasons():
    ts = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    ok, why = bracket(ts, np.array([-0.5, 0.5, 1.0, 5.0, 10.5, 11.0, 12.0]), max_gap=2.0)
    assert why.tolist() == [1, 0, 0, 2, 0, 0, 1]
    assert ok.tolist() == [False, True, True, False, True, True, False]


def test_heading_interpolated_through_north():
    h = interp_heading(np.array([0.0, 1.0]), np.array([359.0, 1.0]), np.array([0.25, 0.5, 0.75]))
    np.testing.assert_allclose(h, [359.5, 0.0, 0.5], atol=1e-9)


def test_attitude_interpolated_on_the_rotation():
    # across north: per-Euler interpolation would give heading 180 at the midpoint
    hh, pp, rr = interp_attitude(np.array([0.0, 1.0]), np.array([350.0, 10.0]), np.array([2.0, 2.0]),
                                 np.array([-1.0, -1.0]), np.array([0.5]))
    assert abs(((hh[0] + 180) % 360) - 180) < 0.05 and pp[0] == pytest.approx(2.0, abs=0.01)
    # the midpoint is the geodesic midpoint of the two rotations
    C0, C1 = attitude2C_nb(350.0, 2.0, -1.0), attitude2C_nb(10.0, 2.0, -1.0)
    Cm = attitude2C_nb(hh[0], pp[0], rr[0])
    ang = lambda A, B: np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))
    assert ang(C0, Cm) == pytest.approx(ang(Cm, C1), abs=1e-9)
    assert ang(C0, Cm) + ang(Cm, C1) == pytest.approx(ang(C0, C1), abs=1e-9)
    # roll through zero with heading absent: levelling rotation only
    _, p2, r2 = interp_attitude(np.array([0.0, 1.0]), None, np.array([0.0, 0.0]), np.array([-2.0, 2.0]),
                                np.array([0.5]))
    assert r2[0] == pytest.approx(0.0, abs=1e-12) and p2[0] == pytest.approx(0.0, abs=1e-12)


def test_convergence_sign_against_projected_meridian():
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    lat, lon = np.array([22.5]), np.array([120.0])
    conv = proj.convergence(lat, lon)[0]
    assert conv == pytest.approx(-0.3827, abs=1e-3)          # about a third of a degree at the seed's site
    e0, n0 = proj.forward(lat, lon)
    e1, n1 = proj.forward(lat + 1e-4, lon)
    az_true_north = np.degrees(np.arctan2(e1 - e0, n1 - n0))[0]   # grid azimuth of true north
    # a vessel heading true north has grid heading = azimuth of true north = true - convergence
    assert proj.grid_heading(np.array([0.0]), lat, lon)[0] == pytest.approx(az_true_north, abs=1e-5)
    assert proj.grid_heading(np.array([90.0]), lat, lon)[0] == pytest.approx(90.0 + az_true_north, abs=1e-5)


def test_projections():
    lat, lon = np.array([22.5, 22.51]), np.array([120.0, 120.01])
    assert utm_epsg(22.5, 120.0) == 32651 and utm_epsg(-33.0, -70.5) == 32719
    p = make_projector(ProjectionSpec("utm"), lat, lon)
    assert "32651" in p.description
    loc = make_projector(ProjectionSpec("local-tm", origin=(22.5, 120.0)), lat, lon)
    e, n = loc.forward(np.array([22.5]), np.array([120.0]))
    assert abs(e[0]) < 1e-6 and abs(n[0]) < 1e-6
    assert loc.convergence(np.array([22.5]), np.array([120.0]))[0] == pytest.approx(0.0, abs=1e-9)
    back = loc.inverse(*loc.forward(lat, lon))
    np.testing.assert_allclose(np.array(back), np.array([lat, lon]), atol=1e-10)
    with pytest.raises(ValueError, match="not a projected"):
        make_projector(ProjectionSpec("epsg", epsg=4326), lat, lon)


def _track():
    """Two straight passes over (0, 0) joined by a turn, 1 Hz."""
    t1 = np.arange(0, 300.0)
    a = np.column_stack([np.full(t1.size, 5.0), -300 + 2.0 * t1])                 # north, 5 m east of T
    ang = np.linspace(0, np.pi, 60)
    turn = np.column_stack([5.0 + 30 - 30 * np.cos(ang), 300 + 30 * np.sin(ang)])  # semicircle
    b = np.column_stack([np.full(t1.size, 65.0), 300 - 2.0 * t1])                  # south, 65 m east
    p = np.vstack([a, turn, b])
    t = np.arange(p.shape[0], dtype=float)
    return t, p


def test_auto_split_finds_straight_runs_over_the_transponder():
    t, p = _track()
    lab = split_lines(t, p, np.array([0.0, 0.0]), LineSplit(window=6.0, min_length=100.0, max_offset=100.0))
    assert set(lab[:280]) == {"L1"} and set(lab[310:350]) == {""} and set(lab[380:640]) == {"L2"}
    # the second pass is 65 m off: refused when the offset limit is 50 m (half a 100 m depth)
    lab2 = split_lines(t, p, np.array([0.0, 0.0]), LineSplit(window=6.0, min_length=100.0), depth=-100.0)
    assert set(lab2) == {"L1", ""}
    tab = line_table(t, p, lab, np.array([0.0, 0.0]))
    assert tab.get_column("line").to_list() == ["L1", "L2"]
    np.testing.assert_allclose(tab.get_column("course").to_list(), [0.0, 180.0], atol=0.01)  # a few turn fixes at the ends
    np.testing.assert_allclose(tab.get_column("offset").to_list(), [5.0, -65.0], atol=0.1)


def test_manual_windows_and_plot(tmp_path):
    t, p = _track()
    w = pl.DataFrame({"line": ["N", "S"], "start": [10.0, 400.0], "end": [200.0, 500.0]})
    lab = windows_lines(t, w)
    assert (lab == "N").sum() == 191 and (lab == "S").sum() == 101 and lab[5] == ""
    with pytest.raises(ValueError, match="overlaps"):
        windows_lines(t, pl.DataFrame({"line": ["a", "b"], "start": [0.0, 50.0], "end": [100.0, 150.0]}))
    out = plot_lines(tmp_path / "split.png", p, lab, np.array([0.0, 0.0]))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
