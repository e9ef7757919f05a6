"""Checks of settings shared by the estimators, the design tools and the command line.

Every check raises ``ValueError`` naming the setting, the value and what was wrong; a
value that is not finite (nan, inf) is always refused. The named ranges below are the
plausible bounds of each kind of quantity: a value outside one is a typing slip (a
lever arm of 1e6 m, a sound speed of 15 m/s), never a survey, and is refused rather
than computed with. The command line's option types use the same ranges
(``usblcal.cli._args``), so an option and the setting it feeds agree.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

__all__ = ["Range", "number", "integer", "optional_number", "vector", "triple", "choice", "renamed", "flag",
           "FINITE", "POSITIVE", "NON_NEGATIVE", "FRACTION", "CORRELATION", "ANGLE_DEG", "SIGMA_ANGLE_DEG",
           "NAV_SIGMA_DEG", "TOL_DEG", "LEVER_ARM_M", "GRID_M", "HEIGHT_M", "POSITION_N", "DEPTH_M",
           "SOUND_SPEED_MPS", "SOUND_SPEED_TOL_MPS", "SIGMA_M", "NAV_SIGMA_M", "PRIOR_SIGMA_M", "TIME_BIAS_S",
           "SIGMA_TIME_S", "K_SIGMA", "REJECT_SIGMA", "RATIO", "ASPECT", "ITERATIONS", "SEED", "TOL", "FIX_INTERVAL_S",
           "DISTANCE_M", "DISTANCE_SIGNED_M", "RANGE_SCALE",
           "LATENCY_S", "COUNT", "UNIT_FRACTION", "name_value_pairs", "named_values", "finite_or_none"]


@dataclass(frozen=True)
class Range:
    """A closed or open interval of allowed values (``integer``: whole numbers only)."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    integer: bool = False

    def describe(self) -> str:
        """The condition in words, e.g. 'positive', 'between 0 and 1', 'in (0, 12000] m'."""
        u = f" {self.unit}" if self.unit else ""
        kind = "a whole number" if self.integer else "a finite number"
        lo, hi = math.isfinite(self.lo), math.isfinite(self.hi)
        if not lo and not hi:
            return kind
        if lo and not hi:
            if self.lo == 0:
                return "positive" if self.lo_open else "zero or positive"
            return f"{'greater than' if self.lo_open else 'at least'} {self.lo:g}{u}"
        if hi and not lo:
            return f"{'less than' if self.hi_open else 'at most'} {self.hi:g}{u}"
        if not self.lo_open and not self.hi_open:
            return f"between {self.lo:g} and {self.hi:g}{u}"
        return f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}{u}"

    def problem(self, value) -> str | None:
        """None when ``value`` is allowed, else what is wrong with it ('must be positive')."""
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            return f"must be {'a whole number' if self.integer else 'a number'}"
        v = float(value)
        if not math.isfinite(v):
            return "must be a finite number"
        if self.integer and not v.is_integer():
            return "must be a whole number"
        below = v <= self.lo if self.lo_open else v < self.lo
        above = v >= self.hi if self.hi_open else v > self.hi
        if below or above:
            return f"must be {self.describe()}"
        return None

    def check(self, name: str, value):
        """``value`` as float (int when ``integer``), or ValueError naming ``name``."""
        why = self.problem(value)
        if why is not None:
            raise ValueError(f"{name} {why}, got {value!r}")
        return int(value) if self.integer else float(value)


# ---- plausible ranges of each kind of quantity ---------------------------------------------
FINITE = Range()
POSITIVE = Range(0.0, lo_open=True)
NON_NEGATIVE = Range(0.0)
FRACTION = Range(0.0, 1.0)
CORRELATION = Range(0.0, 1.0)
ANGLE_DEG = Range(-360.0, 360.0, unit="deg")                     # a misalignment or alignment angle
SIGMA_ANGLE_DEG = Range(0.0, 90.0, lo_open=True, unit="deg")     # an angular 1-sigma that must be > 0
NAV_SIGMA_DEG = Range(0.0, 90.0, unit="deg")                     # an added attitude 1-sigma (0: none)
TOL_DEG = Range(0.0, 1.0, lo_open=True, unit="deg")
K_SIGMA = Range(2.0, 100.0)                                      # convention-check: sigmas between candidates
LEVER_ARM_M = Range(-1000.0, 1000.0, unit="m")                   # one component of a lever arm
GRID_M = Range(-1e8, 1e8, unit="m")                              # a grid easting or northing
HEIGHT_M = Range(-12000.0, 10000.0, unit="m")                    # a grid height (U up)
POSITION_N = (GRID_M, GRID_M, HEIGHT_M)                          # (E, N, U) in the survey's grid
DEPTH_M = Range(0.0, 12000.0, lo_open=True, unit="m")
DISTANCE_M = Range(0.0, 1e5, lo_open=True, unit="m")             # a planned radius, offset, half-length
DISTANCE_SIGNED_M = Range(-1e5, 1e5, unit="m")                  # a signed along-track position
SOUND_SPEED_MPS = Range(1000.0, 2000.0, unit="m/s")
SOUND_SPEED_TOL_MPS = Range(0.0, 100.0, unit="m/s")
SIGMA_M = Range(0.0, 1000.0, lo_open=True, unit="m")             # a 1-sigma in metres that must be > 0
NAV_SIGMA_M = Range(0.0, 1000.0, unit="m")                       # an added GNSS 1-sigma (0: none)
PRIOR_SIGMA_M = Range(0.0, 1e5, lo_open=True, unit="m")          # a prior's 1-sigma
TIME_BIAS_S = Range(-10.0, 10.0, unit="s")                       # a travel-time bias (turn-around delay)
SIGMA_TIME_S = Range(0.0, 10.0, lo_open=True, unit="s")
FIX_INTERVAL_S = Range(0.01, 3600.0, unit="s")                   # seconds between fixes
K_SIGMA = Range(0.0, 1000.0, lo_open=True)                       # a bound or scale in normalised residuals
REJECT_SIGMA = Range(0.0, 1000.0)                                # a rejection bound (0: no rejection)
RATIO = Range(0.0, 1e6, lo_open=True)
#: a track's length-to-width ratio (0: any shape)
ASPECT = Range(0.0, 1e6)
ITERATIONS = Range(1, 1_000_000, integer=True)
#: a count of items (at least 1)
COUNT = Range(1, 10 ** 12, integer=True)
#: a fraction above 0 and at most 1
UNIT_FRACTION = Range(0.0, 1.0, lo_open=True)
#: a solved range (sound-speed) scale factor: plausible within +-50 %
RANGE_SCALE = Range(0.5, 1.5)
#: a USBL-to-navigation latency, s
LATENCY_S = Range(-10.0, 10.0, unit="s")
SEED = Range(0, 2 ** 63 - 1, integer=True)
TOL = Range(0.0, 1.0, lo_open=True)


def number(name: str, value, rng: Range = FINITE) -> float:
    """``value`` as a finite float inside ``rng``, or ValueError naming ``name``."""
    return rng.check(name, value)


def integer(name: str, value, rng: Range = Range(integer=True)) -> int:
    """``value`` as an int inside ``rng`` (a whole number), or ValueError naming ``name``."""
    return Range(rng.lo, rng.hi, rng.lo_open, rng.hi_open, rng.unit, integer=True).check(name, value)


def optional_number(name: str, value, rng: Range = FINITE) -> float | None:
    """None, or :func:`number`."""
    return None if value is None else rng.check(name, value)


def finite_or_none(value) -> float | None:
    """``value`` as a float, or None when it is None, nan or infinite (a number a result
    reports: JSON has no nan). A bool, a text or another non-number raises TypeError: a
    slip in the caller, never turned into a number or into None."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise TypeError(f"finite_or_none takes a number or None, got {type(value).__name__} {value!r}")
    v = float(value)
    return v if math.isfinite(v) else None


@overload
def vector(name: str, value, rng: Range | Iterable[Range] = ..., n: Literal[3] = ...) -> tuple[float, float, float]:
    ...


@overload
def vector(name: str, value, rng: Range | Iterable[Range] = ..., *, n: int) -> tuple[float, ...]:
    ...


def vector(name: str, value, rng: Range | Iterable[Range] = FINITE, n: int = 3) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats, each inside its range (one range for all, or one each)."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if isinstance(value, (str, bytes)) or arr.size != n:
        raise ValueError(f"{name} must be {n} numbers, got {value!r}")
    rngs = [rng] * n if isinstance(rng, Range) else list(rng)
    out = []
    for i, (v, r) in enumerate(zip(arr, rngs)):
        why = r.problem(float(v))
        if why is not None:
            raise ValueError(f"{name}[{i}] {why}, got {float(v)!r} (in {value!r})")
        out.append(float(v))
    return tuple(out)


def triple(values: Iterable[float] | np.ndarray, name: str = "value") -> tuple[float, float, float]:
    """Three floats from a sequence or array of exactly three numbers (no range check), or
    ValueError naming ``name``. For vectors that are 3-long by construction (a result's
    transponder, lever arm or angles) and for 3-vectors read back from a result file."""
    out = tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))
    if len(out) != 3:
        raise ValueError(f"{name} must be 3 numbers, got {values!r}")
    return out[0], out[1], out[2]


def choice(name: str, value, options) -> str:
    """``value`` if it is one of ``options``, or ValueError naming ``name`` and the options."""
    opts = tuple(options)
    if not isinstance(value, str) or value not in opts:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, opts))}, got {value!r}")
    return value


def renamed(name: str, value, old: Mapping[str, str], stacklevel: int = 3):
    """``value``, or its new spelling when it is an old one (a key of ``old``), with a
    DeprecationWarning naming both (``method="seed"`` is ``method="line"``). ``stacklevel``
    3 points the warning at the caller of the function that calls this."""
    if isinstance(value, str) and value in old:
        warnings.warn(f"{name}={value!r} is deprecated: use {name}={old[value]!r}", DeprecationWarning,
                      stacklevel=stacklevel)
        return old[value]
    return value


def flag(name: str, value) -> bool:
    """``value`` if it is True or False (a string such as 'no' is not), or ValueError."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def name_value_pairs(name: str, text: str, *, unit: str = "VALUE", example: str = "heading=1.5,pitch=-0.2",
                     single: bool = False) -> list[tuple[str, str]]:
    """``'NAME=VALUE,NAME=VALUE'`` -> [(name, value text)], the one reader of NAME=VALUE
    items (alignments, entered values, QC limits): names lower-cased, each at most once, the
    values left as text for the caller to check. ``single``: exactly one item (no commas).
    ValueError naming ``name`` (its messages start with it when not empty), the item and
    what was wrong; ``unit`` and ``example`` say what is expected (``NAME=DEG``)."""
    head = f"{name}: " if name else ""
    expected = f"expected NAME={unit}" + ("" if single else f"[,NAME={unit}...]") + f" (e.g. {example})"
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{head}must be NAME=VALUE items separated by commas, got {text!r}; {expected}")
    out: list[tuple[str, str]] = []
    for item in [text] if single else text.split(","):
        key, eq, val = (p.strip() for p in item.partition("="))
        if not eq or not key:
            raise ValueError(f"{head}{item.strip()!r} is not NAME=VALUE: {expected}")
        k = key.lower()
        if any(k == seen for seen, _ in out):
            raise ValueError(f"{head}{k} is given twice")
        out.append((k, val))
    return out


def named_values(name: str, text: str, names: Iterable[str] | None = None, rng: Range = ANGLE_DEG,
                 aliases: dict[str, str] | None = None, *, unit: str = "DEG",
                 example: str = "heading=1.5,pitch=-0.2,roll=0.3") -> dict[str, float]:
    """``'heading=1.5,pitch=-0.2,roll=0.3'`` -> {name: value} (:func:`name_value_pairs`),
    each name one of ``names`` (None: any; or a key of ``aliases``, given under the name it
    stands for), each at most once, each value a number inside ``rng``; a name left out is
    not in the result. ValueError naming ``name``, the item and what was wrong."""
    allowed = None if names is None else tuple(names)
    alias = dict(aliases or {})
    out: dict[str, float] = {}
    for key, val in name_value_pairs(name, text, unit=unit, example=example):
        k = alias.get(key, key)
        head = f"{name}: " if name else ""
        if allowed is not None and k not in allowed:
            known = ", ".join(allowed) + (f" (or {', '.join(alias)})" if alias else "")
            raise ValueError(f"{head}no angle named {key!r}; the names are {known}")
        if k in out:
            raise ValueError(f"{head}{k} is given twice")
        try:
            v = float(val)
        except ValueError:
            raise ValueError(f"{head}{key}={val!r} is not a number") from None
        why = rng.problem(v)
        if why is not None:
            raise ValueError(f"{head}{key} {why}, got {val!r}")
        out[k] = v
    return out
