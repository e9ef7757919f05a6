"""The compiled reader (``_scan.c``) and the numpy/polars reader give the same tables and the
same ingest summary, line for line: on the golden logs, on fuzzed lines, and on numbers."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from usblcal.read.telegrams import ReaderOptions, ReadSettings, read_log_text, read_logs
from usblcal.read.telegrams import writer as w
from usblcal.read.telegrams.parse import compiled_available

from test_ingest_fuzz import LAYOUTS, OPTS, lines

pytestmark = pytest.mark.skipif(not compiled_available(), reason="the compiled reader (_scan) was not built")

LOGS = Path(__file__).parent / "data" / "logs"
REGEX = r"regex:^<(?P<time>[^>]*)>\|(?P<sentence>.*)$"
GOLDEN = [("gnss_bare.log", "bare"), ("attitude_iso.log", "iso"), ("usbl_navipac.log", "navipac"),
          ("regex_layout.log", REGEX)]


def _same(a, b) -> None:
    sa, sb = a.summary, b.summary
    assert (sa.lines, sa.blank, sa.bad, sa.records) == (sb.lines, sb.blank, sb.bad, sb.records)
    assert sa.examples == sb.examples
    assert sorted(a.tables) == sorted(b.tables)
    for k, df in a.tables.items():
        assert df.equals(b.tables[k]), k


@pytest.mark.parametrize("name,layout", GOLDEN)
@pytest.mark.parametrize("chunk", [1 << 23, 97])
def test_golden_logs_same_on_both_engines(name, layout, chunk):
    opts = ReaderOptions(ptsax_frame="raw", ptsax_transceiver_depth=5.0, evologics_axes="frd")
    got = [read_logs(LOGS / name, ReadSettings(layout=layout, policy="skip", options=opts, chunk_bytes=chunk,
                                               engine=e)) for e in ("compiled", "numpy")]
    assert got[0].summary.lines > 0
    _same(*got)


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lines, st.sampled_from(LAYOUTS), st.booleans())
def test_fuzzed_lines_same_on_both_engines(ls, layout, crlf):
    text = (b"\r\n" if crlf else b"\n").join(ls)
    _same(*[read_log_text(text, ReadSettings(layout=layout, policy="skip", options=OPTS, engine=e))
            for e in ("compiled", "numpy")])


NUMBERS = ["10.5", "-5", "+1", "1.", ".5", "-.5", "-0", "00012.50", "0.000000000000001", "123456789012345",
           "1234567890123456", "123456789012345678901", "0.1234567890123456789", "9007199254740993",
           "2230.00020735", "11959.99997300", "1e5", "1E+05", "2.5e-3", "1.7976931348623157e308",
           "4.9e-324", "99999999.99999999"]
NOT_NUMBERS = ["1.2.3", "--1", "1e", "e5", ".", "-", "+", "0x10", "1_000", " 1", "1 ", "1,5", "1d5", "inf",
               "nan", "1e999"]


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_numbers_are_correctly_rounded_and_strict(engine):
    """A number field is what Python's float() makes of it (correctly rounded, on both the
    compiled fast path and its fallback); anything else is a bad_field."""
    def gga(i: int, alt: str) -> str:
        return w.sentence(f"GPGGA,0000{i:02d}.00,2230.00000000,N,12000.00000000,E,4,12,0.8,{alt},M,20.1,M,,")
    zda = w.sentence("GPZDA,000000.00,14,12,2026,00,00")
    text = "\n".join([zda] + [gga(i, x) for i, x in enumerate(NUMBERS + NOT_NUMBERS, start=1)])
    d = read_log_text(text, ReadSettings(policy="skip", engine=engine))
    alt = d.tables["GGA"].get_column("alt").to_numpy()
    assert alt.tolist() == [float(x) for x in NUMBERS]            # exact equality of doubles
    assert np.signbit(alt[NUMBERS.index("-0")])
    assert d.summary.bad == {"bad_field": len(NOT_NUMBERS)}


@pytest.mark.parametrize("spaces", [1, 2])
def test_logger_stamps_with_commas_same_on_both_engines(spaces):
    """A logger stamp with commas (a layout whose time format has them) is read from the text of
    the prefix by both engines. The numpy reader used to read it with its commas turned into
    the field split's ';', and counted every such line bad_timestamp."""
    from usblcal.read.telegrams.layouts import Layout
    lay = Layout("custom", prefix_spaces=spaces, time_format="%Y,%m,%dT%H:%M:%S")
    lead = "R1,a " if spaces == 2 else ""
    text = "\n".join(f"{lead}2026,12,14T01:02:{s:02d} {w.sentence(f'GPHDT,{40 + s}.0,T')}" for s in range(5))
    got = [read_log_text(text, ReadSettings(layout=lay, policy="skip", engine=e)) for e in ("compiled", "numpy")]
    assert got[0].summary.records == {"HDT": 5} and got[0].summary.bad == {}
    _same(*got)


def test_last_reference_at_or_before_matches_searchsorted():
    from usblcal.read.telegrams.timing import _last_at_or_before
    rng = np.random.default_rng(7)
    for _ in range(300):
        allv = np.sort(rng.choice(10_000, size=int(rng.integers(1, 3000)), replace=False)) + int(rng.integers(0, 50))
        m = rng.random(allv.size) < rng.random()
        ref = allv[m]
        lines = allv[~m] if rng.random() < 0.5 else np.sort(rng.choice(20_000, 500, replace=False))
        if ref.size:
            assert np.array_equal(_last_at_or_before(ref, lines), np.searchsorted(ref, lines, side="right") - 1)


def test_changing_telegram_mix_across_big_chunks(tmp_path):
    """Chunks larger than the scanner's block, with the telegram mix changing from chunk to
    chunk (so the room guessed from the last chunk overflows and the scanner re-places):
    still the same as the numpy reader."""
    t = 1797206400.0 + np.arange(12_000) * 0.1
    lat = np.full(t.size, 22.5)
    lines = w.gga(t, lat, lat + 97.5, np.full(t.size, 10.0), np.full(t.size, 20.0))
    hdt = w.hdt(np.mod(np.arange(t.size) * 0.01, 360.0))
    zda = w.zda(t)
    seq = lines[:6000] + [x for pair in zip(zda[:6000], hdt[:6000]) for x in pair] + lines[6000:] + hdt[6000:]
    stamps = 1797206400.0 + np.arange(len(seq)) * 0.01
    p = tmp_path / "mix.log"
    p.write_text("\n".join(w.prefix(seq, stamps, "iso")) + "\n")
    got = [read_logs(p, ReadSettings(layout="iso", policy="skip", chunk_bytes=300_000, engine=e))
           for e in ("compiled", "numpy")]
    assert got[0].summary.records == {"GGA": 12_000, "ZDA": 6_000, "HDT": 12_000}
    _same(*got)


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_commas_in_a_logger_prefix_do_not_split_fields(engine):
    """Found by the fuzz test: a comma in the logger's prefix is the logger's, not a field
    separator (the numpy reader used to shift every field of such a line)."""
    zda = w.sentence("GPZDA,000001.00,14,12,2026,00,00")
    d = read_log_text(f",R3 1 2026:12:14:00:00:01.000 {zda}\n", ReadSettings(layout="navipac", policy="skip",
                                                                            engine=engine))
    assert d.summary.records == {"ZDA": 1} and d.summary.n_bad == 0
