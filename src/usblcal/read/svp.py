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
from functools import cached_property
from typing import TYPE_CHECKING, BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .._lazy import lazy_module
from .._text import printable
from ._table import (
    Number,
    SurveyError,
    Table,
    TableFormat,
    TableLimits,
    Time,
    check_increasing,
    frame_table,
    opened_table,
    read_columns,
    reading_info,
)

if TYPE_CHECKING:
    import polars as pl
else:
    pl = lazy_module("polars")

__all__ = ["SVP_COLUMNS", "SVP_SPECS", "SPEED_LIMITS_MPS", "DEPTH_LIMITS_M", "MAX_SAMPLES", "MAX_LAYERS",
           "THIN_TOL_MPS", "MAX_THIN_TOL_MPS", "MAX_EXTRAPOLATION_M", "ProfileError", "ProfileTableError",
           "SoundSpeedProfile", "read_svp", "svp_from_frame", "Cast", "read_svp_casts", "SVP_CAST_SPECS"]

SVP_COLUMNS = ("depth", "speed")
#: Plausible sound speeds in sea water (m/s); values outside are refused as a unit or column mix-up.
SPEED_LIMITS_MPS = (1350.0, 1800.0)
#: Plausible depths (m, positive down): a little above the sea surface to below the deepest trench.
DEPTH_LIMITS_M = (-100.0, 12000.0)
#: The most samples a profile may have (a 1 cm cast to 12 km is 1.2 million); more are refused.
MAX_SAMPLES = 2_000_000
#: The most samples the sound-speed models trace through: a longer profile is thinned to at
#: most this many (:attr:`SoundSpeedProfile.modelled`), so that no cost grows with samples x fixes.
MAX_LAYERS = 500
#: The first thinning tolerance (m/s) tried for a profile longer than :data:`MAX_LAYERS`; it is
#: doubled until the thinned profile has at most :data:`MAX_LAYERS` samples.
THIN_TOL_MPS = 0.001
#: The largest thinning tolerance (m/s): a profile that needs more to fit in :data:`MAX_LAYERS`
#: samples is refused (smooth or bin it first).
MAX_THIN_TOL_MPS = 0.256
#: How far (m) a depth the models need may lie above the first or below the last sample before
#: the profile is refused, unless extending it with its end speeds is asked for.
MAX_EXTRAPOLATION_M = 5.0
SVP_SPECS = {"depth": Number(*DEPTH_LIMITS_M, "m", what="depth"),
             "speed": Number(*SPEED_LIMITS_MPS, "m/s", what="speed", hint="not a sound speed in sea water")}
#: The columns of a table of several casts: a ``time`` column (s or ISO-8601 with a date, as the
#: survey's) says which cast each row belongs to (one cast per distinct time).
SVP_CAST_SPECS = {**SVP_SPECS, "time": Time()}


class ProfileError(InputError):
    """A sound-velocity profile that cannot serve as asked: too many samples, too rough to
    thin, or not reaching the depths the models need (the message names the profile and the
    depths). A profile table that cannot be read raises its subclass :class:`ProfileTableError`."""


class ProfileTableError(ProfileError, SurveyError):
    """A sound-velocity profile table that cannot be read: the file, row, column (the fields
    of :class:`~usblcal.read._tablespec.TableError`). A :class:`ProfileError`; also a
    :class:`~usblcal.read.survey.SurveyError` for one release, so that an ``except
    SurveyError`` written for the profile table still catches it."""


def _douglas_peucker(z: np.ndarray, c: np.ndarray, tol_mps: float, cap: int | None = None) -> np.ndarray | None:
    """The mask of the fewest samples (Douglas-Peucker) whose linear interpolation stays
    within ``tol_mps`` of c(z) at every sample; None as soon as more than ``cap`` are kept."""
    keep = np.zeros(len(z), dtype=bool)
    keep[[0, -1]] = True
    kept = 2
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
            kept += 1
            if cap is not None and kept > cap:
                return None
            stack += [(i, m), (m, j)]
    return keep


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
        if len(z) > MAX_SAMPLES:
            raise ProfileError(f"{printable(self.source, 60)}: {len(z)} samples, more than the {MAX_SAMPLES} a "
                               f"profile may have (docs/limits.md); bin it to fewer depths first")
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
        keep = _douglas_peucker(self.depth_m, self.speed_mps, tol_mps)
        assert keep is not None   # no cap
        return self._subset(keep, tol_mps)

    def _subset(self, keep: np.ndarray, tol_mps: float) -> SoundSpeedProfile:
        return SoundSpeedProfile(self.depth_m[keep], self.speed_mps[keep],
                                 source=f"{self.source} (thinned to {tol_mps:g} m/s)",
                                 meta={"thinned_from": len(self), "thin_tol_mps": tol_mps})

    @cached_property
    def modelled(self) -> SoundSpeedProfile:
        """The profile the sound-speed models trace through (computed once): this one when it
        has at most :data:`MAX_LAYERS` samples, else thinned to at most that many at the first
        tolerance of :data:`THIN_TOL_MPS`, doubled, ... up to :data:`MAX_THIN_TOL_MPS` that
        gets there (``meta["thin_tol_mps"]``). The thinned speed is within that tolerance of
        this profile at every depth (both are linear between samples). Raises
        :class:`ProfileError` when even the largest tolerance keeps too many samples."""
        if len(self) <= MAX_LAYERS:
            return self
        tol = THIN_TOL_MPS
        while tol <= MAX_THIN_TOL_MPS * (1 + 1e-9):
            keep = _douglas_peucker(self.depth_m, self.speed_mps, tol, cap=MAX_LAYERS)
            if keep is not None:
                return self._subset(keep, tol)
            tol *= 2.0
        raise ProfileError(f"{printable(self.source, 60)}: {len(self)} samples too rough to thin to {MAX_LAYERS} "
                           f"layers within {MAX_THIN_TOL_MPS:g} m/s (docs/limits.md): it is noisier than a sound "
                           f"speed varies; smooth the cast or average it in depth bins first")

    @property
    def uniform(self) -> bool:
        """A uniform water column by construction (:meth:`constant`): it covers every depth."""
        return bool(self.meta.get("uniform"))

    def coverage_gaps(self, depth_m: ArrayLike) -> tuple[float, float]:
        """How far (m, >= 0) the finite depths ``depth_m`` (positive down) reach above the
        first sample and below the last (0, 0 for a :attr:`uniform` profile, or no depth)."""
        z = np.asarray(depth_m, dtype=float).reshape(-1)
        z = z[np.isfinite(z)]
        if self.uniform or not z.size:
            return 0.0, 0.0
        return max(float(self.depth_m[0] - z.min()), 0.0), max(float(z.max() - self.depth_m[-1]), 0.0)

    def check_coverage(self, depth_m: ArrayLike, *, extend: bool = False,
                       what: str = "the fixes") -> tuple[float, float]:
        """The :meth:`coverage_gaps` of ``depth_m``; raises :class:`ProfileError`, naming the
        profile and the depths, when one is larger than :data:`MAX_EXTRAPOLATION_M` and
        ``extend`` is False (with ``extend`` the end samples' speeds are held beyond them).
        ``what``: whose depths, for the message."""
        above, below = self.coverage_gaps(depth_m)
        if not extend and max(above, below) > MAX_EXTRAPOLATION_M:
            z = np.asarray(depth_m, dtype=float).reshape(-1)
            z = z[np.isfinite(z)]
            src, z0, z1 = printable(self.source, 4096), self.depth_m[0], self.depth_m[-1]   # a path: whole
            span = f"one sample, at {z0:g} m" if len(self) == 1 else f"samples from {z0:g} to {z1:g} m deep"
            where = (f"down to {z.max():.1f} m, {below:.1f} m below its last sample" if below >= above else
                     f"up to {z.min():.1f} m, {above:.1f} m above its first sample")
            raise ProfileError(f"sound-velocity profile {src} ({span}) does not reach the depths of {what}: they go "
                               f"{where} (more than {MAX_EXTRAPOLATION_M:g} m, docs/limits.md). Give a cast that "
                               f"covers the water column, or hold its end speeds beyond it with --svp-extend "
                               f"(calibrate, boxin, simulate; a result JSON keeps that choice for apply and verify)")
        return above, below

    @classmethod
    def constant(cls, speed_mps: float) -> SoundSpeedProfile:
        """A uniform water column."""
        return cls(np.array([0.0]), np.array([float(speed_mps)]), source=f"<constant {speed_mps} m/s>",
                   meta={"uniform": True})


def svp_from_frame(df: pl.DataFrame, *, source: str = "<memory>",
                   columns: Mapping[str, str] | None = None) -> SoundSpeedProfile:
    """Validate a DataFrame with columns depth, speed (``columns``: canonical name -> the
    frame's column); errors name the source, row and column."""
    return _svp(frame_table(df, source, TableFormat(columns=columns or {}), error=ProfileTableError))


def _svp(t: Table) -> SoundSpeedProfile:
    return _profile(t, read_columns(t, SVP_CAST_SPECS, required=SVP_COLUMNS, what="a sound-velocity profile",
                                    note="depth m down, speed m/s"))


def _profile(t: Table, got) -> SoundSpeedProfile:
    """The one profile of table ``t``'s resolved columns ``got`` (one cast when it has times)."""
    if "time" in got.values:
        casts = _casts(t, got)
        if len(casts) > 1:
            raise t.error(f"the table holds {len(casts)} casts (its time column has {len(casts)} distinct times): "
                          f"read it with read_svp_casts, or give it to calibrate as --svp FILE (docs/sound-speed.md)")
        return casts[0].profile
    z, c = got.values["depth"], got.values["speed"]
    check_increasing(t, z, "depth", " m", "sort the profile and drop repeated depths (a down- and an up-cast must be "
                     "separate files)")
    return SoundSpeedProfile(z, c, source=t.source, meta={"reading": reading_info(t, got)})


@dataclass(frozen=True)
class Cast:
    """One cast of a table of several: ``time_s`` (s, as the survey's times) and its profile.
    ``time_is_utc``: the time was a date-time (UTC epoch seconds)."""

    time_s: float
    profile: SoundSpeedProfile
    time_is_utc: bool = False


def _casts(t: Table, got) -> list[Cast]:
    """The casts of a table with a time column: one per run of rows with one time; the runs
    must be in increasing time, and each cast's depths must increase strictly."""
    time = np.asarray(got.values["time"], dtype=float)
    z, c = got.values["depth"], got.values["speed"]
    utc = got.time_kinds.get("time", "seconds") != "seconds"
    starts = np.flatnonzero(np.r_[True, time[1:] != time[:-1]])
    ends = np.r_[starts[1:], len(time)]
    back = np.flatnonzero(np.diff(time[starts]) <= 0)
    if back.size:
        r = int(starts[back[0] + 1])
        raise t.error(f"a cast at time {time[r]:.3f} s after one at {time[starts[back[0]]]:.3f} s: "
                      f"give each cast's rows together, the casts in increasing time", row=r, column="time")
    info = reading_info(t, got)
    out = []
    for i, j in zip(starts, ends):
        bad = np.flatnonzero(np.diff(z[i:j]) <= 0)
        if bad.size:
            r = int(i + bad[0] + 1)
            raise t.error(f"depth {z[r]:g} m does not increase within the cast at time {time[i]:.3f} s "
                          f"(previous {z[r - 1]:g} m): sort each cast by depth and drop repeated depths",
                          row=r, column="depth")
        out.append(Cast(float(time[i]), SoundSpeedProfile(z[i:j], c[i:j], source=f"{t.source} at {time[i]:.3f} s",
                                                          meta={"reading": info, "rows": [int(i), int(j)]}),
                        time_is_utc=utc))
    return out


def read_svp_casts(path: str | os.PathLike | BinaryIO, *, comment_prefix: str | None = None,
                   columns: Mapping[str, str] | None = None, delimiter: str | None = None,
                   decimal_comma: bool = False, limits: TableLimits | None = None) -> list[Cast]:
    """Read a table of several casts: columns depth, speed and time (s or ISO-8601 with a
    date, as the survey's times). The rows of one time are one cast, the casts in increasing
    time. A table without a time column is one cast at time NaN (its time given otherwise,
    e.g. ``--svp FILE@TIME``). Options as :func:`read_svp`'s."""
    fmt = TableFormat(columns=columns or {}, delimiter=delimiter, decimal_comma=decimal_comma)
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits,
                      error=ProfileTableError) as t:
        got = read_columns(t, SVP_CAST_SPECS, required=SVP_COLUMNS, what="a sound-velocity profile",
                           note="depth m down, speed m/s, time s")
        if "time" in got.values:
            return _casts(t, got)
        return [Cast(float("nan"), _profile(t, got))]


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
    with opened_table(path, comment_prefix=comment_prefix, table_format=fmt, limits=limits,
                      error=ProfileTableError) as t:
        return _svp(t)
