"""How many of a result's fixes were used, and why the others were not; the survey's sensor
statistics; the accuracy figures a calibration report carries.

:func:`fix_accounting` works on the public JSON contract (docs/json-result.md), by the
result's ``method``: least squares reports its ``rejected`` block; the line method leaves
whole lines out of its mean (not converged). Angles, sigmas and what they mean are the
result's :class:`~usblcal.calibration.Calibration` (its covariance and
``covariance_source``). :func:`sensor_statistics` reads the survey's columns (docs/survey-
table.md); :func:`angle_accuracy` turns a positioning block into the angle and the share of
slant range it amounts to.
"""

from __future__ import annotations

import math

import numpy as np

from .._text import is_finite_number
from ..geometry import circular_stats_deg
from ..read.survey import Survey

__all__ = ["ANGLES", "HDOP_COLUMNS", "SATELLITE_COLUMNS", "fix_accounting", "sensor_statistics", "angle_accuracy"]

#: Names (any case) of a survey table's extra column read as GNSS HDOP.
HDOP_COLUMNS = ("hdop",)
#: Names (any case) of a survey table's extra column read as the number of satellites.
SATELLITE_COLUMNS = ("satellites", "sats", "svs", "sv", "num_sats", "n_sats", "nsat", "numsv", "satellites_used")

ANGLES = ("alpha_deg", "beta_deg", "gamma_deg")

_LEFT_OUT = "line left out of the mean (not converged)"


def fix_accounting(result: dict) -> dict:
    """{'total', 'used', 'rejected': {reason: count}} of the result's fixes.

    Least squares (``method`` 'lsq'): its ``rejected`` block. The line method: a line left
    out of the mean (not converged) counts all its fixes as rejected with that reason.
    """
    lines = [ln for ln in result.get("lines", []) if isinstance(ln, dict)]
    total = int(sum(int(ln.get("n_fixes", 0)) for ln in lines))
    if result.get("method") == "lsq":
        rej = result.get("rejected") or {}
        by = {str(k): int(v) for k, v in (rej.get("by_reason") or {}).items()}
        n_rej = int(rej.get("total", sum(by.values())))
        res = result.get("residuals") or {}
        used = int(res.get("n_used", total - n_rej))
        return {"total": max(total, used + n_rej), "used": used, "rejected": by}
    used_labels = set(result.get("lines_used") or [ln.get("line") for ln in lines])
    left_out = sum(int(ln.get("n_fixes", 0)) for ln in lines if ln.get("line") not in used_labels)
    by = {_LEFT_OUT: left_out} if left_out else {}
    return {"total": total, "used": total - left_out, "rejected": by}


def _mmm(a) -> dict:
    a = np.asarray(a, dtype=float)
    return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max()), "sd": float(a.std())}


def _numbers(frame, column: str, decimal_comma: bool) -> tuple[np.ndarray, list[int]]:
    """(values, 1-based fixes whose cell holds text that is no number) of an extra column: a number
    column as it is; a text column's cells stripped, ',' read as the decimal point when the
    table was read with decimal commas or when the cell is a number with one comma and no
    point (``0,9``: a delimiter cannot be inside a cell); an empty cell is a missing value."""
    import polars as pl
    col = frame[column]
    if col.dtype.is_numeric():
        return np.asarray(col.cast(pl.Float64).to_numpy(), dtype=np.float64), []
    text = col.cast(pl.Utf8, strict=False).str.strip_chars()
    comma = text.str.contains(r"^[+-]?\d*,\d+$")
    fixed = pl.when(comma | pl.lit(decimal_comma)).then(text.str.replace(",", ".", literal=True)).otherwise(text)
    num = pl.select(fixed.alias("v")).get_column("v").cast(pl.Float64, strict=False)
    v = np.asarray(num.to_numpy(), dtype=np.float64)
    given = (text.is_not_null() & (text != "")).to_numpy()
    bad = np.flatnonzero(given & ~np.isfinite(v))
    return v, [int(i) + 1 for i in bad]


def _extra(survey: Survey, names: tuple[str, ...]) -> tuple[str | None, np.ndarray | None, str | None]:
    """(column, finite values, why not or what was not read) of the first extra column of
    ``names`` (any case). Cells that hold no number are counted in the note, by row."""
    frame = survey.meta.get("_extra_columns")
    reading = survey.meta.get("reading") or {}
    ignored = [str(c) for c in reading.get("ignored_columns", [])]
    cols = list(frame.columns) if frame is not None and len(frame) == len(survey) else []
    for c in cols:
        if c.strip().lower() in names:
            assert frame is not None     # cols is empty without a frame
            v, bad = _numbers(frame, c, bool(reading.get("decimal_comma")))
            ok = np.isfinite(v)
            if not ok.any():
                return c, None, f"column {c!r} holds no numbers"
            note = None
            if bad:
                at = ", ".join(f"{k} (time {float(survey.time[k - 1]):.3f} s)" for k in bad[:5])
                note = (f"column {c!r}: {len(bad)} of {len(v)} fixes hold no number there and are left out: fix"
                        + ("es " if len(bad) > 1 else " ") + at + (", ..." if len(bad) > 5 else ""))
            return c, v[ok], note
    for c in ignored:
        if c.strip().lower() in names:
            return c, None, f"column {c!r} is in the table but was not kept (read it with keep_columns=True)"
    return None, None, None


def sensor_statistics(survey: Survey) -> dict:
    """The survey's sensor statistics, each ``None`` where the data do not hold it:
    ``hdop`` and ``satellites`` (min/mean/max/sd of an extra column named as HDOP_COLUMNS
    or SATELLITE_COLUMNS, kept with ``keep_columns=True``; ``*_column`` its name, ``*_note``
    why it is missing), ``antenna_height_m`` (the ``height`` column, when the table has
    one), ``pitch_deg``, ``roll_deg`` (min/mean/max/sd), ``heading_deg`` (circular mean, SD)
    and ``n_fixes``."""
    out: dict = {"n_fixes": int(len(survey))}
    for key, names in (("hdop", HDOP_COLUMNS), ("satellites", SATELLITE_COLUMNS)):
        col, v, why = _extra(survey, names)
        out[key] = None if v is None else _mmm(v)
        out[key + "_column"] = col
        out[key + "_note"] = why
    read = (survey.meta.get("reading") or {}).get("columns")
    has_height = "height" in read if isinstance(read, dict) else bool(np.any(survey.p_n[:, 2] != 0))
    out["antenna_height_m"] = _mmm(survey.p_n[:, 2]) if has_height and len(survey) else None
    out["pitch_deg"] = _mmm(survey.pitch)
    out["roll_deg"] = _mmm(survey.roll)
    out["heading_deg"] = circular_stats_deg(survey.heading)
    return out


def angle_accuracy(positioning: dict | None) -> dict | None:
    """From a positioning block (``Positioning.to_dict()``: ``drms_m``,
    ``mean_slant_range_m``): the horizontal error as a share of the mean slant range
    (``pct_of_slant_range`` = 100 DRMS / mean slant range) and the angle it subtends there
    (``angle_deg`` = atan(DRMS / mean slant range)): the USBL's estimated angle accuracy.
    None when either is missing or the range is not positive."""
    if not isinstance(positioning, dict):
        return None
    d, r = positioning.get("drms_m"), positioning.get("mean_slant_range_m")
    if not (is_finite_number(d) and is_finite_number(r)) or r <= 0:
        return None
    return {"drms_m": float(d), "mean_slant_range_m": float(r), "pct_of_slant_range": 100.0 * float(d) / float(r),
            "angle_deg": math.degrees(math.atan2(float(d), float(r)))}
