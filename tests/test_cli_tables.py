"""Issue 12 on the command line: tables as systems export them, and the CLI habits.

- an export-shaped survey read with --columns/--delimiter/--decimal-comma/--time-format/
  --angle-units/--fix-axes gives the result JSON of the canonical table;
- apply --out carries the survey's unused columns through;
- the transponder as a depth (--transponder-depth E,N,D) is the same as E,N,-D;
- '-' reads the survey from standard input;
- -v/-q and --version after the command; negative numbers and lists of them as values of
  every numeric option, without '='.
"""

from __future__ import annotations

import io
import json
import math
import sys

import polars as pl
import pytest

from usblcal.cli import build_parser, main
from usblcal.cli._config import parse_args

TP = "163780.57,2489603.35,-297.09"
TD = "163780.57,2489603.35,297.09"
LA = "3.5,-2.0,-7.0"
ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("clitab")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "7"]) == 0
    assert main(["calibrate", str(d / "s.csv"), f"--transponder={TP}", f"--lever-arm={LA}", "--json",
                 str(d / "r.json")]) == 0
    return d


def _result(path) -> dict:
    return json.loads(path.read_text())


def _export(sim, tmp_path) -> tuple:
    """The survey as a decimal-comma spreadsheet export: ';', Title-case names of its own,
    a date and a time of day, radians, z down, a quality column."""
    df = pl.read_csv(sim / "s.csv")
    dt = pl.from_epoch((pl.col("time") * 1e6).round().cast(pl.Int64), time_unit="us")
    out = (df.with_columns(Date=dt.dt.strftime("%d/%m/%Y"), time=dt.dt.strftime("%H:%M:%S%.6f"),
                           z=-pl.col("z"), **{c: pl.col(c) * (math.pi / 180) for c in ("heading", "pitch", "roll")})
           .rename({"time": "Time", "line": "Line", "heading": "Gyro", "z": "Depth"})
           .with_columns(Quality=pl.lit(3)))
    p = tmp_path / "export.csv"
    p.write_text(out.write_csv(separator=";").replace(".", ","))
    opts = ["--columns", "heading=gyro,z=Depth", "--decimal-comma", "--time-format", "%d/%m/%Y %H:%M:%S%.f",
            "--angle-units", "rad", "--fix-axes", "starboard,forward,depth"]
    return p, opts


def test_an_export_gives_the_result_of_the_canonical_table(sim, tmp_path, capsys):
    p, opts = _export(sim, tmp_path)
    capsys.readouterr()
    assert main(["calibrate", str(p), f"--transponder={TP}", f"--lever-arm={LA}", "--json", str(tmp_path / "r.json"),
                 *opts]) == 0
    out = capsys.readouterr().out
    assert "read " + str(p) + ": semicolon-delimited; decimal commas; columns" in out
    assert "heading <- 'Gyro'" in out and "not used: ['Quality']" in out and "radians" in out
    got, ref = _result(tmp_path / "r.json"), _result(sim / "r.json")
    for k in ANGLES:
        assert got[k] == pytest.approx(ref[k], abs=1e-9)
    assert got["positioning"]["after"]["drms_m"] == pytest.approx(ref["positioning"]["after"]["drms_m"], rel=1e-9)
    reading = got["survey_reading"]
    assert reading["source"] == str(p) and reading["delimiter"] == ";" and reading["ignored_columns"] == ["Quality"]
    assert reading["columns"]["time"] == "Time" and reading["columns"]["date"] == "Date"
    assert reading["fix_axes"] == ["starboard", "forward", "depth"] and reading["angle_units"] == "rad"
    assert got["job"] == {}


def test_without_the_settings_the_export_is_refused_naming_what(sim, tmp_path, capsys):
    p, _ = _export(sim, tmp_path)
    assert main(["calibrate", str(p), f"--transponder={TP}"]) == 2
    err = capsys.readouterr().err
    assert "missing column(s) ['heading', 'z']" in err and "Traceback" not in err


def test_apply_carries_the_unused_columns_through(sim, tmp_path, capsys):
    df = pl.read_csv(sim / "s.csv").with_columns(Quality=pl.lit(2), easting_qc=pl.lit("ok"), height_1=pl.lit(1.0))
    df = df.with_columns(pl.col("height").alias("Height"))   # 'height' is used; 'Height' is not: input_ it
    p = tmp_path / "q.csv"
    df.write_csv(p)
    out = tmp_path / "pos.csv"
    assert main(["apply", str(p), f"--transponder={TP}", f"--lever-arm={LA}", "--calibration", str(sim / "r.json"),
                 "--out", str(out)]) == 0
    got = pl.read_csv(out)
    assert got.columns == ["time", "line", "easting", "northing", "height", "Quality", "easting_qc", "height_1",
                           "input_Height"]
    assert got.height == df.height and got["Quality"].to_list() == df["Quality"].to_list()
    capsys.readouterr()
    assert main(["apply", str(p), f"--transponder={TP}", "--calibration", str(sim / "r.json"), "--out", "-"]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith(",Quality,easting_qc,height_1,input_Height")


def test_the_transponder_as_a_depth(sim, tmp_path, capsys):
    assert main(["calibrate", str(sim / "s.csv"), "--transponder-depth", TD, "--lever-arm", LA, "--json",
                 str(tmp_path / "d.json")]) == 0
    assert "at depth 297.09 m below the sea surface" in capsys.readouterr().out
    got, ref = _result(tmp_path / "d.json"), _result(sim / "r.json")
    assert got["transponder_n"] == ref["transponder_n"] and [got[k] for k in ANGLES] == [ref[k] for k in ANGLES]
    args = parse_args(build_parser(), ["calibrate", "s.csv", "--transponder-depth", TD, "--method", "lsq",
                                       "--surface-height", "1.5"])
    from usblcal.cli._args import transponder_from_depth
    transponder_from_depth(args)
    assert args.transponder == pytest.approx((163780.57, 2489603.35, 1.5 - 297.09))
    for cmd in (["apply", str(sim / "s.csv"), "--angles", "0,0,0"], ["verify", str(sim / "s.csv"), "--calibration",
                                                                      str(sim / "r.json")]):
        assert main(cmd + ["--transponder-depth", TD]) in (0, 1)
        capsys.readouterr()


@pytest.mark.parametrize("argv, words", [
    (["--transponder", TP, "--transponder-depth", TD], "not allowed with argument"),
    (["--transponder-depth", "163780.57,2489603.35,-297.09"], "must be"),
    (["--transponder-depth", "163780.57,2489603.35,0"], "must be"),
])
def test_a_bad_transponder_depth_is_refused(sim, capsys, argv, words):
    with pytest.raises(SystemExit) as e:
        main(["calibrate", str(sim / "s.csv"), *argv])
    assert e.value.code == 2 and words in capsys.readouterr().err


class _Stdin:
    def __init__(self, data: bytes, tty: bool = False):
        self.buffer, self._tty = io.BytesIO(data), tty

    def isatty(self) -> bool:
        return self._tty


def test_the_survey_from_standard_input(sim, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdin", _Stdin((sim / "s.csv").read_bytes()))
    assert main(["calibrate", "-", f"--transponder={TP}", f"--lever-arm={LA}", "--json", str(tmp_path / "i.json")]) == 0
    assert "usblcal calibrate: standard input: 1608 fixes" in capsys.readouterr().out
    got, ref = _result(tmp_path / "i.json"), _result(sim / "r.json")
    assert [got[k] for k in ANGLES] == [ref[k] for k in ANGLES] and got["survey_reading"]["source"] == "<stdin>"
    monkeypatch.setattr(sys, "stdin", _Stdin(b"time,x\n1,2\n"))
    assert main(["calibrate", "-", f"--transponder={TP}"]) == 2
    assert "<stdin>, column 'easting': missing column(s)" in capsys.readouterr().err
    monkeypatch.setattr(sys, "stdin", _Stdin(b"", tty=True))
    assert main(["calibrate", "-", f"--transponder={TP}"]) == 2
    assert "standard input is a terminal" in capsys.readouterr().err


def test_quiet_and_verbose_after_the_command(sim, tmp_path, capsys):
    for argv in (["-q", "calibrate"], ["calibrate", "-q"]):
        args = parse_args(build_parser(), argv + [str(sim / "s.csv"), f"--transponder={TP}"])
        assert args.quiet and not args.verbose
    assert parse_args(build_parser(), ["calibrate", str(sim / "s.csv"), f"--transponder={TP}", "-v"]).verbose
    assert main(["calibrate", str(sim / "s.csv"), f"--transponder={TP}", f"--lever-arm={LA}", "-q", "--json", "-"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["alpha_deg"] == _result(sim / "r.json")["alpha_deg"]     # only the data on stdout
    assert "Per-line" not in cap.err and "warning:" in cap.err                           # warnings still shown
    assert main(["calibrate", str(sim / "s.csv"), f"--transponder={TP}", f"--lever-arm={LA}", "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.out == "" and "Per-line" not in cap.err
    with pytest.raises(SystemExit) as e:
        main(["calibrate", str(sim / "s.csv"), f"--transponder={TP}", "-q", "-v"])
    assert e.value.code == 2 and "exclude each other" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", ["calibrate", "apply", "boxin", "plan", "demo"])
def test_version_after_the_command(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([cmd, "--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("usblcal ")


# ---- negative numbers: every numeric option, without '=' --------------------------------------

REQUIRED = {"calibrate": ["calibrate", "s.csv", f"--transponder={TP}"],
            "apply": ["apply", "s.csv", f"--transponder={TP}", "--angles=0,0,0"],
            "verify": ["verify", "s.csv", "--calibration", "r.json"], "report": ["report", "r.json"],
            "ingest": ["ingest", "a.log", "--out", "o.csv"], "simulate": ["simulate", "--out", "o.csv"],
            "simulate-pings": ["simulate-pings", "--out", "o.csv", "--svp-out", "v.csv"], "boxin": ["boxin", "p.csv"]}


def _numeric_options():
    """Every option whose value is a number or a comma-separated list of numbers."""
    from usblcal.read.telegrams.checks import LIMITS
    names = {"number", "integer", "vector3", "_radii", "_lat_lon", *LIMITS}
    for cmd, sub in build_parser()._subparsers._group_actions[0].choices.items():
        for a in sub._actions:
            name = getattr(a.type, "__name__", "")
            if a.option_strings and (name in names or (cmd, name) == ("simulate", "_pair")):
                yield pytest.param(cmd, a, id=f"{cmd}{max(a.option_strings, key=len)}")


def _components(a) -> int:
    """How many numbers the option's value holds (found by trying its type)."""
    for k in (3, 2):
        for v in ("1", "0", "0.5"):
            try:
                a.type(",".join([v] * k))
                return k
            except Exception:
                pass
    return 1


@pytest.mark.parametrize("cmd, action", list(_numeric_options()))
def test_a_negative_value_is_a_value_without_equals(cmd, action, capsys):
    """``--opt -1.5`` / ``--opt -1.5,-2,-3e-1`` is parsed as the option's value: accepted,
    or refused by the option's own check naming it, never 'expected one argument'."""
    opt = max(action.option_strings, key=len)
    n = _components(action)
    whole = getattr(action.type, "__name__", "") == "integer"
    value = ",".join(["-1.5", "-2", "-3e-1"][:n]) if n > 1 else ("-2" if whole else "-1.5e-1")
    nargs = action.nargs if isinstance(action.nargs, int) else 1
    argv = REQUIRED.get(cmd, [cmd]) + [opt] + [value] * nargs
    try:
        args = parse_args(build_parser(), argv)
    except SystemExit as e:
        err = capsys.readouterr().err
        assert e.code == 2
        assert "expected one argument" not in err and "expected 2 arguments" not in err, (argv, err)
        assert opt in err, (argv, err)
        return
    got = getattr(args, action.dest)
    assert got is not None and got != action.default and got != action.const, (argv, got)   # the value was taken


def test_the_quoted_example(capsys):
    args = parse_args(build_parser(), ["calibrate", "s.csv", "--transponder", TP, "--lever-arm", "-3.5,2,-7"])
    assert args.lever_arm == (-3.5, 2.0, -7.0) and args.transponder == (163780.57, 2489603.35, -297.09)
    args = parse_args(build_parser(), ["simulate", "--out", "o.csv", "--line-extent", "-400,800", "--misalignment",
                                       "-1,-2.5,-.5"])
    assert args.line_extent == (-400.0, 800.0) and args.misalignment == (-1.0, -2.5, -0.5)
    with pytest.raises(SystemExit):                # an unknown option is still an error
        parse_args(build_parser(), ["calibrate", "s.csv", "--transponder", TP, "-x1"])
    assert "unrecognized arguments" in capsys.readouterr().err


def test_a_misspelt_optional_column_is_a_warning_line(sim, tmp_path, capsys):
    p = tmp_path / "h.csv"
    pl.read_csv(sim / "s.csv").rename({"height": "Heigth"}).write_csv(p)
    assert main(["calibrate", str(p), f"--transponder={TP}", f"--lever-arm={LA}"]) == 0
    out = capsys.readouterr().out
    assert "warning: " + str(p) + ": column 'Heigth' is not used, and height was not found" in out
    assert "--columns height=Heigth" in out
