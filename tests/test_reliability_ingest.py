"""Issue 9, "nothing lost, nothing silently wrong", for the raw-log reader and the ingest:

- real telegrams that used to pass as fixes (error codes, filtered and predicted fixes, zero
  fixes, GAPS depth validity and unknown transponders, estimated GNSS positions);
- empty and missing fields in every telegram (a fuzz of 1e5 lines on both engines);
- the two engines giving the same reasons on CR, NUL and other odd bytes;
- files with CR line endings, UTF-16, gzip, and the same file given twice;
- every numeric setting checked in the settings objects and by ``usblcal ingest``;
- the ping table's travel time two-way, end to end through box-in;
- messages bounded and free of control characters.
"""

from __future__ import annotations

import functools
import gzip
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from usblcal.read.telegrams import (REASONS, TELEGRAMS, LogError, ReaderOptions, ReadSettings, read_log_text,
                                    read_logs)
from usblcal.read.telegrams import writer as w
from usblcal.read.telegrams.parse import compiled_available

from test_ingest_engines import _same

LOGS = Path(__file__).parent / "data" / "logs"
ENGINES = ["compiled", "numpy"] if compiled_available() else ["numpy"]
OPTS = ReaderOptions(psimssb_north_up_axes="x-east", ptsax_frame="raw", ptsax_transceiver_depth=0.0,
                     evologics_axes="rfu")
ZDA = w.sentence("GPZDA,083700.00,14,12,2026,00,00")
needs_both = pytest.mark.skipif(not compiled_available(), reason="the compiled reader (_scan) was not built")


def _read(text, engine="numpy", policy="skip", **kw):
    kw.setdefault("options", OPTS)
    return read_log_text(text, ReadSettings(policy=policy, engine=engine, **kw))


def _documented(reason: str) -> bool:
    return reason in REASONS or reason.split(":", 1)[0] in REASONS


def _accounted(d) -> None:
    s = d.summary
    assert s.lines == s.blank + s.n_bad + sum(s.records.values()), (s.lines, s.blank, s.bad, s.records)
    assert all(_documented(r) for r in s.bad), s.bad


# ----------------------------------------------------------------------------- every telegram's sentences

_VALUE = {"f": "1.5", "i": "3", "s": "A1", "hms": "083701.25", "lat": "2230.50000", "lon": "12000.50000",
          "hex": "00000000", "date6": "141226", "signed": " 0012"}


def _field_value(f) -> str:
    if f.choices:
        return f.choices[0]
    if f.kind in ("f", "i") and (f.lo is not None or f.hi is not None):
        lo = f.lo if f.lo is not None else f.hi - 2
        hi = f.hi if f.hi is not None else lo + 2
        v = (lo + hi) / 2
        return str(int(v)) if f.kind == "i" else f"{v:.2f}"
    return _VALUE[f.kind]


def _golden_sentences() -> list[str]:
    """The sentences of the golden logs, without their logger prefixes."""
    out = []
    for p in sorted(LOGS.glob("*.log")):
        for ln in p.read_text().split("\n"):
            m = re.search(r"([$!][A-Z]{3,}[,*]|USBLLONG,|USBLANGLES,|:[0-9A-F]{6} )", ln)
            if m:
                out.append(ln[m.start():])
    return out


def sentences_of_every_telegram() -> dict[str, list[str]]:
    """Sentences of every registered telegram: from the golden logs, and one made from each
    telegram's field table (so a telegram registered later is covered too)."""
    return _sentences(tuple(TELEGRAMS.values()))


@functools.lru_cache(maxsize=4)
def _sentences(telegrams: tuple) -> dict[str, list[str]]:
    from usblcal.read.telegrams.engine_numpy import _code_of
    names = list(TELEGRAMS)
    out: dict[str, list[str]] = {n: [] for n in names}
    for s in _golden_sentences():
        code = _code_of(s.split(",", 1)[0].split("*", 1)[0])
        if code >= 0:
            out[names[code]].append(s)
    for name, t in TELEGRAMS.items():
        if t.match == "lead":
            continue                     # fixed width (TSS1): the golden sentences only
        addr = {"talker": f"GP{name}", "address": name, "literal": name}[t.match]
        body = ",".join([addr] + [_field_value(f) for f in t.fields])
        out[name].append(("$" + body + "*" + w.checksum(body)) if t.match != "literal" and t.checksum else
                         (("$" + body) if t.match != "literal" else body))
    return {k: v for k, v in out.items() if v}


def _split(s: str) -> tuple[str, list[str], bool]:
    """(lead, fields with the address first, whether it had a checksum)."""
    if s[:1] in "$!" and len(s) > 3 and s[-3] == "*":
        return s[0], s[1:-3].split(","), True
    if s[:1] in "$!":
        return s[0], s[1:].split(","), False
    return "", s.split(","), False


def _join(lead: str, fields: list[str], ck: bool, good_ck: bool = True) -> str:
    body = ",".join(fields)
    if not ck:
        return lead + body
    return f"{lead}{body}*{w.checksum(body) if good_ck else '00'}"


def emptied(s: str, rng: np.random.Generator) -> str:
    """``s`` with fields emptied, removed, cut off or added (the checksum made right again, mostly)."""
    lead, f, ck = _split(s)
    if len(f) < 2:                      # fixed width (TSS1): a field blanked, dropped or cut off
        i, j = sorted(int(v) for v in rng.integers(1, len(s) + 1, 2))
        op = int(rng.integers(0, 3))
        return (s[:i] + " " * (j - i) + s[j:]) if op == 0 else (s[:i] + s[j:]) if op == 1 else s[:i]
    for _ in range(int(rng.integers(1, 4))):
        j = int(rng.integers(1, max(len(f), 2)))
        op = int(rng.integers(0, 7))
        if op == 0 and j < len(f):
            f[j] = ""                                   # one empty field
        elif op == 1 and j < len(f):
            del f[j]                                    # one field missing (the rest shifted)
        elif op == 2:
            f = f[:j]                                   # the sentence cut after field j
        elif op == 3:
            f.insert(j, "")                             # an extra empty field
        elif op == 4:
            f = f[:1] + [""] * (len(f) - 1)             # every field empty
        elif op == 5:
            f = f[:1]                                   # the address alone
        else:
            f = f + [""] * int(rng.integers(1, 4))     # trailing empty fields
    if not ck and lead and rng.random() < 0.3:
        ck = True
    return _join(lead, f, ck, good_ck=rng.random() < 0.95)


def _mixed(rng: np.random.Generator, n: int, share: float, mutate) -> list:
    """n sentences of every telegram (picked at random), ``share`` of them ``mutate(s, rng)``."""
    by_name = sentences_of_every_telegram()
    names = list(by_name)
    out = []
    for k in rng.integers(0, len(names), n):
        pool = by_name[names[k]]
        s = pool[int(rng.integers(0, len(pool)))]
        out.append(mutate(s, rng) if rng.random() < share else s)
    return out


def fuzz_log(rng: np.random.Generator, n: int, emptied_share: float = 0.6, distinct: int | None = None) -> list[str]:
    """n lines: sentences of every telegram, most with empty or missing fields (``distinct``: drawn
    from that many made first, which is faster for long logs)."""
    if distinct is None or distinct >= n:
        return _mixed(rng, n, emptied_share, emptied)
    pool = _mixed(rng, distinct, emptied_share, emptied)
    return [pool[i] for i in rng.integers(0, distinct, n)]


ODD = [b"\r", b"\x00", b"\x1b", b"\t", b"\x0b", b"\x0c", b"\x7f", b"\xff", b"\x80", b"\xc3\xa9", b" ", b'"', b"'", b";"]


def odd_bytes(s: str, rng: np.random.Generator) -> bytes:
    """``s`` with a few odd bytes (CR, NUL, ESC, tabs, DEL, non-ASCII, quotes) put in or over
    its characters; the checksum, when it has one, made right again for the new bytes (mostly)."""
    lead, f, ck = _split(s)
    b = bytearray(",".join(f).encode("ascii"))
    for _ in range(int(rng.integers(1, 4))):
        pos = int(rng.integers(0, len(b) + 1))
        odd = ODD[int(rng.integers(0, len(ODD)))]
        if rng.random() < 0.5 and pos < len(b):
            b[pos:pos + 1] = odd
        else:
            b[pos:pos] = odd
    out = lead.encode("ascii") + bytes(b)
    if ck:
        x = 0
        for c in b:
            x ^= c
        out += b"*" + (f"{x:02X}".encode() if rng.random() < 0.95 else b"00")
    return out


def odd_log(rng: np.random.Generator, n: int) -> list[bytes]:
    """n lines (bytes): sentences of every telegram, most with odd bytes."""
    return [x if isinstance(x, bytes) else x.encode("ascii") for x in _mixed(rng, n, 0.7, odd_bytes)]


# ----------------------------------------------------------------------------- 1. telegrams that passed as fixes

NRY = "$PSIMSSB,083733.036,M17,A,NRy,C,N,F,0.000,0.000,0.000,20.000,T,0.003731,*08"   # as HiPAP/APOS emit it


def _ssb(status="A", code="", filt="M", x="12.500", y="-3.250", depth="297.000", tp="B01", t="083701.000"):
    return w.sentence(f"PSIMSSB,{t},{tp},{status},{code},C,H,{filt},{x},{y},{depth},0.5,N,,")


@pytest.mark.parametrize("engine", ENGINES)
def test_an_error_code_is_a_rejection_counted_with_its_code(engine):
    d = _read("\n".join([ZDA, NRY]), engine)
    assert "PSIMSSB" not in d.summary.records        # was read as a fix at the transceiver
    assert d.summary.bad == {"error_code:NRy": 1}
    assert "error_code:NRy" in d.summary.format()
    lines = [ZDA, _ssb(code="Rej", t="083701.000"), _ssb(code="NRy", t="083702.000"), _ssb(t="083703.000"),
             _ssb(status="V", code="E12", t="083704.000"), _ssb(code="Rej", t="083705.000")]
    d = _read("\n".join(lines), engine)
    assert d.summary.records == {"ZDA": 1, "PSIMSSB": 1}
    assert d.summary.bad == {"error_code:Rej": 2, "error_code:NRy": 1, "error_code:E12": 1}
    assert [n for _, n, _ in d.summary.examples["error_code:Rej"]] == [2, 6]
    with pytest.raises(LogError, match=r"line 2: the USBL system reports an error code .*\[error_code:NRy\]"):
        _read("\n".join([ZDA, NRY]), engine, policy="raise")


@pytest.mark.parametrize("engine", ENGINES)
def test_filtered_and_predicted_fixes_are_refused_unless_accepted(engine):
    lines = [ZDA, _ssb(filt="M", t="083701.000"), _ssb(filt="F", t="083702.000"), _ssb(filt="P", t="083703.000"),
             _ssb(filt="", t="083704.000")]
    d = _read("\n".join(lines), engine)
    assert d.summary.bad == {"filtered": 1, "predicted": 1}
    assert d.tables["PSIMSSB"].get_column("lineno").to_list() == [2, 5]
    for kw, kept in ((dict(usbl_accept_filtered=True), [2, 3, 5]), (dict(usbl_accept_predicted=True), [2, 4, 5]),
                     (dict(usbl_accept_filtered=True, usbl_accept_predicted=True), [2, 3, 4, 5])):
        d = _read("\n".join(lines), engine, options=ReaderOptions(**kw))
        assert d.tables["PSIMSSB"].get_column("lineno").to_list() == kept, kw


@pytest.mark.parametrize("engine", ENGINES)
def test_zero_fixes_are_refused_in_every_usbl_telegram(engine):
    gaps_date = "14,12,2026"
    lines = [ZDA,
             _ssb(x="0.000", y="0.000", depth="0.000", t="083701.000"),
             _ssb(x="0.000", y="0.000", depth="297.000", t="083702.000"),          # on the axis: a real fix
             w.sentence(f"PTSAX,#1,083703.000,{gaps_date},3,0.00,0.00,F,0.00,1,9999.00"),
             w.sentence("PSONLLD,083704.000,1101,A,0.0,0.0,0.00,1.0,0.8,45.0,0.5,,,,"),
             "USBLLONG,1002.500,1002.000,2,0.0,0.0,0.0,0,0,0,0,0,0,170000,-50,200,0.5"]
    d = _read("\n".join(lines), engine, layout="bare")
    assert d.summary.bad.get("zero_fix") == 4
    assert sorted(n for _, n, _ in d.summary.examples["zero_fix"]) == [2, 4, 5, 6]
    assert d.tables["PSIMSSB"].get_column("lineno").to_list() == [3]


@pytest.mark.parametrize("engine", ENGINES)
def test_gaps_sentences_as_the_manual_writes_them(engine):
    """GAPS writes the frame number as #nnnnn (it was a bad_field), the position validity as a
    hex digit (one bit per hydrophone), the depth validity 0 (none), 1 or 2; ids -128 to -1 are
    transponders it does not know."""
    lines = [w.sentence("PTSAX,#16069,124544.449,18,12,2017,1,17.95,-25.58,F,1013.10,1,9999.00"),
             w.sentence("PTSAG,#16068,124544.449,18,12,2017,1,4305.25355,N,00631.76852,E,F,1013.10,1,9999.00"),
             w.sentence("PTSAX,#16070,124545.449,18,12,2017,1,17.95,-25.58,F,1013.10,0,9999.00"),      # no depth
             w.sentence("PTSAG,#16071,124545.449,18,12,2017,-3,4305.25355,N,00631.76852,E,F,1013.10,1,9999.00"),
             w.sentence("PTSAX,#16072,124546.449,18,12,2017,1,17.95,-25.58,V,1013.10,1,9999.00"),      # not hex
             w.sentence("PTSAX,#16073,124547.449,18,12,2017,1,17.95,-25.58,7,1013.10,2,9999.00")]      # 3 of 4
    d = _read("\n".join(lines), engine)
    assert d.summary.records == {"PTSAX": 2, "PTSAG": 1}
    assert d.summary.bad == {"invalid_status": 1, "unknown_transponder": 1, "bad_field": 1}
    assert sorted(n for _, n, _ in d.summary.examples["invalid_status"]) == [3]
    assert d.tables["PTSAX"].get_column("b").to_list() == [17.95, 17.95]          # y = X (forward)


@pytest.mark.parametrize("engine", ENGINES)
def test_estimated_manual_and_simulated_gnss_positions_are_refused(engine):
    def gga(t, q):
        return w.sentence(f"GPGGA,{t},2230.00000000,N,12000.00000000,E,{q},12,0.8,10.000,M,20.000,M,,")

    def rmc(t, mode):
        return w.sentence(f"GPRMC,{t},A,2230.00000000,N,12000.00000000,E,3.2,45.0,141226,,,{mode}")
    lines = [ZDA] + [gga(f"0837{10 + q:02d}.00", q) for q in range(10)] + \
        [rmc(f"0838{10 + k:02d}.00", m) for k, m in enumerate("ADEMSN")]
    d = _read("\n".join(lines), engine)
    assert d.tables["GGA"].get_column("quality").to_list() == [1.0, 2.0, 3.0, 4.0, 5.0, 9.0]
    assert d.tables["RMC"].get_column("lineno").to_list() == [12, 13]
    assert d.summary.bad == {"invalid_status": 4 + 4}


@pytest.mark.parametrize("engine", ENGINES)
def test_a_zero_propagation_time_is_no_range(engine):
    ok = "USBLLONG,1002.500,1002.000,2,10.0,-4.0,250.0,0,0,0,0,0,0,170000,-50,200,0.5"
    zero = "USBLLONG,1003.500,1003.000,2,10.0,-4.0,250.0,0,0,0,0,0,0,0,-50,200,0.5"
    d = _read("\n".join([ok, zero]), engine, layout="bare")
    assert d.summary.bad == {"out_of_range": 1, "no_time": 1}


@pytest.mark.parametrize("engine", ENGINES)
def test_many_distinct_error_codes_are_counted_in_a_bounded_set_of_reasons(engine):
    lines = [ZDA] + [_ssb(code=f"E{k:02d}", t=f"0838{k // 10:01d}{k % 10:01d}.{k:03d}") for k in range(40)]
    d = _read("\n".join(lines), engine)
    codes = [k for k in d.summary.bad if k.startswith("error_code:")]
    assert len(codes) == 17 and d.summary.bad["error_code:(other)"] == 40 - 16
    assert sum(d.summary.bad.values()) == 40


# ----------------------------------------------------------------------------- 2. empty and missing fields

def test_phinf_with_an_empty_status_word_is_a_counted_bad_line():
    """``$PHINF,*75`` (an empty status word) raised IndexError whatever the policy."""
    hdt = w.sentence("HEHDT,10.00,T")
    lines = w.prefix(["$PHINF,*75", hdt, w.sentence("PHINF"), hdt], 1797206400.0 + np.arange(4), "iso")
    for engine in ENGINES:
        for policy in ("skip", "warn"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                d = _read("\n".join(lines), engine, policy=policy, layout="iso")
            assert d.summary.bad == {"missing_field": 1, "truncated": 1} and d.summary.records == {"HDT": 2}
        with pytest.raises(LogError, match="line 1.*missing_field"):
            _read("\n".join(lines), engine, policy="raise", layout="iso")


@pytest.mark.parametrize("layout", ["bare", "navipac"])
def test_fuzz_empty_and_missing_fields_of_every_telegram(tmp_path, layout):
    """1e5 lines of every registered telegram, most with fields emptied, removed, cut off or
    added: only documented reasons, every line counted once, both engines the same."""
    rng = np.random.default_rng(90 + len(layout))
    lines = fuzz_log(rng, 100_000, distinct=25_000)
    unchanged = set(_golden_sentences()) | {x for v in sentences_of_every_telegram().values() for x in v}
    emptied_ones = set(lines) - unchanged
    assert {TELEGRAMS_BY_LINE(s) for s in emptied_ones} >= set(sentences_of_every_telegram())
    if layout != "bare":
        lines = w.prefix(lines, 1797206400.0 + np.arange(len(lines)) * 0.01, layout)
    p = tmp_path / "fuzz.log"
    p.write_text("\n".join(lines) + "\n")
    got = [read_logs(p, ReadSettings(layout=layout, policy="skip", options=OPTS, engine=e, chunk_bytes=1 << 20))
           for e in ENGINES]
    for d in got:
        _accounted(d)
        assert d.summary.lines == 100_000
        assert d.summary.bad.get("missing_field", 0) > 1000 and d.summary.bad.get("truncated", 0) > 1000
    if len(got) == 2:
        _same(*got)


def TELEGRAMS_BY_LINE(s: str) -> str | None:
    from usblcal.read.telegrams.engine_numpy import _code_of
    code = _code_of(s.split(",", 1)[0].split("*", 1)[0])
    return list(TELEGRAMS)[code] if code >= 0 else None


@pytest.mark.parametrize("policy", ["raise", "warn"])
def test_fuzz_empty_fields_raise_only_log_errors(policy):
    rng = np.random.default_rng(4)
    for _ in range(30):
        text = "\n".join(fuzz_log(rng, int(rng.integers(1, 80))))
        for e in ENGINES:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    d = _read(text, e, policy=policy)
            except LogError as exc:
                assert policy == "raise" and _documented(exc.reason) and exc.lineno >= 1
            else:
                _accounted(d)
                assert policy == "warn" or d.summary.n_bad == 0


# ----------------------------------------------------------------------------- 3. odd bytes: the same on both engines

@needs_both
def test_a_cr_inside_a_line_gives_the_same_reason_on_both_engines():
    for text in (b"$PSIMSSB\r,", b"$GPZDA,000001.00,14,12,2026\r,00,00*6A", b"$\rPZDA,000001.00,14,12,2026,00,00*05",
                 b"R1 1 2026:12:14:00:00:01.000 $PTSAX\r,42,000006.500,14,12,2026,3,10.00,-4.00,1,250.00,1,248.0*2E"):
        lay = "navipac" if text.startswith(b"R1") else "bare"
        got = [_read(text, e, layout=lay) for e in ENGINES]
        _same(*got)
        assert got[0].summary.n_bad == 1, (text, got[0].summary.bad)


@needs_both
@pytest.mark.parametrize("layout", ["bare", "iso", "navipac"])
def test_fuzz_odd_bytes_same_reasons_on_both_engines(layout):
    """CR, NUL, ESC, tabs, DEL, non-ASCII and quotes put into sentences of every telegram:
    both engines give the same tables and reasons, line for line."""
    rng = np.random.default_rng(7 + len(layout))
    for crlf in (False, True):
        ls = odd_log(rng, 20_000)
        if layout != "bare":
            pre = [p.split(" $X")[0].encode() for p in w.prefix(["$X"] * len(ls), 1797206400.0 + np.arange(len(ls)) * 0.01,
                                                                   layout)]
            ls = [a + b" " + b for a, b in zip(pre, ls)]
        text = (b"\r\n" if crlf else b"\n").join(ls)
        got = [_read(text, e, layout=layout) for e in ENGINES]
        for d in got:
            _accounted(d)
        _same(*got)


@pytest.mark.parametrize("engine", ENGINES)
def test_control_characters_never_reach_a_record_text(engine):
    lines = [ZDA, _ssb(tp="B\x1b[2J1", t="083701.000"), _ssb(tp="B\r01", t="083702.000")]
    d = _read("\n".join(lines).encode("ascii"), engine)
    tps = d.tables["PSIMSSB"].get_column("tp").to_list()
    assert tps == ["B?[2J1", "B?01"]


# ----------------------------------------------------------------------------- 7. the ping table is two-way

T_BOX = np.array([163780.57, 2489603.35, -800.0])    # the transponder, TWD97/TM2 (EPSG:3826)
LEVER = np.array([1.5, -2.0, -6.0])
TURNAROUND = 0.0125
SPEED = 5.0


def _spiral(t: np.ndarray, t0: float, r0: float = 250.0, k: float = 0.5):
    """Antenna position, grid heading, pitch, roll of a vessel spiralling out from r0 at k m/s
    round the transponder at SPEED m/s (smooth, so interpolation between samples is exact enough)."""
    r = r0 + k * (t - t0)
    w_ = SPEED / r
    phi = (SPEED / k) * np.log(r / r0)
    E, N = T_BOX[0] + r * np.sin(phi), T_BOX[1] + r * np.cos(phi)
    dE, dN = k * np.sin(phi) + r * np.cos(phi) * w_, k * np.cos(phi) - r * np.sin(phi) * w_
    heading = np.mod(np.degrees(np.arctan2(dE, dN)), 360.0)
    pitch = 1.2 * np.sin(2 * np.pi * t / 7.0)
    roll = 2.5 * np.sin(2 * np.pi * t / 9.0 + 0.4)
    H = 3.0 + 0.4 * np.sin(2 * np.pi * t / 8.0)
    return np.column_stack([E, N, H]), heading, pitch, roll


def write_travel_time_log(path: Path, duration: float = 900.0):
    """A survey log (GGA + ZDA 10 Hz, PASHR 10 Hz, EvoLogics USBLLONG every 5 s, ISO logger
    stamps) of pings whose two-way times are ray traced through a linear profile with the
    vessel moving during each round trip; USBLLONG logs the one-way propagation time (the
    round trip less the turn-around, halved). Returns the profile."""
    from usblcal.align.project import ProjectionSpec, make_projector
    from usblcal.correct.soundspeed import RayTrace
    from usblcal.frames import attitude2C_nb, predict_fix
    from usblcal.simulate.pings import layered_profile
    profile = layered_profile("linear", 1500.0)
    model = RayTrace(profile)
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    t0 = 1797206400.0
    tn = np.round(t0 + np.arange(0.0, duration, 0.1), 3)
    p, hd, pitch, roll = _spiral(tn, t0)
    lat, lon = proj.inverse(p[:, 0], p[:, 1])
    true_hd = np.mod(hd + proj.convergence(lat, lon), 360.0)
    rows = [(t, s) for t, a, b in zip(tn, w.gga(tn, lat, lon, p[:, 2] - 20.0, np.full(tn.size, 20.0)), w.zda(tn))
            for s in (a, b)]
    rows += list(zip(tn + 0.001, w.pashr(tn, true_hd, pitch, roll, np.zeros(tn.size))))

    def transducer(t):
        pp, h, pt, rl = _spiral(t, t0)
        C = attitude2C_nb(h, pt, rl)
        return pp, C, pp + np.einsum("nij,j->ni", C, LEVER)
    t_tx = t0 + np.arange(20.0, duration - 20.0, 5.0)
    _, _, P_tx = transducer(t_tx)
    down = model.one_way(P_tx, T_BOX, 0.0).time_s
    tt = 2 * down + TURNAROUND
    for _ in range(6):
        _, _, P_rx = transducer(t_tx + tt)
        tt = down + TURNAROUND + model.one_way(P_rx, T_BOX, 0.0).time_s
    t_rx = t_tx + tt
    p_rx, C_rx, _ = transducer(t_rx)
    fix = predict_fix(T_BOX, p_rx, C_rx, LEVER)
    stamp = np.round(t_rx + 0.25, 3)
    prop_us = (tt - TURNAROUND) / 2 * 1e6
    rows += [(s, f"USBLLONG,{100 + k + s - r:.6f},{100 + k:.6f},7,{x:.4f},{y:.4f},{z:.4f},0,0,0,0,0,0,{pu:.4f},-50,200,0.5")
             for k, (s, r, (x, y, z), pu) in enumerate(zip(stamp, t_rx, fix, prop_us))]
    rows.sort(key=lambda r: r[0])
    path.write_text("\n".join(w.prefix([s for _, s in rows], np.array([t for t, _ in rows]), "iso")) + "\n")
    return profile, t_tx, tt


def test_ingested_pings_are_two_way_and_box_in_recovers_the_transponder(tmp_path):
    """Simulated travel-time log -> ingest -> box-in: the ping table's travel_time is the
    two-way time (it was the logged one-way time, so box-in halved every range)."""
    from usblcal.align import IngestConfig, ProjectionSpec, ingest
    from usblcal.estimate.boxin import BoxIn
    from usblcal.read.pings import pings_from_frame
    log = tmp_path / "evo.log"
    profile, t_tx, tt = write_travel_time_log(log)
    cfg = IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="iso", policy="raise", options=ReaderOptions(evologics_axes="rfu")),
                       projection=ProjectionSpec("epsg", epsg=3826), lines="none", ping_turnaround=TURNAROUND)
    res = ingest([log], cfg)
    pings = pings_from_frame(res.pings, source="ingested")
    assert len(pings) == t_tx.size
    np.testing.assert_allclose(pings.travel_time, tt, atol=1e-8)            # two-way, turn-around included
    np.testing.assert_allclose(pings.time_tx, t_tx, atol=2e-6)
    r = BoxIn(sound_model="raytrace", solve_travel_time_bias=True).fit(pings, profile, LEVER).result_
    f = r.transponder("7")
    assert r.rejected["total"] == 0
    np.testing.assert_allclose(f.transponder_n, T_BOX, atol=0.01)      # measured: 0.1 mm
    assert abs(f.travel_time_bias_s - TURNAROUND) < 2e-6


# ----------------------------------------------------------------------------- 4. files that are not text logs, files twice

GGA_LINE = w.sentence("GPGGA,000001.00,2230.00000000,N,12000.00000000,E,4,12,0.8,10.000,M,20.000,M,,")


def _cli(argv, capsys):
    from usblcal.cli import main
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("kind", ["cr", "utf16", "utf16-nobom", "utf16be", "gzip"])
def test_a_file_that_is_not_a_text_log_is_named_with_what_was_found(tmp_path, kind, capsys):
    text = "\n".join([ZDA, GGA_LINE] * 50) + "\n"
    data = {"cr": text.replace("\n", "\r").encode(), "utf16": text.encode("utf-16"),
            "utf16-nobom": text.encode("utf-16-le"), "utf16be": text.encode("utf-16"),
            "gzip": gzip.compress(text.encode())}[kind]
    if kind == "utf16be":
        data = b"\xfe\xff" + text.encode("utf-16-be")
    p = tmp_path / f"gnss_{kind}.log"
    p.write_bytes(data)
    want = {"cr": "CR line endings", "utf16": "UTF-16", "utf16-nobom": "UTF-16", "utf16be": "UTF-16",
            "gzip": "gzip"}[kind]
    with pytest.raises(LogError, match=want) as exc:
        read_logs(p, ReadSettings(policy="skip"))
    assert str(p) in str(exc.value) and exc.value.path == str(p)
    rc, out, err = _cli(["ingest", str(p), "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 2 and want in err and p.name in err and "no USBL fixes" not in err


def test_a_utf8_byte_order_mark_is_skipped_and_said(tmp_path):
    p = tmp_path / "bom.log"
    p.write_bytes(b"\xef\xbb\xbf" + (ZDA + "\n" + GGA_LINE + "\n").encode())
    for e in ENGINES:
        d = read_logs(p, ReadSettings(policy="raise", engine=e))
        assert d.summary.records == {"ZDA": 1, "GGA": 1} and d.summary.n_bad == 0
        assert any("byte-order mark" in n for n in d.summary.notes)


def test_the_same_log_given_twice_is_named(tmp_path, capsys):
    a = tmp_path / "usbl.log"
    a.write_text(ZDA + "\n" + GGA_LINE + "\n")
    (tmp_path / "sub").mkdir()
    copy = tmp_path / "copy.log"
    copy.write_bytes(a.read_bytes())
    link = tmp_path / "link.log"
    link.symlink_to(a)
    for pair, said in (([a, a], "given twice"), ([a, tmp_path / "sub" / ".." / "usbl.log"], "the same file as"),
                       ([a, link], "the same file as"), ([a, copy], "same bytes as")):
        with pytest.raises(LogError, match=said) as exc:
            read_logs(pair, ReadSettings(policy="skip"))
        assert exc.value.path == str(pair[1])
    rc, out, err = _cli(["ingest", str(a), str(a), "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 2 and "usbl.log" in err and "given twice" in err
    other = tmp_path / "other.log"                      # the same size, other bytes: fine
    other.write_text(ZDA + "\n" + GGA_LINE.replace("10.000", "11.000") + "\n")
    assert other.stat().st_size == a.stat().st_size
    read_logs([a, other], ReadSettings(policy="skip"))


# ----------------------------------------------------------------------------- 5. numeric settings checked

def test_numeric_reader_settings_are_checked_where_they_are_made():
    from usblcal.read.telegrams import Convention, StreamSettings
    bad = [lambda: ReadSettings(chunk_bytes=0), lambda: ReadSettings(chunk_bytes=-5),
           lambda: ReadSettings(chunk_bytes=float("nan")), lambda: ReadSettings(chunk_bytes=1.5),
           lambda: ReadSettings(chunk_bytes=True), lambda: ReadSettings(date="2026-02-30"),
           lambda: ReadSettings(date="14.12.2026"), lambda: ReadSettings(policy="ignore"),
           lambda: ReadSettings(layout="nonsense"), lambda: ReadSettings(streams={"GPGGA": StreamSettings()}),
           lambda: StreamSettings(max_gap=-1.0), lambda: StreamSettings(max_gap=0.0),
           lambda: StreamSettings(max_gap=float("inf")), lambda: StreamSettings(latency=float("nan")),
           lambda: StreamSettings(latency=1e7), lambda: ReaderOptions(ptsax_transceiver_depth=float("inf")),
           lambda: ReaderOptions(psimssb_utm_epsg=0), lambda: ReaderOptions(psimssb_utm_epsg=32651.5),
           lambda: ReaderOptions(evologics_axes="xyz"), lambda: ReaderOptions(ptsax_frame="up"),
           lambda: ReaderOptions(usbl_accept_filtered="yes"), lambda: Convention(roll_sign=2.0),
           lambda: Convention(pitch_sign=0.0)]
    for make in bad:
        with pytest.raises(ValueError):
            make()
    assert ReadSettings(chunk_bytes=97).chunk_bytes == 97           # small chunks stay possible (tests)


def test_numeric_ingest_settings_are_checked_where_they_are_made():
    from usblcal.align import IngestConfig
    from usblcal.align.lines import LineSplit
    bad = [dict(max_gap=-1.0), dict(max_gap=float("nan")), dict(usbl_attitude_tol=-0.1), dict(ping_turnaround=-1e-3),
           dict(ping_turnaround=float("inf")), dict(depth_datum_height=float("nan")), dict(usbl_lever_arm=(0, 0, np.nan)),
           dict(usbl_lever_arm=(1.0, 2.0)), dict(usbl_alignment=(0, 1e4, 0)), dict(split="auto"),
           dict(em3000=[("a.bin", 0.0, 0.0)]),
           dict(em3000=[("a.bin", float("nan"), 50.0)]), dict(transponder=101), dict(lines="auto-split")]
    for kw in bad:
        with pytest.raises(ValueError):
            IngestConfig(**kw)
    with pytest.raises(ValueError, match="max_gap"):
        IngestConfig(max_gap=-1)
    for kw in (dict(turn_angle=0.0), dict(turn_angle=180.0), dict(turn_length=0.0), dict(min_length=-1.0),
               dict(max_offset=float("nan")), dict(min_fixes=0), dict(min_aspect=0.5), dict(window=float("inf"))):
        with pytest.raises(ValueError, match=next(iter(kw))):
            LineSplit(**kw)
    split = LineSplit()
    split.min_length = -1.0                  # changed after it was made: checked again by the config
    with pytest.raises(ValueError, match="split.min_length"):
        IngestConfig(split=split)


@pytest.mark.parametrize("opt,value", [
    ("--chunk-mb", "0"), ("--chunk-mb", "-1"), ("--chunk-mb", "nan"), ("--chunk-mb", "1e6"), ("--max-gap", "-1"),
    ("--max-gap", "inf"), ("--epsg", "0"), ("--epsg", "3826.5"), ("--psimssb-utm-epsg", "-3"),
    ("--ptsax-transceiver-depth", "nan"), ("--depth-datum-height", "1e9"), ("--turn-angle", "0"),
    ("--turn-angle", "180"), ("--turn-length", "0"), ("--min-speed", "-1"), ("--min-aspect", "0.5"),
    ("--min-length", "-5"), ("--max-offset", "nan"), ("--usbl-lever-arm", "1,2,nan"), ("--usbl-alignment", "0,inf,0"),
    ("--ping-turnaround", "-0.1"), ("--stream", "GGA:latency=nan"), ("--stream", "HDT:max_gap=-1"),
    ("--stream", "GPGGA:latency=0.1"), ("--convention", "TSS1:roll_sign=2"), ("--convention", "PASHR:rol_sign=-1"),
    ("--em3000", "a.bin,100,0"), ("--em3000", "a.bin,nan,50"), ("--date", "2026-02-30"), ("--local-tm", "95,120"),
    ("--layout", "nonsense"), ("--position-source", "GPGGA"), ("--heading-source", "GGA"),
    ("--attitude-source", "HDT")])
def test_cli_refuses_bad_numbers_naming_the_option(tmp_path, capsys, opt, value):
    log = tmp_path / "a.log"
    log.write_text(ZDA + "\n")
    rc, out, err = _cli(["ingest", str(log), "--out", str(tmp_path / "s.csv"), f"{opt}={value}"], capsys)
    assert rc == 2 and f"argument {opt}" in err, err
    assert not (tmp_path / "s.csv").exists()


def test_cli_convention_keeps_the_telegrams_roll_definition():
    """--convention TSS1:roll_sign=-1 used to switch TSS1 to Tate-Bryant roll as well."""
    from usblcal.cli.ingest import _convention
    assert _convention("TSS1:roll_sign=-1")[1]["roll_definition"] == "tss"
    assert _convention("PASHR:roll_sign=-1")[1]["roll_definition"] == "tate-bryant"
    assert _convention("TSS1:roll=tate-bryant")[1]["roll_definition"] == "tate-bryant"


# ----------------------------------------------------------------------------- 8. messages bounded and escaped

def test_a_million_bad_lines_give_bounded_messages(tmp_path, capsys):
    p = tmp_path / "bad.log"
    bad = [w.sentence("GPGGA,000001.00,X"), "$GPGGA,1*00", "garbage", w.sentence("PSIMSSB,1,B01,A,Rej,C,H,M,1,2,3")]
    p.write_text("\n".join(bad * 250_000) + "\n")
    for policy in ("skip", "warn"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            d = read_logs(p, ReadSettings(policy=policy))
        assert d.summary.lines == 1_000_000 and d.summary.n_bad == 1_000_000
        assert len(d.summary.format()) < 2000
        assert all(len(ex) <= 5 for ex in d.summary.examples.values())
        assert len(caught) <= len(d.summary.bad) and sum(len(str(x.message)) for x in caught) < 2000
    with pytest.raises(LogError) as exc:
        read_logs(p, ReadSettings(policy="raise"))
    assert len(str(exc.value)) < 400
    rc, out, err = _cli(["ingest", str(p), "--out", str(tmp_path / "s.csv")], capsys)
    assert rc == 2 and len(err) < 3000 and len(out) < 3000


def test_many_transponders_give_a_bounded_message(tmp_path):
    from ingest_sim import simulate_logs
    from usblcal.align import IngestConfig, ProjectionSpec, ingest
    from usblcal.read.survey import SurveyError
    paths, _ = simulate_logs(tmp_path, half_length=100.0)
    lines = paths[2].read_text().splitlines()
    out = []
    for k, ln in enumerate(lines):          # every fix another transponder
        head, body = ln.rsplit(" ", 1)
        f = body[1:body.index("*")].split(",")
        f[2] = f"T{k:05d}"
        out.append(head + " " + w.sentence(",".join(f)))
    paths[2].write_text("\n".join(out) + "\n")
    cfg = IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="navipac", policy="raise"), projection=ProjectionSpec("epsg", epsg=3826))
    with pytest.raises(SurveyError, match="several transponders") as exc:
        ingest(paths, cfg)
    assert len(str(exc.value)) < 400 and "more" in str(exc.value)


def test_no_fixes_says_what_was_found(tmp_path):
    from usblcal.align import IngestConfig, ProjectionSpec, ingest
    from usblcal.read.survey import SurveyError
    from ingest_sim import simulate_logs
    paths, _ = simulate_logs(tmp_path, half_length=100.0)
    with pytest.raises(SurveyError, match=r"no USBL fixes in these logs \(\d+ lines read; records kept: GGA"):
        ingest(paths[:2], IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
                read=ReadSettings(layout="navipac"), projection=ProjectionSpec("epsg", epsg=3826)))


@pytest.mark.parametrize("engine", ENGINES)
def test_messages_carry_no_control_characters(tmp_path, engine):
    esc = "\x1b[31m"
    p = tmp_path / f"evil{esc}\r.log"
    p.write_bytes((ZDA + "\n" + f"$GPGGA,{esc}000001.00,2230.0,N*00\r\n" + _ssb(code=f"E{esc}", t="083702.000")
                   + "\n").encode())
    with pytest.raises(LogError) as exc:
        read_logs(p, ReadSettings(policy="raise", engine=engine, options=OPTS))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = read_logs(p, ReadSettings(policy="warn", engine=engine, options=OPTS))
    texts = [str(exc.value), d.summary.format()] + [str(c.message) for c in caught]
    assert any("\\x1b" in t for t in texts)
    for t in texts:
        assert "\x1b" not in t and "\r" not in t, repr(t)
    assert any(k.startswith("error_code:E") for k in d.summary.bad)


# ----------------------------------------------------------------------------- 6. the compiled scanner's array sizes

def _direct_scan(buf: bytes, n: int, cap: int, short: str | None = None, caps=None):
    """The compiled scan of ``buf`` with room for n lines and a capacity of cap positions
    (the reader passes n == cap); ``short``: that array sized n only."""
    from usblcal.read.telegrams import engine_compiled as ec
    from usblcal.read.telegrams.tables import n_fields
    nf = n_fields()
    arrays = ec.ScanArrays(n, cap, nf, len(TELEGRAMS), sizes=None if short is None else {short: n})
    for name, _, _ in ec._cscan.ARRAYS:
        getattr(arrays, name)[...] = 0
    job = ec._cscan.start(ec.ScanJob(buf, 0, 0, [], n, cap, caps, ec.ScanTables.of_registry(nf), arrays))
    return job.wait(), arrays, arrays.counts, arrays.base


@needs_both
def test_scanner_arrays_per_position_are_sized_by_capacity():
    """line_of and ndata are written at positions up to the capacity (the sum of the telegrams'
    rooms), not only up to the number of lines: they must be that large, or the scan refuses."""
    lines = [ZDA] + [_ssb(t=f"0837{k // 100:02d}.{k % 100:03d}") for k in range(200)]
    buf = ("\n".join(lines) + "\n").encode()
    n, cap = len(lines), 4 * len(lines)
    names = list(TELEGRAMS)
    caps = np.zeros(len(names), np.int64)       # a room before $PSIMSSB's: its positions start past n
    caps[names.index("GGA")], caps[names.index("ZDA")], caps[names.index("PSIMSSB")] = 2 * n, 1, n
    got, b, counts, base = _direct_scan(buf, n, cap, caps=caps)
    assert got == n
    code = names.index("PSIMSSB")
    pos = base[code] + np.arange(counts[code])
    assert pos.min() >= n                                               # written past the line count
    assert np.array_equal(b.line_of[pos], np.arange(1, n)) and (b.ndata[pos] == 14).all()
    for short in ("line_of", "ndata"):
        with pytest.raises(ValueError, match=f"{short}: .* needed"):
            _direct_scan(buf, n, cap, short=short, caps=caps)


@needs_both
def test_scanner_refuses_sizes_that_overflow():
    """A capacity whose arrays' byte sizes overflow is refused (it wrapped to a small size)."""
    from usblcal.read.telegrams import engine_compiled as ec
    from usblcal.read.telegrams.tables import n_fields
    nf = n_fields()
    arrays = ec.ScanArrays(8, 8, nf, len(TELEGRAMS))
    for huge in ((1 << 63) // (8 * nf) + 1, (1 << 62) // nf):
        with pytest.raises(ValueError, match="overflow"):
            ec._cscan.scan(ec.ScanJob(b"x\n", 0, 0, [], 1, huge, None, ec.ScanTables.of_registry(nf), arrays))


@pytest.mark.parametrize("kind", ["epsg", "utm", "local-tm"])
def test_a_projector_takes_no_epochs(kind):
    """An ingest whose streams leave no common epoch reaches the projector with empty arrays:
    every conversion gives empty arrays (pyproj alone refuses them: "must be same size")."""
    from usblcal.align.project import ProjectionSpec, make_projector
    proj = make_projector(ProjectionSpec(kind, epsg=3826 if kind == "epsg" else None),
                          np.array([24.0, 24.01]), np.array([121.0, 121.01]))
    none = np.zeros(0)
    assert proj.convergence(none, none).shape == (0,)
    assert proj.grid_heading(none, none, none).shape == (0,)
    assert all(a.shape == (0,) for a in proj.inverse(none, none) + proj.forward(none, none))


def test_a_refused_ingest_writes_nothing(tmp_path, capsys):
    """A survey that cannot be used is refused, and none of the outputs (the survey, the line
    table, its plot, their run stamps) is written: the console lists the lines found."""
    from ingest_sim import simulate_logs

    from usblcal.cli import main
    paths, _ = simulate_logs(tmp_path, half_length=120.0)
    usbl = [p for p in paths if "usbl" in p.name][0]
    usbl.write_text("".join(ln for ln in usbl.read_text().splitlines(keepends=True)[:3]))  # 3 fixes: no line
    out = tmp_path / "out"
    out.mkdir()
    rc = main(["ingest", *map(str, paths), "--out", str(out / "s.csv"), "--layout", "navipac", "--epsg", "3826",
               "--usbl-lever-arm", "0,0,0"])
    assert rc == 2
    assert "nothing written" in capsys.readouterr().err
    assert list(out.iterdir()) == []
