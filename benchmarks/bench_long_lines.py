"""Reading a log with one line of many MB and no newline: time and peak memory against the
line's length, both engines side by side (issue 20: a 1 GB line used to take 121 s and 3.3 GB,
quadratic in its length; now the line is read past in linear time and memory stays bounded
by the chunk size).

    python benchmarks/bench_long_lines.py --mb 16 64 256

Each read runs in a fresh subprocess (its peak RSS is its own); the file has 1,000 GGA lines,
the long line, and 1,000 more.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
from usblcal.read.telegrams import ReadSettings, read_logs
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
d = read_logs(sys.argv[1], ReadSettings(layout="iso", policy="skip", engine=sys.argv[2]))
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"s": dt, "peak_mb": (peak - base) / 1024, "bad": d.summary.bad, "records": d.summary.records}))
"""


def write_log(path: Path, mb: int) -> None:
    import numpy as np

    from usblcal.read.telegrams import writer as w
    t = 1797237420.0 + np.arange(2000.0)
    s = w.prefix(w.gga(t, np.full(2000, 22.5), np.full(2000, 120.0), np.full(2000, 10.0), np.full(2000, 20.0)),
                 t, "iso")
    block = b"$GPGGA,0837,A B*,, 1.5,*7F " * 40000
    with open(path, "wb") as f:
        f.write(("\n".join(s[:1000]) + "\n").encode())
        left = mb << 20
        while left > 0:
            f.write(block[:left])
            left -= len(block)
        f.write(("\n" + "\n".join(s[1000:]) + "\n").encode())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mb", type=int, nargs="+", default=[16, 64, 256], help="lengths of the long line (MB)")
    ap.add_argument("--engines", nargs="+", default=["compiled", "numpy"])
    args = ap.parse_args()
    print(f"{'line MB':>8} " + " ".join(f"{e + ' s':>12} {e + ' s/GB':>14} {e + ' peak MB':>16}"
                                        for e in args.engines))
    times: dict[str, list[float]] = {e: [] for e in args.engines}
    with tempfile.TemporaryDirectory() as tmp:
        for mb in args.mb:
            p = Path(tmp) / f"long{mb}.log"
            write_log(p, mb)
            row = [f"{mb:>8}"]
            for e in args.engines:
                out = subprocess.run([sys.executable, "-c", CHILD, str(p), e], capture_output=True, text=True,
                                     check=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                assert r["bad"] == {"line_too_long": 1} and r["records"] == {"GGA": 2000}, r
                times[e].append(r["s"])
                row.append(f"{r['s']:>12.3f} {r['s'] / mb * 1024:>14.2f} {r['peak_mb']:>16.1f}")
            print(" ".join(row), flush=True)
            p.unlink()
    if len(args.mb) > 1:          # linear: the time grows at most about as the line (quadratic: its square)
        grow = max(args.mb) / min(args.mb)
        for e, ts in times.items():
            ratio = ts[args.mb.index(max(args.mb))] / ts[args.mb.index(min(args.mb))]
            print(f"{e}: the line {grow:g} x longer, the read {ratio:.2f} x slower (quadratic: {grow ** 2:g} x)")
            assert ratio < 2 * grow, f"{e}: not linear in the line's length"


if __name__ == "__main__":
    main()
