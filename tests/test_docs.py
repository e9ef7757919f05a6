"""The house a newcomer works in: every public name documented, the version in one place, the
README's test command and CI's the same, and the tests of every module findable from its name
(CONTRIBUTING.md)."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import apiref  # noqa: E402  (docs/_ext/apiref.py: the walk the API reference is built from)

# ------------------------------------------------------------------ docstrings
#: Constants of an ``__all__`` that have no ``#:`` comment yet: this list may only shrink. A new
#: constant needs its ``#:`` comment (docs/_ext/apiref.py renders it); one documented since
#: must leave the list (the test says so).
UNDOCUMENTED_CONSTANTS = {
    "usblcal._check": ["FINITE", "POSITIVE", "NON_NEGATIVE", "FRACTION", "CORRELATION", "ANGLE_DEG",
                       "SIGMA_ANGLE_DEG", "NAV_SIGMA_DEG", "TOL_DEG", "LEVER_ARM_M", "GRID_M", "HEIGHT_M",
                       "POSITION_N", "DEPTH_M", "SOUND_SPEED_MPS", "SOUND_SPEED_TOL_MPS", "SIGMA_M", "NAV_SIGMA_M",
                       "PRIOR_SIGMA_M", "TIME_BIAS_S", "SIGMA_TIME_S", "K_SIGMA", "REJECT_SIGMA", "RATIO",
                       "ITERATIONS", "SEED", "TOL", "FIX_INTERVAL_S", "DISTANCE_M", "DISTANCE_SIGNED_M"],
    "usblcal._io": ["SIDECAR_SUFFIX"],
    "usblcal.align": ["PING_COLUMNS"],
    "usblcal.align.ingest": ["PING_COLUMNS"],
    "usblcal.cli._signals": ["SIGNALS"],
    "usblcal.cli.batch": ["RESULT", "REPORT", "LOG"],
    "usblcal.correct.soundspeed": ["MODELS"],
    "usblcal.design": ["SYSTEMATIC_ERRORS"],
    "usblcal.design.plan": ["CHEN2013_DEPTH_M"],
    "usblcal.design.study": ["ANGLES"],
    "usblcal.design.systematic": ["SYSTEMATIC_ERRORS"],
    "usblcal.estimate": ["ROLL_FROM"],
    "usblcal.estimate.lsq": ["TRANSPONDER_MODES"],
    "usblcal.estimate.line": ["ROLL_FROM"],
    "usblcal.read": ["OPTIONAL_COLUMNS", "REQUIRED_COLUMNS", "SURVEY_COLUMNS"],
    "usblcal.read.pings": ["PING_COLUMNS", "PING_SPECS", "POSE_TX", "POSE_RX"],
    "usblcal.read.survey": ["SURVEY_COLUMNS", "REQUIRED_COLUMNS", "OPTIONAL_COLUMNS", "SURVEY_SPECS"],
    "usblcal.read.svp": ["SVP_COLUMNS", "SVP_SPECS"],
    "usblcal.read.telegrams": ["LAYOUTS", "FRAME_GEODETIC", "FRAME_GRID", "FRAME_LEVELLED", "FRAME_NORTH_UP"],
    "usblcal.read.telegrams.em3000": ["EM3000_RECORD"],
    "usblcal.read.telegrams.layouts": ["LAYOUTS"],
    "usblcal.read.telegrams.rules": ["CHOICE_BYTES", "FLAG_LAYOUT_BAD", "FLAG_HAS_CK", "FLAG_CK_OK", "FLAGS"],
    "usblcal.read.telegrams.tables": ["FRAME_LEVELLED", "FRAME_NORTH_UP", "FRAME_GRID", "FRAME_GEODETIC"],
    "usblcal.report.summary": ["ANGLES"],
    "usblcal.simulate": ["NOISE_FREE", "CHEN2013_D_M", "CHEN2013_MISALIGNMENT_DEG"],
    "usblcal.simulate.survey": ["CHEN2013_MISALIGNMENT_DEG", "CHEN2013_D_M", "NOISE_FREE"],
    "usblcal.simulate.telegrams": ["FAMILIES"],
}


def test_every_function_and_class_of_any_all_has_a_docstring():
    """Every function, class and callable of every ``__all__`` of usblcal (private modules too)
    has a docstring of its own, or a ``#:`` comment where it is bound."""
    missing = [q for q in apiref.undocumented()
               if not apiref.is_data(_resolve(q))]
    assert not missing, f"no docstring: {missing}"


def test_undocumented_constants_only_shrink():
    known = {f"{m}.{n}" for m, names in UNDOCUMENTED_CONSTANTS.items() for n in names}
    now = {q for q in apiref.undocumented() if apiref.is_data(_resolve(q))}
    assert not now - known, f"constants without a '#:' comment: {sorted(now - known)}"
    assert not known - now, f"documented now, remove from UNDOCUMENTED_CONSTANTS: {sorted(known - now)}"


def _resolve(qual: str) -> object:
    module, name = qual.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def test_the_check_sees_a_missing_docstring(monkeypatch):
    """The walk is not blind: a function without a docstring in an ``__all__`` is reported."""
    from usblcal import geometry

    def bare(x):
        return x

    monkeypatch.setattr(geometry, "bare", bare, raising=False)
    monkeypatch.setattr(geometry, "__all__", [*geometry.__all__, "bare"])
    assert "usblcal.geometry.bare" in apiref.undocumented()


def test_the_reference_covers_every_public_name():
    """The generated reference documents (or links) each name of each public module's
    ``__all__``, once each, and every room is a page."""
    plan = apiref.plan()
    assert set(plan) >= {"usblcal.read", "usblcal.estimate", "usblcal.frames", "usblcal.report", "usblcal.api"}
    documented, anywhere = set(), set()
    for sections in plan.values():
        for module, new, seen in sections:
            names = {n for n, _ in new} | {n for n, _ in seen}
            assert names == set(importlib.import_module(module).__all__), module
            for name, obj in new:
                anywhere.add(id(obj))
                if not apiref.is_data(obj):
                    assert id(obj) not in documented, f"{module}.{name} documented twice"
                    documented.add(id(obj))
    import usblcal
    for name in usblcal.__all__:
        if name != "__version__":
            assert id(getattr(usblcal, name)) in anywhere, name


# -------------------------------------------------------------------- version
def test_the_version_is_in_one_place():
    import usblcal
    from usblcal._version import __version__

    py = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in py["project"] and "version" in py["project"]["dynamic"]
    assert py["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "usblcal._version.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", __version__)
    assert usblcal.__version__ == __version__
    assert importlib.metadata.version("usblcal") == __version__, "reinstall: pip install -e ."
    out = subprocess.run([sys.executable, "-m", "usblcal", "--version"], capture_output=True, text=True,
                         cwd=ROOT, check=True)
    assert out.stdout.strip() == f"usblcal {__version__}"
    assert f"## {__version__}" in (ROOT / "CHANGELOG.md").read_text(), "CHANGELOG.md has no section for it"


# ---------------------------------------------------------- one test command
def _readme_test_command() -> str:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```\n(python3 -m venv .*?)\n```", text)
    commands = [b for b in blocks if "pytest" in b]
    assert len(commands) == 1, commands
    return commands[0]


def test_ci_runs_the_readmes_test_command():
    command = _readme_test_command()
    assert command in (ROOT / ".ci" / "run").read_text().splitlines()
    assert "sphinx-build -W --keep-going" in command and "[test,docs]" in command


# ------------------------------------------------ the tests of each module
#: Modules whose tests are not found from the module's name (CONTRIBUTING.md, "Tests"): the
#: test files that exercise each. Every other module ``usblcal.<room>.<name>`` has
#: ``tests/test_<name>*.py`` or ``tests/test_<room>_<name>*.py``.
MODULE_TESTS = {
    "usblcal.read.tide": ["test_diagnostics_sea.py"],
    "usblcal.report.qcfigures": ["test_diagnostics_sea.py", "test_report_figures.py"],
    "usblcal.estimate.fixblock": ["test_lsq.py", "test_lsq_scale.py"],
    "usblcal.read._tablecolumns": ["test_table_exports.py", "test_survey_table.py"],
    "usblcal.read._tableopen": ["test_reliability_tables_bounds.py", "test_reader_plain.py"],
    "usblcal.read._tableplain": ["test_reader_plain.py"],
    "usblcal.read._tablespec": ["test_survey_table.py", "test_reliability_tables.py"],
    "usblcal.read.telegrams.spec": ["test_reliability_ingest.py", "test_ingest_golden.py"],
    "usblcal.report.alignment": ["test_current_alignment.py"],
    "usblcal.report.limits": ["test_report_certificate.py"],
    "usblcal.report.vendors": ["test_export.py", "test_current_alignment.py"],
    "usblcal": ["test_api_surface.py", "test_lazy_imports.py"],
    "usblcal.__main__": ["test_lazy_imports.py"],
    "usblcal._check": ["test_api_surface.py", "test_cli.py"],
    "usblcal._io": ["test_reliability_cli.py", "test_kill.py", "test_batch.py"],
    "usblcal._lazy": ["test_lazy_imports.py"],
    "usblcal._text": ["test_reliability_tables.py", "test_reliability_batch.py"],
    "usblcal._types": ["test_api_surface.py"],
    "usblcal._version": ["test_docs.py"],
    "usblcal.api": ["test_calibration.py", "test_api_surface.py"],
    "usblcal.geometry": ["test_report.py", "test_reliability_tables.py"],
    "usblcal._poses": ["test_ship_motion.py"],
    "usblcal.align": ["test_ingest_align.py", "test_ingest_pipeline.py"],
    "usblcal.align.interp": ["test_ingest_align.py"],
    "usblcal.align.lines": ["test_ingest_align.py", "test_reliability_ingest.py"],
    "usblcal.align.project": ["test_ingest_align.py", "test_reliability_ingest.py"],
    "usblcal.cli._alignment": ["test_current_alignment.py"],
    "usblcal.cli._args": ["test_cli_tables.py", "test_reliability_cli.py"],
    "usblcal.cli._commands": ["test_lazy_imports.py", "test_cli.py"],
    "usblcal.cli._config": ["test_job_file.py", "test_cli_tables.py"],
    "usblcal.cli._errors": ["test_cli_shared.py"],
    "usblcal.cli._manifest": ["test_batch.py", "test_reliability_batch.py"],
    "usblcal.cli._output": ["test_reliability_cli.py", "test_cli.py"],
    "usblcal.cli._preflight": ["test_reliability_cli.py"],
    "usblcal.cli._progress": ["test_progress.py"],
    "usblcal.cli._results": ["test_cli_shared.py"],
    "usblcal.cli._sanitize": ["test_reliability_cli.py"],
    "usblcal.cli._signals": ["test_reliability_cli.py", "test_kill.py"],
    "usblcal.cli._sound": ["test_refraction.py", "test_boxin.py"],
    "usblcal.cli.apply": ["test_cli.py", "test_calibration.py"],
    "usblcal.cli.boxin": ["test_boxin.py"],
    "usblcal.cli.calibrate": ["test_cli.py", "test_cli_tables.py"],
    "usblcal.cli.convention_check": ["test_convention_check.py"],
    "usblcal.cli.demo": ["test_cli.py"],
    "usblcal.cli.plan": ["test_plan_study.py"],
    "usblcal.cli.simulate_pings": ["test_boxin.py"],
    "usblcal.cli.study": ["test_plan_study.py"],
    "usblcal.correct": ["test_line_estimator.py", "test_refraction.py"],
    "usblcal.correct.course": ["test_line_estimator.py", "test_line_moments.py"],
    "usblcal.correct.soundspeed": ["test_soundspeed.py"],
    "usblcal.correct.timed": ["test_svp_time.py"],
    "usblcal.design": ["test_plan_study.py", "test_systematic.py"],
    "usblcal.design.study": ["test_plan_study.py", "test_parallel.py"],
    "usblcal.estimate": ["test_line_estimator.py", "test_lsq.py"],
    "usblcal.estimate.seed": ["test_renamed.py"],
    "usblcal.estimate.boxin_pings": ["test_boxin_latlon.py"],
    "usblcal.estimate.joint": ["test_joint.py"],
    "usblcal.read": ["test_survey_table.py", "test_reader_plain.py"],
    "usblcal.read._parquet": ["test_reliability_tables_bounds.py", "test_reliability_tables.py"],
    "usblcal.read._table": ["test_reader_plain.py", "test_reliability_tables.py"],
    "usblcal.read.pings": ["test_boxin.py", "test_joint.py"],
    "usblcal.read.survey": ["test_survey_table.py"],
    "usblcal.read.svp": ["test_svp_bounds.py", "test_soundspeed.py"],
    "usblcal.read.telegrams": ["test_ingest_engines.py", "test_ingest_golden.py"],
    "usblcal.read.telegrams.checks": ["test_cli_tables.py", "test_api_surface.py"],
    "usblcal.read.telegrams.em3000": ["test_ingest_golden.py", "test_ingest_pipeline.py"],
    "usblcal.read.telegrams.engine_compiled": ["test_reader_modules.py", "test_reliability_long_lines.py"],
    "usblcal.read.telegrams.engine_numpy": ["test_ingest_fuzz.py", "test_reliability_ingest.py"],
    "usblcal.read.telegrams.errors": ["test_reader_modules.py", "test_reliability_ingest.py"],
    "usblcal.read.telegrams.framing": ["test_reliability_long_lines.py"],
    "usblcal.read.telegrams.layouts": ["test_ingest_engines.py"],
    "usblcal.read.telegrams.parse": ["test_ingest_engines.py", "test_reliability_stamps.py"],
    "usblcal.read.telegrams.records": ["test_ingest_engines.py", "test_ingest_golden.py"],
    "usblcal.read.telegrams.rules": ["test_reader_modules.py", "test_reliability_long_lines.py"],
    "usblcal.read.telegrams.settings": ["test_ingest_engines.py", "test_reliability_cli.py"],
    "usblcal.read.telegrams.sniff": ["test_reliability_ingest.py"],
    "usblcal.read.telegrams.tables": ["test_reader_modules.py", "test_ingest_golden.py"],
    "usblcal.read.telegrams.timing": ["test_reliability_stamps.py", "test_ingest_engines.py"],
    "usblcal.read.telegrams.writer": ["test_ingest_engines.py", "test_reader_modules.py"],
    "usblcal.report._markup": ["test_report.py", "test_report_job.py"],
    "usblcal.report.conventions": ["test_convention_check.py"],
    "usblcal.report.diagnostics": ["test_report_figures.py"],
    "usblcal.report.html": ["test_report.py", "test_report_browser.py"],
    "usblcal.report.content": ["test_report.py"],
    "usblcal.report.sections": ["test_report_job.py", "test_verify.py"],
    "usblcal.report.summary": ["test_report.py", "test_report_job.py"],
    "usblcal.report.tables": ["test_report.py", "test_line_numbers.py"],
    "usblcal.simulate": ["test_simulate_patterns.py", "test_simulate_telegrams.py"],
    "usblcal.simulate.names": ["test_simulate_patterns.py", "test_simulate_telegrams.py"],
    "usblcal.simulate.pings": ["test_boxin.py", "test_joint.py"],
    "usblcal.simulate.survey": ["test_simulate_patterns.py", "test_line_estimator.py"],
    "usblcal.simulate.system": ["test_simulate_patterns.py"],
    "usblcal.verify": ["test_verify.py"],
    "usblcal.verify.checks": ["test_verify.py", "test_sanity.py"],
    "usblcal.verify.thresholds": ["test_verify.py"],
}


def _modules() -> list[str]:
    src = ROOT / "src"
    out = []
    for f in sorted((src / "usblcal").rglob("*.py")):
        parts = list(f.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out.append(".".join(parts))
    return out


def _named_by(module: str, tests: list[str]) -> list[str]:
    """The test files that name ``module``: test_<name>*.py or test_<room>_<name>*.py."""
    parts = module.split(".")
    name = parts[-1].lstrip("_")
    stems = [name] + ([f"{parts[-2].lstrip('_')}_{name}"] if len(parts) > 2 else [])
    return [t for t in tests if any(t == f"test_{s}.py" or t.startswith(f"test_{s}_") for s in stems)]


def test_the_tests_of_each_module_are_findable():
    tests = sorted(p.name for p in (ROOT / "tests").glob("test_*.py"))
    lost = [m for m in _modules() if not _named_by(m, tests) and m not in MODULE_TESTS]
    assert not lost, f"no tests/test_<module>*.py names these; add them to MODULE_TESTS: {lost}"
    gone = {m: [t for t in files if t not in tests] for m, files in MODULE_TESTS.items()}
    assert not any(gone.values()), f"MODULE_TESTS names test files that do not exist: {gone}"
    assert set(MODULE_TESTS) <= set(_modules()), f"not modules: {set(MODULE_TESTS) - set(_modules())}"


def test_the_name_rule_finds_the_obvious_cases():
    tests = ["test_line_estimator.py", "test_report_pdf.py", "test_special.py", "test_batch.py"]
    assert _named_by("usblcal.estimate.line", tests) == ["test_line_estimator.py"]
    assert _named_by("usblcal.report.pdf", tests) == ["test_report_pdf.py"]
    assert _named_by("usblcal._special", tests) == ["test_special.py"]
    assert _named_by("usblcal.cli.batch", tests) == ["test_batch.py"]
    assert _named_by("usblcal.read.svp", tests) == []


#: Mapped modules whose test files test them through what uses them, not by name.
INDIRECT = {
    "usblcal._types": "the annotation aliases: test_api_surface.py resolves every public annotation",
    "usblcal.cli._preflight": "inputs and outputs checked before a run: through the commands' refusals",
    "usblcal.read.telegrams.sniff": "files that are not text logs: through ingest's refusals",
    "usblcal.read._tableplain": "the no-polars path: test_reader_plain.py reads every table both ways and compares",
}


@pytest.mark.parametrize("module", sorted(set(MODULE_TESTS) - set(INDIRECT)))
def test_mapped_test_files_use_the_module(module):
    """A mapped test file imports the module, its room or a name of it, or runs the command."""
    text = "".join((ROOT / "tests" / t).read_text() for t in MODULE_TESTS[module])
    parts = module.split(".")
    words = {module, parts[-1]}
    mod = importlib.import_module(module) if module != "usblcal.__main__" else None
    words |= set(getattr(mod, "__all__", ()) or ())
    assert any(w and w in text for w in words), f"{MODULE_TESTS[module]} do not mention {module}"
