"""Splitting a continuous survey into straight line runs, automatically or by time windows.

Automatic: the course over ground of the vessel track (smoothed over ``window`` s) must
stay within ``course_tol`` degrees of the run's median course, at a speed of at least
``min_speed``; a run is kept as a line when it is at least ``min_length`` m long and passes
the transponder: its closest approach is within ``max_offset`` m and the transponder's
along-track position lies inside the run. Manual: a table of (line, start, end) windows.
Either way :func:`line_table` says what was found and :func:`plot_lines` draws it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from .._io import atomic_path, png_metadata
from ..frames import course2C_nc, wrap_deg
from ..geometry import principal_axis

__all__ = ["LineSplit", "split_lines", "windows_lines", "read_windows", "line_table", "plot_lines",
           "UNASSIGNED"]

#: Label of fixes on no line (they are left out of the survey table, and counted).
UNASSIGNED = ""


@dataclass
class LineSplit:
    """Automatic splitting settings (see the module docstring)."""

    window: float = 10.0
    course_tol: float = 5.0
    min_speed: float = 0.3
    min_length: float = 50.0
    max_offset: float | None = None
    max_gap: float = 10.0
    min_fixes: int = 10


def _course(t: np.ndarray, p: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Course over ground (deg clockwise from grid north) and speed (m/s), central difference
    over +-window/2 seconds (interpolated track)."""
    lo = np.clip(t - window / 2, t[0], t[-1])
    hi = np.clip(t + window / 2, t[0], t[-1])
    de = np.interp(hi, t, p[:, 0]) - np.interp(lo, t, p[:, 0])
    dn = np.interp(hi, t, p[:, 1]) - np.interp(lo, t, p[:, 1])
    dt = np.maximum(hi - lo, 1e-9)
    return np.mod(np.rad2deg(np.arctan2(de, dn)), 360.0), np.hypot(de, dn) / dt


def _straight_runs(t: np.ndarray, cog: np.ndarray, moving: np.ndarray, s: LineSplit) -> list[tuple[int, int]]:
    """(start, stop) index ranges where the course stays within ``course_tol`` of the run's
    running circular mean, moving, without time gaps. One pass over the fixes."""
    runs = []
    start = None
    ss = cs = 0.0
    c = np.deg2rad(cog)
    for i in range(t.size):
        if not moving[i]:
            if start is not None:
                runs.append((start, i))
            start = None
            continue
        if start is not None:
            ref = np.rad2deg(np.arctan2(ss, cs))
            if abs(float(wrap_deg(cog[i] - ref))) > s.course_tol or t[i] - t[i - 1] > s.max_gap:
                runs.append((start, i))
                start = None
        if start is None:
            start, ss, cs = i, 0.0, 0.0
        ss += np.sin(c[i])
        cs += np.cos(c[i])
    if start is not None:
        runs.append((start, t.size))
    return runs


def split_lines(t: np.ndarray, p: np.ndarray, transponder: np.ndarray, settings: LineSplit | None = None,
                depth: float | None = None) -> np.ndarray:
    """Line label per epoch ("L1", "L2", ...; UNASSIGNED off-line) from the track ``p`` (N, 2+).

    ``transponder``: its approximate horizontal position; ``max_offset`` defaults to half
    the water ``depth`` (the CASIUS rule for refraction) or 250 m.
    """
    s = settings or LineSplit()
    t = np.asarray(t, float)
    p = np.asarray(p, float)[:, :2]
    labels = np.full(t.size, UNASSIGNED, dtype=object)
    if t.size < 2:
        return labels
    max_off = s.max_offset if s.max_offset is not None else (0.5 * abs(depth) if depth else 250.0)
    cog, speed = _course(t, p, s.window)
    moving = speed >= s.min_speed
    k = 0
    for a, b in _straight_runs(t, cog, moving, s):
        run = np.arange(a, b)
        if run.size < s.min_fixes:
            continue
        c = np.deg2rad(cog[run])
        med = np.arctan2(np.mean(np.sin(c)), np.mean(np.cos(c)))
        u = np.array([np.sin(med), np.cos(med)])
        x = np.array([u[1], -u[0]])
        along = (p[run] - p[run[0]]) @ u
        tp_along = float((transponder[:2] - p[run[0]]) @ u)
        offset = float((transponder[:2] - p[run[0]]) @ x)
        length = float(along.max() - along.min())
        if length < s.min_length or abs(offset) > max_off or not (along.min() <= tp_along <= along.max()):
            continue
        k += 1
        labels[run] = f"L{k}"
    return labels


def read_windows(path: str | os.PathLike, *, comment_prefix: str | None = None) -> pl.DataFrame:
    """A windows table (CSV with columns line, start, end; times as epoch seconds or ISO-8601 UTC).

    ``path`` is exactly one file (never a glob pattern); ``comment_prefix``: lines starting
    with it are comments (default None: every line is data)."""
    from ..read._table import Label, SurveyError, Time, check_rows, open_table, read_columns, row_problem
    t = open_table(path, comment_prefix=comment_prefix)
    cols = read_columns(t, {"line": Label("line label"), "start": Time(), "end": Time()},
                        required=("line", "start", "end"), what="a line windows table", note="times of each line")
    v = cols.values
    if cols.utc["start"] != cols.utc["end"]:
        raise SurveyError("start and end must both be seconds or both ISO-8601 date-times", path=t.source,
                          column="end")
    start, end = v["start"], v["end"]
    check_rows(t, [row_problem(end <= start, "end not after start", "end",
                               lambda r: "window end is not after its start")])
    return pl.DataFrame({"line": v["line"], "start": start, "end": end})


def windows_lines(t: np.ndarray, windows: pl.DataFrame) -> np.ndarray:
    """Line label per epoch from manual (line, start, end) windows; overlapping windows are an error."""
    t = np.asarray(t, float)
    labels = np.full(t.size, UNASSIGNED, dtype=object)
    taken = np.zeros(t.size, bool)
    for lab, a, b in windows.select("line", "start", "end").iter_rows():
        m = (t >= a) & (t <= b)
        if (m & taken).any():
            raise ValueError(f"line window {lab!r} ({a}..{b}) overlaps another window")
        labels[m] = str(lab)
        taken |= m
    return labels


def line_table(t: np.ndarray, p: np.ndarray, labels: np.ndarray, transponder: np.ndarray) -> pl.DataFrame:
    """One row per line: start, end, fixes, course (deg, grid), length and offset (m) from the
    transponder (positive: transponder to port)."""
    rows = []
    for lab in dict.fromkeys(x for x in labels if x != UNASSIGNED):
        idx = np.flatnonzero(labels == lab)
        ax = principal_axis(p[idx, :2], t[idx])
        c = ax.centroid_n
        course, along = ax.course_deg, ax.along_m
        x = course2C_nc(course)[:2, 0]                  # starboard of the course
        rows.append({"line": str(lab), "start": float(t[idx[0]]), "end": float(t[idx[-1]]), "fixes": int(idx.size),
                     "course": course, "length": along,
                     "offset": float((c - np.asarray(transponder[:2])) @ x)})
    schema = {"line": pl.String, "start": pl.Float64, "end": pl.Float64, "fixes": pl.Int64, "course": pl.Float64,
              "length": pl.Float64, "offset": pl.Float64}
    return pl.DataFrame(rows, schema=schema)


def plot_lines(path: str | os.PathLike, p: np.ndarray, labels: np.ndarray, transponder: np.ndarray,
               title: str = "line split") -> Path:
    """PNG of the track, coloured by line (grey: on no line), with the transponder."""
    from matplotlib.figure import Figure   # a fresh figure: no pyplot state, no backend switch
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    off = labels == UNASSIGNED
    ax.plot(p[off, 0], p[off, 1], ".", color="0.75", ms=2, label="no line")
    for lab in dict.fromkeys(x for x in labels if x != UNASSIGNED):
        m = labels == lab
        ax.plot(p[m, 0], p[m, 1], ".", ms=3, label=str(lab))
        ax.annotate(str(lab), p[np.flatnonzero(m)[-1], :2])
    ax.plot(transponder[0], transponder[1], "k^", ms=9, label="transponder (approx.)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    p_out = Path(path)
    with atomic_path(p_out) as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata=png_metadata())
    return p_out
