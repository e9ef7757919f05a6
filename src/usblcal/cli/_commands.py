"""The sub-commands' names and one-line help, known without importing their modules.

``usblcal --help`` lists every command with its line from :data:`TABLE`, and a run builds
the parser of its own command only (``cli.build_parser(only=...)``): the other commands'
modules, and what they import, are not loaded to parse ``usblcal boxin ...``. Each command
module makes its parser with :func:`add_command`, so the line it shows is this table's.
"""

from __future__ import annotations

import argparse

__all__ = ["TABLE", "add_command", "command_of", "HelpFormatter"]

#: Sub-command module -> (the command's name, its one-line help), in the order
#: ``usblcal --help`` lists them.
TABLE: dict[str, tuple[str, str]] = {
    "demo": ("demo", "simulate and calibrate the Chen 2013 sea trial"),
    "calibrate": ("calibrate", "estimate the transceiver misalignment from a line survey"),
    "simulate": ("simulate", "simulate a survey with known truth"),
    "apply": ("apply", "georeference fixes with a calibration; positioning before/after"),
    "plan": ("plan", "Cramer-Rao bound of the calibration for a planned pattern"),
    "study": ("study", "Monte Carlo comparison of the line method and the least squares"),
    "ingest": ("ingest", "turn raw telegram logs into the survey table"),
    "boxin": ("boxin", "box-in transponders from two-way travel times (docs/box-in.md)"),
    "simulate_pings": ("simulate-pings", "simulate box-in pings with known truth"),
    "verify": ("verify", "spin and transit checks of a calibration (pass/fail)"),
    "report": ("report", "write the HTML calibration report of a result JSON"),
    "export": ("export", "the values to enter in each target system (APOS, Sonardyne, Qinsy, NaviPac)"),
    "convention_check": ("convention-check", "settle a target system's alignment sign convention from a zero and "
                                             "a deliberate-offset survey"),
    "batch": ("batch", "calibrate every survey of a manifest: results, reports, one summary"),
    "limits": ("limits", "list the QC limits of --limit NAME=VALUE and a job file's [limits]"),
}


class HelpFormatter(argparse.HelpFormatter):
    """A command's --help: one line per option (the help column starts far enough right for
    the longest option and its value), the detail in the docs each group names."""

    def __init__(self, prog, indent_increment=2, max_help_position=36, width=None):
        super().__init__(prog, indent_increment, max_help_position, width)


def add_command(sub, module: str, **kwargs) -> argparse.ArgumentParser:
    """The parser of the command of ``module`` (a command module's ``__name__``), added to
    the sub-parsers ``sub`` with its name and help line from :data:`TABLE`, its help laid
    out by :class:`HelpFormatter`."""
    name, help_line = TABLE[module.rsplit(".", 1)[-1]]
    kwargs.setdefault("formatter_class", HelpFormatter)
    return sub.add_parser(name, help=help_line, **kwargs)


def command_of(argv: list[str]) -> str | None:
    """The module of the command that ``argv`` runs, or None (no command, or not one of
    :data:`TABLE`'s): the first word that is not an option, as the top-level parser takes
    it (its options, ``--version``, ``-v``, ``-q`` and ``-h``, take no value; a ``--`` is
    taken as the command's name, and refused)."""
    names = {name: mod for mod, (name, _) in TABLE.items()}
    for tok in argv:
        if not tok.startswith("-") or tok in ("-", "--"):
            return names.get(tok)
    return None
