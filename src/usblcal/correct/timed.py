"""Sound speed that changes while the survey runs: several casts with their times, and the
profile of each fix interpolated in time between the two casts around it
(docs/sound-speed.md, "Sound speed that changes in time").

The casts are put on one depth grid: every sample depth of every cast within the depths all
casts cover (from the deepest first sample to the shallowest last one). At a time t between
casts i and i+1 the speed at each depth of the grid is linear in time between theirs. Before
the first cast and after the last the nearest cast is used, and :class:`TimedProfiles`
records how far outside the fixes were (:meth:`TimedProfiles.outside_note`).

The fix model traces one profile for many fixes at once, so the fixes are grouped in time
bins: ``n_bins`` equal bins between the first and last cast, each traced through the profile
at its middle (fixes before the first or after the last cast through that cast). A linear
change of sound speed over the survey is then modelled within half a bin's change (with 20
bins, 1/40 of the change between casts).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .._text import printable
from ..read.svp import ProfileError, SoundSpeedProfile

__all__ = ["TimedProfiles", "DEFAULT_TIME_BINS", "MAX_TIME_BINS"]

#: The time bins between the first and the last cast (module docstring).
DEFAULT_TIME_BINS = 20
#: The most time bins: each is one profile traced for its fixes.
MAX_TIME_BINS = 1000


@dataclass(frozen=True)
class TimedProfiles:
    """Casts with their times, interpolated in time per depth (module docstring).

    - times_s (K,): the casts' times (s, as the survey's), strictly increasing, K >= 1;
    - profiles (K,): their :class:`~usblcal.read.svp.SoundSpeedProfile`;
    - n_bins: time bins between the first and the last cast (:data:`DEFAULT_TIME_BINS`).

    ``outside_s`` records how far (s) fixes lay before the first cast and after the last
    (the largest over every use; not given by the caller).
    """

    times_s: np.ndarray
    profiles: tuple
    n_bins: int = DEFAULT_TIME_BINS
    outside_s: dict = field(default_factory=lambda: {"before": 0.0, "after": 0.0}, compare=False, repr=False)
    _bins: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def __post_init__(self):
        t = np.asarray(self.times_s, dtype=float).reshape(-1)
        profs = tuple(self.profiles)
        if len(t) < 1 or len(t) != len(profs):
            raise ValueError(f"TimedProfiles needs one time per cast and at least one cast, got {len(t)} times "
                             f"for {len(profs)} profiles")
        if not np.all(np.isfinite(t)):
            raise ValueError("every cast needs a finite time (s, as the survey's): give --svp FILE@TIME")
        if np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ValueError(f"the casts' times must increase strictly: cast {i + 2} at {t[i + 1]:.3f} s follows "
                             f"cast {i + 1} at {t[i]:.3f} s")
        for p in profs:
            if not isinstance(p, SoundSpeedProfile):
                raise TypeError("each cast must be a SoundSpeedProfile (usblcal.read.read_svp)")
        if not (isinstance(self.n_bins, (int, np.integer)) and 1 <= self.n_bins <= MAX_TIME_BINS):
            raise ValueError(f"n_bins must be an integer from 1 to {MAX_TIME_BINS}, got {self.n_bins!r}")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "profiles", profs)
        object.__setattr__(self, "_grid", self._common_grid())

    @classmethod
    def of(cls, casts: Sequence[tuple[float, SoundSpeedProfile]], n_bins: int = DEFAULT_TIME_BINS) -> TimedProfiles:
        """From (time s, profile) pairs in any order (e.g. :func:`~usblcal.read.svp.read_svp_casts`'s)."""
        pairs = sorted(((float(t), p) for t, p in casts), key=lambda tp: tp[0])
        return cls(np.array([t for t, _ in pairs]), tuple(p for _, p in pairs), n_bins=n_bins)

    def __len__(self) -> int:
        return len(self.times_s)

    def _common_grid(self) -> np.ndarray:
        profs = [p for p in self.profiles if not p.uniform]
        if not profs:
            return np.array([0.0])
        lo = max(float(p.depth_m[0]) for p in profs)
        hi = min(float(p.depth_m[-1]) for p in profs)
        if lo > hi:
            raise ProfileError(f"the casts cover no common depth: one starts at {lo:g} m, another ends at {hi:g} m "
                               f"({', '.join(printable(p.source, 60) for p in profs)})")
        z = np.unique(np.concatenate([p.depth_m for p in profs]))
        return z[(z >= lo) & (z <= hi)]

    def profile_at(self, time_s: float) -> SoundSpeedProfile:
        """The profile at ``time_s`` (s): per depth of the common grid, linear in time between
        the two casts around it; the nearest cast before the first or after the last."""
        t = float(time_s)
        T = self.times_s
        if len(T) == 1 or t <= T[0]:
            return self.profiles[0] if len(T) == 1 or t < T[0] else self._on_grid(0, 1, 0.0, t)
        if t >= T[-1]:
            return self.profiles[-1] if t > T[-1] else self._on_grid(len(T) - 2, len(T) - 1, 1.0, t)
        i = int(np.searchsorted(T, t, side="right")) - 1
        w = (t - T[i]) / (T[i + 1] - T[i])
        return self._on_grid(i, i + 1, w, t)

    def _on_grid(self, i: int, j: int, w: float, t: float) -> SoundSpeedProfile:
        z = self._grid  # type: ignore[attr-defined]
        c = (1.0 - w) * self.profiles[i].speed_at(z) + w * self.profiles[j].speed_at(z)
        uniform = all(p.uniform for p in self.profiles)
        return SoundSpeedProfile(z, c, source=f"casts at {self.times_s[i]:.3f} and {self.times_s[j]:.3f} s "
                                              f"interpolated to {t:.3f} s",
                                 meta={"uniform": True} if uniform else {})

    def bin_of(self, time_s: ArrayLike) -> np.ndarray:
        """The time bin of each time (s): -1 before the first cast, ``n_bins`` after the last,
        else 0 .. n_bins - 1 (module docstring). Records how far outside the casts times lie."""
        t = np.asarray(time_s, dtype=float).reshape(-1)
        if not np.all(np.isfinite(t)):
            raise ValueError("every fix needs a finite time to take its profile from the casts")
        T0, T1 = self.times_s[0], self.times_s[-1]
        before, after = t < T0, t > T1
        o = self.outside_s
        if before.any():
            o["before"] = max(o["before"], float(T0 - t.min()))
        if after.any():
            o["after"] = max(o["after"], float(t.max() - T1))
        if len(self.times_s) == 1:
            return np.zeros(len(t), dtype=int)
        k = np.floor((t - T0) / (T1 - T0) * self.n_bins).astype(int)
        k = np.clip(k, 0, self.n_bins - 1)
        k[before], k[after] = -1, self.n_bins
        return k

    def bin_profile(self, k: int) -> SoundSpeedProfile:
        """The profile of time bin ``k`` (:meth:`bin_of`), made once."""
        k = int(k)
        if k not in self._bins:
            if len(self.times_s) == 1 or k < 0:
                prof = self.profiles[0]
            elif k >= self.n_bins:
                prof = self.profiles[-1]
            else:
                T0, T1 = self.times_s[0], self.times_s[-1]
                prof = self.profile_at(T0 + (k + 0.5) * (T1 - T0) / self.n_bins)
            self._bins[k] = prof
        return self._bins[k]

    def outside_note(self) -> str | None:
        """A sentence saying that, and how far, fixes lay before the first cast or after the
        last (each modelled through that cast); None when none did."""
        o = self.outside_s
        parts = ([f"fixes up to {o['before']:.0f} s before the first cast ({self.times_s[0]:.3f} s)"]
                 if o["before"] > 0 else []) + \
                ([f"fixes up to {o['after']:.0f} s after the last cast ({self.times_s[-1]:.3f} s)"]
                 if o["after"] > 0 else [])
        if not parts:
            return None
        return ("sound-velocity casts in time: " + " and ".join(parts)
                + "; those fixes are modelled through the nearest cast, not water measured at their time")

    def describe(self) -> list[dict]:
        """The casts as plain values: each one's time (s), source and samples."""
        return [{"time_s": float(t), "profile": p.source, "n_samples": len(p),
                 "depth_range_m": [float(p.depth_m[0]), float(p.depth_m[-1])]}
                for t, p in zip(self.times_s, self.profiles)]
