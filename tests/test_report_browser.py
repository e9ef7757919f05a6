"""The demo's report opened in headless Chromium (Debian's /usr/bin/chromium, started here):
the page loads with no console errors and no request leaving the file, every figure is
present with a non-zero size, and a full-page screenshot PNG is written.

The browser is driven with the Chrome DevTools protocol over --remote-debugging-pipe
(file descriptors 3 and 4, NUL-separated JSON): no websocket or Playwright needed.
Set USBLCAL_ARTIFACTS=DIR to keep the report and the screenshot.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from usblcal.cli import main

CHROMIUM = os.environ.get("USBLCAL_CHROMIUM", "/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--remote-debugging-pipe"]
EXPECTED_FIGURES = {"fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig11", "fig12", "res_heading", "res_time",
                    "res_slant_range", "res_offset_depth"}

pytestmark = pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.access(CHROMIUM, os.X_OK)),
                                reason=f"Debian chromium not installed at {CHROMIUM} (apt-get install -y chromium)")


class PipeCDP:
    """Minimal Chrome DevTools protocol client over --remote-debugging-pipe."""

    def __init__(self, user_data_dir: Path, timeout: float = 60.0):
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()

        def fds():   # in the child: the pipe ends become fds 3 (commands in) and 4 (messages out)
            os.dup2(to_chrome_r, 3)
            os.dup2(from_chrome_w, 4)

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


def inspect(html_file: Path, profile: Path, png: Path) -> tuple[dict, list, list]:
    """Open ``html_file``; return (page state, console errors, request URLs) and write ``png``."""
    cdp = PipeCDP(profile)
    try:
        target = cdp.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = cdp.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            cdp.send(f"{domain}.enable", session=sess)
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
        size = cdp.send("Page.getLayoutMetrics", session=sess)["cssContentSize"]
        shot = cdp.send("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True,
                                                   "clip": {"x": 0, "y": 0, "width": size["width"],
                                                            "height": size["height"], "scale": 1}}, session=sess)
        png.write_bytes(base64.b64decode(shot["data"]))
    finally:
        cdp.close()
    errors = [e for e in cdp.events if
              (e.get("method") == "Runtime.consoleAPICalled" and e["params"].get("type") in ("error", "assert"))
              or e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"].get("level") == "error")]
    requests = [e["params"]["request"]["url"] for e in cdp.events if e.get("method") == "Network.requestWillBeSent"]
    return page, errors, requests


def test_demo_report_in_chromium(demo_report, tmp_path):
    png = tmp_path / "report.png"
    page, errors, requests = inspect(demo_report, tmp_path / "profile", png)
    assert errors == [], errors
    assert requests and all(u.startswith(("file:", "data:")) for u in requests), requests
    assert page["ready"] == "complete" and page["external"] == 0
    assert {"summary", "export", "checks", "positioning", "quality", "lines", "history", "figures"} <= set(page["sections"])
    figs = {i["fig"] for i in page["imgs"]}
    assert figs == EXPECTED_FIGURES, figs
    for i in page["imgs"]:
        assert i["complete"] and i["w"] > 0 and i["h"] > 0 and i["cw"] > 0 and i["ch"] > 0, i
        assert i["src"].startswith("data:image/png;base64")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    keep = os.environ.get("USBLCAL_ARTIFACTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(keep) / "report.png")
        shutil.copy(demo_report, Path(keep) / "report.html")


def test_inspection_catches_a_broken_page(tmp_path):
    """The same inspection on a page with a console error, a thrown exception, an image that
    does not decode and an external style sheet: each is caught (the checks above can fail)."""
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><head><link rel=stylesheet href='http://127.0.0.1:9/x.css'></head><body>"
                   "<figure id=f1><img src='data:image/png;base64,AAAA'></figure>"
                   "<script>console.error('boom'); undefinedFunction();</script></body></html>")
    page, errors, requests = inspect(bad, tmp_path / "profile", tmp_path / "bad.png")
    kinds = {e["method"] for e in errors}
    assert "Runtime.consoleAPICalled" in kinds and "Runtime.exceptionThrown" in kinds
    assert any(u.startswith("http:") for u in requests)
    assert page["imgs"][0]["w"] == 0 and page["external"] == 2
