"""The calibration certificate (issue 21, section 4): GNSS quality through ingest and the
survey table, the crew's own systems (--system), the box-in transponder's 1-sigma, the
report's words, headers, limits and layout."""

from __future__ import annotations

import html as _html
import re

import numpy as np
import polars as pl
import pytest
from ingest_sim import LEVER, T_N, simulate_logs

from usblcal.align import IngestConfig, ProjectionSpec, ingest
from usblcal.frames import CONVENTION
from usblcal.read.survey import read_survey
from usblcal.read.telegrams import ReadSettings
from usblcal.report.html import build_report
from usblcal.report.summary import sensor_statistics
from usblcal.simulate import LinePlan, Noise, Scenario, simulate_survey

T = (1000.0, 2000.0, -300.0)


def _text(fragment: str) -> str:
    """The visible text of an HTML fragment (no style sheet, no embedded images)."""
    fragment = re.sub(r"<style>.*?</style>", "", fragment, flags=re.S)
    return _html.unescape(re.sub(r"<[^>]+>", " ", fragment))


def _row(page: str, label: str) -> str:
    i = page.index(label)
    return _text(page[i:page.index("</tr>", i)])


@pytest.fixture(scope="module")
def small():
    sc = Scenario(lines=[LinePlan(lab, c, 0.0, half_length_m=150.0, speed_mps=1.5)
                         for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0), ("W", 270.0))],
                  transponder_n=T, misalignment_deg=(0.8, -1.2, 0.5),
                  noise=Noise(sigma_range_m=0.1, sigma_angle_deg=0.05))
    return sc, simulate_survey(sc, rng=np.random.default_rng(7)).survey


def _result(sc, **extra) -> dict:
    a, b, g = sc.misalignment_deg
    return {"alpha_deg": a, "beta_deg": b, "gamma_deg": g, "convention": CONVENTION, "transponder_n": list(T),
            "lever_arm_b": list(sc.lever_arm_b), "lines": [], **extra}


# ----------------------------------------------------------------- GNSS quality, the table


def test_gga_hdop_and_satellites_survive_ingest_into_the_table_and_the_report(tmp_path, capsys):
    from usblcal.cli import main
    paths, _ = simulate_logs(tmp_path, half_length=120.0, gnss_quality=(12, 0.9))
    res = ingest(paths, IngestConfig(read=ReadSettings(layout="navipac", policy="raise"),
                                     projection=ProjectionSpec("epsg", epsg=3826), lines="none",
                                     usbl_lever_arm=(0.0, 0.0, 0.0)))
    df = res.survey
    assert df.get_column("hdop").to_list() == [0.9] * df.height
    assert df.get_column("satellites").to_list() == [12.0] * df.height
    out = tmp_path / "survey.csv"
    assert main(["ingest", *map(str, paths), "--out", str(out), "--layout", "navipac", "--epsg", "3826",
                 "--usbl-lever-arm", "0,0,0"]) == 0
    assert {"hdop", "satellites"} <= set(pl.read_csv(out).columns)
    report = tmp_path / "r.html"
    assert main(["calibrate", str(out), "--transponder", ",".join(map(str, T_N)), "--lever-arm",
                 ",".join(map(str, LEVER)), "--report", str(report)]) == 0
    capsys.readouterr()
    page = report.read_text()
    assert "0.90 / 0.90 / 0.90" in _row(page, "GNSS HDOP min")
    assert "12.0 / 12.0 / 12.0" in _row(page, "GNSS satellites min")


def test_an_svs_column_and_decimal_commas_are_read(small, tmp_path):
    sc, s = small
    df = s.to_frame()
    n = df.height
    hdop = np.round(np.linspace(0.7, 1.3, n), 2)
    sats = np.arange(n) % 5 + 9
    # a semicolon table with decimal commas everywhere
    (df.with_columns(pl.Series("HDOP", hdop), pl.Series("SVs", sats))
     .with_columns(pl.col(pl.Float64).map_elements(lambda v: repr(v).replace(".", ","), return_dtype=pl.Utf8))
     .write_csv(tmp_path / "dc.csv", separator=";"))
    q = read_survey(tmp_path / "dc.csv", decimal_comma=True, keep_columns=True)
    st = sensor_statistics(q)
    assert st["hdop"]["min"] == pytest.approx(0.7) and st["hdop"]["max"] == pytest.approx(1.3)
    assert st["hdop"]["mean"] == pytest.approx(hdop.mean())
    assert st["satellites_column"] == "SVs" and st["satellites"]["mean"] == pytest.approx(sats.mean())
    # a decimal-comma HDOP in a quoted cell of a point table, one row with no number: counted by row
    cells = [f"{v:.2f}".replace(".", ",") for v in hdop]
    cells[3] = "n/a"
    df.with_columns(pl.Series("hdop", cells)).write_csv(tmp_path / "mixed.csv", quote_style="always")
    q = read_survey(tmp_path / "mixed.csv", keep_columns=True)
    st = sensor_statistics(q)
    assert st["hdop"]["mean"] == pytest.approx(np.delete(hdop, 3).mean())
    assert f"1 of {n} fixes" in st["hdop_note"] and f"fix 4 (time {q.time[3]:.3f} s)" in st["hdop_note"]
    page = build_report(_result(sc), q, figures=False)
    assert f"fix 4 (time {q.time[3]:.3f} s)" in _row(page, "GNSS HDOP min")


# ------------------------------------------------------------------- the crew's own systems


def test_system_apos_shows_only_apos_in_console_report_and_export(small, tmp_path, capsys):
    from usblcal.cli import main
    sc, s = small
    s.to_frame().write_csv(tmp_path / "s.csv")
    others = ("Sonardyne", "QPS Qinsy", "EIVA NaviPac", "usblcal (this report)")
    args = ["calibrate", str(tmp_path / "s.csv"), "--transponder", ",".join(map(str, T)), "--lever-arm",
            ",".join(map(str, sc.lever_arm_b)), "--json", str(tmp_path / "r.json"), "--report",
            str(tmp_path / "r.html"), "--system", "apos", "--current-alignment", "heading=0,pitch=0,roll=0",
            "--current-system", "apos"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "APOS" in out and not any(o in out for o in others)
    page = (tmp_path / "r.html").read_text()
    vals = _text(page[page.index("<h2 id=export>"):page.index("<h2 id=checks>")])
    assert "APOS" in vals and not any(o in vals for o in others)
    # export and report of that result keep to the crew's systems; --system replaces them
    assert main(["export", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "APOS" in out and not any(o in out for o in others)
    assert main(["report", str(tmp_path / "r.json"), "--out", str(tmp_path / "r2.html")]) == 0
    out = capsys.readouterr().out
    assert "APOS" in out and not any(o in out for o in others)
    page = (tmp_path / "r2.html").read_text()
    vals = _text(page[page.index("<h2 id=export>"):page.index("<h2 id=checks>")])
    assert "APOS" in vals and not any(o in vals for o in others)
    assert main(["export", str(tmp_path / "r.json"), "--system", "qinsy"]) == 0
    out = capsys.readouterr().out
    # (the current alignment was given in APOS's convention, and is said so; no APOS row)
    assert "QPS Qinsy" in out and not any(ln.startswith("Kongsberg APOS") for ln in out.splitlines())


# --------------------------------------------------------------- the box-in transponder's sigma


def test_a_transponder_from_a_box_in_shows_its_one_sigma(small, tmp_path, capsys):
    import json

    from usblcal.cli import main
    sc, s = small
    s.to_frame().write_csv(tmp_path / "s.csv")
    box = {"method": "boxin", "convention": CONVENTION,
           "transponders": [{"id": "B01", "transponder_n": list(T), "sigma_n_m": [0.12, 0.1, 0.3]}]}
    (tmp_path / "box.json").write_text(json.dumps(box))
    assert main(["calibrate", str(tmp_path / "s.csv"), "--transponder-from", str(tmp_path / "box.json"),
                 "--lever-arm", ",".join(map(str, sc.lever_arm_b)), "--json", str(tmp_path / "r.json"),
                 "--report", str(tmp_path / "r.html")]) == 0
    capsys.readouterr()
    page = (tmp_path / "r.html").read_text()
    row = _row(page, "transponder position 1-sigma")
    assert "E 0.120, N 0.100, U 0.300 m" in row and "not given" not in row
    assert "± 0.120, 0.100, 0.300" in _row(page, "transponder before")
    assert json.loads((tmp_path / "r.json").read_text())["transponder_given_sigma"] == [0.12, 0.1, 0.3]


# ----------------------------------------------------------- a limit the job changed, everywhere


@pytest.fixture(scope="module")
def spun(tmp_path_factory):
    """A calibration of a survey with a spin station and four lines, its job file setting the
    spin radius to 1.2 % (default 0.3 %): (folder, survey, result, report page)."""
    import json

    from usblcal.cli import main
    from usblcal.simulate import spin
    d = tmp_path_factory.mktemp("spun")
    sc = Scenario(lines=[spin(fixes_per_heading=40)] + [LinePlan(lab, c, 0.0, half_length_m=150.0, speed_mps=1.0)
                                                        for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0),
                                                                       ("W", 270.0))],
                  transponder_n=T, misalignment_deg=(0.8, -1.2, 0.5),
                  noise=Noise(sigma_range_m=0.1, sigma_angle_deg=0.05, sigma_heading_deg=0.05))
    s = simulate_survey(sc, rng=np.random.default_rng(3)).survey
    s.to_frame().write_csv(d / "s.csv")
    (d / "job.toml").write_text('[job]\nvessel = "MV Test Ship"\nproject = "Harbour job"\nclient = "Port Ltd"\n'
                                'revision = "2"\n\n[calibrate]\nspin_radius_pct = 1.2\n')
    assert main(["calibrate", "--config", str(d / "job.toml"), str(d / "s.csv"), "--transponder",
                 ",".join(map(str, T)), "--lever-arm", ",".join(map(str, sc.lever_arm_b)), "--method", "lsq",
                 "--json", str(d / "r.json"), "--report", str(d / "r.html")]) == 0
    result = json.loads((d / "r.json").read_text())
    return d, read_survey(d / "s.csv"), result, (d / "r.html").read_text()


def test_a_limit_the_job_changed_is_shown_changed_in_the_table_the_caption_and_the_figure(spun):
    from usblcal.report.html import report_figures
    d, s, result, page = spun
    assert result["thresholds"]["verify"]["spin_radius_pct"] == 1.2
    assert result["thresholds"]["set_by"] == {"verify.spin_radius_pct": "the job file"}
    checks = page[page.index("<h2 id=checks>"):page.index("<h2 id=record>")]
    spin_row = _row(checks, "spin: fixes within limit")
    assert "set by the job file: 1.2 %, default 0.3 % after IMCA S 017" in spin_row
    assert "within 1.2 % of slant range" in spin_row
    # a limit left at its default says so
    assert "default 0.2 % (usblcal's choice)" in _row(checks, "transit: lines agree")
    # the caption
    cap = re.search(r"<figcaption>(Figure \d+\. Spin [^<]*)</figcaption>", page).group(1)
    assert "1.2 % of slant range" in _html.unescape(cap) and "set by the job file" in _html.unescape(cap)
    assert "0.3 % of slant range circle" not in page
    # the figure draws the limit in force: its circle, from the figure's own data
    figs = {fid: fig for fid, _, fig in report_figures(result, s)}
    spin_fig = next(f for k, f in figs.items() if "-spin-" in k)
    idx = s.line_indices()["SPIN"]
    rho = float(np.linalg.norm(s.r_t[idx], axis=1).mean())
    assert spin_fig.data["radius_pct"] == 1.2
    assert spin_fig.data["radius_m"] == pytest.approx(0.012 * rho)
    # and the circle drawn is that circle
    (circle,) = [ln for ln in spin_fig.axes[0].lines if str(ln.get_label()).startswith("limit:")]
    x, y = np.asarray(circle.get_xdata()), np.asarray(circle.get_ydata())
    c = spin_fig.data["centre_e_n"]
    assert np.hypot(x - c[0], y - c[1]) == pytest.approx(np.full(x.size, 0.012 * rho))
    assert "set by the job file" in circle.get_label()


def test_limits_carry_units_and_sensible_digits():
    from usblcal.report.limits import limit_number, limit_text
    assert [limit_number(v) for v in (1.69412, 0.3, 95.0, 2.0, 0.05, 1000.0, 12.3456, 0.000123)] == \
        ["1.69", "0.3", "95", "2", "0.05", "1000", "12.3", "0.000123"]
    assert limit_text({"threshold": 1.69412, "unit": "m"}) == "1.69 m"
    assert limit_text({"threshold": 95.0, "unit": "% of fixes"}) == "95 % of fixes"
    assert limit_text({"threshold": 1.05, "unit": "", "detail": {"min": 0.95, "max": 1.05}}) == "0.95-1.05"


# ------------------------------------------------------------------- the certificate's frame


def test_document_control_running_header_and_revision(spun):
    d, s, result, page = spun
    ctl = _text(page[page.index("<div id=document>"):page.index("</div>", page.index("<div id=document>"))])
    assert result["run_id"] in ctl and "revision 2" in " ".join(ctl.split())
    assert "MV Test Ship \u2014 Harbour job / Port Ltd" in ctl
    css = page[page.index("<style>"):page.index("</style>")]
    assert "@top-left" in css and "MV Test Ship" in css and "counter(pages)" in css
    assert f"USBL calibration {result['run_id']} rev 2" in css


_CODE_NAME = re.compile(r"^\w+_\w+$|^\w+(?:\.\w+)+$")


def _visible(page: str) -> str:
    return _text(re.sub(r'src="data:[^"]*"', "", page))


@pytest.mark.parametrize("method", ["line", "lsq"])
def test_no_project_words_no_docs_pointers_no_code_names(small, spun, method):
    from usblcal.api import calibrate
    sc, s = small
    run = calibrate(s, T, sc.lever_arm_b, method=method)
    page = build_report(run.to_dict(), s, figures=True)
    text = _visible(page)
    for word in ("docs/", "seed", "second-hand", ".md"):
        assert word not in text.lower(), (word, text[max(0, text.lower().index(word) - 80):][:160])
    heads = [_text(h).strip() for h in re.findall(r"<th[^>]*>(.*?)</th>", page, flags=re.S)]
    assert heads and not [h for h in heads if _CODE_NAME.search(h)], heads
    assert "How to read this report" in text
    if method == "line":
        assert "the line method (Chen 2013)" in text


# ------------------------------------------------------------------ the sound-velocity profile


def test_the_profile_given_is_plotted_in_the_report_of_calibrate_and_of_report(small, tmp_path, capsys):
    from usblcal.cli import main
    sc, s = small
    s.to_frame().write_csv(tmp_path / "s.csv")
    pl.DataFrame({"depth": [0.0, 50.0, 150.0, 400.0], "speed": [1530.0, 1522.0, 1510.0, 1495.0]}).write_csv(
        tmp_path / "cast-07.csv")
    common = ["--transponder", ",".join(map(str, T)), "--lever-arm", ",".join(map(str, sc.lever_arm_b))]
    assert main(["calibrate", str(tmp_path / "s.csv"), *common, "--svp", str(tmp_path / "cast-07.csv"), "--json",
                 str(tmp_path / "r.json"), "--report", str(tmp_path / "r.html")]) == 0
    assert main(["report", str(tmp_path / "r.json"), "--survey", str(tmp_path / "s.csv"), "--out",
                 str(tmp_path / "again.html")]) == 0
    capsys.readouterr()
    for name in ("r.html", "again.html"):
        page = (tmp_path / name).read_text()
        m = re.search(r'<figure id="fig\d\d-sound-velocity-profile">.*?<figcaption>(.*?)</figcaption>', page, re.S)
        assert m and "cast-07.csv" in m.group(1), name
    assert main(["calibrate", str(tmp_path / "s.csv"), *common, "--report", str(tmp_path / "plain.html")]) == 0
    capsys.readouterr()
    assert "sound-velocity-profile" not in (tmp_path / "plain.html").read_text()


def test_a_verification_limit_set_by_its_job_file_says_so(spun, tmp_path, capsys):
    from usblcal.cli import main
    d, s, result, _ = spun
    (tmp_path / "verify.toml").write_text("[verify]\nspin_heading_mean_pct = 0.5\n")
    main(["verify", "--config", str(tmp_path / "verify.toml"), str(d / "s.csv"), "--calibration", str(d / "r.json"),
          "--report", str(tmp_path / "v.html")])
    capsys.readouterr()
    page = (tmp_path / "v.html").read_text()
    ver = page[page.index("<h2 id=checks>"):page.index("<h2 id=record>")]     # the calibration survey: QC
    assert "set by the job file: 0.5 %, default 0.2 % after IMCA S 017" in _row(ver, "spin: heading means")


def test_text_carried_in_from_the_result_loses_pointers_and_project_words():
    result = {"alpha_deg": 0.5, "beta_deg": -0.3, "gamma_deg": 0.4, "convention": CONVENTION,
              "transponder_n": list(T), "lever_arm_b": [0.0, 0.0, 0.0], "lines": [],
              "method": "line-iterative",
              "warnings": ["line L3: eq 13 ill-conditioned (docs/method.md; as the seed's Table 4 found)"],
              "sanity": {"verdict": "not a calibration", "findings": [
                  {"severity": "error", "code": "fixes-point-up",
                   "message": "fixes point up: read them with --fix-axes (docs/survey-table.md) or give z up"}]}}
    text = _visible(build_report(result, figures=False))
    assert "docs/" not in text and "seed" not in text.lower() and ".md" not in text
    assert "eq 13 ill-conditioned (as Chen's (2013) Table 4 found)" in " ".join(text.split())
    assert "read them with --fix-axes or give z up" in " ".join(text.split())
    assert "the line method (Chen 2013)" in text
