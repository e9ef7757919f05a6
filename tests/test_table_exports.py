"""Issue 12, tables as systems export them: the same calibration as the canonical table.

A survey table shaped like a real export (mixed-case names, extra columns, semicolons and
decimal commas, tabs, a date and a time of day, a time format, fixes with z down or in
other axes, angles in radians, its own column names) read with the matching settings
gives exactly the survey, and so the calibration, of the canonical table. Each conversion
is made once, at the reader.
"""

import io
import math

import numpy as np
import polars as pl
import pytest

from usblcal.api import calibrate
from usblcal.read import read_pings, read_survey, read_svp
from usblcal.read._table import TableFormat
from usblcal.read.survey import SurveyError, parse_fix_axes, survey_from_frame, write_survey
from usblcal.simulate import chen2013_trial, simulate_survey

T = (163780.57, 2489603.35, -297.09)
LEVER = (3.5, -2.0, -7.0)


@pytest.fixture(scope="module")
def sim():
    return simulate_survey(chen2013_trial(), np.random.default_rng(3))


@pytest.fixture(scope="module")
def frame(sim):
    return sim.survey.to_frame()


@pytest.fixture(scope="module")
def canonical(tmp_path_factory, sim):
    p = write_survey(sim.survey, tmp_path_factory.mktemp("canon") / "survey.csv")
    s = read_survey(p)
    return s, calibrate(s, sim.truth["transponder_n"], sim.truth["lever_arm_b"]).result


def _stamp(df: pl.DataFrame, fmt: str) -> pl.Expr:
    return pl.from_epoch((pl.col("time") * 1e6).round().cast(pl.Int64), time_unit="us").dt.strftime(fmt)


def _same(s, canon, *, time_atol=0.0, angle_atol=0.0):
    ref, res = canon
    assert len(s) == len(ref) and list(s.line) == list(ref.line)
    assert np.allclose(s.time, ref.time, rtol=0, atol=time_atol) if time_atol else np.array_equal(s.time, ref.time)
    for k in ("heading", "pitch", "roll"):
        assert np.allclose(getattr(s, k), getattr(ref, k), rtol=0, atol=angle_atol) if angle_atol else \
            np.array_equal(getattr(s, k), getattr(ref, k)), k
    assert np.array_equal(s.p_n, ref.p_n) and np.array_equal(s.r_t, ref.r_t)


def _same_calibration(s, canon, sim, tol=1e-9):
    res = calibrate(s, sim.truth["transponder_n"], sim.truth["lever_arm_b"]).result
    ref = canon[1]
    for k in ("alpha_deg", "beta_deg", "gamma_deg"):
        assert getattr(res, k) == pytest.approx(getattr(ref, k), abs=tol), k
    assert [ln.line for ln in res.lines] == [ln.line for ln in ref.lines]


# --------------------------------------------------------------------------- the export shapes

def export_mixed_case_and_extra_columns(df):
    """Title-case names, a quality column, a speed and a free-text remark."""
    out = df.rename({c: c.title() for c in df.columns})
    return out.with_columns(Quality=pl.lit(2), SOG_kn=pl.lit(1.5), Remark=pl.lit("ok, good")), {}


def export_semicolons_decimal_commas(df):
    """A spreadsheet in a decimal-comma locale: ';' between fields, ',' in numbers."""
    text = df.write_csv(separator=";", float_precision=None)
    return text.replace(".", ","), {"decimal_comma": True}


def export_tab_separated_upper_case(df):
    return df.rename({c: c.upper() for c in df.columns}).write_csv(separator="\t"), {}


def export_date_and_time_of_day(df):
    """Separate Date and Time columns, ISO date, time of day with milliseconds."""
    out = df.with_columns(Date=_stamp(df, "%Y-%m-%d"), Time=_stamp(df, "%H:%M:%S%.3f")).drop("time")
    return out.select("Date", "Time", *[c for c in out.columns if c not in ("Date", "Time")]), {}


def export_day_first_date_and_time_format(df):
    """dd/mm/yyyy dates in their own column, the format given; ';' delimited."""
    out = df.with_columns(date=_stamp(df, "%d/%m/%Y"), time=_stamp(df, "%H:%M:%S%.6f"))
    return out.write_csv(separator=";"), {"time_format": "%d/%m/%Y %H:%M:%S.%f"}


def export_one_time_column_with_format(df):
    return df.with_columns(time=_stamp(df, "%m/%d/%Y %I:%M:%S%.6f %p")), {"time_format": "%m/%d/%Y %I:%M:%S%.f %p"}


def export_z_down(df):
    """z positive down (a depth below the transceiver)."""
    return df.with_columns(z=-pl.col("z")), {"fix_axes": "starboard,forward,down"}


def export_forward_starboard_down(df):
    """x forward, y starboard, z down (the marine forward-right-down body axes)."""
    return df.with_columns(x=pl.col("y"), y=pl.col("x"), z=-pl.col("z")), {"fix_axes": "FSD"}


def export_radians(df):
    return df.with_columns([pl.col(c) * (math.pi / 180) for c in ("heading", "pitch", "roll")]), {"angle_units": "rad"}


def export_own_names(df):
    """A navigation package's own names, mapped; a column named like a canonical one unused."""
    names = {"time": "UTC", "line": "Line Name", "easting": "Ship E", "northing": "Ship N", "height": "Ant H",
             "heading": "Gyro", "pitch": "Pitch (deg)", "roll": "Roll (deg)", "x": "Bcn X", "y": "Bcn Y",
             "z": "Bcn Z"}
    out = df.rename(names).with_columns(z=pl.lit(0.0))      # 'z' here is something else: the mapping decides
    return out, {"columns": {k: v.upper() if k == "heading" else v for k, v in names.items()}}


EXPORTS = [export_mixed_case_and_extra_columns, export_semicolons_decimal_commas, export_tab_separated_upper_case,
           export_date_and_time_of_day, export_day_first_date_and_time_format, export_one_time_column_with_format,
           export_z_down, export_forward_starboard_down, export_radians, export_own_names]
TIME_OF_DAY = {export_date_and_time_of_day: 1e-3, export_day_first_date_and_time_format: 1e-6,
               export_one_time_column_with_format: 1e-6}


def _write_export(tmp_path, made, suffix=".csv"):
    data, opts = made
    p = tmp_path / f"export{suffix}"
    if isinstance(data, str):
        p.write_text(data)
    elif suffix == ".parquet":
        data.write_parquet(p)
    else:
        data.write_csv(p)
    return p, opts


@pytest.mark.parametrize("export", EXPORTS, ids=lambda f: f.__name__[len("export_"):])
def test_an_export_gives_the_canonical_survey_and_calibration(tmp_path, frame, canonical, sim, export):
    p, opts = _write_export(tmp_path, export(frame))
    s = read_survey(p, **opts)
    tol = TIME_OF_DAY.get(export, 0.0)
    _same(s, canonical, time_atol=tol, angle_atol=1e-12 if opts.get("angle_units") == "rad" else 0.0)
    _same_calibration(s, canonical, sim)
    if tol:
        assert s.time_is_utc


@pytest.mark.parametrize("export", EXPORTS, ids=lambda f: f.__name__[len("export_"):])
def test_the_settings_make_a_difference(tmp_path, frame, canonical, export):
    """Read without its settings, each export is refused or differs: no test passes by accident."""
    p, opts = _write_export(tmp_path, export(frame))
    if not opts:
        return                          # read by name, case-insensitively, with any delimiter: nothing to give
    try:
        s = read_survey(p)
    except SurveyError:
        return
    ref = canonical[0]
    assert not (np.array_equal(s.r_t, ref.r_t) and np.allclose(s.heading, ref.heading) and
                np.allclose(s.time, ref.time))


def test_exports_as_parquet_and_from_memory(tmp_path, frame, canonical, sim):
    for export in (export_mixed_case_and_extra_columns, export_radians, export_own_names, export_z_down):
        df, opts = export(frame)
        p, _ = _write_export(tmp_path, (df, opts), ".parquet")
        _same(read_survey(p, **opts), canonical, angle_atol=1e-12)
        _same(survey_from_frame(df, **opts), canonical, angle_atol=1e-12)


def test_parquet_date_and_time_columns(tmp_path, frame, canonical):
    dt = pl.from_epoch((pl.col("time") * 1e6).round().cast(pl.Int64), time_unit="us")
    df = frame.with_columns(date=dt.dt.date(), time=dt.dt.time())
    p = tmp_path / "dt.parquet"
    df.write_parquet(p)
    s = read_survey(p)
    assert s.time_is_utc
    assert np.allclose(s.time, canonical[0].time, rtol=0, atol=1e-6)


def test_a_table_from_a_stream(frame, canonical):
    s = read_survey(io.BytesIO(frame.write_csv(separator=";").encode()))
    assert s.source == "<stdin>"
    _same(s, canonical)
    buf = io.BytesIO()
    frame.write_parquet(buf)
    buf.seek(0)
    _same(read_survey(buf), canonical)
    with pytest.raises(SurveyError, match=r"^<stdin>, row 3 \(file line 4\), column 'x'"):
        read_survey(io.BytesIO(frame.head(5).with_columns(x=pl.Series(["1", "2", "x", "4", "5"])).write_csv()
                               .encode()))


# --------------------------------------------------------------------------- what is reported

def test_extra_columns_are_named_and_kept_on_request(tmp_path, frame):
    df, _ = export_mixed_case_and_extra_columns(frame)
    p = tmp_path / "e.csv"
    df.write_csv(p)
    s = read_survey(p)
    info = s.meta["reading"]
    assert info["ignored_columns"] == ["Quality", "SOG_kn", "Remark"]
    assert info["columns"]["time"] == "Time" and info["delimiter"] == "," and info["fix_axes"] == ["starboard",
                                                                                                  "forward", "up"]
    assert "_extra_columns" not in s.meta
    kept = read_survey(p, keep_columns=True).meta["_extra_columns"]
    assert kept.columns == ["Quality", "SOG_kn", "Remark"] and kept.height == len(s)
    assert kept["Remark"][0] == "ok, good"
    assert "_extra_columns" not in read_survey(p, keep_columns=True).subset(np.arange(5)).meta


def test_a_quality_column_is_not_refused_and_a_column_twice_by_case_is(tmp_path, frame):
    p = tmp_path / "q.csv"
    frame.with_columns(quality=pl.lit(1)).write_csv(p)
    assert read_survey(p).meta["reading"]["ignored_columns"] == ["quality"]
    frame.with_columns(Pitch=pl.col("pitch"), PITCH=pl.col("pitch")).drop("pitch").write_csv(p)
    with pytest.raises(SurveyError, match=r"columns \['Pitch', 'PITCH'\] all match 'pitch'"):
        read_survey(p)
    frame.with_columns(PITCH=pl.col("pitch") + 1).write_csv(p)             # the exact name wins
    s = read_survey(p)
    assert np.array_equal(s.pitch, frame["pitch"].to_numpy()) and s.meta["reading"]["ignored_columns"] == ["PITCH"]


@pytest.mark.parametrize("columns, words", [
    ({"headng": "Gyro"}, r"names \['headng'\], which is not a column of the survey table .*'headng' may be 'heading'"),
    ({"heading": "Gyro2"}, r"the column mapping heading='Gyro2': the table has no such column"),
    ({"heading": "Gyro", "pitch": "gyro"}, r"column 'Gyro' is mapped to heading already"),
    ({"heading": ""}, r"missing column\(s\) \['heading'\]"),
])
def test_a_bad_column_mapping_is_named(tmp_path, frame, columns, words):
    p = tmp_path / "m.csv"
    frame.rename({"heading": "Gyro"}).write_csv(p)
    with pytest.raises(SurveyError, match=words) as e:
        read_survey(p, columns=columns)
    assert e.value.path == str(p)


def test_an_empty_mapping_leaves_a_column_unused(tmp_path, frame):
    p = tmp_path / "h.csv"
    frame.with_columns(height=pl.lit(12.0)).write_csv(p)
    s = read_survey(p, columns={"height": ""})
    assert np.all(s.p_n[:, 2] == 0) and s.meta["reading"]["ignored_columns"] == ["height"]


def test_errors_name_the_tables_own_column_and_convert_back(tmp_path, frame):
    p = tmp_path / "r.csv"
    rad = frame.with_columns([pl.col(c) * (math.pi / 180) for c in ("heading", "pitch", "roll")])
    rad.with_columns(pitch=pl.when(pl.int_range(pl.len()) == 4).then(2.0).otherwise(pl.col("pitch"))) \
        .rename({"pitch": "Pitch_rad"}).write_csv(p)
    with pytest.raises(SurveyError, match=r"column 'Pitch_rad': pitch 2.0 rad \(114.59\d+ degrees\) is outside") as e:
        read_survey(p, angle_units="rad", columns={"pitch": "pitch_rad"})
    assert e.value.row == 4 and e.value.column == "Pitch_rad"


def test_times_of_day_need_a_date(tmp_path, frame):
    p = tmp_path / "tod.csv"
    frame.with_columns(time=_stamp(frame, "%H:%M:%S%.3f")).write_csv(p)
    with pytest.raises(SurveyError, match=r"is a time of day without a date: give the date column"):
        read_survey(p)
    with pytest.raises(ValueError, match="holds no date"):
        read_survey(p, time_format="%H:%M:%S%.f")
    frame.with_columns(date=_stamp(frame, "%d/%m/%Y"), time=_stamp(frame, "%H:%M:%S")).write_csv(p)
    with pytest.raises(SurveyError, match=r"date and time '20/04/2010 04:00:00' do not match the format "
                                          r"'%Y-%m-%d %H:%M:%S%.f'.*give the time format"):
        read_survey(p)
    with pytest.raises(SurveyError, match=r"time '.*' does not match the time format '%Y/%m/%d %H:%M'"):
        frame.with_columns(time=_stamp(frame, "%Y-%m-%d %H:%M")).write_csv(p)
        read_survey(p, time_format="%Y/%m/%d %H:%M")


def test_a_time_format_with_an_offset_is_converted_to_utc(tmp_path, frame, canonical):
    p = tmp_path / "tz.csv"
    local = pl.from_epoch((pl.col("time") * 1e6).round().cast(pl.Int64), time_unit="us").dt.replace_time_zone(
        "UTC").dt.convert_time_zone("Asia/Singapore").dt.strftime("%d.%m.%Y %H:%M:%S%.6f %z")
    frame.with_columns(time=local).write_csv(p)
    s = read_survey(p, time_format="%d.%m.%Y %H:%M:%S%.f %z")
    assert np.allclose(s.time, canonical[0].time, rtol=0, atol=1e-6)


def test_an_ambiguous_delimiter_is_not_guessed(tmp_path):
    p = tmp_path / "amb.csv"
    p.write_text("a;b,c\n1;2,3\n")
    with pytest.raises(SurveyError, match="cannot tell the delimiter"):
        read_survey(p)


def test_decimal_commas_need_another_delimiter(tmp_path, frame):
    p = tmp_path / "c.csv"
    frame.write_csv(p)
    with pytest.raises(SurveyError, match="comma-delimited"):
        read_survey(p, decimal_comma=True)
    with pytest.raises(ValueError, match="other than the comma"):
        TableFormat(delimiter=",", decimal_comma=True)
    text = frame.write_csv(separator=";").replace(".", ",")
    with pytest.raises(SurveyError, match=r"a decimal comma\?"):
        read_survey(io.BytesIO(text.encode()))


@pytest.mark.parametrize("axes, want", [
    (None, ("starboard", "forward", "up")), ("SFD", ("starboard", "forward", "down")),
    ("starboard, forward, depth", ("starboard", "forward", "depth")), (["forward", "port", "up"], ("forward", "port", "up")),
    ("fsd", ("forward", "starboard", "down")),
])
def test_fix_axes_are_parsed(axes, want):
    assert parse_fix_axes(axes) == want


@pytest.mark.parametrize("axes", ["SSD", "starboard,forward", "x,y,z", "SFQ", "up,down,forward", 3])
def test_bad_fix_axes_are_refused(axes):
    with pytest.raises(ValueError, match="fix_axes"):
        parse_fix_axes(axes)


def test_every_fix_axes_permutation_is_undone(frame, canonical):
    ref = canonical[0]
    dirs = {0: ("starboard", "port"), 1: ("forward", "aft"), 2: ("up", "down")}
    import itertools
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            names = [dirs[a][0 if s > 0 else 1] for a, s in zip(perm, signs)]
            cols = {k: pl.col("xyz"[a]) * s for k, a, s in zip("xyz", perm, signs)}
            s = survey_from_frame(frame.with_columns(**cols), fix_axes=names)
            assert np.array_equal(s.r_t, ref.r_t), names


def test_ping_and_profile_tables_read_as_exported(tmp_path):
    pings = ("Transponder;Time_TX;Travel_Time;E_tx;N_tx;H_tx;Gyro;Pitch_tx;Roll_tx;Quality\n"
             "A;0,5;1,2;10;20;3;1,5707963;0,01;-0,02;9\nA;1,5;1,3;11;21;3;1,5707963;0,01;-0,02;9\n")
    p = tmp_path / "p.csv"
    p.write_text(pings)
    pg = read_pings(p, decimal_comma=True, angle_units="rad",
                    columns={"easting_tx": "E_tx", "northing_tx": "N_tx", "height_tx": "H_tx", "heading_tx": "gyro"})
    assert np.allclose(pg.attitude_tx[:, 0], 89.99999979, atol=1e-6) and np.allclose(pg.time_tx, [0.5, 1.5])
    assert pg.meta["reading"]["ignored_columns"] == ["Quality"]
    q = tmp_path / "svp.txt"
    q.write_text("Depth (m)\tSound Velocity (m/s)\tTemp\n0\t1530.1\t20\n50\t1528.5\t19\n")
    svp = read_svp(q, columns={"depth": "depth (m)", "speed": "Sound Velocity (m/s)"})
    assert np.allclose(svp.speed_mps, [1530.1, 1528.5]) and svp.meta["reading"]["ignored_columns"] == ["Temp"]


def test_a_misspelt_optional_column_is_warned_never_dropped_silently(tmp_path, frame):
    import warnings
    from usblcal.read._table import ColumnWarning
    p = tmp_path / "h.csv"
    frame.rename({"height": "Heigth"}).write_csv(p)
    with pytest.warns(ColumnWarning, match=r"column 'Heigth' is not used, and height was not found"):
        s = read_survey(p)
    assert s.meta["reading"]["near_misses"] == {"Heigth": "height"} and np.all(s.p_n[:, 2] == 0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_survey(p, columns={"height": ""})          # the table says it has none: no warning
        assert np.array_equal(read_survey(p, columns={"height": "heigth"}).p_n[:, 2], frame["height"].to_numpy())
