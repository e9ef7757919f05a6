"""``usblcal batch MANIFEST --out DIR``: calibrate every survey of a manifest (a CSV table, a
TOML file or a folder of job files; docs/batch.md), each survey's result, report and
printed output in DIR/NAME/, one summary table DIR/summary.csv and a figure of the
angles over time per vessel and system DIR/summary.png. A survey that fails is reported
with its error and the others go on. Runs on local processes (--workers, default: the
number of CPUs) or on a Dask cluster (--scheduler ADDRESS), with the same results.

Before anything runs, every output of every survey (its result, report, printed text,
record, any other output its settings name, such as a PDF) is checked against every input
of the batch (the manifest, the surveys, profiles, ping tables, ...) and every other
output, through links and regardless of case; and it must lie under --out unless
--allow-outside-out is given. ``--resume`` skips each survey whose record
(DIR/NAME/batch-record.json) shows outputs that are whole and current: the same inputs'
bytes, the same settings. SIGINT or SIGTERM stops every worker process, says what
finished, and ends the command as killed by the signal (130, 143).

Exit status: 0 when every survey gave a calibration; 1 when any survey failed; 3 when
none failed but any result is not a calibration (its sanity errors are in the summary);
2 when the batch itself cannot run (a manifest that cannot be used, outputs that collide)."""

from __future__ import annotations

import hashlib
import io
import json
import os
import sys
import threading
import time
import traceback
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, replace
from pathlib import Path

from .._text import number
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
from ._errors import UsageError
from ._output import write_table
from ._progress import bar

__all__ = ["register", "run", "paths", "run_survey", "SurveyJob", "SUMMARY", "FIGURE", "RESULT", "REPORT", "LOG",
           "RECORD"]

#: The batch's outputs in --out: the summary table and figure; each survey's in --out/NAME/.
SUMMARY, FIGURE = "summary.csv", "summary.png"
RESULT, REPORT, LOG = "result.json", "report.html", "calibrate.txt"
#: Each survey's record in --out/NAME/: its settings' and inputs' digests, its outputs' digests, its outcome.
RECORD = "batch-record.json"
_RECORD_KIND = "usblcal batch survey record"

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
    """Add ``usblcal batch`` and its options to the sub-command parsers ``sub``."""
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
    p.add_argument("--resume", action="store_true",
                   help=f"skip each survey whose outputs are whole and current (its {RECORD}: the same inputs, the "
                        f"same settings, its outputs' digests); run the others; the summary covers all")
    p.add_argument("--allow-outside-out", action="store_true",
                   help="let a survey's settings write outputs outside --out (e.g. a pdf elsewhere); without it such "
                        "a batch is refused before anything runs")
    add_engine_args(p, workers_help="local processes (default: the number of CPUs; the results do not depend on it)")
    return p


@dataclass(frozen=True)
class SurveyJob:
    """What :func:`run_survey` needs of a batch entry: the job (settings and metadata),
    whether to write the HTML report, the input files its record digests, the outputs its
    settings name besides the batch's own, and the digest of its resolved settings."""

    job: JobFile
    report: bool = True
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    settings: str = ""


def paths(args):
    """The batch's own outputs in --out (checked against its inputs before anything is read)."""
    out = Path(args.out)
    return [], [("--out (its summary table)", as_output(str(out / SUMMARY), output_table)),
                ("--out (its summary figure)", as_output(str(out / FIGURE), output_file))]


def _argv(entry) -> list[str]:
    """The ``usblcal calibrate`` command line of an entry (its outputs in its folder)."""
    out = Path(entry.out_dir)
    report = ["--report", str(out / REPORT)] if entry.payload.report else []
    return ["calibrate", "--json", str(out / RESULT), *report]


def _parsed(entry, parser):
    """The entry's parsed options, or None when they cannot be parsed (the run then fails
    with calibrate's own message, before it writes anything)."""
    from ._config import ConfigError, parse_args
    try:
        with redirect_stderr(io.StringIO()), redirect_stdout(io.StringIO()):
            args = parse_args(parser, _argv(entry), job=entry.payload.job)
            prepare = getattr(args._cmd, "prepare", None)
            if prepare is not None:
                prepare(args)
    except (SystemExit, ConfigError, UsageError, ValueError):
        return None
    return args


def _raw_paths(entry, parser) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
    """(inputs, outputs) of an entry whose options cannot be parsed, read from its settings
    as written (the options typed as files to read or write), so that its paths are checked
    all the same: a PDF refused here for want of a browser is a PDF on another machine."""
    from ._config import setting_keys
    from ._manifest import COMMAND
    keys = setting_keys(parser._subparsers._group_actions[0].choices[COMMAND], former=True)
    jf = entry.payload.job
    base = Path(jf.base if jf.base is not None else jf.path.parent)
    ins: list[tuple[str, str]] = [("--config", str(jf.path))]
    outs: list[tuple[str, str]] = []
    for k, v in jf.settings.get(COMMAND, {}).items():
        a = keys.get(str(k).replace("-", "_"))
        kind = getattr(getattr(a, "type", None), "__name__", "")
        for x in v if isinstance(v, list) else [v]:
            if not isinstance(x, str) or not x.strip() or x == "-":
                continue
            pth = x if os.path.isabs(x) else str(base / x)
            label = max(a.option_strings, key=len) if a is not None and a.option_strings else str(k)
            if kind in ("output", "pdf_output"):
                outs.append((label, pth))
            elif kind.startswith("input"):
                ins.append((label, pth))
    return ins, outs


def _settings_digest(entry) -> str:
    """SHA-256 of what decides an entry's outputs besides its inputs' bytes: its settings as
    written, its metadata, the folder its relative paths are taken from, the report switch
    and the usblcal version."""
    from .. import __version__
    jf = entry.payload.job
    base = jf.base if jf.base is not None else jf.path.parent
    text = json.dumps({"settings": jf.settings, "job": jf.job, "base": str(Path(base).absolute()),
                       "report": entry.payload.report, "name": entry.name, "usblcal": __version__},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _key(path) -> str:
    """How two paths are compared: resolved through links, regardless of case (a survey
    'X' and a survey 'x' are one folder on a case-insensitive file system)."""
    return os.path.realpath(path).casefold()


def _inode(path):
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _plan(entries, parser, out: Path, manifest, *, allow_outside: bool) -> None:
    """Check every output of the batch against every input and every other output, and
    that it lies under ``out`` (module docstring); raise UsageError naming every collision
    (the entries and the path). Fills each runnable entry's payload with its inputs,
    outputs and settings digest."""
    from ._preflight import declared_paths, side_files
    # (who, label, path) of every output and input
    outputs: list[tuple[str, str, str]] = [("the batch", "--out (its summary table)", str(out / SUMMARY)),
                                           ("the batch", "--out (its summary table's run-stamp file)",
                                            str(out / (SUMMARY + ".run.json"))),
                                           ("the batch", "--out (its summary figure)", str(out / FIGURE))]
    # (a folder of job files is no file to overwrite: each job file is its entry's --config)
    inputs: list[tuple[str, str, str]] = [] if Path(manifest).is_dir() else [("the batch", "MANIFEST", str(manifest))]
    for e in entries:
        if e.payload is None:
            continue
        own_out = [(e.label, "--json", str(Path(e.out_dir) / RESULT))] \
            + ([(e.label, "--report", str(Path(e.out_dir) / REPORT))] if e.payload.report else []) \
            + [(e.label, LOG, str(Path(e.out_dir) / LOG)), (e.label, RECORD, str(Path(e.out_dir) / RECORD))]
        args = _parsed(e, parser)
        ins: list[str] = []
        extra: list[str] = []
        declared_in, declared_out = declared_paths(args._parser, args) if args is not None else _raw_paths(e, parser)
        for label, pth in declared_in:
            if getattr(pth, "is_stdin", False) or str(pth) == "-":
                continue
            inputs.append((e.label, label, str(pth)))
            if label != "--config":        # the manifest: its entry's part is in the settings' digest
                ins.append(os.path.abspath(pth))
        for label, pth in declared_out:
            if getattr(pth, "is_stdout", False):
                continue
            for lab, q in [(label, str(pth))] + side_files(label, pth):
                own_out.append((e.label, lab, q))
                if Path(q).name not in (RESULT, REPORT) or Path(q).parent != Path(e.out_dir):
                    extra.append(os.path.abspath(q))
        outputs += own_out
        e.payload = replace(e.payload, inputs=tuple(dict.fromkeys(ins)), outputs=tuple(dict.fromkeys(extra)),
                            settings=_settings_digest(e))
    problems: list[str] = []
    root = _key(out)
    in_keys: dict[str, tuple[str, str, str]] = {}
    in_nodes: dict[tuple, tuple[str, str, str]] = {}
    for who, label, pth in inputs:
        in_keys.setdefault(_key(pth), (who, label, pth))
        node = _inode(pth)
        if node is not None:
            in_nodes.setdefault(node, (who, label, pth))
    out_keys: dict[str, tuple[str, str, str]] = {}
    outputs = list({(who, label, _key(pth)): (who, label, pth) for who, label, pth in outputs}.values())
    for who, label, pth in outputs:
        k = _key(pth)
        if k != root and not k.startswith(root.rstrip(os.sep) + os.sep) and not allow_outside:
            problems.append(f"{who}: {label} {pth} is outside --out {out} (give it a path under --out, or pass "
                            f"--allow-outside-out)")
        hit = in_keys.get(k) or in_nodes.get(_inode(pth) or ("", ""))
        if hit is not None:
            problems.append(f"refusing to write {label} {pth} of {who}: it is the input {hit[1]} {hit[2]} of "
                            f"{hit[0]}; input files are only read")
        other = out_keys.get(k)
        if other is not None:
            problems.append(f"{other[0]} ({other[1]}) and {who} ({label}) both write {pth}: give each its own path")
        out_keys.setdefault(k, (who, label, pth))
    for who, _label, pth in outputs:     # a folder on the way to an output that is some file of the batch
        for parent in Path(os.path.realpath(pth)).parents:
            k = str(parent).casefold()
            clash = out_keys.get(k) or in_keys.get(k)
            if clash is not None:
                problems.append(f"{who} writes {pth} inside {clash[2]}, which is the file {clash[1]} of {clash[0]}: "
                                f"rename the survey")
                break
    if problems:
        shown = list(dict.fromkeys(problems))
        more = f" (and {len(shown) - 5} more)" if len(shown) > 5 else ""
        raise UsageError("the batch would write where it must not, nothing was run: " + "; ".join(shown[:5]) + more)


def _error_line(text: str) -> str | None:
    """The error a run printed (its last 'error:' line, without the 'usblcal ...:' prefix)."""
    for line in reversed(text.splitlines()):
        if "error:" in line:
            head, _, msg = line.partition("error:")
            return msg.strip() if head.strip().startswith("usblcal") else line.strip()
    return None


def run_survey(entry) -> SurveyOutcome:
    """Calibrate one survey of a batch (``usblcal calibrate`` with the entry's settings, its
    outputs in the entry's folder), then write its record; never raises for the survey's
    own faults. SIGTERM in a worker process removes the temporaries of whatever it is
    writing (``cli._signals``), the survey's text and record as well as calibrate's."""
    from ._signals import cleanup_on_signals
    with _LOCK, cleanup_on_signals():
        inputs = _digests(entry.payload.inputs)
        outcome, finished = _run_survey(entry)
        if finished:
            _write_record(entry, outcome, inputs)
        return outcome


def _sha256(path) -> str | None:
    """SHA-256 of a file's bytes (None: it cannot be read)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _digests(paths) -> dict[str, str | None]:
    return {str(q): _sha256(q) for q in paths}


def _outputs_of(entry) -> list[str]:
    out = Path(entry.out_dir)
    return [str(out / RESULT), str(out / REPORT), str(out / LOG), *entry.payload.outputs]


def _write_record(entry, outcome: SurveyOutcome, inputs: dict) -> None:
    """The survey's record, written last (its own run: whole or not at all). Without it a
    rerun with --resume runs the survey again."""
    from .._io import run_scope, write_json_atomic
    outputs = {q: d for q, d in _digests(_outputs_of(entry)).items() if d is not None}
    try:
        with run_scope():
            write_json_atomic(Path(entry.out_dir) / RECORD, {
                "record": _RECORD_KIND, "settings_sha256": entry.payload.settings, "inputs": inputs,
                "outputs": outputs, "outcome": {k: v for k, v in outcome.to_dict().items() if k != "seconds"}})
    except OSError:
        pass        # no record: the survey is run again on --resume


def finished_outcome(entry) -> SurveyOutcome | None:
    """The outcome an earlier run of the batch recorded for ``entry`` when its outputs are
    whole and current (its record's settings digest is the entry's, every input has the
    recorded bytes, every recorded output too); else None."""
    if entry.payload is None or not entry.payload.settings:
        return None
    try:
        with open(Path(entry.out_dir) / RECORD, encoding="utf-8") as fh:
            rec = json.load(fh)
        if not isinstance(rec, dict) or rec.get("record") != _RECORD_KIND \
                or rec.get("settings_sha256") != entry.payload.settings:
            return None
        if rec.get("inputs") != _digests(entry.payload.inputs) or None in rec["inputs"].values():
            return None
        outputs = rec.get("outputs")
        if not isinstance(outputs, dict) or not outputs or _digests(outputs) != outputs:
            return None
        fields = dict(rec["outcome"])
        fields.update(index=entry.index, name=entry.name, label=entry.label)
        return SurveyOutcome(**fields)
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return None


def _run_survey(entry) -> tuple[SurveyOutcome, bool]:
    """(the outcome, whether it gave a result: a calibration or not, recorded for --resume; a
    failure is not recorded, it runs again: what it lacked may have been mended since)."""
    from .._io import run_scope, write_text_atomic
    from . import _run_command
    out = Path(entry.out_dir)
    result, report, log = out / RESULT, out / REPORT, out / LOG
    argv = _argv(entry)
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
        with run_scope():              # its own run: written now, also within a batch on one process
            write_text_atomic(log, f"# usblcal batch: {entry.label} ({entry.name}): exit status "
                                   f"{code if code is not None else 'none (the run raised)'}\n{text}")
    except OSError as exc:
        return SurveyOutcome.failed(entry, f"{entry.label}: cannot write {log}: {exc}", seconds=dt), False
    if crash is not None:
        return SurveyOutcome.failed(entry, f"{entry.label}: usblcal failed: {crash} (traceback in {log})",
                                    exit_status=1, log=str(log), seconds=dt), False
    assert code is not None       # main returned or exited: it did not raise
    from ..verify.sanity import NOT_A_CALIBRATION_EXIT
    if code in (0, NOT_A_CALIBRATION_EXIT):
        try:
            with open(result, encoding="utf-8") as fh:
                res = json.load(fh)
        except (OSError, ValueError) as exc:
            return SurveyOutcome.failed(entry, f"{entry.label}: calibrate ended with {code} but {result} cannot be "
                                               f"read: {exc}", exit_status=1, log=str(log), seconds=dt), False
        return SurveyOutcome.from_result(entry, res, exit_status=code, result_path=str(result),
                                         report_path=str(report) if entry.payload.report else "", log=str(log),
                                         seconds=dt), True
    msg = _error_line(text) or f"calibrate ended with exit status {code}"
    if entry.label not in msg:
        msg = f"{entry.label}: {msg}"
    return SurveyOutcome.failed(entry, msg, exit_status=code, log=str(log), seconds=dt), False


def _print_summary(outcomes) -> None:
    head = f"{'#':>4}  {'name':<24} {'status':<17} {'alpha':>9} {'beta':>9} {'gamma':>9} {'DRMS before':>11} " \
           f"{'after':>8}  flags / error"
    print(head)
    for o in outcomes:
        note = o.error if o.status == "failed" else (o.flags or "-")
        print(f"{o.index + 1:>4}  {o.name[:24]:<24} {o.status:<17} {number(o.alpha_deg):>9} {number(o.beta_deg):>9} "
              f"{number(o.gamma_deg):>9} {number(o.drms_before_m, 2):>11} {number(o.drms_after_m, 2):>8}  "
              f"{note}")


def _say_interrupted(entries, done: dict, exc) -> None:
    """What an interrupted batch leaves (on standard error): the surveys whose outputs are
    whole and current, the others, and how to go on."""
    def finished(e) -> bool:           # what --resume would skip (only the unknown ones are hashed)
        known = e.index in done and (Path(e.out_dir) / RECORD).is_file()
        return e.error is None and (known or finished_outcome(e) is not None)
    fin = [e for e in entries if finished(e)]
    left = [e for e in entries if e.error is None and e not in fin]
    names = ", ".join(e.name for e in fin[:20]) + (" ..." if len(fin) > 20 else "")
    rest = ", ".join(e.name for e in left[:20]) + (" ..." if len(left) > 20 else "")
    print(f"usblcal batch: interrupted by {exc.name}: every worker process stopped; {len(fin)} of {len(entries)} "
          f"survey(s) finished, their outputs whole" + (f" ({names})" if fin else "") + f"; {len(left)} not finished"
          + (f" ({rest}; what they wrote is whole, and they run again)" if left else "")
          + "; no summary written. Run the same command with --resume to run only the unfinished surveys.",
          file=sys.stderr, flush=True)


def run(args) -> int:
    """Run ``usblcal batch``; returns the exit status."""
    from ._manifest import read_manifest
    from ._signals import Interrupted, interruptible
    entries = read_manifest(args.manifest, _parser())
    out = Path(args.out).absolute()      # the workers (maybe on other machines) write there
    for e in entries:
        e.out_dir = str(out / e.name)
        if e.payload is not None:
            e.payload = SurveyJob(e.payload, report=not args.no_report)
    _plan(entries, _parser(), out, args.manifest, allow_outside=args.allow_outside_out)
    done: dict[int, SurveyOutcome] = {}
    if args.resume:
        for e in entries:
            o = finished_outcome(e)
            if o is not None:
                done[e.index] = o
    todo = [e for e in entries if e.index not in done]
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    where = f"the Dask cluster at {args.scheduler}" if args.scheduler else f"{workers} process(es)"
    print(f"usblcal batch: {args.manifest}: {len(entries)} survey(s) on {where}"
          + (f"; --resume: {len(done)} finished before (whole and current), {len(todo)} to run" if args.resume else ""))
    t0 = time.perf_counter()
    try:
        with interruptible(), bar(args, len(todo), "batch", "survey") as b:
            ran = run_batch(todo, run_survey, workers=workers, scheduler=args.scheduler, progress=b.update,
                            on_outcome=lambda o: done.__setitem__(o.index, o))
    except Interrupted as exc:
        _say_interrupted(entries, done, exc)
        raise
    done.update((o.index, o) for o in ran)
    outcomes = [done[e.index] for e in entries]
    dt = time.perf_counter() - t0
    print()
    _print_summary(outcomes)
    n = {s: sum(o.status == s for o in outcomes) for s in ("calibration", "not a calibration", "failed")}
    print(f"\n{n['calibration']} calibration(s), {n['not a calibration']} not a calibration, {n['failed']} failed, "
          f"in {dt:.1f} s ({len(todo) / dt if dt > 0 else float('inf'):.2f} surveys/s)")
    write_table(summary_table(outcomes, relative_to=out), out / SUMMARY)
    write_summary_figure(outcomes, out / FIGURE)
    print(f"wrote {out / SUMMARY}, {out / FIGURE}")
    code = batch_exit_status(outcomes)
    if code:
        print(f"exit status {code}: " + ("some survey(s) failed (their errors above and in the summary)" if n["failed"]
                                         else "some result(s) are not a calibration (their sanity errors above)"))
    return code
