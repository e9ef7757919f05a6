"""Benchmark: peak memory and error-message size of read_survey on a ~200 MB corrupt CSV.

Run on demand (not a test):

    python benchmarks/bench_corrupt_table.py [--mb 200] [--kinds cr,text,ragged,empty,range,binary]
                                             [--before REV]

Writes one survey table of about ``--mb`` MB per kind of corruption into a temporary
folder, then reads each in a fresh subprocess (``read_survey``, as ``usblcal calibrate``
does) and prints, per kind: the peak resident memory of that subprocess (its
``ru_maxrss``), the length of the error message, the wall time and the message's first
200 characters. A good table of the same size is read too, for scale.

Kinds: ``cr`` every line ended by CR alone (the whole file is one header line);
``text`` every x is ``abc``; ``ragged`` every other row has one field too many;
``empty`` every z is empty; ``range`` every x is 1e300; ``binary`` random bytes after a
good header; ``quote`` one stray quote in the first row, so every later line joins one record.

``--before REV`` also measures the package as it was at git revision REV (exported with
``git archive`` to a temporary folder) and prints both figures side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("cr", "text", "ragged", "empty", "range", "binary", "quote")
HEADER = "time,line,easting,northing,height,heading,pitch,roll,x,y,z"

_CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[1])
from usblcal.read.survey import read_survey
t0 = time.perf_counter()
try:
    s = read_survey(sys.argv[2])
    msg, ok = "", True
except Exception as exc:
    msg, ok = f"{type(exc).__name__}: {exc}", False
dt = time.perf_counter() - t0
print(json.dumps(dict(ok=ok, msg_chars=len(msg), head=msg[:200], seconds=dt,
                      peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def good_rows(n: int, seed: int = 0) -> list[str]:
    """n plausible rows of one line 'L1' running north."""
    rng = np.random.default_rng(seed)
    t = 1.27e9 + np.arange(n) * 0.5
    e = 163780.0 + rng.normal(0, 2, n)
    nn = 2489000.0 + np.arange(n) * 0.001
    cols = [t, e, nn, rng.normal(3, 0.3, n), rng.normal(0, 2, n), rng.normal(0, 1, n), rng.normal(0, 1, n),
            rng.normal(0, 50, n), rng.normal(0, 200, n), rng.normal(-300, 5, n)]
    txt = [np.char.mod("%.6f", c) for c in cols]
    return [",".join((txt[0][i], "L1", *(c[i] for c in txt[1:]))) for i in range(n)]


def write_kinds(folder: Path, mb: float, kinds) -> dict[str, Path]:
    row_bytes = 120
    n = int(mb * 1e6 / row_bytes)
    block = good_rows(min(n, 200_000))
    reps = -(-n // len(block))
    out = {}

    def emit(name, rows_fn, eol="\n"):
        p = folder / f"{name}.csv"
        with open(p, "w", newline="") as f:
            f.write(HEADER + eol)
            for k in range(reps):   # one line label per block, so times increase within each line
                f.write(eol.join(r.replace(",L1,", f",L{k + 1},", 1) for r in rows_fn(block, k)) + eol)
        out[name] = p

    def set_col(rows, col, value):
        return [",".join(v if j != col else value for j, v in enumerate(r.split(","))) for r in rows]

    emit("good", lambda b, k: b)
    if "cr" in kinds:
        emit("cr", lambda b, k: b, eol="\r")
    if "text" in kinds:
        bad = set_col(block, 8, "abc")
        emit("text", lambda b, k: bad)
    if "ragged" in kinds:
        bad = [r + ",1" if i % 2 else r for i, r in enumerate(block)]
        emit("ragged", lambda b, k: bad)
    if "empty" in kinds:
        bad = set_col(block, 10, "")
        emit("empty", lambda b, k: bad)
    if "range" in kinds:
        bad = set_col(block, 8, "1e300")
        emit("range", lambda b, k: bad)
    if "quote" in kinds:
        first = [block[0].replace(",L1,", ',"L1,', 1), *block[1:]]
        emit("quote", lambda b, k: first if k == 0 else b)
    if "binary" in kinds:
        p = folder / "binary.csv"
        rng = np.random.default_rng(1)
        with open(p, "wb") as f:
            f.write((HEADER + "\n").encode())
            for _ in range(max(1, int(mb))):
                f.write(rng.integers(0, 256, 1_000_000, dtype=np.uint8).tobytes())
        out["binary"] = p
    return out


def measure(src: Path, table: Path) -> dict:
    r = subprocess.run([sys.executable, "-c", _CHILD, str(src), str(table)], capture_output=True, text=True)
    if r.returncode != 0:
        return dict(ok=False, msg_chars=-1, head=f"child failed: {r.stderr.strip()[-300:]}", seconds=float("nan"),
                    peak_mb=float("nan"))
    return json.loads(r.stdout.strip().splitlines()[-1])


def export_rev(rev: str, folder: Path) -> Path:
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src/usblcal"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(folder)], input=arch.stdout, check=True)
    return folder / "src"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=200.0)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--before", metavar="REV", help="also measure the package at this git revision")
    a = ap.parse_args()
    kinds = [k for k in a.kinds.split(",") if k]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tables = write_kinds(tmp, a.mb, kinds)
        builds = {"now": ROOT / "src"}
        if a.before:
            (tmp / "before").mkdir()
            builds = {f"before ({a.before})": export_rev(a.before, tmp / "before"), **builds}
        print(f"{'kind':8s} {'size MB':>8s}  " + "  ".join(f"{b:>34s}" for b in builds))
        print(f"{'':8s} {'':8s}  " + "  ".join(f"{'peak MB':>10s} {'msg chars':>12s} {'s':>10s}" for _ in builds))
        heads = []
        for kind, path in tables.items():
            res = {b: measure(src, path) for b, src in builds.items()}
            size = os.path.getsize(path) / 1e6
            print(f"{kind:8s} {size:8.1f}  " + "  ".join(
                f"{r['peak_mb']:10.0f} {r['msg_chars']:12d} {r['seconds']:10.2f}" for r in res.values()))
            heads += [(kind, b, r["head"]) for b, r in res.items()]
        print()
        for kind, b, head in heads:
            print(f"{kind} [{b}]: {head!r}")


if __name__ == "__main__":
    main()
