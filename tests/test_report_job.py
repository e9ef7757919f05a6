"""The report's job sections (job and equipment, calibration record, sensor statistics,
sign-off), the job's metadata from the job file and --meta into the result JSON and the
report, calibration QC against verification in the headline and the checks section, the
thresholds with their sources, and verify's warning on the calibration survey itself."""

from __future__ import annotations

import dataclasses
import html as _html
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from usblcal.calibration import Calibration
from usblcal.cli import main
from usblcal.frames import CONVENTION
from usblcal.read.survey import read_survey, write_survey
from usblcal.report.html import build_report
from usblcal.report.job import JOB_FIELDS, JOB_LABELS, NOT_GIVEN, JobInfo, parse_meta
from usblcal.report.sections import NOT_IN_DATA
from usblcal.report.summary import angle_accuracy, sensor_statistics
from usblcal.simulate import LinePlan, Noise, Scenario, simulate_survey, spin
from usblcal.verify import (
    CalibrationThresholds,
    SanityThresholds,
    VerifyThresholds,
    check_inputs,
    same_survey,
    sources,
    survey_fingerprint,
    verify,
)

T = (1000.0, 2000.0, -300.0)
NOISE = Noise(sigma_range_m=0.1, sigma_angle_deg=0.05, sigma_heading_deg=0.05)      # HiPAP-class
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "job.toml"


def _scenario(mis):
    lines = [spin(fixes_per_heading=50)] + [LinePlan(lab, c, 0.0, half_length_m=160.0, speed_mps=1.0)
                                            for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0), ("W", 270.0))]
    return Scenario(lines=lines, transponder_n=T, misalignment_deg=mis, noise=NOISE)


def _result(mis, lever, **extra) -> dict:
    return {"alpha_deg": mis[0], "beta_deg": mis[1], "gamma_deg": mis[2], "convention": CONVENTION,
            "transponder_n": list(T), "lever_arm_b": list(lever), "lines": [], **extra}


def _text(fragment: str) -> str:
    return _html.unescape(re.sub(r"<[^>]+>", "", fragment)).strip()


def _row(page: str, label: str) -> str:
    """The text of the cell right of the left-hand cell ``label`` (the first such row)."""
    m = re.search(r"<tr><td class=\"l\">" + re.escape(_html.escape(label, quote=True)) + r"</td><td class=\"l\">(.*?)</td>",
                  page)
    assert m, f"no row {label!r}"
    return _text(m.group(1))


# ----------------------------------------------------------------------------- metadata


@pytest.fixture(scope="module")
def bare_result():
    return _result((0.5, -0.3, 0.4), (0.0, 0.0, 0.0))


_SIGNOFF = {"prepared_by": (0, 1), "prepared_date": (0, 2), "checked_by": (1, 1), "checked_date": (1, 2),
            "client_rep": (2, 1), "client_rep_date": (2, 2)}


def _signoff(page: str) -> list[list[str]]:
    sign = page[page.index("<h2 id=signoff>"):]
    rows = re.findall(r"<tr>(.*?)</tr>", sign)[1:]
    return [[_text(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", r)] for r in rows]


def _shown(page: str, name: str) -> str:
    """What the report shows for the metadata field ``name``: its row, or its sign-off cell."""
    if name in _SIGNOFF:
        r, c = _SIGNOFF[name]
        return _signoff(page)[r][c]
    return _row(page, JOB_LABELS[name])


@pytest.mark.parametrize("name", JOB_FIELDS)
def test_each_metadata_field_given_appears_absent_says_not_given(bare_result, name):
    value = f"value of {name} <&>"
    page = build_report(bare_result, job={name: value}, figures=False)
    assert _shown(page, name) == value
    empty = build_report(bare_result, job={}, figures=False)
    assert _html.escape(value) not in empty
    shown = _shown(empty, name)
    if name in ("transponder_source", "transponder_sigma", "svp_file"):
        # absent, these are said from the result (and say so), never left out
        assert shown == NOT_GIVEN or shown.endswith("(from the result)")
    else:
        assert shown == NOT_GIVEN


def test_sign_off_prints_names_dates_and_lines_to_sign(bare_result):
    job = {"prepared_by": "A. Chief", "prepared_date": "2026-12-16", "checked_by": "B. Checker",
           "client_rep": "C. Client", "client_rep_date": "2026-12-17"}
    page = build_report(bare_result, job=job, figures=False)
    sign = page[page.index("<h2 id=signoff>"):]
    cells = _signoff(page)
    assert [c[0] for c in cells] == ["Prepared by", "Checked by", "Client representative"]
    assert cells[0][1:3] == ["A. Chief", "2026-12-16"] and cells[1][1:3] == ["B. Checker", NOT_GIVEN]
    assert cells[2][1:3] == ["C. Client", "2026-12-17"]
    assert sign.count("border-bottom:1px solid #333") == 3            # a blank line to sign on each row


def test_usbl_and_transponder_from_systems_when_not_given(bare_result):
    job = {"systems": [{"role": "USBL transceiver", "model": "HiPAP 502", "serial": "H-1"},
                       {"role": "transponder", "model": "cNODE", "serial": "C-9"},
                       {"role": "gyrocompass", "model": "Octans", "serial": "O-3"}]}
    page = build_report(bare_result, job=job, figures=False)
    assert _row(page, "USBL model") == "HiPAP 502 (from systems)" and _row(page, "USBL serial number") == "H-1 " \
        "(from systems)"
    assert _row(page, "transponder serial number") == "C-9 (from systems)"
    assert _row(page, "gyrocompass") == "Octans serial O-3"
    given = build_report(bare_result, job={**job, "usbl_model": "HiPAP 352P"}, figures=False)
    assert _row(given, "USBL model") == "HiPAP 352P"


def test_job_info_refuses_what_it_does_not_know():
    with pytest.raises(ValueError, match=r"unknown key 'vesel' \(did you mean 'vessel'\?\)"):
        JobInfo.from_dict({"vesel": "x"})
    with pytest.raises(ValueError, match="prepared_by: is empty"):
        JobInfo.from_dict({"prepared_by": "  "})
    with pytest.raises(ValueError, match="at most 500"):
        JobInfo.from_dict({"problems": "x" * 501})
    assert parse_meta("weather-wind = 15 kn NW") == ("weather_wind", "15 kn NW")
    with pytest.raises(ValueError, match="expected KEY=VALUE"):
        parse_meta("vessel")
    with pytest.raises(ValueError, match="did you mean 'client_rep'"):
        parse_meta("client_repr=x")
    j = JobInfo.from_dict({"vessel": "V", "systems": [{"role": "GNSS", "serial": 5}], "extra": {"a": "b"}})
    assert JobInfo.from_dict(j.to_dict()) == j and j.to_dict()["systems"][0]["serial"] == "5"


@pytest.fixture(scope="module")
def job_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("job")
    assert main(["simulate", "--out", str(d / "survey.csv"), "--seed", "1"]) == 0
    text = EXAMPLE.read_text()
    assert 'weather_wave = "Hs 1.0 m, swell from SW"' in text and 'prepared_by = "A. Navigator"' in text
    (d / "job.toml").write_text(text.replace('weather_wave = "Hs 1.0 m, swell from SW"', 'weather_wave = "Hs 1.5 m"'))
    return d


def test_metadata_from_job_file_and_meta_reach_json_and_report(job_dir, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["calibrate", "--config", str(job_dir / "job.toml"), "--json", str(out), "--meta",
                 "prepared_by=Q. Override", "--meta", "checked_by=R. Checker"]) == 0
    job = json.loads(out.read_text())["job"]
    assert job["weather_wave"] == "Hs 1.5 m" and job["datum_in"] == "WGS 84" and job["vessel"] == "MV Example Surveyor"
    assert job["prepared_by"] == "Q. Override" and job["checked_by"] == "R. Checker"      # --meta over [job]
    # usblcal report RESULT.json shows them, with its own --meta over the result's
    assert main(["report", str(out), "--out", str(tmp_path / "r.html"), "--meta", "client_rep=S. Client"]) == 0
    page = (tmp_path / "r.html").read_text()
    assert _row(page, "weather: wave") == "Hs 1.5 m" and _row(page, "vessel") == "MV Example Surveyor"
    assert "Q. Override" in page and "R. Checker" in page and "S. Client" in page
    assert "usblcal calibrate --config" in page and "usblcal report" in page        # the exact commands
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", "--config", str(job_dir / "job.toml"), "--json", str(out), "--meta", "vesel=X"])
    assert exc.value.code == 2
    assert "argument --meta: the job's metadata: unknown key 'vesel' (did you mean 'vessel'?)" in \
        capsys.readouterr().err


# ---------------------------------------------------------------- record and sensors


def test_angle_accuracy_is_drms_over_slant_range():
    a = angle_accuracy({"drms_m": 1.5, "mean_slant_range_m": 300.0})
    assert a["pct_of_slant_range"] == pytest.approx(0.5) and a["angle_deg"] == pytest.approx(math.degrees(
        math.atan(0.005)))
    assert angle_accuracy({"drms_m": 1.0, "mean_slant_range_m": 0.0}) is None and angle_accuracy(None) is None


@pytest.fixture(scope="module")
def sound():
    mis = (0.5, -0.3, 0.4)
    sc = _scenario(mis)
    return sc, mis, simulate_survey(sc, np.random.default_rng(5)).survey, simulate_survey(sc, np.random.default_rng(6)
                                                                                           ).survey


def test_sensor_statistics_from_the_columns_or_not_in_the_data(sound, tmp_path):
    sc, mis, s, _ = sound
    df = s.to_frame()
    n = len(df)
    rng = np.random.default_rng(1)
    df2 = df.with_columns(pl.Series("HDOP", rng.uniform(0.7, 1.3, n)), pl.Series("Sats", rng.integers(8, 15, n)))
    df2.write_csv(tmp_path / "q.csv")
    q = read_survey(tmp_path / "q.csv", keep_columns=True)
    st = sensor_statistics(q)
    assert st["hdop_column"] == "HDOP" and st["hdop"]["min"] >= 0.7 and st["hdop"]["max"] <= 1.3
    assert 8 <= st["satellites"]["min"] <= st["satellites"]["max"] <= 14
    assert st["antenna_height_m"]["mean"] == pytest.approx(float(q.p_n[:, 2].mean()))
    page = build_report(_result(mis, sc.lever_arm_b), q, figures=False)
    sec = page[page.index("<h2 id=sensors>"):]
    assert NOT_IN_DATA not in sec[:sec.index("</table>")]
    # not kept: named, but not read
    st = sensor_statistics(read_survey(tmp_path / "q.csv"))
    assert st["hdop"] is None and "not kept" in st["hdop_note"]
    # no such columns and no height column: "not in the data"
    df.drop("height").write_csv(tmp_path / "bare.csv")
    bare = read_survey(tmp_path / "bare.csv")
    page = build_report(_result(mis, sc.lever_arm_b), bare, figures=False)
    sec = page[page.index("<h2 id=sensors>"):]
    sec = sec[:sec.index("</table>")]
    for label in ("GNSS HDOP min / mean / max", "GNSS satellites min / mean / max",
                  "antenna height min / mean / max (m)"):
        assert _row(sec, label).startswith(NOT_IN_DATA)


def test_record_carries_the_calibration_report_items(sound):
    sc, mis, s, _ = sound
    r = _result(mis, sc.lever_arm_b, transponder_given=list(T))
    page = build_report(r, s, figures=False)
    rec = page[page.index("<h2 id=record>"):]
    rec = rec[:rec.index("</table>")]
    cal = Calibration(mis, T, sc.lever_arm_b)
    after = cal.positioning(s).to_dict()
    a = angle_accuracy(after)
    assert f"after {after['drms_m']:.3f}" in _row(rec, "DRMS (m)")
    assert f"after {a['angle_deg']:.3f}" in _row(rec, "estimated angle accuracy (deg)")
    assert f"after {a['pct_of_slant_range']:.3f}" in _row(rec, "accuracy (% of slant range)")
    assert _row(rec, "samples used of total") == f"{len(s)} in the survey (the result does not say how many it used)"
    lines = [{"line": lab, "n_fixes": int(len(i))} for lab, i in s.line_indices().items()]
    n0 = lines[0]["n_fixes"]
    used = len(s) - n0
    angles = dict(zip(("alpha_deg", "beta_deg", "gamma_deg"), mis))
    rec2 = build_report({**r, "method": "lsq", "lines": lines, "residuals": {"n_used": used}, "parameters": angles,
                         "sigma": {k: 0.01 for k in angles},
                         "rejected": {"total": n0, "by_reason": {"outlier": n0}}}, s, figures=False)
    assert _row(rec2, "samples used of total") == f"{used} of {len(s)} ({100 * used / len(s):.1f} %)"
    lx, ly, lz = sc.lever_arm_b
    assert _row(rec, "transducer offset forward, starboard, down (m)").startswith(f"{ly:.3f}, {lx:.3f}, {-lz:.3f}")
    assert _row(rec, "heading alignment (deg)").startswith(f"{mis[0]:+.4f}")
    import datetime as dt
    assert s.time_is_utc
    for label, t in (("first sample", s.time[0]), ("last sample", s.time[-1])):
        assert _row(rec, label) == dt.datetime.fromtimestamp(float(t), dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    assert _row(rec, "transponder before (E, N, U, m)") == ", ".join(f"{v:.3f}" for v in T) + " (1-sigma not given)"
    told = build_report(r, s, figures=False, job={"transponder_sigma": "0.25 m (ROV survey)"})
    assert _row(told, "transponder before (E, N, U, m)").endswith(" ± 0.25 m (ROV survey)")


# ------------------------------------------------------------ headline and checks agree


def _verdict_spans(page: str) -> dict:
    out = {}
    for k in ("headline-qc", "headline-verification", "summary-qc", "summary-verification", "checks-qc",
              "checks-verification"):
        m = re.search(r"<span class=(\w+) id=" + k + r">(.*?)</span>", page)
        assert m, k
        out[k] = (m.group(1), _text(m.group(2)))
    return out


def _table_results(page: str, heading: str) -> list[tuple[str, str]]:
    """(class, text) of the result cells of the check table under ``heading``."""
    sec = page[page.index(heading) + len(heading):]
    sec = sec[:min(i for i in (sec.find("<h3>"), sec.find("<h2"), len(sec)) if i >= 0)]
    return re.findall(r"<td class=\"(pass|fail|unconf)\">([^<]*)</td></tr>", sec)


@pytest.mark.parametrize("case", ["sound", "marginal", "failing", "sound+verified", "failing verification",
                                  "verified on itself"])
def test_headline_and_checks_section_agree(sound, case):
    sc, mis, s, other = sound
    lever = sc.lever_arm_b
    m = {"marginal": (0.5, -2.6, 0.4), "failing": (mis[0], mis[1] + 1.0, mis[2])}.get(case, mis)
    survey = s
    if case == "marginal":      # a real 2.6 deg pitch mounting, calibrated exactly: the installation advisory only
        msc = _scenario(m)
        survey = simulate_survey(msc, np.random.default_rng(5)).survey
    verification = None
    if case == "sound+verified":
        verification = verify(other, Calibration(mis, T, lever)).to_dict()
    elif case == "failing verification":
        verification = verify(other, Calibration((mis[0], mis[1] + 1.0, mis[2]), T, lever)).to_dict()
    elif case == "verified on itself":
        verification = verify(s, Calibration(mis, T, lever), calibration_survey=survey_fingerprint(s)).to_dict()
    page = build_report(_result(m, lever), survey, verification=verification, figures=False)
    v = _verdict_spans(page)
    assert v["headline-qc"] == v["summary-qc"] == v["checks-qc"]
    assert v["headline-verification"] == v["summary-verification"] == v["checks-verification"]
    qc = _table_results(page, "<h3>Calibration QC</h3>")
    n_pass = sum(c == "pass" for c, _ in qc)
    assert v["checks-qc"][1].startswith(f"Calibration QC: {n_pass} of {len(qc)} passed")
    want = "fail" if any(c == "fail" for c, _ in qc) else ("unconf" if any(c == "unconf" for c, _ in qc) else "pass")
    assert v["checks-qc"][0] == want
    expected_qc = {"sound": "pass", "marginal": "unconf", "failing": "fail", "sound+verified": "pass",
                   "failing verification": "pass", "verified on itself": "pass"}[case]
    assert want == expected_qc, qc
    ver = _table_results(page, "<h3>Verification</h3>")
    if verification is None or case == "verified on itself":
        assert v["checks-verification"][0] == "none" and v["checks-verification"][1].startswith("Verification: none")
        assert not ver
        if case == "verified on itself":
            assert "is the calibration survey" in v["checks-verification"][1]
            assert len(qc) > 2                      # its spin and transit rows are QC
    else:
        ok = all(c == "pass" for c, _ in ver)
        assert v["checks-verification"] == ("pass" if ok else "fail",
                                            f"Verification: {'PASS' if ok else 'FAIL'} "
                                            f"({sum(c == 'pass' for c, _ in ver)} of {len(ver)} passed)")
        assert ok == (case == "sound+verified")
    assert "checks passed" not in page                         # the old unlabelled count is gone


# ------------------------------------------------------------------------- thresholds


@pytest.mark.parametrize("cls", [CalibrationThresholds, VerifyThresholds, SanityThresholds])
def test_every_threshold_has_a_source_and_is_checked(cls):
    src = sources(cls)
    assert set(src) == {f.name for f in dataclasses.fields(cls)}
    assert all(isinstance(v, str) and "docs/verify.md" in v for v in src.values())
    for f in dataclasses.fields(cls):
        if isinstance(f.default, (int, float)):
            with pytest.raises(ValueError, match=f.name):
                cls(**{f.name: -1.0})


def test_calibration_qc_thresholds_settable_and_kept_in_the_result(job_dir, tmp_path):
    out = tmp_path / "r.json"
    args = ["calibrate", str(job_dir / "survey.csv"), "--transponder-depth", "163780.57,2489603.35,297.09",
            "--lever-arm", "3.5,-2,-7", "--json", str(out)]
    assert main(args + ["--limit", "residual_sd_m=2.5", "--limit", "misalignment_deg=8"]) == 0
    r = json.loads(out.read_text())
    assert r["thresholds"]["calibration"]["residual_sd_m"] == 2.5 and r["thresholds"]["calibration"][
        "misalignment_deg"] == 8.0
    assert r["thresholds"]["verify"] == VerifyThresholds().to_dict()
    assert r["thresholds"]["sanity"] == SanityThresholds().to_dict()
    # the report takes the result's thresholds; an option given replaces one
    assert main(["report", str(out), "--out", str(tmp_path / "a.html"), "--survey", str(job_dir / "survey.csv")]) == 0
    a = (tmp_path / "a.html").read_text()
    assert re.search(r"<span class=pass id=summary-qc>Calibration QC: (\d+) of \1 passed</span>", a)
    assert main(["report", str(out), "--out", str(tmp_path / "b.html"), "--limit", "residual_sd_m=0.5"]) == 0
    b = (tmp_path / "b.html").read_text()
    assert "<span class=unconf id=summary-qc>" not in b and "under 0.5 m" in b
    # in the job file, as every option
    cfg = tmp_path / "j.toml"
    cfg.write_text(f"[calibrate]\nsurvey = \"{job_dir / 'survey.csv'}\"\ntransponder_depth = [163780.57, "
                   f"2489603.35, 297.09]\nlever_arm = [3.5, -2.0, -7.0]\njson = \"{out}\"\nresidual_sd_m = 3.0\n"
                   f"spin_radius_pct = 1.2\n")
    assert main(["calibrate", "--config", str(cfg)]) == 0
    r = json.loads(out.read_text())
    assert r["thresholds"]["calibration"]["residual_sd_m"] == 3.0 and r["thresholds"]["verify"][
        "spin_radius_pct"] == 1.2


def test_checks_name_their_sources(sound):
    sc, mis, s, _ = sound
    page = build_report(_result(mis, sc.lever_arm_b), s, figures=False,
                        thresholds=CalibrationThresholds(residual_sd_m=0.3))
    assert "default 0.5 m after IMCA S 017" in page and "usblcal&#x27;s choice" in page
    assert "set by the job settings: 0.3 m, default 0.5 m after IMCA S 017" in page
    assert "under 0.3 m" in page


def test_sanity_thresholds_are_used(sound):
    sc, mis, s, _ = sound
    warn = check_inputs(s, T, sc.lever_arm_b, convergence_deg=0.5)
    assert any(f.code == "heading-reference" for f in warn)
    quiet = check_inputs(s, T, sc.lever_arm_b, convergence_deg=0.5, thresholds=SanityThresholds(
        convergence_warn_deg=1.0))
    assert not any(f.code == "heading-reference" for f in quiet)
    far = (T[0] + 150.0, T[1], T[2])       # ranges about 12 % off the geometric distance
    assert any(f.code == "range-mismatch" for f in check_inputs(s, far, sc.lever_arm_b, thresholds=SanityThresholds(
        range_factor=1.05)))
    assert not any(f.code == "range-mismatch" for f in check_inputs(s, far, sc.lever_arm_b,
                                                                    thresholds=SanityThresholds(range_factor=2.0)))


# ----------------------------------------------------------- verify on its own survey


def test_same_survey_is_told_by_content_file_and_times(sound, tmp_path):
    sc, mis, s, other = sound
    fp = survey_fingerprint(s)
    assert same_survey(s, fp).startswith("the same fixes")
    assert same_survey(other, fp) is None and same_survey(s, None) is None
    turned = dataclasses.replace(s, heading=s.heading + 0.01, r_t=s.r_t[:, [1, 0, 2]])    # read otherwise
    assert "same vessel positions" in same_survey(turned, fp)
    assert np.array_equal(other.time, s.time)     # the same plan, another sea: the same epochs, not the same survey
    write_survey(s, tmp_path / "a.csv")
    a = read_survey(tmp_path / "a.csv")
    assert same_survey(dataclasses.replace(a, heading=a.heading + 1.0, time=a.time + 1.0),
                       survey_fingerprint(a)).startswith("the same file")


@pytest.mark.slow
def test_verify_warns_when_the_verification_survey_is_the_calibration_survey(job_dir, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["calibrate", str(job_dir / "survey.csv"), "--transponder-depth", "163780.57,2489603.35,297.09",
                 "--lever-arm", "3.5,-2,-7", "--json", str(out)]) == 0
    capsys.readouterr()
    shutil.copy(job_dir / "survey.csv", tmp_path / "copy.csv")        # another file, the same fixes
    for path in (job_dir / "survey.csv", tmp_path / "copy.csv"):
        main(["verify", str(path), "--calibration", str(out), "--json", str(tmp_path / "v.json"),
              "--report", str(tmp_path / "v.html")])
        text = capsys.readouterr().out
        assert "warning: the verification survey is the calibration survey" in text
        v = json.loads((tmp_path / "v.json").read_text())
        assert v["same_survey_as_calibration"] and any("not an independent verification" in w for w in v["warnings"])
        spans = _verdict_spans((tmp_path / "v.html").read_text())
        assert spans["summary-verification"][0] == "none"
    assert main(["simulate", "--out", str(tmp_path / "other.csv"), "--seed", "2"]) == 0
    main(["verify", str(tmp_path / "other.csv"), "--calibration", str(out), "--json", str(tmp_path / "v.json")])
    assert "is the calibration survey" not in capsys.readouterr().out
    assert json.loads((tmp_path / "v.json").read_text())["same_survey_as_calibration"] is None
    # a separate survey's report: verification from it, calibration QC from the calibration's own fixes
    main(["verify", str(tmp_path / "other.csv"), "--calibration", str(out), "--report", str(tmp_path / "o.html")])
    page = (tmp_path / "o.html").read_text()
    spans = _verdict_spans(page)
    assert spans["summary-verification"][1].startswith("Verification: ") and spans["summary-verification"][0] in \
        ("pass", "fail") and "none" not in spans["summary-verification"][1]
    own = json.loads(out.read_text())["positioning"]["after"]["sd_enu_m"]
    assert f"{max(own[0], own[1]):.3f} m" in page[page.index("<h3>Calibration QC</h3>"):page.index("<h3>Verification")]


def test_residual_sd_limit_scales_with_slant_range():
    """At 339 m of slant range, 1.42 m of scatter is a 0.24 deg USBL's noise: the limit is the
    larger of the fixed 0.5 m and 0.5 % of the slant range (1.69 m); with the percentage off
    (0) the fixed 0.5 m alone fails it, and in shallow water the fixed length governs."""
    from usblcal.verify import calibration_checks
    res = {"alpha_deg": 0.1, "beta_deg": 0.2, "gamma_deg": 0.3}

    def qc(sd, slant, **kw):
        c = [c for c in calibration_checks(res, (sd, sd * 0.9, 0.5), CalibrationThresholds(**kw), slant)
             if c.check == "calibration: residual SD"][0]
        return c.passed, c.threshold

    assert qc(1.42, 338.8) == (True, pytest.approx(0.005 * 338.8))
    assert qc(1.42, 338.8, residual_sd_pct=0.0) == (False, 0.5)
    assert qc(1.42, None) == (False, 0.5)                      # no slant range known: the fixed length
    assert qc(0.45, 40.0) == (True, 0.5) and qc(0.55, 40.0) == (False, 0.5)   # shallow: 0.2 m < 0.5 m
    assert qc(1.80, 338.8)[0] is False
