"""Sound-velocity profiles (SVP): a CSV or Parquet table with columns ``depth`` and ``speed``.

=======  ======  ==========================================================
column   unit    meaning
=======  ======  ==========================================================
depth    m       depth below the sea surface, positive down, increasing
speed    m/s     sound speed at that depth (plausible sea water: 1350-1800)
=======  ======  ==========================================================

Between samples the speed is linear in depth (constant-gradient layers); above the
first and below the last sample it is held constant (see docs/box-in.md).

Columns named otherwise (``columns={"depth": "Depth (m)", "speed": "SV"}``), extra
columns, other delimiters and decimal commas are read as for the survey table
(docs/survey-table.md, "Tables as systems export them").
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from .._lazy import lazy_module
from .._text import printable
from ._table import Number, Table, TableFormat, TableLimits, frame_table, num, opened_table, read_columns, reading_info

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["SVP_COLUMNS", "SVP_SPECS", "SPEED_LIMITS_MPS", "DEPTH_LIMITS_M", "SoundSpeedProfile", "read_svp",
           "svp_from_frame"]

SVP_COLUMNS = ("depth", "speed")
#: Plausible sound speeds in sea water (m/s); values outside are refused as a unit or column mix-up.
SPEED_LIMITS_MPS = (1350.0, 1800.0)
#: Plausible depths (m, positive down): a little above the sea surface to below the deepest trench.
DEPTH_LIMITS_M = (-100.0, 12000.0)
SVP_SPECS = {"depth": Number(*DEPTH_LIMITS_M, "m", what="depth"),
             "speed": Number(*SPEED_LIMITS_MPS, "m/s", what="speed", hint="not a sound speed in sea water")}


@dataclass(frozen=True)
class SoundSpeedProfile:
    """A validated profile: ``depth_m`` (K,) strictly increasing, positive down from the
    sea surface; ``speed_mps`` (K,). Linear between samples, constant outside them.
    ``meta``: how it was read (``meta["reading"]``, from a table)."""

    depth_m: np.ndarray
    speed_mps: np.ndarray
    source: str = "<memory>"
    meta: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        z = np.asarray(self.depth_m, dtype=float).reshape(-1)
        c = np.asarray(self.speed_mps, dtype=float).reshape(-1)
        if z.shape != c.shape or len(z) < 1:
            raise ValueError("a sound-speed profile needs depth and speed arrays of the same length (at least 1)")
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(c))):
            raise ValueError("sound-speed profile values must be finite")
        if np.any(np.diff(z) <= 0):
            raise ValueError("sound-speed profile depths must increase strictly")
        if np.any(c <= 0):
            raise ValueError("sound speeds must be positive")
        object.__setattr__(self, "depth_m", z)
        object.__setattr__(self, "speed_mps", c)

    def __len__(self) -> int:
        return len(self.depth_m)

    def __repr__(self) -> str:
        return (f"SoundSpeedProfile({len(self)} samples, {self.depth_m[0]:g} to {self.depth_m[-1]:g} m deep, "
                f"{np.min(self.speed_mps):.1f} to {np.max(self.speed_mps):.1f} m/s, from {printable(self.source, 60)})")

    def speed_at(self, depth_m: ArrayLike) -> np.ndarray:
        """Sound speed (m/s) at ``depth_m`` (positive down): linear between samples,
        constant beyond the first and last."""
        return np.interp(np.asarray(depth_m, dtype=float), self.depth_m, self.speed_mps)

    def to_frame(self) -> pl.DataFrame:
        """The profile as a table: depth (m, positive down) and speed (m/s)."""
        return pl.DataFrame({"depth": self.depth_m, "speed": self.speed_mps})

    def thinned(self, tol_mps: float) -> SoundSpeedProfile:
        """The fewest samples (Douglas-Peucker) whose linear interpolation stays within
        ``tol_mps`` of this profile at every sample: a dense cast (1 m bins) made fast to
        ray-trace. The first and last samples are always kept."""
        if not tol_mps > 0 or len(self) <= 2:
            return self
        z, c = self.depth_m, self.speed_mps
        keep = np.zeros(len(z), dtype=bool)
        keep[[0, -1]] = True
        stack = [(0, len(z) - 1)]
        while stack:
            i, j = stack.pop()
            if j - i < 2:
                continue
            seg = slice(i + 1, j)
            line = c[i] + (c[j] - c[i]) * (z[seg] - z[i]) / (z[j] - z[i])
            dev = np.abs(c[seg] - line)
            k = int(np.argmax(dev))
            if dev[k] > tol_mps:
                m = i + 1 + k
                keep[m] = True
                stack += [(i, m), (m, j)]
        return SoundSpeedProfile(z[keep], c[keep], source=f"{self.source} (thinned to {tol_mps:g} m/s)")

    @classmethod
    def constant(cls, speed_mps: float) -> SoundSpeedProfile:
        """A uniform water column."""
        return cls(np.array([0.0]), np.array([float(speed_mps)]), source=f"<constant {speed_mps} m/s>")


def svp_from_frame(df: pl.DataFrame, *, source: str = "<memory>",
                   columns: Mapping[str, str] | None = None) -> SoundSpeedProfile:
    """Validate a DataFrame with columns depth, speed (``columns``: canonical name -> the
    frame's column); errors name the source, row and column."""
    return _svp(frame_table(df, source, TableFormat(columns=columns or {})))


def _svp(t: Table) -> SoundSpeedProfile:
    got = read_columns(t, SVP_SPECS, required=SVP_COLUMNS, what="a sound-velocity profile",
                       note="depth m down, speed m/s")
    z, c = got.values["depth"], got.values["speed"]
    dz = np.diff(z)
    if np.any(dz <= 0):
        bad = np.flatnonzero(dz <= 0)
        r = int(bad[0]) + 1
        more = f" ({bad.size} such rows)" if bad.size > 1 else ""
        raise t.error(f"depth {num(z[r])} m does not increase (previous row {num(z[r - 1])} m){more}; sort the "
                      f"profile and drop repeated depths (a down- and an up-cast must be separate files)",
                      row=r, column="depth")
    return SoundSpeedProfile(z, c, source=t.source, meta={"reading": reading_info(t, got)})


def read_svp(path: str | os.PathLike | BinaryIO, *, comment_prefix: str | None = None,
             columns: Mapping[str, str] | None = None, delimiter: str | None = None,
             decimal_comma: bool = False, limits: TableLimits | None = None) -> SoundSpeedProfile:
    """Read and validate a sound-velocity profile (CSV or Parquet). ``path`` is exactly one
    file (never a glob pattern) or a binary stream, only read; ``comment_prefix``: CSV lines
    starting with it are comments (default None: every line is data). ``columns`` (canonical
    name -> the table's column; default: by name, case-insensitively), ``delimiter``
    (default: sniffed), ``decimal_comma`` (default False) and ``limits`` are as
    :func:`usblcal.read.survey.read_survey`'s; other columns are not used (named in
    ``meta["reading"]``)."""
    fmt = TableFormat(columns=columns or {}, delimiter=delimiter, decimal_comma=decimal_comma)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits) as t:
        return _svp(t)
