"""The survey table: reading CSV and Parquet, and every validation error on a bad file."""

import numpy as np
import polars as pl
import pytest

from usblcal.frames import raw2levelled
from usblcal.read.survey import SurveyError, read_survey, write_survey
from usblcal.simulate import chen2013_trial, simulate_survey


@pytest.fixture(scope="module")
def sim():
    return simulate_survey(chen2013_trial(), np.random.default_rng(0))


@pytest.fixture()
def good_csv(tmp_path, sim):
    return write_survey(sim.survey, tmp_path / "survey.csv")


def _rows(path):
    return path.read_text().splitlines()


def _write(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def test_round_trip_csv_and_parquet(tmp_path, sim):
    for name in ("s.csv", "s.parquet"):
        p = write_survey(sim.survey, tmp_path / name)
        s = read_survey(p)
        assert s.line_labels == [f"L{i}" for i in range(1, 9)]
        assert np.allclose(s.r_t, sim.survey.r_t) and np.allclose(s.p_n, sim.survey.p_n)
        assert np.allclose(s.time, sim.survey.time)


def test_input_file_is_not_modified(good_csv):
    before = good_csv.read_bytes()
    read_survey(good_csv)
    assert good_csv.read_bytes() == before


def test_iso_times_and_optional_columns(tmp_path, sim):
    s = sim.survey.subset(np.arange(40))
    df = s.to_frame().drop("line", "height")
    iso = pl.Series([f"2010-04-20T23:59:{40 + k:02d}.5Z" for k in range(20)] +
                    [f"2010-04-21T08:00:{k:02d}+08:00" for k in range(20)])
    p = tmp_path / "iso.csv"
    df.with_columns(time=iso).write_csv(p)
    out = read_survey(p)
    assert out.time_is_utc and out.line_labels == ["L1"]
    assert out.time[0] == pytest.approx(1271807980.5, abs=1e-6)    # 2010-04-20T23:59:40.5Z
    assert out.time[20] == pytest.approx(1271808000.0, abs=1e-6)   # 08:00+08:00 is midnight UTC
    assert np.all(np.diff(out.time) > 0)                           # across midnight
    assert np.allclose(out.p_n[:, 2], 0.0)


def test_levelled_fixes_are_turned_back_into_raw(tmp_path, sim):
    s = sim.survey
    df = s.to_frame()
    lev = raw2levelled(s.r_t, s.pitch, s.roll)
    p = tmp_path / "lev.parquet"
    df.with_columns(x=lev[:, 0], y=lev[:, 1], z=lev[:, 2]).write_parquet(p)
    assert np.allclose(read_survey(p, levelled=True).r_t, s.r_t, atol=1e-9)
    assert not np.allclose(read_survey(p).r_t, s.r_t, atol=1e-3)


@pytest.mark.parametrize("edit,match,row,column", [
    (lambda L: [L[0].replace(",roll,", ",rol,")] + L[1:], r"missing column.*perhaps 'rol' is roll", None, "roll"),
    (lambda L: [",".join(c for c in L[0].split(",") if c != "pitch")] +
     [",".join(v for i, v in enumerate(x.split(",")) if i != L[0].split(",").index("pitch")) for x in L[1:]],
     "missing column", None, "pitch"),
    (lambda L: L[:5] + [L[5].replace(L[5].split(",")[8], "abc", 1)] + L[6:], "'abc' is not a number", 4, "x"),
    (lambda L: L[:7] + [_set(L, 7, "y", "NaN")] + L[8:], "NaN", 6, "y"),
    (lambda L: L[:3] + [_set(L, 3, "z", "")] + L[4:], "empty value|not a number", 2, "z"),
    (lambda L: L[:10] + [_set(L, 10, "time", L[9].split(",")[0])] + L[11:], "does not increase", 9, "time"),
    (lambda L: L[:10] + [_set(L, 10, "time", "yesterday")] + L[11:], "neither seconds nor an ISO-8601", 9, "time"),
    (lambda L: L[:12] + [_set(L, 12, "pitch", "95")] + L[13:], "outside", 11, "pitch"),
    (lambda L: L[:12] + [_set(L, 12, "line", "")] + L[13:], "empty line label", 11, "line"),
])
def test_validation_errors_name_file_row_and_column(tmp_path, good_csv, edit, match, row, column):
    bad = _write(tmp_path / "bad.csv", edit(_rows(good_csv)))
    with pytest.raises(SurveyError, match=match) as ei:
        read_survey(bad)
    e = ei.value
    assert e.path == str(bad) and e.column == column and e.row == row
    assert str(bad) in str(e)
    if row is not None:
        assert f"file line {row + 2}" in str(e)


def _set(L, k, col, value):
    cols = L[0].split(",")
    v = L[k].split(",")
    v[cols.index(col)] = value
    return ",".join(v)


def test_too_few_fixes_says_how_many(tmp_path, good_csv):
    L = _rows(good_csv)
    lines = [L[0]] + [x for x in L[1:] if not x.split(",")[1] == "L2"] + [x for x in L[1:] if x.split(",")[1] == "L2"][:6]
    with pytest.raises(SurveyError, match=r"only 6 fixes; a line needs at least 10") as ei:
        read_survey(_write(tmp_path / "few.csv", lines))
    assert ei.value.line == "L2"


def test_a_blob_is_a_table_but_not_a_line_survey(tmp_path, sim):
    """The reader takes any pattern; the line method refuses a leg that is not a line."""
    from usblcal.estimate.line import LineMethodEstimator
    s = sim.survey.subset(sim.survey.line_indices()["L1"][:50])
    # a vessel drifting in a tight blob instead of running a line
    rng = np.random.default_rng(0)
    s.p_n[:, :2] = s.p_n[0, :2] + rng.normal(0, 3, (50, 2))
    blob = read_survey(write_survey(s, tmp_path / "blob.parquet"))
    assert len(blob) == 50
    with pytest.raises(SurveyError, match="not a line survey") as ei:
        LineMethodEstimator().fit(blob, sim.truth["transponder_n"], sim.truth["lever_arm_b"])
    assert ei.value.line == "L1" and "blob.parquet" in str(ei.value) and "lsq" in str(ei.value)


def test_empty_table_and_missing_file(tmp_path, good_csv):
    with pytest.raises(SurveyError, match="no rows"):
        read_survey(_write(tmp_path / "empty.csv", _rows(good_csv)[:1]))
    with pytest.raises(SurveyError, match="file not found"):
        read_survey(tmp_path / "nope.csv")


def test_parquet_nan_is_reported_by_row(tmp_path, sim):
    df = sim.survey.to_frame()
    x = df["x"].to_numpy().copy()
    x[17] = np.nan
    p = tmp_path / "nan.parquet"
    df.with_columns(x=x).write_parquet(p)
    with pytest.raises(SurveyError, match="NaN") as ei:
        read_survey(p)
    assert ei.value.row == 17 and "row 18" in str(ei.value)
