"""The ping table: one row per transponder reply, for box-in from two-way travel times.

Columns (names and units are part of the public contract, see docs/box-in.md):

=================================================  =======  ==============================================
column                                             unit     meaning
=================================================  =======  ==============================================
transponder                                        text     transponder id
time_tx                                            s        transmit epoch (seconds, or ISO-8601 UTC)
time_rx                                            s        receive epoch (optional)
travel_time                                        s        two-way travel time, > 0
easting_tx, northing_tx, height_tx                 m        GNSS antenna position at transmit (n, U up)
heading_tx, pitch_tx, roll_tx                      deg      attitude at transmit (conventions.md signs)
easting_rx ... roll_rx                             m, deg   the same at receive (optional: all six or none;
                                                            without them the transmit values are used)
=================================================  =======  ==============================================
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .._io import atomic_path
from ..frames import attitude2C_nb
from .survey import SurveyError, _check_columns, _numeric, _parse_time, _read_frame

__all__ = ["PING_COLUMNS", "POSE_TX", "POSE_RX", "Pings", "PingTableError", "read_pings", "pings_from_frame",
           "write_pings"]

POSE_TX = ("easting_tx", "northing_tx", "height_tx", "heading_tx", "pitch_tx", "roll_tx")
POSE_RX = ("easting_rx", "northing_rx", "height_rx", "heading_rx", "pitch_rx", "roll_rx")
PING_COLUMNS = ("transponder", "time_tx", "time_rx", "travel_time") + POSE_TX + POSE_RX
_REQUIRED = ("transponder", "time_tx", "travel_time") + POSE_TX

#: The reader's errors are survey-table errors (same file/row/column wording).
PingTableError = SurveyError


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

    def subset(self, idx) -> "Pings":
        return Pings(self.transponder[idx], self.time_tx[idx], self.time_rx[idx], self.travel_time[idx],
                     self.p_tx[idx], self.attitude_tx[idx], self.p_rx[idx], self.attitude_rx[idx], self.source,
                     dict(self.meta))

    def to_frame(self) -> pl.DataFrame:
        cols = {"transponder": self.transponder.astype(str), "time_tx": self.time_tx}
        if np.all(np.isfinite(self.time_rx)):
            cols["time_rx"] = self.time_rx
        cols["travel_time"] = self.travel_time
        for names, p, a in ((POSE_TX, self.p_tx, self.attitude_tx), (POSE_RX, self.p_rx, self.attitude_rx)):
            for k, name in enumerate(names):
                cols[name] = p[:, k] if k < 3 else a[:, k - 3]
        return pl.DataFrame(cols)


def _checked(df: pl.DataFrame, name: str, source: str) -> np.ndarray:
    """A pose column, with the survey table's limits of its angle (heading_tx -> heading)."""
    return _numeric(df, name, source, limits=name.rsplit("_", 1)[0])


def pings_from_frame(df: pl.DataFrame, *, source: str = "<memory>") -> Pings:
    """Validate a DataFrame with the documented columns; errors name source, row and column."""
    cols = list(df.columns)
    _check_columns(df, PING_COLUMNS, _REQUIRED, source, "the ping table", "time_rx and the *_rx pose optional")
    rx_given = [c for c in POSE_RX if c in cols]
    if rx_given and len(rx_given) != len(POSE_RX):
        lack = [c for c in POSE_RX if c not in cols]
        raise SurveyError(f"the receive pose needs all of {list(POSE_RX)} or none; missing {lack}",
                          path=source, column=lack[0])
    ids = df.get_column("transponder").cast(pl.String).str.strip_chars()
    null = (ids.is_null() | (ids == "")).to_numpy()
    if null.any():
        r = int(np.flatnonzero(null)[0])
        raise SurveyError("empty transponder id", path=source, row=r, column="transponder")
    t_tx, is_utc = _parse_time(df.get_column("time_tx"), source)
    if "time_rx" in cols:
        t_rx, _ = _parse_time(df.get_column("time_rx"), source)
    else:
        t_rx = np.full(df.height, np.nan)
    for name, t in (("time_tx", t_tx), ("time_rx", t_rx if "time_rx" in cols else t_tx)):
        bad = ~np.isfinite(t)
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise SurveyError("time is NaN or infinite", path=source, row=r, column=name)
    tt = _numeric(df, "travel_time", source)
    bad = tt <= 0
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise SurveyError(f"travel time {tt[r]} s is not positive ({int(bad.sum())} such rows)", path=source,
                          row=r, column="travel_time")
    if "time_rx" in cols:
        bad = t_rx < t_tx
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise SurveyError(f"receive epoch {t_rx[r]!r} is before the transmit epoch {t_tx[r]!r}", path=source,
                              row=r, column="time_rx")
    tx = np.column_stack([_checked(df, c, source) for c in POSE_TX])
    rx = np.column_stack([_checked(df, c, source) for c in POSE_RX]) if rx_given else tx.copy()
    return Pings(transponder=ids.to_numpy().astype(str), time_tx=t_tx, time_rx=t_rx, travel_time=tt,
                 p_tx=tx[:, :3], attitude_tx=tx[:, 3:], p_rx=rx[:, :3], attitude_rx=rx[:, 3:], source=source,
                 meta={"time_is_utc": is_utc, "receive_pose_given": bool(rx_given)})


def read_pings(path: str | os.PathLike) -> Pings:
    """Read and validate a ping table (CSV or Parquet); the file is only read."""
    p = Path(path)
    return pings_from_frame(_read_frame(p), source=str(p))


def write_pings(pings: Pings, path: str | os.PathLike) -> Path:
    """Write a ping table to CSV or Parquet by suffix, whole or not at all."""
    p = Path(path)
    df = pings.to_frame()
    with atomic_path(p) as tmp:
        df.write_parquet(tmp) if p.suffix.lower() in (".parquet", ".pq") else df.write_csv(tmp)
    return p
