"""Box-in with a ping table in a map grid (issue 23, section 6): the pings go to true metres
about the survey, the transponders come back in the grid with their covariance.

Truths: the simulated pings are true metres (``usblcal.simulate.pings_in_grid`` writes them
as the grid holds them; its transponders' grid positions are pyproj's projection of the
truth)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from grid_places import PLACES

from usblcal.correct.soundspeed import ConstantSpeed
from usblcal.estimate.boxin import BoxIn
from usblcal.simulate.grid import pings_in_grid
from usblcal.simulate.pings import PingScenario, PingTransponder, simulate_pings

SPEED = 1490.0
LEVER = (1.5, -2.0, -6.0)


def _pings(epsg: int, lat: float, lon: float, depth: float = 300.0, seed: int = 3):
    radii = (0.0, depth, 2.0 * depth) if depth < 1000.0 else (0.0, 2000.0, 4000.0)
    sc = PingScenario([PingTransponder("B1", (100.0, -50.0, -depth), 0.008)], radii_m=radii, pings_per_circle=36,
                      lever_arm_b=LEVER)
    sim = simulate_pings(sc, None, np.random.default_rng(seed), model=ConstantSpeed(SPEED))
    return pings_in_grid(sim, epsg, lat, lon)


def _fit(sim, **kw):
    return BoxIn(sound_model="constant", speed_mps=SPEED, solve_travel_time_bias=True).fit(sim.pings, None, LEVER, **kw)


@pytest.mark.parametrize("depth", [300.0, 4000.0])
@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_noise_free_boxin_in_a_grid(name, epsg, lat, lon, depth):
    """Noise-free: the transponder back in the grid within 1 cm of its projected truth, the
    bias within 1e-7 s and the residual RMS under 0.1 mm (true metres)."""
    sim = _pings(epsg, lat, lon, depth)
    truth = sim.truth["transponders"][0]
    r = _fit(sim, crs=epsg).result_
    f = r.transponder("B1")
    assert np.max(np.abs(np.subtract(f.transponder_n, truth["transponder_n"]))) < 0.01
    assert abs(f.travel_time_bias_s - truth["travel_time_bias_s"]) < 1e-7
    assert r.rms_m < 1e-4
    assert r.grid["crs"] == f"EPSG:{epsg}" and "tangent plane" in r.grid["worked_in"]
    assert r.parameters["transponder_e_m"] == pytest.approx(f.transponder_n[0], abs=1e-9)


def test_grid_as_metres_is_wrong_and_crs_fixes_it():
    """EPSG:3413 at 84.5 N (k 0.972): the grid taken as metres misses the transponder by
    metres and leaves residuals of decimetres; with the grid known, under 1 cm and 0.1 mm."""
    sim = _pings(3413, 84.5, 10.0)
    T = np.asarray(sim.truth["transponders"][0]["transponder_n"])
    old = _fit(sim).result_
    assert np.linalg.norm(np.subtract(old.transponders[0].transponder_n, T)) > 1.0
    assert old.rms_m > 0.05
    new = _fit(sim, crs="EPSG:3413").result_
    assert np.linalg.norm(np.subtract(new.transponders[0].transponder_n, T)) < 0.01 and new.rms_m < 1e-4


def test_covariance_and_initial_position_in_the_grid():
    """The horizontal covariance in the grid is J C J^T of the plane's (its trace k^2 times
    it); sigma_n_m and the correlation follow it; a start given in the grid is used there."""
    sim = _pings(3413, 84.5, 10.0, seed=7)
    rng = np.random.default_rng(1)
    sim.pings.travel_time[:] += 2e-5 * rng.standard_normal(len(sim.pings))
    est = _fit(sim, crs=3413)
    grid = est.grid_
    plane = BoxIn(sound_model="constant", speed_mps=SPEED, solve_travel_time_bias=True).fit(grid.pings_to_plane(sim.pings), None, LEVER)
    names = list(est.result_.correlation_names)
    i = [names.index("transponder_e_m"), names.index("transponder_n_m")]
    C_g, C_p = est.covariance_[np.ix_(i, i)], plane.covariance_[np.ix_(i, i)]
    k = grid.scale_factor
    assert np.trace(C_g) == pytest.approx(k ** 2 * np.trace(C_p), rel=1e-3)
    f = est.result_.transponders[0]
    assert f.sigma_n_m[0] == pytest.approx(np.sqrt(C_g[0, 0]), rel=1e-12)
    assert f.sigma_n_m[2] == pytest.approx(plane.result_.transponders[0].sigma_n_m[2], rel=1e-6)
    assert abs(est.result_.correlation[i[0], i[1]]) <= 1.0
    T = sim.truth["transponders"][0]["transponder_n"]
    started = BoxIn(sound_model="constant", speed_mps=SPEED, solve_travel_time_bias=True, initial_n={"B1": T}).fit(
        sim.pings, None, LEVER, crs=3413)
    assert np.allclose(started.result_.transponders[0].transponder_n, f.transponder_n, atol=1e-4)
    assert started.initial_n["B1"] == tuple(T)       # the estimator's setting is left as given


def test_cli_boxin_crs(tmp_path, capsys):
    from usblcal.cli import main
    from usblcal.read.pings import write_pings
    sim = _pings(32651, 22.5, 120.03)
    pings = write_pings(sim.pings, tmp_path / "pings.csv")
    out = tmp_path / "b.json"
    args = ["boxin", str(pings), "--model", "constant", "--sound-speed", str(SPEED), "--lever-arm", "1.5,-2,-6",
            "--turnaround", "--json", str(out)]
    assert main([*args, "--crs", "32651"]) == 0
    text = capsys.readouterr().out
    assert "grid EPSG:32651: point scale factor 1.000" in text and "transponders back in EPSG:32651" in text
    d = json.loads(out.read_text())
    T = sim.truth["transponders"][0]["transponder_n"]
    assert np.max(np.abs(np.subtract(d["transponder_n"], T))) < 0.01
    assert d["grid"]["crs"] == "EPSG:32651"
    assert d["grid"]["scale_factor"] == pytest.approx(sim.truth["grid"]["scale_factor"], abs=1e-4)
    assert main(args) == 0                     # the grid taken as metres: k - 1 = 7.8e-4 of 600 m
    capsys.readouterr()
    assert "grid" not in json.loads(out.read_text())
    assert main([*args, "--crs", "4326"]) == 2                # a geographic CRS is no map grid
    assert "not a projected CRS" in capsys.readouterr().err


@pytest.mark.parametrize("name, epsg, lat, lon", PLACES)
def test_pings_in_grid_are_geodesic_true_metres(name, epsg, lat, lon):
    """The grid's pings, taken back to latitude and longitude, are the simulated horizontal
    distances from the transponder on the ellipsoid (pyproj.Geod, within 1e-6 relative)."""
    import pyproj
    sim = _pings(epsg, lat, lon, 4000.0)
    true = simulate_pings(PingScenario([PingTransponder("B1", (100.0, -50.0, -4000.0), 0.008)],
                                       radii_m=(0.0, 2000.0, 4000.0), pings_per_circle=36, lever_arm_b=LEVER),
                          None, np.random.default_rng(3), model=ConstantSpeed(SPEED)).pings
    to_geo = pyproj.Transformer.from_crs(f"EPSG:{epsg}", pyproj.CRS.from_epsg(epsg).geodetic_crs, always_xy=True)
    T = sim.truth["transponders"][0]["transponder_n"]
    lo_t, la_t = to_geo.transform(T[0], T[1])
    lo, la = to_geo.transform(sim.pings.p_tx[:, 0], sim.pings.p_tx[:, 1])
    _, _, dist = pyproj.Geod(ellps="WGS84").inv(np.full(lo.shape, lo_t), np.full(la.shape, la_t), lo, la)
    d_true = np.hypot(true.p_tx[:, 0] - 100.0, true.p_tx[:, 1] + 50.0)
    far = d_true > 100.0
    assert np.allclose(dist[far], d_true[far], rtol=1e-6)


def test_two_transponders_in_a_grid_each_back_with_its_covariance():
    """Two transponders 3 km apart at a UTM zone's edge: each comes back in the grid within
    1 cm, and each one's horizontal covariance is turned by the map's Jacobian at it."""
    sc = PingScenario([PingTransponder("A", (-1500.0, 0.0, -300.0), 0.008),
                       PingTransponder("B", (1500.0, 200.0, -500.0), 0.006)], radii_m=(0.0, 300.0, 600.0),
                      pings_per_circle=30, lever_arm_b=LEVER)
    sim = simulate_pings(sc, None, np.random.default_rng(2), model=ConstantSpeed(SPEED))
    rng = np.random.default_rng(4)
    sim.pings.travel_time[:] += 2e-5 * rng.standard_normal(len(sim.pings))
    sim = pings_in_grid(sim, 32651, 22.5, 120.03)
    est = _fit(sim, crs=32651)
    plane = BoxIn(sound_model="constant", speed_mps=SPEED, solve_travel_time_bias=True).fit(est.grid_.pings_to_plane(sim.pings), None,
                                                                        LEVER)
    names = list(est.result_.correlation_names)
    for t in sim.truth["transponders"]:
        f = est.result_.transponder(t["id"])
        assert np.max(np.abs(np.subtract(f.transponder_n, t["transponder_n"]))) < 0.01
        i = [names.index(f"transponder_e_m[{t['id']}]"), names.index(f"transponder_n_m[{t['id']}]")]
        J = est.grid_.jacobian(plane.result_.transponder(t["id"]).transponder_n)
        C_p = plane.covariance_[np.ix_(i, i)]
        assert np.allclose(est.covariance_[np.ix_(i, i)], J @ C_p @ J.T, rtol=1e-6, atol=1e-12)
        assert est.result_.parameters[f"transponder_e_m[{t['id']}]"] == pytest.approx(f.transponder_n[0], abs=1e-9)
