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
    from usblcal.read.telegrams.parse import _code_of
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
    from usblcal.read.telegrams.parse import _code_of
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
