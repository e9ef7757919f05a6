"""Issue 12, the job file: ``usblcal COMMAND --config job.toml`` (docs/job-file.md).

Every setting of every command can come from the file, checked as on the command line;
the command line overrides it; the job's metadata lands in the result JSON under ``job``;
relative paths are the file's; whatever the file holds that usblcal does not know is
refused, naming the file, the table and the key. The shipped example runs.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest

from usblcal.cli import build_parser, main
from usblcal.cli._config import ConfigError, parse_args, setting_keys

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "job.toml"
TP = "163780.57,2489603.35,-297.09"
LA = "3.5,-2.0,-7.0"
ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """A folder with the example job file and the survey it names."""
    d = tmp_path_factory.mktemp("job")
    assert main(["simulate", "--out", str(d / "survey.csv"), "--seed", "1"]) == 0
    shutil.copy(EXAMPLE, d / "job.toml")
    return d


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_the_example_job_file_repeats_the_run(job, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)                     # paths are the job file's, not the working folder's
    assert main(["calibrate", "--config", str(job / "job.toml")]) == 0
    out = capsys.readouterr().out
    assert "settings from the job file" in out and "transponder_depth, lever_arm" in out
    r = json.loads((job / "result.json").read_text())
    assert r["job"]["vessel"] == "MV Example Surveyor" and r["job"]["date"] == "2010-04-20"
    assert r["job"]["systems"][0] == {"role": "USBL transceiver", "model": "TrackLink 1500HA", "serial": "TL-15-0421"}
    assert r["job"]["systems"][3]["serial"] == "54321" and r["job"]["file"] == str(job / "job.toml")
    assert r["transponder_n"] == [163780.57, 2489603.35, -297.09] and r["lever_arm_b"] == [3.5, -2.0, -7.0]
    assert main(["calibrate", str(job / "survey.csv"), f"--transponder={TP}", f"--lever-arm={LA}", "--json",
                 str(tmp_path / "cli.json")]) == 0
    cli = json.loads((tmp_path / "cli.json").read_text())
    assert [r[k] for k in ANGLES] == [cli[k] for k in ANGLES] and cli["job"] == {}
    assert main(["apply", "--config", str(job / "job.toml")]) == 0
    assert (job / "positions.csv").read_text().startswith("time,line,easting")
    assert main(["verify", "--config", str(job / "job.toml")]) in (0, 1)
    assert "usblcal verify: " + str(job / "survey.csv") in capsys.readouterr().out


def test_the_command_line_overrides_the_file(job, tmp_path, capsys):
    cfg = job / "job.toml"
    args = parse_args(build_parser(), ["calibrate", "--config", str(cfg), "--lever-arm", "0,0,-7", "--roll-from", "z",
                                       str(tmp_path / "other.csv"), "--transponder", "1,2,-3"])
    assert args.lever_arm == (0.0, 0.0, -7.0) and args.roll_from == "z"
    assert args.survey == str(tmp_path / "other.csv")
    assert args.transponder == (1.0, 2.0, -3.0) and args.transponder_depth is None   # the file's alternative dropped
    assert args.json == str(job / "result.json")                                     # the rest from the file
    args = parse_args(build_parser(), ["calibrate", "--config", str(cfg), "--transponder-from", "b.json"])
    assert args.transponder_depth is None and args.transponder is None and args.transponder_from == "b.json"


def test_a_list_option_on_the_command_line_replaces_the_files(tmp_path):
    cfg = _write(tmp_path / "j.toml", '[verify]\nsurvey = "s.csv"\ncalibration = "r.json"\nspin = ["L1", "L2"]\n'
                                      'transit = [["L3", "L4"], "L5,L6"]\n')
    args = parse_args(build_parser(), ["verify", "--config", str(cfg)])
    assert args.spin == ["L1", "L2"] and args.transit == [("L3", "L4"), ("L5", "L6")]
    args = parse_args(build_parser(), ["verify", "--config", str(cfg), "--spin", "L9"])
    assert args.spin == ["L9"] and args.transit == [("L3", "L4"), ("L5", "L6")]


def test_mappings_switches_and_pairs(tmp_path):
    cfg = _write(tmp_path / "j.toml", '[calibrate]\nsurvey = "/data/s.csv"\ntransponder = [1, 2, -3]\n'
                                      'columns = { heading = "Gyro", "time" = "UTC Time" }\nlevelled = true\n'
                                      'sigma-gnss = [0.02, 0.05]\nmethod = "lsq"\ndelimiter = "semicolon"\n'
                                      'fix_axes = "SFD"\nangle_units = "rad"\n')
    args = parse_args(build_parser(), ["calibrate", "--config", str(cfg)])
    assert args.columns == {"heading": "Gyro", "time": "UTC Time"} and args.levelled is True
    assert args.sigma_gnss == [0.02, 0.05] and args.method == "lsq" and args.delimiter == ";"
    assert args.survey == "/data/s.csv" and args.fix_axes == ("starboard", "forward", "down")
    assert args.angle_units == "rad"


@pytest.mark.parametrize("text, words", [
    ("[calibrate]\nlever_arms = [1, 2, 3]\n", r"\[calibrate\]: unknown key 'lever_arms' \(did you mean 'lever_arm'\?\)"),
    ("[calibrate]\nlever_arm = [1, 2, 3000]\n", r"\[calibrate\] lever_arm: value 3 \(3000\) must be between -1000 and 1000"),
    ("[calibrate]\nlever_arm = [1, 2]\n", r"lever_arm: expected three comma-separated"),
    ("[calibrate]\nroll_from = \"y\"\n", r"roll_from: 'y' is not one of 'x', 'z', 'both'"),
    ("[calibrate]\nlevelled = \"yes\"\n", r"levelled: is a switch: true or false"),
    ("[calibrate]\nmax_iter = true\n", r"max_iter: true/false is for a switch"),
    ("[calibrate]\nmax_iter = 2.5\n", r"max_iter: expected a whole number"),
    ("[calibrate]\ntransponder = [1, 2, -3]\ntransponder_depth = [1, 2, 3]\n", r"exclude each other"),
    ("[calibrate]\nlever_arm = [1, 2, 3]\nlever-arm = [1, 2, 3]\n", r"'lever_arm' and 'lever-arm' are the same"),
    ("[calibrate]\ncolumns = { headng = \"Gyro\" }\n", r"columns: 'headng' is not a column of the survey table"),
    ("[calibrat]\nlever_arm = [1, 2, 3]\n", r"unknown key 'calibrat' \(did you mean 'calibrate'\?\)"),
    ("lever_arm = [1, 2, 3]\n", r"key 'lever_arm' is outside a table"),
    ("[job]\nvesel = \"x\"\n", r"\[job\]: unknown key 'vesel' \(did you mean 'vessel'\?\)"),
    ("[job]\nvessel = \"\"\n", r"\[job\] vessel: is empty"),
    ("[[job.systems]]\nmodel = \"x\"\n", r"systems entry 1: has no 'role'"),
    ("[[job.systems]]\nrole = \"USBL\"\nserail = \"1\"\n", r"unknown key 'serail' \(did you mean 'serial'\?\)"),
    ("[calibrate\n", r"not a valid TOML file"),
    ("[calibrate]\nverbose = true\n", r"unknown key 'verbose'"),
])
def test_what_the_file_holds_wrong_is_named(tmp_path, capsys, text, words):
    cfg = _write(tmp_path / "bad.toml", text)
    with pytest.raises(ConfigError, match=words):
        parse_args(build_parser(), ["calibrate", "s.csv", "--transponder", TP, "--config", str(cfg)])
    assert main(["calibrate", "s.csv", "--transponder", TP, "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_missing_job_file_and_an_abbreviated_option(tmp_path, capsys):
    assert main(["calibrate", "s.csv", "--transponder", TP, "--config", str(tmp_path / "none.toml")]) == 2
    assert "job file not found" in capsys.readouterr().err
    cfg = _write(tmp_path / "j.toml", "[calibrate]\nroll_from = \"z\"\n")
    assert main(["calibrate", "s.csv", "--transponder", TP, "--conf", str(cfg)]) == 2
    assert "the option in full" in capsys.readouterr().err


def test_the_job_file_is_an_input_never_overwritten(job, tmp_path, capsys):
    cfg = tmp_path / "job.toml"
    shutil.copy(job / "job.toml", cfg)
    before = cfg.read_bytes()
    assert main(["calibrate", "--config", str(cfg), str(job / "survey.csv"), "--json", str(cfg)]) == 2
    assert "refusing to write --json" in capsys.readouterr().err and cfg.read_bytes() == before


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(str(value))


def _settings():
    for cmd, sub in build_parser()._subparsers._group_actions[0].choices.items():
        yield pytest.param(cmd, sub, id=cmd)


@pytest.mark.parametrize("cmd, sub", list(_settings()))
def test_every_option_of_every_command_is_a_setting(tmp_path, cmd, sub):
    """Each option with a default, written in the job file as that default, parses to it:
    the file takes every setting, through the option's own checks."""
    keys = setting_keys(sub)
    options = {a.dest for a in sub._actions if a.option_strings and a.dest not in
               ("help", "version", "config", "verbose", "quiet")}
    assert options <= {a.dest for a in keys.values()}, options - {a.dest for a in keys.values()}
    lines = [f"[{cmd}]"]
    want = {}
    for key, a in keys.items():
        if a.default is None or a.default == argparse.SUPPRESS or not a.option_strings:
            continue
        if isinstance(a.default, str) and a.type is not None and getattr(a.type, "__name__", "") == "output_dir":
            continue
        lines.append(f"{key} = {_toml(a.default)}")
        want[a.dest] = a.default
    cfg = _write(tmp_path / "all.toml", "\n".join(lines) + "\n")
    required = {"calibrate": ["s.csv", "--transponder", TP], "apply": ["s.csv", "--transponder", TP, "--angles", "0,0,0"],
                "verify": ["s.csv", "--calibration", "r.json"], "report": ["r.json"], "ingest": ["a.log", "--out", "o.csv"],
                "simulate": ["--out", "o.csv"], "simulate-pings": ["--out", "o.csv", "--svp-out", "v.csv"],
                "boxin": ["p.csv"], "export": ["r.json"], "batch": ["m.csv", "--out", "o"],
                "convention-check": ["--system", "apos", "--zero", "z.csv", "--offset", "o.csv", "--entered", "roll=1",
                                     "--transponder", TP, "--lever-arm", "0,0,0"]}.get(cmd, [])
    args = parse_args(build_parser(), [cmd, *required, "--config", str(cfg)])
    for dest, v in want.items():
        got = getattr(args, dest)
        assert (list(got) if isinstance(got, tuple) else got) == (list(v) if isinstance(v, tuple) else v), dest


# ------------------------------------------------ a setting of one method, the other method run
@pytest.fixture(scope="module")
def sim_survey(tmp_path_factory):
    d = tmp_path_factory.mktemp("methods")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "5", "--quiet"]) == 0
    truth = json.loads((d / "s.truth.json").read_text())
    return d, [str(d / "s.csv"), "--transponder", ",".join(map(str, truth["transponder_n"])),
               "--lever-arm", ",".join(map(str, truth["lever_arm_b"]))]


def test_a_job_files_setting_of_one_method_does_not_block_the_other(sim_survey, tmp_path, capsys):
    """roll_from and tol (the line method's) and sigma_range (the least squares') in one job
    file: each run uses its own method's and says once, on stderr, which it did not use."""
    d, base = sim_survey
    job = _write(tmp_path / "job.toml", '[calibrate]\nroll_from = "both"\ntol = 0.01\nsigma_range = 0.3\n')
    assert main(["calibrate", *base, "--config", str(job), "--method", "lsq", "--json", str(tmp_path / "l.json")]) == 0
    err = capsys.readouterr().err
    assert "note: the job file's roll_from, tol apply to --method line only: not used by this --method lsq run" in err
    assert err.count("note: the job file's") == 1
    lsq = json.loads((tmp_path / "l.json").read_text())
    assert lsq["method"] == "lsq" and lsq["settings"]["sigma_range_m"] == 0.3
    assert main(["calibrate", *base, "--config", str(job), "--json", str(tmp_path / "s.json")]) == 0
    err = capsys.readouterr().err
    assert "note: the job file's sigma_range applies to --method lsq only: not used by this --method line run" in err
    seed = json.loads((tmp_path / "s.json").read_text())
    assert seed["roll_from"] == "both" and seed["tol_deg"] == 0.01
    # the same settings given on the command line for the other method stay a usage error
    assert main(["calibrate", *base, "--method", "lsq", "--roll-from", "both"]) == 2
    assert "--roll-from: only for --method line (this run is --method lsq)" in capsys.readouterr().err
    assert main(["calibrate", *base, "--config", str(job), "--sigma-angle", "0.3"]) == 2
    assert "--sigma-angle: only for --method lsq" in capsys.readouterr().err
