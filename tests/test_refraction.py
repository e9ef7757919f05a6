"""The sound-speed-aware fix model (correct/refraction.py) against independent truths, its
derivatives, its inverse, the line method with a profile, the geometry checks and the CLI."""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from usblcal.cli import main
from usblcal.correct.refraction import (FixModel, GeometryLimits, geometry_check, predict_fixes, straight_line_fixes)
from usblcal.estimate.line import LineMethodEstimator
from usblcal.frames import attitude2C_nb, misalignment2C_bt, predict_fix
from usblcal.read.svp import SoundSpeedProfile
from usblcal.simulate import NOISE_FREE, LinePlan, Scenario, chen2013_trial, simulate_survey

#: three and more layers, gradients of both signs: a mixed layer, a thermocline, a minimum, a rise
LAYERED = SoundSpeedProfile(np.array([0.0, 25.0, 70.0, 140.0, 210.0, 330.0]),
                            np.array([1541.0, 1539.0, 1503.0, 1492.0, 1499.0, 1504.0]))
LINEAR = SoundSpeedProfile(np.array([0.0, 297.09]), np.array([1540.0, 1500.0]))
MIS = (0.9908, 5.6575, 1.9697)

VARIANTS = [dict(), dict(array_sound_speed_mps=1528.0), dict(usbl_sound_speed_mps=1510.0),
            dict(array_assumed_speed_mps=1533.0, array_sound_speed_mps=1536.0), dict(raytraced=True),
            dict(raytraced=True, array_sound_speed_mps=1530.0), dict(raytraced=True, usbl_sound_speed_mps=1512.0)]


def _random_geometry(n=40, seed=0, reach=900.0):
    rng = np.random.default_rng(seed)
    T = np.array([1000.0, 2000.0, -300.0])
    P = np.column_stack([T[0] + rng.uniform(-reach, reach, n), T[1] + rng.uniform(-reach, reach, n), rng.uniform(-6, -3, n)])
    C_nb = attitude2C_nb(rng.uniform(0, 360, n), rng.uniform(-4, 4, n), rng.uniform(-5, 5, n))
    return T, P, C_nb


# ---- the ray model against numerical integration of the ray equations -----------------------

def _ode_ray(profile, direction_xz, z_a, z_b):
    """Integrate the 2-D ray equations from depth z_a down to z_b with depth as the parameter
    (ds = dz / (c zeta)): dx/dz = xi / zeta, dxi/dz = 0, dzeta/dz = -c_z / (c^3 zeta),
    dt/dz = 1 / (c^2 zeta), with slowness components (xi, zeta) = (sin, cos) / c, z down;
    one solve per layer between sample depths (the gradient jumps there). Returns x, t at z_b."""
    zs, cs = profile.depth_m, profile.speed_mps
    c0 = float(profile.speed_at(z_a))
    y = np.array([0.0, direction_xz[0] / c0, direction_xz[1] / c0, 0.0])
    knots = [z_a] + [z for z in zs if z_a < z < z_b] + [z_b]
    for top, bottom in zip(knots[:-1], knots[1:]):
        k = int(np.clip(np.searchsorted(zs, top, side="right") - 1, 0, len(zs) - 2))
        g = (cs[k + 1] - cs[k]) / (zs[k + 1] - zs[k]) if zs[0] <= top < zs[-1] else 0.0
        c_top = float(profile.speed_at(top))

        def rhs(z, y, g=g, c_top=c_top, top=top):
            c = c_top + g * (z - top)
            return [y[1] / y[2], 0.0, -g / (c ** 3 * y[2]), 1.0 / (c * c * y[2])]
        y = solve_ivp(rhs, (top, bottom), y, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    return y[0], y[3]


def test_fix_model_agrees_with_integrated_ray_equations_at_300m_and_1000m():
    T = np.array([0.0, 0.0, -300.0])
    rng = np.random.default_rng(4)
    az = rng.uniform(0, 2 * np.pi, 4)
    X = np.array([1000.0, 1000.0, 600.0, 250.0])
    P = np.column_stack([-X * np.sin(az), -X * np.cos(az), np.full(4, -4.0)])
    C_nb = attitude2C_nb(rng.uniform(0, 360, 4), rng.uniform(-3, 3, 4), rng.uniform(-4, 4, 4))
    model = FixModel(LAYERED)
    pred = predict_fixes(model, T, P, C_nb, MIS)
    assert pred.ok.all()
    # what the fix says: the launch direction (n, toward the transponder) and the travel time
    e = np.einsum("nij,nj->ni", C_nb @ misalignment2C_bt(*MIS), pred.r_t / np.linalg.norm(pred.r_t, axis=1)[:, None])
    # the system's speed: the harmonic mean between the depths, by quadrature
    slow = quad(lambda z: 1.0 / float(LAYERED.speed_at(z)), 4.0, 300.0, points=list(LAYERED.depth_m[1:-1]),
                epsabs=0.0, epsrel=1e-12)[0]
    tau = np.linalg.norm(pred.r_t, axis=1) * slow / 296.0
    for i in range(4):
        eh = np.hypot(e[i, 0], e[i, 1])
        x, t = _ode_ray(LAYERED, (eh, -e[i, 2]), 4.0, 300.0)
        # where the ray launched along the fix's direction meets the transponder's depth, and
        # how far it is along the ray from there to where the fix's range ends
        along = float(LAYERED.speed_at(300.0)) * (t - tau[i])
        assert math.hypot(x - X[i], along) < 1e-6, (i, x - X[i], along)


# ---- limits and physics ----------------------------------------------------------------------

def test_uniform_water_gives_the_straight_line_fix():
    T, P, C_nb = _random_geometry()
    model = FixModel(SoundSpeedProfile(np.array([0.0, 500.0]), np.array([1500.0, 1500.0])))
    pred = predict_fixes(model, T, P, C_nb, MIS)
    np.testing.assert_allclose(pred.r_t, predict_fix(T, P, C_nb, (0, 0, 0), misalignment2C_bt(*MIS)), atol=1e-8)


def test_raytraced_default_is_the_geometric_fix():
    T, P, C_nb = _random_geometry()
    pred = predict_fixes(FixModel(LAYERED, raytraced=True), T, P, C_nb, MIS)
    np.testing.assert_allclose(pred.r_t, predict_fix(T, P, C_nb, (0, 0, 0), misalignment2C_bt(*MIS)), atol=1e-9)


def test_ray_bending_makes_far_fixes_shallower_and_farther():
    T, P, C_nb = _random_geometry(reach=800.0)
    C_nb = attitude2C_nb(np.zeros(len(P)), np.zeros(len(P)), np.zeros(len(P)))
    pred = predict_fixes(FixModel(LINEAR), T, P, C_nb)
    d = T - P
    far = np.hypot(d[:, 0], d[:, 1]) > 300
    # speed falls with depth: the ray arrives flatter than the straight line
    dep_ray = -pred.r_t[far, 2] / np.hypot(pred.r_t[far, 0], pred.r_t[far, 1])
    dep_line = -d[far, 2] / np.hypot(d[far, 0], d[far, 1])
    assert np.all(dep_ray < dep_line)
    # the azimuth is the geometric one
    np.testing.assert_allclose(np.arctan2(pred.r_t[:, 1], pred.r_t[:, 0]), np.arctan2(d[:, 1], d[:, 0]), atol=1e-12)


def test_level_array_measures_assumed_speed_times_ray_parameter():
    """A level array: the baseline cosines are c_s p u_h whatever the true face speed (Snell at the
    face and the phase-to-cosine scaling cancel)."""
    T, P, _ = _random_geometry(reach=500.0)
    C_nb = attitude2C_nb(np.zeros(len(P)), np.zeros(len(P)), np.zeros(len(P)))
    for c_f in (1520.0, 1541.0, 1560.0):
        pred = predict_fixes(FixModel(LAYERED, array_sound_speed_mps=c_f, array_assumed_speed_mps=1535.0), T, P, C_nb)
        assert pred.ok.all()
        m = pred.r_t / np.linalg.norm(pred.r_t, axis=1)[:, None]
        d = T - P
        u_h = d[:, :2] / np.hypot(d[:, 0], d[:, 1])[:, None]
        np.testing.assert_allclose(m[:, :2], 1535.0 * pred.ray_parameter_s_per_m[:, None] * u_h, atol=1e-12)


def test_face_speed_scales_the_baseline_cosines():
    T, P, C_nb = _random_geometry()
    base = predict_fixes(FixModel(LAYERED, raytraced=True), T, P, C_nb, MIS).r_t
    k = 0.99
    c_a = LAYERED.speed_at(-P[:, 2])
    scaled = predict_fixes(FixModel(LAYERED, raytraced=True, array_sound_speed_mps=1540.0), T, P, C_nb, MIS).r_t
    u, v = base / np.linalg.norm(base, axis=1)[:, None], scaled / np.linalg.norm(scaled, axis=1)[:, None]
    k = c_a / 1540.0
    np.testing.assert_allclose(v[:, :2], k[:, None] * u[:, :2], atol=1e-13)
    np.testing.assert_allclose(np.linalg.norm(scaled, axis=1), np.linalg.norm(base, axis=1), atol=1e-9)
    assert np.all(np.sign(v[:, 2]) == np.sign(u[:, 2]))


def test_range_is_system_speed_times_travel_time():
    T, P, C_nb = _random_geometry()
    pred = predict_fixes(FixModel(LAYERED, usbl_sound_speed_mps=1500.0), T, P, C_nb, MIS)
    np.testing.assert_allclose(np.linalg.norm(pred.r_t, axis=1), 1500.0 * pred.travel_time_s, rtol=1e-14)


# ---- derivatives and the inverse -------------------------------------------------------------

@pytest.mark.parametrize("kw", VARIANTS, ids=lambda kw: ",".join(kw) or "default")
def test_derivatives_match_finite_differences(kw):
    T, P, C_nb = _random_geometry(n=30, seed=2)
    model = FixModel(LAYERED, tol_m=1e-12, **kw)
    pred = predict_fixes(model, T, P, C_nb, MIS, derivatives=True)
    assert pred.ok.all()
    TT = np.broadcast_to(T, P.shape)

    def f(which, h):
        T2, P2, m2, kw2 = TT.copy(), P.copy(), list(MIS), dict(kw)
        if which < 3:
            T2[:, which] += h
        elif which < 6:
            P2[:, which - 3] += h
        elif which < 9:
            m2[which - 6] += math.degrees(h)
        else:
            kw2["array_sound_speed_mps"] = kw2.get("array_sound_speed_mps", 1530.0) + h
        return predict_fixes(FixModel(LAYERED, tol_m=1e-12, **kw2), T2, P2, C_nb, m2).r_t

    for which in range(10):
        if which == 9 and "array_sound_speed_mps" not in kw:
            continue
        h = 1e-6 if 6 <= which < 9 else 1e-3
        fd = (f(which, h) - f(which, -h)) / (2 * h)
        an = ([pred.d_transponder, pred.d_transceiver, pred.d_misalignment][which // 3][:, :, which % 3]
              if which < 9 else pred.d_array_speed)
        scale = {0: 1.0, 1: 1.0, 2: 300.0, 3: 1.0 / 1500.0}[which // 3]
        assert np.abs(fd - an).max() < 1e-6 * max(np.abs(an).max(), scale), (which, np.abs(fd - an).max())


@pytest.mark.parametrize("kw", VARIANTS, ids=lambda kw: ",".join(kw) or "default")
def test_attitude_derivative_matches_finite_differences(kw):
    """d r_t / d w for a rotation of the body frame about its own axes, C_nb (I + [w]x)."""
    from scipy.spatial.transform import Rotation
    T, P, C_nb = _random_geometry(n=30, seed=2)
    model = FixModel(LAYERED, tol_m=1e-12, **kw)
    an = predict_fixes(model, T, P, C_nb, MIS, derivatives=True).d_attitude
    for k in range(3):
        w = np.zeros(3)
        w[k] = 1e-6
        fd = (predict_fixes(model, T, P, C_nb @ Rotation.from_rotvec(w).as_matrix(), MIS).r_t
              - predict_fixes(model, T, P, C_nb @ Rotation.from_rotvec(-w).as_matrix(), MIS).r_t) / 2e-6
        assert np.abs(fd - an[:, :, k]).max() < 1e-7 * np.abs(an[:, :, k]).max(), k


@pytest.mark.parametrize("kw", VARIANTS, ids=lambda kw: ",".join(kw) or "default")
def test_inverse_returns_the_straight_line_vector(kw):
    T, P, C_nb = _random_geometry(n=60, seed=5)
    model = FixModel(LAYERED, **kw)
    pred = predict_fixes(model, T, P, C_nb, MIS)
    sl = straight_line_fixes(model, pred.r_t, T, P, C_nb, misalignment2C_bt(*MIS))
    assert pred.ok.mean() > 0.95            # a near-level fix can be impossible at a slower face (k > 1)
    assert np.array_equal(sl.ok, pred.ok)
    ok = pred.ok
    np.testing.assert_allclose(sl.r_t[ok], predict_fix(T, P, C_nb, (0, 0, 0), misalignment2C_bt(*MIS))[ok], atol=1e-6)


def test_inverse_counts_fixes_it_cannot_trace():
    T, P, C_nb = _random_geometry(n=10)
    model = FixModel(LAYERED)
    r = predict_fixes(model, T, P, C_nb, MIS).r_t
    r[0] *= -1.0                       # pointing away from the transponder's side
    r[1] = [900.0, 900.0, -10.0]       # almost level: cannot be traced to the measured range through the profile
    sl = straight_line_fixes(model, r, T, P, C_nb, misalignment2C_bt(*MIS))
    assert not sl.ok[0] and not sl.ok[1] and sl.ok[2:].all()
    assert sum(sl.rejected().values()) == 2 and np.isnan(sl.r_t[:2]).all()


def test_settings_are_validated_with_the_option_named():
    with pytest.raises(ValueError, match="--array-sound-speed"):
        FixModel(LINEAR, array_sound_speed_mps=150.0)
    with pytest.raises(ValueError, match="--usbl-sound-speed"):
        FixModel(LINEAR, usbl_sound_speed_mps=-1.0)
    with pytest.raises(TypeError):
        FixModel("svp.csv")


# ---- the line method through a profile -------------------------------------------------------

def _layered_scenario(model, extent=(-400.0, 800.0), depth=300.0):
    lines = [LinePlan(f"L{i + 1}", c, d, wander_m=4.0, crab_deg=(2.0 if i % 2 == 0 else -1.5), start_m=extent[0],
                      end_m=extent[1]) for i, (c, d) in enumerate([(10, 8.0), (190, -12.0), (95, 20.0), (280, 5.0)])]
    return Scenario(lines=lines, transponder_n=(5000.0, 7000.0, -depth), misalignment_deg=MIS, noise=NOISE_FREE,
                    refraction=model)


@pytest.mark.parametrize("kw", [dict(), dict(array_sound_speed_mps=1556.0, usbl_sound_speed_mps=1505.0),
                                dict(raytraced=True, array_sound_speed_mps=1556.0)],
                         ids=["default", "face-and-system-speed", "raytraced"])
@pytest.mark.parametrize("roll_from", ["x", "both"])
def test_noise_free_recovery_through_a_strongly_layered_profile(kw, roll_from):
    model = FixModel(LAYERED, **kw)
    sc = _layered_scenario(model)
    sim = simulate_survey(sc, np.random.default_rng(3))
    est = LineMethodEstimator(roll_from=roll_from, tol_deg=1e-10, max_iter=200, refraction=model).fit(
        sim.survey, sc.transponder_n, sc.lever_arm_b)
    err = np.array([[ln.alpha_deg - MIS[0], ln.beta_deg - MIS[1], ln.gamma_deg - MIS[2]] for ln in est.result_.lines])
    assert all(ln.converged for ln in est.result_.lines)
    assert np.abs(err).max() < 1e-6
    assert not est.result_.warnings              # the profile is given: no geometry warning


def test_without_the_profile_the_line_method_is_biased_and_says_so():
    model = FixModel(LINEAR)
    sc = replace(chen2013_trial(noise=NOISE_FREE), refraction=model)
    sc.lines = [replace(ln, start_m=-400.0, end_m=800.0) for ln in sc.lines]
    sim = simulate_survey(sc, np.random.default_rng(1))
    blind = LineMethodEstimator(tol_deg=1e-8, max_iter=100).fit(sim.survey, sc.transponder_n, sc.lever_arm_b).result_
    assert blind.beta_deg - MIS[1] > 0.5                          # the issue's +1.0 deg of pitch
    w = " ".join(blind.warnings)
    assert "do not run as far before the transponder as past it" in w and "--svp" in w and "beyond 0.5 x" in w
    seen = LineMethodEstimator(tol_deg=1e-8, max_iter=100, refraction=model).fit(sim.survey, sc.transponder_n,
                                                                                 sc.lever_arm_b)
    r = seen.result_
    assert abs(r.beta_deg - MIS[1]) < 1e-5 and not r.warnings
    assert r.sound_speed["model"]["fixes_raytraced"] is False and r.to_dict()["sound_speed"]["geometry"]["unbalanced"]


def test_refracted_path_equals_the_moment_path_for_straight_fixes():
    """The separate path (fixes re-formed every iteration) gives the moments' answer when the
    model is the identity (ray-traced fixes, no face or range error)."""
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(2))
    T, lever = sim.truth["transponder_n"], sim.truth["lever_arm_b"]
    a = LineMethodEstimator().fit(sim.survey, T, lever).result_
    b = LineMethodEstimator(refraction=FixModel(LINEAR, raytraced=True)).fit(sim.survey, T, lever).result_
    for la, lb in zip(a.lines, b.lines):
        assert la.iterations == lb.iterations
        assert abs(la.alpha_deg - lb.alpha_deg) < 1e-9 and abs(la.beta_deg - lb.beta_deg) < 1e-9
        assert abs(la.gamma_deg - lb.gamma_deg) < 1e-9


def test_untraceable_fixes_are_left_out_and_counted():
    model = FixModel(LAYERED)
    sc = _layered_scenario(model, extent=(-300.0, 300.0))
    sim = simulate_survey(sc, np.random.default_rng(3))
    sim.survey.r_t[5] *= -1.0
    est = LineMethodEstimator(refraction=model).fit(sim.survey, sc.transponder_n, sc.lever_arm_b)
    w = [w for ln in est.result_.lines for w in ln.warnings]
    assert any("1 of" in s and "no straight-line equivalent" in s for s in w)


# ---- geometry checks -------------------------------------------------------------------------

def test_geometry_check_balance_offsets_and_sides():
    sc = Scenario(lines=[LinePlan("A", 0.0, 10.0, start_m=-400.0, end_m=800.0), LinePlan("B", 90.0, -10.0, half_length_m=100.0),
                         LinePlan("C", 45.0, 60.0, half_length_m=100.0)],
                  transponder_n=(0.0, 0.0, -300.0), noise=NOISE_FREE)
    sim = simulate_survey(sc, np.random.default_rng(0))
    est = LineMethodEstimator().fit(sim.survey, sc.transponder_n, sc.lever_arm_b)
    chk = est.geometry_check_
    by = {ln.line: ln for ln in chk.lines}
    assert abs(by["A"].past_fraction - 2 / 3) < 0.01 and abs(by["A"].past_m - 800) < 5 and abs(by["A"].before_m - 400) < 5
    assert abs(by["B"].past_fraction - 0.5) < 0.01 and by["B"].max_offset_fraction < 0.5
    assert by["A"].port_fraction == 1.0 and by["B"].port_fraction == 0.0
    assert [ln.line for ln in chk.unbalanced()] == ["A"] and [ln.line for ln in chk.far()] == ["A"]
    assert chk.side_fraction < 0 and not chk.one_sided()          # transponder to port on average, by a little
    assert len(chk.warnings(profile_given=False)) == 2 and chk.warnings(profile_given=True) == []
    strict = geometry_check(est.geometry_, sc.transponder_n, GeometryLimits(max_side_fraction=0.01))
    assert strict.one_sided() and "to port" in strict.warnings(False)[-1]
    assert "A" in chk.table() and "unbalanced far" in chk.table()


# ---- simulator and CLI -----------------------------------------------------------------------

def test_default_line_extent_is_the_half_length():
    a = simulate_survey(Scenario(lines=[LinePlan("L", 30.0, 5.0, wander_m=3.0, arc_sagitta_m=4.0)]), np.random.default_rng(1))
    b = simulate_survey(Scenario(lines=[LinePlan("L", 30.0, 5.0, wander_m=3.0, arc_sagitta_m=4.0, start_m=-300.0,
                                                 end_m=300.0)]), np.random.default_rng(1))
    np.testing.assert_array_equal(a.survey.r_t, b.survey.r_t)
    with pytest.raises(ValueError, match="end_m"):
        LinePlan("L", 0.0, 0.0, start_m=10.0, end_m=-10.0).extent_m


def test_cli_simulate_and_calibrate_through_a_profile(tmp_path, capsys):
    svp = tmp_path / "svp.csv"
    svp.write_text("depth,speed\n0,1540\n297.09,1500\n")
    out = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(out), "--seed", "1", "--noise-free", "--svp", str(svp), "--line-extent=-400,800"]) == 0
    truth = json.loads((tmp_path / "s.truth.json").read_text())
    assert truth["scenario"]["refraction"]["profile"] == str(svp)
    args = [str(out), "--transponder=163780.57,2489603.35,-297.09", "--lever-arm=3.5,-2.0,-7.0"]
    assert main(["calibrate", *args, "--json", str(tmp_path / "blind.json")]) == 0
    text = capsys.readouterr().out
    assert "Refraction geometry" in text and "unbalanced" in text and "warning:" in text
    assert main(["calibrate", *args, "--svp", str(svp), "--tol", "1e-8", "--max-iter", "100",
                 "--json", str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert abs(r["beta_deg"] - truth["beta_deg"]) < 1e-5 and not r["warnings"]
    assert r["sound_speed"]["model"]["profile"] == str(svp)
    blind = json.loads((tmp_path / "blind.json").read_text())
    assert blind["beta_deg"] - truth["beta_deg"] > 0.5 and blind["sound_speed"]["model"] is None


def test_cli_refuses_fix_options_without_a_profile(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(out), "--seed", "1", "--noise-free"]) == 0
    svp = tmp_path / "svp.csv"
    svp.write_text("depth,speed\n0,1540\n297.09,1500\n")
    args = [str(out), "--transponder=163780.57,2489603.35,-297.09", "--lever-arm=3.5,-2.0,-7.0"]
    capsys.readouterr()
    assert main(["calibrate", *args, "--array-sound-speed", "1540"]) == 2
    assert "--array-sound-speed need(s) --svp" in capsys.readouterr().err
    for method in ("line", "lsq"):
        assert main(["calibrate", *args, "--method", method, "--fixes-raytraced"]) == 2
        assert "--fixes-raytraced need(s) --svp" in capsys.readouterr().err
    assert main(["calibrate", *args, "--method", "lsq", "--solve-array-sound-speed"]) == 2
    assert "--solve-array-sound-speed needs --svp" in capsys.readouterr().err
    assert main(["calibrate", *args, "--svp", str(svp), "--solve-array-sound-speed"]) == 2
    assert "--solve-array-sound-speed: only for --method lsq" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", *args, "--svp", str(svp), "--usbl-sound-speed", "99"])
    assert ei.value.code == 2
    assert "--usbl-sound-speed" in capsys.readouterr().err
