"""``usblcal study``: seeded Monte Carlo trials comparing the seed's estimator (roll from X,
Z, both) with the joint least squares: bias, SD, RMSE of each angle against the
Cramer-Rao bound, and the coverage of the reported 1-sigma (docs/monte-carlo.md)."""

from __future__ import annotations

import time
from dataclasses import replace

from .. import _check
from .._io import current_run_id
from ..design.study import VARIATIONS, markdown_table, other_table, run_study, summarize
from ._args import integer, output_text
from ._output import shown, write_json, write_text


def register(sub):
    p = sub.add_parser("study", help="Monte Carlo comparison of the seed's method and the least squares",
                       description=__doc__)
    p.add_argument("--variation", action="append", choices=sorted(VARIATIONS) + ["all"],
                   help="scenario set (repeatable; default: seed, the seed's sea trial; all: every set)")
    p.add_argument("--trials", type=integer(_check.Range(2, 10 ** 7)), default=200, help="trials per scenario (default 200)")
    p.add_argument("--workers", type=integer(_check.Range(1, 1024)), default=2,
                   help="processes (default 2; results do not depend on it)")
    p.add_argument("--seed", type=integer(_check.SEED), help="root seed of the trials (default 20130607, the docs' tables)")
    p.add_argument("--markdown", type=output_text, metavar="OUT", help="write the tables as Markdown ('-': standard output)")
    p.add_argument("--json", type=output_text, metavar="OUT",
                   help="write the table rows as JSON, one object per scenario ('-': standard output)")
    return p


def run(args) -> int:
    run_id = getattr(args, "run_id", None) or current_run_id()
    names = args.variation or ["seed"]
    if "all" in names:
        names = list(VARIATIONS)
    md, js = [], {}
    for name in names:
        for cfg in VARIATIONS[name]:
            if args.seed is not None:
                cfg = replace(cfg, seed=args.seed)
            t0 = time.perf_counter()
            res = run_study(cfg, args.trials, workers=args.workers)
            rows = summarize(res)
            dt = time.perf_counter() - t0
            title = f"{cfg.name} ({args.trials} trials, seed {cfg.seed}, {dt:.1f} s on {args.workers} process(es))"
            table = markdown_table(rows)
            extra = other_table(res)
            if extra:
                table += "\n\nOther parameters of the least squares:\n\n" + extra
            print(f"### {title}\n\n{table}\n")
            md.append(f"### {cfg.name}\n\n{table}\n")
            js[cfg.name] = {"variation": name, "trials": args.trials, "seed": cfg.seed, "rows": rows,
                            "other": {m: {k: [float(x) for x in v] for k, v in d.items()} for m, d in res.other.items()},
                            "run_id": run_id}
    if args.markdown:
        write_text(args.markdown, "\n".join(md) + (f"\n<!-- usblcal run id: {run_id} -->\n" if run_id else ""))
        print(f"wrote {shown(args.markdown)}")
    if args.json:
        write_json(args.json, _finite(js), stamp=False)     # keys are scenarios: each has its run_id
        print(f"wrote {shown(args.json)}")
    return 0


def _finite(obj):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and obj != obj or obj in (float("inf"), float("-inf")):
        return None
    return obj
