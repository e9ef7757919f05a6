"""Issue 20, the table readers: nothing lost, nothing left running, no traceback.

Survey, ping and sound-velocity tables, CSV and Parquet, and standard input: a Parquet
footer is checked against limits before polars reads it (rows, columns, row groups, sizes,
offsets), byte flips give a clear error and never abort, every malformed-CSV error names
the file line (and the plain and the polars paths agree), a field of zero-width characters
is empty, and the spool of standard input is private from its creation.
"""

import io
import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np
import polars as pl
import pytest

from usblcal._text import BLANKS, ZERO_WIDTH, comma_fields, stripped
from usblcal.cli import main
from usblcal.cli._args import column_map, vector3
from usblcal.read import TableLimits, _table, read_pings, read_survey, read_svp
from usblcal.read.survey import SurveyError, parse_fix_axes
from usblcal.simulate import chen2013_trial, simulate_survey

PINGS_CSV = ("transponder,time_tx,travel_time,easting_tx,northing_tx,height_tx,heading_tx,pitch_tx,roll_tx\n"
             "A,0,1.2,10,20,3,90,1,-2\nA,1,1.3,11,21,3,90,1,-2\nB,2,1.1,12,22,3,90,1,-2\n")
SVP_CSV = "depth,speed\n0,1530\n50,1528.5\n400,1490\n"


@pytest.fixture(scope="module")
def survey_csv():
    sim = simulate_survey(chen2013_trial(), np.random.default_rng(0))
    return sim.survey.to_frame().head(300).write_csv()


def _tables(survey_csv):
    return {"survey": (read_survey, survey_csv, 300), "pings": (read_pings, PINGS_CSV, 3),
            "svp": (read_svp, SVP_CSV, 3)}


def _outcome(read, path, plain: bool):
    """('ok', the table as a frame) or ('err', the message); anything else propagates."""
    old = _table._PLAIN_CSV
    _table._PLAIN_CSV = plain
    try:
        got = read(path)
    except SurveyError as e:
        return "err", str(e)
    finally:
        _table._PLAIN_CSV = old
    return "ok", (got.to_frame() if hasattr(got, "to_frame") else got)


def _same(a, b) -> bool:
    if a[0] != b[0]:
        return False
    if a[0] == "err":
        return a[1] == b[1]
    fa, fb = a[1], b[1]
    if isinstance(fa, pl.DataFrame):
        return fa.equals(fb)
    return len(fa) == len(fb) and all(np.array_equal(getattr(fa, k), getattr(fb, k)) for k in ("depth_m", "speed_mps")
                                      if hasattr(fa, k))


def _cli_status(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    return code, err


# --------------------------------------------------------------------------- Parquet: limits first

def test_a_parquet_of_3e8_constant_rows_is_refused_from_its_footer(tmp_path, capsys):
    p = tmp_path / "huge.parquet"
    pl.DataFrame({"time": pl.repeat(True, 300_000_000, eager=True)}).write_parquet(p, row_group_size=50_000_000)
    assert p.stat().st_size < 100_000                 # 3e8 rows in a few tens of kB
    for read in (read_survey, read_pings, read_svp):
        with pytest.raises(SurveyError, match=r"it has 300,000,000 rows, more than the 50,000,000 accepted "
                                              r"\(TableLimits.max_rows\)") as e:
            read(p)
        assert str(e.value).startswith(str(p))
    code, err = _cli_status(["calibrate", str(p), "--transponder=0,0,-100"], capsys)
    assert code == 2 and "300,000,000 rows" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def survey_parquet(tmp_path_factory, survey_csv):
    p = tmp_path_factory.mktemp("pq") / "s.parquet"
    pl.read_csv(survey_csv.encode()).write_parquet(p, row_group_size=100)
    return p


@pytest.mark.parametrize("limit, value, words", [
    ("max_rows", 299, "it has 300 rows, more than the 299 accepted"),
    ("max_columns", 11, "it has 12 columns, more than the 11 accepted"),     # with fix_range_legs
    ("max_row_groups", 2, "it has 3 row groups, more than the 2 accepted"),
    ("max_uncompressed_bytes", 5_000, "its data decompress to more than 5,000 bytes"),
    ("max_footer_bytes", 200, "its footer is"),
    ("max_pages", 3, "it has more pages than the accepted"),
])
def test_each_parquet_limit_is_a_setting(survey_parquet, survey_csv, limit, value, words):
    ref = read_survey(io.BytesIO(survey_csv.encode()))
    assert read_survey(survey_parquet).to_frame().equals(ref.to_frame())       # the defaults read it
    with pytest.raises(SurveyError, match=words) as e:
        read_survey(survey_parquet, limits=TableLimits(**{limit: value}))
    assert f"TableLimits.{limit}" in str(e.value)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "10"])
def test_limits_are_checked(bad):
    with pytest.raises(ValueError, match="TableLimits.max_rows must be a whole number"):
        TableLimits(max_rows=bad)


def _footer_len(b: bytes) -> int:
    return int.from_bytes(b[-8:-4], "little")


@pytest.mark.parametrize("mutate, words", [
    (lambda b: b[:-100], "does not start and end with the Parquet mark"),
    (lambda b: b[:-8] + (len(b)).to_bytes(4, "little") + b"PAR1", "does not fit in the file"),
    (lambda b: b[:-8] + (1).to_bytes(4, "little") + b"PAR1", "does not fit in the file"),
    (lambda b: b[:-4] + b"PARE", "encrypted Parquet"),
    (lambda b: b[:8], "too short for a Parquet file"),
    (lambda b: b[:-8 - _footer_len(b)] + b"\xff" * _footer_len(b) + b[-8:], "its footer is corrupt"),
    (lambda b: b[:4] + b"\xff" * 8 + b[12:], "its row group 1 has a corrupt page header at byte 4"),
    (lambda b: b[:4] + b"\x15\x00\x15\xfe\xff\xff\xff\x0f" + b[12:],      # uncompressed size 2**31 - 1
     "its row group 1 has a corrupt page header at byte 4: give a page's uncompressed size of 2,147,483,647, above"),
    (lambda b: b[:-8 - _footer_len(b)] + b[-8 - _footer_len(b):-8 - _footer_len(b) // 2] + b"\x00" *
     (_footer_len(b) - _footer_len(b) // 2) + b[-8:], "its footer is corrupt|its metadata|its schema|its row group"),
])
def test_corrupt_parquet_footers_say_what_is_wrong(tmp_path, survey_parquet, mutate, words):
    p = tmp_path / "bad.parquet"
    p.write_bytes(mutate(survey_parquet.read_bytes()))
    with pytest.raises(SurveyError, match=words) as e:
        read_survey(p)
    assert str(e.value).startswith(f"{p}: ")


_FLIP_CHILD = r"""
import sys, numpy as np
from usblcal.read import read_pings, read_survey, read_svp
from usblcal.read.survey import SurveyError
base, out, n = open(sys.argv[1], "rb").read(), sys.argv[2], int(sys.argv[3])
footer = int.from_bytes(base[-8:-4], "little")
counts = {"ok": 0, "refused": 0}
for k in range(n):
    rng = np.random.default_rng([20, k])
    b = bytearray(base)
    for _ in range(int(rng.integers(1, 4))):
        p = int(rng.integers(len(b) - 8 - footer, len(b) - 8)) if rng.random() < 0.7 else int(rng.integers(0, len(b)))
        b[p] = int(rng.integers(0, 256)) if rng.random() < 0.5 else b[p] ^ (1 << int(rng.integers(0, 8)))
    open(out, "wb").write(b)
    for read in (read_survey, read_pings, read_svp):
        try:
            read(out)
            counts["ok"] += 1
        except SurveyError as e:
            assert str(e).startswith(out), str(e)
            counts["refused"] += 1
print(counts["ok"], counts["refused"])
"""


def test_byte_flips_in_a_parquet_are_refused_or_read_never_an_abort(tmp_path, survey_parquet):
    """Each mutated file is read by the three readers in a child process: an abort (a Rust
    allocation failure) would end it; any exception but SurveyError fails it."""
    n = 150
    r = subprocess.run([sys.executable, "-c", _FLIP_CHILD, str(survey_parquet), str(tmp_path / "m.parquet"), str(n)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    ok, refused = map(int, r.stdout.split())
    assert ok + refused == 3 * n and refused > n        # most flips in the footer are caught
    # nor a panic of polars' Rust code, which prints its own backtrace even when caught
    assert "Traceback" not in r.stderr and "PanicException" not in r.stderr and "panicked" not in r.stderr


def test_a_panic_of_polars_is_a_clear_error(tmp_path, survey_parquet, monkeypatch):
    def panic(self, *a, **k):
        raise pl.exceptions.PanicException("index out of bounds: the len is 3 but the index is 7")
    monkeypatch.setattr(pl.LazyFrame, "collect_schema", panic)
    monkeypatch.setattr(pl.LazyFrame, "collect", panic)
    with pytest.raises(SurveyError, match="cannot be read as Parquet: index out of bounds") as e:
        read_survey(survey_parquet)
    assert str(e.value).startswith(str(survey_parquet))


# --------------------------------------------------------------------------- CSV: every malformed line named

def _variants(text: str):
    lines = text.rstrip("\n").split("\n")
    b = text.encode()

    def with_line(k, f, *more):
        out = list(lines)
        for j in (k, *more):
            out[j] = f(out[j])
        return ("\n".join(out) + "\n").encode()
    big = 200_000
    return {
        "nul in a cell": (with_line(2, lambda r: r[:3] + "\x00" + r[3:]), r"\\x00|NUL"),
        "nul in the header": (b[:3] + b"\x00" + b[3:], "NUL"),
        "unterminated quote": (with_line(2, lambda r: r.replace(",", ',"', 1)), "never closed|stray"),
        "stray quotes on two rows": (with_line(1, lambda r: r.replace(",", ',"', 1), 3), "stray|never closed"),
        "bare CR in a line": (with_line(2, lambda r: r.replace(",", ",\r", 1) + "\r,1"), None),
        "a bare CR in the header of a LF file": (text.replace(",", "\r,", 1).encode(), "file line 1 .*carriage return"),
        "CR-only line end in a LF file": (b.replace(b"\n", b"\r", 2).replace(b"\r", b"\n", 1), "carriage return"),
        "a BOM in the middle": (with_line(2, lambda r: "\ufeff" + r), None),
        "a field over the csv field limit": (with_line(2, lambda r: r.replace(",", ',"' + "7" * big + '",', 1)),
                                             "longer than 131,072 characters|more than"),
        "a header field over the limit": (('"' + "y" * big + '",' + text).encode(), "no line end|longer than"),
        "too few fields": (with_line(2, lambda r: r.rsplit(",", 1)[0]), "fields, the header has"),
        "too many fields": (with_line(2, lambda r: r + ",9"), "fields, the header has"),
        "invalid UTF-8": (b.replace(b"\n", b"\n\xff", 2), "not UTF-8"),
        "invalid UTF-8 in the header": (b"\xc3" + b, "not UTF-8"),
        "a stray quote in the header": (b'"a' + b, "stray|never closed|header"),
    }


@pytest.mark.parametrize("kind", ["survey", "pings", "svp"])
def test_every_malformed_csv_gives_a_clear_error_on_both_paths(tmp_path, survey_csv, kind):
    read, text, _ = _tables(survey_csv)[kind]
    for name, (data, words) in _variants(text).items():
        p = tmp_path / "m.csv"
        p.write_bytes(data)
        plain, polars_ = _outcome(read, p, True), _outcome(read, p, False)
        assert _same(plain, polars_), (name, plain, polars_)
        if plain[0] == "err":
            msg = plain[1]
            assert msg.startswith(str(p)) and "Error" not in msg, (name, msg)
            assert "line" in msg or "column" in msg, (name, msg)
            if words:
                assert re.search(words, msg), (name, msg)
        else:
            assert words is None, (name, "read, but it should be refused")


@pytest.mark.parametrize("kind", ["survey", "pings", "svp"])
def test_double_cr_line_ends_are_read_as_crlf(tmp_path, survey_csv, kind):
    read, text, n = _tables(survey_csv)[kind]
    crlf, crcrlf = tmp_path / "a.csv", tmp_path / "b.csv"
    crlf.write_bytes(text.replace("\n", "\r\n").encode())
    crcrlf.write_bytes(text.replace("\n", "\r\r\n").encode())
    a, b = _outcome(read, crlf, True), _outcome(read, crcrlf, True)
    assert a[0] == b[0] == "ok" and _same(a, b) and _same(b, _outcome(read, crcrlf, False))
    got = read(crcrlf)
    reading = got.meta["reading"] if hasattr(got, "meta") else None
    if reading:                                       # the last column is named without its '\r'
        assert all("\r" not in c for c in reading["columns"].values())


def test_stray_quotes_name_the_lines_they_join(tmp_path, survey_csv):
    lines = survey_csv.rstrip("\n").split("\n")
    for k in (3, 6):
        lines[k] = lines[k].replace(",", ',"', 1)
    p = tmp_path / "q.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(SurveyError, match=r"file line 4.*the record of file lines 4 to 7 \(joined by its quotes\) "
                                          r"holds a stray '\"'") as e:
        read_survey(p)
    assert e.value.file_line == 4


@pytest.mark.parametrize("kind", ["survey", "pings", "svp"])
@pytest.mark.parametrize("quotes", [1, 2])
def test_an_unclosed_quote_early_in_a_long_table_is_named(tmp_path, survey_csv, kind, quotes):
    """A '"' inside a field near the start of 60,000 rows puts every later line (or all up to a
    second one) in one record: the scan names where it starts (its speed, linear in the rows:
    benchmarks/bench_corrupt_table.py --kinds quote)."""
    _, text, _ = _tables(survey_csv)[kind]
    head, *rows = text.rstrip("\n").split("\n")
    rows = (rows * (60_000 // len(rows) + 1))[:60_000]
    for k in (2, 50_000)[:quotes]:
        cells = rows[k].split(",")
        cells[1] = cells[1][:1] + '"' + cells[1][1:]
        rows[k] = ",".join(cells)
    p = tmp_path / "q.csv"
    p.write_text(head + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(SurveyError) as e:
        _tables(survey_csv)[kind][0](p)
    msg = str(e.value)
    want = ("a quoted field opened on file line 4 is never closed" if quotes == 1 else
            "the record of file lines 4 to 50002 (joined by its quotes) holds a '\"' inside a field that is not "
            "quoted")
    assert want in msg, msg


# --------------------------------------------------------------------------- CSV: bounded

def test_a_csv_line_longer_than_the_limit_is_refused(tmp_path, survey_csv):
    lines = survey_csv.rstrip("\n").split("\n")
    lines[4] += "9" * 2_000_000                         # past the default 1 MiB
    p = tmp_path / "long.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(SurveyError, match=r"file line 5 is longer than 1,048,576 bytes, the most accepted "
                                          r"\(TableLimits.max_line_bytes\)"):
        read_survey(p)
    p.write_text("\n".join(lines[:4]) + "\n" + "9" * 3_000_000)       # the last line, without a line end
    with pytest.raises(SurveyError, match="file line 5 is longer than"):
        read_survey(p)
    with pytest.raises(SurveyError, match="file line 2 is longer than 100 bytes"):
        read_survey(io.BytesIO(survey_csv.encode()), limits=TableLimits(max_line_bytes=100))


def test_a_csv_of_more_rows_than_the_limit_is_refused(tmp_path, survey_csv):
    p = tmp_path / "rows.csv"
    p.write_text(survey_csv)
    assert len(read_survey(p, limits=TableLimits(max_rows=300))) == 300
    with pytest.raises(SurveyError, match=r"more than 299 lines of data, the most accepted \(TableLimits.max_rows\)"):
        read_survey(p, limits=TableLimits(max_rows=299))
    with pytest.raises(SurveyError, match="more than 2 lines of data"):
        read_svp(io.BytesIO(SVP_CSV.encode()), limits=TableLimits(max_rows=2))
    with pytest.raises(SurveyError, match="more than 2 lines of data"):        # the last without a line end
        read_svp(io.BytesIO(SVP_CSV.rstrip("\n").encode()), limits=TableLimits(max_rows=2))
    assert len(read_svp(io.BytesIO(SVP_CSV.rstrip("\n").encode()), limits=TableLimits(max_rows=3))) == 3


def test_a_header_of_more_columns_than_the_limit_is_refused(tmp_path):
    p = tmp_path / "wide.csv"
    p.write_text(",".join(f"c{k}" for k in range(20)) + "\n" + ",".join("1" * 20) + "\n")
    with pytest.raises(SurveyError, match=r"the header has 20 columns, more than the 19 accepted"):
        read_survey(p, limits=TableLimits(max_columns=19))


# --------------------------------------------------------------------------- zero-width fields are empty

ZW = ["\u200b", "\ufeff", "\u2060", " \u200b ", "\u200c\u200d", "\u180e"]


@pytest.mark.parametrize("kind", ["survey", "pings", "svp"])
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_zero_width_field_is_empty_in_every_column(tmp_path, survey_csv, kind, suffix):
    read, text, _ = _tables(survey_csv)[kind]
    header = text.split("\n", 1)[0].split(",")
    for col in range(len(header)):
        for zw in ZW:
            rows = text.rstrip("\n").split("\n")
            cells = rows[2].split(",")
            cells[col] = zw
            rows[2] = ",".join(cells)
            p = tmp_path / f"z{suffix}"
            body = "\n".join(rows) + "\n"
            if suffix == ".csv":
                p.write_bytes(body.encode())
                outcomes = [_outcome(read, p, True), _outcome(read, p, False)]
                assert _same(*outcomes), (header[col], zw, outcomes)
            else:
                pl.read_csv(body.encode(), infer_schema=False).write_parquet(p)
                outcomes = [_outcome(read, p, True)]
            got = outcomes[0]
            assert got[0] == "err", (header[col], repr(zw), "read as given")
            assert f"column '{header[col]}'" in got[1] and "empty" in got[1], (header[col], repr(zw), got[1])


def test_zero_width_characters_around_a_label_are_stripped(tmp_path, survey_csv):
    rows = survey_csv.rstrip("\n").split("\n")
    rows[1:] = [r.replace(",L1,", ",\u200bL1\ufeff,") for r in rows[1:]]
    p = tmp_path / "l.csv"
    p.write_text("\n".join(rows) + "\n")
    ref = read_survey(io.BytesIO(survey_csv.encode()))
    for plain in (True, False):
        got = _outcome(read_survey, p, plain)
        assert got[0] == "ok" and got[1].equals(ref.to_frame())


@pytest.mark.parametrize("kind", ["survey", "pings", "svp"])
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("twin", ["\u200b{}", "{}\ufeff", " {} ", "\u2060{}\u200c"])
def test_two_columns_of_one_name_once_stripped_are_refused(tmp_path, survey_csv, kind, suffix, twin):
    """A header whose names differ only by blanks or zero-width characters names one column
    twice: refused, whichever comes first, never one of them picked silently."""
    read, text, _ = _tables(survey_csv)[kind]
    rows = text.rstrip("\n").split("\n")
    name = rows[0].split(",")[1]
    for first in (True, False):
        head = rows[0].split(",")
        extra = twin.format(name)
        head = head[:1] + [extra] + head[1:] if first else head + [extra]
        cells = [r.split(",") for r in rows[1:]]
        body = [c[:1] + [c[1]] + c[1:] if first else c + [c[1]] for c in cells]
        out = "\n".join([",".join(head)] + [",".join(c) for c in body]) + "\n"
        p = tmp_path / f"dup{suffix}"
        if suffix == ".csv":
            p.write_bytes(out.encode())
            outcomes = [_outcome(read, p, True), _outcome(read, p, False)]
            assert _same(*outcomes), outcomes
        else:
            pl.read_csv(out.encode(), infer_schema=False).write_parquet(p)
            outcomes = [_outcome(read, p, True)]
        assert outcomes[0][0] == "err", (kind, suffix, repr(extra), "read as given")
        assert f"are one name, '{name}'" in outcomes[0][1], outcomes[0][1]


def test_blanks_are_whitespace_and_zero_width():
    every_space = {chr(c) for c in range(sys.maxunicode + 1) if chr(c).isspace()}
    assert set(BLANKS) == every_space | set(ZERO_WIDTH)
    assert stripped("\u2060 \u200b\ufeff") == "" and stripped("\u200bL1 ") == "L1"
    assert comma_fields("1,\u200b, 3\u2060") == ["1", "", "3"]


def test_cli_comma_lists_count_zero_width_fields_as_empty():
    assert parse_fix_axes("starboard,\u200bforward, up\ufeff") == ("starboard", "forward", "up")
    parse = vector3(what="numbers")
    assert parse("1,\u200b2,3") == (1.0, 2.0, 3.0)
    with pytest.raises(Exception, match="expected three comma-separated numbers"):
        parse("1,\u200b,3")
    cols = column_map(["time", "heading"], "the survey table")
    assert cols("time=\u200b,\u2060,heading=Gyro\u200b") == {"time": "", "heading": "Gyro"}


# --------------------------------------------------------------------------- standard input

def test_the_stdin_spool_is_private_from_its_creation(monkeypatch, survey_csv):
    created = []
    real_open = os.open

    def spy(path, flags, mode=0o777, *a, **k):
        if "usblcal-stdin" in str(path) and flags & os.O_CREAT:
            created.append(mode)
        return real_open(path, flags, mode, *a, **k)
    monkeypatch.setattr(os, "open", spy)
    seen = []

    class Stream(io.BytesIO):
        def read(self, *a):
            from usblcal._io import live_temporaries
            seen.extend(os.stat(t).st_mode & 0o777 for t in live_temporaries() if t.exists())
            return super().read(*a)
    s = read_survey(Stream(survey_csv.encode()))
    assert len(s) == 300
    assert created and all(m & 0o077 == 0 for m in created), [oct(m) for m in created]
    assert seen and set(seen) == {0o600}
    assert not [n for n in os.listdir(tempfile.gettempdir()) if n.startswith(f".usblcal-stdin.{os.getpid()}.")]


def test_bad_tables_on_standard_input_exit_2_without_a_traceback(survey_parquet, capsys, monkeypatch):
    class Stdin:
        def __init__(self, data):
            self.buffer = io.BytesIO(data)

        def isatty(self):
            return False
    b = survey_parquet.read_bytes()
    n = _footer_len(b)
    for data in (b[:-8 - n] + b"\xff" * n + b[-8:], "time,easting\r\n1,\u200b\r\n".encode(), b'time,"x\n1,2\n'):
        monkeypatch.setattr(sys, "stdin", Stdin(data))
        code, err = _cli_status(["calibrate", "-", "--transponder=0,0,-100"], capsys)
        assert code == 2 and "<stdin>" in err and "Traceback" not in err, err


@pytest.mark.parametrize("where", [5, 99_990])
def test_a_stray_quote_in_a_long_table_is_named_once(tmp_path, where):
    """One stray quote joins every later line into one record: the structure scan keeps that
    record's lines and counts their quotes line by line (it once re-counted the growing record
    on every line: 13 s at 20,000 rows, 231 s at 80,000; now under a second, benchmarks in
    docs/benchmarks.md), and names the line where the quote opened."""
    from usblcal.read.survey import SurveyError, read_survey
    rows = ["time,line,easting,northing,height,heading,pitch,roll,x,y,z"]
    rows += [f"{i},L1,1,2,3,4,5,6,7,8,-300" for i in range(100_000)]
    rows[where + 1] = rows[where + 1].replace("L1", '"L1')
    p = tmp_path / "q.csv"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(SurveyError, match=rf"a quoted field opened on file line {where + 2} is never closed"):
        read_survey(p)


def test_the_ping_table_of_boxin_is_read_from_standard_input_too(tmp_path, capsys, monkeypatch):
    """'-' is the main table of box-in as of calibrate: the same fit as from the file, and a bad
    table on standard input exits 2 naming <stdin>, never 'file not found'."""

    class Stdin:
        def __init__(self, data):
            self.buffer = io.BytesIO(data)

        def isatty(self):
            return False
    p, svp = tmp_path / "p.csv", tmp_path / "svp.csv"
    assert main(["simulate-pings", "--seed", "4", "--out", str(p), "--svp-out", str(svp), "--radii", "0,300"]) == 0
    capsys.readouterr()
    got = {}
    for name, source in (("file", str(p)), ("stdin", "-")):
        monkeypatch.setattr(sys, "stdin", Stdin(p.read_bytes()))
        js = tmp_path / f"{name}.json"
        code, err = _cli_status(["boxin", source, "--svp", str(svp), "--json", str(js)], capsys)
        assert code == 0, err
        got[name] = json.loads(js.read_text())["transponders"]
    assert got["stdin"] == got["file"]
    for data in (p.read_bytes().replace(b"\n", b"\r\r\n").replace(b",", b',"', 1), b"\x00" * 64, b""):
        monkeypatch.setattr(sys, "stdin", Stdin(data))
        code, err = _cli_status(["boxin", "-", "--svp", str(svp)], capsys)
        assert code == 2 and "<stdin>" in err and "Traceback" not in err and "not found" not in err, err
