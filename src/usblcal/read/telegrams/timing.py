"""Times of the records of one file: each stream's time source and latency, dates for times of
day (ZDA/RMC/dated telegrams, the logger's date or ``--date``) with midnight rollover, and the
order decisions (:func:`order_decisions`: a glitched stamp costs that record, told from a clock
step by the records after it; ``time_backwards``, ``time_jump``, ``duplicate_time``,
``clock_overlap``, and the kept ``clock_step``).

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
    """(line numbers, epochs) of every record that carries both a time of day and a date, but
    those out of line with the other references of their stream (:func:`order_decisions`; a
    repeated time is taken once; the records themselves are counted by their streams)."""
    lines, times = [], []
    for plist in parts.values():
        sl, st = [], []
        for p in plist:
            if p.tod is not None and p.day is not None:
                m = np.isfinite(p.tod) & np.isfinite(p.day)
                sl.append(p.lineno[m])
                st.append(p.day[m] * 86400.0 + p.tod[m])
        if not sl:
            continue
        ln, tt = np.concatenate(sl), np.concatenate(st)
        if tt.size == 0:
            continue
        new = np.r_[True, tt[1:] != tt[:-1]]    # a repeat (several transponders at one epoch) dates alike
        ln, tt = ln[new], tt[new]
        code, _ = order_decisions(tt)           # a glitched reference dates nothing
        ok = (code == KEEP) | (code == STEP)
        lines.append(ln[ok])
        times.append(tt[ok])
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
    """Per-stream state carried from one part of a file to the next (``--date`` without
    references: the time of day is unwrapped over the whole stream)."""

    def __init__(self) -> None:
        self.last_tod = np.nan       # the previous finite time of day
        self.days = 0                # midnights passed (net)
        self.anchored = False        # the first part's day 0 set on a record in line


def _unwrapped_days(tod: np.ndarray, clock: _Clock) -> np.ndarray:
    """Midnights passed at each record (``--date`` without a date reference in the file): the
    time of day unwrapped, each step from the previous finite time of day taken within 12 h
    (forwards over midnight: +1 day; backwards over it: -1 day). A glitched time of day (one
    ``235959.00`` among ``0837..``) so steps there and back and costs no date; day 0 (the
    ``--date``) is that of the first record in line with the records after it
    (:func:`order_decisions`), so a glitch at the first record cannot shift the others' date."""
    days = np.zeros(tod.size)
    fin = np.isfinite(tod)
    tf = tod[fin]
    if tf.size == 0:
        return days
    d = np.diff(np.r_[clock.last_tod, tf])
    step = (d < -43200.0).astype(np.int64) - (d > 43200.0)
    df = clock.days + np.cumsum(step)
    if not clock.anchored:
        code, _ = order_decisions(tf + 86400.0 * df)
        kept = np.flatnonzero(code == KEEP)
        df -= df[kept[0]] if kept.size else 0
        clock.anchored = True
    clock.days, clock.last_tod = int(df[-1]), float(tf[-1])
    days[fin] = df
    return days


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
            days = _unwrapped_days(tod, clock)
            cand = np.where(np.isfinite(cand), cand, base_date + tod + 86400.0 * days)
        utc = np.where(need, cand, utc) if dated else cand   # undated: cand is NaN where tod is
    if st.latency:
        utc = utc - st.latency
    return utc, "no_date"


def resolve(parts: dict[str, list[Part]], settings: ReadSettings, path: str, summary: IngestSummary,
            policy: ErrorPolicy) -> dict[str, list[Part]]:
    """Give every record a UTC epoch time, part by part; flag no_time / no_date and the order
    decisions (over the whole stream's times: only they are concatenated, so the peak memory
    stays ~1x the records)."""
    refs = _date_refs(parts)
    base_date = None if settings.date is None else check_date("date", settings.date)
    names = list(parts)
    streams = {}
    for name in names:
        plist = parts.pop(name)
        if TELEGRAMS[name].kind in KEYED and len(plist) > 1:   # small streams: one part, checked per transponder
            plist = [Part.join(plist)]
        streams[name] = plist

    def times(name: str) -> tuple[list[tuple], int, int]:
        """((part, time, reason, missing, order code) of each part, clock steps, midnights) of
        one stream (numpy only, so streams are timed in two threads; the counting below is in
        order)."""
        t, st, clock = TELEGRAMS[name], settings.stream(name), _Clock()
        plist = streams[name]
        tt, rr, mm = [], [], []
        for p in plist:
            time, reason = _part_times(p, t, st, refs, base_date, clock)
            tt.append(time)
            rr.append(reason)
            mm.append(~np.isfinite(time))
        codes = _order_checks(tt, mm, plist, t) if plist else []
        steps = sum(int(np.count_nonzero(c == STEP)) for c in codes)
        return list(zip(plist, tt, rr, mm, codes)), steps, clock.days

    # the largest streams first, spread over the worker and this thread
    order = sorted(names, key=lambda n: -sum(len(p) for p in streams[n]))
    pool = worker("resolve")
    futures = {n: pool.submit(times, n) for n in order[::2]}
    timed = {n: times(n) for n in order[1::2]}
    timed.update({n: f.result() for n, f in futures.items()})
    out: dict[str, list[Part]] = {}
    for name in names:                       # counted, raised and warned in the streams' order
        done = []
        res, steps, days = timed.pop(name)
        summary.add_decision("clock_step", steps)
        summary.add_decision("midnight_rollover", max(days, 0))
        for p, time, reason, missing, code in res:
            bad = [(reason, missing)] + [(r, code == c) for c, r in ORDER_REASONS.items()]
            for r, m in bad:
                if m.any():
                    apply_policy(policy, r, path, p.lineno[m], [""] * int(m.sum()), summary)
            keep = ~missing & ((code == KEEP) | (code == STEP))
            if not keep.all():
                p = p.take(keep, consume=True)
                time = time[keep]
            p.time = time
            summary.add_records(name, len(time))
            done.append(p)
        out[name] = done
    return out


#: Following records looked at to decide on a record out of line with the one before it.
LOOKAHEAD = 4
#: A step forward of more than this (s), and of more than :data:`SPACING` times the interval
#: before it, must be confirmed by the records after it.
JUMP_S = 60.0
SPACING = 10.0

#: Decision codes of :func:`order_decisions`, and the reason each is counted under.
KEEP, STEP, DUPLICATE, BACKWARDS, JUMP, OVERLAP = range(6)
ORDER_REASONS = {DUPLICATE: "duplicate_time", BACKWARDS: "time_backwards", JUMP: "time_jump",
                 OVERLAP: "clock_overlap"}


def order_decisions(t: np.ndarray, window: int = LOOKAHEAD, jump: float = JUMP_S) -> tuple[np.ndarray, np.ndarray]:
    """Decide on each time of a stream (finite, in record order) by the records that follow it.

    Returns (code, step): per record :data:`KEEP`, :data:`STEP` (kept: a clock step, counted
    ``clock_step``) or a rejection (:data:`ORDER_REASONS`), and the indices of the steps. The
    kept times are strictly increasing. With L the last kept time, x this one and F the next
    ``window`` times (whatever is decided on them):

    - no L (the first record): ``time_jump`` if more of F lie before x than after it, or if F's
      first is more than ``jump`` and :data:`SPACING` times F's own spacing after x; else kept;
    - x == L: ``duplicate_time``;
    - x > L: b = #F after x, a = #F between L and x (the records after go back to L's side).
      A jump (more than ``jump`` and :data:`SPACING` times the interval before L) is kept if
      b > a (counted ``clock_step``), else ``time_jump`` (a forward glitch; an unconfirmed jump
      at the last record). Any other x is kept if b >= a, else ``time_jump``;
    - x < L: b = #F between x and L (they continue from x), a = #F after L. If b > a, a clock
      step back: kept, counted ``clock_step``, and the kept records before it at or after x are
      ``clock_overlap`` (the stream stays increasing); else ``time_backwards`` (a backward glitch).

    A record in line (L < x <= L + jump, every time of F after x) is kept without a look; a
    glitch so costs that record, whatever the records around it.
    """
    t = np.asarray(t, float)
    n = t.size
    code = np.zeros(n, np.int8)
    if n == 0:
        return code, np.zeros(0, np.int64)
    d = t[1:] - t[:-1]
    clean = np.ones(n, bool)
    clean[0] = False
    if n > 1 and not (d.min() > 0 and d.max() <= jump):     # else every record but the first is in line
        np.less_equal(d, jump, out=clean[1:])
        clean[1:] &= d > 0                   # records not after the one before them need a look,
        down = np.flatnonzero(d < 0) + 1     # and the `window` before one earlier than the one before
        for k in range(1, window + 1):       # it (ties change none of the counts)
            clean[down[down >= k] - k] = False
    del d
    dirty = np.flatnonzero(~clean)
    back: dict[int, int] = {}                # the kept record before a kept one, where not the one before
    last = -1
    i = 0
    while i < n:
        if clean[i] and last == i - 1:       # in line: jump to the next record needing a look
            k = int(np.searchsorted(dirty, i))
            if k == dirty.size:
                last = n - 1
                break
            last = int(dirty[k]) - 1
            i = last + 1
            continue
        x = t[i]
        f = t[i + 1:i + 1 + window]
        keep = STEP_ = False
        if last < 0:
            a, b = int(np.count_nonzero(f < x)), int(np.count_nonzero(f > x))
            far = f.size >= 2 and f[0] - x > max(jump, SPACING * float(np.max(np.abs(np.diff(f)))))
            keep = b >= a and not far
            reason = JUMP
        else:
            L = t[last]
            if x == L:
                reason = DUPLICATE
            elif x > L:
                b = int(np.count_nonzero(f > x))
                a = int(np.count_nonzero((f > L) & (f < x)))
                before = back.get(last, last - 1)
                STEP_ = before >= 0 and x - L > max(jump, SPACING * (L - t[before]))
                keep = b > a if STEP_ else b >= a
                reason = JUMP
            else:
                b = int(np.count_nonzero((f > x) & (f < L)))
                a = int(np.count_nonzero(f > L))
                keep = STEP_ = b > a
                reason = BACKWARDS
                if keep:
                    while last >= 0 and t[last] >= x:
                        code[last] = OVERLAP
                        last = back.get(last, last - 1)
        if keep:
            if last != i - 1:
                back[i] = last
            last = i
            if STEP_:
                code[i] = STEP
        else:
            code[i] = reason
        i += 1
    return code, np.flatnonzero(code == STEP)    # a step later overlapped by one back is not one


def _order_checks(times: list[np.ndarray], missing: list[np.ndarray], plist: list[Part],
                  t: Telegram) -> list[np.ndarray]:
    """The order decision code of every record of a stream's parts (:func:`order_decisions`;
    per transponder for USBL streams), over the whole stream of the file: a glitch near the
    end of one part is decided by the records at the start of the next. Missing times: KEEP
    (they are counted by their own reason)."""
    sizes = [x.size for x in times]
    time = np.concatenate(times) if len(times) > 1 else times[0]
    miss = np.concatenate(missing) if len(missing) > 1 else missing[0]
    code = np.zeros(time.size, np.int8)
    gi = np.flatnonzero(~miss)               # records are in line order already
    if gi.size:
        if t.kind in KEYED:
            key = np.concatenate([np.asarray(p.columns["tp"]).astype(str) for p in plist])
            order = gi[np.argsort(key[gi], kind="stable")]
            kk = key[order]
            cuts = np.flatnonzero(np.r_[True, kk[1:] != kk[:-1], True])
            for a, b in zip(cuts[:-1], cuts[1:]):
                code[order[a:b]] = order_decisions(time[order[a:b]])[0]
        else:
            code[gi] = order_decisions(time[gi] if gi.size < time.size else time)[0]
    return np.split(code, np.cumsum(sizes)[:-1]) if len(sizes) > 1 else [code]
