"""The QC limits by one name (usblcal.verify.limits): ``--limit NAME=VALUE``, a job file's
``[limits]``, ``usblcal limits``, and the deprecated per-limit options."""

import dataclasses
import json
import re

import pytest

from usblcal.cli import main
from usblcal.verify import CalibrationThresholds, FormThresholds, SanityThresholds, VerifyThresholds
from usblcal.verify.limits import GROUPS, limit, limits, parse_limit


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    d = tmp_path_factory.mktemp("limits")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "3", "--quiet"]) == 0
    truth = json.loads((d / "s.truth.json").read_text())
    tp, la = (",".join(map(str, truth[k])) for k in ("transponder_n", "lever_arm_b"))
    return d, [str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}"]


def _qc(result: dict, check: str) -> dict:
    return next(c for c in result["verdict"]["qc"] if c["check"] == check)


# ------------------------------------------------------------------ the library's list
def test_every_threshold_is_a_limit_once_with_its_default_and_unit():
    classes = {"calibration": CalibrationThresholds, "verify": VerifyThresholds, "sanity": SanityThresholds,
               "fixes_form": FormThresholds}
    assert GROUPS == classes
    want = [(g, f.name, f.default) for g, cls in classes.items() for f in dataclasses.fields(cls)]
    got = [(lim.group, lim.name, lim.default) for lim in limits()]
    assert got == want and len({n for _, n, _ in got}) == len(got) == 39
    assert limit("residual_sd_m").unit == "m" and limit("spin_radius_pct").unit == "%"
    assert limit("transit_max_speed_kn").unit == "kn" and limit("form_max_fixes").unit == ""
    assert [lim.group for lim in limits(["verify"])] == ["verify"] * len(dataclasses.fields(VerifyThresholds))


def test_a_limit_value_is_checked_against_its_range():
    assert parse_limit("residual_sd_m=0.8") == ("residual_sd_m", 0.8)
    assert parse_limit(" form_max_fixes = 500 ") == ("form_max_fixes", 500)
    assert parse_limit("reference=known") == ("reference", "known")
    for text, why in [("residual_sd_m=0", "must be in (0, 1000] m"), ("residual_sd_m=x", "takes a number"),
                      ("form_max_fixes=2.5", "takes a whole number"), ("reference=median", "one of mean, known"),
                      ("residual_sd_m", "expected NAME=VALUE"), ("residual_sd=1", "did you mean residual_sd_m")]:
        with pytest.raises(ValueError, match=re.escape(why)):
            parse_limit(text)
    with pytest.raises(ValueError, match="not a limit here"):
        parse_limit("residual_sd_m=1", ["verify"])


# ------------------------------------------------------------------ usblcal limits
def test_usblcal_limits_lists_each_limit_with_default_unit_and_meaning(capsys):
    assert main(["limits"]) == 0
    rows = {ln.split()[0]: ln.split(None, 3) for ln in capsys.readouterr().out.splitlines()
            if ln.startswith("  ") and not ln.split()[0] == "name"}
    assert set(rows) == {lim.name for lim in limits()}
    assert rows["residual_sd_m"][1:3] == ["0.5", "m"] and rows["spin_share_pct"][1:3] == ["95", "%"]
    assert rows["scale_min"][1:3] == ["0.95", "-"] and rows["scale_min"][3] == limit("scale_min").meaning


def test_usblcal_limits_json_is_the_same_list(capsys, tmp_path):
    assert main(["limits", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["limits"]
    assert [(d["name"], d["default"], d["unit"]) for d in listed] == [(x.name, x.default, x.unit) for x in limits()]
    by_name = {d["name"]: d for d in listed}
    assert by_name["residual_sd_m"]["commands"] == ["calibrate", "report"]
    assert by_name["spin_radius_pct"]["commands"] == ["calibrate", "verify", "report"]
    assert by_name["range_factor"]["commands"] == ["calibrate"]
    assert main(["limits", "--json", str(tmp_path / "limits.json")]) == 0
    assert json.loads((tmp_path / "limits.json").read_text())["limits"] == listed


# ------------------------------------------------------------------ --limit on a run
def test_limit_sets_the_qc_limit_of_calibrate(survey, capsys):
    d, base = survey
    assert main(["calibrate", *base, "--json", str(d / "default.json"), "--quiet"]) == 0
    assert main(["calibrate", *base, "--limit", "residual_sd_m=0.001", "--limit", "residual_sd_pct=0",
                 "--json", str(d / "tight.json"), "--quiet"]) == 0
    default, tight = (json.loads((d / f).read_text()) for f in ("default.json", "tight.json"))
    assert _qc(default, "calibration: residual SD")["passed"]
    row = _qc(tight, "calibration: residual SD")
    assert not row["passed"] and row["threshold"] == pytest.approx(0.001)
    assert tight["thresholds"]["calibration"]["residual_sd_m"] == 0.001
    assert tight["thresholds"]["set_by"]["calibration.residual_sd_m"] == "the command line"
    assert "deprecated" not in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["--limit", "residual_sd=1"], ["argument --limit", "unknown limit 'residual_sd'", "residual_sd_m",
                                    "residual_sd_pct", "usblcal limits"]),
    (["--limit", "residual_sd_m=-2"], ["argument --limit", "residual_sd_m must be in (0, 1000] m"]),
    (["--limit", "spin_radius_pct"], ["argument --limit", "expected NAME=VALUE"]),
])
def test_a_bad_limit_is_a_usage_error_naming_the_option(survey, capsys, argv, words):
    _, base = survey
    with pytest.raises(SystemExit) as e:
        main(["calibrate", *base, *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err
    assert "Traceback" not in err


def test_a_limit_of_another_command_is_a_usage_error(survey, capsys):
    d, _ = survey
    with pytest.raises(SystemExit) as e:
        main(["verify", str(d / "s.csv"), "--calibration", "r.json", "--limit", "residual_sd_m=1"])
    assert e.value.code == 2
    assert "residual_sd_m is not a limit here (this command's limits: spin_share_pct" in capsys.readouterr().err


def test_a_limit_given_twice_with_two_values_is_a_usage_error(survey, capsys):
    _, base = survey
    assert main(["calibrate", *base, "--limit", "residual_sd_m=1", "--limit", "residual_sd_m=2"]) == 2
    assert "--limit residual_sd_m is given twice (1.0 and 2.0)" in capsys.readouterr().err


# ------------------------------------------------------------------ the job file's [limits]
def test_the_job_files_limits_table_applies_under_the_command_line(survey, tmp_path, capsys):
    d, base = survey
    job = tmp_path / "job.toml"
    job.write_text("[limits]\nresidual_sd_m = 0.002\nmisalignment_deg = 0.5\nspin_radius_pct = 1.5\n")
    assert main(["calibrate", *base, "--config", str(job), "--limit", "misalignment_deg=7",
                 "--json", str(tmp_path / "r.json")]) == 0
    assert "settings from the job file" in capsys.readouterr().out
    r = json.loads((tmp_path / "r.json").read_text())
    th, set_by = r["thresholds"], r["thresholds"]["set_by"]
    assert th["calibration"]["residual_sd_m"] == 0.002 and th["calibration"]["misalignment_deg"] == 7.0
    assert th["verify"]["spin_radius_pct"] == 1.5
    assert set_by["calibration.residual_sd_m"] == "the job file"
    assert set_by["calibration.misalignment_deg"] == "the command line"
    assert set_by["verify.spin_radius_pct"] == "the job file"
    # the same job file on verify: its calibration limits are not verify's, and are left out
    assert main(["verify", str(d / "s.csv"), "--calibration", str(tmp_path / "r.json"), "--config", str(job),
                 "--json", str(tmp_path / "v.json")]) in (0, 1)
    assert json.loads((tmp_path / "v.json").read_text())["thresholds"]["spin_radius_pct"] == 1.5


@pytest.mark.parametrize("table, words", [
    ("[limits]\nresidual_sd = 0.5\n", ["[limits]", "unknown limit 'residual_sd'", "residual_sd_m"]),
    ("[limits]\nresidual_sd_m = -1\n", ["[limits] residual_sd_m", "must be in (0, 1000] m"]),
    ("[limits]\nresidual_sd_m = true\n", ["[limits] residual_sd_m", "this setting takes a value"]),
    ("limits = 3\n", ["'limits' must be a table"]),
])
def test_a_bad_limits_table_names_the_file_the_table_and_the_key(survey, tmp_path, capsys, table, words):
    _, base = survey
    job = tmp_path / "bad.toml"
    job.write_text(table)
    assert main(["calibrate", *base, "--config", str(job)]) == 2
    err = capsys.readouterr().err
    assert str(job) in err and all(w in err for w in words), err


# ------------------------------------------------------------------ the old options
def test_a_limits_own_option_still_works_and_says_it_is_deprecated(survey, capsys):
    d, base = survey
    assert main(["calibrate", *base, "--residual-sd-m", "0.001", "--residual-sd-pct", "0",
                 "--json", str(d / "old.json"), "--quiet"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "deprecated" in ln]
    assert err == ["usblcal: --residual-sd-m is deprecated: use --limit residual_sd_m=VALUE",
                   "usblcal: --residual-sd-pct is deprecated: use --limit residual_sd_pct=VALUE"]
    old = json.loads((d / "old.json").read_text())
    assert old["thresholds"]["calibration"]["residual_sd_m"] == 0.001
    assert not _qc(old, "calibration: residual SD")["passed"]
    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    assert "--residual-sd-m" not in capsys.readouterr().out
