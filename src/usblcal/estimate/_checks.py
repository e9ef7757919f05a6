"""Checks of estimator options: each bad value raises a ValueError that names the option."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["as_bool", "choice", "finite", "positive", "nonnegative", "positive_int", "fraction", "vector"]


def _number(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def as_bool(name: str, value) -> bool:
    """``value`` if it is a bool (numpy's too); anything else is refused rather than guessed."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


def choice(name: str, value, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def finite(name: str, value) -> float:
    return _number(name, value)


def positive(name: str, value) -> float:
    v = _number(name, value)
    if not v > 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    return v


def nonnegative(name: str, value) -> float:
    v = _number(name, value)
    if v < 0:
        raise ValueError(f"{name} must be 0 or more, got {value!r}")
    return v


def positive_int(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a whole number of at least 1, got {value!r}")
    return int(value)


def fraction(name: str, value) -> float:
    """A number in (0, 1]."""
    v = _number(name, value)
    if not 0.0 < v <= 1.0:
        raise ValueError(f"{name} must be above 0 and at most 1, got {value!r}")
    return v


def vector(name: str, value, n: int, *, positive_only: bool = False, scalar_ok: bool = False) -> tuple[float, ...]:
    """``n`` finite numbers (a scalar is broadcast when ``scalar_ok``), all > 0 with ``positive_only``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {value!r}") from None
    if a.ndim == 0 and scalar_ok:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be {n} numbers{' (or one)' if scalar_ok else ''}, got {value!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive_only and not np.all(a > 0):
        raise ValueError(f"{name} must be positive, got {value!r}")
    return tuple(float(v) for v in a)
