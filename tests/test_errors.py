"""Each reader raises the error named for what it reads, all under one base (docs/api.md, "Errors").

A ping table raises PingTableError, a profile table ProfileTableError (a ProfileError), a
windows table WindowsTableError, raw logs that make no survey IngestError, a bad log line
LogError, a result file ResultError; a survey table SurveyError. The table errors are
SurveyErrors for one release (an old ``except SurveyError`` still catches them), every one
is an InputError with the where (path, row, column, file line), and every one is exported
from ``usblcal``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import usblcal
from usblcal import (
    IngestError,
    InputError,
    LogError,
    PingTableError,
    ProfileError,
    ProfileTableError,
    ResultError,
    SurveyError,
    TableError,
    WindowsTableError,
)
from usblcal.align.lines import read_windows
from usblcal.cli import main
from usblcal.read import read_pings, read_survey, read_svp
from usblcal.read.pings import pings_from_frame
from usblcal.read.svp import SoundSpeedProfile, svp_from_frame

SRC = Path(usblcal.__file__).resolve().parent
PING_HEAD = "transponder,time_tx,time_rx,travel_time,easting_tx,northing_tx,height_tx,heading_tx,pitch_tx,roll_tx\n"


def _raised(call) -> InputError:
    with pytest.raises(InputError) as e:
        call()
    return e.value


def test_a_ping_table_raises_a_ping_table_error_with_where(tmp_path):
    p = tmp_path / "pings.csv"
    p.write_text(PING_HEAD + "A,0,2,2.0,1,2,3,0,0,0\nA,5,7,-1.0,1,2,3,0,0,0\n")
    e = _raised(lambda: read_pings(p))
    assert type(e) is PingTableError
    assert isinstance(e, SurveyError) and isinstance(e, TableError) and isinstance(e, ValueError)
    assert (e.path, e.row, e.file_line, e.column) == (str(p), 1, 3, "travel_time")
    assert str(e).startswith(f"{p}, row 2 (file line 3), column 'travel_time': ")


@pytest.mark.parametrize("kind", ["missing", "empty", "directory", "binary"])
def test_every_way_a_ping_table_fails_to_open_is_a_ping_table_error(tmp_path, kind):
    target = tmp_path / "pings.csv"
    if kind == "empty":
        target.write_text("")
    elif kind == "directory":
        target = tmp_path
    elif kind == "binary":
        target.write_bytes(b"\x1f\x8b\x08\x00" + bytes(range(256)))
    e = _raised(lambda: read_pings(target))
    assert type(e) is PingTableError and e.path == str(target)


def test_a_ping_frame_in_memory_and_a_partial_receive_pose_are_ping_table_errors(tmp_path):
    import polars as pl
    df = pl.DataFrame({"transponder": ["A"], "time_tx": [0.0], "travel_time": [1.0]})
    e = _raised(lambda: pings_from_frame(df, source="mem"))
    assert type(e) is PingTableError and "missing column" in str(e)
    p = tmp_path / "p.csv"
    p.write_text(PING_HEAD.strip() + ",easting_rx\nA,0,2,2.0,1,2,3,0,0,0,1\n")
    e = _raised(lambda: read_pings(p))
    assert type(e) is PingTableError and e.column == "northing_rx"


def test_a_profile_table_raises_a_profile_error(tmp_path):
    p = tmp_path / "svp.csv"
    p.write_text("depth,speed\n0,1500\n10,abc\n")
    e = _raised(lambda: read_svp(p))
    assert type(e) is ProfileTableError
    assert isinstance(e, ProfileError) and isinstance(e, SurveyError)
    assert (e.row, e.file_line, e.column) == (1, 3, "speed")
    p.write_text("depth,speed\n0,1500\n0,1499\n")          # depths must increase
    e = _raised(lambda: read_svp(p))
    assert type(e) is ProfileTableError and e.column == "depth" and e.row == 1
    import polars as pl
    e = _raised(lambda: svp_from_frame(pl.DataFrame({"depth": [0.0]}), source="cast"))
    assert type(e) is ProfileTableError and "missing column" in str(e)


def test_a_profile_that_cannot_serve_is_a_profile_error_but_not_a_table_error():
    from usblcal.read.svp import MAX_SAMPLES
    with pytest.raises(ProfileError) as e:
        SoundSpeedProfile(np.arange(MAX_SAMPLES + 1.0), np.full(MAX_SAMPLES + 1, 1500.0), source="long.csv")
    assert type(e.value) is ProfileError and isinstance(e.value, InputError)
    assert not isinstance(e.value, SurveyError)        # it never was one: no old catcher changes


def test_a_survey_table_raises_a_survey_error_and_not_another_tables(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("time,line\n")
    e = _raised(lambda: read_survey(p))
    assert type(e) is SurveyError and e.path == str(p)


def test_a_windows_table_raises_a_windows_table_error(tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("line,start,end\nL1,10,20\nL2,40,30\n")
    e = _raised(lambda: read_windows(p))
    assert type(e) is WindowsTableError and isinstance(e, SurveyError)
    assert (e.row, e.file_line, e.column) == (1, 3, "end")
    p.write_text("line,start,end\nL1,10,2020-01-01T00:00:00Z\n")
    e = _raised(lambda: read_windows(p))
    assert type(e) is WindowsTableError and e.column == "end"
    e = _raised(lambda: read_windows(tmp_path / "none.csv"))
    assert type(e) is WindowsTableError and "file not found" in str(e)


def test_logs_that_make_no_survey_raise_an_ingest_error(tmp_path):
    from ingest_sim import simulate_logs

    from usblcal.align import IngestConfig, ProjectionSpec, ingest
    from usblcal.read.telegrams import ReadSettings
    paths, _ = simulate_logs(tmp_path, half_length=100.0)
    cfg = IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0), read=ReadSettings(layout="navipac"),
                       projection=ProjectionSpec("epsg", epsg=3826))
    e = _raised(lambda: ingest(paths[:2], cfg))               # the logs hold no USBL fix
    assert type(e) is IngestError and isinstance(e, SurveyError) and "no USBL fixes" in str(e)


def test_a_bad_log_line_is_a_log_error_with_its_line(tmp_path):
    from usblcal.read.telegrams import ReadSettings, read_logs
    p = tmp_path / "a.log"
    p.write_bytes(b"\x1f\x8b\x08\x00rest")                      # gzip bytes
    e = _raised(lambda: read_logs(p, ReadSettings(policy="raise")))
    assert type(e) is LogError and e.path == str(p) and str(e).startswith(f"{p}: ")
    e = LogError("a field is missing", path="x.log", lineno=7, reason="missing_field", text="$GPGGA")
    assert (e.lineno, e.file_line, e.row, e.column) == (7, 7, None, None)
    assert str(e) == "x.log, line 7: a field is missing [missing_field]: '$GPGGA'"
    assert not isinstance(e, SurveyError)


def test_a_bad_result_file_is_a_result_error_naming_the_file_and_key(tmp_path):
    from usblcal._result import check_result, parse_json
    e = _raised(lambda: parse_json(b"{not json", source="r.json"))
    assert type(e) is ResultError and e.path == "r.json" and str(e).startswith("r.json: not a JSON file")
    e = _raised(lambda: check_result({"result_version": "two"}, source="r.json"))
    assert type(e) is ResultError and e.path == "r.json" and e.key == "result_version"
    assert str(e).startswith("r.json: result_version ")


def test_the_command_line_reports_a_bad_ping_table_without_a_traceback(tmp_path, capsys):
    p = tmp_path / "pings.csv"
    p.write_text(PING_HEAD + "A,0,2,2.0,1,2,3,0,0,0\nA,5,7,-1.0,1,2,3,0,0,0\n")
    assert main(["boxin", str(p), "--lever-arm", "0,0,0", "--model", "constant", "--sound-speed", "1500"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"{p}, row 2 (file line 3), column 'travel_time'" in err


def _public_classes() -> dict[str, str]:
    """Every public class defined in src/usblcal but the command line's: name -> module."""
    found: dict[str, str] = {}
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC.parent).with_suffix("")
        if "cli" in rel.parts:
            continue
        module = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                found[node.name] = module
    return found


def _exceptions() -> dict[str, type]:
    import importlib
    classes = {name: getattr(importlib.import_module(mod), name) for name, mod in _public_classes().items()}
    return {name: c for name, c in classes.items() if issubclass(c, BaseException) and not issubclass(c, Warning)}


def test_a_class_named_error_is_an_exception():
    """A name says what it is: a class called ...Error is an exception (a description of a
    systematic error is a SystematicEffect)."""
    import importlib
    for name, mod in _public_classes().items():
        if name.endswith("Error"):
            assert issubclass(getattr(importlib.import_module(mod), name), Exception), f"{mod}.{name}"


def test_every_public_exception_is_exported_from_usblcal():
    found = _exceptions()
    assert {"SurveyError", "PingTableError", "ProfileTableError", "LogError", "ResultError"} <= set(found)
    found.pop("ParquetProblem")             # read/_parquet's, always turned into the table's TableError
    missing = sorted(n for n in found if n not in usblcal.__all__)
    assert not missing, f"not exported from usblcal: {missing}"
    for name, cls in found.items():
        assert getattr(usblcal, name) is cls, name


def test_the_errors_are_exported_from_their_room_and_from_usblcal_errors_too():
    import usblcal.align as a
    import usblcal.errors as errors
    import usblcal.read as r
    for room, names in ((r, ("TableError", "SurveyError", "PingTableError", "ProfileError", "ProfileTableError",
                              "LogError")), (a, ("IngestError", "WindowsTableError"))):
        for name in names:
            assert getattr(room, name) is getattr(usblcal, name) and name in room.__all__
    assert set(errors.__all__) == set(_exceptions()) - {"ParquetProblem"}
    for name in errors.__all__:
        assert getattr(errors, name) is getattr(usblcal, name)


def test_every_json_input_that_cannot_be_used_is_a_result_error(tmp_path):
    """A result, a box-in result and a conventions file: each refusal names the file."""
    import json

    from usblcal.calibration import Calibration
    from usblcal.estimate.boxin import load_boxin_transponder
    from usblcal.report.conventions import read_conventions
    p = tmp_path / "b.json"
    for doc, words in (({"method": "lsq"}, "not a usblcal box-in result"),
                       ({"method": "boxin", "transponders": [{"id": "A", "transponder_n": ["x"]}]},
                        "transponder 'A' has no numeric transponder_n")):
        p.write_text(json.dumps(doc))
        e = _raised(lambda: load_boxin_transponder(p))
        assert type(e) is ResultError and e.path == str(p) and str(e).startswith(f"{p}: {words}"), str(e)
    p.write_text("{no json")
    assert type(_raised(lambda: load_boxin_transponder(p))) is ResultError
    c = tmp_path / "c.json"
    c.write_text(json.dumps({"format": "other"}))
    e = _raised(lambda: read_conventions(c))
    assert type(e) is ResultError and e.path == str(c) and "not a usblcal conventions file" in str(e)
    for doc, words in (([1, 2], "not a usblcal result"), ({"convention": "other"}, "written in convention"),
                       ({"alpha_deg": 1.0}, "not a usblcal result (missing")):
        e = _raised(lambda doc=doc: Calibration.from_dict(doc, source="r.json"))
        assert type(e) is ResultError and e.path == "r.json" and str(e).startswith(f"r.json: {words}")
