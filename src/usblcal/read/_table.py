"""Opening and validating the project's tables (survey, ping table, sound-velocity profile).

One path is one file: it is opened as given, never expanded as a glob pattern (``[1]`` and
``*`` are ordinary characters of a file name), and a directory is refused as such. A CSV
keeps every line unless the caller names a comment prefix. Numbers are converted and
checked column by column by polars' streaming engine, so a large table is never held as
Python objects and a corrupt one does not blow up memory; only the rows that are reported
are looked at again. Every problem found is counted by column and reason, and a message
shows at most :data:`MAX_EXAMPLES` rows of each of at most :data:`MAX_PROBLEMS` kinds, with
file text escaped and cut (:func:`usblcal._text.printable`).

A table as a system exported it is read through a :class:`TableFormat`: its columns are
found by name case-insensitively or through a mapping (canonical name -> the table's
column), columns the table has beyond the known ones are kept aside and named, never
refused; the delimiter is sniffed from the header (or given); decimal commas, times as a
date and a time of day or in a given format, and angles in radians are converted here,
once, so what leaves the reader is always the canonical table (docs/survey-table.md).

Before its data are read, a file is checked against :class:`TableLimits` (docs/limits.md):
a Parquet file's footer is decoded and bounded in Python (:mod:`._parquet`), so polars never
allocates for a row count or a size a corrupt footer claims; a CSV file's line count and
longest line are found in one bounded pass. Whatever polars still raises, a panic of its
Rust code included, is a :class:`SurveyError` naming the file; so is every error of the
csv module (NUL, a bare carriage return, a stray quote, an over-long field), with its line.
Every field is stripped of white space and zero-width characters
(:data:`usblcal._text.BLANKS`): a field of only these is empty.

A plain CSV table of at most :data:`PLAIN_CSV_MAX_BYTES` (no quote, no carriage return, no
blank line, one header line, numbers written plainly, seconds for times, no decimal commas
or time format) whose every value passes the checks is read without polars, so a command
reading small tables does not import it (``usblcal boxin``; docs/benchmarks.md); every
other table, and any table with a problem to report, is read by polars as above, so the
values and the messages are the same either way (tests/test_reader_plain.py).
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import math
import os
import re
import stat
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._lazy import lazy_module
from .._text import BLANKS, printable, quoted, shown_list, stripped
from ._parquet import DEFAULT_LIMITS, ParquetProblem, TableLimits, check_parquet

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["SurveyError", "ColumnWarning", "near_misses", "Problem", "Number", "Time", "Date", "Label", "Table",
           "TableFormat", "Columns", "open_table", "opened_table", "frame_table", "read_columns", "resolve_columns",
           "reading_info", "row_problem", "check_rows", "scan_csv_structure", "labels_array", "num", "PARQUET_SUFFIXES",
           "MAX_EXAMPLES", "MAX_PROBLEMS", "MAX_LABEL_CHARS", "ISO_TIME_RANGE_S", "SECONDS_RANGE_S", "DELIMITERS",
           "ANGLE_UNITS", "DEFAULT_DATE_TIME_FORMAT", "STDIN_SOURCE", "TableLimits", "DEFAULT_LIMITS"]

PARQUET_SUFFIXES = (".parquet", ".pq")
#: Rows shown for one problem in a message.
MAX_EXAMPLES = 5
#: Kinds of problem (column and reason) listed in one message.
MAX_PROBLEMS = 8
#: Longest line label or transponder id accepted (characters).
MAX_LABEL_CHARS = 64
#: Times given as seconds: any epoch, within +-1e10 s of it (a time in milliseconds is refused).
SECONDS_RANGE_S = (-1e10, 1e10)
#: Times given as ISO-8601 date-times: 1980-01-01 to 2100-01-01 UTC (epoch seconds).
ISO_TIME_RANGE_S = (315532800.0, 4102444800.0)
_HEAD_BYTES = 1 << 16
#: The delimiters sniffed from a header, with their names (``TableFormat.delimiter`` takes either).
DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab", "|": "vertical-bar"}
_DELIMITER_NAMES = {"comma": ",", "semicolon": ";", "tab": "\t", "vertical-bar": "|", "pipe": "|"}
#: Units of the columns in degrees (heading, pitch, roll) a table may give instead.
ANGLE_UNITS = ("deg", "rad")
#: The format of a date column and a time-of-day column joined by one space, when no
#: ``time_format`` is given: ISO dates and 24-hour times, fraction of a second optional.
DEFAULT_DATE_TIME_FORMAT = "%Y-%m-%d %H:%M:%S%.f"
#: How a table read from standard input is named in messages.
STDIN_SOURCE = "<stdin>"
#: The largest plain CSV table read without polars (module docstring), bytes (about 7,000
#: pings): beyond it importing polars and reading with it is the faster.
PLAIN_CSV_MAX_BYTES = 2 << 20
_PLAIN_CSV = True                  # False: every table by polars (tests compare the two ways)
# a number as polars and Python's float read it alike (tests/test_reader_plain.py): ASCII
# digits, one optional point, an optional exponent; no space, underscore, nan or inf
_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_PLAIN_NUMBERS = re.compile(f"{_NUMBER}(?:\n{_NUMBER})*\\Z")     # a column's cells joined by line ends
_DATE_DIRECTIVES = ("%Y", "%y", "%G", "%F", "%D", "%c", "%s", "%+")
_BARE_CR = re.compile(rb"\r(?![\r\n])")         # the last CR of a run not followed by a LF
_TIME_OF_DAY = re.compile(r"^\d{1,2}:\d{2}(:\d{2}([.,]\d*)?)?$")


def _polars_errors() -> tuple[type[BaseException], ...]:
    """What polars raises on a file it cannot read: its errors, a panic of its Rust code
    (``PanicException``, a BaseException), and OSError."""
    return (pl.exceptions.PolarsError, pl.exceptions.PanicException, OSError)


class SurveyError(ValueError):
    """A table that cannot be used, with where: file, row, column, line label.

    ``row`` is the 0-based data row; ``file_line`` the 1-based line of the file where that
    row starts (CSV only, when known); ``problems`` every :class:`Problem` found, when the
    table was checked as a whole. Text from the file is escaped in the message
    (:func:`usblcal._text.printable`); the attributes keep it as it was.
    """

    def __init__(self, message: str, *, path: str | None = None, row: int | None = None,
                 column: str | None = None, line: str | None = None, file_line: int | None = None,
                 problems: tuple[Problem, ...] = ()):
        self.path, self.row, self.column, self.line = path, row, column, line
        self.file_line, self.problems = file_line, tuple(problems)
        where = []
        if path is not None:
            where.append(printable(path, max_chars=300))
        if row is not None:
            where.append(f"row {row + 1} (file line {file_line})" if file_line is not None else f"row {row + 1}")
        if column is not None:
            where.append(f"column {quoted(column)}")
        if line is not None:
            where.append(f"line {quoted(line)}")
        super().__init__(f"{', '.join(where)}: {message}" if where else message)


@dataclass(frozen=True)
class Problem:
    """One kind of problem in a table: ``reason`` in ``column`` (None: the whole row) on
    ``count`` rows, the first of them ``rows`` (0-based data rows, at most MAX_EXAMPLES)
    with ``details`` (one headline per shown row)."""

    reason: str
    column: str | None
    count: int
    rows: tuple[int, ...]
    details: tuple[str, ...]


def num(v) -> str:
    """A number as plain Python text (never ``np.float64(...)``)."""
    v = float(v)
    return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


# --------------------------------------------------------------------------- column specs

@dataclass(frozen=True)
class Number:
    """A numeric column, plausible within [lo, hi] (``lo_open``: lo itself refused)."""

    lo: float
    hi: float
    unit: str
    what: str = "value"
    lo_open: bool = False
    hint: str = ""


@dataclass(frozen=True)
class Time:
    """An epoch column: all seconds, or all ISO-8601 date-times with a date."""


@dataclass(frozen=True)
class Label:
    """A text column (line label, transponder id): not empty, at most MAX_LABEL_CHARS."""

    what: str


@dataclass(frozen=True)
class Date:
    """A date column: with it, every :class:`Time` column of the table holds the time of day
    on that row's date (the date and the time are parsed together, ``TableFormat.time_format``)."""


@dataclass(frozen=True)
class TableFormat:
    """How a table was exported, so that it is read as the canonical table.

    Every setting is a conversion made once, at the reader; what the reader returns is in
    the documented columns, units and frames (docs/survey-table.md, "Tables as systems
    export them"; docs/conventions.md).

    ``columns``: canonical name -> the table's column name, for the columns named otherwise
    (``{"heading": "Gyro", "time": "UTC"}``); names in the table are matched
    case-insensitively and without surrounding spaces; an empty name says the table has no
    such column (a column of that name is then not used). Canonical names not mapped are
    looked up by their own name, case-insensitively. Default: none mapped.
    ``delimiter``: the field delimiter of a CSV table, one character or a name (``comma``,
    ``semicolon``, ``tab``, ``vertical-bar``); default None: sniffed from the header among
    ``, ; tab |``.
    ``decimal_comma``: numbers are written with ',' as the decimal point (``1,5``); needs a
    delimiter other than the comma. Default False.
    ``time_format``: how text times are written, in strftime/chrono directives
    (``%d/%m/%Y %H:%M:%S%.f``; a Python ``.%f`` is read as ``%.f``, a fraction of any length);
    with a date column, the format of the date and the time joined by one space. It must
    hold a date. Times without a ``%z`` offset are UTC. Default None: seconds or ISO-8601
    date-times (with a date column: ISO date and ``HH:MM:SS[.f]``, DEFAULT_DATE_TIME_FORMAT).
    ``angle_units``: ``deg`` (default) or ``rad``, the unit of the columns the canonical table
    has in degrees (heading, pitch, roll; their ``_tx``/``_rx`` forms in a ping table);
    radians are converted to degrees.
    ``keep_columns``: keep the values of the columns not used (``Columns.extra_frame``), so
    that a command can carry them through to its outputs. Default False: they are named only.
    """

    columns: Mapping[str, str] = field(default_factory=dict)
    delimiter: str | None = None
    decimal_comma: bool = False
    time_format: str | None = None
    angle_units: str = "deg"
    keep_columns: bool = False

    def __post_init__(self):
        cols = self.columns if self.columns is not None else {}
        if not isinstance(cols, Mapping):
            raise TypeError(f"columns must be a mapping of canonical name -> column name, got {cols!r}")
        for k, v in cols.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError(f"columns must map names to names (text), got {k!r}: {v!r}")
        object.__setattr__(self, "columns", dict(cols))
        d = self.delimiter
        if d is not None:
            if not isinstance(d, str):
                raise TypeError(f"delimiter must be one character or a name, got {d!r}")
            d = _DELIMITER_NAMES.get(d.strip().lower(), d) if len(d) > 1 else d
            if len(d) != 1 or d in ('"', "\n", "\r"):
                raise ValueError(f"delimiter must be one character other than a quote or a line end, or one of "
                                 f"{', '.join(sorted(_DELIMITER_NAMES))}; got {self.delimiter!r}")
            object.__setattr__(self, "delimiter", d)
        if not isinstance(self.decimal_comma, bool):
            raise TypeError(f"decimal_comma must be True or False, got {self.decimal_comma!r}")
        if self.decimal_comma and self.delimiter == ",":
            raise ValueError("decimal_comma needs a delimiter other than the comma (a ';' or tab-delimited table)")
        f = self.time_format
        if f is not None:
            if not isinstance(f, str) or not f.strip():
                raise ValueError(f"time_format must be a non-empty strftime format, got {f!r}")
            f = f.replace(".%f", "%.f")
            if not any(x in f for x in _DATE_DIRECTIVES):
                raise ValueError(f"time_format {f!r} holds no date (%Y, %y, %F, %D or %s): a time of day alone is "
                                 f"ambiguous at midnight; give the date column as well (its format joined to the "
                                 f"time's by one space)")
            object.__setattr__(self, "time_format", f)
        if self.angle_units not in ANGLE_UNITS:
            raise ValueError(f"angle_units must be one of {', '.join(ANGLE_UNITS)}, got {self.angle_units!r}")
        if not isinstance(self.keep_columns, bool):
            raise TypeError(f"keep_columns must be True or False, got {self.keep_columns!r}")

    @property
    def angle_factor(self) -> float:
        """Degrees per unit of the table's angles (1, or 180/pi for radians)."""
        return 180.0 / math.pi if self.angle_units == "rad" else 1.0


# --------------------------------------------------------------------------- opening

@dataclass
class Table:
    """A table opened for reading: a lazy frame (made on first use: a plain CSV table is read
    without one) and where its rows came from."""

    make_lf: Callable[[], pl.LazyFrame]
    source: str
    kind: str                       # "csv", "parquet" or "frame"
    path: Path | None = None
    eol: bytes = b"\n"
    comment_prefix: str | None = None
    header_line: int = 1
    header: tuple[str, ...] = ()
    delimiter: str = ","
    format: TableFormat = field(default_factory=TableFormat)
    _schema: dict | None = field(default=None, repr=False)
    _lines: dict = field(default_factory=dict, repr=False)     # data row -> file line (None: not found)
    _lf: Any = field(default=None, repr=False)
    _names: tuple[str, ...] | None = field(default=None, repr=False)   # column names known without polars

    @property
    def lf(self) -> pl.LazyFrame:
        """The table as a polars LazyFrame."""
        if self._lf is None:
            self._lf = self.make_lf()
        return self._lf

    def column_names(self) -> list[str]:
        """The table's column names, in its order."""
        return list(self._names) if self._names is not None else [str(c) for c in self.schema]

    @property
    def schema(self) -> dict:
        """Column name -> polars type (read from the header or the Parquet metadata)."""
        if self._schema is None:
            try:
                self._schema = dict(self.lf.collect_schema())
            except _polars_errors() as exc:
                raise self._unreadable(exc) from None
        return self._schema

    def _unreadable(self, exc: BaseException) -> SurveyError:
        if self.kind == "csv":
            scan = scan_csv_structure(self, want=(), full=True)
            if scan.problems:
                return self.problems_error(scan.problems, lead="is not a well-formed CSV table")
        text = str(exc).strip().split("\n")[0]
        fmt = {"csv": "CSV", "parquet": "Parquet"}.get(self.kind, "a table")
        return SurveyError(f"cannot be read as {fmt}: {printable(text, 200)}", path=self.source)

    def file_lines(self, rows) -> dict[int, int]:
        """1-based file line where each of ``rows`` (0-based data rows) starts (CSV only)."""
        rows = [int(r) for r in rows]
        if self.kind != "csv":
            return {}
        need = [r for r in rows if r not in self._lines]
        if need:
            found = scan_csv_structure(self, want=need, full=False).row_lines
            self._lines.update({r: found.get(r) for r in need})
            self._lines.update(found)
        return {r: self._lines[r] for r in rows if self._lines.get(r) is not None}

    def error(self, message: str, *, row: int | None = None, column: str | None = None,
              line: str | None = None) -> SurveyError:
        fl = self.file_lines([row]).get(row) if row is not None else None
        return SurveyError(message, path=self.source, row=row, column=column, line=line, file_line=fl)

    def where(self, row: int) -> str:
        fl = self.file_lines([row]).get(row)
        return f"file line {fl}" if fl is not None else f"row {row + 1}"

    def problems_error(self, problems: list[Problem], lead: str | None = None) -> SurveyError:
        """One error for every problem found: the first in full, then all counted by reason."""
        problems = list(problems)
        self.file_lines([r for p in problems[:MAX_PROBLEMS] for r in p.rows])
        first = problems[0]
        row = first.rows[0] if first.rows else None
        total = sum(p.count for p in problems)
        head = first.details[0] if first.details else first.reason
        if lead:
            head = f"{lead}: {head}"
        if total == 1:
            msg = head
        elif len(problems) == 1:
            msg = f"{head} ({_rows_text(self, first)})"
        else:
            parts = [f"{'column ' + quoted(p.column) + ': ' if p.column else ''}{p.reason}: {_rows_text(self, p)}"
                     for p in problems[:MAX_PROBLEMS]]
            if len(problems) > MAX_PROBLEMS:
                parts.append(f"and {len(problems) - MAX_PROBLEMS} more kinds of problem")
            msg = f"{head}; {total:,} problems in all: " + "; ".join(parts)
        fl = self.file_lines([row]).get(row) if row is not None else None
        return SurveyError(msg, path=self.source, row=row, column=first.column, file_line=fl,
                           problems=tuple(problems))


def _rows_text(t: Table, p: Problem) -> str:
    lines = t.file_lines(p.rows)
    if lines and len(lines) == len(p.rows):
        shown = f"file line{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(lines[r]) for r in p.rows)
    else:
        shown = f"row{'s' if len(p.rows) > 1 else ''} " + ", ".join(str(r + 1) for r in p.rows)
    more = ", ..." if p.count > len(p.rows) else ""
    return f"{p.count:,} {'row' if p.count == 1 else 'rows'}: {shown}{more}"


def frame_table(df: pl.DataFrame | pl.LazyFrame, source: str = "<memory>",
                table_format: TableFormat | None = None) -> Table:
    """A DataFrame given in memory, validated like a file (``table_format``: its column
    mapping, time format and angle units; the delimiter settings do not apply)."""
    return Table(make_lf=df.lazy, source=str(source), kind="frame", format=table_format or TableFormat())


def _is_stream(source) -> bool:
    return hasattr(source, "read") and not isinstance(source, (str, bytes, os.PathLike))


@contextlib.contextmanager
def opened_table(source, *, comment_prefix: str | None = None, table_format: TableFormat | None = None,
                 limits: TableLimits | None = None) -> Iterator[Table]:
    """:func:`open_table` of a path, or of a binary stream (``sys.stdin.buffer``): the stream
    is copied to a private temporary file, removed when the block ends, and named
    :data:`STDIN_SOURCE` (or the stream's ``name`` when it is text) in messages. Parquet
    is recognised in a stream by its ``PAR1`` mark."""
    if not _is_stream(source):
        yield open_table(source, comment_prefix=comment_prefix, table_format=table_format, limits=limits)
        return
    from .._io import spooled
    name = getattr(source, "name", None)
    shown = name if isinstance(name, str) and name != "<stdin>" else STDIN_SOURCE
    with spooled(source) as tmp:
        with open(tmp, "rb") as fh:
            parquet = fh.read(4) == b"PAR1"
        yield open_table(tmp, comment_prefix=comment_prefix, table_format=table_format, limits=limits,
                         _source=shown, _parquet=parquet)


def open_table(path: str | os.PathLike, *, comment_prefix: str | None = None, table_format: TableFormat | None = None,
               limits: TableLimits | None = None, _source: str | None = None, _parquet: bool | None = None) -> Table:
    """Open exactly the file ``path`` (CSV, or Parquet by the suffix .parquet / .pq).

    Never a glob pattern; a directory, an empty file, a compressed or UTF-16 file and other
    unreadable files are refused with a message that says what was found. ``comment_prefix``:
    lines starting with it are comments (CSV only; default None: every line is data).
    ``table_format``: how the table was exported (:class:`TableFormat`: the delimiter,
    sniffed from the header among ``, ; tab |`` unless given, the column mapping, ...).
    ``limits``: the bounds on the file (:class:`TableLimits`; default :data:`DEFAULT_LIMITS`),
    checked before its data are read: a Parquet file's footer (rows, columns, row groups,
    sizes, every offset), a CSV file's line count and longest line.
    """
    lim = DEFAULT_LIMITS if limits is None else limits
    if not isinstance(lim, TableLimits):
        raise TypeError(f"limits must be a TableLimits, got {lim!r}")
    if comment_prefix is not None and not (isinstance(comment_prefix, str) and 1 <= len(comment_prefix) <= 5):
        raise ValueError(f"comment_prefix must be None or a string of 1 to 5 characters, got {comment_prefix!r}")
    fmt = table_format or TableFormat()
    if not isinstance(fmt, TableFormat):
        raise TypeError(f"table_format must be a TableFormat, got {fmt!r}")
    p = Path(path)
    source = str(p) if _source is None else _source
    is_parquet = p.suffix.lower() in PARQUET_SUFFIXES if _parquet is None else _parquet
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise SurveyError("file not found", path=source) from None
    except NotADirectoryError:
        raise SurveyError("file not found (a part of the path is not a directory)", path=source) from None
    except PermissionError:
        raise SurveyError("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise SurveyError(f"cannot be opened: {printable(exc.strerror or exc, 200)}", path=source) from None
    if stat.S_ISDIR(st.st_mode):
        raise SurveyError("is a directory, not a table file: give the path of one CSV or Parquet file", path=source)
    try:
        with open(p, "rb") as f:
            head = f.read(_HEAD_BYTES)
    except PermissionError:
        raise SurveyError("cannot be opened: permission denied", path=source) from None
    except OSError as exc:
        raise SurveyError(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None
    # Hand polars an absolute path with globbing off: no pattern, no '~' or URL reading.
    target = str(p.absolute())
    if is_parquet:
        if head[:4] != b"PAR1":             # a Parquet mark at the start: check_parquet says what else is wrong
            found = _what_is(head) or f"it starts with {printable(repr(head[:16]))}"
            raise SurveyError(f"is not a Parquet file ({found}); a name ending in .parquet or .pq is read as Parquet",
                              path=source)
        try:
            check_parquet(p, st.st_size, lim)
        except ParquetProblem as exc:
            raise SurveyError(f"cannot be read as Parquet: {exc}", path=source) from None
        except OSError as exc:
            raise SurveyError(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None

        def scan_parquet():
            try:
                return pl.scan_parquet(target, glob=False, hive_partitioning=False)
            except _polars_errors() as exc:
                raise SurveyError(f"cannot be read as Parquet: {printable(str(exc).strip(), 200)}",
                                  path=source) from None
        return Table(make_lf=scan_parquet, source=source, kind="parquet", path=p, format=fmt)
    eol, header_line, header, delim = _sniff_csv(head, source, comment_prefix, complete=st.st_size <= len(head),
                                                 delimiter=fmt.delimiter)
    if fmt.decimal_comma and delim == ",":
        raise SurveyError("decimal commas were asked for, but the table is comma-delimited: a ',' cannot be both the "
                          "delimiter and the decimal point", path=source)
    if len(header) > lim.max_columns:
        raise SurveyError(f"the header has {len(header):,} columns, more than the {lim.max_columns:,} accepted "
                          f"(TableLimits.max_columns)", path=source)
    _check_csv_bounds(p, st.st_size, eol, header_line, lim, source)

    double_cr = eol == b"\n" and b"\r\r\n" in head

    def scan():
        lf = pl.scan_csv(target, infer_schema=False, glob=False, comment_prefix=comment_prefix, separator=delim,
                         eol_char=eol.decode(), raise_if_empty=False)
        if double_cr:       # polars takes one '\r' off a line end: '\r\r\n' is read as '\r\n' by taking the other
            lf = lf.rename(lambda c: c.rstrip("\r"))
            last = header[-1].rstrip("\r") if header else None
            if last:
                lf = lf.with_columns(pl.col(last).str.strip_chars_end("\r"))
        return lf
    return Table(make_lf=scan, source=source, kind="csv", path=p, eol=eol, comment_prefix=comment_prefix,
                 header_line=header_line, header=tuple(header), delimiter=delim, format=fmt)


def _check_csv_bounds(path: Path, size: int, eol: bytes, header_line: int, lim: TableLimits, source: str) -> None:
    """Refuse a CSV file with a line longer than ``lim.max_line_bytes`` or more data lines
    than ``lim.max_rows``, in one pass of bounded memory over its bytes (a file too small
    to break either is not read)."""
    if size <= lim.max_line_bytes and size <= lim.max_rows:
        return
    end = eol[0]
    lines = 0           # line ends seen
    run = 0             # bytes of the current line so far
    try:
        with open(path, "rb") as f:
            while True:
                chunk = f.read(1 << 24)
                if not chunk:
                    break
                idx = np.flatnonzero(np.frombuffer(chunk, np.uint8) == end)
                if idx.size == 0:
                    run += len(chunk)
                else:
                    lengths = np.diff(idx, prepend=-1) - 1
                    lengths[0] += run
                    long_ = np.flatnonzero(lengths > lim.max_line_bytes)
                    if long_.size:
                        run = int(lengths[long_[0]])
                        lines += int(long_[0])
                        break
                    lines += int(idx.size)
                    run = len(chunk) - 1 - int(idx[-1])
                if run > lim.max_line_bytes:
                    break
                if lines - header_line > lim.max_rows:
                    break
    except OSError as exc:
        raise SurveyError(f"cannot be read: {printable(exc.strerror or exc, 200)}", path=source) from None
    if run and run <= lim.max_line_bytes and lines - header_line <= lim.max_rows:
        lines += 1                      # the last line, without a line end
    if lines - header_line > lim.max_rows:
        raise SurveyError(f"it has more than {lim.max_rows:,} lines of data, the most accepted "
                          f"(TableLimits.max_rows)", path=source)
    if run > lim.max_line_bytes:
        raise SurveyError(f"file line {lines + 1:,} is longer than {lim.max_line_bytes:,} bytes, the most accepted "
                          f"(TableLimits.max_line_bytes): is this a CSV table?", path=source)


def _what_is(head: bytes) -> str | None:
    """What a file that is not a text table looks like, from its first bytes."""
    if head.startswith(b"\x1f\x8b"):
        return "it is gzip-compressed: decompress it first"
    if head.startswith(b"PK\x03\x04"):
        return "it is a zip archive (an Excel .xlsx workbook?): export the sheet as CSV"
    if head.startswith(b"\xd0\xcf\x11\xe0"):
        return "it is an old Excel/Office file: export the sheet as CSV"
    if head.startswith(b"PAR1"):
        return "it is a Parquet file: name it .parquet"
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if head.startswith(bom):
            return f"it is {name} text (byte-order mark {bom.hex(' ').upper()}): save it as UTF-8"
    first = head.split(b"\n", 1)[0]
    if b"\x00" in first:
        if first[1::2].count(0) > len(first) // 4 or first[0::2].count(0) > len(first) // 4:
            return "it looks like UTF-16 text (every other byte is zero): save it as UTF-8"
        return "its first line holds NUL bytes: it is a binary file, not a CSV table"
    return None


def _sniff_csv(head: bytes, source: str, comment_prefix: str | None, *, complete: bool, delimiter: str | None = None):
    """Line end, header line number, header names and delimiter, or a clear refusal."""
    if not head:
        raise SurveyError("the file is empty (a CSV table starts with a header line of column names)", path=source)
    found = _what_is(head)
    if found and not found.startswith("it is a Parquet"):
        raise SurveyError(f"cannot be read as a CSV table: {found}; usblcal reads UTF-8 delimited text tables",
                          path=source)
    if found:
        raise SurveyError(f"cannot be read as a CSV table: {found}", path=source)
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    # CR alone ends the lines if bare CRs outnumber LFs: a run of CRs before a LF ('\r\n', and
    # '\r\r\n' of a file converted to CRLF twice) is part of a LF line end, and a stray CR
    # inside a line of a LF file does not make it a CR file
    bare_cr = len(_BARE_CR.findall(head))
    eol = b"\r" if bare_cr > head.count(b"\n") else b"\n"
    lines = head.split(eol)
    if len(lines) == 1 and not complete:
        raise SurveyError(f"no line end in the first {len(head):,} bytes: this is not a CSV table with a header line",
                          path=source)
    if not complete:
        lines = lines[:-1]                  # the last piece may be cut
    cp = comment_prefix.encode() if comment_prefix else None
    for k, raw in enumerate(lines, start=1):
        raw = raw.rstrip(b"\r")
        if not raw.strip() or (cp and raw.startswith(cp)):
            continue
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise SurveyError(f"file line {k} (the header) is not UTF-8 text (byte {exc.start + 1} is "
                              f"0x{raw[exc.start]:02X}); usblcal reads UTF-8 tables: save the file as UTF-8",
                              path=source) from None
        following = []
        for raw2 in lines[k:k + 20]:
            raw2 = raw2.rstrip(b"\r")
            if raw2.strip() and not (cp and raw2.startswith(cp)):
                following.append(raw2.decode("utf-8", errors="replace"))
        delim = delimiter if delimiter is not None else _sniff_delimiter(text, following, source)
        try:
            names = _split(text, delim)
        except csv.Error as exc:
            raise SurveyError(f"file line {k} (the header) is not a well-formed CSV line: it {_csv_reason(exc)}",
                              path=source) from None
        return eol, k, names, delim
    raise SurveyError("the file has no header line (only blank or comment lines)", path=source)


def _split(text: str, delim: str) -> list[str]:
    """The fields of one CSV record (csv.Error if the csv module cannot split it, or a
    quote is stray: ``strict``)."""
    return next(csv.reader([text], delimiter=delim, strict=True), [])


def _csv_reason(exc: csv.Error) -> str:
    """What the csv module's error says, in the words of a message ("it ...")."""
    text = str(exc)
    if "NUL" in text:
        return "holds a NUL byte (a binary file, or files joined with padding?)"
    if "new-line" in text:
        return ("holds a carriage return inside the line (a bare CR, or line ends of mixed kinds: save the file "
                "with one kind of line end)")
    if "field limit" in text:
        return f"holds a field longer than {csv.field_size_limit():,} characters"
    if "expected after" in text or "end of data" in text:
        return "holds a stray '\"': a quoted field's closing quote is not followed by the delimiter or the line end"
    return f"cannot be split into fields ({printable(text, 120)})"


def _fields(text: str, d: str) -> int:
    try:
        return len(_split(text, d))
    except csv.Error:
        return -1


def _sniff_delimiter(header: str, following: list[str], source: str) -> str:
    """The delimiter among DELIMITERS that splits the header into the most fields, every
    one of the next data lines into as many; the comma when none splits the header."""
    fits = {}
    for d in DELIMITERS:
        n = _fields(header, d)
        if n >= 2 and all(_fields(x, d) == n for x in following):
            fits[d] = n
    if not fits:
        split = [d for d in DELIMITERS if _fields(header, d) >= 2]
        if len(split) == 1 or not split:
            return split[0] if split else ","
        raise SurveyError(f"cannot tell the delimiter: the header {quoted(header, 60)} splits at "
                          f"{' and at '.join(repr(d) for d in split)}, and the data lines below it agree with "
                          f"neither; give the delimiter (delimiter=, --delimiter)", path=source)
    best = max(fits.values())
    top = [d for d, n in fits.items() if n == best]
    if len(top) > 1:
        raise SurveyError(f"cannot tell the delimiter: the header {quoted(header, 60)} splits into {best} fields at "
                          f"{' and at '.join(repr(d) for d in top)}; give the delimiter (delimiter=, --delimiter)",
                          path=source)
    return top[0]


# --------------------------------------------------------------------------- structure scan

@dataclass
class _Scan:
    row_lines: dict
    problems: list


def _physical_lines(f, eol: bytes):
    pending: list[bytes] = []
    while True:
        chunk = f.read(1 << 20)
        if not chunk:
            break
        parts = chunk.split(eol)
        if len(parts) == 1:
            pending.append(chunk)
            continue
        pending.append(parts[0])
        yield b"".join(pending)
        yield from parts[1:-1]
        pending = [parts[-1]]
    last = b"".join(pending)
    if last:
        yield last


def scan_csv_structure(t: Table, *, want, full: bool) -> _Scan:
    """Walk the CSV once (bytes, no frame): the file line of each wanted data row and, with
    ``full``, every row whose field count differs from the header's, blank lines, bytes
    that are not UTF-8 and an unterminated quote, counted, the first rows kept."""
    want = set(int(r) for r in want)
    row_lines: dict[int, int] = {}
    ncols = len(t.header)
    cp = t.comment_prefix.encode() if t.comment_prefix else None
    strip_cr = t.eol == b"\n"          # every '\r' before the '\n': '\r\r\n' ends a line as '\r\n' does
    kinds: dict[str, list] = {}

    def add(reason, row, line, detail):
        k = kinds.setdefault(reason, [0, [], []])
        k[0] += 1
        if len(k[1]) < MAX_EXAMPLES:
            k[1].append(row)
            k[2].append(detail)
            row_lines[row] = line

    row = -1
    lineno = 0
    parts: list[bytes] | None = None   # the physical lines of the record being read
    quotes = 0                          # the quotes in them (counted once a line: linear in the file)
    start = 0
    assert t.path is not None   # a CSV table is a file (a stream is spooled to one first)
    try:
        f = open(t.path, "rb")
    except OSError:
        return _Scan({}, [])
    with f:
        for line in _physical_lines(f, t.eol):
            lineno += 1
            if strip_cr and line.endswith(b"\r"):
                line = line.rstrip(b"\r")
            if parts is None:
                if lineno <= t.header_line:
                    continue
                if cp and line.startswith(cp):
                    continue
                parts, start, quotes = [line], lineno, line.count(b'"')
            else:
                parts.append(line)
                quotes += line.count(b'"')
            if quotes % 2:
                continue                      # inside a quoted field: the record goes on
            rec = parts[0] if len(parts) == 1 else b"\n".join(parts)
            parts = None
            row += 1
            if row in want:
                row_lines[row] = start
                if not full and len(row_lines) >= len(want):
                    break
            if full:
                _check_record(rec, row, start, ncols, add, cp is None, t.delimiter)
    if full and parts is not None:
        add("unterminated quote", row + 1, start, f"a quoted field opened on file line {start} is never closed")
    probs = [Problem(reason=k, column=None, count=v[0], rows=tuple(v[1]), details=tuple(v[2]))
             for k, v in kinds.items()]
    return _Scan(row_lines, probs)


def _check_record(rec: bytes, row: int, line: int, ncols: int, add, comments_off: bool, delim: str = ",") -> None:
    try:
        text = rec.decode("utf-8")
    except UnicodeDecodeError as exc:
        add("not UTF-8 text", row, line, f"file line {line} holds bytes that are not UTF-8 text (byte "
            f"{exc.start + 1} of the row is 0x{rec[exc.start]:02X}); usblcal reads UTF-8 tables: save the file as "
            f"UTF-8")
        return
    if not text:
        add("blank line", row, line, "blank line (no fields): remove it")
        return
    try:
        n = text.count(delim) + 1 if '"' not in text and "\r" not in text else len(_split(text, delim))
    except csv.Error as exc:
        span = rec.count(b"\n")
        where = (f"the record of file lines {line} to {line + span} (joined by its quotes)" if span
                 else f"file line {line}")
        why = (_csv_reason(exc) if not (span and "new-line" in str(exc)) else
               "holds a '\"' inside a field that is not quoted, so a line end falls inside no quoted field: "
               "quote the whole field or remove the '\"'")
        add("malformed line", row, line, f"{where} {why}")
        return
    if n != ncols:
        hint = ""
        if comments_off and text.lstrip().startswith("#"):
            hint = ("; it starts with '#': if it is a comment, read the table with comment_prefix='#' (usblcal "
                    "keeps every line unless told)")
        add("wrong number of fields", row, line, f"the row has {n} fields, the header has {ncols}{hint}")


# --------------------------------------------------------------------------- column checks

def row_problem(mask: np.ndarray, reason: str, column: str | None, detail) -> Problem | None:
    """A :class:`Problem` of the rows where ``mask`` is true (None when there are none);
    ``detail(row)`` is the headline of one shown row."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    rows = tuple(int(r) for r in idx[:MAX_EXAMPLES])
    return Problem(reason=reason, column=column, count=int(idx.size), rows=rows,
                   details=tuple(detail(r) for r in rows))


def check_rows(t: Table, problems) -> None:
    """Raise one :class:`SurveyError` for all the problems that are not None."""
    found = [p for p in problems if p is not None]
    if found:
        raise t.problems_error(found)


def _norm(name) -> str:
    return stripped(str(name)).casefold()


def resolve_columns(t: Table, specs: dict, required, *, what: str, note: str) -> tuple[dict[str, str], tuple[str, ...]]:
    """Which column of ``t`` is each canonical column of ``specs``, and the table's other columns.

    A name of ``t.format.columns`` (the mapping) is looked up first, exactly, else without
    regard to case and surrounding spaces; every other canonical name by itself, the same
    way. A table column serves one canonical name at most. Returns (canonical -> table
    column, the columns not used, in the table's order); raises a :class:`SurveyError` for
    a mapping that names no column or is ambiguous, and for a missing required column."""
    cols = t.column_names()
    if t.kind == "csv" and len(set(t.header)) != len(t.header):
        dup = next(c for c in t.header if t.header.count(c) > 1)
        raise SurveyError(f"column {quoted(dup)} appears {t.header.count(dup)} times in the header",
                          path=t.source, column=dup)
    bare = [stripped(str(c)) for c in cols]     # names that differ only by blanks or zero-width characters
    if len(set(bare)) != len(bare):
        dup = next(c for c in bare if bare.count(c) > 1)
        same = [c for c, b in zip(cols, bare) if b == dup]
        raise SurveyError(f"columns {shown_list(same)} are one name, {quoted(dup)}, once white space and zero-width "
                          f"characters are stripped: rename or drop all but one", path=t.source, column=same[0])
    known = list(specs)
    mapping = t.format.columns
    bad = [k for k in mapping if k not in specs]
    if bad:
        near = difflib.get_close_matches(bad[0], known, n=1)
        raise SurveyError(f"the column mapping names {shown_list(bad)}, which {'is' if len(bad) == 1 else 'are'} not "
                          f"a column of {what} (its columns: {', '.join(known)})"
                          + (f"; {quoted(bad[0])} may be {quoted(near[0])}" if near else ""), path=t.source)
    sel: dict[str, str] = {}
    owner: dict[str, str] = {}          # table column -> canonical name

    def matches(name: str) -> list[str]:
        free = [c for c in cols if c not in owner]
        if name in free:
            return [name]
        return [c for c in free if _norm(c) == _norm(name)]

    def take(k: str, hits: list[str], given: str) -> None:
        if len(hits) > 1:
            raise SurveyError(f"columns {shown_list(hits)} all match {quoted(given)} (names are matched whatever "
                              f"their case): name the one that is {k} exactly in the column mapping", path=t.source,
                              column=hits[0])
        if hits:
            sel[k] = hits[0]
            owner[hits[0]] = k

    for k, v in mapping.items():
        if not stripped(v):
            continue                    # the table has no such column
        hits = matches(v)
        if not hits:
            other = [c for c in cols if _norm(c) == _norm(v)]
            why = (f"column {quoted(other[0])} is mapped to {owner[other[0]]} already" if other else
                   f"the table has no such column (its columns: {shown_list(cols)})")
            raise SurveyError(f"the column mapping {k}={quoted(v)}: {why}", path=t.source, column=v)
        take(k, hits, v)
    for k in known:
        if k not in mapping:
            take(k, matches(k), k)
    missing = [k for k in required if k not in sel]
    if missing:
        _missing_error(t, cols, owner, missing, required, what, note)
    return sel, tuple(c for c in cols if c not in owner)


class ColumnWarning(UserWarning):
    """A column of the table that is not used but looks like a misspelt optional column."""


def near_misses(extra, absent) -> dict[str, str]:
    """{table column: canonical name} of the unused columns ``extra`` that look like a
    misspelling of one of the canonical names ``absent`` (not found in the table)."""
    out = {}
    for c in extra:
        got = difflib.get_close_matches(_norm(c), list(absent), n=1, cutoff=0.75)
        if got:
            out[c] = got[0]
    return out


def _missing_error(t: Table, cols, owner, missing, required, what: str, note: str) -> None:
    numeric = sum(_is_number(c) for c in cols)
    if t.kind == "csv" and numeric >= max(1, len(cols) // 2):
        raise SurveyError(f"the first line {quoted(t.delimiter.join(cols), 60)} looks like data, not a header: a CSV "
                          f"table starts with a line of column names ({', '.join(required)})", path=t.source)
    hints = []
    if t.kind == "csv" and t.comment_prefix is None and cols and cols[0].lstrip().startswith("#"):
        hints.append("the first line starts with '#': if it is a comment, read the table with "
                     "comment_prefix='#' (usblcal keeps every line unless told)")
    if any(not stripped(c) for c in cols):
        hints.append("the header has an empty column name (a delimiter at the end of the header line?)")
    if t.kind == "csv" and len(cols) == 1 and t.format.delimiter is None:
        hints.append(f"the header did not split at any of {', '.join(repr(d) for d in DELIMITERS)}: give the "
                     f"delimiter")
    free = [c for c in cols if c not in owner]
    by_norm: dict[str, str] = {}
    for c in free:
        by_norm.setdefault(_norm(c), c)
    near: dict[str, str] = {}
    for m in missing:
        got = difflib.get_close_matches(m, list(by_norm), n=1, cutoff=0.6)
        if got and by_norm[got[0]] not in near.values():
            near[m] = by_norm[got[0]]
    if near:
        pairs = list(near.items())[:5]
        hints.append("perhaps " + ", ".join(f"{quoted(c)} is {m}" for m, c in pairs) + ": map "
                     + ("it" if len(pairs) == 1 else "them") + " (--columns "
                     + ",".join(f"{m}={printable(c)}" for m, c in pairs) + ")")
    if free:
        hints.append(f"the table's other columns: {shown_list(free)}")
    hint = f"; {'; '.join(hints)}" if hints else ""
    raise SurveyError(f"missing column(s) {missing}; {what} needs {', '.join(required)} ({note}; names are matched "
                      f"whatever their case, other names are mapped with the column mapping){hint}",
                      path=t.source, column=missing[0])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _is_int(dtype) -> bool:
    return dtype in (pl.Int8, pl.Int16, pl.Int32, pl.Int64, pl.UInt8, pl.UInt16, pl.UInt32, pl.UInt64)


def _kind_of(dtype) -> str:
    if dtype == pl.String:
        return "text"
    if dtype == pl.Boolean:
        return "boolean"
    if dtype.is_numeric():
        return "number"
    if isinstance(dtype, pl.Datetime) or dtype == pl.Datetime:
        return "datetime"
    if dtype == pl.Date:
        return "date"
    if dtype == pl.Time:
        return "time"
    if dtype in (pl.Categorical,) or isinstance(dtype, (pl.Categorical, pl.Enum)):
        return "category"
    return "other"


def _type_error(t: Table, c: str, dtype, need: str) -> SurveyError:
    what = " (every value is empty)" if dtype == pl.Null else ""
    return SurveyError(f"has type {printable(dtype, 60)}{what}; this column must hold {need}", path=t.source,
                       column=c)


def _text(src: str, fmt: TableFormat, *, numbers: bool) -> pl.Expr:
    """A text column's cells, stripped; with decimal commas, ',' read as the decimal point."""
    raw = pl.col(src).cast(pl.String).str.strip_chars(BLANKS)
    return raw.str.replace(",", ".", literal=True) if numbers and fmt.decimal_comma else raw


def _empty(src: str) -> pl.Expr:
    raw = pl.col(src).cast(pl.String).str.strip_chars(BLANKS)
    return raw.is_null() | (raw.str.len_bytes() == 0)


def _time_mode(t: Table, c: str, src: str, dtype, date_src: str | None) -> str:
    """How the time column ``c`` is read: 'date' (with the date column), 'format', or 'auto'
    (seconds or ISO-8601 date-times)."""
    kind = _kind_of(dtype)
    if date_src is not None:
        dkind = _kind_of(t.schema[date_src])
        if kind == "time" and dkind in ("date", "datetime"):
            return "date"
        if kind in ("text", "category") and dkind in ("text", "category", "date"):
            return "date"
        raise SurveyError(f"with the date column {quoted(date_src)} ({printable(t.schema[date_src], 40)}), this column "
                          f"must hold times of day (text, or a Parquet time with a Parquet date), not "
                          f"{printable(dtype, 40)}", path=t.source, column=src)
    if t.format.time_format is not None and kind in ("text", "category"):
        return "format"
    if t.format.time_format is not None and kind == "number":
        raise SurveyError(f"holds numbers, but a time format ({t.format.time_format!r}) was given: a time format is "
                          f"for times written as text; numbers are read as seconds without it", path=t.source,
                          column=src)
    return "auto"


def _parse_datetime(text: pl.Expr, fmt: str) -> pl.Expr:
    """Epoch seconds of ``text`` in the chrono format ``fmt`` (UTC unless it holds %z); null
    where a row does not match."""
    if "%z" in fmt or "%:z" in fmt or "%#z" in fmt:
        dt = text.str.to_datetime(fmt, strict=False, time_unit="us", time_zone="UTC").dt.replace_time_zone(None)
    else:
        dt = text.str.to_datetime(fmt, strict=False, time_unit="us")
    return dt.dt.epoch("us").cast(pl.Float64) / 1e6


def _exprs(t: Table, c: str, src: str, spec, dtype, date_src: str | None) -> list[pl.Expr]:
    """Pass-1 expressions of canonical column ``c`` read from the table's column ``src``:
    values (converted to the canonical unit) and the flags the checks need."""
    col = pl.col(src)
    kind = _kind_of(dtype)
    fmt = t.format
    if isinstance(spec, Number):
        factor = fmt.angle_factor if spec.unit == "degrees" else 1.0
        if kind == "text":
            return [(_text(src, fmt, numbers=True).cast(pl.Float64, strict=False) * factor).alias(f"v:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind == "number":
            return [(col.cast(pl.Float64) * factor).alias(f"v:{c}")]
        raise _type_error(t, src, dtype, f"numbers ({'rad' if factor != 1.0 else spec.unit})")
    if isinstance(spec, Date):
        if kind in ("text", "category", "date", "datetime"):
            return [_empty(src).alias(f"n:{c}")]
        raise _type_error(t, src, dtype, "dates (text, or a Parquet date)")
    if isinstance(spec, Time):
        mode = _time_mode(t, c, src, dtype, date_src)
        if mode == "date" and kind == "time":
            assert date_src is not None  # _time_mode gives "date" only with a date column
            day = pl.col(date_src).cast(pl.Datetime("us")).dt.epoch("us").cast(pl.Float64) / 1e6
            return [(day + col.to_physical().cast(pl.Float64) / 1e9).alias(f"i:{c}"), col.is_null().alias(f"n:{c}")]
        if mode in ("date", "format"):
            text = _text(src, fmt, numbers=fmt.decimal_comma and "," not in (fmt.time_format or ""))
            if mode == "date":
                assert date_src is not None  # _time_mode gives "date" only with a date column
                text = pl.col(date_src).cast(pl.String).str.strip_chars(BLANKS) + pl.lit(" ") + text
            return [_parse_datetime(text, fmt.time_format or DEFAULT_DATE_TIME_FORMAT).alias(f"i:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind in ("text", "category"):   # seconds; ISO-8601 date-times are parsed in a second pass if need be
            return [_text(src, fmt, numbers=True).cast(pl.Float64, strict=False).alias(f"v:{c}"),
                    _empty(src).alias(f"n:{c}")]
        if kind == "number":
            return [col.cast(pl.Float64).alias(f"v:{c}")]
        if kind in ("datetime", "date"):
            dt = col.cast(pl.Datetime("us")) if kind == "date" else col
            if kind == "datetime" and getattr(dtype, "time_zone", None):
                dt = dt.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
            return [(dt.cast(pl.Datetime("us")).dt.epoch("us").cast(pl.Float64) / 1e6).alias(f"i:{c}")]
        if kind == "time":
            raise SurveyError("holds times of day without a date: give the date column as well (named 'date', or "
                              "mapped to it); a time of day alone is ambiguous at midnight", path=t.source, column=src)
        raise _type_error(t, src, dtype, "times: seconds (a number) or ISO-8601 date-times (text or a datetime)")
    if isinstance(spec, Label):
        if kind in ("text", "category") or _is_int(dtype):
            return [col.cast(pl.String).str.strip_chars(BLANKS).cast(pl.Categorical).alias(f"v:{c}")]
        raise _type_error(t, src, dtype, f"text ({spec.what}s) or whole numbers")
    raise TypeError(f"unknown column spec {spec!r}")


def _iso_exprs(src: str, c: str, fmt: TableFormat) -> list[pl.Expr]:
    """Epoch seconds of ISO-8601 date-times with a date (Z or an offset: converted to UTC;
    none: UTC), null where a row is not one; and whether a row starts with a date."""
    raw = _text(src, fmt, numbers=fmt.decimal_comma)
    iso = raw.str.replace(r"Z$", "+00:00")
    tz = iso.str.to_datetime("%Y-%m-%dT%H:%M:%S%.f%z", strict=False, time_unit="us",
                             time_zone="UTC").dt.replace_time_zone(None)
    naive = iso.str.replace(" ", "T").str.to_datetime("%Y-%m-%dT%H:%M:%S%.f", strict=False, time_unit="us")
    dt = pl.when(iso.str.contains(r"[+-]\d\d:?\d\d$")).then(tz).otherwise(naive)
    return [(dt.dt.epoch("us").cast(pl.Float64) / 1e6).alias(f"i:{c}"),
            raw.str.contains(r"^\d{4}-\d\d-\d\d").alias(f"d:{c}")]


def _collect(t: Table, exprs: list[pl.Expr]) -> pl.DataFrame:
    try:
        return t.lf.select(exprs).collect(engine="streaming")
    except _polars_errors() as exc:
        raise t._unreadable(exc) from None


def _raw_text(t: Table, rows, cols) -> dict:
    """{(row, column): cell text} of a few rows of the table's columns (read again, streaming)."""
    rows, cols = sorted(set(rows)), sorted(set(cols))
    if not rows or not cols:
        return {}
    try:
        df = (t.lf.with_row_index("_r").filter(pl.col("_r").is_in(rows))
              .select("_r", *[pl.col(c).cast(pl.String) for c in cols]).collect(engine="streaming"))
    except _polars_errors() as exc:
        raise t._unreadable(exc) from None
    out = {}
    for rec in df.iter_rows(named=True):
        for c in cols:
            out[(rec["_r"], c)] = rec[c]
    return out


@dataclass
class Columns:
    """Validated columns: ``values`` canonical name -> array (floats in the canonical units,
    or str for labels); ``utc`` name -> True where a time column held date-times (converted
    to UTC epoch seconds); ``height`` rows; ``sources`` canonical name -> the table's column
    it was read from; ``extra`` the table's columns not used (in its order); ``extra_frame``
    their values, as read, when ``TableFormat.keep_columns`` (else None); ``time_kinds`` how
    each time column was written ('seconds', 'ISO-8601', 'datetime', 'date and time of day',
    'format'); ``near_misses`` unused columns that look like a missing optional one
    (:func:`near_misses`; each also warned as a :class:`ColumnWarning`)."""

    values: dict
    utc: dict
    height: int
    sources: dict = field(default_factory=dict)
    extra: tuple[str, ...] = ()
    extra_frame: pl.DataFrame | None = None
    time_kinds: dict = field(default_factory=dict)
    near_misses: dict = field(default_factory=dict)


def _plain_cells(t: Table) -> dict[str, list[str]] | None:
    """The columns of a plain CSV table (the module's docstring: no quote, carriage return, NUL
    or byte-order mark, UTF-8, only comment lines before the header, every row as many fields
    as the header, names unique and not empty), each a list of its cells; else None."""
    fmt = t.format
    if (not _PLAIN_CSV or t.kind != "csv" or t.path is None or t.eol != b"\n" or fmt.keep_columns
            or fmt.decimal_comma or fmt.time_format is not None):
        return None
    try:
        if os.stat(t.path).st_size > PLAIN_CSV_MAX_BYTES:
            return None
        data = t.path.read_bytes()
    except OSError:
        return None
    if b'"' in data or b"\r" in data or b"\x00" in data or data.startswith(b"\xef\xbb\xbf"):
        return None
    try:
        lines = data.decode("utf-8").split("\n")
    except UnicodeDecodeError:
        return None
    if lines[-1] == "":
        lines.pop()
    cp, k = t.comment_prefix, t.header_line - 1
    if len(lines) <= k or not all(cp and line.startswith(cp) for line in lines[:k]):
        return None
    names = lines[k].split(t.delimiter)
    if names != list(t.header) or len(set(names)) != len(names) or not all(names):
        return None
    rows = [line.split(t.delimiter) for line in lines[k + 1:] if not (cp and line.startswith(cp))]
    if not rows or any(len(r) != len(names) for r in rows):
        return None
    return dict(zip(names, map(list, zip(*rows))))


def _plain_values(cells: dict[str, list[str]], t: Table, specs: dict, sel: dict[str, str],
                  present: list[str]) -> tuple[dict, dict, int] | None:
    """(values, time kinds, rows) of the columns of a plain CSV table when every value is
    written plainly and passes every check of :func:`read_columns`; else None (the table is
    then read by polars, which reports what is wrong)."""
    fmt = t.format
    if any(isinstance(specs[c], Date) for c in present):
        return None
    values: dict = {}
    kinds: dict = {}
    for c in present:
        spec, col = specs[c], cells[sel[c]]
        if isinstance(spec, Label):
            if not all(x and x == stripped(x) and len(x) <= MAX_LABEL_CHARS for x in col):
                return None
            values[c] = np.array(col, dtype=str)
            continue
        if not isinstance(spec, (Number, Time)) or not _PLAIN_NUMBERS.match("\n".join(col)):
            return None
        v = np.array([float(x) for x in col])
        if isinstance(spec, Number):
            v = v * (fmt.angle_factor if spec.unit == "degrees" else 1.0)
            lo, hi = spec.lo, spec.hi
            if not np.isfinite(v).all() or ((v <= lo) if spec.lo_open else (v < lo)).any() or (v > hi).any():
                return None
        else:
            lo, hi = SECONDS_RANGE_S
            if not np.isfinite(v).all() or ((v < lo) | (v > hi)).any():
                return None
            kinds[c] = "seconds"
        values[c] = v
    return values, kinds, len(next(iter(cells.values())))


def read_columns(t: Table, specs: dict, *, required, what: str, note: str) -> Columns:
    """Check the columns of ``t`` against ``specs`` (canonical name -> Number, Time, Date or
    Label; the known columns), found and converted as ``t.format`` says, and return them as
    arrays, or raise one error counting every problem. Columns of the table beyond the known
    ones are not used, and named in ``Columns.extra``. A plain CSV table whose values pass
    is read without polars (:func:`_plain_cells`), with the same result."""
    plain_cells = _plain_cells(t)
    if plain_cells is not None:
        t._names = tuple(plain_cells)
    sel, extra = resolve_columns(t, specs, required, what=what, note=note)
    fmt = t.format
    present = [c for c in specs if c in sel]
    near = near_misses(extra, [k for k in specs if k not in sel and k not in fmt.columns])
    plain = _plain_values(plain_cells, t, specs, sel, present) if plain_cells is not None else None
    for c, k in near.items():
        warnings.warn(ColumnWarning(f"{t.source}: column {quoted(c)} is not used, and {k} was not found: if it is "
                                    f"{k}, map it (columns={{{k!r}: {printable(c)!r}}}; --columns {k}={printable(c)}); "
                                    f"'{k}=' says the table has no {k}"), stacklevel=3)
    if plain is not None:
        return Columns(values=plain[0], utc=dict.fromkeys(plain[1], False), height=plain[2], sources=sel, extra=extra,
                       time_kinds=plain[1], near_misses=near)
    schema = t.schema
    date_src = next((sel[c] for c in present if isinstance(specs[c], Date)), None)
    exprs = [e for c in present for e in _exprs(t, c, sel[c], specs[c], schema[sel[c]], date_src)]
    if fmt.keep_columns:
        exprs += [pl.col(c).alias(f"x:{c}") for c in extra]
    out = _collect(t, exprs) if exprs else t.lf.select(pl.len()).collect()
    n = out.height if exprs else int(out.item())
    if n == 0:
        raise SurveyError("the table has no rows", path=t.source)

    def flag(name):
        return out.get_column(name).to_numpy() if name in out.columns else None

    empty = {}
    for c in present:
        e = flag(f"n:{c}")
        if e is None:
            s = out.get_column(f"v:{c}") if f"v:{c}" in out.columns else out.get_column(f"i:{c}")
            e = s.is_null().to_numpy()
            if isinstance(specs[c], Label):
                e = e | (s.cast(pl.String).str.len_bytes() == 0).fill_null(True).to_numpy()
        empty[c] = e
    if t.kind == "csv" and any(e.any() for e in empty.values()):
        scan = scan_csv_structure(t, want=(), full=True)
        t._lines.update(scan.row_lines)
        if scan.problems:
            raise t.problems_error(scan.problems, lead="is not a well-formed CSV table")

    # (table column, reason, mask, detail(row, cell), table columns the detail shows)
    pending: list[tuple] = []
    values: dict = {}
    utc: dict = {}
    kinds: dict = {}
    for c in present:
        spec, src, nm = specs[c], sel[c], empty[c]
        if isinstance(spec, Number):
            s = out.get_column(f"v:{c}")
            v = s.to_numpy().astype(float, copy=False)
            cn = s.is_null().to_numpy()
            fin = np.isfinite(v)
            factor = fmt.angle_factor if spec.unit == "degrees" else 1.0

            def shown(r, cell, v=v, sp=spec, src=src, factor=factor):
                if factor == 1.0:
                    return f"{num(v[r])} {sp.unit}"
                given = cell(src)
                given = printable(given) if isinstance(given, str) else num(v[r] / factor)
                return f"{given} rad ({num(round(float(v[r]), 9))} {sp.unit})"
            pending += [(src, "empty value", nm, lambda r, cell: "empty value", ()),
                        (src, "not a number", cn & ~nm, lambda r, cell, src=src: _not_a_number(cell(src), fmt), (src,)),
                        (src, "NaN or infinite", ~cn & ~fin,
                         lambda r, cell, v=v, src=src: f"value "
                         f"{printable(cell(src)) if cell(src) is not None else num(v[r])} is NaN or infinite",
                         (src,))]
            if spec.lo_open:
                low = fin & (v <= spec.lo)
                pending.append((src, "not positive" if spec.lo == 0 else f"not above {num(spec.lo)}", low,
                                lambda r, cell, sp=spec, shown=shown: f"{sp.what} {shown(r, cell)} is not "
                                + ("positive" if sp.lo == 0 else f"above {num(sp.lo)} {sp.unit}"), (src,)))
                out_r = fin & (v > spec.hi)
            else:
                out_r = fin & ((v < spec.lo) | (v > spec.hi))
            pending.append((src, "outside the plausible range", out_r,
                            lambda r, cell, sp=spec, shown=shown: f"{sp.what} {shown(r, cell)} is outside the "
                            f"plausible range [{num(sp.lo)}, {num(sp.hi)}] {sp.unit}"
                            + (f"; {sp.hint}" if sp.hint else ""),
                            (src,)))
            values[c] = v
        elif isinstance(spec, Date):
            pending.append((src, "empty date", nm, lambda r, cell: "empty date", ()))
        elif isinstance(spec, Time):
            pending.append((src, "empty value", nm, lambda r, cell: "empty value", ()))
            mode = _time_mode(t, c, src, schema[src], date_src)
            if mode in ("date", "format"):
                iso_col = out.get_column(f"i:{c}")
                ok = ~iso_col.is_null().to_numpy()
                iso_dt = iso_col.to_numpy().astype(float, copy=False)
                f = fmt.time_format or DEFAULT_DATE_TIME_FORMAT
                dn = empty.get(next((k for k in present if isinstance(specs[k], Date)), ""), np.zeros(n, bool))
                needs: tuple[str, ...]
                if mode == "date":
                    assert date_src is not None  # _time_mode gives "date" only with a date column
                    def detail(r, cell, src=src, f=f):
                        return (f"date and time {quoted(f'{cell(date_src)} {cell(src)}')} do not match the format "
                                f"{f!r} (the date column {quoted(date_src)}, then the time of day)"
                                + ("" if fmt.time_format else "; give the time format of other dates"))
                    needs = (date_src, src)
                else:
                    def detail(r, cell, src=src, f=f):
                        return f"time {quoted(cell(src))} does not match the time format {f!r}"
                    needs = (src,)
                pending.append((src, "does not match the time format", ~ok & ~nm & ~dn, detail, needs))
                lo, hi = ISO_TIME_RANGE_S
                pending.append((src, "outside the plausible range", ok & ((iso_dt < lo) | (iso_dt >= hi)),
                                lambda r, cell, src=src: f"time {quoted(cell(src))} is outside the plausible years "
                                                         f"1980 to 2099", needs))
                values[c], utc[c] = iso_dt, True
                kinds[c] = "date and time of day" if mode == "date" else "format"
                continue
            v = flag(f"v:{c}")
            got = out
            if v is not None:
                v = v.astype(float, copy=False)
                cn = out.get_column(f"v:{c}").is_null().to_numpy()
                if _kind_of(schema[src]) in ("text", "category") and (cn & ~nm).any():
                    got = _collect(t, _iso_exprs(src, c, fmt))
            iso = got.get_column(f"i:{c}").to_numpy().astype(float, copy=False) if f"i:{c}" in got.columns else None
            if iso is not None:
                iso_ok = ~got.get_column(f"i:{c}").is_null().to_numpy()
            date_like = got.get_column(f"d:{c}").to_numpy() if f"d:{c}" in got.columns else None
            use_iso = v is None or (date_like is not None and bool(date_like.any()))
            if not use_iso:
                fin = np.isfinite(v)
                pending += [(src, "neither seconds nor an ISO-8601 date-time", cn & ~nm,
                             lambda r, cell, src=src: _not_a_time(cell(src), "(the other rows are seconds)"), (src,)),
                            (src, "NaN or infinite", ~cn & ~fin,
                             lambda r, cell, v=v, src=src: f"time "
                             f"{printable(cell(src)) if cell(src) is not None else num(v[r])} is NaN or infinite",
                             (src,))]
                lo, hi = SECONDS_RANGE_S
                pending.append((src, "outside the plausible range", fin & ((v < lo) | (v > hi)),
                                lambda r, cell, v=v: f"time {num(v[r])} s is outside the plausible range [-1e10, 1e10] "
                                                     f"s of seconds since an epoch (milliseconds or microseconds? give "
                                                     f"seconds)", ()))
                values[c], utc[c], kinds[c] = v, False, "seconds"
            else:
                assert iso is not None  # an ISO column is collected whenever it is used
                bad = ~iso_ok & ~nm
                if v is not None:
                    pending += [(src, "seconds among ISO-8601 date-times", bad & ~cn,
                                 lambda r, cell, src=src: f"time {quoted(cell(src))} is seconds, but other rows are "
                                                          f"ISO-8601 date-times: use one kind of time in a table",
                                 (src,)),
                                (src, "neither seconds nor an ISO-8601 date-time", bad & cn,
                                 lambda r, cell, src=src: _not_a_time(cell(src), "(e.g. 2010-04-20T03:15:02.5Z)"),
                                 (src,))]
                lo, hi = ISO_TIME_RANGE_S
                pending.append((src, "outside the plausible range", iso_ok & ((iso < lo) | (iso >= hi)),
                                lambda r, cell, iso=iso, src=src: f"time "
                                f"{quoted(cell(src)) if cell(src) is not None else num(iso[r])} is outside the "
                                f"plausible years 1980 to 2099", (src,)))
                values[c], utc[c] = iso, True
                kinds[c] = "ISO-8601" if v is not None else "datetime"
        else:
            s = out.get_column(f"v:{c}")
            long_ = (s.cast(pl.String).str.len_chars() > MAX_LABEL_CHARS).fill_null(False).to_numpy()
            pending += [(src, f"empty {spec.what}", nm, lambda r, cell, sp=spec: f"empty {sp.what}", ()),
                        (src, f"{spec.what} too long", long_,
                         lambda r, cell, sp=spec, src=src: f"{sp.what} {quoted(cell(src), 40)} is {len(cell(src))} "
                                                           f"characters long; at most {MAX_LABEL_CHARS} are accepted",
                         (src,))]
            values[c] = s
    found = [p for p in pending if p[2].any()]
    if found:
        rows = [int(r) for _, _, m, _, _ in found for r in np.flatnonzero(m)[:MAX_EXAMPLES]]
        texts = {sel[c] for c in present if isinstance(specs[c], (Label, Date))
                 or _kind_of(schema[sel[c]]) in ("text", "category")}
        cells = _raw_text(t, rows, {c for *_, needs in found for c in needs if c in texts})
        problems = [p for p in (row_problem(mask, reason, src,
                                            lambda r, fn=fn: fn(r, lambda col, r=r: _strip(cells.get((r, col)))))
                                for src, reason, mask, fn, _ in found) if p is not None]    # each mask has a row
        raise t.problems_error(problems)
    for c in present:
        if isinstance(specs[c], Label):
            values[c] = labels_array(values[c])
    extra_frame = None
    if fmt.keep_columns:
        extra_frame = out.select([pl.col(f"x:{c}").alias(c) for c in extra]) if extra else pl.DataFrame()
    return Columns(values=values, utc=utc, height=n, sources=sel, extra=extra, extra_frame=extra_frame,
                   time_kinds=kinds, near_misses=near)


def reading_info(t: Table, cols: Columns) -> dict:
    """How a table was read, as plain JSON-able values: its kind, the delimiter (CSV), the
    column each canonical name came from, the columns not used, how times were written
    and the settings of ``t.format`` that converted it."""
    fmt = t.format
    info: dict[str, object] = {"kind": t.kind}
    if t.kind == "csv":
        info["delimiter"] = t.delimiter
        info["decimal_comma"] = fmt.decimal_comma
    info["columns"] = dict(cols.sources)
    info["ignored_columns"] = list(cols.extra)
    if cols.near_misses:
        info["near_misses"] = dict(cols.near_misses)
    if cols.time_kinds:
        info["time"] = dict(cols.time_kinds)
    if fmt.time_format is not None:
        info["time_format"] = fmt.time_format
    info["angle_units"] = fmt.angle_units
    return info


def _strip(v):
    return stripped(v) if isinstance(v, str) else v


def _not_a_time(txt, note: str) -> str:
    if isinstance(txt, str) and _TIME_OF_DAY.match(txt):
        return (f"time {quoted(txt)} is a time of day without a date: give the date column as well (named 'date', or "
                f"mapped to it), or a time format holding the date; a time of day alone is ambiguous at midnight")
    if isinstance(txt, str) and txt.count(",") == 1 and _is_number(txt.replace(",", ".")):
        note += "; a decimal comma? the table is read with '.' as the decimal point unless decimal commas are asked for"
    return f"time {quoted(txt)} is neither seconds nor an ISO-8601 date-time {note}"


def _not_a_number(txt, fmt: TableFormat | None = None) -> str:
    if txt is None:
        return "empty value"
    msg = f"{quoted(txt)} is not a number"
    if isinstance(txt, str) and txt.count(",") == 1 and _is_number(txt.replace(",", ".")) \
            and not (fmt and fmt.decimal_comma):
        msg += " (a decimal comma? the table is read with '.' as the decimal point unless decimal commas are asked for)"
    return msg


def labels_array(s: pl.Series) -> np.ndarray:
    """A text Series as a numpy str array, built from its distinct values (no Python
    object per row)."""
    if s.len() == 0:
        return np.array([], dtype=str)
    s = s.cast(pl.String)
    uniq = s.unique(maintain_order=True)
    codes = s.cast(pl.Enum(uniq)).to_physical().to_numpy()
    return np.array(uniq.to_list(), dtype=str)[codes]
