"""What a run solves has one prefix, --solve-* (calibrate, boxin, plan); the former names
still work for one release, hidden from --help, with one line on stderr."""

import json

import pytest

from usblcal.cli import build_parser, main
from usblcal.cli._config import parse_args
from usblcal.cli._lsq import lsq_options

CAL = ["calibrate", "s.csv", "--transponder", "0,0,-100", "--lever-arm", "0,0,0"]

#: former name -> (command line before it, the new option's dest)
RENAMED = {
    "--range-scale": (CAL + ["--method", "lsq"], "solve_range_scale", "--solve-range-scale"),
    "--latency": (CAL + ["--method", "lsq"], "solve_latency", "--solve-latency"),
    "--turnaround": (["boxin", "p.csv"], "solve_turnaround", "--solve-turnaround"),
    "--scale": (["boxin", "p.csv"], "solve_sound_speed_scale", "--solve-sound-speed-scale"),
}


def _parse(argv):
    return parse_args(build_parser(), argv)


@pytest.mark.parametrize("old", sorted(RENAMED))
def test_the_former_name_sets_the_new_option_and_says_so(old, capsys):
    before, dest, new = RENAMED[old]
    assert getattr(_parse(before), dest) is False
    assert capsys.readouterr().err == ""
    assert getattr(_parse(before + [new]), dest) is True
    assert capsys.readouterr().err == ""
    assert getattr(_parse(before + [old]), dest) is True
    assert capsys.readouterr().err == f"usblcal: {old} is deprecated: use {new}\n"


@pytest.mark.parametrize("cmd, shown, hidden", [
    ("calibrate", ["--solve-range-scale", "--solve-latency", "--solve-lever-arm", "--solve-array-sound-speed",
                   "--solve-turnaround", "--solve-sound-speed-scale", "--fix-transponder"],
     ["--range-scale", "--latency", "--turnaround", "--scale "]),
    ("boxin", ["--solve-turnaround", "--solve-sound-speed-scale", "--solve-lever-arm"], ["--turnaround", "--scale "]),
    ("plan", ["--solve-range-scale", "--solve-latency", "--solve-lever-arm"], ["--range-scale", "--latency"]),
])
def test_help_shows_the_solve_options_only(cmd, shown, hidden, capsys):
    with pytest.raises(SystemExit):
        main([cmd, "--help"])
    out = capsys.readouterr().out
    assert all(o in out for o in shown), [o for o in shown if o not in out]
    assert not [o for o in hidden if o in out]


def test_the_lever_arm_is_solved_with_its_own_switch(capsys):
    plain = lsq_options(_parse(CAL + ["--method", "lsq"]))
    assert plain["solve_lever_arm"] is False and plain["sigma_lever_arm_m"] is None
    solved = lsq_options(_parse(CAL + ["--method", "lsq", "--solve-lever-arm"]))
    assert solved["solve_lever_arm"] is True and "sigma_lever_arm_m" not in solved       # the library's prior, 0.1 m
    prior = lsq_options(_parse(CAL + ["--method", "lsq", "--solve-lever-arm", "--lever-arm-sigma", "0.5"]))
    assert prior["solve_lever_arm"] is True and prior["sigma_lever_arm_m"] == 0.5
    assert capsys.readouterr().err == ""
    alone = lsq_options(_parse(CAL + ["--method", "lsq", "--lever-arm-sigma", "0.5"]))     # as before: solved
    assert alone["solve_lever_arm"] is True and alone["sigma_lever_arm_m"] == 0.5
    assert "--lever-arm-sigma without --solve-lever-arm is deprecated" in capsys.readouterr().err


def test_a_solve_option_of_the_other_method_is_named_once(capsys):
    assert main(CAL + ["--solve-latency"]) == 2
    err = capsys.readouterr().err
    assert "--solve-latency: only for --method lsq" in err and "--latency" not in err.replace("--solve-latency", "")


def test_the_job_files_former_key_still_works_and_says_so(tmp_path, capsys):
    job = tmp_path / "job.toml"
    job.write_text("[calibrate]\nmethod = \"lsq\"\nrange_scale = true\n")
    args = _parse(CAL + ["--config", str(job)])
    assert args.solve_range_scale is True
    assert f"usblcal: {job}: [calibrate] range_scale is deprecated: use solve_range_scale" in capsys.readouterr().err
    job.write_text("[calibrate]\nmethod = \"lsq\"\nsolve_range_scale = true\n")
    assert _parse(CAL + ["--config", str(job)]).solve_range_scale is True
    assert capsys.readouterr().err == ""


def test_plan_gives_the_same_bound_by_either_name(tmp_path, capsys):
    for name in ("--solve-range-scale", "--range-scale"):
        assert main(["plan", "--pattern", "seed", "--depth", "300", name, "--json", str(tmp_path / f"{name}.json"),
                     "--quiet"]) == 0
    new, old = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("--solve-range-scale", "--range-scale"))
    assert "range_scale" in new["crb_sigma"]
    assert new["crb_sigma"] == old["crb_sigma"]
