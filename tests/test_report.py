"""The HTML report: content against the result it reports, the least-squares sections when
the keys are present, no survey, the CLI, data quality and residuals."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest

from usblcal.api import calibrate
from usblcal.cli import main
from usblcal.frames import misalignment2C_bt
from usblcal.read.survey import write_survey
from usblcal.report.export import DOUBLE_CORRECTION_WARNING, vendor
from usblcal.report.html import build_report, data_quality, report_figures
from usblcal.geometry import circular_stats_deg
from usblcal.calibration import Calibration
from usblcal.report.summary import fix_accounting
from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey


@pytest.fixture(scope="module")
def line_case():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(7))
    t = sim.truth
    cal = calibrate(sim.survey, t["transponder_n"], t["lever_arm_b"])
    return sim, cal.to_dict()


@pytest.fixture(scope="module")
def line_html(line_case, tmp_path_factory):
    """The report written by ``usblcal calibrate --json --report`` on the line-method case's survey."""
    sim, result = line_case
    t = sim.truth
    d = tmp_path_factory.mktemp("cal")
    write_survey(sim.survey, d / "s.csv")
    assert main(["calibrate", str(d / "s.csv"), "--transponder=" + ",".join(map(str, t["transponder_n"])),
                 "--lever-arm=" + ",".join(map(str, t["lever_arm_b"])), "--json", str(d / "r.json"),
                 "--report", str(d / "r.html")]) == 0
    assert json.loads((d / "r.json").read_text())["alpha_deg"] == pytest.approx(result["alpha_deg"], abs=1e-9)
    return (d / "r.html").read_text()


def _lsq(result: dict) -> dict:
    """A least-squares result per the JSON contract (values made up around the line method's)."""
    d = copy.deepcopy(result)
    d.pop("calibration", None)          # a version-1 result (the top-level keys only)
    d.pop("result_version", None)
    d["method"] = "lsq"
    d["lines"] = [{"line": ln["line"], "n_fixes": ln["n_fixes"]} for ln in d["lines"]]
    d.pop("lines_used", None)
    names = ["alpha_deg", "beta_deg", "gamma_deg", "range_scale"]
    d["parameters"] = {"alpha_deg": d["alpha_deg"], "beta_deg": d["beta_deg"], "gamma_deg": d["gamma_deg"],
                       "range_scale": 1.002}
    d["sigma"] = {"alpha_deg": 0.0123, "beta_deg": 0.0045, "gamma_deg": 0.0067, "range_scale": 0.0004}
    d["correlation"] = {"names": names, "matrix": [[1, 0.1, 0, 0], [0.1, 1, 0.95, 0], [0, 0.95, 1, 0], [0, 0, 0, 1]]}
    d["residuals"] = {"rms_m": {"x": 1.1, "y": 1.2, "z": 0.3}, "rms_pct_slant_range": {"x": 0.33, "y": 0.36, "z": 0.09},
                      "n_used": 1590}
    d["rejected"] = {"total": 18, "by_reason": {"outlier > 3 sigma": 15, "attitude gap": 3}}
    d["warnings"] = ["beta and gamma are correlated 0.95: poorly separated"]
    return d


def test_report_content_matches_result(line_case, line_html):
    sim, result = line_case
    html = line_html
    assert html.startswith("<!DOCTYPE html>")
    for sec in ("summary", "export", "checks", "positioning", "quality", "lines", "history", "figures"):
        assert f"<h2 id={sec}>" in html
    # self-contained: nothing fetched
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
    assert "<script" not in html and "<link" not in html
    imgs = re.findall(r'<img [^>]*src="([^"]+)"', html)
    assert len(imgs) == 15 and all(s.startswith("data:image/png;base64,") for s in imgs)
    # the summary's numbers are the result's, with the line method's 1-sigma (SE of the mean of 8 lines)
    for k in ("alpha_deg", "beta_deg", "gamma_deg"):
        assert f"{result[k]:+.4f}" in html
        se = result["std_deg"][k[:-4]] / math.sqrt(8)
        assert f"± {se:.4f}" in html
    # the values to enter are the converted ones, with the warning
    k = vendor("kongsberg").convert(result["alpha_deg"], result["beta_deg"], result["gamma_deg"])
    assert f"<b>{k['heading']:+.4f}</b>" in html and f"<b>{k['roll']:+.4f}</b>" in html
    assert DOUBLE_CORRECTION_WARNING.split(":")[0] in html and html.count("UNCONFIRMED") == 4
    # the reciprocal lines of Chen's (2013) trial are checked on the survey itself
    assert "transit: lines agree" in html and "calibration: residual SD" in html
    assert f"{1608} used of {1608}" in html


def test_report_content_decides_what_the_page_shows(line_case):
    """report_content decides (positioning, checks, verdicts); render_report only draws it: the
    positioning is the survey's, the spin and transit checks are run on it as calibration QC,
    and without a survey only the result's stored figures are shown."""
    from usblcal.report.content import report_content
    from usblcal.report.html import render_report
    sim, result = line_case
    c = report_content(result, sim.survey)
    cal = Calibration.from_dict(result)
    assert c.after["drms_m"] == pytest.approx(cal.positioning(sim.survey).to_dict()["drms_m"], rel=1e-12)
    assert c.checks_run_here and c.verification is None
    assert any(q["check"].startswith("transit") for q in c.qc)
    assert render_report(c, figures=False, run_id="r1") == build_report(result, sim.survey, figures=False, run_id="r1")
    assert report_content(result, None).after == result["positioning"]["after"]   # the stored figures
    bare = report_content({k: v for k, v in result.items() if k != "positioning"}, None)
    assert bare.before is None and bare.after is None and not bare.checks_run_here
    assert not any(q["check"].startswith("transit") for q in bare.qc)


def test_least_squares_sections(line_case):
    sim, result = line_case
    html = build_report(_lsq(result), None)
    assert "<h2 id=lsq>" in html and "Correlations" in html and "range_scale" in html
    assert "± 0.0123" in html and "least-squares 1-sigma" in html
    assert "15 outlier &gt; 3 sigma; 3 attitude gap" in html and "1590 used of 1608" in html
    assert "class=fail>+0.950" in html                     # a strong correlation is marked
    assert "<h2 id=history>" not in html and "<h2 id=figures>" not in html   # no history, no survey
    assert "calibration: range_scale" in html
    assert "poorly separated" in html


def test_least_squares_variance_test_row(line_case):
    """The chi-square test in words; a result JSON's odd values are shown as text, escaped."""
    _, result = line_case
    d = _lsq(result)
    d["variance_test"] = {"chi2": 52100.0, "dof": 4812.0, "variance_factor": 10.8, "p_upper": 0.0, "p_lower": 1.0,
                          "alpha": 0.001, "verdict": "too_large", "consistent": False}
    html = build_report(d, None)
    assert "variance test" in html and "INCONSISTENT: residuals larger" in html and "on 4812 degrees" in html
    d["variance_test"] = {"chi2": "<b>x</b>", "dof": None, "p_upper": [1], "verdict": "<script>"}
    html = build_report(d, None)
    assert "&lt;script&gt;" in html and "<script" not in html and "&lt;b&gt;x" in html


def test_least_squares_with_survey_has_no_iteration_figure(line_case):
    sim, result = line_case
    ids = [fid for fid, _, _ in report_figures(_lsq(result), sim.survey)]
    assert not any("iterations" in i for i in ids) and "fig07-tracks" in ids and "fig03-residuals-heading" in ids


def test_summary_helpers(line_case):
    _, result = line_case
    cal = Calibration.from_dict(result)
    assert cal.sigma("beta_deg") == pytest.approx(result["std_deg"]["beta"] / math.sqrt(8), rel=1e-9)
    assert "standard error of the mean of 8 line estimates" in cal.covariance_source
    r = copy.deepcopy(result)
    r["lines_used"] = [ln["line"] for ln in r["lines"]][1:]
    acc = fix_accounting(r)
    n0 = r["lines"][0]["n_fixes"]
    assert acc["rejected"] == {"line left out of the mean (not converged)": n0} and acc["used"] == acc["total"] - n0
    one = {k: v for k, v in result.items() if k != "calibration"}
    assert Calibration.from_dict(dict(one, lines=one["lines"][:1], lines_used=None)).sigma("alpha_deg") is None
    m, sd = circular_stats_deg([359.0, 1.0, 3.0, 357.0])
    assert min(m, 360 - m) < 1e-9 and 2.0 < sd < 2.5


def test_bad_result_rejected():
    with pytest.raises(ValueError, match="alpha_deg"):
        build_report({"beta_deg": 1.0, "gamma_deg": 1.0})
    with pytest.raises(ValueError, match="must be a finite number"):
        build_report({"alpha_deg": float("nan"), "beta_deg": 1.0, "gamma_deg": 1.0})


def test_data_quality_finds_gaps(line_case):
    sim, _ = line_case
    s = sim.survey
    idx = s.line_indices()["L2"]
    t = s.time.copy()
    t[idx[50:]] += 100.0
    s2 = type(s)(t, s.line, s.p_n, s.heading, s.pitch, s.roll, s.r_t, s.source, s.time_is_utc, dict(s.meta))
    q = data_quality(s2)
    assert q["legs"]["L2"]["n_gaps"] == 1 and q["legs"]["L2"]["max_gap_s"] == pytest.approx(102.0)
    assert q["legs"]["L1"]["n_gaps"] == 0 and q["legs"]["L1"]["n_fixes"] == len(s.line_indices()["L1"])
    mean_hdg, _ = circular_stats_deg(s.heading[s.line_indices()["L1"]])
    assert abs(((q["legs"]["L1"]["heading_deg"][0] - 358.5) + 180) % 360 - 180) < 3.0
    assert q["legs"]["L1"]["heading_deg"][0] == pytest.approx(mean_hdg)
    lo, mean, hi = q["pitch_deg"]
    assert lo == pytest.approx(s.pitch.min()) and hi == pytest.approx(s.pitch.max())


def test_residuals_vanish_with_true_calibration():
    # one pose a fix: the georeferencing keeps a fix's two-leg error (docs/least-squares.md)
    sim = simulate_survey(chen2013_trial(noise=NOISE_FREE, ship_motion=False), np.random.default_rng(1))
    t = sim.truth
    cal = Calibration((t["alpha_deg"], t["beta_deg"], t["gamma_deg"]), t["transponder_n"], t["lever_arm_b"])
    T = np.asarray(t["transponder_n"])
    assert np.abs(cal.georeference(sim.survey)[0] - T).max() < 1e-6
    assert np.abs(cal.georeference(sim.survey, calibrated=False)[0] - T).max() > 10.0


def test_cli_calibrate_and_report(line_case, tmp_path, capsys):
    sim, _ = line_case
    t = sim.truth
    survey = tmp_path / "s.csv"
    write_survey(sim.survey, survey)
    tr = ",".join(map(str, t["transponder_n"]))
    la = ",".join(map(str, t["lever_arm_b"]))
    rj = tmp_path / "r.json"
    assert main(["calibrate", str(survey), f"--transponder={tr}", f"--lever-arm={la}", "--json", str(rj)]) == 0
    assert main(["report", str(rj)]) == 0                    # no survey: summary and tables only
    html = (tmp_path / "r.html").read_text()
    assert "<h2 id=summary>" in html and "<figure" not in html
    assert f"{json.loads(rj.read_text())['alpha_deg']:+.4f}" in html
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"alpha_deg": 1, "beta_deg": 2, "gamma_deg": 3, "convention": "other"}))
    assert main(["report", str(bad)]) == 2
    assert "convention" in capsys.readouterr().err


def test_range_scale_applied_in_positioning():
    from dataclasses import replace
    from usblcal.frames import CONVENTION
    from usblcal.report.html import build_report
    # one pose a fix: the georeferencing keeps a fix's two-leg error (docs/least-squares.md)
    sim = simulate_survey(chen2013_trial(noise=NOISE_FREE, ship_motion=False), np.random.default_rng(2))
    t = sim.truth
    s = replace(sim.survey, r_t=sim.survey.r_t * 1.01)
    res = {"alpha_deg": t["alpha_deg"], "beta_deg": t["beta_deg"], "gamma_deg": t["gamma_deg"], "method": "lsq",
           "convention": CONVENTION, "transponder_n": t["transponder_n"], "lever_arm_b": t["lever_arm_b"],
           "parameters": {"range_scale": 1.01}, "sigma": {"alpha_deg": 0.01, "beta_deg": 0.01, "gamma_deg": 0.01},
           "lines": []}
    cal = Calibration.from_dict(res)
    assert cal.range_scale == 1.01
    assert np.abs(cal.georeference(s)[0] - np.asarray(t["transponder_n"])).max() < 1e-6
    html = build_report(res, s, run_checks=False, figures=False)
    assert "range scale 1.01000" in html
    m = re.search(r"<td class=\"l\">DRMS \(m\)</td><td>([\d.]+)</td><td>([\d.]+)</td>", html)
    assert float(m.group(1)) > 10 and float(m.group(2)) < 1e-3


@pytest.mark.slow
def test_cli_least_squares_report(line_case, tmp_path):
    """calibrate --method lsq --report: the least-squares sections, from the real estimator."""
    sim, _ = line_case
    t = sim.truth
    survey = tmp_path / "s.csv"
    write_survey(sim.survey, survey)
    rj, rh = tmp_path / "lsq.json", tmp_path / "lsq.html"
    assert main(["calibrate", str(survey), "--transponder=" + ",".join(map(str, t["transponder_n"])),
                 "--lever-arm=" + ",".join(map(str, t["lever_arm_b"])), "--method", "lsq", "--solve-range-scale",
                 "--json", str(rj), "--report", str(rh)]) == 0
    result = json.loads(rj.read_text())
    html = rh.read_text()
    assert "<h2 id=lsq>" in html and "Correlations" in html and "least-squares 1-sigma" in html
    assert f"± {result['sigma']['alpha_deg']:.4f}" in html
    assert "calibration: range_scale" in html and "as computed by the estimator" in html
    assert html.count("<img alt=") == 14      # no iterations figure (no history); 3 of the diagnostics
