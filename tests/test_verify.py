"""Verification: a spin and reciprocal transit lines at 300 m depth pass with the exact
calibration and fail with a 1 deg residual in any of the three angles."""

from __future__ import annotations

import json

import numpy as np

from usblcal.calibration import Calibration
import pytest

from usblcal._io import write_json_atomic
from usblcal.cli import main
from usblcal.read.survey import write_survey
from usblcal.simulate import CirclePlan, LinePlan, Noise, Scenario, simulate_survey, spin
from usblcal.verify import VerifyThresholds, heading_groups, reciprocal_pairs, verify

T = (1000.0, 2000.0, -300.0)
MIS = (1.2, -0.8, 2.5)
# a HiPAP-class USBL: 0.05 deg and 0.1 m (with Chen's (2013) 0.25 deg, 95 % of fixes cannot be
# within 0.3 % of slant range even with a perfect calibration: 2.45 x 0.25 deg = 1.07 %)
NOISE = Noise(sigma_range_m=0.1, sigma_angle_deg=0.05, sigma_heading_deg=0.05)


def scenario(mis=MIS):
    lines = [spin(fixes_per_heading=50)] + [LinePlan(lab, c, 0.0, half_length_m=160.0, speed_mps=1.0)
                                            for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0), ("W", 270.0))]
    return Scenario(lines=lines, transponder_n=T, misalignment_deg=mis, noise=NOISE)


@pytest.fixture(scope="module")
def sims():
    sc = scenario()
    return sc, [simulate_survey(sc, np.random.default_rng(100 + i)) for i in range(3)]


def test_passes_with_exact_calibration(sims):
    sc, runs = sims
    for sim in runs:
        r = verify(sim.survey, Calibration(MIS, T, sc.lever_arm_b))
        assert r.legs == {"SPIN": "station", "N": "line", "S": "line", "E": "line", "W": "line"}
        names = [c.check for c in r.checks]
        assert names.count("spin: fixes within limit") == 1 and names.count("transit: lines agree") == 2
        assert names.count("transit: two sides agree") == 2
        assert r.passed, r.table()
        spin_share = next(c for c in r.checks if c.check == "spin: fixes within limit")
        assert spin_share.measured >= 95.0
        heads = next(c for c in r.checks if c.check == "spin: heading means").detail["headings"]
        assert len(heads) == 8 and all(h["n_fixes"] == 50 for h in heads)


@pytest.mark.parametrize("residual, failing", [
    ((1.0, 0.0, 0.0), {"transit: two sides agree"}),                                       # heading
    ((0.0, 1.0, 0.0), {"spin: fixes within limit", "spin: heading means", "transit: lines agree"}),   # pitch
    ((0.0, 0.0, 1.0), {"spin: fixes within limit", "spin: heading means", "transit: lines agree"}),   # roll
], ids=["alpha", "beta", "gamma"])
def test_fails_with_one_degree_residual(sims, residual, failing):
    sc, runs = sims
    for sim in runs:
        r = verify(sim.survey, Calibration(np.add(MIS, residual), T, sc.lever_arm_b))
        assert not r.passed
        assert {c.check for c in r.checks if not c.passed} == failing, r.table()
    # size of the effect: roll/pitch 1 deg at 300 m moves each heading's mean ~ 300 tan(1 deg) = 5.2 m
    if residual[0] == 0.0:
        worst = next(c for c in r.checks if c.check == "spin: heading means")
        off = max(h["offset_m"] for h in worst.detail["headings"])
        assert 4.5 < off < 6.0
    else:   # heading 1 deg on +-160 m lines: sides differ by ~ 2 x mean|s| x 1 deg = 2.8 m
        d = [c.detail["difference_m"] for c in r.checks if c.check == "transit: two sides agree"]
        assert all(2.2 < x < 3.4 for x in d)


def test_thresholds_settable(sims):
    sc, runs = sims
    s = runs[0].survey
    assert not verify(s, Calibration(MIS, T, sc.lever_arm_b), VerifyThresholds(spin_heading_mean_pct=0.001)).passed
    # a 1 deg roll residual passes the share criterion once the allowance covers ~5.2 m of offset
    loose = VerifyThresholds(surface_error_m=8.0, spin_heading_mean_pct=3.0, transit_agree_pct=5.0)
    assert verify(s, Calibration(np.add(MIS, (0, 0, 1.0)), T, sc.lever_arm_b), loose).passed
    with pytest.raises(ValueError):
        VerifyThresholds(reference="median")
    r = verify(s, Calibration(MIS, T, sc.lever_arm_b), VerifyThresholds(reference="known"))
    assert r.passed


def test_named_legs_and_unknown_leg(sims):
    sc, runs = sims
    s = runs[0].survey
    r = verify(s, Calibration(MIS, T, sc.lever_arm_b), spin_legs=["SPIN"], transit_pairs=[("N", "S")])
    assert [c.subject for c in r.checks] == ["SPIN", "SPIN", "N/S", "N/S"]
    with pytest.raises(ValueError, match="no leg 'X'"):
        verify(s, Calibration(MIS, T, sc.lever_arm_b), spin_legs=["X"])


def test_heading_groups_and_pairs():
    g = heading_groups(np.array([359.0, 1.0, 2.0, 44.0, 46.0, 90.0, 91.0, 180.0, 181.0, 179.0]), 10.0)
    assert g[0] == g[1] == g[2] and g[3] == g[4] and g[5] == g[6] and g[7] == g[8] == g[9]
    assert len(set(g)) == 4
    assert (heading_groups(np.arange(0.0, 360.0, 2.0), 10.0) == 0).all()
    assert reciprocal_pairs({"A": 0.0, "B": 178.0, "C": 90.0, "D": 275.0, "E": 45.0}, 20.0) == [("A", "B"), ("C", "D")]


def test_cli_json_and_exit_codes(sims, tmp_path, capsys):
    sc, runs = sims
    survey = tmp_path / "verify.csv"
    write_survey(runs[0].survey, survey)
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    from usblcal.frames import CONVENTION
    for path, ang in ((good, MIS), (bad, np.add(MIS, (0, 1.0, 0)))):
        write_json_atomic(path, {"alpha_deg": ang[0], "beta_deg": ang[1], "gamma_deg": ang[2], "convention": CONVENTION,
                                 "transponder_n": list(T), "lever_arm_b": list(sc.lever_arm_b), "lines": []})
    out = tmp_path / "checks.json"
    assert main(["verify", str(survey), "--calibration", str(good), "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["passed"] is True and len(d["checks"]) == 6 and d["thresholds"]["spin_share_pct"] == 95.0
    assert "overall: PASS" in capsys.readouterr().out
    assert main(["verify", str(survey), "--calibration", str(bad), "--json", str(out)]) == 1
    assert json.loads(out.read_text())["passed"] is False
    assert main(["verify", str(survey), "--calibration", str(bad), "--limit", "spin_heading_mean_pct=3",
                 "--limit", "spin_radius_pct=3", "--limit", "transit_agree_pct=5"]) == 0


def test_circle_is_neither_station_nor_line():
    sc = scenario()
    sc.lines.append(CirclePlan("C", radius_m=150.0))
    sim = simulate_survey(sc, np.random.default_rng(3))
    r = verify(sim.survey, Calibration(MIS, T, sc.lever_arm_b))
    assert r.legs["C"] == "other" and r.passed
    assert any("legs not used by any check: C (other)" in w for w in r.warnings)
    assert all("C" not in c.subject.split("/") for c in r.checks)


def test_report_shows_spin_figure_and_checks(sims):
    from usblcal.frames import CONVENTION
    from usblcal.report.html import _checks_section, report_figures
    from usblcal.report.sections import verdicts
    sc, runs = sims
    s = runs[0].survey
    result = {"alpha_deg": MIS[0], "beta_deg": MIS[1], "gamma_deg": MIS[2], "convention": CONVENTION,
              "transponder_n": list(T), "lever_arm_b": list(sc.lever_arm_b), "lines": []}
    ids = [fid for fid, _, _ in report_figures(result, s)]
    assert "fig03-spin-SPIN" in ids and "fig08-tracks" in ids
    v = verify(s, Calibration(np.add(MIS, (0, 1.0, 0)), T, sc.lever_arm_b)).to_dict()
    html = _checks_section([], v["checks"], verdicts([], v["checks"]), False, None, v["warnings"])
    n_fail = sum(not c["passed"] for c in v["checks"])
    assert n_fail == 4 and "class=fail id=checks-verification>Verification: FAIL" in html
    assert html.count("<td class=\"fail\">FAIL</td>") == n_fail


def test_range_scale_of_the_calibration_is_applied(sims):
    """Fixes 1 % long (a sound-speed error): the two sides of a transit move apart along the
    track (~2 x 80 m x 1 % = 1.6 m) and fail, unless the calibration's range scale is applied."""
    from dataclasses import replace
    sc, runs = sims
    s = replace(runs[0].survey, r_t=runs[0].survey.r_t * 1.01)
    r = verify(s, Calibration(MIS, T, sc.lever_arm_b))
    assert {c.check for c in r.checks if not c.passed} == {"transit: two sides agree"}
    ok = verify(s, Calibration(MIS, T, sc.lever_arm_b, range_scale=1.01))
    assert ok.passed and ok.to_dict()["range_scale"] == 1.01
    with pytest.raises(ValueError):
        verify(s, Calibration(MIS, T, sc.lever_arm_b, range_scale=0.0))


@pytest.mark.parametrize("cmd", ["verify", "report"])
def test_cli_help(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "RESULT.json" in out
    # the limits are one option, listed by `usblcal limits`; their own options are hidden
    assert "--limit NAME=VALUE" in out and "--spin-radius-pct" not in out and "--residual-sd-m" not in out
    assert main(["limits"]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if ln.split()[:1] == ["spin_radius_pct"])
    assert row.split()[1:3] == ["0.3", "%"]
