"""The ``usblcal`` command line: a thin layer over the Python API.

Each sub-command lives in its own module here with two functions, ``register(sub)``
(adds its parser) and ``run(args)`` (calls the API, prints, returns an exit code), and
optionally ``prepare(args)`` (fills in default output paths derived from other options)
and ``paths(args)`` (inputs and outputs its options do not type). To add a command, add
its module name to ``COMMANDS``.

:func:`main` makes every command safe in the same way: numeric options are finite and in
range (``cli._args``), no output is an input or another output and every output can be
written (``cli._preflight``), all before anything is read; the command runs in one
``usblcal._io.run_scope`` (outputs stamped with one run id, written together at the end
or not at all); SIGINT and SIGTERM remove its temporaries (``cli._signals``); what it
prints is made terminal-safe (``cli._sanitize``); a user error is one line naming the
path or option and the cause, exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import sys

from .. import __version__

__all__ = ["main", "build_parser", "COMMANDS", "UsageError"]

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
        p.set_defaults(_run=mod.run, _cmd=mod, _parser=p)
    return parser


def _non_finite(v) -> bool:
    if isinstance(v, float):
        return not math.isfinite(v)
    if isinstance(v, (list, tuple, set)):
        return any(_non_finite(x) for x in v)
    if isinstance(v, dict):
        return any(_non_finite(x) for x in v.values())
    return False


def _refuse_non_finite(parser: argparse.ArgumentParser, args) -> None:
    """A last guard for option types that do not check themselves: no nan or inf anywhere."""
    for action in parser._actions:
        if _non_finite(getattr(args, action.dest, None)):
            name = max(action.option_strings, key=len) if action.option_strings else action.dest
            parser.error(f"argument {name}: not a finite number: {getattr(args, action.dest)!r}")


def _expected_errors() -> tuple[type[BaseException], ...]:
    from ..read.survey import SurveyError
    errors: list[type[BaseException]] = [SurveyError, UsageError, ValueError, OSError]
    try:
        from polars.exceptions import PolarsError
        errors.append(PolarsError)
    except ImportError:   # pragma: no cover
        pass
    return tuple(errors)


def _message(exc: BaseException) -> str:
    from .._io import OutputError
    if isinstance(exc, OSError) and not isinstance(exc, OutputError) and exc.strerror:
        names = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        return f"{names}: {exc.strerror}" if names else exc.strerror
    return str(exc) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    from ._sanitize import SanitizedStream
    real_out, real_err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = SanitizedStream(real_out), SanitizedStream(real_err)
    try:
        return _main(argv, real_out, real_err)
    finally:
        sys.stdout, sys.stderr = real_out, real_err


def _main(argv, real_out, real_err) -> int:
    from .._io import run_scope
    from . import _output
    from ._preflight import check_paths
    from ._sanitize import SanitizedStderrHandler, SanitizedStream
    from ._signals import cleanup_on_signals
    import shlex
    parser = build_parser()
    args = parser.parse_args(argv)
    args.command_line = "usblcal " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    sub = args._parser
    _refuse_non_finite(sub, args)
    handler = SanitizedStderrHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, handlers=[handler])
    try:
        prepare = getattr(args._cmd, "prepare", None)
        if prepare is not None:
            prepare(args)
        check_paths(sub, args)
        if any(getattr(getattr(args, a.dest, None), "is_stdout", False) for a in sub._actions):
            sys.stdout = SanitizedStream(real_err)        # '-' is the data: the messages go to stderr
        _output.set_data_stream(real_out)
        with cleanup_on_signals(), run_scope() as run_id:
            args.run_id = run_id
            return int(args._run(args) or 0)
    except _expected_errors() as exc:
        print(f"usblcal {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2
    finally:
        _output.set_data_stream(None)
