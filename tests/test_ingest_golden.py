"""Golden logs (tests/data/logs, written by hand): every telegram, layout, sign conversion and bad line."""

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from usblcal.read.telegrams import (FRAME_GEODETIC, FRAME_LEVELLED, FRAME_RAW, LogError, LogWarning, ReaderOptions,
                                    ReadSettings, read_em3000, read_logs)

#: every golden test runs on both reader engines (the compiled one and numpy/polars; conftest.py)
pytestmark = pytest.mark.usefixtures("engine")

LOGS = Path(__file__).parent / "data" / "logs"
MIDNIGHT = float(np.datetime64("2026-12-14T00:00:00", "s").astype(np.int64))   # 2026-12-14T00:00Z
REGEX = r"regex:^<(?P<time>[^>]*)>\|(?P<sentence>.*)$"


def _read(name, layout, **opts):
    return read_logs(LOGS / name, ReadSettings(layout=layout, policy="skip", options=ReaderOptions(**opts)))


def _rows(df, col):
    return df.get_column(col).to_list()


def test_gnss_values_and_midnight_rollover():
    d = _read("gnss_bare.log", "bare")
    gga = d.tables["GGA"]
    assert _rows(gga, "lineno") == [2, 3, 4]
    # 23:59:59.90 dated by the ZDA of 13 December; 00:00:00.10 rolls over to 14 December
    np.testing.assert_allclose(_rows(gga, "time"), [MIDNIGHT - 0.1, MIDNIGHT + 0.1, MIDNIGHT + 0.2], atol=1e-6)
    np.testing.assert_allclose(_rows(gga, "lat"), [22 + 30.12345678 / 60, 22 + 30.12345678 / 60, -33.75], atol=1e-12)
    np.testing.assert_allclose(_rows(gga, "lon"), [120 + 0.5 / 60, 120 + 0.5 / 60, -70.5], atol=1e-12)
    assert _rows(gga, "alt") == [10.5, 10.6, -5.0]
    assert _rows(gga, "sep") == [20.1, 20.1, 30.0]
    rmc = d.tables["RMC"]
    assert _rows(rmc, "time") == [MIDNIGHT + 1.0]       # date 141226 from the sentence itself
    assert _rows(rmc, "lat") == [22.5] and _rows(rmc, "lon") == [120.0]
    assert _rows(d.tables["ZDA"], "time") == [MIDNIGHT - 0.5]
    gst = d.tables["GST"]
    assert (_rows(gst, "sigma_lat"), _rows(gst, "sigma_lon"), _rows(gst, "sigma_alt")) == ([0.011], [0.012], [0.025])


def test_gnss_bad_lines_counted_by_reason_with_line_numbers():
    s = _read("gnss_bare.log", "bare").summary
    assert s.lines == 17 and s.blank == 1
    expected = {"time_backwards": [5], "checksum": [9], "truncated": [10], "unknown": [11], "out_of_range": [12],
                "invalid_status": [13, 16], "no_checksum": [14], "bad_field": [15], "missing_field": [17]}
    assert s.bad == {k: len(v) for k, v in expected.items()}
    for k, v in expected.items():
        assert sorted(n for _, n, _ in s.examples[k]) == v, k
    assert s.n_bad + sum(s.records.values()) + s.blank == s.lines
    assert "checksum" in s.format() and "gnss_bare.log:9" in s.format()


def test_attitude_sign_conversions():
    d = _read("attitude_iso.log", "iso")
    t0 = MIDNIGHT + 1.0
    hdt = d.tables["HDT"]
    assert _rows(hdt, "heading") == [359.95]
    assert _rows(hdt, "time") == pytest.approx([t0 + 0.02])          # timeless: the logger's stamp
    pashr = d.tables["PASHR"]                                        # roll + port up = starboard down: as is
    assert _rows(pashr, "time") == pytest.approx([t0])              # its own UTC, dated by the logger
    assert (_rows(pashr, "heading"), _rows(pashr, "roll"), _rows(pashr, "pitch"), _rows(pashr, "heave")) == \
        ([123.45], [-2.5], [1.25], [0.1])
    prdid = d.tables["PRDID"]                                        # pitch, roll, heading order
    assert (_rows(prdid, "pitch"), _rows(prdid, "roll"), _rows(prdid, "heading")) == ([-1.5], [2.25], [90.0])
    tss = d.tables["TSS1"]                                           # TSS roll -> Tate-Bryant
    tb1 = math.degrees(math.asin(math.sin(math.radians(-2.5)) / math.cos(math.radians(1.25))))
    assert _rows(tss, "pitch") == [1.25, 10.0]
    np.testing.assert_allclose(_rows(tss, "roll"), [tb1, 10.155889], atol=1e-6)  # asin(sin10/cos10) = 10.155889
    assert _rows(tss, "heave") == [-0.12, 0.0]
    phtro = d.tables["PHTRO"]                                        # P bow down, T port up, B port down
    assert _rows(phtro, "pitch") == [-1.25, 0.5] and _rows(phtro, "roll") == [2.5, -3.0]


def test_attitude_tss_roll_can_be_declared_tate_bryant_and_signs_flipped():
    from usblcal.read.telegrams import Convention
    d = _read("attitude_iso.log", "iso", conventions={"TSS1": Convention("tate-bryant"),
                                                      "PRDID": Convention(roll_sign=-1.0)})
    assert _rows(d.tables["TSS1"], "roll") == [-2.5, 10.0]
    assert _rows(d.tables["PRDID"], "roll") == [-2.25]


def test_attitude_bad_lines():
    s = _read("attitude_iso.log", "iso").summary
    expected = {"invalid_status": [10, 14], "bad_field": [11, 12], "truncated": [13], "bad_timestamp": [15, 16],
                "layout": [17]}
    assert s.bad == {k: len(v) for k, v in expected.items()}
    for k, v in expected.items():
        assert sorted(n for _, n, _ in s.examples[k]) == v, k


def test_usbl_telegrams():
    d = _read("usbl_navipac.log", "navipac", ptsax_frame="raw", ptsax_transceiver_depth=5.0, evologics_axes="frd")
    t = d.tables
    ssb = t["PSIMSSB"]                                 # C + H: levelled head-up, depth down -> z up
    assert (_rows(ssb, "a"), _rows(ssb, "b"), _rows(ssb, "c")) == ([12.5], [-3.25], [-297.0])
    assert _rows(ssb, "frame") == [FRAME_LEVELLED] and _rows(ssb, "time") == [MIDNIGHT + 2.0]
    ns = t["PSIMSNS"]
    assert (_rows(ns, "roll"), _rows(ns, "pitch"), _rows(ns, "heading")) == ([2.0], [1.0], [45.0])
    ax = t["PTSAX"]                                    # X forward, Y starboard -> x = Y, y = X
    assert (_rows(ax, "a"), _rows(ax, "b"), _rows(ax, "c"), _rows(ax, "frame")) == ([-4.0], [10.0], [-245.0], [FRAME_RAW])
    assert _rows(ax, "time") == [MIDNIGHT + 6.5]       # dated by its own dd,mm,yyyy
    ag = t["PTSAG"]
    assert (_rows(ag, "a"), _rows(ag, "b"), _rows(ag, "c"), _rows(ag, "frame")) == ([22.5], [120.0], [-250.0], [FRAME_GEODETIC])
    ll = t["PSONLLD"]
    assert (_rows(ll, "a"), _rows(ll, "b"), _rows(ll, "tp")) == ([22.5], [-120.0], ["1101"])
    ev = t["USBLLONG"]                                 # frd: x = Y, y = X, z = -Z; time = logger - (current - measured)
    assert (_rows(ev, "a"), _rows(ev, "b"), _rows(ev, "c")) == ([-4.0], [10.0], [-250.0])
    assert _rows(ev, "time") == pytest.approx([MIDNIGHT + 8.0 - 0.5])
    assert _rows(ev, "travel_time") == pytest.approx([0.17])
    an = t["USBLANGLES"]
    assert _rows(an, "time") == pytest.approx([MIDNIGHT + 8.1 - 0.1])
    assert (_rows(an, "bearing"), _rows(an, "elevation")) == ([0.5], [-1.2])


def test_usbl_bad_lines_and_unconfirmed_options():
    s = _read("usbl_navipac.log", "navipac", ptsax_frame="raw", ptsax_transceiver_depth=5.0,
              evologics_axes="frd").summary
    # line 4 (status V, error code E12) is counted under its code
    expected = {"error_code:E12": [4], "unsupported": [5], "needs_option": [6], "not_a_fix": [9], "checksum": [13],
                "unknown": [14], "layout": [15]}
    assert s.bad == {k: len(v) for k, v in expected.items()}
    for k, v in expected.items():
        assert sorted(n for _, n, _ in s.examples[k]) == v, k
    # without the unconfirmed options, those records are refused, not guessed
    s2 = _read("usbl_navipac.log", "navipac").summary
    assert sorted(n for _, n, _ in s2.examples["needs_option"]) == [6, 7, 11]
    # with the north-up axes declared, line 6 is read: x-north swaps X and Y into east, north
    d3 = _read("usbl_navipac.log", "navipac", psimssb_north_up_axes="x-north")
    ssb = d3.tables["PSIMSSB"]
    assert _rows(ssb, "lineno") == [2, 6] and _rows(ssb, "a") == [12.5, -3.25] and _rows(ssb, "b") == [-3.25, 12.5]


def test_regex_layout():
    d = _read("regex_layout.log", REGEX)
    assert _rows(d.tables["HDT"], "time") == [1797206401.5, 1797206401.6]
    assert _rows(d.tables["HDT"], "heading") == [12.0, 12.1]
    assert {k: [n for _, n, _ in v] for k, v in d.summary.examples.items()} == {"layout": [3], "bad_timestamp": [4]}


def test_policies(tmp_path):
    with pytest.raises(LogError) as e:
        read_logs(LOGS / "gnss_bare.log", ReadSettings(policy="raise"))
    assert e.value.lineno == 9 and e.value.reason == "checksum" and "gnss_bare.log, line 9" in str(e.value)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        read_logs(LOGS / "gnss_bare.log", ReadSettings(policy="warn"))
    assert {type(x.message) for x in w} == {LogWarning} and len(w) == 9
    with pytest.raises(LogError, match="file not found"):
        read_logs(tmp_path / "nope.log")


def test_input_files_are_not_modified():
    before = {p: p.read_bytes() for p in LOGS.glob("*.log")}
    for p in before:
        read_logs(p, ReadSettings(policy="skip", layout="bare"))
    assert {p: p.read_bytes() for p in before} == before


def test_logger_time_source_and_latency_per_stream():
    from usblcal.read.telegrams import StreamSettings
    d = read_logs(LOGS / "attitude_iso.log", ReadSettings(layout="iso", policy="skip", streams={
        "PASHR": StreamSettings(time_source="logger", latency=0.01), "HDT": StreamSettings(latency=0.02)}))
    assert _rows(d.tables["PASHR"], "time") == pytest.approx([MIDNIGHT + 1.02])
    assert _rows(d.tables["HDT"], "time") == pytest.approx([MIDNIGHT + 1.0])


def test_no_date_and_explicit_date():
    text = "$HEHDT,1.0,T*{}\n".format("%02X" % _xor("HEHDT,1.0,T"))
    gga = "GPGGA,235959.00,2230.0,N,12000.0,E,1,08,1.0,1.0,M,2.0,M,,"
    gga2 = "GPGGA,000001.00,2230.0,N,12000.0,E,1,08,1.0,1.0,M,2.0,M,,"
    lines = f"${gga}*{_xor(gga):02X}\n${gga2}*{_xor(gga2):02X}\n"
    from usblcal.read.telegrams import read_log_text
    d = read_log_text(text + lines, ReadSettings(policy="skip"))
    assert d.summary.bad == {"no_time": 1, "no_date": 2}
    d = read_log_text(lines, ReadSettings(policy="skip", date="2026-12-13"))
    assert _rows(d.tables["GGA"], "time") == [MIDNIGHT - 1.0, MIDNIGHT + 1.0]


def _xor(body):
    x = 0
    for ch in body.encode():
        x ^= ch
    return x


def test_em3000_binary(tmp_path):
    # hand-written records: roll -250 (port down 2.5 deg), pitch 125, heave -12 cm, heading 35999
    rec = bytes([0x90, 0x90]) + (-250).to_bytes(2, "little", signed=True) + (125).to_bytes(2, "little", signed=True) \
        + (-12).to_bytes(2, "little", signed=True) + (35999).to_bytes(2, "little")
    rec2 = bytes([0x00, 0x90]) + (1000).to_bytes(2, "little", signed=True) + (0).to_bytes(2, "little", signed=True) \
        + (0).to_bytes(2, "little", signed=True) + (9000).to_bytes(2, "little")
    p = tmp_path / "att.bin"
    p.write_bytes(rec + b"\x13\x37\x42" + rec2 + rec)
    from usblcal.read.telegrams import IngestSummary
    s = IngestSummary()
    df = read_em3000(p, start=100.0, rate=100.0, policy="skip", summary=s)
    assert _rows(df, "roll") == [-2.5, 10.0, -2.5]
    assert _rows(df, "pitch") == [1.25, 0.0, 1.25]
    assert _rows(df, "heave") == [-0.12, 0.0, -0.12]
    assert _rows(df, "heading") == [359.99, 90.0, 359.99]
    assert s.bad == {"binary_sync": 1} and s.examples["binary_sync"][0][1] == 11   # byte offset 10, 1-based
    assert _rows(df, "time") == pytest.approx([100.0, 100.01, 100.02])


def test_register_a_proprietary_telegram():
    from usblcal.read.telegrams import TELEGRAMS, Field, Telegram, read_log_text, register_telegram

    def convert(c, options, t):
        n = len(c["time"])
        return {"tod": c["time"], "day": np.full(n, np.nan), "delay": np.zeros(n), "heading": c["hdg"]}, \
            {"invalid_status": c["ok"] != "A"}

    t = Telegram("PXYZH", "heading", (Field("time", "hms", required=True), Field("hdg", "f", required=True, lo=0,
                                                                                   hi=360), Field("ok", "s")),
                 convert, match="address")
    register_telegram(t)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_telegram(t)
        body = ["PXYZH,000001.00,12.5,A", "PXYZH,000002.00,400.0,A", "PXYZH,000003.00,13.0,V",
                "GPZDA,000000.00,14,12,2026,00,00"]
        text = "\n".join(f"${b}*{_xor(b):02X}" for b in body)
        d = read_log_text(text, ReadSettings(policy="skip"))
        assert _rows(d.tables["PXYZH"], "heading") == [12.5]
        assert _rows(d.tables["PXYZH"], "time") == [MIDNIGHT + 1.0]
        assert d.summary.bad == {"out_of_range": 1, "invalid_status": 1}
    finally:
        del TELEGRAMS["PXYZH"]


@pytest.mark.parametrize("name,layout", [("gnss_bare.log", "bare"), ("attitude_iso.log", "iso"),
                                         ("usbl_navipac.log", "navipac"), ("regex_layout.log", REGEX)])
def test_small_chunks_read_the_same(name, layout):
    opts = ReaderOptions(ptsax_frame="raw", ptsax_transceiver_depth=5.0, evologics_axes="frd")
    whole = read_logs(LOGS / name, ReadSettings(layout=layout, policy="skip", options=opts))
    for size in (1, 90, 257):
        part = read_logs(LOGS / name, ReadSettings(layout=layout, policy="skip", options=opts, chunk_bytes=size))
        assert part.summary.bad == whole.summary.bad and part.summary.records == whole.summary.records
        assert part.summary.lines == whole.summary.lines
        for k, df in whole.tables.items():
            assert part.tables[k].equals(df), (k, size)


def test_iso_stamps_with_offsets_and_other_widths():
    from usblcal.read.telegrams import read_log_text
    hdt = f"$HEHDT,1.00,T*{_xor('HEHDT,1.00,T'):02X}"
    text = "\n".join([f"2026-12-14T01:00:01.500+01:00 {hdt}",      # offset: 00:00:01.5 UTC
                      f"2026-12-14T00:00:02Z {hdt}",                # no fraction
                      f"2026-12-14T00:00:03.25 {hdt}",              # naive = UTC, 2 decimals
                      f"2026-12-14T00:00:04.000Z {hdt}"])
    d = read_log_text(text, ReadSettings(layout="iso", policy="raise"))
    assert _rows(d.tables["HDT"], "time") == [MIDNIGHT + 1.5, MIDNIGHT + 2.0, MIDNIGHT + 3.25, MIDNIGHT + 4.0]
