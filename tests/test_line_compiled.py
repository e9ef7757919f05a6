"""The line-method estimator's compiled per-fix loops (correct/_linepass.c) against its numpy path:
the same surveys through both give the same geometry, moments, closed-form start, refraction
geometry check and angles (docs/method.md, Speed). Skipped where the extension was not built."""

import math
from dataclasses import replace

import numpy as np
import pytest

from usblcal.correct import course
from usblcal.correct.course import line_geometry, line_pass
from usblcal.correct.refraction import geometry_check
from usblcal.estimate.line import LineMethodEstimator, line_moments, moments_from_sums
from usblcal.frames import attitude2C_nb9
from usblcal.simulate import LinePlan, Motion, Scenario, chen2013_trial, simulate_survey

pytestmark = pytest.mark.skipif(not course.compiled_available(), reason="the compiled loops were not built")

GEOMETRY_EXACT = ("C_nb9", "heading_deg")        # the same doubles
GEOMETRY_CLOSE = ("B_n", "theta_deg", "cross_track_m", "heave_m", "d_m", "P_Tz_m", "A9", "p_tr_n")


@pytest.fixture
def numpy_path(monkeypatch):
    """Run the block with the numpy path (as where the extension is not built)."""
    def use():
        monkeypatch.setattr(course, "_cpass", None)
    return use


def _curved_noisy(seed=21, lever=(2.0, 5.0, -3.0), mis=(4.0, -6.0, 8.0)):
    plans = [LinePlan("A", 37.0, 60.0, wander_m=6.0, arc_sagitta_m=25.0, crab_deg=-7.0),
             LinePlan("B", 217.0, -45.0, wander_m=4.0, arc_sagitta_m=-15.0, crab_deg=5.0),
             LinePlan("C", 300.0, 10.0, wander_m=8.0, arc_sagitta_m=40.0, crab_deg=3.0),
             LinePlan("D", 91.0, -120.0, wander_m=2.0, crab_deg=-4.0, half_length_m=50.3)]
    sc = Scenario(lines=plans, misalignment_deg=mis, transponder_n=(512_345.0, 6_712_345.0, -400.0),
                  lever_arm_b=lever, motion=Motion(pitch_amp_deg=4, roll_amp_deg=6, heave_amp_m=1.5))
    return sc, simulate_survey(sc, np.random.default_rng(seed)).survey


def _interleaved(survey):
    """The same fixes with line A's split in two runs around B (its selector an index array)."""
    idx = survey.line_indices()
    a, b = idx["A"], idx["B"]
    rest = [i for k, i in idx.items() if k not in ("A", "B")]
    order = np.concatenate([a[: len(a) // 2], b, a[len(a) // 2:], *rest])
    return survey.subset(order)


def _fits(survey, sc, numpy_path, **kw):
    fast = LineMethodEstimator(**kw).fit(survey, sc.transponder_n, sc.lever_arm_b)
    numpy_path()
    slow = LineMethodEstimator(**kw).fit(survey, sc.transponder_n, sc.lever_arm_b)
    return fast, slow


def _same_results(fast, slow):
    rf, rs = fast.result_, slow.result_
    for k in ("alpha_deg", "beta_deg", "gamma_deg"):
        assert getattr(rf, k) == pytest.approx(getattr(rs, k), abs=1e-9), k
    assert rf.lines_used == rs.lines_used and rf.warnings == rs.warnings
    for lf, ls in zip(rf.lines, rs.lines, strict=True):
        assert (lf.line, lf.iterations, lf.converged, lf.n_fixes) == (ls.line, ls.iterations, ls.converged, ls.n_fixes)
        for k in ("alpha_deg", "beta_deg", "gamma_deg", "course_deg", "gamma_sensitivity_deg_per_m"):
            assert getattr(lf, k) == pytest.approx(getattr(ls, k), abs=1e-9), (lf.line, k)
        for k in ("d_m", "P_Tz_m"):
            assert getattr(lf, k) == pytest.approx(getattr(ls, k), abs=1e-8), (lf.line, k)
        for hf, hs in zip(lf.history[1:], ls.history[1:], strict=True):
            for k in ("d_alpha", "d_beta", "d_gamma", "alpha", "beta", "gamma"):
                assert hf[k] == pytest.approx(hs[k], abs=1e-9), (lf.line, hf["k"], k)
            # the means to 1e-8 m: the centroid of a track at grid coordinates near 7e6 m is
            # known to a few units in their last place (9e-10 m) either way
            for k in ("mean_x", "mean_z"):
                assert hf[k] == pytest.approx(hs[k], rel=1e-11, abs=1e-8), (lf.line, hf["k"], k)
            assert hf["m_yz"] == pytest.approx(hs["m_yz"], rel=1e-9, abs=1e-12), (lf.line, hf["k"])
    np.testing.assert_allclose(fast.closed_form_deg_, slow.closed_form_deg_, rtol=0, atol=1e-9)
    cf, cs = fast.geometry_check_.to_dict(), slow.geometry_check_.to_dict()
    assert cf.keys() == cs.keys()
    for lf, ls in zip(cf["lines"], cs["lines"], strict=True):
        for k, v in ls.items():
            assert lf[k] == (pytest.approx(v, rel=1e-12, abs=1e-9) if isinstance(v, float) else v), k
    assert cf["side_fraction"] == pytest.approx(cs["side_fraction"], rel=1e-12, abs=1e-15)
    for label, gs in slow.geometry_.items():
        gf = fast.geometry_[label]
        for k in GEOMETRY_EXACT:
            np.testing.assert_array_equal(getattr(gf, k), getattr(gs, k), err_msg=k)
        # to a few units in the last place of each array, and of the grid coordinates for what
        # depends on the track's centroid (the two paths sum the track in different orders)
        grid = float(np.abs(gs.p_tr_n).max())
        for k in GEOMETRY_CLOSE:
            a, b = np.asarray(getattr(gf, k)), np.asarray(getattr(gs, k))
            np.testing.assert_allclose(a, b, rtol=0, atol=max(1e-12 * max(1.0, float(np.abs(b).max())), 4e-15 * grid),
                                       err_msg=k)
        for k in ("centroid_n", "direction_n", "course_deg", "along_m", "across_m"):
            np.testing.assert_allclose(getattr(gf.axis, k), getattr(gs.axis, k), rtol=1e-12, atol=1e-9, err_msg=k)


@pytest.mark.parametrize("roll_from", ["x", "z", "both"])
def test_the_compiled_fit_is_the_numpy_fit(roll_from, numpy_path):
    sc, s = _curved_noisy()
    _same_results(*_fits(s, sc, numpy_path, roll_from=roll_from, tol_deg=1e-7, max_iter=100))


@pytest.mark.parametrize("case", ["interleaved lines", "no lever arm", "turned round", "Chen (2013) trial"])
def test_the_compiled_fit_is_the_numpy_fit_on_other_surveys(case, numpy_path):
    if case == "Chen (2013) trial":
        sc = chen2013_trial()
        s = simulate_survey(sc, np.random.default_rng(5)).survey
    else:
        sc, s = _curved_noisy(seed=4, lever=(0.0, 0.0, 0.0) if case == "no lever arm" else (2.0, 5.0, -3.0),
                              mis=(170.0, 3.0, -2.0) if case == "turned round" else (4.0, -6.0, 8.0))
    if case == "interleaved lines":
        s = _interleaved(s)
        assert not isinstance(s.line_selectors()["A"], slice)
    fast, slow = _fits(s, sc, numpy_path)
    _same_results(fast, slow)
    if case == "turned round":
        assert "closed-form estimate" in fast.result_.warnings[0]


def test_the_compiled_moments_are_the_numpy_moments(numpy_path):
    sc, s = _curved_noisy(seed=8)
    T, lever = np.asarray(sc.transponder_n), np.asarray(sc.lever_arm_b)
    rng = np.random.default_rng(2)
    for label, idx in s.line_indices().items():
        args = (s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], T, lever)
        lp = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7)
        fused = moments_from_sums(len(idx), lp.moment_sums)
        alone = line_moments(lp.geometry, s.r_t[idx])            # the compiled moments of a stored geometry
        r_turned = s.r_t[idx] @ rng.normal(size=(3, 3))           # any fixes, not only these
        turned = line_moments(lp.geometry, r_turned)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(course, "_cpass", None)
            ref, ref_turned = line_moments(lp.geometry, s.r_t[idx]), line_moments(lp.geometry, r_turned)
            g = line_geometry(*args, time=s.time[idx])
            H = s.r_t[idx][::7].T @ ((attitude2C_nb9(s.heading[idx], s.pitch[idx], s.roll[idx])[:, ::7].reshape(3, 3, -1)
                                      * (T - s.p_n[idx][::7]).T[:, None, :]).sum(axis=0).T - lever)
        for m, want in ((fused, ref), (alone, ref), (turned, ref_turned)):
            assert m.n == want.n
            for k in ("mean", "cov"):
                a, b = getattr(m, k), getattr(want, k)
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * float(np.abs(b).max()), err_msg=(label, k))
        np.testing.assert_allclose(lp.start_sum, H, rtol=1e-12, atol=1e-9 * float(np.abs(H).max()))
        want_sums = geometry_check({label: g}, T).lines[0]
        got = geometry_check({label: lp.geometry}, T).lines[0]
        for k, v in want_sums.to_dict().items():
            assert got.to_dict()[k] == (pytest.approx(v, rel=1e-12, abs=1e-8) if isinstance(v, float) else v), k
        n_past, past_hi, past_lo, n_port, side, offset = lp.balance
        assert n_past / len(idx) == want_sums.past_fraction and n_port / len(idx) == want_sums.port_fraction
        assert offset == pytest.approx(want_sums.max_offset_m, rel=1e-15)


def test_the_compiled_attitude_matrices_are_the_same_doubles():
    """frames.attitude2C_nb9 (frames.sincos_deg's polynomial) and the compiled loop agree bit
    for bit, for angles in every quadrant, on the quadrant bounds, and for an array that
    sincos_deg hands to the library (an angle beyond 1e9 degrees)."""
    rng = np.random.default_rng(3)
    n = 1001
    bounds = np.array([0.0, -0.0, 45.0, -45.0, 90.0, 135.0, 180.0, -180.0, 225.0, 270.0, 315.0, 360.0, 1e9])
    for scale in (5.0, 45.0, 360.0, 1e5, 3e9):
        h, p, r = (rng.uniform(-scale, scale, n) for _ in range(3))
        h[: len(bounds)] = bounds
        p_n, t = np.zeros((n, 3)), np.arange(n, dtype=float)
        g = line_pass(p_n + np.c_[np.zeros(n), t, np.zeros(n)], h, p, r, np.zeros(3), time=t)
        np.testing.assert_array_equal(g.geometry.C_nb9, attitude2C_nb9(h, p, r))


def test_the_line_method_fit_stores_no_matrices_and_makes_the_same_ones_on_first_read():
    """line_pass(matrices=False) (Chen (2013) fit's call) keeps neither A9 nor C_nb9 per fix; read,
    they are the doubles the loops store with matrices=True; the sums are the same; the
    geometry pickles (a study's workers return it) and copies (dataclasses.replace)."""
    import pickle
    from dataclasses import fields

    from usblcal.correct.course import LineGeometry
    sc, s = _curved_noisy(seed=12)
    T, lever = np.asarray(sc.transponder_n), np.asarray(sc.lever_arm_b)
    est = LineMethodEstimator().fit(s, T, lever)
    for label, idx in s.line_indices().items():
        args = (s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], T, lever)
        full = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7)
        lean = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7, matrices=False)
        assert lean.geometry.__dict__["_A9"] is not None and not isinstance(lean.geometry.__dict__["_A9"], np.ndarray)
        np.testing.assert_array_equal(lean.moment_sums, full.moment_sums)
        np.testing.assert_array_equal(lean.start_sum, full.start_sum)
        assert lean.balance == full.balance
        copies = (est.geometry_[label], pickle.loads(pickle.dumps(lean.geometry)), replace(lean.geometry), lean.geometry)
        for g in copies:
            for f in fields(LineGeometry):
                want, got = getattr(full.geometry, f.name), getattr(g, f.name)
                if isinstance(want, np.ndarray):
                    assert want.shape == got.shape and want.tobytes() == got.tobytes(), (label, f.name)
                elif f.name == "axis":
                    assert all(np.array_equal(getattr(want, a.name), getattr(got, a.name)) for a in fields(want))
                else:
                    assert want == got, (label, f.name)
        assert isinstance(lean.geometry.__dict__["_A9"], np.ndarray)              # made once, then kept
        assert lean.geometry.A_cb.tobytes() == full.geometry.A_cb.tobytes()
    # made from the attitude as it was at the pass, not from arrays the caller changed since
    h, p, r = s.heading.copy(), s.pitch.copy(), s.roll.copy()
    g = line_pass(s.p_n, h, p, r, T, lever, time=s.time, matrices=False).geometry
    want = attitude2C_nb9(h, p, r)
    p += 1.0
    r[:] = 0.0
    np.testing.assert_array_equal(g.C_nb9, want)


def test_the_loops_place_a_line_in_the_store_and_scratch_given():
    """line_pass with Chen (2013) fit's one store for every line and one scratch: the geometry's
    arrays are views of the store, its values and sums those of a line_pass of its own; a
    store of another size or type, or a scratch too short, is refused or not used."""
    from dataclasses import fields

    from usblcal.correct.course import LineGeometry
    sc, s = _curved_noisy(seed=13)
    T, lever = np.asarray(sc.transponder_n), np.asarray(sc.lever_arm_b)
    idx = s.line_indices()["B"]
    n = len(idx)
    args = (s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], T, lever)
    own = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7, matrices=False)
    store, scratch = np.full(8 * n + 16, np.nan), np.full(9 * n + 5, np.nan)
    got = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7, matrices=False, scratch=scratch,
                    store=store[8:8 + 8 * n])
    for f in fields(LineGeometry):
        want, have = getattr(own.geometry, f.name), getattr(got.geometry, f.name)
        if isinstance(want, np.ndarray):
            assert want.tobytes() == have.tobytes(), f.name
    for k in ("cross_track_m", "heave_m", "p_tr_n"):
        assert np.shares_memory(getattr(got.geometry, k), store), k
    assert np.isnan(store[:8]).all() and np.isnan(store[8 + 8 * n:]).all()     # nothing written outside its part
    np.testing.assert_array_equal(got.moment_sums, own.moment_sums)
    for bad in (np.empty(8 * n - 1), np.empty(8 * n, dtype=np.float32), np.empty((16 * n,))[::2]):
        with pytest.raises(ValueError, match="store"):
            line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], matrices=False, store=bad)
    short = line_pass(*args, time=s.time[idx], r_t=s.r_t[idx], kstep=7, matrices=False, scratch=np.empty(9 * n - 1))
    np.testing.assert_array_equal(short.moment_sums, own.moment_sums)


def test_line_geometry_takes_the_compiled_loops_and_refraction_keeps_its_path(numpy_path):
    """line_geometry (used by the least squares' checks and the design study) gives the same
    geometry either way; with a sound-velocity profile the estimator still evaluates every fix
    each step (RefractedLine) and gives the same result either way."""
    from usblcal.correct.refraction import FixModel
    from usblcal.read.svp import SoundSpeedProfile
    sc, s = _curved_noisy(seed=9)
    idx = s.line_indices()["C"]
    args = (s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b)
    fast = line_geometry(*args, time=s.time[idx])
    profile = SoundSpeedProfile(depth_m=np.array([0.0, 200.0, 600.0]), speed_mps=np.array([1500.0, 1490.0, 1485.0]))
    model = FixModel(profile=profile)
    est_fast = LineMethodEstimator(refraction=model).fit(s, sc.transponder_n, sc.lever_arm_b)
    numpy_path()
    slow = line_geometry(*args, time=s.time[idx])
    est_slow = LineMethodEstimator(refraction=model).fit(s, sc.transponder_n, sc.lever_arm_b)
    for k in GEOMETRY_EXACT:
        np.testing.assert_array_equal(getattr(fast, k), getattr(slow, k))
    for k in GEOMETRY_CLOSE:
        np.testing.assert_allclose(getattr(fast, k), getattr(slow, k), rtol=1e-13, atol=1e-9)
    for k in ("alpha_deg", "beta_deg", "gamma_deg"):
        assert getattr(est_fast.result_, k) == pytest.approx(getattr(est_slow.result_, k), abs=1e-9)


def test_without_the_extension_line_pass_says_so(numpy_path):
    numpy_path()
    assert not course.compiled_available()
    with pytest.raises(RuntimeError, match="not built"):
        line_pass(np.zeros((2, 3)), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(3))


def test_the_compiled_loops_refuse_wrong_arrays():
    from usblcal.correct import _linepass
    n = 4
    good = [np.zeros(n)] * 3 + [np.zeros((n, 3)), np.arange(n, dtype=float), None]
    out = [np.empty((9, n)), np.empty((3, n))]
    _linepass.attitude(*good, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1, *out)
    with pytest.raises(ValueError, match="p_n: 6 items, 12 expected"):
        _linepass.attitude(*good[:3], np.zeros((2, 3)), *good[4:], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1, *out)
    with pytest.raises(TypeError, match="pitch: float64"):
        _linepass.attitude(good[0], np.zeros(n, dtype=np.float32), *good[2:], (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1,
                           *out)
    with pytest.raises((ValueError, BufferError, TypeError)):      # not writable
        ro = np.empty((9, n))
        ro.flags.writeable = False
        _linepass.attitude(*good, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1, ro, out[1])
    with pytest.raises(ValueError, match="at least one fix"):
        _linepass.attitude(*([np.zeros(0)] * 3), np.zeros((0, 3)), np.zeros(0), None, (0.0, 0.0, 0.0),
                           (0.0, 0.0, 0.0), 1, np.empty((9, 0)), np.empty((3, 0)))
    assert math.isfinite(_linepass.M_SIZE) and _linepass.M_SIZE == 29 + 2 * 9 + 3 * 6 * 6


def test_a_line_of_one_fix_goes_through_both_paths_alike(numpy_path):
    sc, s = _curved_noisy(seed=1)
    idx = s.line_indices()["A"][:1]
    args = (s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b)
    fast = line_geometry(*args, time=s.time[idx])
    numpy_path()
    slow = line_geometry(*args, time=s.time[idx])
    assert fast.axis.along_m == slow.axis.along_m == 0.0 and fast.axis.across_m == slow.axis.across_m == 0.0
    np.testing.assert_array_equal(fast.C_nb9, slow.C_nb9)
    assert replace(fast, axis=None, A9=slow.A9).d_m == pytest.approx(slow.d_m, abs=1e-9)


def test_the_compiled_quadratic_forms_are_line_moments_stats():
    """The iterations' statistics from the compiled quadratic forms (C_bt from the angles, as
    frames.misalignment2C_bt) equal LineMoments.stats for any misalignment."""
    from usblcal.estimate.line import _stats_of
    from usblcal.frames import misalignment2C_bt
    sc, s = _curved_noisy(seed=6)
    idx = s.line_indices()["B"]
    g = line_geometry(s.p_n[idx], s.heading[idx], s.pitch[idx], s.roll[idx], sc.transponder_n, sc.lever_arm_b,
                      time=s.time[idx])
    mom = line_moments(g, s.r_t[idx])
    for a, b, c in np.radians(np.random.default_rng(4).uniform(-40, 40, (20, 3))):
        got, want = _stats_of(mom)(a, b, c), mom.stats(misalignment2C_bt(a, b, c, degrees=False))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
