"""The demo's report opened in headless Chromium (Debian's /usr/bin/chromium, started here):
the page loads with no console errors and no request leaving the file, every figure is
present with a non-zero size, numbered in reading order; on screen and at the printed
page's width no figure overlaps another or the text and every figure is within the page;
the PDF (usblcal.report.pdf.html2pdf) has the pages the print layout predicts, with each
figure drawn whole on one page; screenshots (screen and print layout) are written.

The browser is driven with the Chrome DevTools protocol over --remote-debugging-pipe
(file descriptors 3 and 4, NUL-separated JSON): no websocket or Playwright needed.
Set USBLCAL_ARTIFACTS=DIR to keep the report, its PDF and the screenshots.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import select
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from usblcal.cli import main
from usblcal.report.pdf import pdf_page_count

CHROMIUM = os.environ.get("USBLCAL_CHROMIUM", "/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--remote-debugging-pipe"]
#: The demo report's figures in reading order (no spin station in the demo's survey).
EXPECTED_FIGURES = ["fig01-before-after", "fig02-calibrated", "fig03-residuals-heading", "fig04-residuals-time",
                    "fig05-residuals-slant-range", "fig06-residuals-offset-depth", "fig07-tracks", "fig08-raw",
                    "fig09-line-L1", "fig10-corrections-L1", "fig11-corrections-all", "fig12-iterations-L1",
                    "fig13-noise-by-sector", "fig14-gnss-height", "fig15-misalignment-blocks"]
#: The printed page's text column at 96 CSS px per inch: A4 less the report's 15 mm margins.
PRINT_W_PX, PRINT_H_PX = 180 / 25.4 * 96, 267 / 25.4 * 96

pytestmark = [pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.access(CHROMIUM, os.X_OK)),
                                 reason=f"Debian chromium not installed at {CHROMIUM} (apt-get install -y chromium)"),
              pytest.mark.slow]     # a headless browser per test (CONTRIBUTING.md, Tests)


class PipeCDP:
    """Minimal Chrome DevTools protocol client over --remote-debugging-pipe."""

    def __init__(self, user_data_dir: Path, timeout: float = 60.0):
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def fds():   # in the child: the pipe ends become fds 3 (commands in) and 4 (messages out)
            a, b = os.dup(to_chrome_r), os.dup(from_chrome_w)   # never dup2(fd, fd): it keeps close-on-exec
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={user_data_dir}", "about:blank"],
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     preexec_fn=fds, close_fds=False)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self.timeout, self._buf, self._id, self.events = timeout, b"", 0, []

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("no message from chromium")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the pipe: " + self.proc.stderr.read().decode(errors="replace")[-2000:])
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            m = self._read_message(deadline)
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_event(self, method: str) -> dict:
        deadline = time.monotonic() + self.timeout
        for m in self.events:
            if m.get("method") == method:
                return m
        while True:
            m = self._read_message(deadline)
            self.events.append(m)
            if m.get("method") == method:
                return m

    def close(self):
        try:
            self.send("Browser.close")
        except Exception:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._r, self._w):
            try:
                os.close(fd)
            except OSError:
                pass
        self.proc.stderr.close()


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--no-figures"]) == 0
    report = out / "report.html"
    assert report.exists()
    return report


#: Boxes (document coordinates, CSS px) of the figures, their images and captions, and of
#: every text block outside them; the page's width and its scroll width.
_LAYOUT_JS = """JSON.stringify((() => {
    const R = e => { const r = e.getBoundingClientRect();
                     return [r.left + scrollX, r.top + scrollY, r.right + scrollX, r.bottom + scrollY]; };
    const figs = [...document.querySelectorAll('figure')].map(f => ({id: f.id, box: R(f),
        img: f.querySelector('img') ? R(f.querySelector('img')) : null,
        natural: f.querySelector('img') ? f.querySelector('img').naturalWidth : 0,
        cap: f.querySelector('figcaption') ? R(f.querySelector('figcaption')) : null,
        caption: f.querySelector('figcaption') ? f.querySelector('figcaption').textContent : ''}));
    const text = [...document.body.querySelectorAll('h1,h2,h3,p,table,details,ul,ol,div,pre')]
        .filter(e => !e.closest('figure') && !e.querySelector('figure') && e.getClientRects().length)
        .map(e => ({tag: e.tagName + (e.id ? '#' + e.id : ''), box: R(e)}));
    const wide = [...document.body.querySelectorAll('*')].filter(e => e.getBoundingClientRect().right >
        document.documentElement.clientWidth + 1).map(e => e.tagName + (e.id ? '#' + e.id : '')).slice(0, 5);
    const atoms = [...document.body.querySelectorAll('figure,tr,h1,h2,h3,summary,p,li,div')]
        .filter(e => e.getClientRects().length)
        .map(e => ({tag: e.tagName, head: e.parentElement.tagName === 'THEAD',
                    thead: e.tagName === 'TR' && e.closest('table').tHead ? R(e.closest('table').tHead) : null,
                    box: R(e)}));
    const broken = [];          // words of table cells drawn on more than one line (a break at a hyphen is fine)
    for (const cell of document.querySelectorAll('th,td')) {
        const walk = document.createTreeWalker(cell, NodeFilter.SHOW_TEXT);
        for (let n = walk.nextNode(); n; n = walk.nextNode()) {
            if (n.parentElement.closest('code')) continue;
            for (const m of n.data.matchAll(/[^\\s-]+/g)) {
                const r = document.createRange();
                r.setStart(n, m.index); r.setEnd(n, m.index + m[0].length);
                const tops = new Set([...r.getClientRects()].filter(q => q.width > 0).map(q => Math.round(q.top)));
                if (tops.size > 1) broken.push(m[0]);
            }
        }
    }
    return {width: document.documentElement.clientWidth, scroll_width: document.documentElement.scrollWidth,
            height: document.documentElement.scrollHeight, figs, text, atoms, wide, broken};
})())"""


def _screenshot(cdp, sess, png: Path) -> None:
    size = cdp.send("Page.getLayoutMetrics", session=sess)["cssContentSize"]
    shot = cdp.send("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True,
                                               "clip": {"x": 0, "y": 0, "width": size["width"],
                                                        "height": size["height"], "scale": 1}}, session=sess)
    png.write_bytes(base64.b64decode(shot["data"]))


def _layout(cdp, sess) -> dict:
    return json.loads(cdp.send("Runtime.evaluate", {"returnByValue": True, "expression": _LAYOUT_JS},
                               session=sess)["result"]["value"])


def inspect(html_file: Path, profile: Path, png: Path, print_png: Path | None = None) -> tuple[dict, list, list]:
    """Open ``html_file``; return (page state, console errors, request URLs) and write ``png``
    (and, with ``print_png``, a screenshot of the print layout at the page's text width).
    The page state has the layout on screen (1280 px wide) and, with ``print_png``, printed."""
    cdp = PipeCDP(profile)
    try:
        target = cdp.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = cdp.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            cdp.send(f"{domain}.enable", session=sess)
        cdp.send("Emulation.setDeviceMetricsOverride", {"width": 1280, "height": 900, "deviceScaleFactor": 1,
                                                        "mobile": False}, session=sess)
        cdp.send("Page.navigate", {"url": html_file.resolve().as_uri()}, session=sess)
        cdp.wait_event("Page.loadEventFired")
        state = cdp.send("Runtime.evaluate", {"returnByValue": True, "expression": """JSON.stringify({
            ready: document.readyState, title: document.title,
            imgs: [...document.images].map(i => ({fig: i.closest('figure') ? i.closest('figure').id : null,
                   complete: i.complete, w: i.naturalWidth, h: i.naturalHeight,
                   cw: i.getBoundingClientRect().width, ch: i.getBoundingClientRect().height,
                   src: i.src.slice(0, 22)})),
            sections: [...document.querySelectorAll('h2')].map(h => h.id),
            external: [...document.querySelectorAll('link,script,iframe,object,embed')].length})"""},
            session=sess)
        page = json.loads(state["result"]["value"])
        page["screen"] = _layout(cdp, sess)
        _screenshot(cdp, sess, png)
        if print_png is not None:
            cdp.send("Emulation.setEmulatedMedia", {"media": "print"}, session=sess)
            cdp.send("Emulation.setScrollbarsHidden", {"hidden": True}, session=sess)
            cdp.send("Emulation.setDeviceMetricsOverride", {"width": round(PRINT_W_PX), "height": round(PRINT_H_PX),
                                                            "deviceScaleFactor": 1, "mobile": False}, session=sess)
            page["print"] = _layout(cdp, sess)
            _screenshot(cdp, sess, print_png)
    finally:
        cdp.close()
    errors = [e for e in cdp.events if
              (e.get("method") == "Runtime.consoleAPICalled" and e["params"].get("type") in ("error", "assert"))
              or e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"].get("level") == "error")]
    requests = [e["params"]["request"]["url"] for e in cdp.events if e.get("method") == "Network.requestWillBeSent"]
    return page, errors, requests


def _overlap(a, b) -> float:
    """Area (px^2) shared by two boxes [left, top, right, bottom]."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def layout_faults(layout: dict) -> list[str]:
    """What is wrong with a layout: a figure overlapping another or a text block, a figure
    (or its image) outside the page's width, a caption over its image, a page wider than
    its window (content cut off or shrunk in print)."""
    faults, W = [], layout["width"]
    figs = layout["figs"]
    for k, f in enumerate(figs):
        for g in figs[k + 1:]:
            if _overlap(f["box"], g["box"]) > 1:
                faults.append(f"figure {f['id']} overlaps figure {g['id']}")
        for t in layout["text"]:
            if _overlap(f["box"], t["box"]) > 1:
                faults.append(f"figure {f['id']} overlaps {t['tag']}")
        for part in ("box", "img"):
            b = f[part]
            if b is not None and (b[0] < -0.5 or b[2] > W + 0.5):
                faults.append(f"figure {f['id']} {part} spans x {b[0]:.0f}-{b[2]:.0f}, outside the page width {W}")
        if f["img"] is not None and f["cap"] is not None and f["cap"][1] < f["img"][3] - 0.5:
            faults.append(f"figure {f['id']}: caption over the image")
        if f["img"] is None or f["natural"] == 0 or f["img"][3] - f["img"][1] < 1:
            faults.append(f"figure {f['id']}: image not shown")
    if layout["scroll_width"] > W + 1:
        faults.append(f"page content {layout['scroll_width']} px wide in a {W} px window: {layout['wide']}")
    return faults


def predicted_pages(layout: dict, page_h: float = PRINT_H_PX, line_px: float = 36.0) -> int:
    """Pages of the print layout when figures, table rows and headings are kept whole, a
    heading stays with what follows it (a figure or row whole, the first lines of a
    paragraph) and a table's head is repeated over each continued page (the report's print
    style sheet); paragraphs and lists break anywhere."""
    atoms = sorted(layout["atoms"], key=lambda a: a["box"][1])
    whole = [a for a in atoms if a["tag"] not in ("P", "LI", "DIV")]
    units, k = [], 0
    while k < len(whole):
        a = whole[k]
        top, bottom, thead = a["box"][1], a["box"][3], a["thead"]
        while (whole[k]["tag"] in ("H1", "H2", "H3") or whole[k]["head"]) and k + 1 < len(whole):
            glued = whole[k]
            text = [t for t in atoms if t["tag"] in ("P", "LI", "DIV") and glued["box"][3] - 1 <= t["box"][1]
                    < whole[k + 1]["box"][1]]
            if glued["tag"] in ("H1", "H2", "H3") and text:       # a paragraph first: its first lines
                bottom = max(bottom, text[0]["box"][1] + min(line_px, text[0]["box"][3] - text[0]["box"][1]))
                break
            k += 1
            bottom = max(bottom, whole[k]["box"][3])
            thead = whole[k]["thead"] if not whole[k]["head"] else thead
        units.append((top, bottom, thead))
        k += 1
    shift, page = 0.0, 0
    for top, bottom, thead in units:
        t, b = top + shift, bottom + shift
        page = max(page, int(t // page_h))               # text before it may have filled pages
        if b > (page + 1) * page_h + 0.5 and t > page * page_h + 0.5 and b - t <= page_h:
            page += 1
            pushed = page * page_h - t
            if thead is not None and thead[3] <= top:        # a continued table: its head again
                pushed += thead[3] - thead[1]
            shift += pushed
            t, b = t + pushed, b + pushed
        page = max(page, int((b - 0.5) // page_h))
    end = max(a["box"][3] for a in atoms) + shift       # the last box (its bottom margin is dropped)
    return max(page + 1, math.ceil((end - 0.5) / page_h))


def pdf_page_images(data: bytes) -> list[list[int]]:
    """Per page of a PDF, the image objects it draws (Chromium: each page object lists its
    images under /Resources /XObject)."""
    images = {int(m.group(1)) for m in re.finditer(rb"(\d+) 0 obj\s*<<\s*/Type /XObject\s*/Subtype /Image", data)}
    pages = []
    for m in re.finditer(rb"\d+ 0 obj\s*<<\s*/Type /Page\b(?!s)(.*?)endobj", data, re.S):
        xo = re.search(rb"/XObject\s*<<(.*?)>>", m.group(1), re.S)
        refs = [int(r) for r in re.findall(rb"(\d+) 0 R", xo.group(1))] if xo else []
        pages.append([r for r in refs if r in images])
    return pages


def _keep(*files: Path) -> None:
    keep = os.environ.get("USBLCAL_ARTIFACTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copy(f, Path(keep) / f.name)


def test_demo_report_in_chromium(demo_report, tmp_path):
    png, print_png = tmp_path / "report.png", tmp_path / "report-print.png"
    page, errors, requests = inspect(demo_report, tmp_path / "profile", png, print_png)
    assert errors == [], errors
    assert requests and all(u.startswith(("file:", "data:")) for u in requests), requests
    assert page["ready"] == "complete" and page["external"] == 0
    assert {"summary", "export", "checks", "positioning", "quality", "lines", "history", "figures"} <= set(page["sections"])
    figs = [i["fig"] for i in page["imgs"]]
    assert figs == EXPECTED_FIGURES, figs
    for i in page["imgs"]:
        assert i["complete"] and i["w"] > 0 and i["h"] > 0 and i["cw"] > 0 and i["ch"] > 0, i
        assert i["src"].startswith("data:image/png;base64")
    for n, f in enumerate(page["screen"]["figs"], 1):       # numbered in reading order, id = file stem
        assert f["id"].startswith(f"fig{n:02d}-") and f["caption"].startswith(f"Figure {n}. "), (n, f["id"])
    for where in ("screen", "print"):
        assert layout_faults(page[where]) == [], (where, layout_faults(page[where]))
    assert page["print"]["width"] == round(PRINT_W_PX)
    assert page["print"]["broken"] == [], page["print"]["broken"]       # no word of a table broken over lines
    for f in page["print"]["figs"]:                       # each fits in a printed page
        assert f["box"][3] - f["box"][1] < PRINT_H_PX, f["id"]
    for p in (png, print_png):
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    _keep(png, print_png, demo_report)


def test_demo_report_pdf(demo_report, tmp_path):
    """The PDF: A4 pages as many as the print layout predicts, every figure drawn whole on
    exactly one page (a figure cut by a page break would be drawn on two)."""
    from usblcal.report.pdf import html2pdf
    page, _, _ = inspect(demo_report, tmp_path / "profile", tmp_path / "s.png", tmp_path / "p.png")
    pdf = html2pdf(demo_report, tmp_path / "report.pdf")
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF")
    n = pdf_page_count(data)
    assert n == predicted_pages(page["print"]), (n, predicted_pages(page["print"]))
    per_page = pdf_page_images(data)
    assert len(per_page) == n
    drawn = [i for p in per_page for i in p]
    assert len(drawn) == len(EXPECTED_FIGURES) == len(set(drawn)), per_page
    boxes = re.findall(rb"/MediaBox\s*\[0 0 ([\d.]+) ([\d.]+)\]", data)
    assert len(boxes) == n and all(abs(float(w) - 595.3) < 1 and abs(float(h) - 841.9) < 1 for w, h in boxes)  # A4
    # figures share pages: at most one page holds a single figure, none is left to a page of its own
    with_figs = [p for p in per_page if p]
    assert len(with_figs) <= math.ceil(len(EXPECTED_FIGURES) / 2) + 1, per_page
    assert sum(len(p) == 1 for p in with_figs) <= 2, per_page
    _certificate_pages(pdf, n, demo_report)
    _keep(pdf)


def _certificate_pages(pdf: Path, n: int, html: Path) -> None:
    """Every page of the PDF carries its number ("page k of n"), the running header (vessel
    and job; the document number and revision) and the issue date (pdftotext, poppler)."""
    if not shutil.which("pdftotext"):
        pytest.skip("pdftotext (poppler-utils) is not installed")
    m = re.search(r'name="usblcal-result-run-id" content="([^"]+)"', html.read_text())
    number = m.group(1) if m else None
    for k in range(1, n + 1):
        text = subprocess.run(["pdftotext", "-f", str(k), "-l", str(k), "-layout", str(pdf), "-"],
                              capture_output=True, text=True, check=True).stdout
        assert f"page {k} of {n}" in text, (k, text[-300:])
        assert "USBL calibration" in text and " rev " in text and "issued " in text, (k, text[:300])
        if number:
            assert number in text, (k, number)


@pytest.fixture(scope="module")
def verification_report(tmp_path_factory):
    """``usblcal verify --report --pdf`` on a spin and reciprocal lines N, S, E, W at 300 m
    (HiPAP-class noise, steady steering: straight tracks, centimetre cross-track errors, line
    N's heading crossing north) with the exact calibration."""
    import numpy as np

    from usblcal._io import write_json_atomic
    from usblcal.frames import CONVENTION
    from usblcal.read.survey import write_survey
    from usblcal.simulate import LinePlan, Noise, Scenario, simulate_survey, spin
    T, mis = (1000.0, 2000.0, -300.0), (1.2, -0.8, 2.5)
    sc = Scenario(lines=[spin(fixes_per_heading=40)] + [LinePlan(lab, c, 0.0, half_length_m=160.0, speed_mps=1.0)
                                                        for lab, c in (("N", 0.0), ("S", 180.0), ("E", 90.0),
                                                                       ("W", 270.0))],
                  transponder_n=T, misalignment_deg=mis,
                  noise=Noise(sigma_range_m=0.1, sigma_angle_deg=0.05, sigma_heading_deg=0.05))
    d = tmp_path_factory.mktemp("verify")
    write_survey(simulate_survey(sc, np.random.default_rng(100)).survey, d / "verify.csv")
    write_json_atomic(d / "result.json", {"alpha_deg": mis[0], "beta_deg": mis[1], "gamma_deg": mis[2],
                                          "convention": CONVENTION, "transponder_n": list(T),
                                          "lever_arm_b": list(sc.lever_arm_b), "lines": []})
    assert main(["verify", str(d / "verify.csv"), "--calibration", str(d / "result.json"),
                 "--report", str(d / "verify.html"), "--pdf", str(d / "verify.pdf")]) == 0
    return d / "verify.html", d / "verify.pdf"


def test_verification_report_layout_and_pdf(verification_report, tmp_path):
    """The verification report (written by the CLI with --pdf): figures numbered in reading
    order with the spin among them, no overlap, within the page on screen and in print, and
    the PDF's pages as predicted with every figure drawn whole once."""
    html, pdf = verification_report
    png, print_png = tmp_path / "verify.png", tmp_path / "verify-print.png"
    page, errors, _ = inspect(html, tmp_path / "profile", png, print_png)
    assert errors == []
    ids = [f["id"] for f in page["screen"]["figs"]]
    assert ids[:3] == ["fig01-before-after", "fig02-calibrated", "fig03-spin-SPIN"] and len(ids) == 12, ids
    assert page["print"]["broken"] == [], page["print"]["broken"]
    for n, f in enumerate(page["screen"]["figs"], 1):
        assert f["id"].startswith(f"fig{n:02d}-") and f["caption"].startswith(f"Figure {n}. ")
    for where in ("screen", "print"):
        assert layout_faults(page[where]) == [], (where, layout_faults(page[where]))
    data = pdf.read_bytes()
    assert pdf_page_count(data) == predicted_pages(page["print"])
    drawn = [i for p in pdf_page_images(data) for i in p]
    assert len(drawn) == len(ids) == len(set(drawn))
    _certificate_pages(pdf, pdf_page_count(data), html)
    _keep(png, print_png, pdf)


def test_inspection_catches_a_broken_page(tmp_path):
    """The same inspection on a page with a console error, a thrown exception, an image that
    does not decode, an external style sheet, a figure over the text, a figure wider than
    the page and a table word broken over lines: each is caught (the checks above can fail)."""
    import numpy as np
    from matplotlib.figure import Figure

    from usblcal.report.figures import png_bytes
    fig = Figure(figsize=(4, 3))
    fig.add_subplot().plot(np.arange(3))
    img = "data:image/png;base64," + base64.b64encode(png_bytes(fig)).decode()
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><head><link rel=stylesheet href='http://127.0.0.1:9/x.css'></head><body>"
                   "<figure id=f1><img src='data:image/png;base64,AAAA'></figure>"
                   "<p>text under a figure</p>"
                   f"<figure id=f2 style='position:relative;top:-40px'><img src='{img}'><figcaption>c</figcaption>"
                   f"</figure><figure id=f3><img src='{img}' style='width:3000px'><figcaption>w</figcaption></figure>"
                   "<table style='width:40px'><tr><td style='overflow-wrap:anywhere'>legs</td><td "
                   "style='overflow-wrap:anywhere;width:8px'>unbreakable</td></tr></table>"
                   "<script>console.error('boom'); undefinedFunction();</script></body></html>")
    page, errors, requests = inspect(bad, tmp_path / "profile", tmp_path / "bad.png", tmp_path / "bad-print.png")
    kinds = {e["method"] for e in errors}
    assert "Runtime.consoleAPICalled" in kinds and "Runtime.exceptionThrown" in kinds
    assert any(u.startswith("http:") for u in requests)
    assert page["imgs"][0]["w"] == 0 and page["external"] == 2
    faults = layout_faults(page["screen"])
    assert any("f2 overlaps P" in f for f in faults), faults
    assert any(f.startswith("figure f3 img spans") for f in faults) and any("page content" in f for f in faults)
    assert any("f1: image not shown" in f for f in faults)
    assert "unbreakable" in page["screen"]["broken"]          # a word broken into letters is caught


def test_page_prediction_and_pdf_pages(tmp_path):
    """Three figures drawn 60 % of a printed page tall, with the report's style sheet: each
    is printed at most PRINT_FIGURE_MAX_MM tall, so two share a page (kept whole) and the
    third goes to the next: 2 pages predicted and 2 printed; the PDF count and the per-page
    images are read right."""
    import numpy as np
    from matplotlib.figure import Figure

    from usblcal.report.figures import png_bytes
    from usblcal.report.html import _CSS, PRINT_FIGURE_MAX_MM
    from usblcal.report.pdf import html2pdf
    imgs = {}
    for k in (1, 2, 3):             # three different images: the PDF keeps one object per image
        fig = Figure(figsize=(10, 10 * 0.6 * PRINT_H_PX / PRINT_W_PX))
        fig.add_subplot().plot(np.arange(3) * k)
        imgs[k] = "data:image/png;base64," + base64.b64encode(png_bytes(fig)).decode()
    doc = tmp_path / "three.html"
    doc.write_text(f"<!DOCTYPE html><html><head><style>{_CSS}</style></head><body>"
                   + "".join(f"<figure id=f{k}><img src='{imgs[k]}'><figcaption>Figure {k}.</figcaption></figure>"
                             for k in (1, 2, 3)) + "</body></html>")
    page, _, _ = inspect(doc, tmp_path / "profile", tmp_path / "s.png", tmp_path / "p.png")
    for f in page["print"]["figs"]:
        assert f["img"][3] - f["img"][1] <= PRINT_FIGURE_MAX_MM / 25.4 * 96 + 1, f
    assert predicted_pages(page["print"]) == 2
    data = html2pdf(doc, tmp_path / "three.pdf").read_bytes()
    assert pdf_page_count(data) == 2
    assert [len(p) for p in pdf_page_images(data)] == [2, 1]
