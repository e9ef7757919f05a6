"""The modules the commands share (cli/_errors.py, cli/_results.py, cli/_survey.py): one
error type, one reader of a result JSON and its calibration, one reader of a survey."""

import argparse
import json
import re

import pytest

from usblcal.cli import UsageError, main
from usblcal.cli._errors import UsageError as SharedUsageError
from usblcal.cli._results import calibration_of, load_result


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    d = tmp_path_factory.mktemp("shared")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "2", "--quiet"]) == 0
    truth = json.loads((d / "s.truth.json").read_text())
    tp, la = (",".join(map(str, truth[k])) for k in ("transponder_n", "lever_arm_b"))
    assert main(["calibrate", str(d / "s.csv"), f"--transponder={tp}", f"--lever-arm={la}", "--json",
                 str(d / "r.json"), "--quiet"]) == 0
    return d, truth


def test_the_usage_error_is_one_class():
    assert UsageError is SharedUsageError


def test_a_usage_error_is_one_line_and_exit_status_2(capsys):
    # the --transponder-id check raises UsageError from the shared code: main prints it, one line
    assert main(["calibrate", "x.csv", "--transponder=0,0,-100", "--lever-arm=0,0,0", "--transponder-id", "T1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("usblcal calibrate: error: --transponder-id goes with")


def test_load_result_refuses_what_is_no_result_naming_the_file(tmp_path):
    p = tmp_path / "not-a-result.json"
    p.write_text('{"hello": 1}')
    with pytest.raises(ValueError, match="not-a-result.json"):
        load_result(p)


def test_calibration_of_takes_the_results_geometry_and_the_overrides(result, capsys):
    d, truth = result
    given = argparse.Namespace(calibration=str(d / "r.json"), transponder=None, lever_arm=None)
    cal = calibration_of(given)
    assert cal.transponder_n == pytest.approx(truth["transponder_n"])
    assert cal.misalignment_deg[0] == pytest.approx(truth["alpha_deg"], abs=0.05)
    moved = argparse.Namespace(calibration=str(d / "r.json"), transponder=(1.0, 2.0, -90.0), lever_arm=None)
    assert calibration_of(moved).transponder_n == (1.0, 2.0, -90.0)
    assert "--transponder 1,2,-90 replaces the result's" in capsys.readouterr().out
    with pytest.raises(UsageError, match="no transponder position"):
        calibration_of(argparse.Namespace(calibration=None, angles=(0.0, 0.0, 0.0), transponder=None,
                                          lever_arm=None))


@pytest.mark.parametrize("text, why", [
    ("roll", "'roll' is not NAME=VALUE: expected NAME=DEG"), ("roll=x", "roll='x' is not a number"),
    ("roll=1,Roll=2", "roll is given twice"), ("roll=400", "roll must be between -360 and 360 deg"),
    ("", "must be NAME=VALUE items separated by commas"),
])
def test_one_name_value_reader_says_the_same_everywhere(text, why):
    """--current-alignment (report.alignment.parse_alignment), convention-check --entered and
    the simulator's and reader's alignments (_check.named_values) read NAME=DEG alike."""
    from usblcal._check import named_values
    from usblcal.cli.convention_check import entered_values
    from usblcal.report.alignment import parse_alignment
    with pytest.raises(ValueError, match=re.escape(why)):
        parse_alignment(text)
    with pytest.raises(argparse.ArgumentTypeError, match=re.escape(why)):
        entered_values(text)
    with pytest.raises(ValueError, match=re.escape(why)):
        named_values("current alignment (apos)", text, ("heading", "pitch", "roll"))
    assert parse_alignment(" Roll = 1.5 ") == entered_values("roll=1.5") == {"roll": 1.5}


def test_a_limit_is_read_by_the_same_reader(capsys):
    from usblcal.verify.limits import parse_limit
    with pytest.raises(ValueError, match=re.escape("'residual_sd_m' is not NAME=VALUE: expected NAME=VALUE")):
        parse_limit("residual_sd_m")
    assert parse_limit("Residual_SD_M = 0.7") == ("residual_sd_m", 0.7)
