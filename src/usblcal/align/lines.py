"""Splitting a continuous survey into line passes over the transponder, automatically or by time windows.

Automatic (:func:`split_track`, docs/ingest.md "Line splitting"): the track (grid E, N of
the antenna at each fix; its course over ground, never the heading) is cut where the
fixes have a time gap (over ``max_gap`` s) and where the vessel is slow (a loiter: under
``min_speed`` over ``window`` s). In each moving run, a fix is in a *turn* when the course
changes by more than ``turn_angle`` between the ``turn_length`` metres of track before it
and the ``turn_length`` metres after it: a sustained change of course, not the few
degrees of a wandering track. A stretch between turns whose course (over
+-turn_length / 2) still spans more than ``turn_angle`` (a turn too wide for the chords)
is cut into the longest pieces whose course stays within that band. Each stretch then
grows into the turns either side while the track advances along its fitted line, stays in
the corridor it wandered in and keeps the course it had (so the fixes at a pass's ends are
kept). A stretch is a line when it has ``min_fixes`` fixes, runs at least ``min_length``
m, is straight at its own scale (along-track extent at least ``min_aspect`` times its
cross-track spread) and passes the transponder: its course line comes within
``max_offset`` m of it and the transponder's along-track position lies inside the
stretch. Every other fix is left out with one reason (:data:`REASONS`). Manual: a table of
(line, start, end) windows. Either way :func:`line_table` says what was found and
:func:`plot_lines` draws it.
"""

from __future__ import annotations

import os
from collections import deque
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import polars as pl

from .. import _check
from .._check import Range
from .._io import atomic_path, png_metadata
from ..frames import course2C_nc
from ..geometry import principal_axis
from ..read._tablespec import SurveyError

__all__ = ["LineSplit", "SPLIT_RANGES", "REASONS", "TrackSplit", "split_track", "split_lines", "windows_lines",
           "read_windows", "WindowsTableError", "line_table", "plot_lines", "UNASSIGNED"]


class WindowsTableError(SurveyError):
    """A line windows table (:func:`read_windows`) that cannot be used: the file, row, column
    (the fields of :class:`~usblcal.read._tablespec.TableError`). A subclass of
    :class:`~usblcal.read.survey.SurveyError` for one release, so that an ``except
    SurveyError`` written for it still catches it."""


#: Label of fixes on no line (they are left out of the survey table, and counted).
UNASSIGNED = ""

#: Why a fix is on no line (automatic split), in the order they are decided:
#: loiter: slower than ``min_speed``; turn: in a sustained change of course; short: a
#: stretch between turns with fewer than ``min_fixes`` fixes or shorter than ``min_length``;
#: curved: a stretch not straight at its own scale (aspect under ``min_aspect``);
#: no_pass: a straight stretch that does not pass the transponder (too far off, or it
#: ends before the transponder's along-track position or starts after it).
REASONS = ("loiter", "turn", "short", "curved", "no_pass")

#: Plausible range of every :class:`LineSplit` setting (checked when one is made; the
#: command line's options use the same ranges).
SPLIT_RANGES: dict[str, Range] = {
    "window": Range(0.0, 3600.0, lo_open=True, unit="s"),
    "turn_angle": Range(0.0, 180.0, lo_open=True, hi_open=True, unit="deg"),
    "turn_length": Range(0.0, 1e5, lo_open=True, unit="m"),
    "min_speed": Range(0.0, 100.0, unit="m/s"),
    "min_length": Range(0.0, 1e6, lo_open=True, unit="m"),
    "min_aspect": Range(1.0, 1e6, unit=""),
    "max_offset": Range(0.0, 1e6, lo_open=True, unit="m"),
    "max_gap": Range(0.0, 86400.0, lo_open=True, unit="s"),
    "min_fixes": Range(2, 1e9, integer=True),
}


@dataclass
class LineSplit:
    """Automatic splitting settings (the module docstring; docs/ingest.md).

    window: s over which speed is measured; turn_angle (deg) and turn_length (m): a turn
    is a change of course over ground of more than turn_angle between the turn_length m of
    track before a fix and the turn_length m after it (wander of up to about
    turn_length x tan(turn_angle) / 4 across the course, 7 m by default, is not a turn);
    min_speed (m/s): slower is a loiter; min_length (m), min_fixes and min_aspect (along-
    track extent over cross-track spread): the least a line has; max_offset (m): the
    farthest a line's course passes from the transponder (None: half the water depth);
    max_gap (s): a longer gap between fixes ends a run. Checked against
    :data:`SPLIT_RANGES` when made (ValueError naming the setting).
    """

    window: float = 10.0
    turn_angle: float = 30.0
    turn_length: float = 50.0
    min_speed: float = 0.3
    min_length: float = 50.0
    min_aspect: float = 5.0
    max_offset: float | None = None
    max_gap: float = 10.0
    min_fixes: int = 10

    def __post_init__(self) -> None:
        self.check()

    def check(self, prefix: str = "") -> None:
        """Every setting in its :data:`SPLIT_RANGES` range, else ValueError naming ``prefix + name``."""
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "max_offset":
                setattr(self, f.name, _check.optional_number(prefix + f.name, v, SPLIT_RANGES[f.name]))
            else:
                setattr(self, f.name, SPLIT_RANGES[f.name].check(prefix + f.name, v))


@dataclass
class TrackSplit:
    """The automatic split of a track: per fix its ``labels`` ("L1", "L2", ... in time
    order; UNASSIGNED off-line) and ``reasons`` ("" on a line, else one of :data:`REASONS`);
    ``segments``: one row per stretch the track was cut into (first and last fix index,
    fixes, ``status`` "line" or the reason, ``label``, along-track ``length`` m,
    ``offset`` m of its course from the transponder, ``aspect``); ``max_offset``: the
    limit used (m)."""

    labels: np.ndarray
    reasons: np.ndarray
    segments: pl.DataFrame
    max_offset: float

    def counts(self) -> dict[str, int]:
        """Fixes left out, by reason (only reasons that occur); they add up to the fixes on no line."""
        return {r: int(n) for r in REASONS if (n := int(np.count_nonzero(self.reasons == r)))}

    def segment_counts(self) -> dict[str, int]:
        """Stretches by status ("line" and the reasons that occur)."""
        st = self.segments.get_column("status").to_list()
        return {k: st.count(k) for k in ("line",) + REASONS if k in st}

    def describe(self) -> str:
        """One line for the ingest summary: lines found and what was left out, by reason."""
        sc, fc = self.segment_counts(), self.counts()
        words = {"loiter": "slow (loiter)", "turn": "in turns", "short": "on short stretches",
                 "curved": "on curved stretches", "no_pass": "on stretches not passing the transponder"}
        left = [f"{fc[r]} {words[r]} ({sc.get(r, 0)} stretch{'es' if sc.get(r, 0) != 1 else ''})" for r in fc]
        return (f"automatic line split: {sc.get('line', 0)} lines (max offset {self.max_offset:.1f} m); "
                "fixes left out: " + (", ".join(left) if left else "none"))


def _speed(t: np.ndarray, p: np.ndarray, window: float) -> np.ndarray:
    """Speed over ground (m/s): central difference over +-window/2 s of the interpolated track."""
    lo = np.clip(t - window / 2, t[0], t[-1])
    hi = np.clip(t + window / 2, t[0], t[-1])
    de = np.interp(hi, t, p[:, 0]) - np.interp(lo, t, p[:, 0])
    dn = np.interp(hi, t, p[:, 1]) - np.interp(lo, t, p[:, 1])
    return np.hypot(de, dn) / np.maximum(hi - lo, 1e-9)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index ranges where ``mask`` is True."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _courses(p: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per fix of one moving run (N, 2), from its track (distances along the track):

    - the angle (deg, 0 to 180) between the chord over the ``length`` m of track before the
      fix and the chord over the ``length`` m after it (near the run's ends, where one of
      them is shorter than length / 4, the angle of the nearest fix with both; 0 when there
      is none);
    - the course over ground (rad clockwise from grid north) of the chord from length / 2 m
      before the fix to length / 2 m after it;
    - the local course, of the chord from length / 10 m before the fix to length / 10 m after it.
    """
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]

    def at(q):
        q = np.clip(q, 0.0, s[-1])
        return np.column_stack([np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1])])

    def course(d):
        c = at(s + d) - at(s - d)
        return np.arctan2(c[:, 0], c[:, 1])
    b = p - at(s - length)
    f = at(s + length) - p
    ang = np.degrees(np.arctan2(np.abs(b[:, 0] * f[:, 1] - b[:, 1] * f[:, 0]), (b * f).sum(axis=1)))
    ok = np.minimum(np.hypot(*b.T), np.hypot(*f.T)) >= length / 4
    if ok.any():
        i = np.flatnonzero(ok)
        k = np.arange(len(p))
        after = i[np.clip(np.searchsorted(i, k), 0, i.size - 1)]
        before = i[np.clip(np.searchsorted(i, k) - 1, 0, i.size - 1)]
        ang = ang[np.where(np.abs(before - k) < np.abs(after - k), before, after)]
    else:
        ang = np.zeros(len(p))
    return ang, course(length / 2), course(length / 10)


def _plateaus(course: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Index ranges (start, stop) of ``course`` (rad, unwrapped along a stretch) that each
    stay within a band of ``tol`` rad: the longest such range first, then the longest in
    what is left either side of it, and so on (ranges shorter than 2 fixes are not kept)."""
    n = course.size
    if n < 2:
        return []
    if np.ptp(course) <= tol:
        return [(0, n)]
    best, lo = (0, 0), 0
    top: deque[int] = deque()        # indices of the window's decreasing maxima and increasing minima
    bottom: deque[int] = deque()
    for j in range(n):
        while top and course[top[-1]] <= course[j]:
            top.pop()
        top.append(j)
        while bottom and course[bottom[-1]] >= course[j]:
            bottom.pop()
        bottom.append(j)
        while course[top[0]] - course[bottom[0]] > tol:
            lo += 1
            if top[0] < lo:
                top.popleft()
            if bottom[0] < lo:
                bottom.popleft()
        if j + 1 - lo > best[1] - best[0]:
            best = (lo, j + 1)
    a, b = best
    if b - a < 2:
        return []
    return _plateaus(course[:a], tol) + [(a, b)] + [(b + x, b + y) for x, y in _plateaus(course[b:], tol)]


def _fit(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre and unit direction (oriented with the row order) of the total-least-squares line through h (N, 2)."""
    ax = principal_axis(h)
    return ax.centroid_n, ax.direction_n


def _grow(p: np.ndarray, course: np.ndarray, a: int, b: int, lo: int, hi: int, margin: float) -> tuple[int, int]:
    """Grow the stretch [a, b) of p into [lo, hi) while the track advances along the
    stretch's fitted line, stays in its corridor (twice the stretch's largest distance from
    the line + 1 m) and its local ``course`` (rad) departs from the line's direction by
    no more than it did along the stretch + ``margin`` (deg)."""
    c, u = _fit(p[a:b])
    x = np.array([u[1], -u[0]])
    q = p[lo:hi] - c
    res, along = np.abs(q @ x), q @ u
    dev = np.abs(np.degrees(np.angle(np.exp(1j * (course[lo:hi] - np.arctan2(u[0], u[1]))))))
    ok = (res <= 2.0 * float(res[a - lo:b - lo].max()) + 1.0) & (dev <= float(dev[a - lo:b - lo].max()) + margin)
    j = b
    while j < hi and ok[j - lo] and along[j - lo] > along[j - 1 - lo]:
        j += 1
    i = a
    while i > lo and ok[i - 1 - lo] and along[i - 1 - lo] < along[i - lo]:
        i -= 1
    return i, j


def _measure(h: np.ndarray, transponder: np.ndarray) -> tuple[float, float, float, bool]:
    """(along-track length, offset of the course from the transponder (positive: transponder
    to port), aspect, the transponder's along-track position inside) of one stretch."""
    c, u = _fit(h)
    x = np.array([u[1], -u[0]])
    along, across = (h - c) @ u, (h - c) @ x
    length, spread = float(np.ptp(along)), float(np.ptp(across))
    tp = float((transponder - c) @ u)
    return length, float((c - transponder) @ x), length / spread if spread > 0 else np.inf, \
        bool(along.min() <= tp <= along.max())


def _stretches(p: np.ndarray, s: LineSplit) -> list[tuple[int, int]]:
    """The stretches (start, stop) between the turns of one moving run p (N, 2), grown to
    their ends; the fixes between them are in turns (a single fix is a stretch)."""
    if len(p) < 2:
        return [(0, len(p))]
    change, smooth, local = _courses(p, s.turn_length)
    found = []
    for a, b in _runs(change <= s.turn_angle):           # between turns; then cut at wide turns
        found += [(a + x, a + y) for x, y in _plateaus(np.unwrap(smooth[a:b]), np.deg2rad(s.turn_angle))]
    out, floor = [], 0
    for m, (a, b) in enumerate(found):
        ceil = found[m + 1][0] if m + 1 < len(found) else len(p)
        a, b = _grow(p, local, a, b, floor, ceil, s.turn_angle / 6)
        out.append((a, b))
        floor = b
    return out


def split_track(t: np.ndarray, p: np.ndarray, transponder: np.ndarray, settings: LineSplit | None = None,
                depth: float | None = None) -> TrackSplit:
    """Split the track into lines, every other fix with its reason (module docstring).

    t: fix times (s, increasing); p: antenna positions (N, 2+) in the grid (E, N first);
    transponder: its approximate position (E, N first, same grid); ``max_offset`` defaults
    to half the water ``depth`` (m; the refraction rule of thumb), or 250 m without one.
    """
    s = settings or LineSplit()
    s.check("split.")
    t = np.asarray(t, float)
    p = np.asarray(p, float)[:, :2]
    tp = np.asarray(transponder, float)[:2]
    n = t.size
    if p.shape[0] != n:
        raise ValueError(f"{n} fix times but {p.shape[0]} positions")
    if not (np.isfinite(t).all() and np.isfinite(p).all() and np.isfinite(tp).all()):
        raise ValueError("fix times, positions and the transponder position must be finite")
    if n > 1 and np.any(np.diff(t) < 0):
        k = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise ValueError(f"fix times must not decrease (fix {k + 1} at {t[k + 1]} s follows one at {t[k]} s)")
    max_off = s.max_offset if s.max_offset is not None else (0.5 * abs(depth) if depth else 250.0)
    labels = np.full(n, UNASSIGNED, dtype=object)
    reasons = np.full(n, "", dtype=object)
    rows: list[dict] = []

    def segment(a: int, b: int, status: str, label: str = "", length=np.nan, offset=np.nan, aspect=np.nan):
        rows.append({"first": a, "last": b - 1, "fixes": b - a, "status": status, "label": label,
                     "length": float(length), "offset": float(offset), "aspect": float(aspect)})
        if status == "line":
            labels[a:b] = label
        else:
            reasons[a:b] = status

    if n:
        k = 0
        gaps = np.flatnonzero(np.diff(t) > s.max_gap) + 1
        for ga, gb in zip(np.r_[0, gaps], np.r_[gaps, n]):          # runs without time gaps
            moving = _speed(t[ga:gb], p[ga:gb], s.window) >= s.min_speed if gb - ga > 1 else np.ones(1, bool)
            for a, b in _runs(~moving):
                segment(ga + a, ga + b, "loiter")
            for a, b in _runs(moving):
                edge = ga + a
                for c, d in _stretches(p[ga + a:ga + b], s):
                    c, d = ga + a + c, ga + a + d
                    if c > edge:
                        segment(edge, c, "turn")
                    edge = d
                    length, offset, aspect, inside = (_measure(p[c:d], tp) if d - c >= 2
                                                      else (0.0, np.nan, np.nan, False))
                    if d - c < s.min_fixes or length < s.min_length:
                        segment(c, d, "short", length=length, offset=offset, aspect=aspect)
                    elif aspect < s.min_aspect:
                        segment(c, d, "curved", length=length, offset=offset, aspect=aspect)
                    elif abs(offset) > max_off or not inside:
                        segment(c, d, "no_pass", length=length, offset=offset, aspect=aspect)
                    else:
                        k += 1
                        segment(c, d, "line", f"L{k}", length, offset, aspect)
                if ga + b > edge:
                    segment(edge, ga + b, "turn")
    schema = {"first": pl.Int64, "last": pl.Int64, "fixes": pl.Int64, "status": pl.String, "label": pl.String,
              "length": pl.Float64, "offset": pl.Float64, "aspect": pl.Float64}
    seg = pl.DataFrame(rows, schema=schema).sort("first")
    return TrackSplit(labels, reasons, seg, float(max_off))


def split_lines(t: np.ndarray, p: np.ndarray, transponder: np.ndarray, settings: LineSplit | None = None,
                depth: float | None = None) -> np.ndarray:
    """Line label per epoch ("L1", "L2", ...; UNASSIGNED off-line): :func:`split_track`'s labels."""
    return split_track(t, p, transponder, settings, depth).labels


def read_windows(path: str | os.PathLike, *, comment_prefix: str | None = None) -> pl.DataFrame:
    """A windows table (CSV with columns line, start, end; times as epoch seconds or ISO-8601 UTC).

    ``path`` is exactly one file (never a glob pattern); ``comment_prefix``: lines starting
    with it are comments (default None: every line is data)."""
    from ..read._table import Label, Time, check_rows, open_table, read_columns, row_problem
    t = open_table(path, comment_prefix=comment_prefix, error=WindowsTableError)
    cols = read_columns(t, {"line": Label("line label"), "start": Time(), "end": Time()},
                        required=("line", "start", "end"), what="a line windows table", note="times of each line")
    v = cols.values
    if cols.utc["start"] != cols.utc["end"]:
        raise t.error("start and end must both be seconds or both ISO-8601 date-times", column="end")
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
    from matplotlib.figure import Figure  # a fresh figure: no pyplot state, no backend switch
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    off = labels == UNASSIGNED
    ax.plot(p[off, 0], p[off, 1], ".", color="0.75", ms=2, label="no line")
    for lab in dict.fromkeys(x for x in labels if x != UNASSIGNED):
        m = labels == lab
        ax.plot(p[m, 0], p[m, 1], ".", ms=3, label=str(lab))
        last = p[np.flatnonzero(m)[-1]]
        ax.annotate(str(lab), (last[0], last[1]))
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
