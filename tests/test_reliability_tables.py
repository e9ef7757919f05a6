"""Issue 9, the table readers: nothing lost, nothing silently wrong.

Survey, ping and sound-velocity tables, CSV and Parquet: a path is one file, no line is
dropped as a comment unless asked, unclear inputs get messages that say what was found,
implausible numbers are refused at the reader with file, row and column, messages stay
bounded and escaped, and the survey's line groups never go stale.
"""

import dataclasses
import json

import numpy as np
import polars as pl
import pytest

from usblcal._text import printable, quoted, shown_list
from usblcal.cli import main
from usblcal.read import read_pings, read_survey, read_svp, write_pings, write_survey
from usblcal.read._table import MAX_EXAMPLES, MAX_PROBLEMS
from usblcal.read.survey import SurveyError, _run_starts, survey_from_frame
from usblcal.simulate import chen2013_trial, simulate_survey

T = "163780.57,2489603.35,-297.09"
PINGS_CSV = ("transponder,time_tx,travel_time,easting_tx,northing_tx,height_tx,heading_tx,pitch_tx,roll_tx\n"
             "A,0,1.2,10,20,3,90,1,-2\nA,1,1.3,11,21,3,90,1,-2\nB,2,1.1,12,22,3,90,1,-2\n")
SVP_CSV = "depth,speed\n0,1530\n50,1528.5\n400,1490\n"


@pytest.fixture(scope="module")
def sim():
    return simulate_survey(chen2013_trial(), np.random.default_rng(0))


@pytest.fixture(scope="module")
def frame(sim):
    return sim.survey.to_frame()


def _csv(df: pl.DataFrame) -> str:
    return df.write_csv()


def _write(path, text, newline="\n"):
    path.write_bytes(text.replace("\n", newline).encode())
    return path


# --------------------------------------------------------------------------- 1: a path is a path

READERS = {
    "survey": (read_survey, lambda sim: _csv(sim.survey.to_frame()), lambda sim: len(sim.survey)),
    "pings": (read_pings, lambda sim: PINGS_CSV, lambda sim: 3),
    "svp": (read_svp, lambda sim: SVP_CSV, lambda sim: 3),
}


def _other(text: str) -> str:
    """The same table with its last data row left out (a different file of the same kind)."""
    return "\n".join(text.rstrip("\n").split("\n")[:-1]) + "\n"


@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_path_with_glob_characters_is_that_file(tmp_path, sim, kind, suffix):
    read, text, n = READERS[kind]
    full, short = text(sim), _other(text(sim))

    def put(name, body):
        p = tmp_path / f"{name}{suffix}"
        if suffix == ".csv":
            p.write_text(body)
        else:
            pl.read_csv(body.encode(), infer_schema=False).write_parquet(p)
        return p

    put("t1", short)                  # what the glob 't[1]' would match
    exact = put("t[1]", full)         # the file that was named
    assert len(read(exact)) == n(sim)
    put("t2", short)
    with pytest.raises(SurveyError, match="file not found"):
        read(tmp_path / f"t*{suffix}")            # no file of that name: never a union of t1, t2
    star = put("t*", full)
    assert len(read(star)) == n(sim)              # a file really named 't*' is read, alone


@pytest.mark.parametrize("kind", READERS)
def test_a_directory_says_so(tmp_path, kind):
    read = READERS[kind][0]
    (tmp_path / "d.csv").mkdir()
    for p in (tmp_path, tmp_path / "d.csv"):
        with pytest.raises(SurveyError, match="is a directory") as e:
            read(p)
        assert "not found" not in str(e.value)


# --------------------------------------------------------------------------- 2: no silent comments

def test_a_line_named_hash3_keeps_its_fixes(tmp_path, frame):
    df = frame.select("line", *[c for c in frame.columns if c != "line"])
    df = df.with_columns(line=pl.when(pl.col("line") == "L3").then(pl.lit("#3")).otherwise(pl.col("line")))
    p = tmp_path / "hash.csv"
    df.write_csv(p)
    assert p.read_text().count("\n#3,") > 100
    s = read_survey(p)
    assert len(s) == frame.height and "#3" in s.line_labels
    assert (s.line == "#3").sum() == (frame["line"] == "L3").sum()


def test_a_transponder_named_hash_keeps_its_pings(tmp_path):
    p = _write(tmp_path / "p.csv", PINGS_CSV.replace("\nB,", "\n#B,"))
    pg = read_pings(p)
    assert len(pg) == 3 and pg.transponder_ids == ["A", "#B"]


@pytest.mark.parametrize("kind", READERS)
def test_comments_only_when_asked(tmp_path, sim, kind):
    read, text, n = READERS[kind]
    body = text(sim)
    head, rest = body.split("\n", 1)
    p = _write(tmp_path / "c.csv", f"# exported by the logger\n{head}\n# a note\n{rest}")
    with pytest.raises(SurveyError, match="comment_prefix='#'"):
        read(p)
    assert len(read(p, comment_prefix="#")) == n(sim)
    with pytest.raises(ValueError, match="comment_prefix"):
        read(p, comment_prefix="")


def test_row_numbers_count_file_lines_when_comments_are_skipped(tmp_path):
    p = _write(tmp_path / "svp.csv", "# cast 7\ndepth,speed\n# surface\n0,1500\n# note\n10,abc\n")
    with pytest.raises(SurveyError, match="not a number") as e:
        read_svp(p, comment_prefix="#")
    assert e.value.row == 1 and e.value.file_line == 6 and "file line 6" in str(e.value)


# --------------------------------------------------------------------------- 3: clear messages

@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("sep, name", [(";", "semicolon"), ("\t", "tab"), ("|", "vertical-bar")])
def test_other_delimiters_are_sniffed_or_given(tmp_path, sim, kind, sep, name):
    read, text, n = READERS[kind]
    p = _write(tmp_path / "d.csv", text(sim).replace(",", sep))
    want = read(_write(tmp_path / "c.csv", text(sim)))
    for delimiter in (None, sep, name):
        got = read(p, delimiter=delimiter)
        assert len(got) == n(sim)
        for f in dataclasses.fields(want):
            a, b = getattr(want, f.name), getattr(got, f.name)
            if isinstance(a, np.ndarray):
                assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f.name
    with pytest.raises(SurveyError, match="missing column"):      # a wrong delimiter given is not overridden
        read(p, delimiter=",")


@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-16-be", "utf-32"])
def test_utf16_and_utf32_are_named(tmp_path, sim, kind, encoding):
    read, text, _ = READERS[kind]
    p = tmp_path / "u.csv"
    p.write_bytes(text(sim).encode(encoding))
    with pytest.raises(SurveyError, match=r"UTF-(16|32)") as e:
        read(p)
    assert "unknown column" not in str(e.value) and "UTF-8" in str(e.value)
    assert "\x00" not in str(e.value)


@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("newline", ["\r", "\r\n"])
def test_cr_only_and_crlf_line_ends_are_read(tmp_path, sim, kind, newline):
    read, text, n = READERS[kind]
    p = _write(tmp_path / "cr.csv", text(sim), newline=newline)
    assert len(read(p)) == n(sim)


def test_cr_only_errors_name_the_right_line(tmp_path):
    p = _write(tmp_path / "svp.csv", "depth,speed\n0,1500\n10,1501\n20,abc\n", newline="\r")
    with pytest.raises(SurveyError, match="'abc' is not a number") as e:
        read_svp(p)
    assert e.value.row == 2 and e.value.file_line == 4


@pytest.mark.parametrize("kind", READERS)
@pytest.mark.parametrize("change, words", [(lambda r: r + ",7", "fields, the header has"),
                                           (lambda r: r.rsplit(",", 1)[0], "fields, the header has"),
                                           (lambda r: "", "blank line")])
def test_ragged_rows_say_which_line_and_why(tmp_path, sim, kind, change, words):
    read, text, _ = READERS[kind]
    lines = text(sim).rstrip("\n").split("\n")
    lines[2] = change(lines[2])
    p = _write(tmp_path / "r.csv", "\n".join(lines) + "\n")
    with pytest.raises(SurveyError, match=words) as e:
        read(p)
    msg = str(e.value)
    assert e.value.row == 1 and "file line 3" in msg
    assert "truncate_ragged_lines" not in msg and "Consider" not in msg and "None" not in msg


def test_ragged_rows_are_counted(tmp_path, frame):
    lines = _csv(frame).rstrip("\n").split("\n")
    for k in range(10, 500, 7):
        lines[k] += ",0"
    p = _write(tmp_path / "r.csv", "\n".join(lines) + "\n")
    with pytest.raises(SurveyError) as e:
        read_survey(p)
    (prob,) = e.value.problems
    assert prob.count == len(range(10, 500, 7)) and prob.rows[0] == 9
    assert "file lines 11, 18, 25" in str(e.value)


def test_empty_values_are_called_empty_not_none(tmp_path, frame):
    p = tmp_path / "e.csv"
    frame.with_columns(z=pl.when(pl.int_range(pl.len()) == 4).then(None).otherwise(pl.col("z"))).write_csv(p)
    with pytest.raises(SurveyError, match="empty value") as e:
        read_survey(p)
    assert "None" not in str(e.value) and e.value.row == 4 and e.value.column == "z"
    with pytest.raises(SurveyError, match="empty value") as e:
        read_pings(_write(tmp_path / "p.csv", PINGS_CSV.replace("A,1,1.3,", "A,1,,")))
    assert "None" not in str(e.value) and e.value.column == "travel_time"


def test_numbers_in_messages_are_plain(tmp_path, frame):
    df = frame.with_columns(time=pl.when(pl.int_range(pl.len()) == 5).then(pl.col("time").shift(1))
                            .otherwise(pl.col("time")))
    p = tmp_path / "t.csv"
    df.write_csv(p)
    with pytest.raises(SurveyError, match="does not increase") as e:
        read_survey(p)
    assert "np." not in str(e.value) and "float64" not in str(e.value)
    assert "time 1271736008 does not increase" in str(e.value)


def test_a_header_of_data_or_duplicate_names_is_explained(tmp_path, frame):
    body = _csv(frame).split("\n", 1)[1]
    with pytest.raises(SurveyError, match="looks like data, not a header"):
        read_survey(_write(tmp_path / "nohead.csv", body))
    head, body = _csv(frame).split("\n", 1)
    with pytest.raises(SurveyError, match="'x' appears 2 times in the header"):
        read_survey(_write(tmp_path / "dup.csv", head.replace("roll", "x") + "\n" + body))
    case = read_survey(_write(tmp_path / "case.csv", head.replace("pitch", "Pitch") + "\n" + body))
    assert np.array_equal(case.pitch, frame["pitch"].to_numpy()) and case.meta["reading"]["columns"]["pitch"] == "Pitch"


@pytest.mark.parametrize("head, words", [(b"\x1f\x8b\x08\x00", "gzip"), (b"PK\x03\x04", "zip"),
                                         (b"PAR1", "Parquet"), (b"", "empty")])
def test_files_that_are_no_csv_say_what_they_are(tmp_path, head, words):
    p = tmp_path / "s.csv"
    p.write_bytes(head + (b"\x00\x01" * 10 if head else b""))
    with pytest.raises(SurveyError, match=words):
        read_survey(p)


def test_invalid_utf8_names_the_line(tmp_path):
    p = tmp_path / "svp.csv"
    p.write_bytes(b"depth,speed\n0,1500\n10,15\xe900\n")
    with pytest.raises(SurveyError, match="not UTF-8") as e:
        read_svp(p)
    assert e.value.file_line == 3


def test_a_parquet_name_on_a_csv_says_so(tmp_path):
    p = _write(tmp_path / "svp.parquet", SVP_CSV)
    with pytest.raises(SurveyError, match="is not a Parquet file"):
        read_svp(p)


# --------------------------------------------------------------------------- 4: finite and plausible

SURVEY_BAD = [("x", 1e300), ("y", -1e300), ("z", 2.5e4), ("x", float("inf")), ("z", float("nan")),
              ("easting", 1e300), ("northing", -2e8), ("height", 1e5), ("height", float("nan")),
              ("heading", float("inf")), ("pitch", 1e300), ("time", 1e300), ("time", float("inf")),
              ("time", 1.27e12)]


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
@pytest.mark.parametrize("column, value", SURVEY_BAD)
def test_implausible_survey_values_are_refused_at_the_reader(tmp_path, frame, fmt, column, value):
    col = frame[column].to_numpy().astype(float).copy()
    col[7] = value
    p = tmp_path / f"s.{fmt}"
    df = frame.with_columns(pl.Series(column, col))
    df.write_csv(p) if fmt == "csv" else df.write_parquet(p)
    with pytest.raises(SurveyError, match="outside the plausible range|NaN or infinite") as e:
        read_survey(p)
    assert e.value.row == 7 and e.value.column == column and str(p) in str(e.value)
    if fmt == "csv":
        assert e.value.file_line == 9


def test_the_bounds_also_hold_for_frames_given_in_memory(frame):
    with pytest.raises(SurveyError, match="outside the plausible range") as e:
        survey_from_frame(frame.with_columns(x=pl.lit(1e300)))
    assert e.value.column == "x" and e.value.problems[0].count == frame.height
    assert "file line" not in str(e.value)        # a frame has no file lines


def test_iso_times_outside_the_plausible_years_are_refused(tmp_path, frame):
    s = frame.head(40).drop("line")
    iso = [f"2010-04-20T23:59:{k:02d}Z" for k in range(40)]
    iso[3] = "9999-04-20T23:59:03Z"
    p = tmp_path / "iso.csv"
    s.with_columns(time=pl.Series(iso)).write_csv(p)
    with pytest.raises(SurveyError, match="plausible years") as e:
        read_survey(p)
    assert e.value.row == 3


@pytest.mark.parametrize("column, value, words", [("travel_time", "1e300", "plausible"), ("travel_time", "31", "plausible"),
                                                  ("travel_time", "inf", "NaN or infinite"),
                                                  ("easting_tx", "1e300", "plausible"), ("time_tx", "1e300", "plausible"),
                                                  ("height_tx", "nan", "NaN")])
def test_implausible_ping_values_are_refused(tmp_path, column, value, words):
    lines = PINGS_CSV.rstrip("\n").split("\n")
    head = lines[0].split(",")
    row = lines[2].split(",")
    row[head.index(column)] = value
    lines[2] = ",".join(row)
    p = _write(tmp_path / "p.csv", "\n".join(lines) + "\n")
    with pytest.raises(SurveyError, match=words) as e:
        read_pings(p)
    assert e.value.row == 1 and e.value.column == column and e.value.file_line == 3


@pytest.mark.parametrize("text, column", [("depth,speed\n0,1500\n1e300,1500\n", "depth"),
                                          ("depth,speed\n0,1500\n20000,1500\n", "depth"),
                                          ("depth,speed\n0,1500\n10,inf\n", "speed")])
def test_implausible_svp_values_are_refused(tmp_path, text, column):
    with pytest.raises(SurveyError, match="plausible|NaN or infinite") as e:
        read_svp(_write(tmp_path / "svp.csv", text))
    assert e.value.row == 1 and e.value.column == column


def test_a_huge_fix_is_refused_by_the_reader_not_by_the_json_writer(tmp_path, frame, capsys):
    p = tmp_path / "s.csv"
    frame.with_columns(x=pl.when(pl.int_range(pl.len()) == 3).then(1e300).otherwise(pl.col("x"))).write_csv(p)
    assert main(["calibrate", str(p), f"--transponder={T}", "--json", str(tmp_path / "r.json")]) == 2
    assert not (tmp_path / "r.json").exists()
    err = capsys.readouterr().err
    assert "row 4 (file line 5), column 'x': x 1e+300 m is outside the plausible range" in err


# --------------------------------------------------------------------------- 5: zero fixes, odd Parquet types

@pytest.fixture()
def zero_csv(tmp_path, frame):
    p = tmp_path / "zero.csv"
    frame.with_columns(x=pl.lit(0.0), y=pl.lit(0.0), z=pl.lit(0.0)).write_csv(p)
    return p


@pytest.fixture(scope="module")
def result_json(tmp_path_factory, sim):
    d = tmp_path_factory.mktemp("res")
    write_survey(sim.survey, d / "s.csv")
    assert main(["calibrate", str(d / "s.csv"), f"--transponder={T}", "--lever-arm=3.5,-2,-7", "--json", str(d / "r.json")]) == 0
    return d / "r.json"


@pytest.mark.parametrize("args", [
    ["calibrate", "{s}", f"--transponder={T}"],
    ["calibrate", "{s}", f"--transponder={T}", "--method", "lsq"],
    ["apply", "{s}", f"--transponder={T}", "--calibration", "{r}", "--out", "{d}/a.csv"],
    ["verify", "{s}", "--calibration", "{r}"],
    ["report", "{r}", "--survey", "{s}", "--out", "{d}/r.html"],
])
def test_all_zero_fixes_are_a_clear_error_everywhere(zero_csv, result_json, capsys, args):
    argv = [a.format(s=zero_csv, r=result_json, d=zero_csv.parent) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is 0 m from the transceiver" in err and "1,608 rows" in err and "file line 2" in err


def test_a_few_zero_fixes_are_refused_and_counted(tmp_path, frame):
    p = tmp_path / "somezero.csv"
    zero = pl.int_range(pl.len()).is_in([5, 6, 700])
    frame.with_columns([pl.when(zero).then(0.0).otherwise(pl.col(c)).alias(c) for c in "xyz"]).write_csv(p)
    with pytest.raises(SurveyError, match="0 m from the transceiver") as e:
        read_survey(p)
    assert e.value.problems[0].count == 3 and e.value.problems[0].rows == (5, 6, 700)


def test_estimators_and_statistics_refuse_zero_fixes_given_in_memory(sim):
    from usblcal.estimate.line import LineMethodEstimator
    from usblcal.geometry import positioning_stats
    s = dataclasses.replace(sim.survey, r_t=np.zeros_like(sim.survey.r_t))
    tp = sim.truth["transponder_n"]
    with pytest.raises(ValueError, match="line L1: .*do not spread"):
        LineMethodEstimator().fit(s, tp)
    with pytest.raises(ValueError, match="mean slant range"):
        positioning_stats(s, tp)


@pytest.mark.parametrize("column, series, words", [
    ("x", lambda n: pl.Series("x", [[1.0]] * n), "List"),
    ("time", lambda n: pl.Series("time", [np.timedelta64(k, "s") for k in range(n)]), "Duration"),
    ("pitch", lambda n: pl.Series("pitch", [True] * n), "Boolean"),
    ("line", lambda n: pl.Series("line", [1.5] * n), "Float64"),
    ("height", lambda n: pl.Series("height", [{"a": 1.0}] * n), "Struct"),
])
def test_parquet_columns_of_the_wrong_type_are_named(tmp_path, frame, column, series, words):
    p = tmp_path / "s.parquet"
    frame.with_columns(series(frame.height)).write_parquet(p)
    with pytest.raises(SurveyError, match=f"has type {words}") as e:
        read_survey(p)
    assert e.value.column == column and f"column '{column}'" in str(e.value)


def test_parquet_datetimes_and_ping_types(tmp_path, frame, sim):
    p = tmp_path / "s.parquet"
    t = pl.from_epoch(pl.Series((frame["time"] * 1e6).cast(pl.Int64)), time_unit="us")
    frame.with_columns(time=t.dt.replace_time_zone("UTC")).write_parquet(p)
    s = read_survey(p)
    assert s.time_is_utc and np.allclose(s.time, frame["time"].to_numpy())
    pq = tmp_path / "p.parquet"
    pl.read_csv(PINGS_CSV.encode()).with_columns(travel_time=pl.Series([[1.0]] * 3)).write_parquet(pq)
    with pytest.raises(SurveyError, match="has type List") as e:
        read_pings(pq)
    assert e.value.column == "travel_time"


# --------------------------------------------------------------------------- 6: bounded messages

def test_a_table_bad_everywhere_gives_a_short_message_with_counts(tmp_path, frame):
    n = frame.height
    df = frame.with_columns(x=pl.lit("abc"), y=pl.lit(""), z=pl.lit("1e300"), pitch=pl.lit("95"),
                            roll=pl.lit("nan"), heading=pl.lit("inf"), easting=pl.lit("x"), northing=pl.lit("y"),
                            height=pl.lit("1e9"), time=pl.lit("never"))
    p = tmp_path / "bad.csv"
    df.write_csv(p)
    with pytest.raises(SurveyError) as e:
        read_survey(p)
    msg = str(e.value)
    assert len(msg) < 3000
    probs = e.value.problems
    assert len(probs) == 10 and all(pr.count == n for pr in probs)
    assert all(len(pr.rows) == MAX_EXAMPLES for pr in probs)
    assert f"and {len(probs) - MAX_PROBLEMS} more kinds of problem" in msg
    assert f"{10 * n:,} problems in all" in msg


def test_a_header_of_many_names_gives_a_short_message(tmp_path):
    p = tmp_path / "wide.csv"
    p.write_text(",".join(f"c{k}" for k in range(5_000)) + "\n" + ",".join("1" * 5_000) + "\n")
    with pytest.raises(SurveyError, match="missing column") as e:
        read_survey(p)
    assert len(str(e.value)) < 2000 and "4990 more" in str(e.value)
    p.write_text(",".join(f"c{k}" for k in range(200_000)) + "\n" + ",".join("1" * 200_000) + "\n")
    with pytest.raises(SurveyError, match="no line end in the first 65,536 bytes") as e:
        read_survey(p)
    assert len(str(e.value)) < 500


def test_long_cell_text_is_cut(tmp_path, frame):
    p = tmp_path / "long.csv"
    frame.with_columns(x=pl.when(pl.int_range(pl.len()) == 2).then(pl.lit("7" * 5 + "x" * 100_000))
                       .otherwise(pl.col("x").cast(pl.String))).write_csv(p)
    with pytest.raises(SurveyError, match="is not a number") as e:
        read_survey(p)
    assert len(str(e.value)) < 1000 and "more characters" in str(e.value)


def test_an_overlong_label_is_refused_without_building_it(tmp_path, frame):
    p = tmp_path / "label.csv"
    frame.with_columns(line=pl.when(pl.int_range(pl.len()) == 9).then(pl.lit("L" * 10_000))
                       .otherwise(pl.col("line"))).write_csv(p)
    with pytest.raises(SurveyError, match="line label .* is 10000 characters long") as e:
        read_survey(p)
    assert e.value.row == 9 and len(str(e.value)) < 1000


# --------------------------------------------------------------------------- 7: line groups never stale

def test_line_groups_follow_a_replaced_line_array(sim):
    s = sim.survey.subset(np.arange(len(sim.survey)))
    assert s.line_labels[:2] == ["L1", "L2"]
    relabelled = np.where(s.line == "L1", "A", s.line)
    r = dataclasses.replace(s, line=relabelled)
    assert r.line_labels[0] == "A" and "L1" not in r.line_labels
    assert s.line_labels[0] == "L1"                       # the original keeps its own groups
    one = dataclasses.replace(s, line=np.full(len(s), "ALL"))
    assert one.line_labels == ["ALL"] and one.line_selectors()["ALL"] == slice(0, len(s))


def test_line_groups_follow_an_edit_in_place(sim):
    s = sim.survey.subset(np.arange(len(sim.survey)))
    n1 = len(s.line_indices()["L1"])
    s.line[:5] = "X"
    assert len(s.line_indices()["L1"]) == n1 - 5 and list(s.line_indices()["X"]) == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("width", [1, 2, 3, 4, 8])
def test_line_runs_by_raw_code_points_equal_string_comparison(width):
    """The runs of equal labels found from the labels' raw code points (8 or 4 bytes at a time)
    are those numpy's string comparison finds: labels that differ only past a NUL, in the last
    code point, in a code point beyond the BMP, views with a stride, object arrays."""
    rng = np.random.default_rng(width)
    alphabet = ["a", "ab", "L1", "L10", "\u00e9x", "a\x00b", "a\x00c", "", "L001", "\U0001F600", "X" * width,
                "X" * (width - 1) + "Y"]
    for _ in range(200):
        lab = np.array([alphabet[i] for i in rng.integers(0, len(alphabet), size=int(rng.integers(1, 60)))],
                       dtype=f"<U{width}")
        for view in (lab, lab[::2], lab[1:], lab.astype(object)):
            if len(view) == 0:
                continue
            want = np.flatnonzero(np.r_[True, view[1:] != view[:-1]])
            assert np.array_equal(_run_starts(view), want), view


def test_line_groups_are_not_kept_in_meta(sim):
    s = sim.survey.subset(np.arange(100))
    s.line_selectors()
    assert not any(k.startswith("_") for k in s.meta)
    assert json.dumps(s.meta) is not None


# --------------------------------------------------------------------------- 8: echoed text escaped

def test_printable_escapes_control_characters():
    assert printable("L1\x1b[31mRED\x1b[0m") == "L1\\x1b[31mRED\\x1b[0m"
    assert printable("a\rb\nc\td\x00\x7f\x85") == "a\\rb\\nc\\td\\x00\\x7f\\x85"
    assert printable("L\u202eevil\u200b") == "L\\u202eevil\\u200b"
    assert printable("Líne ñ 線") == "Líne ñ 線"
    assert printable("x" * 100, max_chars=10) == "xxxxxxxxxx... (90 more characters)"
    assert printable("\x1b" * 20, max_chars=8).startswith("\\x1b\\x1b... (18 more")
    assert printable(3.5) == "3.5"
    assert quoted(None) == "an empty value" and quoted("a\x1b") == "'a\\x1b'"
    assert shown_list(["a", "b", "c"], max_items=2) == "['a', 'b', ... (1 more)]"


def _has_control(s: str) -> bool:
    return any(not c.isprintable() for c in s)


def test_labels_with_escape_codes_are_echoed_escaped(tmp_path, frame):
    few = frame.filter(pl.col("line") == "L1").head(5).with_columns(line=pl.lit("L\x1b[2J\x1b[31m\r1"))
    p = tmp_path / "ansi.csv"
    pl.concat([frame.filter(pl.col("line") != "L1"), few]).write_csv(p)
    with pytest.raises(SurveyError, match="only 5 fixes") as e:
        read_survey(p)
    assert e.value.line == "L\x1b[2J\x1b[31m\r1"            # the attribute keeps the label as it is
    assert not _has_control(str(e.value)) and "L\\x1b[2J\\x1b[31m\\r1" in str(e.value)


def test_cells_column_names_and_file_names_are_echoed_escaped(tmp_path, frame):
    p = tmp_path / "s.csv"
    frame.with_columns(x=pl.when(pl.int_range(pl.len()) == 1).then(pl.lit("\x1b]0;owned\x07"))
                       .otherwise(pl.col("x").cast(pl.String))).write_csv(p)
    with pytest.raises(SurveyError) as e:
        read_survey(p)
    assert not _has_control(str(e.value)) and "\\x1b]0;owned\\x07" in str(e.value)
    q = tmp_path / "h.csv"
    q.write_text(_csv(frame).replace("roll", "ro\x1b[8mll", 1))
    with pytest.raises(SurveyError, match="missing column") as e:
        read_survey(q)
    assert not _has_control(str(e.value))
    odd = tmp_path / "odd\x1b[31m.csv"
    with pytest.raises(SurveyError, match="file not found") as e:
        read_survey(odd)
    assert not _has_control(str(e.value)) and e.value.path == str(odd)
    pq = tmp_path / "p.csv"
    pq.write_text(PINGS_CSV.replace("\nB,", "\n\x1b[5m,").replace(",1.1,", ",-1,"))
    with pytest.raises(SurveyError, match="not positive") as e:
        read_pings(pq)
    assert not _has_control(str(e.value))


def test_good_tables_still_round_trip(tmp_path, sim):
    for name in ("s.csv", "s.parquet"):
        s = read_survey(write_survey(sim.survey, tmp_path / name))
        assert np.allclose(s.r_t, sim.survey.r_t) and list(s.line_labels) == sim.survey.line_labels
    pg = read_pings(_write(tmp_path / "p.csv", PINGS_CSV))
    for name in ("p2.csv", "p2.parquet"):
        back = read_pings(write_pings(pg, tmp_path / name))
        assert back.transponder_ids == ["A", "B"] and np.allclose(back.travel_time, pg.travel_time)


def test_a_table_of_one_fix_lines_is_told_at_once(tmp_path, frame):
    p = tmp_path / "lines.csv"
    frame.with_columns(line=pl.format("L{}", pl.int_range(pl.len()))).write_csv(p)
    with pytest.raises(SurveyError, match=r"only 1 fixes; .* \(1,608 of the 1,608 lines have fewer\)") as e:
        read_survey(p)
    assert e.value.line == "L0"


def test_an_empty_column_name_and_an_all_null_parquet_column_are_explained(tmp_path):
    trailing = read_svp(_write(tmp_path / "tc.csv", "depth,speed,\n0,1500,\n10,1501,\n"))   # a delimiter at each end
    assert len(trailing) == 2 and len(trailing.meta["reading"]["ignored_columns"]) == 1
    with pytest.raises(SurveyError, match="empty column name"):
        read_svp(_write(tmp_path / "tc2.csv", "depth,\n0,1500\n10,1501\n"))
    p = tmp_path / "null.parquet"
    pl.DataFrame({"depth": [0.0, 1.0], "speed": [None, None]}).write_parquet(p)
    with pytest.raises(SurveyError, match=r"has type Null \(every value is empty\)") as e:
        read_svp(p)
    assert e.value.column == "speed"
