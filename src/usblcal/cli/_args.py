"""Argument types shared by the sub-commands.

Numbers: :func:`number`, :func:`integer` and :func:`vector3` refuse nan, inf and values
outside the plausible range of their quantity (``usblcal._check``), so a bad option is an
argparse error naming it (exit 2) before anything is read. Paths: :func:`input_file`,
:func:`output_file`, :func:`output_text` (``-``: standard output) and :func:`output_dir`
mark which arguments are read and which are written; ``main`` checks them all
(``cli._preflight``) before the command runs.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Sequence

from .. import _check
from .._check import FINITE, Range

__all__ = ["add_comment_arg", "comment_prefix", "add_fit_args", "fit_options", "number", "integer", "vector3", "line_extent", "triple", "position", "lever_arm", "angles", "InputPath", "OutputPath",
           "OutputDir", "input_file", "output", "output_file", "output_text", "output_table", "output_dir",
           "as_output"]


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
    parse.range = rng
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
        a, b = (float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        raise _bad("expected two comma-separated numbers START,END", text) from None
    for v in (a, b):
        why = _check.DISTANCE_SIGNED_M.problem(v)
        if why is not None:
            raise _bad(f"{v:g} {why}", text)
    if not b > a:
        raise _bad("END must exceed START", text)
    return a, b


def vector3(rng: Range | Sequence[Range] = FINITE, what: str = "numbers") -> Callable[[str], tuple[float, float, float]]:
    """argparse type: 'A,B,C' into three floats, each inside its range."""
    rngs = [rng] * 3 if isinstance(rng, Range) else list(rng)

    def parse(text: str) -> tuple[float, float, float]:
        parts = text.replace(" ", "").split(",")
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
    parse.range = rngs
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
    parse.stdout_ok, parse.table = stdout, table
    return parse


#: a file (JSON, HTML, PNG, ...) that cannot go to standard output
output_file = output()
#: a text file; '-' writes it to standard output
output_text = output(stdout=True)
#: a CSV or Parquet table
output_table = output(table=True)


def as_output(path: str, like: Callable[[str], OutputPath] = output_file) -> OutputPath:
    """A derived output path (a default computed from another option) typed like ``like``."""
    return like(str(path))


def output_dir(text: str) -> OutputDir:
    """argparse type: a folder to write into."""
    return OutputDir(_nonempty(text))


def add_comment_arg(p) -> None:
    """--comment-prefix TEXT: lines of the input tables that start with TEXT are comments.

    Off by default: a table's rows are data, and a line label like ``#3`` keeps its fixes
    (docs/survey-table.md)."""
    p.add_argument("--comment-prefix", metavar="TEXT", type=_nonempty,
                   help="skip lines of the input tables (survey, pings, SVP, line windows) that start with TEXT "
                        "(default: none; every row is data)")


def comment_prefix(args) -> str | None:
    """The --comment-prefix of the parsed options (None when the command has none or it is not given)."""
    return getattr(args, "comment_prefix", None)


def add_fit_args(g, *, loss_scale_default: str, reject_aliases: tuple[str, ...] = (), what: str = "") -> None:
    """The fit options every estimator shares, by one set of names (docs/least-squares.md,
    "How the fit runs"): --loss, --loss-scale, --reject-sigma (with the command's former
    name as an alias)."""
    from ..estimate.backbone import LOSSES
    g.add_argument("--loss", choices=LOSSES, default="huber", help=f"{what}robust loss of the first stage (default huber)")
    g.add_argument("--loss-scale", type=number(_check.K_SIGMA), default=None, metavar="K",
                   help=f"{what}robust loss threshold, in robust spreads of the residuals (default {loss_scale_default})")
    g.add_argument("--reject-sigma", *reject_aliases, dest="reject_sigma", type=number(_check.REJECT_SIGMA), default=4.0,
                   metavar="K", help=f"{what}reject what exceeds K robust spreads of the residuals (default 4; 0: no "
                                     f"rejection, the robust fit is final)")


def fit_options(args) -> dict:
    """Estimator settings of :func:`add_fit_args`' options (--reject-sigma 0: None, no rejection)."""
    out = {"loss": args.loss, "reject_sigma": args.reject_sigma or None}
    if args.loss_scale is not None:
        out["loss_scale"] = args.loss_scale
    return out
