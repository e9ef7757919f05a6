"""--pdf on calibrate, report and verify: the report printed by headless Chromium, written
whole or not at all; without Chromium a clear refusal (exit 2, naming what to install)
before anything is computed or written."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from usblcal.cli import main
from usblcal.read.survey import write_survey
from usblcal.report.pdf import ChromiumNotFound, PdfError, find_chromium, html2pdf, pdf_page_count
from usblcal.simulate import chen2013_trial, simulate_survey

try:
    find_chromium()
    HAVE_CHROMIUM = True
except ChromiumNotFound:
    HAVE_CHROMIUM = False
needs_chromium = pytest.mark.skipif(not HAVE_CHROMIUM, reason="no Chromium on PATH (apt-get install -y chromium)")


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """A calibrated seed survey: the survey CSV and its result JSON."""
    d = tmp_path_factory.mktemp("job")
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(5))
    write_survey(sim.survey, d / "s.csv")
    t = sim.truth
    opts = ["--transponder=" + ",".join(map(str, t["transponder_n"])),
            "--lever-arm=" + ",".join(map(str, t["lever_arm_b"]))]
    assert main(["calibrate", str(d / "s.csv"), *opts, "--json", str(d / "r.json")]) == 0
    return d, opts


def test_no_chromium_is_refused_before_the_run(job, tmp_path, monkeypatch, capsys):
    d, opts = job
    monkeypatch.delenv("USBLCAL_CHROMIUM", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))          # no browser on PATH
    with pytest.raises(ChromiumNotFound, match="apt-get install chromium"):
        find_chromium()
    with pytest.raises(ChromiumNotFound):
        html2pdf("<p>x</p>", tmp_path / "x.pdf")
    assert not (tmp_path / "x.pdf").exists()
    for argv in (["report", str(d / "r.json"), "--survey", str(d / "s.csv"), "--out", str(tmp_path / "r.html")],
                 ["calibrate", str(d / "s.csv"), *opts, "--report", str(tmp_path / "r.html")],
                 ["verify", str(d / "s.csv"), "--calibration", str(d / "r.json"), "--report",
                  str(tmp_path / "r.html")]):
        with pytest.raises(SystemExit) as e:
            main([*argv, "--pdf", str(tmp_path / "r.pdf")])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert "argument --pdf" in err and "Chromium" in err and "apt-get install chromium" in err, err
        assert sorted(p.name for p in tmp_path.iterdir()) == []


def _fake_browser(tmp_path, script: str) -> str:
    exe = tmp_path / "fake-chromium"
    exe.write_text("#!/bin/sh\n" + script)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return str(exe)


def test_a_failing_browser_leaves_the_target_as_it_was(job, tmp_path, monkeypatch):
    """Chromium exiting 1, or writing something that is not a PDF: PdfError (exit 2 from the
    CLI) naming the file, and an existing PDF is left untouched; no HTML written either."""
    d, _ = job
    old = tmp_path / "r.pdf"
    old.write_bytes(b"%PDF-old")
    for script in ("echo broken >&2; exit 1\n",
                   'for a; do case "$a" in --print-to-pdf=*) echo junk > "${a#--print-to-pdf=}";; esac; done\n'):
        exe = _fake_browser(tmp_path, script)
        with pytest.raises(PdfError, match=f"cannot write {old}"):
            html2pdf("<p>x</p>", old, chromium=exe)
        assert old.read_bytes() == b"%PDF-old"
        monkeypatch.setenv("USBLCAL_CHROMIUM", exe)
        assert main(["report", str(d / "r.json"), "--out", str(tmp_path / "r.html"), "--pdf", str(old)]) == 2
        assert old.read_bytes() == b"%PDF-old" and not (tmp_path / "r.html").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fake-chromium", "r.pdf"]    # no temporaries left


def test_usblcal_chromium_must_be_executable(tmp_path, monkeypatch):
    f = tmp_path / "notexe"
    f.write_text("x")
    monkeypatch.setenv("USBLCAL_CHROMIUM", str(f))
    with pytest.raises(ChromiumNotFound, match="USBLCAL_CHROMIUM"):
        find_chromium()


def test_page_count_reads_page_objects_not_the_page_tree():
    pdf = (b"%PDF-1.4\n1 0 obj\n<</Type /Pages /Kids [2 0 R 3 0 R] /Count 2>>\nendobj\n"
           b"2 0 obj\n<</Type /Page /Parent 1 0 R>>\nendobj\n3 0 obj\n<</Type/Page/Parent 1 0 R>>\nendobj\n")
    assert pdf_page_count(pdf) == 2


@pytest.mark.slow
@needs_chromium
def test_report_calibrate_and_verify_write_the_pdf(job, tmp_path, monkeypatch):
    monkeypatch.delenv("USBLCAL_CHROMIUM", raising=False)
    d, opts = job
    assert main(["report", str(d / "r.json"), "--survey", str(d / "s.csv"), "--out", str(tmp_path / "r.html"),
                 "--pdf", str(tmp_path / "r.pdf")]) == 0
    data = (tmp_path / "r.pdf").read_bytes()
    assert data.startswith(b"%PDF") and pdf_page_count(data) >= 5
    assert b"/MediaBox [0 0 594.9" in data                    # A4 (595 x 842 pt)
    assert (tmp_path / "r.html").read_text().startswith("<!DOCTYPE html>")
    # --pdf alone (no --report): only the PDF
    sub = tmp_path / "only"
    assert main(["calibrate", str(d / "s.csv"), *opts, "--pdf", str(sub / "c.pdf")]) == 0
    assert [p.name for p in sub.iterdir()] == ["c.pdf"] and pdf_page_count(sub / "c.pdf") >= 5
    rc = main(["verify", str(d / "s.csv"), "--calibration", str(d / "r.json"), "--pdf", str(tmp_path / "v.pdf")])
    assert rc in (0, 1) and pdf_page_count(tmp_path / "v.pdf") >= 5
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".part")]
