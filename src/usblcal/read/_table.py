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
Rust code included, is the table's error (a :class:`TableError`) naming the file; so is every error of the
csv module (NUL, a bare carriage return, a stray quote, an over-long field), with its line.
Every field is stripped of white space and zero-width characters
(:data:`usblcal._text.BLANKS`): a field of only these is empty.

A plain CSV table of at most :data:`PLAIN_CSV_MAX_BYTES` (no quote, no carriage return, no
blank line, one header line, numbers written plainly, seconds for times, no decimal commas
or time format) whose every value passes the checks is read without polars, so a command
reading small tables does not import it (``usblcal boxin``; docs/benchmarks.md); every
other table, and any table with a problem to report, is read by polars as above, so the
values and the messages are the same either way (tests/test_reader_plain.py).

This module is the interface: :func:`read_columns` and the names of the modules that do
the work, one job each: :mod:`._tablespec` (the format, the column specs, the errors),
:mod:`._tableopen` (opening, sniffing and bounding a file, the CSV structure scan),
:mod:`._tableplain` (the no-polars path) and :mod:`._tablecolumns` (columns resolved into
polars expressions and checked).
"""

from __future__ import annotations

import warnings

from .._text import printable, quoted
from ._parquet import DEFAULT_LIMITS, TableLimits
from ._tablecolumns import (
    Columns,
    ColumnWarning,
    check_rows,
    labels_array,
    near_misses,
    polars_columns,
    reading_info,
    resolve_columns,
    row_problem,
)
from ._tableopen import Table, frame_table, open_table, opened_table, scan_csv_structure
from ._tableplain import _PLAIN_NUMBERS, PLAIN_CSV_MAX_BYTES, plain_cells, plain_values  # noqa: F401 (tests read them here)
from ._tablespec import (
    ANGLE_UNITS,
    DEFAULT_DATE_TIME_FORMAT,
    DELIMITERS,
    ISO_TIME_RANGE_S,
    MAX_EXAMPLES,
    MAX_LABEL_CHARS,
    MAX_PROBLEMS,
    PARQUET_SUFFIXES,
    SECONDS_RANGE_S,
    STDIN_SOURCE,
    Date,
    Label,
    Number,
    Problem,
    SurveyError,
    TableError,
    TableFormat,
    Time,
    num,
)

__all__ = ["TableError", "SurveyError", "ColumnWarning", "near_misses", "Problem", "Number", "Time", "Date", "Label",
           "Table", "TableFormat", "Columns", "open_table", "opened_table", "frame_table", "read_columns",
           "resolve_columns", "reading_info", "row_problem", "check_rows", "scan_csv_structure", "labels_array", "num",
           "PARQUET_SUFFIXES", "MAX_EXAMPLES", "MAX_PROBLEMS", "MAX_LABEL_CHARS", "ISO_TIME_RANGE_S", "SECONDS_RANGE_S",
           "DELIMITERS", "ANGLE_UNITS", "DEFAULT_DATE_TIME_FORMAT", "STDIN_SOURCE", "TableLimits", "DEFAULT_LIMITS",
           "check_increasing"]

#: False: every table is read by polars, the plain path is never taken (tests compare the two ways).
_PLAIN_CSV = True


def read_columns(t: Table, specs: dict, *, required, what: str, note: str) -> Columns:
    """Check the columns of ``t`` against ``specs`` (canonical name -> Number, Time, Date or
    Label; the known columns), found and converted as ``t.format`` says, and return them as
    arrays, or raise one error counting every problem. Columns of the table beyond the known
    ones are not used, and named in ``Columns.extra``. A plain CSV table whose values pass
    is read without polars (:mod:`._tableplain`), any other by polars (:mod:`._tablecolumns`),
    with the same result."""
    plain_cells_ = plain_cells(t) if _PLAIN_CSV else None
    if plain_cells_ is not None:
        t._names = tuple(plain_cells_)
    sel, extra = resolve_columns(t, specs, required, what=what, note=note)
    fmt = t.format
    present = [c for c in specs if c in sel]
    near = near_misses(extra, [k for k in specs if k not in sel and k not in fmt.columns])
    plain = plain_values(plain_cells_, t, specs, sel, present) if plain_cells_ is not None else None
    for c, k in near.items():
        warnings.warn(ColumnWarning(f"{t.source}: column {quoted(c)} is not used, and {k} was not found: if it is "
                                    f"{k}, map it (columns={{{k!r}: {printable(c)!r}}}; --columns {k}={printable(c)}); "
                                    f"'{k}=' says the table has no {k}"), stacklevel=3)
    if plain is not None:
        return Columns(values=plain[0], utc=dict.fromkeys(plain[1], False), height=plain[2], sources=sel, extra=extra,
                       time_kinds=plain[1], near_misses=near)
    return polars_columns(t, specs, sel, extra, present, near)


def check_increasing(t: Table, x, column: str, unit: str, fix: str) -> None:
    """Refuse a column ``x`` of ``t`` that does not strictly increase, naming its first row,
    the value, the previous one and how many such rows; ``fix`` says what to do."""
    import numpy as np
    bad = np.flatnonzero(np.diff(x) <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        more = f" ({bad.size} such rows)" if bad.size > 1 else ""
        raise t.error(f"{column} {num(x[r])}{unit} does not increase (previous row {num(x[r - 1])}{unit}){more}; {fix}",
                      row=r, column=column)
