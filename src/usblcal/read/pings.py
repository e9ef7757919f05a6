"""The ping table: one row per transponder reply, for box-in from two-way travel times.

Columns (names and units are part of the public contract, see docs/box-in.md):

=================================================  =======  ==============================================
column                                             unit     meaning
=================================================  =======  ==============================================
transponder                                        text     transponder id
time_tx                                            s        transmit epoch (seconds, or ISO-8601 UTC)
time_rx                                            s        receive epoch (optional)
date                                               date     optional: time_tx, time_rx are times of day
travel_time                                        s        two-way travel time, > 0
easting_tx, northing_tx, height_tx                 m        GNSS antenna position at transmit (n, U up)
heading_tx, pitch_tx, roll_tx                      deg      attitude at transmit (conventions.md signs)
easting_rx ... roll_rx                             m, deg   the same at receive (optional: all six or none;
                                                            without them the transmit values are used)
=================================================  =======  ==============================================

Columns named otherwise, extra columns, other delimiters, decimal commas, time formats and
angles in radians are read as for the survey table (:func:`read_pings`' settings;
docs/survey-table.md, "Tables as systems export them").
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from .._io import atomic_path
from .._lazy import lazy_module
from .._text import printable, shown_list
from ..frames import attitude2C_nb
from ._table import (
    Date,
    Label,
    Number,
    SurveyError,
    Table,
    TableFormat,
    TableLimits,
    Time,
    check_rows,
    frame_table,
    num,
    opened_table,
    read_columns,
    reading_info,
    row_problem,
)
from .survey import _spec

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["PING_COLUMNS", "PING_SPECS", "POSE_TX", "POSE_RX", "TRAVEL_TIME_MAX_S", "Pings", "PingTableError",
           "read_pings", "pings_from_frame", "write_pings"]

POSE_TX = ("easting_tx", "northing_tx", "height_tx", "heading_tx", "pitch_tx", "roll_tx")
POSE_RX = ("easting_rx", "northing_rx", "height_rx", "heading_rx", "pitch_rx", "roll_rx")
PING_COLUMNS = ("transponder", "time_tx", "time_rx", "travel_time") + POSE_TX + POSE_RX
_REQUIRED = ("transponder", "time_tx", "travel_time") + POSE_TX
#: Longest plausible two-way travel time (s): 20 km and back at 1350 m/s.
TRAVEL_TIME_MAX_S = 30.0
PING_SPECS = {"transponder": Label("transponder id"), "time_tx": Time(), "time_rx": Time(), "date": Date(),
              "travel_time": Number(0.0, TRAVEL_TIME_MAX_S, "s", what="travel time", lo_open=True),
              **{c: _spec(c.rsplit("_", 1)[0], what=c) for c in POSE_TX + POSE_RX}}


class PingTableError(SurveyError):
    """A ping table that cannot be used: the file, row, column (the fields of
    :class:`~usblcal.read._tablespec.TableError`).

    A subclass of :class:`~usblcal.read.survey.SurveyError` for one release, so that an
    ``except SurveyError`` written for the ping table still catches it; catch it by this name
    (or ``TableError``, ``usblcal.InputError``)."""


@dataclass
class Pings:
    """A validated ping table (arrays of one row per reply).

    transponder (N,) ids; time_tx, time_rx (N,) s (time_rx NaN where not recorded);
    travel_time (N,) two-way, s; p_tx, p_rx (N, 3) antenna positions in n; attitude_tx,
    attitude_rx (N, 3) heading, pitch, roll in degrees.
    """

    transponder: np.ndarray
    time_tx: np.ndarray
    time_rx: np.ndarray
    travel_time: np.ndarray
    p_tx: np.ndarray
    attitude_tx: np.ndarray
    p_rx: np.ndarray
    attitude_rx: np.ndarray
    source: str = "<memory>"
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.travel_time)

    def __repr__(self) -> str:
        ids = self.transponder_ids
        return (f"Pings({len(self)} pings of {len(ids)} transponder(s) {shown_list(ids, max_items=3, max_chars=20)}, "
                f"from {printable(self.source, 60)})")

    @property
    def C_nb_tx(self) -> np.ndarray:
        """Body -> navigation rotation at transmit, (N, 3, 3)."""
        return attitude2C_nb(*self.attitude_tx.T)

    @property
    def C_nb_rx(self) -> np.ndarray:
        """Body -> navigation rotation at receive, (N, 3, 3)."""
        return attitude2C_nb(*self.attitude_rx.T)

    @property
    def transponder_ids(self) -> list[str]:
        """Ids in order of first appearance."""
        _, first = np.unique(self.transponder, return_index=True)
        return [str(self.transponder[i]) for i in sorted(first)]

    def subset(self, idx: np.ndarray | slice) -> Pings:
        """The pings at ``idx`` (an index array, boolean mask or slice), same source."""
        return Pings(self.transponder[idx], self.time_tx[idx], self.time_rx[idx], self.travel_time[idx],
                     self.p_tx[idx], self.attitude_tx[idx], self.p_rx[idx], self.attitude_rx[idx], self.source,
                     dict(self.meta))

    def to_frame(self) -> pl.DataFrame:
        """The pings as a table (the columns of the ping table, docs/box-in.md; times in s, positions
        E, N, U in n in m, attitude in deg)."""
        cols = {"transponder": self.transponder.astype(str), "time_tx": self.time_tx}
        if np.all(np.isfinite(self.time_rx)):
            cols["time_rx"] = self.time_rx
        cols["travel_time"] = self.travel_time
        for names, p, a in ((POSE_TX, self.p_tx, self.attitude_tx), (POSE_RX, self.p_rx, self.attitude_rx)):
            for k, name in enumerate(names):
                cols[name] = p[:, k] if k < 3 else a[:, k - 3]
        return pl.DataFrame(cols)


def pings_from_frame(df: pl.DataFrame, *, source: str = "<memory>", columns: Mapping[str, str] | None = None,
                     time_format: str | None = None, angle_units: str = "deg") -> Pings:
    """Validate a DataFrame with the documented columns; errors name source, row and column.
    ``columns``, ``time_format``, ``angle_units``: as :func:`read_pings`."""
    fmt = TableFormat(columns=columns or {}, time_format=time_format, angle_units=angle_units)
    return _pings(frame_table(df, source, fmt, error=PingTableError))


def _pings(t: Table) -> Pings:
    got = read_columns(t, PING_SPECS, required=_REQUIRED, what="the ping table",
                       note="time_rx, date and the *_rx pose optional")
    rx_given = [c for c in POSE_RX if c in got.sources]
    if rx_given and len(rx_given) != len(POSE_RX):
        lack = [c for c in POSE_RX if c not in got.sources]
        raise t.error(f"the receive pose needs all of {list(POSE_RX)} or none; missing {lack}", column=lack[0])
    v, n = got.values, got.height
    t_tx, is_utc = v["time_tx"], got.utc["time_tx"]
    if "time_rx" in v:
        t_rx = v["time_rx"]
        if got.utc["time_rx"] != is_utc:
            kinds = {True: "ISO-8601 date-times", False: "seconds"}
            raise t.error(f"time_rx holds {kinds[got.utc['time_rx']]} but time_tx holds {kinds[is_utc]}: give "
                          f"both the same way", column="time_rx")
        check_rows(t, [row_problem(t_rx < t_tx, "before the transmit epoch", "time_rx",
                                   lambda r: f"receive epoch {num(t_rx[r])} is before the transmit epoch "
                                             f"{num(t_tx[r])}")])
    else:
        t_rx = np.full(n, np.nan)
    tx = np.column_stack([v[c] for c in POSE_TX])
    rx = np.column_stack([v[c] for c in POSE_RX]) if rx_given else tx.copy()
    return Pings(transponder=v["transponder"], time_tx=t_tx, time_rx=t_rx, travel_time=v["travel_time"],
                 p_tx=tx[:, :3], attitude_tx=tx[:, 3:], p_rx=rx[:, :3], attitude_rx=rx[:, 3:], source=t.source,
                 meta={"time_is_utc": is_utc, "receive_pose_given": bool(rx_given), "reading": reading_info(t, got)})


def read_pings(path: str | os.PathLike | BinaryIO, *, comment_prefix: str | None = None,
               columns: Mapping[str, str] | None = None, delimiter: str | None = None, decimal_comma: bool = False,
               time_format: str | None = None, angle_units: str = "deg",
               limits: TableLimits | None = None) -> Pings:
    """Read and validate a ping table (CSV or Parquet). ``path`` is exactly one file (never
    a glob pattern) or a binary stream, only read; ``comment_prefix``: CSV lines starting
    with it are comments (default None: every line is data). ``columns`` (canonical name ->
    the table's column; default: by name, case-insensitively), ``delimiter`` (default:
    sniffed), ``decimal_comma`` (default False), ``time_format`` (default: seconds or
    ISO-8601) and ``angle_units`` (of the heading, pitch and roll columns: ``deg``, default,
    or ``rad``) and ``limits`` are as :func:`usblcal.read.survey.read_survey`'s. Other columns are not used
    (named in ``meta["reading"]``)."""
    fmt = TableFormat(columns=columns or {}, delimiter=delimiter, decimal_comma=decimal_comma,
                      time_format=time_format, angle_units=angle_units)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits,
                      error=PingTableError) as t:
        return _pings(t)


def write_pings(pings: Pings, path: str | os.PathLike) -> Path:
    """Write a ping table to CSV or Parquet by suffix, whole or not at all."""
    p = Path(path)
    df = pings.to_frame()
    with atomic_path(p) as tmp:
        df.write_parquet(tmp) if p.suffix.lower() in (".parquet", ".pq") else df.write_csv(tmp)
    return p
