"""The ``usblcal`` command line: a thin layer over the Python API.

Each sub-command lives in its own module here with two functions, ``register(sub)``
(adds its parser) and ``run(args)`` (calls the API, prints, returns an exit code).
To add a command, add its module name to ``COMMANDS``.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from .. import __version__

__all__ = ["main", "build_parser", "COMMANDS"]

#: Sub-command modules, in the order ``usblcal --help`` lists them.
COMMANDS = ["demo", "calibrate", "simulate", "apply", "plan", "study", "ingest", "boxin", "simulate_pings", "verify",
            "report"]


class UsageError(Exception):
    """A command-line argument that cannot be used (printed without a traceback)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="usblcal", description="Calibrate USBL acoustic positioning systems.")
    parser.add_argument("--version", action="version", version=f"usblcal {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        mod = importlib.import_module(f".{name}", __name__)
        p = mod.register(sub)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from ..read.survey import SurveyError
    try:
        return int(args._run(args) or 0)
    except (SurveyError, UsageError, ValueError, FileNotFoundError) as exc:
        print(f"usblcal {args.command}: error: {exc}", file=sys.stderr)
        return 2
