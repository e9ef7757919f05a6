"""``usblcal study``: seeded Monte Carlo trials comparing the seed's estimator (roll from X,
Z, both) with the joint least squares: bias, SD, RMSE of each angle against the
Cramer-Rao bound, and the coverage of the reported 1-sigma (docs/monte-carlo.md)."""

from __future__ import annotations

import time
from dataclasses import replace

from .._io import write_json_atomic, write_text_atomic
from ..design.study import VARIATIONS, markdown_table, other_table, run_study, summarize


def register(sub):
    p = sub.add_parser("study", help="Monte Carlo comparison of the seed's method and the least squares",
                       description=__doc__)
    p.add_argument("--variation", action="append", choices=sorted(VARIATIONS) + ["all"],
                   help="scenario set (repeatable; default: seed, the seed's sea trial; all: every set)")
    p.add_argument("--trials", type=int, default=200, help="trials per scenario (default 200)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2; results do not depend on it)")
    p.add_argument("--seed", type=int, help="root seed of the trials (default 20130607, the docs' tables)")
    p.add_argument("--markdown", metavar="OUT", help="write the tables as Markdown")
    p.add_argument("--json", metavar="OUT", help="write the table rows as JSON")
    return p


def run(args) -> int:
    if args.trials < 2:
        from . import UsageError
        raise UsageError("--trials must be at least 2")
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
                            "other": {m: {k: [float(x) for x in v] for k, v in d.items()} for m, d in res.other.items()}}
    if args.markdown:
        write_text_atomic(args.markdown, "\n".join(md))
        print(f"wrote {args.markdown}")
    if args.json:
        write_json_atomic(args.json, _finite(js))
        print(f"wrote {args.json}")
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
