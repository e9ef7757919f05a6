"""Issue 20, "nothing lost, no traceback", for the lines of a raw log: a line of tens of MB
with no newline costs that line (``line_too_long``, counted once), on both engines, in every
layout, whether the file is read in chunks or given as text; the memory stays bounded by the
chunk, not the line. (The time is measured, linear, in benchmarks/bench_long_lines.py.)
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from test_ingest_engines import _same

from usblcal.read.telegrams import ReadSettings, read_log_text, read_logs
from usblcal.read.telegrams import writer as w
from usblcal.read.telegrams.framing import read_chunks
from usblcal.read.telegrams.parse import compiled_available
from usblcal.read.telegrams.rules import MAX_LINE

ENGINES = ["compiled", "numpy"] if compiled_available() else ["numpy"]
T0 = 1797206400.0 + 8 * 3600 + 37 * 60          # 2026-12-14T08:37:00Z
N = 60
REGEX = r"^<(?P<time>[0-9.]+)>\|(?P<sentence>.*)$"
LONG_MB = 24


def _lines(layout: str, t0: float = T0) -> list[bytes]:
    t = t0 + np.arange(N, dtype=float)
    s = w.gga(t, np.full(N, 22.5), np.full(N, 120.0), np.full(N, 10.0), np.full(N, 20.0))
    if layout == "bare":
        out = s
    elif layout == "regex":
        out = [f"<{x:.1f}>|{y}" for x, y in zip(t, s)]
    else:
        out = w.prefix(s, t, layout)
    return [x.encode("ascii") for x in out]


def _long(n: int, lead: bytes) -> bytes:
    """A line of n bytes (no newline): a sentence's start, then commas, spaces, stars and text."""
    body = b"$GPGGA,0837,A B*,, 1.5,*7F " * (n // 26 + 1)
    return (lead + body)[:n]


def _settings(layout: str, engine: str, **kw) -> ReadSettings:
    if layout == "regex":
        return ReadSettings(layout=f"regex:{REGEX}", policy="skip", engine=engine, **kw)
    if layout == "bare":
        kw.setdefault("date", "2026-12-14")
    return ReadSettings(layout=layout, policy="skip", engine=engine, **kw)


@pytest.mark.parametrize("layout", ["bare", "iso", "navipac", "regex"])
@pytest.mark.parametrize("where", ["middle", "first", "last, no newline", "two in a row", "crlf"])
def test_a_line_of_tens_of_mb_costs_that_line(tmp_path, layout, where):
    good = _lines(layout)
    long = _long(LONG_MB << 20, good[0][:30])
    if where == "middle":
        lines, at = good[:30] + [long] + good[30:], [31]
    elif where == "first":
        lines, at = [long] + good, [1]
    elif where == "last, no newline":
        lines, at = good + [long], [N + 1]
    elif where == "two in a row":
        lines, at = good[:30] + [long, long[::-1]] + good[30:], [31, 32]
    else:
        lines, at = [x + b"\r" for x in good[:30]] + [long + b"\r"] + [x + b"\r" for x in good[30:]], [31]
    p = tmp_path / "long.log"
    p.write_bytes(b"\n".join(lines) + (b"" if where.startswith("last") else b"\n"))
    got = []
    for engine in ENGINES:
        d = read_logs(p, _settings(layout, engine))
        s = d.summary
        assert s.bad == {"line_too_long": len(at)}, s.bad
        assert sorted(n for _, n, _ in s.examples["line_too_long"]) == at
        assert all(len(x) <= 80 for _, _, x in s.examples["line_too_long"])
        assert s.records == {"GGA": N} and s.lines == N + len(at) and s.blank == 0
        gga = d.tables["GGA"]
        want = [i + 1 + sum(a <= i + 1 + k for k, a in enumerate(at)) for i in range(N)]
        assert gga.get_column("lineno").to_list() == want
        np.testing.assert_allclose(gga.get_column("time").to_numpy(), T0 + np.arange(N), atol=1e-6)
        got.append(d)
    if len(got) == 2:
        _same(*got)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("chunk", [1 << 23, 1000, 97])
def test_the_longest_line_read_is_max_line(engine, chunk, tmp_path):
    """A line of MAX_LINE bytes is read (here: an unknown telegram); one byte more is too long,
    in a file read in chunks smaller or larger than the line, and as text."""
    good = _lines("bare")
    at_limit, over = _long(MAX_LINE, b"$XXABC,"), _long(MAX_LINE + 1, b"$XXABC,")
    text = b"\n".join(good[:10] + [at_limit] + good[10:20] + [over] + good[20:]) + b"\n"
    p = tmp_path / "edge.log"
    p.write_bytes(text)
    for d in (read_logs(p, _settings("bare", engine, chunk_bytes=chunk)),
              read_log_text(text, _settings("bare", engine))):
        assert d.summary.bad == {"unknown": 1, "line_too_long": 1}
        assert [n for _, n, _ in d.summary.examples["unknown"]] == [11]
        assert [n for _, n, _ in d.summary.examples["line_too_long"]] == [22]
        assert d.summary.records == {"GGA": N}


@pytest.mark.parametrize("engine", ENGINES)
def test_a_long_line_in_text_given_whole_is_counted_once(engine):
    good = _lines("iso")
    text = b"\n".join(good[:5] + [_long(5 << 20, good[0][:30])] + good[5:]) + b"\n"
    d = read_log_text(text, _settings("iso", engine))
    assert d.summary.bad == {"line_too_long": 1} and d.summary.records == {"GGA": N}


def test_reading_past_a_long_line_keeps_the_memory_to_the_chunk(tmp_path):
    """The chunks of a file with a 40 MB line and no newline in it: every byte of the other
    lines is given, the long line only as its first MAX_LINE + 1 bytes, and the reader's
    memory stays about the ring of chunk buffers (here 1 MiB chunks), not the line."""
    good = b"\n".join(_lines("bare")) + b"\n"
    p = tmp_path / "one-line.log"
    with open(p, "wb") as f:
        f.write(good)
        f.write(b"x" * (40 << 20))
        f.write(b"\n" + good)
    tracemalloc.start()
    try:
        chunks = [bytes(c) for c in read_chunks(p, 1 << 20)]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    data = b"".join(chunks)
    assert data == good + b"x" * (MAX_LINE + 1) + b"\n" + good
    assert peak < 12 << 20, peak


@pytest.mark.skipif(not compiled_available(), reason="the compiled reader (_scan) was not built")
def test_the_scanner_refuses_a_longest_line_below_one():
    from usblcal.read.telegrams import engine_compiled as ec
    from usblcal.read.telegrams import rules
    try:
        with pytest.raises(ValueError, match="max_line"):
            ec._cscan.configure(**{**rules.scanner_config(), "max_line": 0})
    finally:
        ec._cscan.configure(**rules.scanner_config())


def test_the_progress_counts_every_byte_of_a_file_with_a_long_line(tmp_path):
    """The progress bar reaches the file's size: the bytes read past a long line count too."""
    good = b"\n".join(_lines("iso")) + b"\n"
    p = tmp_path / "bar.log"
    later = b"\n".join(_lines("iso", T0 + N))
    p.write_bytes(b"\xef\xbb\xbf" + good + _long(5 << 20, b"$GPGGA,") + b"\n" + later)   # a BOM, no final newline
    seen: list[int] = []
    d = read_logs(p, ReadSettings(layout="iso", policy="skip", chunk_bytes=1 << 20), progress=seen.append)
    assert sum(seen) == p.stat().st_size
    assert d.summary.bad == {"line_too_long": 1} and d.summary.records == {"GGA": 2 * N}
