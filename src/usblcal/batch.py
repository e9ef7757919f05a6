"""Batch: calibrate many surveys, one summary (docs/batch.md).

A batch is a list of :class:`BatchEntry` (one survey each: its place, its name, how
messages name it, the job's metadata, and what the runner needs to calibrate it). The
command line makes them from a manifest (``usblcal.cli._manifest``) and supplies the
runner, a module-level function ``run_one(entry) -> SurveyOutcome`` that writes the
survey's result and report; :func:`run_batch` runs every entry on the engine of
``usblcal._parallel`` (this process, local processes, or a Dask cluster) and returns the
outcomes in the entries' order. A survey that fails (a bad setting, an unreadable table,
an estimator that raises, a worker that dies) is an outcome with its error; the others
go on.

:func:`summary_table` is one row per survey: status, angles and their 1-sigma, DRMS
before and after, the sanity flags, where its outputs are. :func:`write_summary_figure`
draws the angles over time for each vessel and USBL system, so a drift of the mounting
shows at a glance. :func:`batch_exit_status` is the command's exit status.

Angles are the misalignment (alpha, beta, gamma) of the convention in docs/conventions.md
(C_bt, transceiver to body), in degrees; DRMS in metres in the survey's grid (frame n).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from ._parallel import run_tasks
from ._types import Progress
from .verify.sanity import NOT_A_CALIBRATION_EXIT

__all__ = ["BatchEntry", "SurveyOutcome", "run_batch", "summary_table", "write_summary_figure",
           "batch_exit_status", "SURVEY_FAILED_EXIT", "STATUSES", "SUMMARY_COLUMNS", "system_of"]

#: Exit status of a batch in which at least one survey failed (its error is in the summary).
SURVEY_FAILED_EXIT = 1
#: What became of a survey: a calibration, a result that is not one (sanity errors), or a failure.
STATUSES = ("calibration", "not a calibration", "failed")


@dataclass
class BatchEntry:
    """One survey of a batch: ``index`` (0-based, the manifest's order), ``name`` (its
    output folder), ``label`` (how messages name its entry: 'manifest.csv line 4'),
    ``meta`` (the job's metadata: vessel, date, systems, ...), ``survey`` (its table, as
    written), ``out_dir`` (where its outputs go), ``payload`` (what the runner needs),
    ``error`` (why the entry cannot be run; None: it can)."""

    index: int
    name: str
    label: str
    meta: dict = field(default_factory=dict)
    survey: str = ""
    out_dir: str = ""
    payload: Any = None
    error: str | None = None


def system_of(meta: dict) -> str:
    """The USBL system of a job's metadata: its ``[[job.systems]]`` entry whose role names a
    USBL (else the first), as 'model serial'; '' when none."""
    systems = meta.get("systems") or []
    pick = next((s for s in systems if "usbl" in str(s.get("role", "")).lower()), systems[0] if systems else None)
    if not pick:
        return ""
    return " ".join(str(pick[k]) for k in ("model", "serial") if pick.get(k)) or str(pick.get("role", ""))


@dataclass
class SurveyOutcome:
    """What one survey of a batch gave (module docstring); angles and sigmas in degrees,
    DRMS in metres, None where the survey gave none."""

    index: int
    name: str
    label: str
    status: str
    exit_status: int
    error: str | None = None
    vessel: str = ""
    system: str = ""
    date: str = ""
    survey: str = ""
    method: str = ""
    alpha_deg: float | None = None
    beta_deg: float | None = None
    gamma_deg: float | None = None
    sigma_alpha_deg: float | None = None
    sigma_beta_deg: float | None = None
    sigma_gamma_deg: float | None = None
    drms_before_m: float | None = None
    drms_after_m: float | None = None
    n_fixes: int | None = None
    n_lines: int | None = None
    flags: str = ""
    warnings: int = 0
    result: str = ""
    report: str = ""
    log: str = ""
    seconds: float = 0.0

    @classmethod
    def failed(cls, entry: BatchEntry, error: str, *, exit_status: int = 2, log: str = "",
               seconds: float = 0.0) -> SurveyOutcome:
        """A survey that gave no result, with its error (one line)."""
        return cls(entry.index, entry.name, entry.label, "failed", exit_status, error=" ".join(str(error).split()),
                   survey=entry.survey, log=log, seconds=seconds, **_meta_fields(entry.meta))

    @classmethod
    def from_result(cls, entry: BatchEntry, result: dict, *, exit_status: int, result_path: str = "",
                    report_path: str = "", log: str = "", seconds: float = 0.0) -> SurveyOutcome:
        """The outcome of a result JSON (docs/json-result.md) ``calibrate`` wrote."""
        sanity = result.get("sanity") or {}
        verdict = sanity.get("verdict", "calibration")
        status = "not a calibration" if verdict != "calibration" or exit_status == NOT_A_CALIBRATION_EXIT \
            else "calibration"
        cal = result.get("calibration") or {}
        names, cov = cal.get("parameter_names") or [], cal.get("covariance")
        sig = {}
        for a in ("alpha_deg", "beta_deg", "gamma_deg"):
            if cov is not None and a in names:
                k = names.index(a)
                v = cov[k][k]
                sig[a] = math.sqrt(v) if v is not None and v >= 0 else None
            else:
                sig[a] = None
        pos = result.get("positioning") or {}
        findings = sanity.get("findings") or []
        before, after = pos.get("before") or {}, pos.get("after") or {}
        return cls(entry.index, entry.name, entry.label, status, exit_status,
                   error=None if status == "calibration" else
                   "; ".join(f"[{f.get('code')}] {f.get('message')}" for f in findings
                             if f.get("severity") == "error") or "sanity errors",
                   survey=entry.survey, method=str(result.get("method", "")),
                   alpha_deg=_num(result.get("alpha_deg")), beta_deg=_num(result.get("beta_deg")),
                   gamma_deg=_num(result.get("gamma_deg")), sigma_alpha_deg=sig["alpha_deg"],
                   sigma_beta_deg=sig["beta_deg"], sigma_gamma_deg=sig["gamma_deg"],
                   drms_before_m=_num(before.get("drms_m")), drms_after_m=_num(after.get("drms_m")),
                   n_fixes=after.get("n_fixes"), n_lines=len(result.get("lines") or []) or None,
                   flags=";".join(sorted({str(f.get("code")) for f in findings})),
                   warnings=len(result.get("warnings") or []), result=result_path, report=report_path, log=log,
                   seconds=seconds, **_meta_fields(entry.meta))

    def to_dict(self) -> dict:
        return asdict(self)


def _num(v) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _meta_fields(meta: dict) -> dict:
    return {"vessel": str(meta.get("vessel", "")), "system": system_of(meta), "date": str(meta.get("date", ""))}


def _failed_run(entries: Sequence[BatchEntry], todo: Sequence[int]):
    def on_error(i: int, exc: BaseException) -> SurveyOutcome:
        entry = entries[todo[i]]
        return SurveyOutcome.failed(entry, f"{entry.label}: the run stopped: {type(exc).__name__}: {exc}")
    return on_error


def run_batch(entries: Sequence[BatchEntry], run_one: Callable[[BatchEntry], SurveyOutcome], *, workers: int = 1,
              scheduler: str | None = None, progress: Progress | None = None) -> list[SurveyOutcome]:
    """Every entry's outcome, in the entries' order: ``run_one(entry)`` on ``workers`` local
    processes or on the Dask cluster of ``scheduler`` (``usblcal._parallel.run_tasks``);
    an entry with an ``error`` is a failed survey without running. ``progress(1)`` is
    called as each survey finishes."""
    entries = list(entries)
    out: dict[int, SurveyOutcome] = {}          # entry index -> its outcome
    todo = []
    for k, e in enumerate(entries):
        if e.error is not None:
            out[k] = SurveyOutcome.failed(e, e.error)
            if progress is not None:
                progress(1)
        else:
            todo.append(k)
    done = run_tasks(run_one, [entries[k] for k in todo], workers=workers, scheduler=scheduler, progress=progress,
                     on_error=_failed_run(entries, todo))
    out.update(zip(todo, done, strict=True))
    return [out[k] for k in range(len(entries))]


#: The summary table's columns, in order (``seconds`` is left out: a run's timing is not its result).
SUMMARY_COLUMNS = ("index", "name", "status", "exit_status", "error", "vessel", "system", "date", "survey", "method",
                   "alpha_deg", "beta_deg", "gamma_deg", "sigma_alpha_deg", "sigma_beta_deg", "sigma_gamma_deg",
                   "drms_before_m", "drms_after_m", "n_fixes", "n_lines", "flags", "warnings", "result", "report",
                   "log")


def _relative(path: str, base) -> str:
    """``path`` relative to ``base`` when it lies under it, else as it is."""
    if not path or base is None:
        return path
    p, b = os.path.abspath(path), os.path.abspath(base)
    return os.path.relpath(p, b) if os.path.commonpath([p, b]) == b else path


def summary_table(outcomes: Sequence[SurveyOutcome], relative_to: str | os.PathLike | None = None):
    """One row per survey (a polars DataFrame of :data:`SUMMARY_COLUMNS`; index 1-based);
    ``relative_to``: the folder the summary is in, to which the output paths are written
    relative (so the folder can be moved whole)."""
    import polars as pl
    floats = {c for c in SUMMARY_COLUMNS if c.endswith(("_deg", "_m"))}
    ints = {"index", "exit_status", "n_fixes", "n_lines", "warnings"}
    schema = {c: pl.Float64 if c in floats else pl.Int64 if c in ints else pl.Utf8 for c in SUMMARY_COLUMNS}
    rows = []
    for o in outcomes:
        d = o.to_dict()
        d["index"] = o.index + 1
        for k in ("result", "report", "log"):
            d[k] = _relative(d[k], relative_to)
        rows.append({c: d[c] if d[c] is not None or c in floats | ints else "" for c in SUMMARY_COLUMNS})
    return pl.DataFrame(rows, schema=schema, orient="row") if rows else pl.DataFrame(schema=schema)


def batch_exit_status(outcomes: Sequence[SurveyOutcome]) -> int:
    """0 when every survey gave a calibration; :data:`SURVEY_FAILED_EXIT` (1) when any
    failed; else NOT_A_CALIBRATION_EXIT (3) when any result is not a calibration."""
    if any(o.status == "failed" for o in outcomes):
        return SURVEY_FAILED_EXIT
    if any(o.status == "not a calibration" for o in outcomes):
        return NOT_A_CALIBRATION_EXIT
    return 0


def _when(o: SurveyOutcome):
    """The survey's date as a datetime (None when it has none or it is not ISO)."""
    import datetime as dt
    if not o.date:
        return None
    try:
        return dt.datetime.fromisoformat(o.date)
    except ValueError:
        return None


def write_summary_figure(outcomes: Sequence[SurveyOutcome], path: str | os.PathLike) -> str:
    """The angles (alpha, beta, gamma with their 1-sigma) of every survey that gave a result,
    over its date (the manifest's order when a survey has no date), one line per vessel and
    system; a result that is not a calibration is drawn hollow. PNG, written whole or not
    at all and stamped with the run id. Returns the path."""
    from matplotlib.figure import Figure

    from ._io import atomic_path, png_metadata
    have = [o for o in outcomes if o.alpha_deg is not None]
    dated = bool(have) and all(_when(o) is not None for o in have)
    groups: dict[str, list[SurveyOutcome]] = {}
    for o in have:
        key = " / ".join(x for x in (o.vessel, o.system) if x) or "(no vessel or system given)"
        groups.setdefault(key, []).append(o)
    fig = Figure(figsize=(9, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (a, label) in zip(axes, (("alpha", "alpha (heading, deg)"), ("beta", "beta (pitch, deg)"),
                                    ("gamma", "gamma (roll, deg)"))):
        for key, items in groups.items():
            items = sorted(items, key=lambda o: (_when(o), o.index) if dated else o.index)
            x = [_when(o) if dated else o.index + 1 for o in items]
            y = [getattr(o, f"{a}_deg") for o in items]
            e = [getattr(o, f"sigma_{a}_deg") or 0.0 for o in items]
            line = ax.errorbar(x, y, yerr=e, marker="o", ms=4, lw=1, capsize=2, label=key)
            bad = [(xi, yi) for xi, yi, o in zip(x, y, items) if o.status != "calibration"]
            if bad:
                ax.plot([b[0] for b in bad], [b[1] for b in bad], "o", ms=8, mfc="none",
                        mec=line.lines[0].get_color(), label=f"{key}: not a calibration" if a == "alpha" else None)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("survey date" if dated else "survey (manifest order)")
    n_failed = sum(o.status == "failed" for o in outcomes)
    fig.suptitle(f"Misalignment over time: {len(have)} of {len(outcomes)} surveys"
                 + (f" ({n_failed} failed, not drawn)" if n_failed else ""))
    if groups:
        axes[0].legend(fontsize=7, loc="best")
    else:
        axes[0].text(0.5, 0.5, "no survey gave a result", ha="center", va="center", transform=axes[0].transAxes)
    if dated:
        fig.autofmt_xdate()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png", bbox_inches="tight", metadata=png_metadata())
    return str(path)
