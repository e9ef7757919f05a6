"""Field patterns, the system's output (current alignment, fixes forms) and noise defaults of
``usblcal simulate`` (docs/simulate.md, 'Field patterns')."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
from scipy.spatial.transform import Rotation

from usblcal import calibrate
from usblcal.cli import main
from usblcal.frames import C_bt2misalignment, attitude2C_nb, levelled2raw, misalignment2C_bt, predict_fix, rot_z, rotate
from usblcal.report.export import VENDORS
from usblcal.simulate import (
    FIELD_NOISE,
    NOISE_FREE,
    CirclePlan,
    LinePlan,
    Noise,
    StationPlan,
    alignment_values,
    chen2013_trial,
    current_rotation,
    field_output,
    field_scenario,
    fixes_table,
    pattern,
    residual_misalignment,
    simulate_survey,
    system_output,
)
from usblcal.simulate.names import FIXES_FORM_NAMES, NOISE_NAMES, PATTERNS

DEPTH = 150.0


def _ends(leg: LinePlan) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (E, N) of a planned line relative to the transponder (no wander)."""
    th = np.radians(leg.course_deg)
    x_c, y_c = np.array([np.cos(th), -np.sin(th)]), np.array([np.sin(th), np.cos(th)])
    a, b = leg.extent_m
    return leg.offset_m * x_c + a * y_c, leg.offset_m * x_c + b * y_c


def _sim(name: str, noise=NOISE_FREE, seed: int = 3, **kw):
    sc = field_scenario(name, DEPTH, noise=noise, **kw)
    return sc, simulate_survey(sc, np.random.default_rng(seed))


# ----------------------------------------------------------------------------- geometry

def test_spin_turns_over_the_transponder_through_equal_headings():
    (leg,) = pattern("spin", DEPTH)
    assert isinstance(leg, StationPlan) and leg.offset_en_m == (0.0, 0.0)
    np.testing.assert_allclose(leg.headings_deg, np.arange(8) * 45.0)
    assert pattern("spin", DEPTH, headings=6)[0].headings_deg == (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)
    sc, sim = _sim("spin", station_fixes=20)
    s = sim.survey
    assert len(s) == 8 * 20
    # each block of 20 fixes holds one heading, within the slow heading wander (0.5 deg)
    for k, h in enumerate(np.arange(8) * 45.0):
        d = (s.heading[20 * k: 20 * (k + 1)] - h + 180.0) % 360.0 - 180.0
        assert np.abs(d).max() <= sc.motion.heading_wander_deg + 1e-9
    # the transceiver stays over the transponder (drift 0.5 m)
    p_tr = s.p_n + rotate(attitude2C_nb(s.heading, s.pitch, s.roll), np.asarray(sc.lever_arm_b))
    assert np.hypot(*(p_tr[:, :2] - np.asarray(sc.transponder_n[:2])).T).max() < 1.0


def test_star_lines_pass_through_the_transponder_at_their_headings():
    legs = pattern("star", DEPTH)
    np.testing.assert_allclose([leg.course_deg for leg in legs], np.arange(8) * 45.0)
    assert all(leg.offset_m == 0.0 and leg.extent_m == (-DEPTH, DEPTH) for leg in legs)
    sc, sim = _sim("star", headings=4, size_m=80.0)
    s = sim.survey
    assert list(s.line_labels) == ["S1", "S2", "S3", "S4"]
    p_tr = s.p_n + rotate(attitude2C_nb(s.heading, s.pitch, s.roll), np.asarray(sc.lever_arm_b))
    h = p_tr[:, :2] - np.asarray(sc.transponder_n[:2])
    for lab, course in zip(s.line_labels, (0.0, 90.0, 180.0, 270.0)):
        m = s.line == lab
        d = h[m][-1] - h[m][0]
        assert abs((np.degrees(np.arctan2(d[0], d[1])) - course + 180.0) % 360.0 - 180.0) < 0.01
        th = np.radians(course)                         # passes over the transponder: no offset across it
        assert np.abs(h[m] @ np.array([np.cos(th), -np.sin(th)])).max() < 1e-6
        assert np.hypot(*h[m].T).min() <= 1.5
        assert 158.0 < np.hypot(*d) <= 160.0           # 2 x 80 m


def test_box_lines_join_at_its_corners():
    legs = pattern("box", DEPTH)
    half = DEPTH / 2
    corners = {(sx * half, sy * half) for sx in (-1, 1) for sy in (-1, 1)}
    ends = [_ends(leg) for leg in legs]
    assert {tuple(np.round(a, 9)) for a, _ in ends} == corners
    for k in range(4):                                  # each line ends where the next begins
        np.testing.assert_allclose(ends[k][1], ends[(k + 1) % 4][0], atol=1e-9)
    sizes = [_ends(leg)[1] - _ends(leg)[0] for leg in pattern("box", DEPTH, size_m=40.0)]
    np.testing.assert_allclose(np.hypot(*np.array(sizes).T), 80.0)


def test_cardinal_stations_north_east_south_west_at_half_the_depth():
    legs = pattern("cardinal", DEPTH)
    assert [leg.offset_en_m for leg in legs] == [(0.0, 75.0), (75.0, 0.0), (0.0, -75.0), (-75.0, 0.0)]
    assert all(leg.headings_deg == (0.0, 90.0, 180.0, 270.0) and leg.fixes_per_heading == 100 for leg in legs)
    assert pattern("cardinal", DEPTH, size_m=30.0, headings=8)[1].offset_en_m == (30.0, 0.0)


def test_lines_default_is_the_chen2013_trial_and_scales_with_depth():
    assert field_scenario(noise="chen2013") == chen2013_trial()
    legs = pattern("lines", 2 * 297.09)
    assert [leg.half_length_m for leg in legs] == pytest.approx([600.0] * 8)
    assert [leg.offset_m for leg in legs] == pytest.approx([2 * d.offset_m for d in chen2013_trial().lines])


def test_pattern_settings_it_has_no_use_for_are_refused():
    with pytest.raises(ValueError, match="spin has no size"):
        pattern("spin", size_m=10.0)
    with pytest.raises(ValueError, match="headings apply to"):
        pattern("box", headings=6)
    with pytest.raises(ValueError, match="station_fixes apply"):
        pattern("star", station_fixes=30)
    with pytest.raises(ValueError, match="pattern must be one of"):
        pattern("spiral")
    with pytest.raises(ValueError, match="no lines"):
        field_scenario("cardinal", line_extent_m=(-100.0, 200.0))


def test_the_names_module_matches_the_library():
    from usblcal.simulate import NOISE_PRESETS
    from usblcal.simulate.system import FIXES_FORMS
    assert tuple(FIXES_FORMS) == FIXES_FORM_NAMES and tuple(NOISE_PRESETS) == NOISE_NAMES
    assert len(PATTERNS) == 5


# ----------------------------------------------------------------------------- recovery

@pytest.mark.parametrize("name,methods", [("lines", ("line", "lsq")), ("box", ("line", "lsq")),
                                          ("star", ("line", "lsq")), ("cardinal", ("lsq",)), ("spin", ("lsq",))])
def test_noise_free_patterns_give_back_the_truth_through_calibrate(name, methods):
    sc, sim = _sim(name, misalignment_deg=(-1.3, 2.2, 0.7))
    for method in methods:
        cal = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b, method=method).calibration
        err = np.array([cal.alpha_deg, cal.beta_deg, cal.gamma_deg]) - (-1.3, 2.2, 0.7)
        assert np.abs(err).max() < 1e-4, (name, method, err)


def test_default_noise_is_realistic_and_recovers_the_truth_within_its_sigma():
    nz = FIELD_NOISE
    assert 0.1 <= nz.sigma_angle_deg <= 0.2 and 0.1 <= nz.sigma_range_m <= 0.2
    assert 0.02 <= nz.sigma_heading_deg <= 0.05 and 0.01 <= nz.sigma_pitch_deg <= 0.02
    assert 0.01 <= nz.sigma_roll_deg <= 0.02 and 0.02 <= nz.sigma_gnss_h_m <= 0.5
    assert field_scenario("cardinal").noise == FIELD_NOISE
    sc, sim = _sim("cardinal", noise="field", seed=11)
    clean = _sim("cardinal", seed=11)[1].survey
    assert np.abs(sim.survey.r_t - clean.r_t).max() > 0.05       # noise is there
    cal = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b, method="lsq").calibration
    err = np.array([cal.alpha_deg, cal.beta_deg, cal.gamma_deg]) - np.array(sc.misalignment_deg)
    sigma = np.sqrt(np.diag(cal.angle_covariance()))
    assert np.all(np.abs(err) < 4 * sigma), (err, sigma)
    assert np.all(sigma < 0.05)


# ----------------------------------------------------------------------------- the system's output

def _vendor_rotation(key: str, values: dict) -> np.ndarray:
    """The rotation each convention's words give (export.py's table written out by hand)."""
    FRD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    h, p, r = (values.get(k, 0.0) for k in ("heading", "pitch", "roll"))
    if key == "usblcal":
        return misalignment2C_bt(values["alpha"], values["beta"], values["gamma"])
    if key == "kongsberg":      # X forward, Y starboard, Z down: Rz(h) Ry(p) Rx(r), all right-handed
        return FRD.T @ Rotation.from_euler("ZYX", [h, p, r], degrees=True).as_matrix() @ FRD
    if key == "qinsy":          # APOS with every sign reversed
        return FRD.T @ Rotation.from_euler("ZYX", [-h, -p, -r], degrees=True).as_matrix() @ FRD
    # sonardyne, eiva (assumed): an attitude, heading clockwise: C_nb-style Rz(-h) Rx(p) Ry(r)
    return attitude2C_nb(h, p, r)


@pytest.mark.parametrize("key", [v.key for v in VENDORS])
def test_current_alignment_in_each_convention_is_the_composed_rotation(key):
    c = next(v for v in VENDORS if v.key == key)
    values = dict(zip(c.names, (1.7, -0.8, 0.6)))
    C_e = current_rotation(values, key)
    np.testing.assert_allclose(C_e, _vendor_rotation(key, values), atol=1e-12)
    sc, sim = _sim("box", misalignment_deg=(0.9, 2.5, -1.1))
    out = system_output(sim.survey, values, key)
    np.testing.assert_allclose(out.r_t, rotate(C_e, sim.survey.r_t), atol=1e-12)
    res = residual_misalignment(sc.misalignment_deg, values, key)
    np.testing.assert_allclose(misalignment2C_bt(*res), misalignment2C_bt(0.9, 2.5, -1.1) @ C_e.T, atol=1e-12)
    cal = calibrate(out, sc.transponder_n, sc.lever_arm_b, method="lsq").calibration
    np.testing.assert_allclose([cal.alpha_deg, cal.beta_deg, cal.gamma_deg], res, atol=1e-6)
    # entering the truth in usblcal's own convention leaves nothing to calibrate
    if key == "usblcal":
        zero = system_output(sim.survey, dict(zip(c.names, sc.misalignment_deg)), key)
        cal = calibrate(zero, sc.transponder_n, sc.lever_arm_b, method="lsq").calibration
        np.testing.assert_allclose([cal.alpha_deg, cal.beta_deg, cal.gamma_deg], 0.0, atol=1e-6)


def test_alignment_text_is_read_by_one_function_that_names_what_is_wrong():
    assert alignment_values("heading=1.5, roll=-0.25", "kongsberg") == {"heading": 1.5, "pitch": 0.0, "roll": -0.25}
    assert alignment_values("heading=1,pitch=2,roll=3") == {"alpha": 1.0, "beta": 2.0, "gamma": 3.0}
    for text, why in (("heading=1,heading=2", "given twice"), ("yaw=1", "no angle named 'yaw'"),
                      ("heading=abc", "not a number"), ("heading", "not NAME=VALUE"), ("pitch=400", "between"),
                      ("", "NAME=VALUE items")):
        with pytest.raises(ValueError, match=why):
            alignment_values(text, "kongsberg")
    with pytest.raises(ValueError, match="unknown target system"):
        alignment_values("heading=1", "furuno")


@pytest.mark.parametrize("form", FIXES_FORM_NAMES)
def test_every_fixes_form_round_trips_through_the_frames_functions(form):
    sc, sim = _sim("star", noise="field", headings=4, size_m=60.0)
    s = sim.survey
    t = fixes_table(s, form, sc.lever_arm_b)
    cols = {"raw": ("x", "y", "z"), "levelled": ("x", "y", "z"), "north-up": ("fix_east", "fix_north", "fix_up"),
            "position": ("fix_easting", "fix_northing", "fix_height")}[form]
    v = t.select(cols).to_numpy()
    C_nb = attitude2C_nb(s.heading, s.pitch, s.roll)
    if form == "raw":
        back = v
        assert "fix_form" not in t.columns
    elif form == "levelled":
        back = levelled2raw(v, s.pitch, s.roll)
    elif form == "north-up":
        back = levelled2raw(rotate(rot_z(s.heading, degrees=True), v), s.pitch, s.roll)
    else:
        back = predict_fix(v, s.p_n, C_nb, sc.lever_arm_b)
    if form != "raw":
        assert t["fix_form"].unique().to_list() == [form]
        assert not {"x", "y", "z"} & set(t.columns) or form == "levelled"
    np.testing.assert_allclose(back, s.r_t, atol=1e-9)
    if form == "north-up":       # the levelled fix turned by heading: the raw fix resolved in n's axes
        np.testing.assert_allclose(v, rotate(C_nb, s.r_t), atol=1e-9)


# ----------------------------------------------------------------------------- the command line

def test_cli_pattern_current_alignment_and_fixes(tmp_path):
    out = tmp_path / "c.csv"
    assert main(["simulate", "--out", str(out), "--pattern", "cardinal", "--depth", "120", "--station-fixes", "30",
                 "--current-alignment", "heading=2,pitch=-1", "--current-system", "kongsberg",
                 "--fixes", "levelled", "--noise", "none", "--seed", "2"]) == 0
    truth = json.loads((tmp_path / "c.truth.json").read_text())
    assert truth["fixes_form"] == "levelled" and truth["n_fixes"] == 4 * 4 * 30
    assert truth["current_alignment"] == {"system": "kongsberg", "values_deg": {"heading": 2.0, "pitch": -1.0,
                                                                                 "roll": 0.0}}
    df = pl.read_csv(out)
    assert df["fix_form"].unique().to_list() == ["levelled"]
    assert main(["calibrate", str(out), "--levelled", "--method", "lsq", "--transponder",
                 ",".join(map(str, truth["transponder_n"])), "--lever-arm", "3.5,-2,-7",
                 "--json", str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    got = [r[f"{k}_deg"] for k in ("alpha", "beta", "gamma")]
    np.testing.assert_allclose(got, truth["residual_deg"], atol=1e-5)


def test_cli_refuses_what_does_not_fit_together(tmp_path, capsys):
    out = str(tmp_path / "x.csv")
    assert main(["simulate", "--out", out, "--current-system", "kongsberg"]) != 0
    assert "give the alignment too" in capsys.readouterr().err
    assert main(["simulate", "--out", out, "--current-alignment", "hdg=1", "--current-system", "kongsberg"]) != 0
    assert "no angle named 'hdg'" in capsys.readouterr().err
    assert main(["simulate", "--out", out, "--pattern", "spin", "--size", "10"]) != 0
    assert "spin has no size" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


def test_noise_none_and_noise_free_agree(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", "--out", str(a), "--noise", "none", "--pattern", "box"]) == 0
    assert main(["simulate", "--out", str(b), "--noise-free", "--pattern", "box"]) == 0
    assert pl.read_csv(a).equals(pl.read_csv(b))
    assert json.loads((tmp_path / "a.truth.json").read_text())["scenario"]["noise"] == Noise(
        sigma_range_m=0, sigma_angle_deg=0, sigma_heading_deg=0, sigma_pitch_deg=0, sigma_roll_deg=0, sigma_gnss_h_m=0,
        sigma_gnss_v_m=0, outlier_fraction=0).__dict__


def test_circle_and_line_plans_still_simulate():
    from usblcal.simulate import Scenario
    sc = Scenario(lines=[LinePlan("L1", 30.0, 10.0), CirclePlan("C1", radius_m=80.0)], transponder_n=(0.0, 0.0, -100.0))
    out = field_output(simulate_survey(sc, np.random.default_rng(0)), fixes="position")
    assert out.table.height == len(out.output) and out.truth["residual_deg"] == pytest.approx(list(sc.misalignment_deg))
    assert C_bt2misalignment(np.eye(3))[0] == 0.0
