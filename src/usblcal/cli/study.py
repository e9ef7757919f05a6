"""``usblcal study``: seeded Monte Carlo trials comparing the line method (roll from X,
Z, both) with the joint least squares: bias, SD, RMSE of each angle against the
Cramer-Rao bound, and the coverage of the reported 1-sigma (docs/monte-carlo.md).
``usblcal study --systematic [NAME[=SIZE] ...]``: each systematic error in turn on the
planned pattern, the bias of each method without and with the matching unknown solved.

SIGINT or SIGTERM stops every worker process (``usblcal._parallel``), says which scenarios
finished and how many trials of the running one, writes nothing (--markdown and --json
are written whole at the end, or not at all) and ends the command as killed by the signal."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

from .. import _check
from .._io import current_run_id
from ..design.study import VARIATIONS
from ..design.systematic import SYSTEMATIC_ERRORS
from ..simulate.names import OLD_NAMES
from ._args import add_engine_args, integer, line_extent, number, output_text
from ._commands import add_command
from ._errors import UsageError
from ._output import shown, write_json, write_text
from ._progress import bar
from ._renamed import renamed_value


def register(sub):
    p = add_command(sub, __name__, description=__doc__)
    p.add_argument("--variation", action="append", choices=sorted(VARIATIONS) + ["all"],
                   type=renamed_value("--variation", OLD_NAMES),
                   help="scenario set (repeatable; default: chen2013, the Chen 2013 sea trial; all: every set)")
    p.add_argument("--trials", type=integer(_check.Range(2, 10 ** 7)), default=200,
                   help="trials per scenario (default 200)")
    add_engine_args(p, workers_help="local processes (default 2; the results do not depend on it)")
    p.add_argument("--seed", type=integer(_check.SEED),
                   help="root seed of the trials (default 20130607, the docs' tables)")
    p.add_argument("--markdown", type=output_text, metavar="OUT",
                   help="write the tables as Markdown ('-': standard output)")
    p.add_argument("--json", type=output_text, metavar="OUT",
                   help="write the table rows as JSON, one object per scenario ('-': standard output)")
    g = p.add_argument_group("systematic errors (--systematic; docs/monte-carlo.md)")
    g.add_argument("--systematic", nargs="*", metavar="NAME[=SIZE]",
                   help="simulate the planned pattern with each systematic error in turn (alone: all at their default "
                        "sizes; names: " + ", ".join(f"{e.name} ({e.size:g}{' ' + e.unit if e.unit else ''})"
                                                     for e in SYSTEMATIC_ERRORS.values()) + ")")
    g.add_argument("--pattern", action="append", metavar="SPEC", type=renamed_value("--pattern", OLD_NAMES),
                   help="with --systematic: the planned pattern, as usblcal plan takes it (repeatable; default "
                        "chen2013)")
    g.add_argument("--depth", type=number(_check.DEPTH_M), metavar="M",
                   help="with --systematic: transponder depth (m, default 297.09; the pattern scales with it)")
    g.add_argument("--line-extent", type=line_extent, metavar="START,END",
                   help="with --systematic: run every line from START to END m along its course from the closest "
                        "approach (e.g. -400,800: unbalanced lines)")
    return p


def _run_systematic(args, run_id) -> int:
    from ..design.plan import CHEN2013_DEPTH_M, plan_scenario
    from ..design.systematic import SystematicConfig, parse_systematic, run_systematic, systematic_table
    from ..simulate.survey import LinePlan
    if args.variation:
        raise UsageError("--systematic and --variation are separate studies: give one of them")
    try:
        errors = parse_systematic(args.systematic)
        patterns = args.pattern or ["chen2013"]
        sc = plan_scenario(patterns, args.depth if args.depth is not None else CHEN2013_DEPTH_M)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.line_extent:
        sc.lines = [replace(ln, start_m=args.line_extent[0], end_m=args.line_extent[1]) if isinstance(ln, LinePlan)
                    else ln for ln in sc.lines]
    cfg = SystematicConfig(scenario=sc, errors=errors, **({"seed": args.seed} if args.seed is not None else {}))
    t0 = time.perf_counter()
    with _stopped_says("study --systematic", args.trials * len(cfg.errors), []) as count, \
            bar(args, args.trials * len(cfg.errors), "study --systematic", "trial") as b:
        res = run_systematic(cfg, args.trials, workers=args.workers, scheduler=args.scheduler,
                             progress=_counting(b.update, count))
    dt = time.perf_counter() - t0
    where = " + ".join(patterns) + f" at {-sc.transponder_n[2]:g} m" + (
        f", lines {args.line_extent[0]:+g} to {args.line_extent[1]:+g} m" if args.line_extent else "")
    title = (f"Systematic errors: {where} ({args.trials} trials, seed {cfg.seed}, {dt:.1f} s on {_engine(args)}); "
             f"bias = mean error (deg) +- its standard error; flagged: the least squares' chi-square "
             f"test of its variance factor at p < 0.001")
    table = systematic_table(res)
    print(f"### {title}\n\n{table}\n")
    if args.markdown:
        write_text(args.markdown,
                   f"### {title}\n\n{table}\n" + (f"\n<!-- usblcal run id: {run_id} -->\n" if run_id else ""))
        print(f"wrote {shown(args.markdown)}")
    if args.json:
        write_json(args.json, _finite({"patterns": patterns, "depth_m": -float(sc.transponder_n[2]),
                                       "line_extent_m": list(args.line_extent) if args.line_extent else None,
                                       "trials": args.trials, "seed": cfg.seed, "rows": res.rows(), "run_id": run_id}),
                   stamp=False)
        print(f"wrote {shown(args.json)}")
    return 0


def run(args) -> int:
    from ..design.study import markdown_table, other_table, run_study, summarize
    if args.workers is None:
        args.workers = 2
    run_id = getattr(args, "run_id", None) or current_run_id()
    if args.systematic is not None:
        return _run_systematic(args, run_id)
    given = [opt for opt, v in (("--pattern", args.pattern), ("--depth", args.depth),
                                ("--line-extent", args.line_extent))
             if v is not None]
    if given:
        raise UsageError(f"{', '.join(given)}: only with --systematic")
    names = args.variation or ["chen2013"]
    if "all" in names:
        names = list(VARIATIONS)
    md, js = [], {}
    finished: list[str] = []
    for name in names:
        for cfg in VARIATIONS[name]:
            if args.seed is not None:
                cfg = replace(cfg, seed=args.seed)
            t0 = time.perf_counter()
            with _stopped_says(f"scenario {cfg.name}", args.trials, finished) as count, \
                    bar(args, args.trials, f"study: {cfg.name}", "trial") as b:
                res = run_study(cfg, args.trials, workers=args.workers, scheduler=args.scheduler,
                                progress=_counting(b.update, count))
            finished.append(cfg.name)
            rows = summarize(res)
            dt = time.perf_counter() - t0
            title = f"{cfg.name} ({args.trials} trials, seed {cfg.seed}, {dt:.1f} s on {_engine(args)})"
            table = markdown_table(rows)
            extra = other_table(res)
            if extra:
                table += "\n\nOther parameters of the least squares:\n\n" + extra
            print(f"### {title}\n\n{table}\n")
            md.append(f"### {cfg.name}\n\n{table}\n")
            js[cfg.name] = {"variation": name, "trials": args.trials, "seed": cfg.seed, "rows": rows,
                            "other": {m: {k: [float(x) for x in v] for k, v in d.items()}
                                      for m, d in res.other.items()},
                            "run_id": run_id}
    if args.markdown:
        write_text(args.markdown, "\n".join(md) + (f"\n<!-- usblcal run id: {run_id} -->\n" if run_id else ""))
        print(f"wrote {shown(args.markdown)}")
    if args.json:
        write_json(args.json, _finite(js), stamp=False)     # keys are scenarios: each has its run_id
        print(f"wrote {shown(args.json)}")
    return 0


def _counting(update, count: list[int]):
    """A progress callback that also counts the trials done in ``count[0]``."""
    def progress(n: int) -> None:
        count[0] += n
        update(n)
    return progress


@contextmanager
def _stopped_says(what: str, total: int, finished: list[str]) -> Iterator[list[int]]:
    """Run the trials interruptibly (``cli._signals``): on SIGINT or SIGTERM the workers are
    stopped and standard error says what finished; yields the trials' counter."""
    from ._signals import Interrupted, interruptible
    count = [0]
    try:
        with interruptible():
            yield count
    except Interrupted as exc:
        done = f"scenario(s) finished: {', '.join(finished)}; " if finished else ""
        print(f"usblcal study: interrupted by {exc.name}: every worker process stopped; {done}{what}: {count[0]} of "
              f"{total} trial(s) done; nothing written (the tables are written whole at the end)",
              file=sys.stderr, flush=True)
        raise


def _engine(args) -> str:
    """Where the trials ran, for the titles."""
    return f"the Dask cluster at {args.scheduler}" if args.scheduler else f"{args.workers} process(es)"


def _finite(obj):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and obj != obj or obj in (float("inf"), float("-inf")):
        return None
    return obj
