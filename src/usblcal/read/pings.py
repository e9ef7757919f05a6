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
latitude_tx, longitude_tx                          deg      instead of easting_tx, northing_tx: WGS 84
heading_tx, pitch_tx, roll_tx                      deg      attitude at transmit (conventions.md signs;
                                                            optional: all three or none, none = 0)
easting_rx ... roll_rx                             m, deg   the same at receive (optional: all or none;
                                                            without them the transmit values are used)
=================================================  =======  ==============================================

Latitude and longitude are kept in ``Pings.latlon_tx``/``latlon_rx``; ``p_tx``/``p_rx``
then hold NaN for easting and northing until a box-in projects them (docs/box-in.md,
"Ranging logs in latitude and longitude"). Heights are taken as the table gives them.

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

__all__ = ["PING_COLUMNS", "PING_SPECS", "POSE_TX", "POSE_RX", "LATLON_TX", "LATLON_RX", "TRAVEL_TIME_MAX_S",
           "Pings", "PingTableError", "read_pings", "pings_from_frame", "write_pings"]

POSE_TX = ("easting_tx", "northing_tx", "height_tx", "heading_tx", "pitch_tx", "roll_tx")
POSE_RX = ("easting_rx", "northing_rx", "height_rx", "heading_rx", "pitch_rx", "roll_rx")
#: Latitude and longitude (WGS 84, deg) a table may give instead of easting and northing.
LATLON_TX, LATLON_RX = ("latitude_tx", "longitude_tx"), ("latitude_rx", "longitude_rx")
PING_COLUMNS = ("transponder", "time_tx", "time_rx", "travel_time") + POSE_TX + POSE_RX + LATLON_TX + LATLON_RX
_REQUIRED = ("transponder", "time_tx", "travel_time", "height_tx")
#: Longest plausible two-way travel time (s): 20 km and back at 1350 m/s.
TRAVEL_TIME_MAX_S = 30.0
PING_SPECS = {"transponder": Label("transponder id"), "time_tx": Time(), "time_rx": Time(), "date": Date(),
              "travel_time": Number(0.0, TRAVEL_TIME_MAX_S, "s", what="travel time", lo_open=True),
              **{c: _spec(c.rsplit("_", 1)[0], what=c) for c in POSE_TX + POSE_RX},
              **{c: Number(-90.0, 90.0, "deg", what=c) for c in ("latitude_tx", "latitude_rx")},
              **{c: Number(-180.0, 360.0, "deg", what=c) for c in ("longitude_tx", "longitude_rx")}}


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
    attitude_rx (N, 3) heading, pitch, roll in degrees. latlon_tx, latlon_rx (N, 2):
    latitude and longitude (WGS 84, deg) of a table that gives them instead of easting and
    northing (p_tx, p_rx then NaN there), else None. ``meta["attitude_given"]`` False:
    the table has no attitude, taken as 0.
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
    latlon_tx: np.ndarray | None = None
    latlon_rx: np.ndarray | None = None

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
                     dict(self.meta), None if self.latlon_tx is None else self.latlon_tx[idx],
                     None if self.latlon_rx is None else self.latlon_rx[idx])

    def to_frame(self) -> pl.DataFrame:
        """The pings as a table (the columns of the ping table, docs/box-in.md; times in s, positions
        E, N, U in n in m, attitude in deg; latitude and longitude instead of E, N when the
        pings hold them, and no receive pose when they have none at receive; no attitude
        columns when the table had none)."""
        cols = {"transponder": self.transponder.astype(str), "time_tx": self.time_tx}
        if np.all(np.isfinite(self.time_rx)):
            cols["time_rx"] = self.time_rx
        cols["travel_time"] = self.travel_time
        attitude = self.meta.get("attitude_given", True)
        for names, p, a, ll in ((POSE_TX, self.p_tx, self.attitude_tx, self.latlon_tx),
                                (POSE_RX, self.p_rx, self.attitude_rx, self.latlon_rx)):
            if ll is None and self.latlon_tx is not None:
                continue                                   # latitude/longitude without a receive pose
            for k, name in enumerate(names):
                if ll is not None and k < 2:
                    cols[("latitude", "longitude")[k] + name[-3:]] = ll[:, k]
                elif k < 3 or attitude:
                    cols[name] = p[:, k] if k < 3 else a[:, k - 3]
        return pl.DataFrame(cols)


def pings_from_frame(df: pl.DataFrame, *, source: str = "<memory>", columns: Mapping[str, str] | None = None,
                     time_format: str | None = None, angle_units: str = "deg") -> Pings:
    """Validate a DataFrame with the documented columns; errors name source, row and column.
    ``columns``, ``time_format``, ``angle_units``: as :func:`read_pings`."""
    fmt = TableFormat(columns=columns or {}, time_format=time_format, angle_units=angle_units)
    return _pings(frame_table(df, source, fmt, error=PingTableError))


def _position_columns(t: Table, have: set, end: str) -> tuple[str, ...] | None:
    """The horizontal position columns of the ``end`` (``_tx``/``_rx``) pose the table gives:
    easting and northing, or latitude and longitude (None: neither); an error when it gives
    both, or half of a pair."""
    grid, geo = (f"easting{end}", f"northing{end}"), (f"latitude{end}", f"longitude{end}")
    g, ll = [c for c in grid if c in have], [c for c in geo if c in have]
    if g and ll:
        raise t.error(f"the table gives both {g + ll}: give easting{end}, northing{end} or latitude{end}, "
                      f"longitude{end}, not both", column=ll[0])
    for pair, got in ((grid, g), (geo, ll)):
        if got and len(got) != 2:
            lack = [c for c in pair if c not in got]
            raise t.error(f"the position needs all of {list(pair)} or none; missing {lack}", column=lack[0])
    return grid if g else geo if ll else None


def _pings(t: Table) -> Pings:
    got = read_columns(t, PING_SPECS, required=_REQUIRED, what="the ping table",
                       note="easting_tx, northing_tx or latitude_tx, longitude_tx; attitude, time_rx, date and the "
                            "*_rx pose optional")
    have = set(got.sources)
    xy_tx = _position_columns(t, have, "_tx")
    if xy_tx is None:
        raise t.error("the ping table needs easting_tx, northing_tx or latitude_tx, longitude_tx; found neither",
                      column="easting_tx")
    xy_rx = _position_columns(t, have, "_rx")
    attitude = [c for c in POSE_TX[3:] if c in have]
    if attitude and len(attitude) != 3:
        lack = [c for c in POSE_TX[3:] if c not in have]
        raise t.error(f"the attitude needs all of {list(POSE_TX[3:])} or none; missing {lack}", column=lack[0])
    rx_need = ([] if xy_rx is None else list(xy_rx)) + ["height_rx"] + (list(POSE_RX[3:]) if attitude else [])
    rx_given = [c for c in (*POSE_RX, *LATLON_RX) if c in have]
    if xy_rx is not None and xy_tx[0][:-3] != xy_rx[0][:-3]:
        raise t.error(f"the receive position is in {list(xy_rx)} but the transmit one in {list(xy_tx)}: give both "
                      f"the same way", column=xy_rx[0])
    if rx_given and (xy_rx is None or sorted(rx_given) != sorted(rx_need)):
        need = rx_need if xy_rx is not None else [POSE_RX[0], *rx_need]
        lack = [c for c in need if c not in have] or [c for c in rx_given if c not in need]
        raise t.error(f"the receive pose needs all of {need} or none (attitude at receive as at transmit); "
                      f"missing or extra {lack}", column=lack[0])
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
    geo = xy_tx[0].startswith("latitude")
    zero = np.zeros(n)

    def pose(names: tuple[str, ...], latlon: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray | None]:
        cols = [np.full(n, np.nan) if geo and k < 2 else v[c] if k < 3 or attitude else zero
                for k, c in enumerate(names)]
        return np.column_stack(cols), (np.column_stack([v[c] for c in latlon]) if geo else None)

    tx, ll_tx = pose(POSE_TX, LATLON_TX)
    rx, ll_rx = pose(POSE_RX, LATLON_RX) if rx_given else (tx.copy(), None if ll_tx is None else ll_tx.copy())
    return Pings(transponder=v["transponder"], time_tx=t_tx, time_rx=t_rx, travel_time=v["travel_time"],
                 p_tx=tx[:, :3], attitude_tx=tx[:, 3:], p_rx=rx[:, :3], attitude_rx=rx[:, 3:], source=t.source,
                 meta={"time_is_utc": is_utc, "receive_pose_given": bool(rx_given), "attitude_given": bool(attitude),
                       "reading": reading_info(t, got)}, latlon_tx=ll_tx, latlon_rx=ll_rx)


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
