"""Field calibration patterns, sized by the water depth (the legs of a :class:`Scenario`).

:func:`pattern` builds one of :data:`PATTERNS` for a transponder at ``depth_m``:

========  ======================================================  =============================
pattern   what the vessel does                                    size (``size_m``), default
========  ======================================================  =============================
lines     the eight lines of the Chen 2013 trial (its courses and offsets d)       half-length of each line:
                                                                  300 m x depth / 297.09 m
spin      one station over the transponder, turning through       (none)
          ``headings`` headings (default 8)
cardinal  four stations N, E, S, W of the transponder, each       station offset: depth / 2
          turning through ``headings`` headings (default 4)
box       four lines round the transponder, sailed clockwise      half side: depth / 2
star      ``headings`` lines (default 8) through the transponder,  half-length: depth
          at courses 360 / headings apart
========  ======================================================  =============================

Stations hold ``station_fixes`` fixes at each heading (default 100: 100-200 fixes per
heading and station is the practitioners' rule). At the depth of the Chen 2013 trial and with no size given,
``lines`` is exactly :func:`~usblcal.simulate.survey.chen2013_trial`'s lines.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .. import _check, _lazy
from .names import OLD_NAMES, PATTERNS
from .survey import (
    CHEN2013_TRANSPONDER_N,
    NOISE_PRESETS,
    LinePlan,
    Noise,
    Scenario,
    StationPlan,
    box,
    cardinal_points,
    chen2013_lines,
)

__all__ = ["PATTERNS", "CHEN2013_DEPTH_M", "STATION_FIXES", "pattern", "spin_pattern", "star", "field_scenario"]

#: The transponder of the Chen 2013 trial depth (m below the sea surface).
CHEN2013_DEPTH_M = -CHEN2013_TRANSPONDER_N[2]
#: Fixes per heading at a station, by default.
STATION_FIXES = 100
_DEFAULT_HEADINGS = {"spin": 8, "cardinal": 4, "star": 8}


def _headings(n: int) -> tuple[float, ...]:
    return tuple(float(h) for h in np.arange(n) * (360.0 / n))


def spin_pattern(headings: int = 8, station_fixes: int = STATION_FIXES, label: str = "SPIN") -> StationPlan:
    """One station over the transponder turning through ``headings`` equally spaced headings
    (0, 360 / headings, ...), ``station_fixes`` fixes at each."""
    return StationPlan(label, offset_en_m=(0.0, 0.0), headings_deg=_headings(headings), fixes_per_heading=station_fixes)


def star(half_length_m: float, headings: int = 8, prefix: str = "S") -> list[LinePlan]:
    """``headings`` lines through the transponder (offset 0), at courses 0, 360 / headings, ...
    (clockwise from grid north), each from -half_length_m to +half_length_m about the
    transponder."""
    return [LinePlan(f"{prefix}{k + 1}", c, 0.0, half_length_m=half_length_m)
            for k, c in enumerate(_headings(headings))]


def pattern(name: str, depth_m: float = CHEN2013_DEPTH_M, *, size_m: float | None = None, headings: int | None = None,
            station_fixes: int | None = None) -> list:
    """The legs of pattern ``name`` (:data:`PATTERNS`) for a transponder ``depth_m`` below the
    sea surface; ``size_m``, ``headings`` and ``station_fixes`` as the module's table (None:
    the default). A setting the pattern has no use for is refused, naming it."""
    name = _check.choice("pattern", name, PATTERNS)
    depth = _check.number("depth_m", depth_m, _check.DEPTH_M)
    size = _check.optional_number("size_m", size_m, _check.DISTANCE_M)
    if headings is not None and name not in _DEFAULT_HEADINGS:
        raise ValueError(f"pattern {name}: headings apply to {', '.join(_DEFAULT_HEADINGS)} only")
    if station_fixes is not None and name not in ("spin", "cardinal"):
        raise ValueError(f"pattern {name}: station_fixes apply to spin and cardinal only")
    if size is not None and name == "spin":
        raise ValueError("pattern spin has no size (it is one station over the transponder)")
    n = _check.integer("headings", headings if headings is not None else _DEFAULT_HEADINGS.get(name, 4),
                       _check.Range(2, 72))
    m = _check.integer("station_fixes", station_fixes if station_fixes is not None else STATION_FIXES,
                       _check.Range(2, 100_000))
    if name == "lines":
        scale = depth / CHEN2013_DEPTH_M
        half = size if size is not None else (300.0 if depth == CHEN2013_DEPTH_M else 300.0 * scale)
        return chen2013_lines(half, 1.0 if depth == CHEN2013_DEPTH_M else scale)
    if name == "spin":
        return [spin_pattern(n, m)]
    if name == "cardinal":
        return cardinal_points(size if size is not None else depth / 2.0, _headings(n), m)
    if name == "box":
        return box(size if size is not None else depth / 2.0)
    return star(size if size is not None else depth, n)


def field_scenario(pattern_name: str = "lines", depth_m: float | None = None, *, size_m: float | None = None,
                   headings: int | None = None, station_fixes: int | None = None, noise: str | Noise = "field",
                   line_extent_m: tuple[float, float] | None = None, outlier_fraction: float = 0.0,
                   **overrides: Any) -> Scenario:
    """A :class:`Scenario` of pattern ``pattern_name`` (:func:`pattern`) over the transponder
    position of the Chen 2013 sea trial at ``depth_m`` below the sea surface (None: its 297.09 m).

    noise: a name of :data:`~usblcal.simulate.survey.NOISE_PRESETS` (``field``, ``chen2013``,
    ``none``; ``seed``, the old name of ``chen2013``, with a DeprecationWarning) or a
    :class:`Noise`; ``outlier_fraction`` of gross outliers is added to it.
    line_extent_m: (start, end) m along every line from its closest approach (lines only).
    overrides: other :class:`Scenario` fields (misalignment_deg, lever_arm_b, refraction, ...).
    At the defaults (lines, the trial's depth, ``noise="chen2013"``) this is
    :func:`~usblcal.simulate.survey.chen2013_trial`."""
    depth = CHEN2013_DEPTH_M if depth_m is None else _check.number("depth_m", depth_m, _check.DEPTH_M)
    if isinstance(noise, str):
        nz = NOISE_PRESETS[_check.choice("noise", _check.renamed("noise", noise, OLD_NAMES), NOISE_PRESETS)]
    elif isinstance(noise, Noise):
        nz = noise
    else:
        raise ValueError(f"noise must be one of {', '.join(NOISE_PRESETS)} or a Noise, got {noise!r}")
    frac = _check.number("outlier_fraction", outlier_fraction, _check.FRACTION)
    if frac:
        nz = replace(nz, outlier_fraction=frac)
    legs = pattern(pattern_name, depth, size_m=size_m, headings=headings, station_fixes=station_fixes)
    if line_extent_m is not None:
        if not any(isinstance(leg, LinePlan) for leg in legs):
            raise ValueError(f"pattern {pattern_name} has no lines: a line extent does not apply")
        a, b = line_extent_m
        legs = [replace(leg, start_m=a, end_m=b) if isinstance(leg, LinePlan) else leg for leg in legs]
    e, n, _ = CHEN2013_TRANSPONDER_N
    return replace(Scenario(lines=legs, noise=nz), **{"transponder_n": (e, n, -depth), **overrides})


#: old names of the Chen 2013 trial's constants, read with a DeprecationWarning
__getattr__ = _lazy.deprecated_names(__name__, {"SEED_DEPTH_M": "CHEN2013_DEPTH_M"})
