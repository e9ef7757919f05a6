"""Tide tables: a CSV or Parquet table with columns ``time`` and ``height``.

=======  ======  ==========================================================
column   unit    meaning
=======  ======  ==========================================================
time     s       the survey table's time: seconds, or ISO-8601 date-times (UTC)
height   m       the tide's height (up) in the datum of the GNSS heights
=======  ======  ==========================================================

Times must increase. Between rows the height is linear in time; a fix outside the table's
times is refused (no extrapolation). Columns named otherwise, extra columns, other
delimiters and decimal commas are read as for the survey table (docs/survey-table.md).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import BinaryIO

import numpy as np

from .._text import printable
from ._table import (
    Number,
    SurveyError,
    Table,
    TableFormat,
    TableLimits,
    Time,
    check_increasing,
    opened_table,
    read_columns,
    reading_info,
)

__all__ = ["TIDE_COLUMNS", "TIDE_SPECS", "TideTable", "TideTableError", "read_tide"]


class TideTableError(SurveyError):
    """A tide table that cannot be read: the file, row, column (the fields of
    :class:`~usblcal.read._tablespec.TableError`). A :class:`~usblcal.read.survey.SurveyError`,
    like the other table errors for this release."""

#: The columns a tide table must have.
TIDE_COLUMNS = ("time", "height")
#: Plausible tide heights (m): the largest tidal range is under 17 m; a datum may add some.
TIDE_SPECS = {"time": Time(), "height": Number(-50.0, 50.0, "m", what="tide height",
                                               hint="not a tide height in metres")}


@dataclass(frozen=True)
class TideTable:
    """A tide table: ``time`` (s, as the survey's), ``height_m`` (m, up), increasing in time."""

    time: np.ndarray
    height_m: np.ndarray
    source: str = "<memory>"
    time_is_utc: bool = False
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.time)

    def __repr__(self) -> str:
        return (f"TideTable({len(self)} rows from {self.time[0]:.0f} to {self.time[-1]:.0f} s, heights "
                f"{self.height_m.min():.2f} to {self.height_m.max():.2f} m, from {printable(self.source, 80)})")

    def height_at(self, t: np.ndarray, what: str = "the fixes") -> np.ndarray:
        """The tide's height (m) at times ``t`` (s), linear between rows; ValueError naming the
        table when a time lies outside it."""
        t = np.asarray(t, dtype=float)
        lo, hi = float(self.time[0]), float(self.time[-1])
        out = (t < lo) | (t > hi)
        if out.any():
            raise ValueError(f"tide table {printable(self.source, 4096)} covers {lo:.1f} to {hi:.1f} s, but "
                             f"{int(out.sum())} of {what} lie outside it (from {float(t.min()):.1f} to "
                             f"{float(t.max()):.1f} s): give a table that spans the survey, in the survey's time "
                             f"(seconds or UTC date-times alike)")
        return np.interp(t, self.time, self.height_m)


def _tide(t: Table) -> TideTable:
    got = read_columns(t, TIDE_SPECS, required=TIDE_COLUMNS, what="a tide table", note="time s, height m up")
    time, h = np.asarray(got.values["time"], dtype=float), np.asarray(got.values["height"], dtype=float)
    if len(time) < 2:
        raise t.error(f"a tide table needs at least two rows, got {len(time)}")
    check_increasing(t, time, "time", "", "sort the table and drop repeated times")
    return TideTable(time, h, source=t.source, time_is_utc=got.time_kinds.get("time", "seconds") != "seconds",
                     meta={"reading": reading_info(t, got)})


def read_tide(path: str | os.PathLike | BinaryIO, *, comment_prefix: str | None = None,
              columns: Mapping[str, str] | None = None, delimiter: str | None = None,
              decimal_comma: bool = False, limits: TableLimits | None = None) -> TideTable:
    """Read and validate a tide table (CSV or Parquet; module docstring). ``path`` is exactly
    one file or a binary stream, only read; the other options are those of
    :func:`usblcal.read.svp.read_svp`. Errors name the file, row and column."""
    fmt = TableFormat(columns=columns or {}, delimiter=delimiter, decimal_comma=decimal_comma)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits,
                      error=TideTableError) as t:
        return _tide(t)
