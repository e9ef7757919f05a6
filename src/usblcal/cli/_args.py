"""Argument types shared by the sub-commands.

Numbers: :func:`number`, :func:`integer` and :func:`vector3` refuse nan, inf and values
outside the plausible range of their quantity (``usblcal._check``), so a bad option is an
argparse error naming it (exit 2) before anything is read. A value that starts with a
minus sign and is a number or a list of numbers (``--lever-arm -3.5,2,-7``) is a value,
never taken for an option (:class:`Parser`). Paths: :func:`input_file`,
:func:`input_table` (``-``: standard input), :func:`output_file`, :func:`output_text`
(``-``: standard output) and :func:`output_dir` mark which arguments are read and which
are written; ``main`` checks them all (``cli._preflight``) before the command runs.

Tables as systems export them (docs/survey-table.md): :func:`add_table_args` adds the
reader's settings (``--columns``, ``--delimiter``, ``--decimal-comma``, ``--time-format``,
``--angle-units``, ``--fix-axes``, and the mappings of the ping and profile tables) and
:func:`survey_reading`, :func:`ping_reading`, :func:`svp_reading` turn them into the
readers' arguments: every conversion is the reader's, made once.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from .. import _check
from .._check import FINITE, Range
from .._text import comma_fields, stripped
from ._errors import UsageError

__all__ = ["Parser", "NEGATIVE_NUMBERS", "StdinPath", "add_comment_arg", "comment_prefix", "add_fit_args",
           "fit_options", "number", "integer", "vector3", "line_extent", "triple", "position", "position_depth",
           "lever_arm", "angles", "InputPath", "OutputPath", "OutputDir", "input_file", "input_table", "input_result",
           "table_input",
           "output", "output_file", "output_text", "output_table", "output_dir", "as_output", "column_map",
           "add_transponder_args", "transponder_from_depth", "add_table_args", "add_fixes_args", "fixes_reading",
           "add_ping_columns_arg", "survey_reading", "ping_reading", "svp_reading", "add_svp_extend_arg",
           "reading_note", "read_table", "add_threshold_args", "add_limit_arg", "given_limits", "LIMIT_PREFIXES",
           "add_switch", "deprecated", "hide_options",
           "LIMIT_COMMANDS",
           "thresholds_of", "threshold_origins",
           "add_engine_args", "scheduler_address"]

#: A value starting with '-' that is a number or a comma-separated list of numbers
#: (``-3.5``, ``-3.5,2,-7``, ``-1e-3``, ``-inf``): argparse keeps it as a value.
NEGATIVE_NUMBERS = re.compile(r"^-\s*(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|nan)"
                              r"(?:\s*,\s*[-+]?\s*(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|nan))*$",
                              re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser (and, through ``add_subparsers``, its sub-command parsers) that
    takes a negative number or a list of numbers starting with one for a value, so that
    ``--lever-arm -3.5,2,-7`` needs no ``=``. (argparse alone only knows a single plain
    negative number.)"""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS

    def parse_known_args(self, args=None, namespace=None):
        """As argparse's, but a single-valued option (one stored value: not ``append``,
        ``count`` or a flag), in any group, given twice is a usage error instead of the last
        one silently winning (``--json a.json --json b.json``)."""
        for action in self._actions:
            if type(action) is argparse._StoreAction and action.option_strings:
                action.__class__ = _StoreOnce
        return super().parse_known_args(args, namespace)


class _StoreOnce(argparse._StoreAction):
    """``store``, refusing a second value for the same option (``--json a --json b``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        seen = namespace.__dict__.setdefault("_given_options", set())
        if self.dest in seen:
            raise argparse.ArgumentError(self, "given twice: it takes one value (give it once)")
        seen.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


def _bad(why: str, text: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"{why}, got {text!r}")


def _scalar(rng: Range, convert, expected: str, name: str):
    def parse(text: str):
        try:
            v = convert(text.strip())
        except ValueError:
            raise _bad(expected, text) from None
        why = rng.problem(v)
        if why is not None:
            raise _bad(why, text)
        return v
    parse.__dict__["range"] = rng               # read by the job-file loader (cli._config)
    parse.__name__ = name
    return parse


def number(rng: Range = FINITE) -> Callable[[str], float]:
    """argparse type: a float inside ``rng`` (finite)."""
    return _scalar(rng, float, "expected a number", "number")


def integer(rng: Range = Range(integer=True)) -> Callable[[str], int]:
    """argparse type: a whole number inside ``rng``."""
    return _scalar(dataclasses.replace(rng, integer=True), int, "expected a whole number", "integer")


def line_extent(text: str) -> tuple[float, float]:
    """argparse type: 'START,END' (m along a line from its closest approach; END > START)."""
    try:
        a, b = (float(v) for v in comma_fields(text))
    except ValueError:
        raise _bad("expected two comma-separated numbers START,END", text) from None
    for v in (a, b):
        why = _check.DISTANCE_SIGNED_M.problem(v)
        if why is not None:
            raise _bad(f"{v:g} {why}", text)
    if not b > a:
        raise _bad("END must exceed START", text)
    return a, b


def vector3(rng: Range | Sequence[Range] = FINITE,
            what: str = "numbers") -> Callable[[str], tuple[float, float, float]]:
    """argparse type: 'A,B,C' into three floats, each inside its range."""
    rngs = [rng] * 3 if isinstance(rng, Range) else list(rng)

    def parse(text: str) -> tuple[float, float, float]:
        parts = comma_fields(text)
        if len(parts) != 3:
            raise _bad(f"expected three comma-separated {what}", text)
        vals = []
        for i, (part, r) in enumerate(zip(parts, rngs)):
            try:
                v = float(part)
            except ValueError:
                raise _bad(f"expected three comma-separated {what}", text) from None
            why = r.problem(v)
            if why is not None:
                raise _bad(f"value {i + 1} ({part}) {why}", text)
            vals.append(v)
        return vals[0], vals[1], vals[2]
    parse.__dict__["range"] = rngs
    parse.__name__ = "vector3"
    return parse


#: 'A,B,C' of any three finite numbers.
triple = vector3(FINITE)
#: 'E,N,U' in the survey's grid (U up).
position = vector3(_check.POSITION_N, "coordinates E,N,U")
#: 'X,Y,Z' in the body frame, m.
lever_arm = vector3(_check.LEVER_ARM_M, "lever-arm components X,Y,Z (m)")
#: 'A,B,G' degrees.
angles = vector3(_check.ANGLE_DEG, "angles A,B,G (deg)")
#: 'E,N,D' in the survey's grid, D the depth below the sea surface (positive down).
position_depth = vector3((_check.GRID_M, _check.GRID_M, _check.DEPTH_M),
                         "coordinates E,N,D (D: depth below the sea surface, m, positive down)")


# ---- paths --------------------------------------------------------------------------------------

class InputPath(str):
    """A path the command reads (never written)."""


class OutputPath(str):
    """A file the command writes; ``stdout_ok``: '-' means standard output; ``table``: a
    CSV/Parquet table (a CSV table has a run-stamp side file, ``usblcal._io.sidecar_path``)."""

    stdout_ok = False
    table = False

    @property
    def is_stdout(self) -> bool:
        return self.stdout_ok and str(self) == "-"


class OutputDir(str):
    """A folder the command writes its files into."""


def _nonempty(text: str) -> str:
    if not text:
        raise argparse.ArgumentTypeError("empty path")
    return text


def input_file(text: str) -> InputPath:
    """argparse type: a file to read."""
    return InputPath(_nonempty(text))


class StdinPath(InputPath):
    """An input (a table or a result JSON) read from standard input ('-')."""

    is_stdin = True


def input_table(text: str) -> InputPath:
    """argparse type: a table to read; '-' reads it from standard input (./- for a file
    called '-')."""
    return StdinPath(text) if text == "-" else InputPath(_nonempty(text))


def input_result(text: str) -> InputPath:
    """argparse type: a result JSON to read (``calibrate --json``); '-' reads it from
    standard input (./- for a file called '-'), as for a table."""
    return StdinPath(text) if text == "-" else InputPath(_nonempty(text))


def table_input(path):
    """What a reader is given for ``path``: the path, or standard input's bytes for '-'."""
    if not getattr(path, "is_stdin", False):
        return path
    stream = sys.stdin
    if stream is None or stream.isatty():
        raise UsageError("'-' reads the table from standard input, but standard input is a terminal: pipe or "
                         "redirect a table in (usblcal calibrate - ... < survey.csv)")
    return getattr(stream, "buffer", stream)


def output(stdout: bool = False, table: bool = False) -> Callable[[str], OutputPath]:
    """argparse type of a file to write: ``stdout``: '-' writes to standard output (text
    outputs); else '-' is refused (binary outputs, or one whose name gives other names)."""
    kind = type("OutputPath", (OutputPath,), {"stdout_ok": stdout, "table": table})

    def parse(text: str) -> OutputPath:
        if text == "-" and not stdout:
            raise argparse.ArgumentTypeError("'-' (standard output) is not possible for this output; give a file "
                                             "name (./- for a file called '-')")
        return kind(_nonempty(text))
    parse.__name__ = "output"
    parse.__dict__.update(stdout_ok=stdout, table=table)
    return parse


#: a file (JSON, HTML, PNG, ...) that cannot go to standard output
output_file = output()
#: a text file; '-' writes it to standard output
output_text = output(stdout=True)
#: a CSV or Parquet table
output_table = output(table=True)


def as_output(path: str | os.PathLike, like: Callable[[str], OutputPath] = output_file) -> OutputPath:
    """A derived output path (a default computed from another option) typed like ``like``."""
    return like(str(path))


def output_dir(text: str) -> OutputDir:
    """argparse type: a folder to write into."""
    return OutputDir(_nonempty(text))


def scheduler_address(text: str) -> str:
    """argparse type: a Dask scheduler's address (``tcp://host:8786``)."""
    from .._parallel import check_scheduler
    try:
        return check_scheduler(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_engine_args(p, *, workers_help: str) -> None:
    """--workers N (local processes; None when not given, the command picks its default) and
    --scheduler ADDRESS (a Dask cluster), which exclude each other (study, batch;
    usblcal._parallel)."""
    from .._parallel import WORKERS
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=integer(WORKERS), metavar="N", help=workers_help)
    g.add_argument("--scheduler", type=scheduler_address, metavar="ADDRESS",
                   help="run on the Dask distributed cluster whose scheduler is at ADDRESS (tcp://host:8786; needs "
                        "the dask extra: pip install 'usblcal[dask]'); the results are the same as on local processes")


def deprecated(option: str, use: str) -> str:
    """The one line a deprecated spelling prints on stderr (``option``: as given, ``use``:
    what replaces it)."""
    return f"usblcal: {option} is deprecated: use {use}"


class _DeprecatedFlag(argparse._StoreTrueAction):
    """A switch's former name, kept for one release: hidden from --help, it sets the new
    option's dest and prints one line on stderr (:func:`deprecated`); ``replacement``: the
    new option."""

    def __init__(self, option_strings, dest, replacement: str = "", **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.replacement = replacement

    def __call__(self, parser, namespace, values, option_string=None):
        print(deprecated(option_string or self.option_strings[0], self.replacement), file=sys.stderr)
        super().__call__(parser, namespace, values, option_string)


def hide_options(p, options: Iterable[str]) -> None:
    """Leave ``options`` (option strings of the parser ``p``) out of its --help: they still
    work, and the docs list them (docs/cli.md). An option ``p`` does not have is an error."""
    wanted = set(options)
    for a in p._actions:
        if wanted.intersection(a.option_strings):
            a.help = argparse.SUPPRESS
            wanted -= set(a.option_strings)
    assert not wanted, f"no such options to hide: {sorted(wanted)}"


def add_switch(g, name: str, *, help: str, old: Sequence[str] = ()):   # noqa: A002 (the argparse word)
    """The switch ``name`` (``--solve-latency``) and each former name of ``old``
    (``--latency``), hidden and deprecated (:class:`_DeprecatedFlag`); returns the action."""
    a = g.add_argument(name, action="store_true", help=help)
    for o in old:
        g.add_argument(o, action=functools.partial(_DeprecatedFlag, replacement=name), dest=a.dest,
                       help=argparse.SUPPRESS)
    return a


class _DeprecatedLimit(_StoreOnce):
    """A limit's own option (``--residual-sd-m 0.8``), kept for one release: hidden from
    --help, it still works and says once on stderr what replaces it (``--limit``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        name = self.dest.split("_", 1)[1]
        print(deprecated(option_string or self.option_strings[0], f"--limit {name}=VALUE"), file=sys.stderr)
        super().__call__(parser, namespace, values, option_string)


def add_threshold_args(g, cls, *, prefix: str, from_result: bool = False, skip: tuple[str, ...] = ()) -> None:
    """The deprecated option of each threshold of the dataclass ``cls`` (usblcal.verify.thresholds:
    its range and choices), ``--NAME`` with dest ``prefix + NAME``, hidden from --help (the
    limits are given with :func:`add_limit_arg`'s ``--limit NAME=VALUE``; the job file's
    ``[limits]`` sets these dests). ``from_result``: the default is None (the result JSON's
    stored value, else the class default)."""
    import dataclasses

    from ..verify.limits import CHOICES
    from ..verify.thresholds import helps, ranges
    rngs, hlp = ranges(cls), helps(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or f.name not in hlp:
            continue
        kw: dict[str, Any]
        if f.name in rngs:
            rng = rngs[f.name]
            kw = {"type": integer(rng) if rng.integer else number(rng)}
        else:
            kw = {"choices": list(CHOICES[f.name])}
        default = None if from_result else f.default
        g.add_argument("--" + f.name.replace("_", "-"), dest=prefix + f.name, default=default, **kw,
                       action=_DeprecatedLimit, help=argparse.SUPPRESS)


#: The dest prefix of each group of limits (``cli._args.add_threshold_args``).
LIMIT_PREFIXES = {"calibration": "qc_", "verify": "th_", "sanity": "san_", "fixes_form": "ff_"}

#: The commands that take QC limits -> their groups of limits (usblcal.verify.limits.GROUPS).
LIMIT_COMMANDS: dict[str, tuple[str, ...]] = {"calibrate": ("calibration", "verify", "sanity", "fixes_form"),
                                              "verify": ("verify",), "report": ("calibration", "verify")}


def _limit_item(groups: tuple[str, ...]) -> Callable[[str], tuple[str, Any]]:
    """argparse type: ``NAME=VALUE``, a limit of ``groups`` (usblcal.verify.limits) and its
    checked value."""
    def parse(text: str) -> tuple[str, Any]:
        from ..verify.limits import parse_limit
        try:
            return parse_limit(text, groups)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    parse.__name__ = "limit"
    return parse


def add_limit_arg(p, command: str, *, from_result: bool = False) -> None:
    """``--limit NAME=VALUE`` (repeatable): a QC limit of the groups of ``command``
    (:data:`LIMIT_COMMANDS`; ``usblcal limits`` lists them), over the job file's ``[limits]``;
    and the deprecated, hidden option of each (:func:`add_threshold_args`). ``from_result``:
    a limit not given keeps the result's."""
    from ..verify.limits import GROUPS
    groups = LIMIT_COMMANDS[command]
    kept = ", else the result's" if from_result else ""
    p.add_argument("--limit", action="append", type=_limit_item(groups), metavar="NAME=VALUE",
                   help=f"a QC limit (repeatable{kept})")
    for g in groups:
        add_threshold_args(p, GROUPS[g], prefix=LIMIT_PREFIXES[g], from_result=from_result)


def given_limits(args) -> dict[str, Any]:
    """{name: value} of the ``--limit`` options given (a name given twice is a UsageError)."""
    out: dict[str, Any] = {}
    for name, value in getattr(args, "limit", None) or []:
        if name in out and out[name] != value:
            raise UsageError(f"--limit {name} is given twice ({out[name]!r} and {value!r}): give it once")
        out[name] = value
    return out


def thresholds_of(args, cls, *, prefix: str, stored: dict | None = None, where: str = "thresholds"):
    """``cls`` from the parsed options of :func:`add_limit_arg`: each ``--limit`` given, else
    the deprecated option or the job file's ``[limits]``, else ``stored`` (a result JSON's
    thresholds block), else the class default. ``where``: how an error names the block (e.g.
    ``result.json: thresholds.calibration``; the options themselves were checked by their
    types)."""
    import dataclasses

    from ..verify.thresholds import from_mapping
    vals = dict(stored or {})
    limits = given_limits(args)
    for f in dataclasses.fields(cls):
        v = limits.get(f.name, getattr(args, prefix + f.name, None))
        if v is not None:
            vals[f.name] = v
    try:
        return from_mapping(cls, vals)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def threshold_origins(args, cls, *, prefix: str, group: str, stored: dict | None = None) -> dict[str, str]:
    """Where each threshold of ``cls`` that this run set came from, as the result JSON's
    ``thresholds.set_by`` (``{"verify.spin_radius_pct": "the job file"}``; the report
    says it beside the limit): a ``--limit`` given, else a key of the job file
    (``args.config_settings``), else an option given on the command line (one whose value is
    not its default; with options that default to None, any given). ``stored``: the result's own record, kept for the
    thresholds this run did not set."""
    import dataclasses
    job_keys = {str(k).replace("-", "_") for k in getattr(args, "config_settings", None) or []}
    limits = given_limits(args)
    out = {k: v for k, v in (stored or {}).items() if str(k).startswith(group + ".")}
    for f in dataclasses.fields(cls):
        v = getattr(args, prefix + f.name, None)
        if f.name in limits:
            out[f"{group}.{f.name}"] = "the command line"
        elif f.name in job_keys:
            out[f"{group}.{f.name}"] = "the job file"
        elif v is not None and v != f.default:
            out[f"{group}.{f.name}"] = "the command line"
    return out


def pdf_output(text: str) -> OutputPath:
    """argparse type: the PDF of the HTML report. It is printed by headless Chromium, so a
    missing browser is refused here, before the run, naming what to install."""
    from ..report.pdf import ChromiumNotFound, find_chromium
    path = output_file(text)
    try:
        find_chromium()
    except ChromiumNotFound as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return path


def add_pdf_arg(p) -> None:
    """--pdf OUT.pdf: the report printed to PDF as well (docs/report.md)."""
    p.add_argument("--pdf", type=pdf_output, metavar="OUT.pdf", help="also print the report to PDF (Chromium)")


def add_comment_arg(p) -> None:
    """--comment-prefix TEXT: lines of the input tables that start with TEXT are comments.

    Off by default: a table's rows are data, and a line label like ``#3`` keeps its fixes
    (docs/survey-table.md)."""
    p.add_argument("--comment-prefix", metavar="TEXT", type=_nonempty,
                   help="skip lines that start with TEXT")


def comment_prefix(args) -> str | None:
    """The --comment-prefix of the parsed options (None when the command has none or it is not given)."""
    return getattr(args, "comment_prefix", None)


def add_fit_args(g, *, loss_scale_default: str, reject_aliases: tuple[str, ...] = (), what: str = "") -> None:
    """The fit options every estimator shares, by one set of names (docs/least-squares.md,
    "How the fit runs"): --loss, --loss-scale, --reject-sigma (with the command's former
    name as an alias)."""
    from ..estimate.backbone import LOSSES
    g.add_argument("--loss", choices=LOSSES, default="huber", metavar="LOSS",
                   help=f"{what}robust loss: {', '.join(LOSSES)}")
    g.add_argument("--loss-scale", type=number(_check.K_SIGMA), default=None, metavar="K",
                   help=f"{what}loss threshold ({loss_scale_default})")
    g.add_argument("--reject-sigma", *reject_aliases, dest="reject_sigma", type=number(_check.REJECT_SIGMA),
                   default=4.0, metavar="K", help=f"{what}reject beyond K spreads (4; 0: none)")


def fit_options(args) -> dict:
    """Estimator settings of :func:`add_fit_args`' options (--reject-sigma 0: None, no rejection)."""
    out = {"loss": args.loss, "reject_sigma": args.reject_sigma or None}
    if args.loss_scale is not None:
        out["loss_scale"] = args.loss_scale
    return out


# ---- the transponder: a height or a depth ------------------------------------------------------

def add_transponder_args(p, *, required: bool, transponder_from: bool = False, what: str = "") -> None:
    """--transponder E,N,U or --transponder-depth E,N,D (and, for calibrate,
    --transponder-from BOXIN.json): one of them, required or not. The depth is converted to
    U at the command line's edge (:func:`transponder_from_depth`); the commands see E,N,U.
    ``what``: the end of --transponder's help (`` (default: the result's)``)."""
    g = p.add_mutually_exclusive_group(required=required)
    g.add_argument("--transponder", type=position, metavar="E,N,U",
                   help=f"transponder, U up{what}" if what else "transponder in the grid, U up")
    g.add_argument("--transponder-depth", type=position_depth, metavar="E,N,D",
                   help="the same, D the depth below the surface")
    if transponder_from:
        g.add_argument("--transponder-from", type=input_file, metavar="BOXIN.json",
                       help="the transponder of a box-in result")


def transponder_from_depth(args) -> str | None:
    """Turn --transponder-depth E,N,D into --transponder E,N,U in ``args`` (U = the sea
    surface's grid height, --surface-height or 0, minus D); returns a note saying so, or None."""
    end = getattr(args, "transponder_depth", None)
    if end is None:
        return None
    surface = getattr(args, "surface_height", None) or 0.0
    e, n, d = end
    u = surface - d
    why = _check.HEIGHT_M.problem(u)
    if why is not None:
        raise UsageError(f"--transponder-depth: the height {u:g} m (sea surface {surface:g} m - depth {d:g} m) {why}")
    args.transponder = (e, n, u)
    return (f"transponder {e:.3f}, {n:.3f} at depth {d:g} m below the sea surface (grid height {surface:g} m): "
            f"U = {u:.3f} m")


# ---- tables as systems export them -------------------------------------------------------------

def column_map(known: Iterable[str], what: str) -> Callable[[str], dict]:
    """argparse type: 'NAME=COLUMN,NAME=COLUMN' (a mapping in a job file) of canonical names
    (``known``) to the table's column names; 'NAME=' says the table has no such column."""
    known = tuple(known)

    def parse(text) -> dict:
        if isinstance(text, Mapping):
            items = [(str(k), v) for k, v in text.items()]
        else:
            items = []
            for part in comma_fields(str(text)):
                if not part:
                    continue
                if "=" not in part:
                    raise argparse.ArgumentTypeError(f"expected NAME=COLUMN pairs separated by commas (e.g. "
                                                     f"time=Time,heading=Gyro), got {part!r} in {text!r}")
                k, v = part.split("=", 1)
                items.append((stripped(k), stripped(v)))
        out: dict[str, str] = {}
        for k, v in items:
            if k.lower() not in known:
                raise argparse.ArgumentTypeError(f"{k!r} is not a column of {what} ({', '.join(known)})")
            if not isinstance(v, str):
                raise argparse.ArgumentTypeError(f"{k}: the column name must be text, got {v!r}")
            if k.lower() in out:
                raise argparse.ArgumentTypeError(f"{k.lower()} is mapped twice")
            out[k.lower()] = v
        return out
    parse.__name__ = "column_map"
    parse.__dict__["mapping"] = True            # a job file may give a TOML table
    return parse


def _table_format_field(name: str):
    """argparse type: one text field of usblcal.read._table.TableFormat (``delimiter``,
    ``time_format``), checked by TableFormat itself."""
    def parse(text: str) -> str:
        from ..read._table import TableFormat
        try:
            given: dict[str, Any] = {name: text}
            value = getattr(TableFormat(**given), name)
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        assert value is not None  # given, so set
        return value
    parse.__name__ = name           # argparse names the type in its messages
    return parse


_delimiter, _time_format = _table_format_field("delimiter"), _table_format_field("time_format")


def _fix_axes(text: str) -> tuple[str, str, str]:
    from ..read.survey import parse_fix_axes
    try:
        return parse_fix_axes(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_ping_columns_arg(g) -> None:
    """--ping-columns: the column mapping of a ping table a command reads besides its own."""
    from ..read.pings import PING_SPECS
    g.add_argument("--ping-columns", type=column_map(PING_SPECS, "the ping table"), metavar="NAME=COLUMN,...",
                   help="the same as --columns for the ping table")


def add_table_args(p, *, main: str | None = "survey", pings: bool = False, svp: bool = False, title: str = ""):
    """The readers' settings of a command's tables (docs/survey-table.md, "Tables as systems
    export them"): ``main`` the table its --columns maps ('survey' or 'pings'; None: no
    --columns), ``pings``: the command also reads a ping table (its --time-format and
    --angle-units apply; --ping-columns is :func:`add_ping_columns_arg`), ``svp``:
    --svp-columns for its profile. ``title``: the group's (default: the tables' layout);
    returns the group."""
    from ..read.pings import PING_SPECS
    from ..read.survey import FIX_FORM_SPECS, SURVEY_SPECS
    from ..read.svp import SVP_CAST_SPECS
    g = p.add_argument_group(title or "the tables' layout (docs/survey-table.md)")
    if main is not None:
        known, what = ({**SURVEY_SPECS, **FIX_FORM_SPECS}, "the survey table") if main == "survey" else \
            (PING_SPECS, "the ping table")
        g.add_argument("--columns", type=column_map(known, what), metavar="NAME=COLUMN,...",
                       help="columns named otherwise: time=UTC,...")
    if svp:
        g.add_argument("--svp-columns", type=column_map(SVP_CAST_SPECS, "a sound-velocity profile"),
                       metavar="NAME=COLUMN,...", help="the same for the profile of --svp")
    g.add_argument("--delimiter", type=_delimiter, metavar="CHAR", help="CSV field delimiter (default: sniffed)")
    g.add_argument("--decimal-comma", action="store_true", help="numbers have a decimal comma (1,5)")
    if main is not None or pings:
        g.add_argument("--time-format", type=_time_format, metavar="FORMAT",
                       help="strftime format of text times (UTC)")
        g.add_argument("--angle-units", choices=("deg", "rad"), default="deg",
                       help="heading, pitch, roll unit (default deg)")
    if main == "survey":
        g.add_argument("--fix-axes", type=_fix_axes, metavar="AXES",
                       help="fixes' axes (default starboard,forward,up)")
    return g


def add_fixes_args(p, *, tables: str = "the survey's", group=None) -> None:
    """The form of the survey table's fixes (docs/survey-table.md, "The fixes' form"):
    --fixes raw|levelled|north-up|position, --levelled (another name for --fixes levelled),
    and the position form's --position-lever-arm. The reader turns every form into fixes in
    the transceiver frame (:func:`survey_reading` passes them on). The position form keeps the
    alignment the navigation software applied in them, as a USBL system's corrected fixes do:
    --current-alignment says what it was, and the value to enter is composed from it.
    ``group``: the argument group to add them to (default: a group of their own)."""
    from ..read.survey import FIXES_FORMS
    g = group if group is not None else p.add_argument_group("the fixes' form (docs/survey-table.md)")
    g.add_argument("--fixes", choices=FIXES_FORMS, metavar="FORM",
                   help=", ".join(f for f in FIXES_FORMS if f != "raw") + "; default raw")
    g.add_argument("--levelled", action="store_true", help=argparse.SUPPRESS)     # --fixes levelled
    g.add_argument("--position-lever-arm", type=lever_arm, metavar="X,Y,Z",
                   help="--fixes position: the software's lever arm")


def fixes_reading(args) -> dict:
    """read_survey's fixes settings from :func:`add_fixes_args`' options (empty when the command
    has none). --levelled with another --fixes is a usage error; --fixes position takes the
    lever arm of --position-lever-arm, else --lever-arm, else is refused."""
    if not hasattr(args, "fixes"):
        return {}
    form, levelled = args.fixes, bool(getattr(args, "levelled", False))
    if levelled and form not in (None, "levelled"):
        raise UsageError(f"--levelled is --fixes levelled: it contradicts --fixes {form} (give one)")
    form = "levelled" if levelled else (form or "raw")
    lever = getattr(args, "position_lever_arm", None)
    if form != "position":
        if lever is not None:
            raise UsageError(f"--position-lever-arm goes with --fixes position (the fixes are {form} here)")
        return {"fixes": form}
    if lever is None:
        lever = getattr(args, "lever_arm", None)
    if lever is None:
        raise UsageError("--fixes position needs the lever arm the navigation software used to compute the "
                         "transponder positions: --position-lever-arm X,Y,Z (antenna -> transceiver, body frame, m; "
                         "0,0,0 when it used none)")
    # the software's alignment stays in the fixes (a residual follows, composed with
    # --current-alignment like any corrected fixes): it is not undone here
    return {"fixes": form, "position_lever_arm_b": lever}


def _common(args) -> dict:
    return {"comment_prefix": comment_prefix(args), "delimiter": getattr(args, "delimiter", None),
            "decimal_comma": bool(getattr(args, "decimal_comma", False))}


def survey_reading(args, **extra) -> dict:
    """read_survey's settings from the parsed options (``extra``: more, e.g. keep_columns)."""
    return {**_common(args), "columns": getattr(args, "columns", None) or None,
            "time_format": getattr(args, "time_format", None), "angle_units": getattr(args, "angle_units", "deg"),
            "fix_axes": getattr(args, "fix_axes", None), **fixes_reading(args), **extra}


def ping_reading(args, *, main: bool) -> dict:
    """read_pings' settings (``main``: the ping table is the command's own, mapped by
    --columns; else by --ping-columns)."""
    cols = getattr(args, "columns" if main else "ping_columns", None)
    return {**_common(args), "columns": cols or None, "time_format": getattr(args, "time_format", None),
            "angle_units": getattr(args, "angle_units", "deg")}


def add_svp_extend_arg(g) -> None:
    """--svp-extend: hold the profile's end speeds beyond its depths (docs/sound-speed.md)."""
    from ..read.svp import MAX_EXTRAPOLATION_M
    g.add_argument("--svp-extend", action="store_true",
                   help=f"hold end speeds past the profile (not {MAX_EXTRAPOLATION_M:g} m)")


def svp_reading(args) -> dict:
    """read_svp's settings."""
    return {**_common(args), "columns": getattr(args, "svp_columns", None) or None}


def read_table(reader: Callable, name: str, source, **settings):
    """``reader(source, **settings)`` (read_survey, read_pings, read_svp), then print how the
    table was read (:func:`reading_note`) and each column that looks like a misspelt
    optional one (the reader's ColumnWarning) as a warning line."""
    import warnings

    from ..read._table import ColumnWarning
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ColumnWarning)
        table = reader(source, **settings)
    note = reading_note(name, getattr(table, "meta", {}).get("reading"))
    if note:
        print(note)
    for w in caught:
        if issubclass(w.category, ColumnWarning):
            print(f"warning: {w.message}")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return table


def reading_note(name: str, reading: dict | None) -> str | None:
    """One line saying how a table was read when it was not the canonical table as written
    (another delimiter, columns mapped or named otherwise, columns not used, conversions);
    None when it was."""
    if not reading:
        return None
    parts = []
    d = reading.get("delimiter")
    if d not in (None, ","):
        parts.append(f"{_DELIM_NAMES.get(d, repr(d))}-delimited")
    if reading.get("decimal_comma"):
        parts.append("decimal commas")
    named = {k: v for k, v in (reading.get("columns") or {}).items() if k != v}
    if named:
        parts.append("columns " + ", ".join(f"{k} <- {v!r}" for k, v in list(named.items())[:12])
                     + (", ..." if len(named) > 12 else ""))
    times = {k: v for k, v in (reading.get("time") or {}).items() if v in ("date and time of day", "format")}
    if times:
        fmt = reading.get("time_format")
        parts.append("times " + ("from the date and time of day" if "date and time of day" in times.values() else "")
                     + (f" in format {fmt!r}" if fmt else ""))
    if reading.get("angle_units") == "rad":
        parts.append("angles in radians, converted to degrees")
    fixes = reading.get("fixes") or {}
    if fixes.get("form") not in (None, "raw"):
        from ..read.survey import describe_fixes
        parts.append(describe_fixes(fixes))
    axes = reading.get("fix_axes")
    if axes and list(axes) != ["starboard", "forward", "up"]:
        parts.append(f"fixes along {','.join(axes)}, turned into starboard,forward,up")
    ignored = reading.get("ignored_columns") or []
    if ignored:
        from .._text import shown_list
        parts.append(f"{len(ignored)} column(s) not used: {shown_list(ignored)}")
    return f"read {name}: " + "; ".join(parts) if parts else None


_DELIM_NAMES = {";": "semicolon", "\t": "tab", "|": "vertical-bar"}
