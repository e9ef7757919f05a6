"""The vocabulary of the project's tables: how a table was exported (:class:`TableFormat`),
what its columns must hold (:class:`Number`, :class:`Time`, :class:`Date`, :class:`Label`),
and what is wrong with it (:class:`TableError`, :class:`SurveyError`, :class:`Problem`), with the bounds of
the messages (:data:`MAX_EXAMPLES`, :data:`MAX_PROBLEMS`) and of the values.

The modules that open a table (:mod:`._tableopen`), read it without polars
(:mod:`._tableplain`) and resolve and check its columns with polars (:mod:`._tablecolumns`)
all speak it; :mod:`._table` is their interface (docs/survey-table.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from .._errors import InputError
from .._lazy import lazy_module
from .._text import quoted

pl = lazy_module("polars")

__all__ = ["TableError", "SurveyError", "Problem", "num", "Number", "Time", "Date", "Label", "TableFormat",
           "PARQUET_SUFFIXES", "MAX_EXAMPLES", "MAX_PROBLEMS", "MAX_LABEL_CHARS", "ISO_TIME_RANGE_S", "SECONDS_RANGE_S",
           "DELIMITERS", "ANGLE_UNITS", "DEFAULT_DATE_TIME_FORMAT", "STDIN_SOURCE"]

#: File name endings read as Parquet (any other is read as CSV).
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
_DATE_DIRECTIVES = ("%Y", "%y", "%G", "%F", "%D", "%c", "%s", "%+")


def _polars_errors() -> tuple[type[BaseException], ...]:
    """What polars raises on a file it cannot read: its errors, a panic of its Rust code
    (``PanicException``, a BaseException), and OSError."""
    return (pl.exceptions.PolarsError, pl.exceptions.PanicException, OSError)


class TableError(InputError):
    """A table (CSV, Parquet or a frame in memory) that cannot be used, with where: file,
    row, column, line label. Each reader raises the subclass named for its table
    (:class:`SurveyError`, ``PingTableError``, ``ProfileTableError``, ``WindowsTableError``).

    ``row`` is the 0-based data row; ``file_line`` the 1-based line of the file where that
    row starts (CSV only, when known); ``line`` the survey line label; ``problems`` every
    :class:`Problem` found, when the table was checked as a whole. Text from the file is
    escaped in the message (:func:`usblcal._text.printable`); the attributes keep it as it was.
    """

    def __init__(self, message: str, *, path: str | None = None, row: int | None = None,
                 column: str | None = None, line: str | None = None, file_line: int | None = None,
                 problems: tuple[Problem, ...] = ()):
        self.line, self.problems = line, tuple(problems)
        super().__init__(message, path=path, row=row, column=column, file_line=file_line)

    def _where(self) -> list[str]:
        where = super()._where()
        if self.line is not None:
            where.append(f"line {quoted(self.line)}")
        return where


class SurveyError(TableError):
    """A survey table, or a survey, that cannot be used (:class:`TableError`'s fields).

    The errors of the other tables are its subclasses for one release, so that an
    ``except SurveyError`` written for them still catches them (docs/api.md, "Errors")."""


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
