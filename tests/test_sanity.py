"""Sanity checks: each easy mistake of a surveyor is found and said, the correct input
passes silently; the line method calibrates a transceiver mounted the other way round."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usblcal import calibrate
from usblcal.simulate.survey import NOISE_FREE, chen2013_trial, simulate_survey
from usblcal.verify.sanity import check_inputs, check_result, errors


@pytest.fixture(scope="module")
def seed():
    sc = chen2013_trial()
    return sc, simulate_survey(sc, np.random.default_rng(7)).survey


def _codes(findings):
    return {f.code for f in findings}


def test_the_correct_input_passes_silently(seed):
    sc, s = seed
    assert check_inputs(s, sc.transponder_n, sc.lever_arm_b) == []
    run = calibrate(s, sc.transponder_n, sc.lever_arm_b)
    assert check_result(run) == []


def test_fixes_with_z_down(seed):
    sc, s = seed
    down = dataclasses.replace(s, r_t=s.r_t * np.array([1.0, 1.0, -1.0]))
    f = errors(check_inputs(down, sc.transponder_n, sc.lever_arm_b))
    assert _codes(f) == {"fixes-point-up"} and "--fix-axes" in f[0].message
    # and what it would have given: every line "converges" to a roll near 180 deg, the lines disagree or
    # positioning gets worse: the result checks say it is not a calibration
    run = calibrate(down, sc.transponder_n, sc.lever_arm_b)
    assert errors(check_result(run))


def test_transponder_height_given_as_a_depth(seed):
    sc, s = seed
    E, N, U = sc.transponder_n
    f = errors(check_inputs(s, (E, N, -U), sc.lever_arm_b))
    assert _codes(f) == {"transponder-above-antenna"}
    assert "looks like a depth" in f[0].message and f"{U:g}" in f[0].message


def test_angles_in_radians(seed):
    sc, s = seed
    rad = dataclasses.replace(s, heading=np.radians(s.heading), pitch=np.radians(s.pitch), roll=np.radians(s.roll))
    f = check_inputs(rad, sc.transponder_n, sc.lever_arm_b)
    assert "angles-look-like-radians" in _codes(errors(f)) and "--angle-units rad" in errors(f)[0].message
    only_pr = dataclasses.replace(s, pitch=np.radians(s.pitch) * 0.1, roll=np.radians(s.roll) * 0.1)
    w = check_inputs(only_pr, sc.transponder_n, sc.lever_arm_b)
    assert [x.severity for x in w if x.code == "angles-look-like-radians"] == ["warning"]


@pytest.mark.parametrize("factor", [0.3048, 3.2808])        # metres read as feet, and the reverse
def test_ranges_inconsistent_with_the_geometry(seed, factor):
    sc, s = seed
    f = errors(check_inputs(dataclasses.replace(s, r_t=s.r_t * factor), sc.transponder_n, sc.lever_arm_b))
    assert _codes(f) == {"range-mismatch"}
    assert check_inputs(s, sc.transponder_n, sc.lever_arm_b, range_factor=1.01) == []    # settable, still passes
    with pytest.raises(ValueError, match="range_factor"):
        check_inputs(s, sc.transponder_n, sc.lever_arm_b, range_factor=1.0)


def test_lever_arm_not_given_and_heading_reference(seed):
    sc, s = seed
    f = check_inputs(s, sc.transponder_n, sc.lever_arm_b, lever_arm_given=False, convergence_deg=0.32)
    assert _codes(f) == {"lever-arm-not-given", "heading-reference"} and not errors(f)
    assert check_inputs(s, sc.transponder_n, sc.lever_arm_b, convergence_deg=0.32, heading_reference="grid") == []
    assert check_inputs(s, sc.transponder_n, sc.lever_arm_b, convergence_deg=0.01) == []


def test_no_line_converged_is_not_a_calibration(seed):
    sc, s = seed
    run = calibrate(s, sc.transponder_n, sc.lever_arm_b, max_iter=1)
    assert "no-line-converged" in _codes(errors(check_result(run)))


def test_worse_after_is_not_a_calibration(seed):
    sc, s = seed
    run = calibrate(s, sc.transponder_n, sc.lever_arm_b)
    bad = dataclasses.replace(run, after=dataclasses.replace(run.after, drms_m=run.before.drms_m * 2))
    assert "worse-after" in _codes(errors(check_result(bad)))


@pytest.mark.parametrize("mounting", [(179.0, 2.0, 1.0), (-120.0, 3.0, -2.0), (45.0, 1.0, 1.0)])
def test_line_method_finds_any_mounting(mounting):
    """A transceiver turned round: the closed form (SVD) finds the mounting and Chen's (2013)
    iteration the small rest; noise-free recovery to 1e-6 deg, and with noise DRMS after
    comparable to a nominal mounting's, every line converged, and the result says so."""
    sc = chen2013_trial(misalignment_deg=mounting, noise=NOISE_FREE)
    run = calibrate(simulate_survey(sc, np.random.default_rng(0)).survey, sc.transponder_n, sc.lever_arm_b,
                    tol_deg=1e-9, max_iter=200)
    err = (np.subtract(run.calibration.misalignment_deg, mounting) + 180.0) % 360.0 - 180.0
    assert np.abs(err).max() < 1e-6
    sc = chen2013_trial(misalignment_deg=mounting)
    run = calibrate(simulate_survey(sc, np.random.default_rng(1)).survey, sc.transponder_n, sc.lever_arm_b)
    assert all(ln.converged for ln in run.result.lines) and run.after.drms_m < 3.0 < 100.0 < run.before.drms_m
    assert "closed-form estimate" in run.result.warnings[0] and check_result(run) == []


def test_nominal_mounting_keeps_the_line_methods_iteration(seed):
    """Near zero the iteration starts at zero, as in Chen (2013) (Table 2 is reproduced)."""
    sc, s = seed
    run = calibrate(s, sc.transponder_n, sc.lever_arm_b)
    h = run.result.lines[0].history
    assert (h[0]["alpha"], h[0]["beta"], h[0]["gamma"]) == (0.0, 0.0, 0.0)
    assert max(abs(v) for v in run.estimator.closed_form_deg_) < 10.0
    np.testing.assert_allclose(run.estimator.closed_form_deg_, sc.misalignment_deg, atol=0.1)


# ---- the command line: wrong input refused naming the option, a non-calibration exits 3 --------

@pytest.fixture(scope="module")
def files(tmp_path_factory, seed):
    from usblcal.read.survey import write_survey
    sc, s = seed
    d = tmp_path_factory.mktemp("sanity")
    write_survey(s, d / "s.csv")
    write_survey(dataclasses.replace(s, r_t=s.r_t * np.array([1.0, 1.0, -1.0])), d / "zdown.csv")
    T = ",".join(map(str, sc.transponder_n))
    return d, f"--transponder={T}", "--lever-arm=" + ",".join(map(str, sc.lever_arm_b))


def test_cli_refuses_fixes_with_z_down_naming_the_option(files, capsys):
    from usblcal.cli import main
    d, tp, la = files
    assert main(["calibrate", str(d / "zdown.csv"), tp, la]) == 2
    err = capsys.readouterr().err
    assert "[fixes-point-up]" in err and "--fix-axes" in err
    assert main(["calibrate", str(d / "zdown.csv"), tp, la, "--fix-axes", "starboard,forward,down"]) == 0   # read right: accepted


def test_cli_requires_a_lever_arm(files, capsys):
    from usblcal.cli import main
    d, tp, la = files
    assert main(["calibrate", str(d / "s.csv"), tp]) == 2
    assert "--lever-arm 0,0,0" in capsys.readouterr().err
    assert main(["calibrate", str(d / "s.csv"), tp, "--lever-arm", "0,0,0"]) == 0


def test_cli_correct_input_has_no_sanity_output(files, capsys):
    from usblcal.cli import main
    d, tp, la = files
    assert main(["calibrate", str(d / "s.csv"), tp, la]) == 0
    out = capsys.readouterr().out
    assert "NOT A CALIBRATION" not in out and "[fixes-point-up]" not in out


@pytest.mark.slow
def test_cli_not_a_calibration_exits_3_and_says_so_first(files, tmp_path, capsys):
    import json

    from usblcal.cli import main
    d, tp, la = files
    rj, rh = tmp_path / "r.json", tmp_path / "r.html"
    assert main(["calibrate", str(d / "s.csv"), tp, la, "--max-iter", "1", "--json", str(rj), "--report", str(rh)]) == 3
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("NOT A CALIBRATION: [no-line-converged]")
    r = json.loads(rj.read_text())
    assert r["sanity"]["verdict"] == "not a calibration"
    assert {f["code"] for f in r["sanity"]["findings"]} >= {"no-line-converged"}
    html = rh.read_text()
    assert "id=verdict" in html and html.index("NOT A CALIBRATION") < html.index("<h2 id=summary>")


def test_cli_grid_heading_from_true(files, tmp_path, capsys):
    """--crs and --heading-reference: unstated where the convergence matters is a warning;
    'true' turns the headings to grid with the projection's convergence."""
    from usblcal.cli import main
    d, tp, la = files
    assert main(["calibrate", str(d / "s.csv"), tp, la, "--crs", "3826"]) == 0
    assert "[heading-reference]" in capsys.readouterr().out
    assert main(["calibrate", str(d / "s.csv"), tp, la, "--crs", "3826", "--heading-reference", "grid"]) == 0
    assert "[heading-reference]" not in capsys.readouterr().out
    assert main(["calibrate", str(d / "s.csv"), tp, la, "--heading-reference", "true"]) == 2


def test_cli_into_head_exits_0_and_writes_its_json(files, tmp_path):
    """`usblcal calibrate ... | head -1`: the pipe closes after one line; the run ends quietly,
    status 0, and still writes the JSON."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path
    d, tp, la = files
    rj = tmp_path / "r.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parent.parent / "src"),
                                                        os.environ.get("PYTHONPATH", "")])}
    p1 = subprocess.Popen([sys.executable, "-m", "usblcal", "calibrate", str(d / "s.csv"), tp, la, "--history",
                           "--json", str(rj)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    p2 = subprocess.Popen(["head", "-1"], stdin=p1.stdout, stdout=subprocess.PIPE)
    p1.stdout.close()
    first = p2.communicate()[0].decode()
    err = p1.stderr.read().decode()
    p1.stderr.close()                   # (an open pipe left to the garbage collector is a ResourceWarning)
    assert p1.wait() == 0, err
    assert first.startswith("usblcal calibrate:") and "Traceback" not in err and "BrokenPipe" not in err
    assert json.loads(rj.read_text())["method"] == "line-iterative"
