"""One number formatter (usblcal._text.number) for reports, console tables and study tables,
with one placeholder (MISSING, an en dash) for a value that is missing or not finite; the
same in the HTML report, the console tables, the study and systematic tables and the batch
summary (docs/report.md, "Numbers")."""

from __future__ import annotations

import ast
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import usblcal
from usblcal._text import MISSING, number

SRC = Path(usblcal.__file__).resolve().parent


@pytest.mark.parametrize("value, decimals, spec, want", [
    (1.23456, 4, None, "1.2346"),
    (1.23456, 2, None, "1.23"),
    (2, 1, None, "2.0"),
    (np.float32(0.5), 3, None, "0.500"),
    (np.int64(7), 0, None, "7"),
    (-0.25, 4, "+.2f", "-0.25"),
    (0.25, 4, "+.2f", "+0.25"),
    (1234.5678, 4, ".3g", "1.23e+03"),
    (-0.0, 2, None, "-0.00"),
])
def test_a_number_is_formatted_with_its_decimals_or_spec(value, decimals, spec, want):
    assert number(value, decimals, spec=spec) == want


@pytest.mark.parametrize("value", [None, math.nan, np.nan, math.inf, -math.inf, np.float64("inf"), True, False,
                                   np.bool_(True), "1.5", [1.0]])
def test_a_missing_or_non_finite_value_is_the_one_placeholder(value):
    assert number(value) == MISSING == "\u2013"
    assert number(value, 1, spec="+.3f") == MISSING


def test_the_html_table_cell_uses_the_placeholder():
    from usblcal.report._markup import num, table
    assert num(None) == num(math.nan) == num(math.inf) == MISSING
    assert num(1.5) == "1.5000" and num(1.5, 1) == "1.5" and num(3) == "3" and num(True) == "yes"
    html = table(["a", "b"], [["x", None], ["y", math.nan], ["z", 2.25]])
    assert html.count(f">{MISSING}<") == 2 and ">2.2500<" in html


def test_the_variance_test_text_uses_the_placeholder():
    from usblcal.report.html import _variance_test_text
    text = _variance_test_text({"chi2": 12.5, "dof": 10, "p_upper": None, "p_lower": math.nan,
                                "verdict": "consistent"})
    assert text.startswith(f"chi-square 12.5 on 10 degrees of freedom, P(larger) {MISSING}, P(smaller) {MISSING}")


def test_the_console_tables_use_the_placeholder():
    from usblcal.report.tables import iteration_table, lines_table
    line = SimpleNamespace(line="L1", roll_from="x", d_m=40.0, course_deg=90.0, alpha_deg=1.0, beta_deg=0.5,
                           gamma_deg=-0.2, iterations=3, converged=True, n_fixes=100,
                           history=[{"k": 0, "d_alpha": None, "d_beta": None, "d_gamma": None, "alpha": 1.0,
                                     "beta": 0.5, "gamma": -0.2},
                                    {"k": 1, "d_alpha": 0.01, "d_beta": math.nan, "d_gamma": -0.002,
                                     "alpha": 1.01, "beta": 0.5, "gamma": -0.202}])
    hist = iteration_table(line).splitlines()
    assert hist[2].split()[1:4] == [MISSING] * 3
    assert hist[3].split()[1:4] == ["0.0100", MISSING, "-0.0020"]
    res = SimpleNamespace(roll_from="x", lines=[line], lines_used=["L1"], alpha_deg=1.0, beta_deg=0.5,
                          gamma_deg=-0.2, alpha_std_deg=None, beta_std_deg=math.nan, gamma_std_deg=0.01)
    std = [r for r in lines_table(res).splitlines() if r.startswith("std")][0]
    assert std.split()[1:] == [MISSING, MISSING, "0.0100"]


def test_the_positioning_table_uses_the_placeholder():
    from usblcal.report.tables import positioning_table
    s = SimpleNamespace(sd_enu_m=[0.1, math.nan, 0.3], bias_enu_m=[0.0, 0.0, 0.0], drms_m=0.2, two_drms_m=0.4,
                        drms_pct_of_range=math.nan, mean_slant_range_m=500.0, n_fixes=42)
    rows = positioning_table(s, s).splitlines()
    row = {r[:22].strip(): r[22:].split() for r in rows[2:]}
    assert row["SD N"] == [MISSING, MISSING] and row["SD E"] == ["0.10", "0.10"]
    assert row["DRMS % slant range"] == [MISSING, MISSING] and row["fixes"] == ["42", "42"]
    assert row["mean slant range"] == ["500.0", "500.0"]


def test_the_study_and_systematic_tables_use_the_placeholder():
    from usblcal.design.study import markdown_table
    from usblcal.design.systematic import systematic_table
    nan = math.nan
    md = markdown_table([{"method": "seed", "angle": "alpha", "bias": 0.001, "sd": nan, "rmse": 0.002, "crb": nan,
                          "sd_over_crb": nan, "coverage": nan}])
    cells = [c.strip() for c in md.splitlines()[2].strip("|").split("|")]
    assert cells == ["seed", "alpha", "0.0010", MISSING, "0.0020", MISSING, MISSING, MISSING]
    row = {"error": "latency", "size": 0.02, "unit": "s", "method": "lsq", "separable": True,
           "without": {"bias_deg": [0.01, nan, -0.02], "se_deg": [0.001, 0.001, nan], "flagged": None},
           "with": None, "unknown": None, "aliases": ""}
    tab = systematic_table(SimpleNamespace(rows=lambda: [row]))
    cells = [c.strip() for c in tab.splitlines()[2].strip("|").split("|")]
    assert cells[3:7] == ["+0.0100 ± 0.0010", MISSING, "-0.0200", MISSING]
    assert cells[7:] == [MISSING] * 5


def test_the_batch_summary_uses_the_placeholder(capsys):
    from usblcal.batch import SurveyOutcome
    from usblcal.cli.batch import _print_summary
    _print_summary([SurveyOutcome(index=0, name="a", label="a", status="ok", exit_status=0, alpha_deg=1.5,
                                  drms_after_m=0.25)])
    line = capsys.readouterr().out.splitlines()[1].split()
    assert line[3:9] == ["1.5000", MISSING, MISSING, MISSING, "0.25", "-"]


def test_no_other_number_formatter_with_its_own_placeholder():
    """The formatters of table values that were written several times (report/sections.py,
    report/tables.py, design/study.py, cli/batch.py) are gone: no module of the rooms that
    show results defines one again."""
    paths = [p for room in ("report", "design", "verify", "cli") for p in (SRC / room).rglob("*.py")]
    for path in paths + [SRC / "batch.py"]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef):
                assert node.name not in ("_f", "_fmt", "fmt", "_format_number"), f"{path}: {node.name}"


@pytest.mark.parametrize("value, want", [(1.5, True), (0, True), (np.float32(2.5), True), (np.int64(3), True),
                                         (True, False), (np.bool_(False), False), (math.nan, False),
                                         (-math.inf, False), (None, False), ("1", False)])
def test_one_test_of_a_finite_number(value, want):
    from usblcal._text import is_finite_number
    from usblcal.report.summary import angle_accuracy
    assert is_finite_number(value) is want
    acc = angle_accuracy({"drms_m": value, "mean_slant_range_m": 100.0})
    assert (acc is not None) is want
