"""``usblcal batch MANIFEST --out DIR``: calibrate every survey of a manifest (a CSV table, a
TOML file or a folder of job files; docs/batch.md), each survey's result, report and
printed output in DIR/NAME/, one summary table DIR/summary.csv and a figure of the
angles over time per vessel and system DIR/summary.png. A survey that fails is reported
with its error and the others go on. Runs on local processes (--workers, default: the
number of CPUs) or on a Dask cluster (--scheduler ADDRESS), with the same results.

Exit status: 0 when every survey gave a calibration; 1 when any survey failed; 3 when
none failed but any result is not a calibration (its sanity errors are in the summary);
2 when the batch itself cannot run (a manifest that cannot be used)."""

from __future__ import annotations

import io
import json
import os
import threading
import time
import traceback
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

from ..batch import (
    SurveyOutcome,
    batch_exit_status,
    run_batch,
    summary_table,
    write_summary_figure,
)
from ._args import add_engine_args, as_output, input_file, output_dir, output_file, output_table
from ._commands import add_command
from ._config import JobFile
from ._output import write_table
from ._progress import bar

__all__ = ["register", "run", "paths", "run_survey", "SurveyJob", "SUMMARY", "FIGURE", "RESULT", "REPORT", "LOG"]

#: The batch's outputs in --out: the summary table and figure; each survey's in --out/NAME/.
SUMMARY, FIGURE = "summary.csv", "summary.png"
RESULT, REPORT, LOG = "result.json", "report.html", "calibrate.txt"

# One survey at a time in a process: a command's run (its outputs, what it prints) is the
# process's; a Dask worker with several threads runs its surveys one after the other.
_LOCK = threading.Lock()
_PARSER: list = []          # the usblcal parser, built once per process


def _parser():
    if not _PARSER:
        from . import build_parser
        _PARSER.append(build_parser())
    return _PARSER[0]


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("manifest", type=input_file, metavar="MANIFEST",
                   help="the surveys: a CSV table (a row per survey, a column per calibrate setting), a TOML file "
                        "([[survey]] entries) or a folder of job files (docs/batch.md)")
    p.add_argument("--out", type=output_dir, required=True, metavar="DIR",
                   help=f"folder of the outputs: DIR/NAME/{RESULT}, {REPORT}, {LOG} per survey; DIR/{SUMMARY}, "
                        f"DIR/{FIGURE}")
    p.add_argument("--no-report", action="store_true",
                   help=f"do not write each survey's HTML report (the slow part: its figures); the result, the printed "
                        f"text ({LOG}) and the summary are written as always")
    add_engine_args(p, workers_help="local processes (default: the number of CPUs; the results do not depend on it)")
    return p


@dataclass(frozen=True)
class SurveyJob:
    """What :func:`run_survey` needs of a batch entry: the job (settings and metadata) and
    whether to write the HTML report."""

    job: JobFile
    report: bool = True


def paths(args):
    """The batch's own outputs in --out (checked against its inputs before anything is read)."""
    out = Path(args.out)
    return [], [("--out (its summary table)", as_output(str(out / SUMMARY), output_table)),
                ("--out (its summary figure)", as_output(str(out / FIGURE), output_file))]


def _same_file(a, b) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _inputs_of(entry) -> list[Path]:
    """The manifest (or job file) and the survey table of an entry, as files."""
    if entry.payload is None:
        return []
    jf = entry.payload.job if isinstance(entry.payload, SurveyJob) else entry.payload
    base = jf.base if jf.base is not None else jf.path.parent
    out = [jf.path]
    if entry.survey and entry.survey != "-":
        out.append(Path(entry.survey) if os.path.isabs(entry.survey) else base / entry.survey)
    return out


def _refuse_overwriting_inputs(entries, out: Path) -> None:
    """No output of the batch (its summary, a survey's printed text) may be one of its inputs."""
    from . import UsageError
    ours = [out / SUMMARY, out / (SUMMARY + ".run.json"), out / FIGURE]
    for e in entries:
        for f in _inputs_of(e):
            if not f.exists():
                continue
            for o in ours + [Path(e.out_dir) / LOG]:
                if o.exists() and _same_file(o, f):
                    raise UsageError(f"refusing to write {o}: it is the input {f} of {e.label}; input files are "
                                     f"only read, give --out another folder")


def _error_line(text: str) -> str | None:
    """The error a run printed (its last 'error:' line, without the 'usblcal ...:' prefix)."""
    for line in reversed(text.splitlines()):
        if "error:" in line:
            head, _, msg = line.partition("error:")
            return msg.strip() if head.strip().startswith("usblcal") else line.strip()
    return None


def run_survey(entry) -> SurveyOutcome:
    """Calibrate one survey of a batch (``usblcal calibrate`` with the entry's settings, its
    outputs in the entry's folder); never raises for the survey's own faults."""
    with _LOCK:
        return _run_survey(entry)


def _run_survey(entry) -> SurveyOutcome:
    from .._io import write_text_atomic
    from . import _run_command
    out = Path(entry.out_dir)
    result, report, log = out / RESULT, out / REPORT, out / LOG
    argv = ["calibrate", "--json", str(result)] + (["--report", str(report)] if entry.payload.report else [])
    buf = io.StringIO()
    t0 = time.perf_counter()
    code: int | None = None
    crash: str | None = None
    try:
        with redirect_stdout(buf), redirect_stderr(buf):
            code = _run_command(argv, job=entry.payload.job, parser=_parser())
    except SystemExit as exc:          # the parser refused a setting; its message is in the text
        code = exc.code if isinstance(exc.code, int) else 2
    except Exception as exc:           # a fault of usblcal on this survey: the others go on
        crash = f"{type(exc).__name__}: {exc}"
        buf.write(traceback.format_exc())
    dt = time.perf_counter() - t0
    text = buf.getvalue()
    try:
        write_text_atomic(log, f"# usblcal batch: {entry.label} ({entry.name}): exit status "
                               f"{code if code is not None else 'none (the run raised)'}\n{text}")
    except OSError as exc:
        return SurveyOutcome.failed(entry, f"{entry.label}: cannot write {log}: {exc}", seconds=dt)
    if crash is not None:
        return SurveyOutcome.failed(entry, f"{entry.label}: usblcal failed: {crash} (traceback in {log})",
                                    exit_status=1, log=str(log), seconds=dt)
    assert code is not None       # main returned or exited: it did not raise
    from ..verify.sanity import NOT_A_CALIBRATION_EXIT
    if code in (0, NOT_A_CALIBRATION_EXIT):
        try:
            with open(result, encoding="utf-8") as fh:
                res = json.load(fh)
        except (OSError, ValueError) as exc:
            return SurveyOutcome.failed(entry, f"{entry.label}: calibrate ended with {code} but {result} cannot be "
                                               f"read: {exc}", exit_status=1, log=str(log), seconds=dt)
        return SurveyOutcome.from_result(entry, res, exit_status=code, result_path=str(result),
                                         report_path=str(report) if entry.payload.report else "", log=str(log),
                                         seconds=dt)
    msg = _error_line(text) or f"calibrate ended with exit status {code}"
    if entry.label not in msg:
        msg = f"{entry.label}: {msg}"
    return SurveyOutcome.failed(entry, msg, exit_status=code, log=str(log), seconds=dt)


def _fmt(v, f: str = "{:.4f}") -> str:
    return "-" if v is None else f.format(v)


def _print_summary(outcomes) -> None:
    head = f"{'#':>4}  {'name':<24} {'status':<17} {'alpha':>9} {'beta':>9} {'gamma':>9} {'DRMS before':>11} " \
           f"{'after':>8}  flags / error"
    print(head)
    for o in outcomes:
        note = o.error if o.status == "failed" else (o.flags or "-")
        print(f"{o.index + 1:>4}  {o.name[:24]:<24} {o.status:<17} {_fmt(o.alpha_deg):>9} {_fmt(o.beta_deg):>9} "
              f"{_fmt(o.gamma_deg):>9} {_fmt(o.drms_before_m, '{:.2f}'):>11} {_fmt(o.drms_after_m, '{:.2f}'):>8}  "
              f"{note}")


def run(args) -> int:
    from ._manifest import read_manifest
    entries = read_manifest(args.manifest, _parser())
    out = Path(args.out).absolute()      # the workers (maybe on other machines) write there
    for e in entries:
        e.out_dir = str(out / e.name)
        if e.payload is not None:
            e.payload = SurveyJob(e.payload, report=not args.no_report)
    _refuse_overwriting_inputs(entries, out)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    where = f"the Dask cluster at {args.scheduler}" if args.scheduler else f"{workers} process(es)"
    print(f"usblcal batch: {args.manifest}: {len(entries)} survey(s) on {where}")
    t0 = time.perf_counter()
    with bar(args, len(entries), "batch", "survey") as b:
        outcomes = run_batch(entries, run_survey, workers=workers, scheduler=args.scheduler, progress=b.update)
    dt = time.perf_counter() - t0
    print()
    _print_summary(outcomes)
    n = {s: sum(o.status == s for o in outcomes) for s in ("calibration", "not a calibration", "failed")}
    print(f"\n{n['calibration']} calibration(s), {n['not a calibration']} not a calibration, {n['failed']} failed, "
          f"in {dt:.1f} s ({len(entries) / dt if dt > 0 else float('inf'):.2f} surveys/s)")
    write_table(summary_table(outcomes, relative_to=out), out / SUMMARY)
    write_summary_figure(outcomes, out / FIGURE)
    print(f"wrote {out / SUMMARY}, {out / FIGURE}")
    code = batch_exit_status(outcomes)
    if code:
        print(f"exit status {code}: " + ("some survey(s) failed (their errors above and in the summary)" if n["failed"]
                                         else "some result(s) are not a calibration (their sanity errors above)"))
    return code
