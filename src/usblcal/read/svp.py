"""Sound-velocity profiles (SVP): a CSV or Parquet table with columns ``depth`` and ``speed``.

=======  ======  ==========================================================
column   unit    meaning
=======  ======  ==========================================================
depth    m       depth below the sea surface, positive down, increasing
speed    m/s     sound speed at that depth (plausible sea water: 1350-1800)
=======  ======  ==========================================================

Between samples the speed is linear in depth (constant-gradient layers); above the
first and below the last sample it is held constant (see docs/box-in.md).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from .survey import SurveyError, _check_columns, _numeric, _read_frame

__all__ = ["SVP_COLUMNS", "SPEED_LIMITS_MPS", "SoundSpeedProfile", "read_svp", "svp_from_frame"]

SVP_COLUMNS = ("depth", "speed")
#: Plausible sound speeds in sea water (m/s); values outside are refused as a unit or column mix-up.
SPEED_LIMITS_MPS = (1350.0, 1800.0)


@dataclass(frozen=True)
class SoundSpeedProfile:
    """A validated profile: ``depth_m`` (K,) strictly increasing, positive down from the
    sea surface; ``speed_mps`` (K,). Linear between samples, constant outside them."""

    depth_m: np.ndarray
    speed_mps: np.ndarray
    source: str = "<memory>"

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

    def speed_at(self, depth_m) -> np.ndarray:
        """Sound speed (m/s) at ``depth_m`` (positive down): linear between samples,
        constant beyond the first and last."""
        return np.interp(np.asarray(depth_m, dtype=float), self.depth_m, self.speed_mps)

    def to_frame(self) -> pl.DataFrame:
        return pl.DataFrame({"depth": self.depth_m, "speed": self.speed_mps})

    def thinned(self, tol_mps: float) -> "SoundSpeedProfile":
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
    def constant(cls, speed_mps: float) -> "SoundSpeedProfile":
        """A uniform water column."""
        return cls(np.array([0.0]), np.array([float(speed_mps)]), source=f"<constant {speed_mps} m/s>")


def svp_from_frame(df: pl.DataFrame, *, source: str = "<memory>") -> SoundSpeedProfile:
    """Validate a DataFrame with columns depth, speed; errors name the source, row and column."""
    _check_columns(df, SVP_COLUMNS, SVP_COLUMNS, source, "a sound-velocity profile", "depth m down, speed m/s")
    z = _numeric(df, "depth", source)
    c = _numeric(df, "speed", source)
    dz = np.diff(z)
    if np.any(dz <= 0):
        r = int(np.flatnonzero(dz <= 0)[0]) + 1
        raise SurveyError(f"depth {z[r]} m does not increase (previous row {z[r - 1]} m); sort the profile and "
                          f"drop repeated depths (a down- and an up-cast must be separate files)",
                          path=source, row=r, column="depth")
    lo, hi = SPEED_LIMITS_MPS
    bad = (c < lo) | (c > hi)
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise SurveyError(f"speed {c[r]} m/s is outside the plausible range [{lo:g}, {hi:g}] m/s for sea water",
                          path=source, row=r, column="speed")
    return SoundSpeedProfile(z, c, source=source)


def read_svp(path: str | os.PathLike) -> SoundSpeedProfile:
    """Read and validate a sound-velocity profile (CSV or Parquet); the file is only read."""
    p = Path(path)
    return svp_from_frame(_read_frame(p), source=str(p))
