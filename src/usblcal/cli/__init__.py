"""The ``usblcal`` command line: a thin layer over the Python API.

Each sub-command lives in its own module here with two functions, ``register(sub)``
(adds its parser, ``cli._commands.add_command``) and ``run(args)`` (calls the API, prints,
returns an exit code), and optionally ``prepare(args)`` (fills in default output paths
derived from other options) and ``paths(args)`` (inputs and outputs its options do not
type). To add a command, add its module, name and one-line help to ``cli._commands.TABLE``.
A run imports its own command's module only: the others are listed in ``usblcal --help``
from that table (:func:`build_parser` with ``commands``).

Every command also takes ``-v``/``--verbose`` (log progress), ``-q``/``--quiet`` (print
only warnings and errors, on standard error; outputs are written as always) and
``--version``, before or after the command's name, and ``--config JOB.toml`` (its settings
and the job's metadata from a job file, ``cli._config``, docs/job-file.md; options on the
command line override it). A value starting with a minus sign that is a number or a list
of numbers is a value (``--lever-arm -3.5,2,-7``; ``cli._args.Parser``). A transponder
given as a depth (``--transponder-depth E,N,D``) is turned into E,N,U here, before the
command runs.

:func:`main` makes every command safe in the same way: numeric options are finite and in
range (``cli._args``), no output is an input or another output and every output can be
written (``cli._preflight``), all before anything is read; the command runs in one
``usblcal._io.run_scope`` (outputs stamped with one run id, written together at the end
or not at all); SIGINT and SIGTERM remove its temporaries (``cli._signals``); what it
prints is made terminal-safe (``cli._sanitize``), and a character the console's encoding
cannot hold is written as a backslash escape, so printing never fails a run; a
single-valued option given twice is refused (``cli._args.Parser``); a result JSON is
read through one checked reader (``usblcal._result``), ``-`` being standard input; a
user error is one line naming the path or option and the cause, exit status 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import math
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING

from .. import __version__
from ._commands import TABLE, command_of
from ._errors import UsageError

if TYPE_CHECKING:
    from ._config import JobFile

__all__ = ["main", "build_parser", "COMMANDS", "UsageError"]

#: Sub-command modules, in the order ``usblcal --help`` lists them.
COMMANDS = list(TABLE)


def _add_common_args(p, *, top: bool) -> None:
    """--version, -v and -q: on the top-level parser (defaults False) and on every command's
    (not set unless given, so either place works)."""
    default = {} if top else {"default": argparse.SUPPRESS}
    p.add_argument("--version", action="version", version=f"usblcal {__version__}",
                   **({} if top else {"help": argparse.SUPPRESS}))   # listed by usblcal --help
    p.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr", **default)
    p.add_argument("-q", "--quiet", action="store_true", help="print only warnings and errors", **default)


def build_parser(commands: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The ``usblcal`` argument parser with every command (``COMMANDS``) and its options.

    ``commands``: the modules of the commands to build in full (None: all); every other
    command is there with its name and help line only (``usblcal --help`` is the same),
    and its module is not imported. A run builds the parser of its own command only."""
    from ._args import Parser, input_file
    full = set(COMMANDS if commands is None else commands)
    parser = Parser(prog="usblcal", description="Calibrate USBL acoustic positioning systems.")
    _add_common_args(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        if name not in full:
            # listed only: argparse takes as the command the word command_of takes, so a run
            # never lands in one of these
            sub.add_parser(TABLE[name][0], help=TABLE[name][1], add_help=False)
            continue
        mod = importlib.import_module(f".{name}", __name__)
        p = mod.register(sub)
        _add_common_args(p, top=False)
        p.add_argument("--config", type=input_file, metavar="JOB.toml", help="settings from a job file")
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
    from .._errors import InputError
    from .._parallel import DaskUnavailable
    from ._config import ConfigError
    errors: list[type[BaseException]] = [InputError, UsageError, ConfigError, ValueError, OSError, DaskUnavailable]
    try:
        from polars.exceptions import PanicException, PolarsError
        errors += [PolarsError, PanicException]       # a panic of polars' Rust code is a BaseException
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
    """Run the command line ``argv`` (default ``sys.argv[1:]``); the exit status (0: done)."""
    return _run_command(argv)


def _run_command(argv: list[str] | None, *, job: JobFile | None = None,
                parser: argparse.ArgumentParser | None = None) -> int:
    """:func:`main` for ``usblcal batch`` (``cli.batch``): ``job``, a loaded job (a batch
    entry's ``cli._config.JobFile``) whose settings the command takes as from ``--config``;
    ``parser``, a :func:`build_parser` made before (a batch runs many commands in one
    process)."""
    from ._sanitize import SanitizedStream
    real_out, real_err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = SanitizedStream(real_out), SanitizedStream(real_err)
    try:
        return _main(argv, real_out, real_err, job, parser)
    finally:
        sys.stdout, sys.stderr = real_out, real_err


class _WarningsOnly:
    """What ``-q`` leaves of the printed text: the lines that start with 'warning' go to
    ``raw`` (standard error), the rest is dropped."""

    def __init__(self, raw):
        self.raw, self._line = raw, ""

    def write(self, s: str) -> int:
        text = self._line + s
        *lines, self._line = text.split("\n")
        from ._sanitize import write_encodable
        for line in lines:
            if line.lstrip().startswith(("warning", "WARNING")):
                write_encodable(self.raw, line + "\n")
        return len(s)

    def flush(self) -> None:
        self.raw.flush()

    def isatty(self) -> bool:
        return False

    def fileno(self) -> int:
        return self.raw.fileno()


def _main(argv: list[str] | None, real_out, real_err, job: JobFile | None = None,
          parser: argparse.ArgumentParser | None = None) -> int:
    if (sys.argv[1:] if argv is None else list(argv))[:1] == ["--version"]:
        # what the top-level parser does on a leading --version, without importing every command
        print(f"usblcal {__version__}")
        raise SystemExit(0)
    import shlex

    from .._io import run_scope
    from . import _output, _progress
    from ._args import transponder_from_depth
    from ._config import ConfigError, parse_args
    from ._preflight import check_paths
    from ._sanitize import SanitizedStderrHandler, SanitizedStream
    from ._signals import cleanup_on_signals
    if parser is None:
        mod = command_of(sys.argv[1:] if argv is None else list(argv))
        parser = build_parser([mod] if mod else [])
    try:
        args = parse_args(parser, argv, job=job)
    except ConfigError as exc:
        print(f"usblcal: error: {exc}", file=sys.stderr)
        return 2
    args.command_line = "usblcal " + shlex.join(sys.argv[1:] if argv is None else list(argv))
    sub = args._parser
    _refuse_non_finite(sub, args)
    if args.verbose and args.quiet:
        sub.error("-v/--verbose and -q/--quiet exclude each other")
    handler = SanitizedStderrHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    level = logging.INFO if args.verbose else (logging.ERROR if args.quiet else logging.WARNING)
    logging.basicConfig(level=level, handlers=[handler])
    try:
        note = transponder_from_depth(args)
        prepare = getattr(args._cmd, "prepare", None)
        if prepare is not None:
            prepare(args)
        check_paths(sub, args)
        if args.quiet:
            sys.stdout = SanitizedStream(_WarningsOnly(real_err))
        elif any(getattr(getattr(args, a.dest, None), "is_stdout", False) for a in sub._actions):
            sys.stdout = SanitizedStream(real_err)        # '-' is the data: the messages go to stderr
        if args.config_settings:
            print(f"settings from the job file {args.job['file']}: {', '.join(args.config_settings)}")
        if note:
            print(note)
        _output.set_data_stream(real_out)
        _progress.set_stream(real_err)
        with cleanup_on_signals(), run_scope() as run_id:
            args.run_id = run_id
            return int(args._run(args) or 0)
    except _expected_errors() as exc:
        print(f"usblcal {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2
    finally:
        _output.set_data_stream(None)
        _progress.set_stream(None)
