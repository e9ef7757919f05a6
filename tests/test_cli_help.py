"""Each command's --help is short: one line per option, under 80 lines at 80 columns for
calibrate, boxin, plan, report and verify; what it leaves out is in docs/cli.md."""

import argparse
import re
from pathlib import Path

import pytest

from usblcal.cli import build_parser, main

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _help(cmd: str, capsys) -> list[str]:
    with pytest.raises(SystemExit) as e:
        main([cmd, "--help"])
    assert e.value.code == 0
    return capsys.readouterr().out.splitlines()


@pytest.mark.parametrize("columns", ["80", "100"])
@pytest.mark.parametrize("cmd", ["calibrate", "boxin", "plan", "report", "verify"])
def test_help_fits_in_80_lines_one_line_an_option(cmd, columns, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", columns)
    lines = _help(cmd, capsys)
    assert len(lines) < 80, f"{cmd} --help is {len(lines)} lines at {columns} columns"
    assert all(len(ln) <= int(columns) for ln in lines)
    # an option's help never runs on to a line of its own (one line per option)
    body = lines[lines.index(""):]                  # after the usage lines
    run_on = [ln for ln in body if re.match(r"^ {20,}\S", ln)]
    assert not run_on, run_on


def _sub(cmd: str) -> argparse.ArgumentParser:
    return build_parser([cmd])._subparsers._group_actions[0].choices[cmd]


def test_what_calibrate_help_leaves_out_is_in_the_docs():
    """Every option --help hides is in docs/cli.md, but a QC limit's own (deprecated) option,
    which `usblcal limits` lists by its name, and a former name (docs/cli.md's table)."""
    text = (DOCS / "cli.md").read_text()
    hidden = [max(a.option_strings, key=len) for a in _sub("calibrate")._actions
              if a.option_strings and a.help == argparse.SUPPRESS and not a.dest.startswith(("qc_", "th_", "san_",
                                                                                             "ff_"))]
    assert len(hidden) >= 15
    missing = [o for o in hidden if f"`{o}" not in text]
    assert not missing, f"docs/cli.md does not name {missing}"


def test_every_option_of_calibrate_still_parses(capsys):
    """The hidden options work: a run's parser takes each of them."""
    base = ["calibrate", "s.csv", "--transponder", "0,0,-100", "--lever-arm", "0,0,0"]
    args = build_parser(["calibrate"]).parse_args(base + ["--history", "--max-iter", "7", "--svp-thin", "0.5",
                                                          "--sigma-gnss", "0.1", "0.2", "--comment-prefix", "#"])
    assert args.history and args.max_iter == 7 and args.svp_thin == 0.5 and args.sigma_gnss == [0.1, 0.2]
    assert args.comment_prefix == "#"
