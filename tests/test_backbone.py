"""The estimation backbone shared by box-in, lsq, the joint fit and the Cramer-Rao bound:
robust fits scaled by the data, chunked normal equations, one set of option names, one
path to sigmas and warnings, parameter names that say their units."""

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import least_squares

from usblcal.cli import main
from usblcal.correct.soundspeed import RayTrace
from usblcal.design.plan import cramer_rao, plan_scenario
from usblcal.estimate import backbone, boxin, lsq
from usblcal.estimate.backbone import PriorBlock, SolveSettings, invert_information, robust_spread
from usblcal.estimate.boxin import BoxIn, PingBlock, PingObservations
from usblcal.estimate.joint import JointCalibrator
from usblcal.estimate.lsq import LSQ_SPACE, OUTPUT_NAMES, PARAM_NAMES, LsqCalibrator
from usblcal.noise import NavigationNoise
from usblcal.read.pings import write_pings
from usblcal.simulate import CHEN2013_MISALIGNMENT_DEG, CHEN2013_TRANSPONDER_N, Noise, chen2013_trial, simulate_survey
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings

PROFILE = layered_profile("strong")
LEVER = (1.5, -2.0, -6.0)
SIG_TT = 20e-6          # the a-priori two-way time sigma given to the estimators
T800 = np.array([0.0, 0.0, -800.0])
ENU = ("transponder_e_m", "transponder_n_m", "transponder_u_m")


def _pings(noise_s, outliers=0.0, seed=0, per_circle=25):
    sc = PingScenario([PingTransponder("T", tuple(T800), 0.01)], radii_m=(0.0, 400.0, 800.0, 1600.0),
                      pings_per_circle=per_circle, sigma_travel_time_s=noise_s, outlier_fraction=outliers, lever_arm_b=LEVER)
    return simulate_pings(sc, PROFILE, np.random.default_rng(seed))


def _apriori_scaled_robust_fit(pings):
    """The former box-in with no rejection (``reject_at=None``): a Huber loss at 1.345 a-priori
    sigmas is the final estimate, its covariance sigma0^2 (J^T J)^-1. Built here on the public
    PingBlock, as the reference the data-scaled fit is compared with."""
    obs = PingObservations(pings, RayTrace(PROFILE))
    blk = PingBlock(obs, SIG_TT, transponder_cols=[[0, 1, 2]], bias_cols=[3], scale_col=4, lever_cols=[5, 6, 7],
                    n_params=8, position_origin=obs.origin)
    free = np.arange(4)
    full = np.r_[T800 - obs.origin + [1.0, -1.0, 2.0], 0.0, 1.0, LEVER]

    def with_free(xf):
        x = full.copy()
        x[free] = xf
        return x

    def fun(xf):
        return blk.residuals(with_free(xf), None, jac=False)[0][:, 0]

    def jac(xf):
        return blk.residuals(with_free(xf), None, True, free)[1][:, 0, :]

    sol = least_squares(fun, full[free], jac=jac, loss="huber", f_scale=1.345, x_scale="jac", ftol=1e-14,
                        xtol=1e-12, gtol=1e-14)
    r, J = fun(sol.x), jac(sol.x)
    cov = np.linalg.inv(J.T @ J) * (r @ r) / (len(r) - len(free))
    return sol.x[:3] + obs.origin, np.sqrt(np.diag(cov))[:3]


def _z(errors, sigmas):
    """RMS of error / reported sigma per column (1 when the sigmas are honest)."""
    return np.sqrt(np.mean(np.square(np.asarray(errors) / np.asarray(sigmas)), axis=0))


# ---- robust fits scaled by the data -----------------------------------------------------------

@pytest.mark.slow
def test_boxin_residuals_five_times_the_apriori_sigma_with_outliers():
    """Pings whose noise is 5 x the a-priori sigma, plus 5 % late replies. The data-scaled
    robust fit and refit rejects every late reply and reports sigmas its errors agree with,
    with or without rejection; the former a-priori-scaled robust fit reports sigmas about
    25 times too large (its sigma0 counts the late replies) and errs more."""
    errs = {"refit": [], "robust": [], "apriori": []}
    sigs = {"refit": [], "robust": [], "apriori": []}
    for seed in range(12):
        sim = _pings(5 * SIG_TT, outliers=0.05, seed=100 + seed)
        for key, kw in (("refit", {}), ("robust", {"reject_sigma": None})):
            est = BoxIn(solve_travel_time_bias=True, sigma_travel_time_s=SIG_TT, **kw).fit(sim.pings, PROFILE, LEVER)
            f = est.result_.transponders[0]
            errs[key].append(np.subtract(f.transponder_n, T800))
            sigs[key].append(f.sigma_n_m)
            if key == "refit":
                assert np.all(~est.used_[sim.outlier_mask]), "every late reply rejected"
                extra = est.result_.rejected["total"] - int(sim.outlier_mask.sum())
                assert 0 <= extra <= 2, "few good pings rejected"
                assert est.result_.rejected["by_reason"] == {"residual": est.result_.rejected["total"]}
                assert 3.5 < est.result_.robust_spread < 7.0       # the residuals' own spread, in a-priori sigmas
                assert any("times the a-priori sigmas" in w for w in est.result_.warnings)
            else:
                assert est.result_.rejected["total"] == 0 and est.solution_.robust_final
        T, s = _apriori_scaled_robust_fit(sim.pings)
        errs["apriori"].append(T - T800)
        sigs["apriori"].append(s)
    for key in ("refit", "robust"):
        z = _z(errs[key], sigs[key])
        assert np.all((0.6 < z) & (z < 1.6)), (key, z)
    assert np.all(_z(errs["apriori"], sigs["apriori"]) < 0.3)
    assert np.sum(np.square(errs["refit"])) < np.sum(np.square(errs["apriori"]))


def test_lsq_fixes_five_times_the_apriori_sigma_with_outliers():
    """Fixes with 5 x the a-priori range and angle noise and 5 % gross outliers (20-100 m):
    the estimates agree with the reported sigmas, after rejection and refit, and also as a
    robust fit without rejection (sandwich covariance)."""
    sc = chen2013_trial(noise=Noise(sigma_range_m=1.0, sigma_angle_deg=1.25, outlier_fraction=0.05))
    sc = dataclasses.replace(sc, lines=sc.lines[:4])
    names = ("alpha_deg", "beta_deg", "gamma_deg") + ENU
    truth = np.r_[sc.misalignment_deg, sc.transponder_n]
    errs = {None: [], 4.0: []}
    sigs = {None: [], 4.0: []}
    for child in np.random.SeedSequence(3).spawn(16):
        sim = simulate_survey(sc, np.random.default_rng(child))
        for rs in (4.0, None):
            r = LsqCalibrator(reject_sigma=rs).fit(sim.survey, sc.transponder_n, sc.lever_arm_b).result_
            errs[rs].append([r.parameters[n] for n in names] - truth)
            sigs[rs].append([r.sigma[n] for n in names])
            if rs is not None:
                assert 3.5 < r.residuals["robust_spread"] < 7.0
                assert r.rejected["total"] >= 0.9 * sim.outlier_mask.sum()
    for rs in (4.0, None):
        z = _z(errs[rs], sigs[rs])
        assert np.all((0.6 < z) & (z < 1.6)), (rs, z)


@pytest.mark.slow
def test_joint_fit_weights_each_observation_type_by_its_own_spread():
    """Pings 5 x noisier than their a-priori sigma, fixes as modelled: a single variance
    factor would weight the pings 25 times too much (the transponder's reported easting sigma
    was 3 times too small). Weighted by each type's own robust spread, the reported sigmas
    agree with the errors, and a warning says the a-priori sigmas disagree."""
    sc0 = chen2013_trial(noise=Noise(outlier_fraction=0.03))
    sc0 = dataclasses.replace(sc0, lines=sc0.lines[:2])
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0, 450.0),
                      pings_per_circle=20, lever_arm_b=(3.5, -2.0, -7.0), speed_scale=1.003,
                      sigma_travel_time_s=1.5e-4, outlier_fraction=0.05)
    names = ("transponder_e_m", "transponder_u_m", "alpha_deg", "travel_time_bias_s")
    truth = (CHEN2013_TRANSPONDER_N[0], CHEN2013_TRANSPONDER_N[2], CHEN2013_MISALIGNMENT_DEG[0], 0.01)
    errs, sigs = [], []
    for s in np.random.SeedSequence(5).spawn(12):
        a, b = s.spawn(2)
        survey = simulate_survey(sc0, np.random.default_rng(a)).survey
        sim = simulate_pings(sc, PROFILE, np.random.default_rng(b))
        est = JointCalibrator(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=3e-5).fit(
            survey, CHEN2013_TRANSPONDER_N, (3.5, -2.0, -7.0), pings=sim.pings, svp=PROFILE)
        r = est.result_
        errs.append([r.parameters[n] - t for n, t in zip(names, truth)])
        sigs.append([r.sigma[n] for n in names])
        assert np.all(~est.ping_used_[sim.outlier_mask]), "late replies rejected in the joint fit"
        assert r.rejected["pings"]["total"] >= sim.outlier_mask.sum()
        assert 3.8 < r.residuals["pings"]["sigma0"] < 6.5 and 0.85 < r.residuals["sigma0"] < 1.2
        assert 3.0 < r.residuals["pings"]["robust_spread"] < 8.0
        assert any("differ between the observation types" in w for w in r.warnings)
    z = _z(errs, sigs)
    assert np.all((0.6 < z) & (z < 1.6)), z


def test_clean_data_results_unchanged():
    """Seed trial (clean, as modelled) and a clean box-in: the values the fit gave before the
    backbone (the a-priori-scaled robust stage), measured then, within 1e-3 of a sigma."""
    sc = chen2013_trial()
    survey = simulate_survey(sc, np.random.default_rng(2024)).survey
    r = LsqCalibrator(solve_range_scale=True).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
    before = {"alpha_deg": 0.9986595, "beta_deg": 5.656286, "gamma_deg": 1.9669752, "transponder_e_m": 163780.5839106,
              "transponder_n_m": 2489603.365183, "transponder_u_m": -297.0788544, "range_scale": 1.0000056}
    sig = {"alpha_deg": 0.013155, "beta_deg": 0.0062359, "gamma_deg": 0.0070857, "transponder_e_m": 0.0138745,
           "transponder_n_m": 0.0138581, "transponder_u_m": 0.0244382, "range_scale": 6.33e-05}
    assert r.rejected == {"total": 2, "by_reason": {"angle": 2}, "bound_sigma": 4.0}
    for k in before:
        assert abs(r.parameters[k] - before[k]) < 1e-3 * sig[k] + 1e-7, k
        assert r.sigma[k] == pytest.approx(sig[k], rel=1e-3), k
    sim = _pings(SIG_TT, seed=2024)
    b = BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=SIG_TT).fit(
        sim.pings, PROFILE, LEVER).result_
    before = {"transponder_e_m": -0.000249211, "transponder_n_m": -0.002325988, "transponder_u_m": -799.959590599,
              "travel_time_bias_s": 0.01007823, "sound_speed_scale": 1.000023327}
    sig = {"transponder_e_m": 0.003096316, "transponder_n_m": 0.003096352, "transponder_u_m": 0.030706338,
           "travel_time_bias_s": 5.7179e-05, "sound_speed_scale": 1.6313e-05}
    assert b.rejected == {"total": 0, "by_reason": {}}
    for k in before:
        assert abs(b.parameters[k] - before[k]) < 1e-3 * sig[k], k
        assert b.sigma[k] == pytest.approx(sig[k], rel=1e-3), k


def test_robust_spread_is_the_scaled_median():
    rng = np.random.default_rng(0)
    e = 3.0 * rng.standard_normal((200_000, 3))
    assert robust_spread(np.einsum("nk,nk->n", e, e), 3) == pytest.approx(3.0, rel=0.01)
    assert robust_spread(e[:, 0] ** 2, 1) == pytest.approx(3.0, rel=0.01)
    assert robust_spread(np.full(10, 1e-20), 1) == backbone.SCALE_FLOOR     # round-off is not magnified
    assert robust_spread(np.array([]), 3) == 1.0


# ---- chunked normal equations ---------------------------------------------------------------

def _close(a: dict, b: dict, tol=1e-9):
    return all(abs(a[k] - b[k]) <= tol * max(1.0, abs(a[k])) for k in a)


def test_chunked_normal_equations_give_the_same_fit():
    """The normal equations accumulated a chunk of items at a time: the same estimates and
    sigmas (to 1e-9) as all at once, for lsq (latency, lever prior, navigation noise; robust
    final too), the box-in and the joint fit."""
    sc = chen2013_trial(noise=Noise(outlier_fraction=0.03))
    survey = simulate_survey(sc, np.random.default_rng(1)).survey
    for kw in ({"solve_range_scale": True, "solve_latency": True, "solve_lever_arm": True,
                "navigation_noise": NavigationNoise(sigma_heading_deg=0.1)},
               {"reject_sigma": None, "loss": "cauchy"}):
        a, b = (LsqCalibrator(chunk_size=c, **kw).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
                for c in (None, 97))
        assert _close(a.parameters, b.parameters) and _close(a.sigma, b.sigma)
        np.testing.assert_array_equal(a.used_mask, b.used_mask)
    sim = _pings(3e-5, outliers=0.03, seed=2)
    a, b = (BoxIn(solve_travel_time_bias=True, solve_sound_speed_scale=True, sigma_travel_time_s=3e-5,
                  chunk_size=c).fit(
        sim.pings, PROFILE, LEVER).result_ for c in (None, 7))
    assert _close(a.parameters, b.parameters) and _close(a.sigma, b.sigma) and a.rejected == b.rejected
    pings = simulate_pings(PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)],
                                        radii_m=(0.0, 150.0, 300.0), pings_per_circle=20, lever_arm_b=sc.lever_arm_b,
                                        sigma_travel_time_s=3e-5), PROFILE, np.random.default_rng(3)).pings
    a, b = (JointCalibrator(solve_travel_time_bias=True, sigma_travel_time_s=3e-5, chunk_size=c).fit(
        survey, sc.transponder_n, sc.lever_arm_b, pings=pings, svp=PROFILE).result_ for c in (None, 50))
    assert _close(a.parameters, b.parameters) and _close(a.sigma, b.sigma)


# ---- one parameter space, one path to sigmas and warnings -------------------------------------

def test_parameter_names_say_their_units():
    assert PARAM_NAMES[:3] == ("alpha_rad", "beta_rad", "gamma_rad")
    assert OUTPUT_NAMES[:3] == ("alpha_deg", "beta_deg", "gamma_deg")
    assert all(n.endswith(("_rad", "_m", "_s", "_mps", "_scale")) for n in PARAM_NAMES)
    sc = chen2013_trial()
    est = LsqCalibrator().fit(simulate_survey(sc, np.random.default_rng(0)).survey, sc.transponder_n, sc.lever_arm_b)
    np.testing.assert_allclose(np.rad2deg(est.x_[:3]), est.misalignment_, rtol=1e-15)
    assert est.free_[:3] == ["alpha_deg", "beta_deg", "gamma_deg"]
    assert LSQ_SPACE.index("alpha_deg") == LSQ_SPACE.index("alpha_rad") == 0


def test_one_loss_list_and_option_names():
    assert lsq.LOSSES == boxin.LOSSES == backbone.LOSSES == ("huber", "cauchy", "linear")
    for est in (LsqCalibrator(), BoxIn(), JointCalibrator()):
        st = est.solve_settings()
        assert isinstance(st, SolveSettings)
        assert set(st.to_dict()) <= set(vars(est))


def test_former_option_names_are_refused():
    """One set of option names: the former box-in names are not silently taken."""
    for old in ({"reject_at": 3.5}, {"max_nfev": 40}, {"f_scale": 2.0}, {"correlation_warn": 0.9}):
        with pytest.raises(TypeError, match=next(iter(old))):
            BoxIn(**old)
    for old in ({"ping_loss": "huber"}, {"ping_reject_at": 4.0}):
        with pytest.raises(TypeError, match=next(iter(old))):
            JointCalibrator(**old)


BAD_OPTIONS = [
    ("loss", "l1"), ("loss_scale", 0.0), ("loss_scale", -1.0), ("loss_scale", float("nan")), ("loss_scale", "3"),
    ("reject_sigma", 0.0), ("reject_sigma", -4.0), ("reject_sigma", float("inf")), ("max_iter", 0), ("max_iter", 2.5),
    ("max_iter", True), ("tol", 0.0), ("tol", float("nan")), ("chunk_size", 0), ("chunk_size", 10.5),
    ("warn_correlation", 0.0), ("warn_correlation", 1.5), ("warn_sigma", {"nope": 1.0}),
    ("warn_sigma", {"angle_deg": -1.0}),
]
LSQ_BAD = BAD_OPTIONS + [
    ("sigma_range_m", 0.0), ("sigma_range_m", float("nan")), ("sigma_angle_deg", -0.25), ("navigation_noise", "loud"),
    ("sigma_transponder_m", 0.0), ("sigma_transponder_m", (1.0, 2.0)), ("sigma_lever_arm_m", -0.1),
    ("start_deg", (1.0, 2.0)), ("start_deg", (0.0, float("nan"), 0.0)), ("estimate_transponder", "loose"),
    ("solve_range_scale", "yes"), ("solve_lever_arm", 1), ("solve_latency", None),
]
BOXIN_BAD = BAD_OPTIONS + [
    ("sound_model", "ray"), ("speed_mps", 0.0), ("speed_mps", float("nan")), ("sigma_travel_time_s", 0.0),
    ("sigma_travel_time_s", -1e-5), ("bias_s", float("nan")), ("bias_s", {"A": float("inf")}),
    ("initial_n", {"A": (1.0, 2.0)}), ("solve_travel_time_bias", "no"), ("solve_sound_speed_scale", 0),
    ("solve_lever_arm", None),
]
JOINT_BAD = [("sound_model", "ray"), ("sigma_travel_time_s", 0.0), ("bias_s", float("nan")), ("speed_mps", -1.0),
             ("solve_travel_time_bias", "yes"), ("solve_sound_speed_scale", 1)]


@pytest.mark.parametrize("cls, option, value", [(LsqCalibrator, o, v) for o, v in LSQ_BAD]
                         + [(BoxIn, o, v) for o, v in BOXIN_BAD] + [(JointCalibrator, o, v) for o, v in JOINT_BAD]
                         + [(JointCalibrator, o, v) for o, v in BAD_OPTIONS[:6]])
def test_bad_option_values_name_the_option(cls, option, value):
    with pytest.raises(ValueError) as e:
        cls(**{option: value})
    assert option in str(e.value)


def test_prior_block_checks_its_values():
    with pytest.raises(ValueError, match="positive"):
        PriorBlock([3], [0.0], [0.0])
    with pytest.raises(ValueError, match="finite"):
        PriorBlock([3], [float("nan")], [1.0])


def test_cramer_rao_shares_the_fit_path():
    """The bound's sigmas are the fit's formula at a variance factor of 1: a noise-free
    survey fitted at the truth reports (sigma / sigma0) the bound; a singular pattern says so."""
    sc = plan_scenario("chen2013")
    crb = cramer_rao(sc, LsqCalibrator(), seed=0)
    from usblcal.simulate import NOISE_FREE
    sim = simulate_survey(dataclasses.replace(sc, noise=NOISE_FREE), np.random.default_rng(0))
    est = LsqCalibrator().fit(sim.survey, sc.transponder_n, sc.lever_arm_b)
    s0 = math.sqrt(est.solution_.variance_factor)
    for n in crb.names:
        assert est.sigma_[n] / s0 == pytest.approx(crb.sigma[n], rel=1e-3), n
    one = cramer_rao(plan_scenario("line:30,8"))
    assert any("gamma_deg is not separable" in w for w in one.warnings)


def test_singular_normal_equations_are_said():
    J = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 3.0], [1.0, 2.0, 1.0]])   # column 2 = 2 x column 1
    A = J.T @ J
    inv, singular = invert_information(A)
    assert singular
    np.testing.assert_allclose(A @ inv @ A, A, atol=1e-9)          # a generalised inverse
    inv, singular = invert_information(J[:, 1:].T @ J[:, 1:])
    assert not singular
    space = backbone.ParameterSpace([backbone.Param("a_m"), backbone.Param("b_m"), backbone.Param("c_m")])
    unc = backbone.uncertainty(np.eye(3), space, [0, 1, 2])
    assert backbone.parameter_warnings(space, [0, 1, 2], unc, singular=True)[0] == backbone.SINGULAR_WARNING


# ---- command line -----------------------------------------------------------------------------

def test_cli_unified_fit_options_and_former_flags(tmp_path, capsys):
    sim = _pings(5 * SIG_TT, outliers=0.05, seed=9)
    p, svp = tmp_path / "p.csv", tmp_path / "svp.csv"
    write_pings(sim.pings, p)
    PROFILE.to_frame().write_csv(svp)
    outs = {}
    for name, flags in (("new", ["--reject-sigma", "4", "--loss-scale", "1.345", "--sigma-travel-time", str(SIG_TT)]),
                        ("old", ["--reject-at", "4", "--sigma", str(SIG_TT)]),
                        ("none", ["--reject-sigma", "0", "--sigma", str(SIG_TT), "--max-iter", "30"])):
        out = tmp_path / f"{name}.json"
        assert main(["boxin", str(p), "--svp", str(svp), "--lever-arm", ",".join(map(str, LEVER)), "--solve-turnaround",
                     "--json", str(out)] + flags) == 0
        outs[name] = json.loads(out.read_text())
    capsys.readouterr()
    assert outs["new"]["parameters"] == outs["old"]["parameters"]
    assert outs["new"]["settings"]["reject_sigma"] == 4.0 and outs["none"]["settings"]["reject_sigma"] is None
    assert outs["none"]["settings"]["max_iter"] == 30 and outs["none"]["rejected"]["total"] == 0
    assert outs["new"]["rejected"]["total"] >= int(sim.outlier_mask.sum())
    assert 3.5 < outs["new"]["residuals"]["robust_spread"] < 7.0
    with pytest.raises(SystemExit) as ei:
        main(["boxin", str(p), "--svp", str(svp), "--reject-sigma", "-1"])
    assert ei.value.code == 2 and "--reject-sigma" in capsys.readouterr().err


def test_cli_calibrate_reject_alias(tmp_path, capsys):
    from usblcal.read.survey import write_survey
    sc = chen2013_trial(noise=Noise(outlier_fraction=0.02))
    path = write_survey(simulate_survey(sc, np.random.default_rng(8)).survey, tmp_path / "s.csv")
    T = ",".join(map(str, sc.transponder_n))
    L = ",".join(map(str, sc.lever_arm_b))
    res = {}
    for name, flags in (("old", ["--reject", "3.5"]), ("new", ["--reject-sigma", "3.5", "--loss-scale", "3"])):
        out = tmp_path / f"{name}.json"
        assert main(["calibrate", str(path), f"--transponder={T}", f"--lever-arm={L}", "--method", "lsq", "--json",
                     str(out)] + flags) == 0
        res[name] = json.loads(out.read_text())
    capsys.readouterr()
    assert res["old"]["parameters"] == res["new"]["parameters"]
    assert res["old"]["rejected"]["bound_sigma"] == 3.5 == res["old"]["settings"]["reject_sigma"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["calibrate", str(path), f"--transponder={T}", f"--lever-arm={L}", "--method", "lsq",
                     "--reject-sigma", "0"]) == 0
    assert "rejected" in capsys.readouterr().out
