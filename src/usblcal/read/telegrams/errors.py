"""Error policy, the documented exception and the ingest summary of bad lines.

Every line that cannot be used is counted under one *reason* (see :data:`REASONS`),
with the first few (file, line number, excerpt) kept so the user can look at them.
The error policy decides what else happens: ``"raise"`` raises :class:`LogError` on
the first bad line, ``"warn"`` issues one :class:`LogWarning` per file and reason,
``"skip"`` only counts.
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..._errors import InputError

__all__ = ["ErrorPolicy", "LogError", "LogWarning", "IngestSummary", "REASONS", "DECISIONS", "FIRST_N", "MAX_CODES",
           "reason_meaning", "printable"]

#: How many example lines are kept per reason.
FIRST_N = 5

#: Reasons with a code (``error_code:NRy``): how many distinct codes of one family are
#: counted apart; the codes after them are counted together under ``family:(other)``, so a
#: log with many distinct codes cannot make the summary or the messages grow without bound.
MAX_CODES = 16

#: Decisions on records that are kept (counted apart from the rejections), with their meaning.
DECISIONS = {
    "clock_step": "a step of the clock (back, or forward by more than a minute) that the records after it "
                  "confirm: kept",
    "midnight_rollover": "a midnight passed by the time of day of a stream dated by --date (net, per file)",
}

#: Every reason a line or a fix can be rejected for, with its meaning.
REASONS = {
    "checksum": "NMEA checksum does not match the sentence",
    "no_checksum": "sentence has no *hh checksum (the telegram requires one)",
    "truncated": "fewer fields than the telegram has",
    "unknown": "not a known telegram (register it with register_telegram)",
    "bad_field": "a field is not a number / not one of the allowed letters",
    "missing_field": "a required field is empty",
    "out_of_range": "a field is outside its valid range",
    "line_too_long": "the line is longer than the longest line read (rules.MAX_LINE bytes): not read",
    "layout": "the line does not match the logger layout (prefix missing or malformed)",
    "bad_timestamp": "the logger time stamp cannot be read",
    "no_time": "no time for this record (timeless telegram without a logger time stamp)",
    "no_date": "no date for a time of day (no ZDA/RMC/dated telegram and no logger date or --date)",
    "time_backwards": "time earlier than the previous record of the stream, and the records after it continue "
                      "from that one (a glitch)",
    "time_jump": "time later than the records after it, or a jump forward they do not confirm (a glitch)",
    "clock_overlap": "time at or after a clock step back that the records after it confirm (the stream "
                     "keeps the new clock)",
    "duplicate_time": "same time as the previous record of the same stream",
    "invalid_status": "the device flags the record invalid (status V, quality 0, PHINF bit, ...)",
    "needs_option": "an unconfirmed layout or frame: set the named option to use these records",
    "unsupported": "a recognised but unsupported variant (e.g. $PSIMSSB polar fixes)",
    "not_a_fix": "the record is not a transponder fix (e.g. $PTSAG id 0, the ship)",
    "binary_sync": "bytes skipped in a binary stream to find the next record",
    "error_code": "the USBL system reports an error code for the fix (the code follows the colon)",
    "filtered": "a filtered fix (not the measurement; accept with ReaderOptions.usbl_accept_filtered)",
    "predicted": "a predicted fix (no measurement; accept with ReaderOptions.usbl_accept_predicted)",
    "zero_fix": "a relative fix of exactly (0, 0, 0): the transceiver itself, not a measurement",
    "unknown_transponder": "the USBL system reports a transponder it does not know (GAPS id -128 to -1)",
}


def reason_meaning(reason: str) -> str:
    """What a reason means (a reason with a code, ``family:code``, by its family)."""
    return REASONS.get(reason) or REASONS.get(reason.split(":", 1)[0], reason)


def printable(text: object, limit: int | None = None) -> str:
    """``text`` with every character that is not printable (control characters such as ESC
    and CR, format characters such as bidirectional overrides) escaped as Python writes it
    (``\\x1b``, ``\\r``, ``\\u202e``), so a line, a file name or a code echoed in a message
    cannot carry terminal escapes; ``limit``: at most that many characters (then ``...``)."""
    s = str(text)
    if not s.isprintable():
        s = "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in s)
    if limit is not None and len(s) > limit:
        s = s[: max(limit - 3, 0)] + "..."
    return s


class ErrorPolicy(str, enum.Enum):
    """What to do with a bad line: raise, warn (and skip), or skip (count only)."""

    RAISE = "raise"
    WARN = "warn"
    SKIP = "skip"


class LogError(InputError):
    """A raw log that cannot be read: names the file, the 1-based line number and the reason.

    Attributes: ``path``, ``lineno`` (1-based, or None; also ``file_line``, the field of
    :class:`usblcal.InputError`), ``reason`` (a key of :data:`REASONS`), ``text`` (the
    offending line, shortened).
    """

    def __init__(self, message: str, *, path: str | None = None, lineno: int | None = None,
                 reason: str | None = None, text: str | None = None):
        self.reason, self.text = reason, text
        tail = f" [{printable(reason)}]" if reason else ""
        if text:
            tail += f": {text!r}"
        super().__init__(f"{message}{tail}", path=path, file_line=lineno if path is not None else None)
        self.file_line = lineno

    @property
    def lineno(self) -> int | None:
        """The 1-based line of the file (None: the whole file)."""
        return self.file_line


class LogWarning(UserWarning):
    """Issued under the ``"warn"`` policy, once per file and reason."""


def _excerpt(text: str, n: int = 80) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


@dataclass
class IngestSummary:
    """Counts of lines read, records kept per telegram, and bad lines / refused fixes by reason.

    ``bad[reason]`` is the number of bad lines; ``examples[reason]`` the first
    :data:`FIRST_N` as (file, line number, excerpt). ``refused`` counts fixes refused at
    alignment (stream gaps, outside a stream's span, not on a line) the same way.
    """

    files: list[str] = field(default_factory=list)
    lines: int = 0
    blank: int = 0
    records: dict[str, int] = field(default_factory=dict)
    bad: dict[str, int] = field(default_factory=dict)
    examples: dict[str, list[tuple[str, int, str]]] = field(default_factory=dict)
    refused: dict[str, int] = field(default_factory=dict)
    refused_examples: dict[str, list[float]] = field(default_factory=dict)
    fixes_in: int = 0
    fixes_out: int = 0
    decisions: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    warned: set = field(default_factory=set, repr=False)

    @property
    def n_bad(self) -> int:
        return int(sum(self.bad.values()))

    def add_records(self, telegram: str, n: int) -> None:
        """Count ``n`` records of ``telegram`` read."""
        if n:
            self.records[telegram] = self.records.get(telegram, 0) + int(n)

    def add_decision(self, decision: str, n: int) -> None:
        """Count ``n`` records kept by ``decision`` (a key of :data:`DECISIONS`)."""
        if n:
            self.decisions[decision] = self.decisions.get(decision, 0) + int(n)

    def reason_key(self, reason: str) -> str:
        """The key ``reason`` is counted under: a reason with a code (``family:code``) beyond
        the first :data:`MAX_CODES` codes of its family is counted as ``family:(other)``."""
        if ":" not in reason or reason in self.bad:
            return reason
        family = reason.split(":", 1)[0] + ":"
        if sum(1 for k in self.bad if k.startswith(family)) < MAX_CODES:
            return reason
        return family + "(other)"

    def add_bad(self, reason: str, path: str, linenos: np.ndarray, texts: list[str] | None = None) -> None:
        """Count the lines ``linenos`` (1-based) of ``path`` as bad for ``reason``."""
        linenos = np.asarray(linenos)
        if linenos.size == 0:
            return
        reason = self.reason_key(reason)
        self.bad[reason] = self.bad.get(reason, 0) + int(linenos.size)
        ex = self.examples.setdefault(reason, [])
        order = np.argsort(linenos, kind="stable")[: FIRST_N]
        for k in order:
            if len(ex) >= FIRST_N:
                break
            ex.append((path, int(linenos[k]), _excerpt(texts[k]) if texts is not None else ""))

    def add_refused(self, reason: str, times: np.ndarray) -> None:
        """Count records refused for ``reason`` at ``times`` (UTC epoch, s); the first few are
        kept as examples."""
        times = np.asarray(times, dtype=float)
        if times.size == 0:
            return
        self.refused[reason] = self.refused.get(reason, 0) + int(times.size)
        ex = self.refused_examples.setdefault(reason, [])
        ex.extend(float(t) for t in times[: max(0, FIRST_N - len(ex))])

    def merge(self, other: IngestSummary) -> None:
        """Add the counts of ``other`` (another file's or chunk's summary) to this one."""
        self.files += other.files
        self.lines += other.lines
        self.blank += other.blank
        for k, v in other.records.items():
            self.add_records(k, v)
        for k0, v in other.bad.items():
            k = self.reason_key(k0)
            self.bad[k] = self.bad.get(k, 0) + v
            ex = self.examples.setdefault(k, [])
            ex.extend(other.examples.get(k0, [])[: max(0, FIRST_N - len(ex))])
        for k, v in other.refused.items():
            self.refused[k] = self.refused.get(k, 0) + v
        for k, v in other.decisions.items():
            self.add_decision(k, v)
        self.notes += other.notes

    def format(self) -> str:
        """A human-readable summary (the CLI prints it)."""
        out = [f"files: {len(self.files)}   lines: {self.lines}   blank: {self.blank}   bad: {self.n_bad}"]
        if self.records:
            out.append("records kept per telegram:")
            out += [f"  {k:<12} {v:>10}" for k, v in sorted(self.records.items())]
        if self.bad:
            out.append("bad lines by reason (first line numbers):")
            for k, v in sorted(self.bad.items(), key=lambda kv: -kv[1]):
                ex = ", ".join(f"{printable(p.rsplit('/', 1)[-1])}:{n}"
                               for p, n, _ in sorted(self.examples.get(k, []), key=lambda e: (e[0], e[1])))
                out.append(f"  {printable(k):<15} {v:>8}   {ex}")
        if self.decisions:
            out.append("time decisions (records kept):")
            out += [f"  {k:<17} {v:>8}   {DECISIONS.get(k, '')}" for k, v in sorted(self.decisions.items())]
        if self.fixes_in:
            out.append(f"fixes: {self.fixes_in} read, {self.fixes_out} in the survey table")
        if self.refused:
            out.append("fixes refused by reason:")
            out += [f"  {printable(k):<28} {v:>8}" for k, v in sorted(self.refused.items(), key=lambda kv: -kv[1])]
        out += [f"note: {printable(n)}" for n in self.notes]
        return "\n".join(out)

    __str__ = format


def apply_policy(policy: ErrorPolicy, reason: str, path: str, linenos: np.ndarray, texts: list[str],
                 summary: IngestSummary) -> None:
    """Count bad lines in ``summary``; raise or warn as ``policy`` says."""
    linenos = np.asarray(linenos)
    if linenos.size == 0:
        return
    summary.add_bad(reason, path, linenos, texts)
    reason = summary.reason_key(reason)
    if policy is ErrorPolicy.RAISE:
        k = int(np.argmin(linenos))
        raise LogError(reason_meaning(reason), path=path, lineno=int(linenos[k]), reason=reason,
                       text=_excerpt(texts[k]) if texts else None)
    if policy is ErrorPolicy.WARN and (path, reason) not in summary.warned:
        summary.warned.add((path, reason))
        k = int(np.argmin(linenos))
        warnings.warn(f"{printable(path)}: line(s) skipped, {reason_meaning(reason)} [{printable(reason)}], first "
                      f"at line {int(linenos[k])} (all counted in the ingest summary)", LogWarning, stacklevel=3)
