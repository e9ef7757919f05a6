"""Benchmark: usblcal's vectorised telegram reader against pynmea2, and peak memory on a large log.

Run on demand (not a test):

    /work/venv/bin/python benchmarks/bench_ingest.py [--lines 2000000] [--big-mb 1024] [--chunk-mb 8]

1. Writes a mixed log of ``--lines`` NMEA sentences (GGA and ZDA at 10 Hz, RMC and GST
   at 5 Hz, HDT and PASHR at 50 Hz, $PSIMSSB and $PSIMSNS at 1 Hz; valid checksums), then
   parses the same sentences with usblcal (given with an ISO logger stamp, as HDT has no
   time of its own; checksums validated, every field parsed, dated, timed) and with
   ``pynmea2.parse(line, check=True)`` (the bare sentences), in this one run, and prints
   sentences/s and the ratio.
2. In a fresh subprocess, reads a log of ``--big-mb`` MB in chunks and prints the peak
   resident memory above the process's baseline next to the size of the parsed arrays.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from usblcal.read.telegrams import ReadSettings, read_logs  # noqa: E402
from usblcal.read.telegrams import writer as w  # noqa: E402


def mixed_lines(n: int, t0: float = 1797206400.0 - 3600.0, seed: int = 1) -> list[str]:
    """The first n sentences of the mix below (132 per second), in time order."""
    rng = np.random.default_rng(seed)
    # per second: 10 GGA + 10 ZDA + 5 RMC + 5 GST + 50 HDT + 50 PASHR + 1 PSIMSSB + 1 PSIMSNS = 132
    secs = max(1, int(np.ceil(n / 132)))
    out: list[str] = []
    t10 = t0 + np.arange(secs * 10) / 10.0
    t50 = t0 + np.arange(secs * 50) / 50.0
    t1 = t0 + np.arange(secs) + 0.5
    lat = 22.5 + 1e-5 * rng.standard_normal(t10.size)
    lon = 120.0 + 1e-5 * rng.standard_normal(t10.size)
    gga = w.gga(t10, lat, lon, 10 + rng.standard_normal(t10.size), np.full(t10.size, 20.1))
    zda = w.zda(t10)
    ddmmyy = [f"{d[8:10]}{d[5:7]}{d[2:4]}" for d in (str(x) for x in
                                                    np.floor(t10[::2] / 86400).astype("datetime64[D]"))]
    rmc = [w.sentence(f"GPRMC,{ts},A,2230.00000000,N,12000.00000000,E,3.2,45.0,{dd},,,A")
           for ts, dd in zip(w.hhmmss(t10[::2]), ddmmyy)]
    gst = [w.sentence(f"GPGST,{ts},0.5,0.3,0.2,45.0,0.011,0.012,0.025") for ts in w.hhmmss(t10[::2])]
    hd = np.mod(45 + rng.standard_normal(t50.size), 360)
    hdt = w.hdt(hd)
    pas = w.pashr(t50, hd, rng.standard_normal(t50.size), 2 * rng.standard_normal(t50.size), 0.1 * rng.standard_normal(t50.size))
    ssb = w.psimssb(t1, "B01", 10 * rng.standard_normal(t1.size), 10 * rng.standard_normal(t1.size),
                    np.full(t1.size, 297.0))
    sns = w.psimsns(t1, "B01", np.full(t1.size, 45.0), np.zeros(t1.size), np.zeros(t1.size), np.zeros(t1.size))
    # interleave by time: 10 Hz block, 50 Hz block, 1 Hz block
    for s in range(secs):
        for k in range(10):
            i = 10 * s + k
            out.append(gga[i])
            out.append(zda[i])
            if k % 2 == 0:
                out.append(rmc[i // 2])
                out.append(gst[i // 2])
            for j in range(5):
                out.append(hdt[50 * s + 5 * k + j])
                out.append(pas[50 * s + 5 * k + j])
        out.append(ssb[s])
        out.append(sns[s])
    return out[:n]


def bench_speed(n: int, chunk_mb: float, repeat: int, engine: str) -> None:
    lines = mixed_lines(n)
    import pynmea2
    segments = [lines[i: i + 250_000] for i in range(0, len(lines), 250_000)]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "mixed.log"
        # our reader gets the lines with an ISO logger stamp (HDT carries no time of its own);
        # pynmea2 gets the bare sentences
        stamps = np.round(1797206400.0 - 3600.0 + np.arange(len(lines)) * (1 / 132.0), 3)
        p.write_text("\n".join(w.prefix(lines, stamps, "iso")) + "\n")
        size = p.stat().st_size
        settings = ReadSettings(layout="iso", policy="raise", chunk_bytes=int(chunk_mb * 2 ** 20), engine=engine)
        read_logs(p, settings)  # warm-up (imports, page cache)
        ours, theirs = [], [[] for _ in segments]
        # interleaved: each repeat times our whole read, then pynmea2 on the same lines in
        # segments; the best of the repeats is kept for each (for pynmea2, per segment), so a
        # passing slowdown of the machine does not decide the ratio
        for _ in range(repeat):
            t = time.perf_counter()
            data = read_logs(p, settings)
            ours.append(time.perf_counter() - t)
            for k, seg in enumerate(segments):
                t = time.perf_counter()
                for ln in seg:
                    pynmea2.parse(ln, check=True)
                theirs[k].append(time.perf_counter() - t)
    n_rec = sum(data.summary.records.values())
    assert data.summary.n_bad == 0 and n_rec == len(lines), (data.summary.format(), n_rec, len(lines))
    best_ours, best_theirs = min(ours), sum(min(t) for t in theirs)
    med_ours, med_theirs = float(np.median(ours)), sum(float(np.median(t)) for t in theirs)
    print(f"mixed log: {len(lines)} sentences, {size / 2 ** 20:.1f} MB, chunks of {chunk_mb:g} MB, engine {engine}, "
          f"best and median of {repeat} interleaved runs")
    print(f"  usblcal read_logs : best {best_ours:7.3f} s  {len(lines) / best_ours / 1e6:7.3f} M sentences/s   "
          f"median {med_ours:7.3f} s  (ISO logger prefix, checksums validated, all fields parsed, dated, timed)")
    print(f"  pynmea2.parse     : best {best_theirs:7.3f} s  {len(lines) / best_theirs / 1e6:7.3f} M sentences/s   "
          f"median {med_theirs:7.3f} s  (check=True)")
    print(f"  ratio             : best {best_theirs / best_ours:7.1f} x   median {med_theirs / med_ours:7.1f} x "
          f"(goal: 20 x)")


_CHILD = r"""
import resource, sys, time
sys.path.insert(0, {src!r})
from usblcal.read.telegrams import ReadSettings, read_logs
import numpy, polars, scipy  # baseline includes the libraries
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
d = read_logs({path!r}, ReadSettings(layout="iso", policy="raise", chunk_bytes={chunk}))
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
now = int(open("/proc/self/statm").read().split()[1]) * resource.getpagesize()
arrays = sum(df.estimated_size() for df in d.tables.values())
print(base * 1024, peak * 1024, arrays, sum(d.summary.records.values()), dt, now)
"""


def bench_memory(big_mb: float, chunk_mb: float) -> None:
    n_block = 132 * 1500                                   # 25 minutes of data per block
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "big.log"
        with open(p, "w") as f:
            k = 0
            while f.tell() < big_mb * 2 ** 20:                # consecutive blocks: time goes on
                t0 = 1797206400.0 - 3600.0 + 1500.0 * k
                lines = mixed_lines(n_block, t0=t0, seed=k)
                f.write("\n".join(w.prefix(lines, np.round(t0 + np.arange(len(lines)) / 132.0, 3), "iso")) + "\n")
                k += 1
        size = p.stat().st_size
        code = _CHILD.format(src=str(Path(__file__).resolve().parents[1] / "src"), path=str(p),
                             chunk=int(chunk_mb * 2 ** 20))
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        if proc.returncode:
            raise SystemExit(f"memory benchmark child failed:\n{proc.stderr[-2000:]}")
        out = proc.stdout.split()
    base, peak, arrays, nrec, dt, now = int(out[0]), int(out[1]), int(out[2]), int(out[3]), float(out[4]), int(out[5])
    print(f"large log: {size / 2 ** 20:.0f} MB, {nrec} records, read in {dt:.1f} s ({nrec / dt / 1e6:.2f} M/s), "
          f"chunks of {chunk_mb:g} MB")
    print(f"  parsed arrays     : {arrays / 2 ** 20:8.1f} MB")
    print(f"  peak RSS - base   : {(peak - base) / 2 ** 20:8.1f} MB  ({(peak - base) / arrays:.2f} x the parsed arrays; "
          f"goal < 2)")
    print(f"  RSS at the end    : {(now - base) / 2 ** 20:8.1f} MB above base (holds the arrays; a figure below the "
          f"arrays' size means the peak reading is not trustworthy)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=2_000_000)
    ap.add_argument("--big-mb", type=float, default=1024.0)
    ap.add_argument("--chunk-mb", type=float, default=8.0)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved runs of each reader (best and median shown)")
    ap.add_argument("--engine", default="auto", choices=["auto", "compiled", "numpy"])
    a = ap.parse_args()
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs")
    if a.lines > 0:
        bench_speed(a.lines, a.chunk_mb, a.repeat, a.engine)
    if a.big_mb > 0:
        bench_memory(a.big_mb, a.chunk_mb)


if __name__ == "__main__":
    main()
