"""Vectorised reading of logger files: framing, checksums, dispatch to the telegram tables, times.

A file is read in chunks of whole lines. Per chunk, numpy finds the lines, the logger
prefix, the ``*hh`` checksum (an XOR prefix scan: the XOR of any byte range is two
look-ups) and the field counts; polars' CSV reader splits all fields at once; each
telegram's rows are then parsed column by column through its field table. No Python
loop runs over lines. Times of day get their dates from ZDA/RMC/dated telegrams (or
the logger's date), with midnight rollover; each stream takes the sentence's time or
the logger's, minus its latency.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .errors import ErrorPolicy, IngestSummary, LogError, apply_policy
from .layouts import Layout, fast_stamps, layout as _layout, parse_stamps
from .tables import TELEGRAMS, ReaderOptions, Telegram, parse_fields

__all__ = ["StreamSettings", "ReadSettings", "LogData", "read_logs", "read_log_text", "CHUNK_BYTES"]

#: Default chunk size (bytes) of the reader.
CHUNK_BYTES = 1 << 22

_HEX = np.full(256, -1, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i


@dataclass
class StreamSettings:
    """Timing of one stream (one telegram name).

    time_source: ``"sentence"`` (the telegram's own UTC time of day, dated from ZDA/RMC)
    or ``"logger"`` (the logger's receive stamp); None picks the sentence's time when the
    telegram has one, else the logger's. latency: seconds from measurement to the chosen
    stamp; it is subtracted. max_gap: longest gap (s) allowed between the two samples a
    USBL epoch is interpolated from (None: the ingest default).
    """

    time_source: str | None = None
    latency: float = 0.0
    max_gap: float | None = None

    def __post_init__(self) -> None:
        if self.time_source not in (None, "sentence", "logger"):
            raise ValueError(f"time_source must be 'sentence' or 'logger', not {self.time_source!r}")


@dataclass
class ReadSettings:
    """How to read the logs: layout, error policy, per-stream timing, reader options.

    date: ``YYYY-MM-DD`` of the first record, for logs that carry no date at all (no
    ZDA/RMC, no dated telegram, no logger date); later midnights are detected as the time
    of day going back by more than 12 h.
    """

    layout: str | Layout = "bare"
    time_format: str | None = None
    policy: ErrorPolicy | str = ErrorPolicy.WARN
    streams: dict[str, StreamSettings] = field(default_factory=dict)
    options: ReaderOptions = field(default_factory=ReaderOptions)
    date: str | None = None
    chunk_bytes: int = CHUNK_BYTES

    def stream(self, name: str) -> StreamSettings:
        return self.streams.get(name, StreamSettings())


@dataclass
class LogData:
    """Records of every telegram read, by telegram name: polars DataFrames with ``time``
    (UTC epoch seconds), ``file``, ``lineno`` and the telegram kind's canonical columns."""

    tables: dict[str, pl.DataFrame]
    summary: IngestSummary

    def kind(self, kind: str) -> dict[str, pl.DataFrame]:
        return {k: v for k, v in self.tables.items() if TELEGRAMS[k].kind == kind and v.height}


# ----------------------------------------------------------------------------- per chunk

def _name_expr(addr: pl.Expr) -> pl.Expr:
    """Telegram code from the address column: index into list(TELEGRAMS), -1 when unknown."""
    by_addr = [t.name for t in TELEGRAMS.values() if t.match == "address"]
    talker = [t.name for t in TELEGRAMS.values() if t.match == "talker"]
    literal = [t.name for t in TELEGRAMS.values() if t.match == "literal"]
    body = addr.str.slice(1)
    dollar = addr.str.starts_with("$") | addr.str.starts_with("!")
    e = pl.when(dollar & body.is_in(by_addr)).then(body)
    e = e.when(dollar & (body.str.len_bytes() == 5) & body.str.slice(2).is_in(talker)).then(body.str.slice(2))
    e = e.when(addr.is_in(literal)).then(addr)
    for t in TELEGRAMS.values():
        if t.match == "lead":
            e = e.when(addr.str.starts_with(t.lead)).then(pl.lit(t.name))
    names = list(TELEGRAMS)
    return e.otherwise(pl.lit(None, dtype=pl.String)).replace_strict(
        names, list(range(len(names))), default=-1, return_dtype=pl.Int32)


def _code_of(addr: str | None) -> int:
    """Telegram code of one address (as :func:`_name_expr`)."""
    if not addr:
        return -1
    names = list(TELEGRAMS)
    if addr[0] in "$!":
        body = addr[1:]
        t = TELEGRAMS.get(body)
        if t is not None and t.match == "address":
            return names.index(body)
        t = TELEGRAMS.get(body[2:]) if len(body) == 5 else None
        if t is not None and t.match == "talker":
            return names.index(body[2:])
    t = TELEGRAMS.get(addr)
    if t is not None and t.match == "literal":
        return names.index(addr)
    for i, t in enumerate(TELEGRAMS.values()):
        if t.match == "lead" and addr.startswith(t.lead):
            return i
    return -1


def _telegram_codes(addr: pl.Series) -> np.ndarray:
    """Telegram code per row: the few distinct addresses of a chunk are looked up once each
    (the polars expression :func:`_name_expr` when a chunk has very many)."""
    u = addr.unique()
    if len(u) > 4096:
        return addr.to_frame("a").select(_name_expr(pl.col("a"))).to_series().fill_null(-1).to_numpy()
    keys = [a for a in u.to_list() if a is not None]
    codes = addr.replace_strict(keys, [_code_of(a) for a in keys], default=-1, return_dtype=pl.Int32).fill_null(-1)
    return codes.to_numpy()


class _Sink:
    """Accumulates good records of one file, per telegram."""

    def __init__(self) -> None:
        self.parts: dict[str, list[dict]] = {}

    def add(self, name: str, cols: dict) -> None:
        self.parts.setdefault(name, []).append(cols)



def _texts(buf: bytes, starts: np.ndarray, ends: np.ndarray, idx: np.ndarray, linenos: np.ndarray) -> list[str]:
    """Texts of the lines idx, decoded for the first few (by line number) only; others ''."""
    out = [""] * len(idx)
    for k in np.argsort(linenos[idx], kind="stable")[:5]:
        i = idx[k]
        out[k] = buf[starts[i]:ends[i]].decode("ascii", errors="replace")
    return out


def _prefix_ends(d: np.ndarray, starts: np.ndarray, ends: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Start of the sentence after the k-th space of each line, and lines without k spaces.

    Fast path for k = 1 (one fixed-width stamp): when the first line's stamp length puts a
    space at the same offset of every line, no byte scan is needed (the stamp parser then
    checks every character of the stamp)."""
    if k == 1 and starts.size:
        first = bytes(d[starts[0]:ends[0]]).find(b" ")
        if first > 0:
            pos = starts + first
            if np.all((pos < ends) & (d[np.minimum(pos, len(d) - 1)] == 32)):
                return pos + 1, np.zeros(starts.size, bool)
    sp = np.flatnonzero(d == 32)
    j = np.searchsorted(sp, starts) + (k - 1)
    ok = j < len(sp)
    pos = np.where(ok, sp[np.minimum(j, len(sp) - 1)] if len(sp) else 0, 0)
    ok &= pos < ends
    return np.where(ok, pos + 1, starts), ~ok


def _parse_chunk(buf: bytes, first_lineno: int, lay: Layout, settings: ReadSettings, path: str,
                 sink: _Sink, summary: IngestSummary, policy: ErrorPolicy,
                 logger_times: np.ndarray | None = None) -> None:
    d = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(d == 10)
    n = len(nl)
    if n == 0:
        return
    starts = np.empty(n, dtype=np.int64)
    starts[0] = 0
    starts[1:] = nl[:-1] + 1
    ends = nl.astype(np.int64)
    cr = (ends > starts) & (d[np.maximum(ends - 1, 0)] == 13)
    ends = ends - cr
    linenos = first_lineno + np.arange(n)
    blank = ends == starts
    summary.lines += n
    summary.blank += int(blank.sum())

    # logger prefix: ends at the k-th space
    k = lay.prefix_spaces
    s0 = starts.copy()
    layout_bad = np.zeros(n, bool)
    if k > 0:
        s0, layout_bad = _prefix_ends(d, starts, ends, k)
        layout_bad &= ~blank

    # checksums: XOR of bytes s0+1 .. end-4 via a prefix scan
    L = ends - s0
    lead = d[np.minimum(s0, len(d) - 1)]
    nmea = (L > 0) & ((lead == 36) | (lead == 33))
    has_ck = nmea & (L >= 4) & (d[np.maximum(ends - 3, 0)] == 42)
    h1 = _HEX[d[np.maximum(ends - 2, 0)]]
    h2 = _HEX[d[np.maximum(ends - 1, 0)]]
    has_ck &= (h1 >= 0) & (h2 >= 0)
    cx = np.bitwise_xor.accumulate(d)
    comp = cx[np.maximum(ends - 4, 0)] ^ cx[s0]
    ck_ok = has_ck & ((h1 * 16 + h2) == comp)

    # split all fields at once: checksum star and prefix separator become commas
    names = [f"f{i}" for i in range(_N_COLS + 1)]
    dummy = b"," * _N_COLS + b"\n"
    b = np.empty(len(d) + len(dummy), dtype=np.uint8)
    b[: len(dummy)] = np.frombuffer(dummy, np.uint8)
    b[len(dummy):] = d
    off = len(dummy)
    b[off + ends[has_ck] - 3] = 44
    if k > 0:
        b[off + s0[~layout_bad & ~blank] - 1] = 44
    b[off + ends[cr]] = 44
    pk = 1 if k > 0 else 0
    addr = f"f{pk}"
    df = pl.read_csv(b.tobytes(), has_header=False, separator=",", quote_char=None, infer_schema=False,
                     truncate_ragged_lines=True, new_columns=names, encoding="utf8-lossy")
    df = df.slice(1)
    if df.height != n:  # pragma: no cover - would be a framing bug, not bad input
        raise LogError(f"internal framing error: {df.height} rows for {n} lines", path=path,
                       lineno=first_lineno)
    # the last non-empty column is the checksum (when there is one): it gives the field count
    # (trailing empty fields of a sentence without checksum count as absent)
    last = pl.max_horizontal([pl.when(pl.col(c).is_not_null()).then(pl.lit(i, dtype=pl.Int32))
                              for i, c in enumerate(names)]).fill_null(-1)
    n_data = df.select(last.alias("last")).get_column("last").to_numpy() - pk - has_ck
    tel = _telegram_codes(df.get_column(addr))
    logger = np.full(n, np.nan) if logger_times is None else logger_times
    stamp_bad = np.zeros(n, bool)
    if k > 0:
        logger = fast_stamps(d, starts, s0 - 1, lay)
        slow = ~np.isfinite(logger) & ~layout_bad & ~blank
        if slow.any():
            logger[slow] = parse_stamps(df.get_column("f0").filter(pl.Series(slow)), lay)
        stamp_bad = ~layout_bad & ~blank & ~np.isfinite(logger)

    bad_sets: list[tuple[str, np.ndarray]] = [("layout", layout_bad), ("bad_timestamp", stamp_bad)]
    usable = ~blank & ~layout_bad & ~stamp_bad
    known = usable & (tel >= 0)
    bad_sets.append(("unknown", usable & ~known))
    names = list(TELEGRAMS)
    for code in np.flatnonzero(np.bincount(tel[known], minlength=len(names))):
        name = names[code]
        t = TELEGRAMS[name]
        rows_mask = known & (tel == code)
        reason_masks: dict[str, np.ndarray] = {}
        if t.checksum:
            reason_masks["no_checksum"] = rows_mask & ~has_ck
            reason_masks["checksum"] = rows_mask & has_ck & ~ck_ok
            rows_mask = rows_mask & ck_ok
        if t.pattern is None:
            trunc = rows_mask & (n_data < t.n_min)
            reason_masks["truncated"] = trunc
            rows_mask = rows_mask & ~trunc
        idx = np.flatnonzero(rows_mask)
        for r, m in reason_masks.items():
            bad_sets.append((r, m))
        if idx.size == 0:
            continue
        if t.pattern is None:
            vals, fbad = parse_fields(df, t, [f"f{pk + 1 + j}" for j in range(len(t.fields))], rows_mask,
                                      n_data[idx])
            nomatch = np.zeros(idx.size, bool)
        else:
            sub = df.select(addr).filter(pl.Series(rows_mask))
            g = sub.select(pl.col(addr).str.extract_groups(t.pattern).alias("g")).unnest("g")
            nomatch = g.get_column(g.columns[0]).is_null().to_numpy()
            vals, fbad = parse_fields(g, t)
        fbad["bad_field"] = fbad["bad_field"] | nomatch
        with np.errstate(invalid="ignore"):
            out, cbad = t.convert(vals, settings.options, t)
        reasons = list(fbad.items()) + list(cbad.items())
        taken = np.zeros(idx.size, bool)
        for r, m in reasons:
            m = np.asarray(m, bool) & ~taken
            taken |= m
            full = np.zeros(n, bool)
            full[idx[m]] = True
            bad_sets.append((r, full))
        keep = ~taken
        delay = out.pop("delay")
        out["logger"] = logger[idx] - delay
        rec = {"lineno": linenos[idx[keep]]}
        for kk, v in out.items():
            v = np.asarray(v)[keep]
            if kk in ("tod", "day", "logger") and not np.isfinite(v).any():
                continue          # all NaN: left out, NaN-filled when the parts are joined
            rec[kk] = v
        sink.add(name, rec)

    merged: dict[str, np.ndarray] = {}
    for r, m in bad_sets:
        if m.any():
            merged[r] = merged[r] | m if r in merged else m
    for r, m in sorted(merged.items(), key=lambda kv: int(np.argmax(kv[1]))):
        ii = np.flatnonzero(m)
        apply_policy(policy, r, path, linenos[ii], _texts(buf, starts, ends, ii, linenos), summary)


_N_COLS = 2 + max(len(t.fields) for t in TELEGRAMS.values()) + 2


def _regex_to_bare(buf: bytes, first_lineno: int, lay: Layout, path: str, summary: IngestSummary,
                   policy: ErrorPolicy) -> tuple[bytes, np.ndarray]:
    """Apply a regex layout: returns (sentences joined by newlines, logger times)."""
    lines = pl.Series("l", buf.decode("ascii", errors="replace").split("\n")[:-1])
    g = lines.str.extract_groups(lay.regex)
    sent = g.struct.field("sentence")
    logger = parse_stamps(g.struct.field("time"), lay) if "(?P<time>" in lay.regex else np.full(len(lines), np.nan)
    nonblank = (lines.str.strip_chars() != "").to_numpy()
    bad = sent.is_null().to_numpy() & nonblank
    linenos = first_lineno + np.arange(len(lines))
    if bad.any():
        ii = np.flatnonzero(bad)
        apply_policy(policy, "layout", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    stamp_bad = ~bad & nonblank & ("(?P<time>" in lay.regex) & ~np.isfinite(logger)
    if stamp_bad.any():
        ii = np.flatnonzero(stamp_bad)
        apply_policy(policy, "bad_timestamp", path, linenos[ii], [lines[int(i)] for i in ii], summary)
    # bad lines become blank lines (already counted), so line numbers stay aligned
    sent = pl.select(pl.when(pl.lit(pl.Series(bad | stamp_bad))).then(pl.lit("")).otherwise(sent.fill_null("")))
    text = "\n".join(sent.to_series().to_list()) + "\n"
    summary.blank -= int((bad | stamp_bad).sum())  # counted as bad, not blank
    return text.encode("ascii", errors="replace"), logger


# ----------------------------------------------------------------------------- times

_KEYED = ("usbl", "usbl_att", "angles")


def _date_refs(parts: dict[str, list[dict]]) -> tuple[np.ndarray, np.ndarray]:
    """(line numbers, epochs) of every record that carries both a time of day and a date."""
    lines, times = [], []
    for plist in parts.values():
        for c in plist:
            if "tod" in c and "day" in c:
                m = np.isfinite(c["tod"]) & np.isfinite(c["day"])
                lines.append(c["lineno"][m])
                times.append(c["day"][m] * 86400.0 + c["tod"][m])
    if not lines:
        return np.zeros(0, np.int64), np.zeros(0)
    ln, tt = np.concatenate(lines), np.concatenate(times)
    o = np.argsort(ln, kind="stable")
    return ln[o], tt[o]


class _Clock:
    """Per-stream state carried from one part of a file to the next."""

    def __init__(self) -> None:
        self.run_max = -np.inf       # running maximum of the times so far
        self.last_tod = np.nan       # for --date: the previous time of day
        self.days = 0                # for --date: midnights passed


def _part_times(c: dict, t: Telegram, st: StreamSettings, refs: tuple[np.ndarray, np.ndarray],
                base_date: float | None, clock: _Clock) -> tuple[np.ndarray, str]:
    """UTC epoch (NaN where it cannot be had) of one part's records, and the reason for NaN."""
    n = len(c["lineno"])
    nan = np.full(n, np.nan)
    tod, day, logger = c.pop("tod", nan), c.pop("day", nan), c.pop("logger", nan)
    src = st.time_source or ("sentence" if t.time == "tod" else "logger")
    if not (src == "sentence" and t.time == "tod"):
        return logger - st.latency, "no_time"
    utc = np.where(np.isfinite(day), day * 86400.0 + tod, np.nan)
    need = np.isfinite(tod) & ~np.isfinite(day)
    if need.any():
        ref_line, ref_t = refs
        if ref_line.size:
            j = np.searchsorted(ref_line, c["lineno"], side="right")
            j -= 1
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
        utc = np.where(need, cand, utc)
    return utc - st.latency, "no_date"


def _resolve(parts: dict[str, list[dict]], settings: ReadSettings, path: str, summary: IngestSummary,
             policy: ErrorPolicy) -> dict[str, list[dict]]:
    """Give every record a UTC epoch time, part by part; flag no_time / no_date / backwards /
    duplicates. Keeps each part's arrays (no concatenation: the peak memory stays ~1x)."""
    refs = _date_refs(parts)
    base_date = None
    if settings.date is not None:
        try:
            base_date = float(np.datetime64(settings.date, "D").astype(np.int64)) * 86400.0
        except ValueError:
            raise ValueError(f"date {settings.date!r} is not YYYY-MM-DD") from None
    out: dict[str, list[dict]] = {}
    for name in list(parts):
        t = TELEGRAMS[name]
        st = settings.stream(name)
        plist = parts.pop(name)
        if t.kind in _KEYED and len(plist) > 1:      # small streams: one part, checked per transponder
            keys = list(dict.fromkeys(k for p in plist for k in p))
            sizes = [len(p["lineno"]) for p in plist]
            plist = [{k: np.concatenate([p[k] if k in p else np.full(m, np.nan) for p, m in zip(plist, sizes)])
                      for k in keys}]
        clock = _Clock()
        done = []
        for c in plist:
            time, reason = _part_times(c, t, st, refs, base_date, clock)
            missing = ~np.isfinite(time)
            back, dup = _order_checks(time, missing, c, t, clock)
            for r, m in ((reason, missing), ("time_backwards", back), ("duplicate_time", dup)):
                if m.any():
                    apply_policy(policy, r, path, c["lineno"][m], [""] * int(m.sum()), summary)
            keep = ~(missing | back | dup)
            all_kept = bool(keep.all())
            rec = {"time": time if all_kept else time[keep]}
            for k in list(c):
                v = c.pop(k)
                rec[k] = v if all_kept else v[keep]
            summary.add_records(name, len(rec["time"]))
            done.append(rec)
        out[name] = done
    return out


def _order_checks(time: np.ndarray, missing: np.ndarray, c: dict, t: Telegram,
                  clock: _Clock) -> tuple[np.ndarray, np.ndarray]:
    """(time_backwards, duplicate_time) masks: against the running maximum of the earlier
    records of the stream (per transponder for USBL streams)."""
    n = time.size
    back = np.zeros(n, bool)
    dup = np.zeros(n, bool)
    gi = np.flatnonzero(~missing)          # records are in line order already
    if gi.size == 0:
        return back, dup
    if t.kind in _KEYED:
        key = np.asarray(c["tp"]).astype(str)
        order = gi[np.argsort(key[gi], kind="stable")]
        kk = key[order]
        first = np.r_[True, kk[1:] != kk[:-1]]
        tt = time[order]
        prevmax = _segmented_cummax_shift(tt, first)
        back[order] = ~first & (tt < prevmax)
        dup[order] = ~first & (tt == prevmax)
        return back, dup
    tt = time[gi] if gi.size < n else time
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


def _apply_phinf(parts: dict[str, list[dict]], path: str, summary: IngestSummary, policy: ErrorPolicy) -> None:
    """Octans $PHINF status: records of PHTRO (roll/pitch bits) and HDT (heading bit) after an
    invalid status word, until the next word, are invalid."""
    if "PHINF" not in parts:
        return
    ln = np.concatenate([p["lineno"] for p in parts["PHINF"]])
    word = np.concatenate([p["word"] for p in parts["PHINF"]]).astype(np.int64)
    for name, bits in (("PHTRO", 0b110), ("HDT", 0b001)):
        for i, c in enumerate(parts.get(name, [])):
            j = np.searchsorted(ln, c["lineno"], side="right") - 1
            w = np.where(j >= 0, word[np.maximum(j, 0)], 0)
            bad = (w & bits) != 0
            if bad.any():
                apply_policy(policy, "invalid_status", path, c["lineno"][bad], [""] * int(bad.sum()), summary)
                parts[name][i] = {k: v[~bad] for k, v in c.items()}


def _read_chunks(path: Path, chunk_bytes: int):
    """Yield (bytes ending in a newline, first line number) of whole lines."""
    lineno = 1
    rest = b""
    with open(path, "rb") as f:
        while True:
            block = f.read(chunk_bytes)
            if not block:
                break
            block = rest + block
            cut = block.rfind(b"\n") + 1
            if cut == 0:
                rest = block
                continue
            chunk, rest = block[:cut], block[cut:]
            yield chunk, lineno
            lineno += chunk.count(b"\n")
    if rest:
        yield rest + b"\n", lineno


def _read_one(chunks, path: str, settings: ReadSettings) -> tuple[dict[str, list[dict]], IngestSummary]:
    policy = ErrorPolicy(settings.policy)
    lay = _layout(settings.layout, settings.time_format)
    summary = IngestSummary(files=[path])
    sink = _Sink()
    for chunk, first in chunks:
        if lay.regex is not None:
            bare, logger = _regex_to_bare(chunk, first, lay, path, summary, policy)
            _parse_chunk(bare, first, Layout("bare"), settings, path, sink, summary, policy, logger)
        else:
            _parse_chunk(chunk, first, lay, settings, path, sink, summary, policy)
    _apply_phinf(sink.parts, path, summary, policy)
    return _resolve(sink.parts, settings, path, summary, policy), summary


def _frames(per_file: list[tuple[str, dict[str, list[dict]]]]) -> dict[str, pl.DataFrame]:
    """One DataFrame per telegram: the parts' numpy arrays are taken without copying (polars
    chunks), sorted by time only if they are not already."""
    out: dict[str, list[pl.DataFrame]] = {}
    for path, tables in per_file:
        for name, plist in tables.items():
            for c in plist:
                cols = [pl.Series("time", c.pop("time")), pl.Series("lineno", c.pop("lineno"))]
                for k in list(c):
                    v = c.pop(k)
                    cols.append(pl.Series(k, v.astype(str) if v.dtype == object else v))
                df = pl.DataFrame(cols).with_columns(pl.lit(path, dtype=pl.Categorical).alias("file"))
                out.setdefault(name, []).append(df.select("time", "file", pl.exclude("time", "file")))
    res = {}
    for k in list(out):
        parts = out.pop(k)
        df = pl.concat(parts, how="diagonal_relaxed", rechunk=False) if len(parts) > 1 else parts[0]
        del parts
        ok = df.select((pl.col("time").diff().fill_null(0.0) >= 0).all()).item()
        res[k] = df if ok else df.sort("time", maintain_order=True)
    return res


def read_logs(paths: list[str | os.PathLike] | str | os.PathLike, settings: ReadSettings | None = None) -> LogData:
    """Read logger files (text telegram logs) into per-telegram tables, counting every bad line.

    Files are only read. Raises :class:`LogError` (policy ``"raise"``) on the first bad
    line, FileNotFoundError-derived LogError for a missing file.
    """
    settings = settings or ReadSettings()
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    summary = IngestSummary()
    per_file = []
    for p in paths:
        p = Path(p)
        if not p.is_file():
            raise LogError("file not found", path=str(p))
        tables, s = _read_one(_read_chunks(p, settings.chunk_bytes), str(p), settings)
        summary.merge(s)
        per_file.append((str(p), tables))
    return LogData(_frames(per_file), summary)


def read_log_text(text: str | bytes, settings: ReadSettings | None = None, name: str = "<text>") -> LogData:
    """Read a log given as text (tests, pipes): same as :func:`read_logs` on one file."""
    settings = settings or ReadSettings()
    data = text.encode("ascii", errors="replace") if isinstance(text, str) else text
    if data and not data.endswith(b"\n"):
        data += b"\n"
    chunks = [(data, 1)] if data else []
    tables, s = _read_one(iter(chunks), name, settings)
    return LogData(_frames([(name, tables)]), s)
