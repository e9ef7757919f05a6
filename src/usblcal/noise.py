"""The navigation noise: one setting shared by the simulator and the estimators.

:class:`NavigationNoise` holds the 1-sigmas of the ship's heading, pitch and roll (deg)
and of its GNSS position (horizontal and vertical, m). The simulator draws that noise
(``usblcal.simulate.Noise.navigation``); the least squares propagates the same values into
each fix's covariance (``LsqCalibrator(navigation_noise=...)``), and so do the planner and
the studies. Zero (the default) means none.

The estimators' old separate keywords (``sigma_heading_deg=``, ...) still work for one
release through :func:`navigation_keywords`, with a ``DeprecationWarning``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from . import _check
from ._deprecate import warn_deprecated

__all__ = ["NavigationNoise", "NAVIGATION_FIELDS", "navigation_keywords"]

F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True, kw_only=True)
class NavigationNoise:
    """1-sigma noise of the navigation and attitude (heading, pitch, roll in deg; GNSS
    horizontal and vertical in m), each checked at construction (0: none)."""

    sigma_heading_deg: float = 0.0
    sigma_pitch_deg: float = 0.0
    sigma_roll_deg: float = 0.0
    sigma_gnss_h_m: float = 0.0
    sigma_gnss_v_m: float = 0.0

    def __post_init__(self) -> None:
        c = _check
        for name in NAVIGATION_FIELDS:
            rng = c.NAV_SIGMA_DEG if name.endswith("_deg") else c.NAV_SIGMA_M
            object.__setattr__(self, name, c.number(name, getattr(self, name), rng))

    def sigmas(self) -> tuple[float, float, float, float, float, float]:
        """(heading, pitch, roll in deg; GNSS E, N, U in m): the horizontal sigma serves E and N."""
        return (self.sigma_heading_deg, self.sigma_pitch_deg, self.sigma_roll_deg,
                self.sigma_gnss_h_m, self.sigma_gnss_h_m, self.sigma_gnss_v_m)

    def __bool__(self) -> bool:
        """True when any sigma is not zero."""
        return any(self.sigmas())


#: the fields of :class:`NavigationNoise`, in order
NAVIGATION_FIELDS = ("sigma_heading_deg", "sigma_pitch_deg", "sigma_roll_deg", "sigma_gnss_h_m", "sigma_gnss_v_m")


def navigation_keywords(func: F) -> F:
    """Decorate an ``__init__`` taking ``navigation_noise=`` so that it also takes the old
    separate keywords (:data:`NAVIGATION_FIELDS`), deprecated, gathered into one
    :class:`NavigationNoise`. Giving both is a TypeError."""
    where = func.__qualname__.removesuffix(".__init__")

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        old = {k: kwargs.pop(k) for k in NAVIGATION_FIELDS if k in kwargs}
        if old:
            if kwargs.get("navigation_noise") is not None:
                raise TypeError(f"{where}: got both {', '.join(old)} (deprecated) and navigation_noise; give "
                                f"navigation_noise=NavigationNoise(...) only")
            for k in old:
                warn_deprecated(k, f"navigation_noise=NavigationNoise({k}=...)", where)
            kwargs["navigation_noise"] = NavigationNoise(**old)
        return func(*args, **kwargs)
    return wrapper  # type: ignore[return-value]
