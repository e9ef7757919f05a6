"""Times of the records of one file: each stream's time source and latency, dates for times of
day (ZDA/RMC/dated telegrams, the logger's date or ``--date``) with midnight rollover, and the
order checks (``time_backwards``, ``duplicate_time``).

Works on the :class:`records.Part` objects of a file, part by part (no concatenation: the
peak memory stays about the records' size); half the streams are timed in a worker thread.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .checks import check_date
from .errors import ErrorPolicy, IngestSummary, apply_policy
from .framing import worker
from .records import Part
from .tables import TELEGRAMS, Telegram

if TYPE_CHECKING:  # pragma: no cover - annotations only
    from .settings import ReadSettings, StreamSettings

__all__ = ["KEYED", "resolve"]

#: Kinds whose streams are ordered per transponder (the ``tp`` column), not as a whole.
KEYED = ("usbl", "usbl_att", "angles")


def _date_refs(parts: dict[str, list[Part]]) -> tuple[np.ndarray, np.ndarray]:
    """(line numbers, epochs) of every record that carries both a time of day and a date."""
    lines, times = [], []
    for plist in parts.values():
        for p in plist:
            if p.tod is not None and p.day is not None:
                m = np.isfinite(p.tod) & np.isfinite(p.day)
                lines.append(p.lineno[m])
                times.append(p.day[m] * 86400.0 + p.tod[m])
    if not lines:
        return np.zeros(0, np.int64), np.zeros(0)
    ln, tt = np.concatenate(lines), np.concatenate(times)
    o = np.argsort(ln, kind="stable")
    return ln[o], tt[o]


def _last_at_or_before(ref_line: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """Index of the last of the (sorted, distinct) ref_line at or before each of the (sorted)
    lines, -1 where none: ``searchsorted(ref_line, lines, "right") - 1``. Where the lines are
    dense in their span, a running count of the references over the span is faster."""
    if lines.size == 0:
        return np.zeros(0, np.int64)
    lo, hi = int(lines[0]), int(lines[-1])
    span = hi - lo + 1
    if span > 4 * lines.size + 4096:
        return np.searchsorted(ref_line, lines, side="right") - 1
    a, b = np.searchsorted(ref_line, [lo, hi + 1])
    mark = np.zeros(span, np.int64)
    mark[ref_line[a:b] - lo] = 1
    np.cumsum(mark, out=mark)
    j = mark[lines - lo]
    j += a - 1
    return j


class _Clock:
    """Per-stream state carried from one part of a file to the next."""

    def __init__(self) -> None:
        self.run_max = -np.inf       # running maximum of the times so far
        self.last_tod = np.nan       # for --date: the previous time of day
        self.days = 0                # for --date: midnights passed


def _part_times(p: Part, t: Telegram, st: StreamSettings, refs: tuple[np.ndarray, np.ndarray],
                base_date: float | None, clock: _Clock) -> tuple[np.ndarray, str]:
    """UTC epoch (NaN where it cannot be had) of one part's records, and the reason for NaN.
    The part's tod, day and logger are dropped (taken into the times)."""
    n = len(p)
    nan = np.full(n, np.nan)
    dated = p.day is not None          # a part without a day column has no date on any record
    tod, day, logger = (nan if v is None else v for v in (p.tod, p.day, p.logger))
    p.tod = p.day = p.logger = None
    src = st.time_source or ("sentence" if t.time == "tod" else "logger")
    if not (src == "sentence" and t.time == "tod"):
        return (logger - st.latency if st.latency else logger), "no_time"
    if dated:
        utc = np.where(np.isfinite(day), day * 86400.0 + tod, np.nan)
        need = np.isfinite(tod) & ~np.isfinite(day)
    else:
        utc = nan
        need = np.isfinite(tod)
    if need.any():
        ref_line, ref_t = refs
        if ref_line.size:
            j = _last_at_or_before(ref_line, p.lineno)
            np.clip(j, 0, ref_line.size - 1, out=j)
            ref = ref_t[j]
            del j
        else:
            ref = logger
        # the day of the reference, then the nearest day (within 12 h) for the time of day
        cand = ref / 86400.0
        np.floor(cand, out=cand)
        cand *= 86400.0
        cand += tod
        cand -= ref
        cand /= 86400.0
        shift = np.round(cand)
        cand -= shift
        cand *= 86400.0
        cand += ref
        del shift, ref
        if not ref_line.size and base_date is not None:
            prev = np.r_[clock.last_tod, tod[:-1]]
            days = clock.days + np.cumsum(np.nan_to_num(tod - prev, nan=0.0) < -43200.0)
            clock.days = int(days[-1]) if n else clock.days
            clock.last_tod = tod[-1] if n else clock.last_tod
            cand = np.where(np.isfinite(cand), cand, base_date + tod + 86400.0 * days)
        utc = np.where(need, cand, utc) if dated else cand   # undated: cand is NaN where tod is
    if st.latency:
        utc = utc - st.latency
    return utc, "no_date"


def resolve(parts: dict[str, list[Part]], settings: ReadSettings, path: str, summary: IngestSummary,
            policy: ErrorPolicy) -> dict[str, list[Part]]:
    """Give every record a UTC epoch time, part by part; flag no_time / no_date / backwards /
    duplicates. Keeps each part's arrays (no concatenation: the peak memory stays ~1x)."""
    refs = _date_refs(parts)
    base_date = None if settings.date is None else check_date("date", settings.date)
    names = list(parts)
    streams = {}
    for name in names:
        plist = parts.pop(name)
        if TELEGRAMS[name].kind in KEYED and len(plist) > 1:   # small streams: one part, checked per transponder
            plist = [Part.join(plist)]
        streams[name] = plist

    def times(name: str) -> list[tuple]:
        """(part, time, reason, missing, backwards, duplicate) of each part of one stream
        (numpy only, so streams are timed in two threads; the counting below is in order)."""
        t, st, clock = TELEGRAMS[name], settings.stream(name), _Clock()
        res = []
        for p in streams[name]:
            time, reason = _part_times(p, t, st, refs, base_date, clock)
            missing = ~np.isfinite(time)
            back, dup = _order_checks(time, missing, p, t, clock)
            res.append((p, time, reason, missing, back, dup))
        return res

    # the largest streams first, spread over the worker and this thread
    order = sorted(names, key=lambda n: -sum(len(p) for p in streams[n]))
    pool = worker("resolve")
    futures = {n: pool.submit(times, n) for n in order[::2]}
    timed = {n: times(n) for n in order[1::2]}
    timed.update({n: f.result() for n, f in futures.items()})
    out: dict[str, list[Part]] = {}
    for name in names:                       # counted, raised and warned in the streams' order
        done = []
        for p, time, reason, missing, back, dup in timed.pop(name):
            for r, m in ((reason, missing), ("time_backwards", back), ("duplicate_time", dup)):
                if m.any():
                    apply_policy(policy, r, path, p.lineno[m], [""] * int(m.sum()), summary)
            keep = ~(missing | back | dup)
            if not keep.all():
                p = p.take(keep, consume=True)
                time = time[keep]
            p.time = time
            summary.add_records(name, len(time))
            done.append(p)
        out[name] = done
    return out


def _order_checks(time: np.ndarray, missing: np.ndarray, p: Part, t: Telegram,
                  clock: _Clock) -> tuple[np.ndarray, np.ndarray]:
    """(time_backwards, duplicate_time) masks: against the running maximum of the earlier
    records of the stream (per transponder for USBL streams)."""
    n = time.size
    back = np.zeros(n, bool)
    dup = np.zeros(n, bool)
    gi = np.flatnonzero(~missing)          # records are in line order already
    if gi.size == 0:
        return back, dup
    if t.kind in KEYED:
        key = np.asarray(p.columns["tp"]).astype(str)
        order = gi[np.argsort(key[gi], kind="stable")]
        kk = key[order]
        first = np.r_[True, kk[1:] != kk[:-1]]
        tt = time[order]
        prevmax = _segmented_cummax_shift(tt, first)
        back[order] = ~first & (tt < prevmax)
        dup[order] = ~first & (tt == prevmax)
        return back, dup
    tt = time[gi] if gi.size < n else time
    if tt[0] > clock.run_max and (tt.size == 1 or bool(np.all(tt[1:] > tt[:-1]))):
        clock.run_max = float(tt[-1])        # strictly increasing: nothing backwards or repeated
        return back, dup
    run = np.maximum.accumulate(tt)
    prev = np.empty_like(run)
    prev[0] = clock.run_max
    prev[1:] = run[:-1]
    clock.run_max = max(clock.run_max, float(run[-1]))
    back[gi] = tt < prev
    dup[gi] = tt == prev
    return back, dup


def _segmented_cummax_shift(t: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Running maximum of the previous values within segments that start where ``first``."""
    seg = np.cumsum(first) - 1
    # offset each segment so a global running max does not leak across segments
    span = (np.nanmax(t) - np.nanmin(t)) + 1.0 if t.size else 1.0
    shifted = t + seg * span * 2.0
    run = np.maximum.accumulate(shifted)
    prev = np.empty_like(run)
    prev[0] = -np.inf
    prev[1:] = run[:-1]
    return prev - seg * span * 2.0
