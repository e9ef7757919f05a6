"""The line method's and the Chen 2013 trial's old names (``seed``): each still works for one
release and says so (a DeprecationWarning in Python, one line on standard error on the command
line); results written by usblcal 0.1.0 (``"method": "seed-iterative"``) still load, verify,
export and report; and no user-visible text uses the project's own words ("the seed's")."""

from __future__ import annotations

import ast
import importlib
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from usblcal.cli import main

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "usblcal"
#: a result of ``usblcal calibrate --json`` written by usblcal 0.1.0 (before the rename) on the
#: survey of ``simulate --seed 3 --noise chen2013 --depth 100``
OLD_RESULT = ROOT / "tests" / "data" / "results" / "line-method-0.1.0.json"
T = "--transponder=163780.57,2489603.35,-100.0"
L = "--lever-arm=3.5,-2.0,-7.0"


# ----------------------------------------------------------------------------- Python names

@pytest.mark.parametrize("module, old, new", [
    ("usblcal", "SeedEstimator", "LineMethodEstimator"),
    ("usblcal", "SeedResult", "LineMethodResult"),
    ("usblcal.estimate", "SeedEstimator", "LineMethodEstimator"),
    ("usblcal.estimate", "SeedResult", "LineMethodResult"),
    ("usblcal.simulate", "seed_trial", "chen2013_trial"),
    ("usblcal.simulate", "seed_lines", "chen2013_lines"),
    ("usblcal.simulate", "SEED_TRANSPONDER_N", "CHEN2013_TRANSPONDER_N"),
    ("usblcal.simulate", "SEED_MISALIGNMENT_DEG", "CHEN2013_MISALIGNMENT_DEG"),
    ("usblcal.simulate", "SEED_D_M", "CHEN2013_D_M"),
    ("usblcal.simulate.survey", "SEED_COURSES_DEG", "CHEN2013_COURSES_DEG"),
    ("usblcal.simulate.survey", "seed_trial", "chen2013_trial"),
    ("usblcal.simulate.patterns", "SEED_DEPTH_M", "CHEN2013_DEPTH_M"),
    ("usblcal.design.plan", "SEED_DEPTH_M", "CHEN2013_DEPTH_M"),
    ("usblcal.report.figures", "write_seed_figures", "write_line_figures"),
])
def test_an_old_python_name_is_the_new_one_with_a_warning(module, old, new):
    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=rf"{re.escape(module)}\.{old} is deprecated: use .*\.{new}$"):
        value = getattr(mod, old)
    assert value is getattr(mod, new)
    assert old not in mod.__all__ and old not in dir(mod)


def test_the_old_module_gives_every_name_of_the_new_one_with_a_warning():
    from usblcal.estimate import line, seed
    for name in line.__all__:
        with pytest.warns(DeprecationWarning, match=rf"usblcal\.estimate\.seed\.{name} is deprecated: "
                                                    rf"use usblcal\.estimate\.line\.{name}$"):
            assert getattr(seed, name) is getattr(line, name)
    with pytest.warns(DeprecationWarning, match="use usblcal.estimate.line.LineMethodEstimator"):
        from usblcal.estimate.seed import SeedEstimator
    assert SeedEstimator is line.LineMethodEstimator
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        seed.nothing  # noqa: B018


def test_calibration_from_seed_result_is_from_line_result_with_a_warning():
    from usblcal import calibrate
    from usblcal.calibration import Calibration
    from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey
    sim = simulate_survey(chen2013_trial(noise=NOISE_FREE), np.random.default_rng(1))
    run = calibrate(sim.survey, sim.truth["transponder_n"], sim.truth["lever_arm_b"])
    with pytest.deprecated_call():
        old = Calibration.from_seed_result(run.result, provenance=run.calibration.provenance)
    new = Calibration.from_line_result(run.result, provenance=run.calibration.provenance)
    assert old.misalignment_deg == new.misalignment_deg and old.method == new.method == "line-iterative"
    np.testing.assert_array_equal(old.covariance, new.covariance)


@pytest.fixture(scope="module")
def trial():
    from usblcal.simulate import chen2013_trial, simulate_survey
    return simulate_survey(chen2013_trial(), np.random.default_rng(7))


def test_method_seed_is_method_line_with_a_warning(trial):
    from usblcal import calibrate
    T_, lever = trial.truth["transponder_n"], trial.truth["lever_arm_b"]
    new = calibrate(trial.survey, T_, lever, method="line")
    with pytest.warns(DeprecationWarning, match=r"^method='seed' is deprecated: use method='line'$") as rec:
        old = calibrate(trial.survey, T_, lever, method="seed")
    assert rec[0].filename == __file__          # the warning points at the caller
    assert new.calibration.method == old.calibration.method == "line-iterative"
    assert old.calibration.misalignment_deg == new.calibration.misalignment_deg
    assert old.to_dict()["method"] == "line-iterative"
    with pytest.raises(ValueError, match=r"method must be one of 'line', 'lsq', got 'lines'"):
        calibrate(trial.survey, T_, lever, method="lines")


def test_the_old_scenario_pattern_and_noise_names_are_chen2013_with_a_warning():
    from usblcal.design.plan import parse_pattern, plan_scenario
    from usblcal.simulate import field_scenario
    with pytest.warns(DeprecationWarning, match=r"pattern='seed' is deprecated: use pattern='chen2013'"):
        old = plan_scenario("seed")
    assert old == plan_scenario("chen2013") and len(old.lines) == 8
    with pytest.warns(DeprecationWarning, match="pattern='seed'"):
        both = plan_scenario("Seed+box:100")
    assert both == plan_scenario("chen2013+box:100")
    with pytest.deprecated_call():
        assert parse_pattern("seed", 297.09) == parse_pattern("chen2013", 297.09)
    with pytest.warns(DeprecationWarning, match=r"noise='seed' is deprecated: use noise='chen2013'"):
        assert field_scenario(noise="seed") == field_scenario(noise="chen2013")
    with pytest.raises(ValueError, match="use chen2013, line:"):
        parse_pattern("seeds", 297.09)


def test_the_study_default_is_the_chen_2013_trial():
    from usblcal.design.plan import plan_scenario
    from usblcal.design.study import VARIATIONS, StudyConfig
    from usblcal.design.systematic import SystematicConfig
    assert VARIATIONS["chen2013"] == [StudyConfig()] and "seed" not in VARIATIONS
    assert StudyConfig().name == "Chen 2013 sea trial"
    assert SystematicConfig(errors=(("gyro_bias", 0.1),)).planned() == plan_scenario("chen2013")


# ----------------------------------------------------------------------------- the command line

def _one_notice(err: str, option: str, old: str, new: str) -> None:
    lines = [ln for ln in err.splitlines() if "deprecated" in ln]
    assert lines == [f"usblcal: {option} {old} is deprecated: use {option} {new}"], err


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    d = tmp_path_factory.mktemp("renamed")
    assert main(["-q", "simulate", "--out", str(d / "s.csv"), "--seed", "3", "--noise", "chen2013",
                 "--depth", "100"]) == 0
    return d / "s.csv"


def test_calibrate_method_seed_works_and_says_so_once(survey, tmp_path, capsys):
    capsys.readouterr()
    assert main(["calibrate", str(survey), T, L, "--method", "seed", "--json", str(tmp_path / "old.json")]) == 0
    _one_notice(capsys.readouterr().err, "--method", "seed", "line")
    assert main(["calibrate", str(survey), T, L, "--json", str(tmp_path / "new.json")]) == 0
    assert "deprecated" not in capsys.readouterr().err
    old, new = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("old", "new"))
    assert old["method"] == new["method"] == "line-iterative"
    assert [old[k] for k in ("alpha_deg", "beta_deg", "gamma_deg")] == [new[k] for k in ("alpha_deg", "beta_deg",
                                                                                         "gamma_deg")]
    # the line method's options are refused with --method lsq in the new words
    assert main(["calibrate", str(survey), T, L, "--method", "lsq", "--roll-from", "z"]) == 2
    assert "--roll-from: only for --method line (this run is --method lsq)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", str(survey), T, L, "--method", "nonsense"])
    err = capsys.readouterr().err
    assert ei.value.code == 2
    assert "invalid choice: 'nonsense'" in err and "line" in err and "seed" not in err


def test_a_job_file_method_seed_works_and_says_so_once(survey, tmp_path, capsys):
    job = tmp_path / "job.toml"
    job.write_text(f'[calibrate]\nsurvey = "{survey}"\ntransponder = "163780.57,2489603.35,-100.0"\n'
                   f'lever_arm = [3.5, -2.0, -7.0]\nmethod = "seed"\njson = "r.json"\n')
    capsys.readouterr()
    assert main(["calibrate", "--config", str(job)]) == 0
    _one_notice(capsys.readouterr().err, "--method", "seed", "line")
    assert json.loads((tmp_path / "r.json").read_text())["method"] == "line-iterative"


def test_a_batch_manifest_method_seed_works_and_says_so_in_the_entrys_log(survey, tmp_path):
    m = tmp_path / "m.csv"
    m.write_text(f'survey,transponder,lever_arm,method\n{survey},"163780.57,2489603.35,-100.0","3.5,-2,-7",seed\n')
    assert main(["-q", "batch", str(m), "--out", str(tmp_path / "out")]) == 0
    summary = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    head, row = summary[0].split(","), summary[1].split(",")
    assert row[head.index("method")] == "line-iterative" and row[head.index("status")] == "calibration"
    (log,) = (tmp_path / "out").glob("*/calibrate.txt")
    _one_notice(log.read_text(), "--method", "seed", "line")


@pytest.mark.parametrize("option", ["--scenario", "--noise"])
def test_simulate_scenario_and_noise_seed_work_and_say_so_once(survey, tmp_path, capsys, option):
    capsys.readouterr()
    out = tmp_path / "old.csv"
    noise = [] if option == "--noise" else ["--noise", "chen2013"]
    assert main(["simulate", "--out", str(out), "--seed", "3", *noise, "--depth", "100", option, "seed"]) == 0
    _one_notice(capsys.readouterr().err, option, "seed", "chen2013")
    assert out.read_bytes() == survey.read_bytes()      # the same survey as the new name gives


def test_plan_pattern_seed_works_and_says_so_once(tmp_path, capsys):
    capsys.readouterr()
    assert main(["plan", "--pattern", "seed+box:150", "--json", str(tmp_path / "old.json")]) == 0
    _one_notice(capsys.readouterr().err, "--pattern", "seed+box:150", "chen2013+box:150")
    assert main(["plan", "--pattern", "chen2013+box:150", "--json", str(tmp_path / "new.json")]) == 0
    assert "deprecated" not in capsys.readouterr().err
    old, new = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("old", "new"))
    assert old["patterns"] == new["patterns"] == ["chen2013+box:150"] and old["crb_sigma"] == new["crb_sigma"]


@pytest.mark.parametrize("command, argv, option, new", [
    ("study", ["--variation", "seed"], "--variation", "chen2013"),
    ("study", ["--systematic", "--pattern", "seed"], "--pattern", "chen2013"),
    ("convention_check", ["--method", "seed"], "--method", "line"),
])
def test_other_old_values_are_read_as_the_new_ones_and_say_so_once(command, argv, option, new, capsys):
    from usblcal.cli import build_parser
    from usblcal.cli._commands import TABLE
    name = TABLE[command][0]
    extra = ["--system", "kongsberg", "--zero", "a.csv", "--offset", "b.csv", "--entered", "heading=1",
             "--transponder=0,0,-100", "--lever-arm=0,0,0"] if command == "convention_check" else []
    capsys.readouterr()
    args = build_parser([command]).parse_args([name, *argv, *extra])
    _one_notice(capsys.readouterr().err, option, "seed", new)
    value = getattr(args, option.lstrip("-").replace("-", "_"))
    assert value == ([new] if isinstance(value, list) else new)


# ----------------------------------------------------------------------------- results of 0.1.0

def test_an_old_result_loads_with_the_new_method_name():
    from usblcal import load_calibration
    assert json.loads(OLD_RESULT.read_text())["method"] == "seed-iterative"
    cal = load_calibration(OLD_RESULT)
    assert cal.method == "line-iterative"
    assert cal.misalignment_deg == pytest.approx((0.9908, 5.6575, 1.9697), abs=0.1)


def test_the_line_method_gives_the_old_results_numbers(survey, tmp_path):
    """The rename changed names, not numbers: today's fit of the same survey is 0.1.0's."""
    assert main(["-q", "calibrate", str(survey), T, L, "--json", str(tmp_path / "r.json")]) == 0
    new, old = json.loads((tmp_path / "r.json").read_text()), json.loads(OLD_RESULT.read_text())
    for k in ("alpha_deg", "beta_deg", "gamma_deg"):
        assert new[k] == pytest.approx(old[k], abs=1e-9), k
    assert [ln["line"] for ln in new["lines"]] == [ln["line"] for ln in old["lines"]]


def test_an_old_result_verifies_exports_applies_and_reports(survey, tmp_path, capsys):
    old = tmp_path / "old.json"
    shutil.copy(OLD_RESULT, old)
    before = old.read_bytes()
    assert main(["export", str(old), "--current-alignment", "heading=0,pitch=0,roll=0", "--current-system",
                 "kongsberg", "--json", str(tmp_path / "export.json")]) == 0
    exported = json.loads((tmp_path / "export.json").read_text())
    assert exported and "seed" not in json.dumps(exported).lower()
    assert main(["verify", str(survey), "--calibration", str(old), T, L, "--json", str(tmp_path / "v.json")]) in (0, 1)
    assert json.loads((tmp_path / "v.json").read_text())
    assert main(["apply", str(survey), "--calibration", str(old), T, L, "--out", str(tmp_path / "a.csv")]) == 0
    assert (tmp_path / "a.csv").stat().st_size > 0
    assert main(["report", str(old), "--survey", str(survey), T, L, "--out", str(tmp_path / "r.html")]) == 0
    html = (tmp_path / "r.html").read_text()
    assert "the line method (Chen 2013)" in html and not _internal(_visible(html))
    assert old.read_bytes() == before           # inputs are never modified
    assert "Traceback" not in capsys.readouterr().err


# ----------------------------------------------------------------------------- the project's own words

#: words that mean something only inside this project: what usblcal called Chen's (2013)
#: line method and sea trial ("the seed's method", "the seed trial"), and "second-hand".
#: "the seed" stays for a random seed ("the seed of the trials").
INTERNAL = re.compile(r"\bseed's\b|\bseed (?:method|estimator|trial|case|lines?)\b|second[- ]hand"
                      r"|\bthe seed\b(?! (?:of (?:the|a|each) (?:trials?|simulation|simulated|random|run)"
                      r"|given|value))",
                      re.IGNORECASE)


def _internal(text: str) -> list[str]:
    return [text[max(0, m.start() - 40):m.end() + 40] for m in INTERNAL.finditer(text)]


def _visible(html: str) -> str:
    html = re.sub(r"<(script|style)\b.*?</\1>", " ", html, flags=re.S | re.I)
    html = re.sub(r'src="data:[^"]*"', "", html)
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))


@pytest.mark.parametrize("text", ["the seed's method", "The Seed's iterative method", "the seed method",
                                  "the seed trial", "IMCA S 017 as quoted second-hand", "as the seed", "the seed lines",
                                  "the seed's Table 4", "seed estimator"])
def test_the_internal_words_check_sees_each_kind(text):
    assert _internal(f"x {text} x"), text


@pytest.mark.parametrize("text", ["random seed (numpy Generator)", "root seed of the trials (default 20130607)",
                                  "seed of the simulated vessel motion", "--seed 1", "the seed of the trials",
                                  "the line method (Chen 2013)", "Chen 2013 sea trial", "SeedSequence(seed)",
                                  "``seed-iterative`` (read as line-iterative)", "--method seed"])
def test_the_internal_words_check_lets_a_random_seed_be(text):
    assert not _internal(text), text


def _string_literals(path: Path) -> list[tuple[int, str]]:
    """The string literals of a module (docstrings too), except the patterns given to
    ``re.compile``: the report's translation of old results' words (report/_markup.py)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "compile":
            skip |= {id(a) for a in ast.walk(node.args[0])} if node.args else set()
    return [(n.lineno, n.value) for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in skip]


def test_no_string_of_the_package_uses_the_projects_own_words():
    found = [f"{p.relative_to(SRC)}:{line}: {hit!r}" for p in sorted(SRC.rglob("*.py"))
             for line, s in _string_literals(p) for hit in _internal(s)]
    assert not found, "\n".join(found)


def test_the_string_check_fails_on_a_reintroduced_phrase(tmp_path):
    mod = tmp_path / "m.py"
    mod.write_text('"""Docs."""\nimport re\nX = re.compile(r"the seed\'s")\n'
                   'def f():\n    raise ValueError(f"{1} lines: the seed\'s method needs lines")\n')
    found = [(ln, s) for ln, s in _string_literals(mod) if _internal(s)]
    assert found == [(5, " lines: the seed's method needs lines")]


def test_no_help_text_uses_the_projects_own_words(capsys):
    from usblcal.cli._commands import TABLE
    texts = {}
    for argv in [["--help"], *([TABLE[m][0], "--help"] for m in TABLE)]:
        with pytest.raises(SystemExit) as ei:
            main(argv)
        assert ei.value.code == 0
        texts[" ".join(argv)] = capsys.readouterr().out
    assert len(texts) == len(TABLE) + 1 and all(texts.values())
    found = {k: _internal(v) for k, v in texts.items() if _internal(v)}
    assert not found, found
    assert "chen2013" in texts["plan --help"] and "{line,lsq}" in texts["calibrate --help"]


def test_the_demo_says_chen_2013_sea_trial_in_its_words(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--no-figures"]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("usblcal demo: Chen 2013 sea trial, simulated")
    assert not _internal(out.out + out.err), _internal(out.out + out.err)
    html = (tmp_path / "demo" / "report.html").read_text()
    assert "Chen 2013 sea trial" in html
    assert not _internal(_visible(html)), _internal(_visible(html))
    for k in ("x", "z", "both"):
        assert json.loads((tmp_path / "demo" / f"result_roll_{k}.json").read_text())["method"] == "line-iterative"
