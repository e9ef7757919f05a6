"""Logger layouts: how a logger wraps each telegram on a line, and where its time stamp is.

=========  ===============================================  ==================================
name       line                                             logger time
=========  ===============================================  ==================================
bare       ``$GPGGA,...*hh``                                none
iso        ``2026-12-14T01:02:03.123Z $GPGGA,...*hh``       the ISO-8601 stamp (UTC; Z, +hh:mm
                                                            offsets converted, naive = UTC)
navipac    ``R<id> <n> YYYY:MM:DD:HH:MM:SS.fff $GPGGA,...``  the EIVA NaviPac stamp (UTC)
regex      any: a regular expression with named groups      ``time`` parsed with ``time_format``
           ``time`` and ``sentence``                        (strptime) or as epoch seconds
=========  ===============================================  ==================================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import polars as pl

__all__ = ["Layout", "LAYOUTS", "layout", "parse_stamps"]


@dataclass(frozen=True)
class Layout:
    """A logger layout.

    prefix_spaces: the logger prefix ends at this space (0: no prefix). time_format:
    strptime format of the prefix's last space-separated token (None: ISO-8601).
    regex: instead of a space-delimited prefix, a regular expression with named groups
    ``sentence`` and (optionally) ``time``.
    """

    name: str
    prefix_spaces: int = 0
    time_format: str | None = None
    regex: str | None = None

    def __post_init__(self) -> None:
        if self.regex is not None:
            try:
                rx = re.compile(self.regex)
            except re.error as exc:
                raise ValueError(f"layout regex {self.regex!r} does not compile: {exc}") from None
            if "sentence" not in rx.groupindex:
                raise ValueError("a layout regex needs a named group 'sentence' (and optionally 'time')")

    @property
    def has_time(self) -> bool:
        return self.prefix_spaces > 0 or (self.regex is not None and "(?P<time>" in self.regex)


LAYOUTS = {
    "bare": Layout("bare"),
    "iso": Layout("iso", prefix_spaces=1),
    "navipac": Layout("navipac", prefix_spaces=3, time_format="%Y:%m:%d:%H:%M:%S%.f"),
}


def layout(spec: str | Layout, time_format: str | None = None) -> Layout:
    """A layout by name (bare, iso, navipac), or ``regex:<pattern>``, or a Layout as is."""
    if isinstance(spec, Layout):
        return spec
    if spec.startswith("regex:"):
        return Layout("regex", regex=spec[len("regex:"):], time_format=time_format)
    try:
        return LAYOUTS[spec]
    except KeyError:
        raise ValueError(f"unknown logger layout {spec!r}; use one of {sorted(LAYOUTS)} or 'regex:<pattern>'") from None


def parse_stamps(stamps: pl.Series, lay: Layout) -> np.ndarray:
    """Logger time stamps (text) -> UTC epoch seconds (NaN where unreadable)."""
    s = stamps.cast(pl.String).str.strip_chars()
    if lay.prefix_spaces > 1:
        s = s.str.extract(r"(\S+)$", 1)
    fmt = lay.time_format
    if fmt is None:
        as_num = s.cast(pl.Float64, strict=False) if lay.regex is not None else None
        iso = s.str.replace(r"[Zz]$", "").str.replace(" ", "T", literal=True)
        naive = iso.str.to_datetime("%Y-%m-%dT%H:%M:%S%.f", strict=False, time_unit="us")
        has_off = iso.str.contains(r"[+-]\d\d:?\d\d$")
        off = pl.Series(np.full(len(s), None), dtype=pl.Datetime("us"))
        if has_off.any():
            off = iso.str.to_datetime("%Y-%m-%dT%H:%M:%S%.f%z", strict=False, time_unit="us")
            if getattr(off.dtype, "time_zone", None):
                off = off.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
        dt = pl.select(pl.when(has_off.fill_null(False)).then(off).otherwise(naive)).to_series()
        t = dt.dt.epoch("us").cast(pl.Float64).fill_null(np.nan).to_numpy() / 1e6
        if as_num is not None:
            num = as_num.fill_null(np.nan).to_numpy()
            t = np.where(np.isfinite(num), num, t)
        return t
    dt = s.str.to_datetime(fmt, strict=False, time_unit="us")
    return dt.dt.epoch("us").cast(pl.Float64).fill_null(np.nan).to_numpy() / 1e6
