"""Reading a small plain CSV table without polars (the no-polars path of :func:`._table.read_columns`).

A plain CSV table of at most :data:`PLAIN_CSV_MAX_BYTES` (no quote, no carriage return, no
blank line, one header line, numbers written plainly, seconds for times, no decimal commas
or time format) whose every value passes the checks is read here, so a command reading
small tables does not import polars (``usblcal boxin``; docs/benchmarks.md). Any other
table, and any table with a problem to report, is read by polars (:mod:`._tablecolumns`),
so the values and the messages are the same either way (tests/test_reader_plain.py).
"""

from __future__ import annotations

import os
import re

import numpy as np

from .._text import stripped
from ._tableopen import Table
from ._tablespec import MAX_LABEL_CHARS, SECONDS_RANGE_S, Date, Label, Number, Time

__all__ = ["PLAIN_CSV_MAX_BYTES", "plain_cells", "plain_values"]

#: The largest plain CSV table read without polars (module docstring), bytes (about 7,000
#: pings): beyond it importing polars and reading with it is the faster.
PLAIN_CSV_MAX_BYTES = 2 << 20
# a number as polars and Python's float read it alike (tests/test_reader_plain.py): ASCII
# digits, one optional point, an optional exponent; no space, underscore, nan or inf
_NUMBER = r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_PLAIN_NUMBERS = re.compile(f"{_NUMBER}(?:\n{_NUMBER})*\\Z")     # a column's cells joined by line ends


def plain_cells(t: Table) -> dict[str, list[str]] | None:
    """The columns of a plain CSV table (the module's docstring: no quote, carriage return, NUL
    or byte-order mark, UTF-8, only comment lines before the header, every row as many fields
    as the header, names unique and not empty), each a list of its cells; else None."""
    fmt = t.format
    if (t.kind != "csv" or t.path is None or t.eol != b"\n" or fmt.keep_columns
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


def plain_values(cells: dict[str, list[str]], t: Table, specs: dict, sel: dict[str, str],
                  present: list[str]) -> tuple[dict, dict, int] | None:
    """(values, time kinds, rows) of the columns of a plain CSV table when every value is
    written plainly and passes every check of :func:`._table.read_columns`; else None (the table is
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
