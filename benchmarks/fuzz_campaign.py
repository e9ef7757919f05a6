"""Fuzz campaign: mutated inputs through the real commands, classified against issue 20's goal.

Run on demand (not a test; ``tests/test_reliability_fuzz.py`` runs a small seeded one):

    python benchmarks/fuzz_campaign.py [--seed 0] [--tables 100000] [--parquet 10000]
        [--logs 1000] [--results 1000] [--workers 2] [--keep DIR] [--memory-mib 4096]
        [--time-limit 30] [--only FAMILY:INDEX]

Valid inputs are made once by the project's own simulator (``usblcal simulate`` for the
survey table as CSV and Parquet, ``usblcal calibrate --json`` for a result,
``tests/ingest_sim.simulate_logs`` for raw telegram logs). Each case mutates one of them
(a seeded ``numpy.random.Generator`` of ``[seed, family, index]``, so one case is
reproduced by its index alone) and runs one real command in-process
(``usblcal.cli.main(argv)``, SystemExit caught) in a worker process with an address-space
limit (``RLIMIT_AS``) and a time limit. Each run is classified (docs/reliability.md):

- ``exit-code``: an exit status outside the command's documented set;
- ``traceback``: an exception out of ``main`` (the console script prints a traceback) or
  a traceback in what it printed;
- ``abort``: the worker died (a signal, an abort of native code);
- ``timeout``: over the time limit;
- ``memory``: ``MemoryError``, an allocation failure of native code under the limit, or a
  refusal whose message is one;
- ``written-on-refusal``: exit status 2 and an output (or any new file) exists;
- ``leftover-temporary``: a ``.NAME.PID.N.part`` file left after the run;
- ``input-modified``: an input file's bytes changed;
- ``silent-refusal``: exit status 2 with nothing on standard error.

It prints the cases, the counts per outcome, per failure class and per family, the
throughput and the first reproducers per class (saved under ``--keep DIR``: the inputs, the
command line in ``argv.txt`` and what it printed).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import multiprocessing as mp
import os
import re
import resource
import shlex
import shutil
import signal
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: The exit statuses each command documents (docs/verify.md, docs/batch.md, README):
#: 0 done, 1 ``verify`` found a failing check, 2 bad input or usage (nothing written),
#: 3 computed but not a calibration (``calibrate``, ``export``).
DOCUMENTED_EXITS = {
    "calibrate": frozenset({0, 2, 3}),
    "export": frozenset({0, 2, 3}),
    "verify": frozenset({0, 1, 2}),
    "apply": frozenset({0, 2}),
    "report": frozenset({0, 2}),
    "ingest": frozenset({0, 2}),
}
REFUSAL = 2
FAMILIES = ("tables", "parquet", "logs", "results")
FAILURES = ("exit-code", "traceback", "abort", "timeout", "memory", "written-on-refusal",
            "leftover-temporary", "input-modified", "silent-refusal")
MIB = 1 << 20
#: the largest input a mutation makes (a table's repeated rows stop there): a case is sent through a pipe
MAX_CASE_BYTES = 64 * MIB
#: FAMILY:INDEX: the worker aborts on that case (tests/test_reliability_fuzz.py checks aborts are caught)
SELFTEST_ABORT = "USBLCAL_FUZZ_ABORT_ON"
OUT_OF_MEMORY = re.compile(r"memory allocation|Unable to allocate|out of memory|MemoryError|bad_alloc")
PART = re.compile(r"^\..+\.\d+(\.\d+)?\.part$")
NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
EXTREMES = [b"nan", b"NaN", b"inf", b"-inf", b"+Infinity", b"1e308", b"-1e308", b"1e309", b"-0", b"-0.0",
            b"99999999999999999999999999", b"-9223372036854775809", b"18446744073709551616", b"1e-320",
            b"0x1p3", b"1_000", b"", b" ", b"1,5", b"\xd9\xa1\xd9\xa2", b"1e", b"--1", b"."]


# ----------------------------------------------------------------------------- cases

@dataclass
class Case:
    """One mutated input and the command run on it.

    ``files``: input name -> bytes, written in the case's folder; ``argv``: the command line
    with ``{d}`` for that folder; ``outputs``: the output names the command may write."""
    family: str
    index: int
    mutation: str
    files: dict[str, bytes]
    argv: list[str]
    outputs: list[str]

    @property
    def command(self) -> str:
        return self.argv[0]

    def argv_in(self, d: Path) -> list[str]:
        return [a.replace("{d}", str(d)) for a in self.argv]


@dataclass
class Base:
    """The valid inputs every case starts from (made by the simulator) and their settings."""
    csv: bytes
    parquet: bytes
    result: bytes
    logs: dict[str, bytes]
    tp: str                 # --transponder=E,N,U
    la: str                 # --lever-arm=X,Y,Z
    frame: object = None    # the survey as a polars DataFrame (Parquet mutations)


def _lines(b: bytes) -> list[bytes]:
    return b.split(b"\n")


def _numeric_spans(b: bytes, rng: np.random.Generator, k: int) -> list[tuple[int, int]]:
    spans = [m.span() for m in NUMBER.finditer(b, max(0, int(rng.integers(0, max(len(b) - 4000, 1)))))]
    if not spans:
        return []
    pick = rng.choice(len(spans[:2000]), size=min(k, len(spans[:2000])), replace=False)
    return sorted((spans[int(i)] for i in pick), reverse=True)


def _text_mutations(rng: np.random.Generator, b: bytes, *, table: bool) -> tuple[str, bytes]:
    """One text-level mutation of ``b`` (a CSV table or a raw log); its name and the result."""
    ops = ["byte-flip", "delete-lines", "duplicate-lines", "swap-fields", "extreme-number", "encoding",
           "truncate", "quote", "long-line", "shuffle-lines"]
    if table:
        ops += ["duplicate-column", "missing-column", "rename-column", "huge-rows", "header-only", "empty"]
    op = str(rng.choice(ops))
    lines = _lines(b)
    n = len(lines)
    if op == "byte-flip":
        a = bytearray(b)
        for _ in range(int(rng.integers(1, 9))):
            a[int(rng.integers(0, len(a)))] ^= int(rng.integers(1, 256))
        return op, bytes(a)
    if op == "delete-lines":
        keep = rng.random(n) > rng.choice([0.01, 0.2, 0.9])
        if rng.random() < 0.2:
            keep[0] = False                                  # the header too
        return op, b"\n".join(ln for ln, k in zip(lines, keep) if k)
    if op == "duplicate-lines":
        at = rng.integers(0, n, size=int(rng.integers(1, 20)))
        out = list(lines)
        for j in sorted(at.tolist(), reverse=True):
            out.insert(j, lines[j])
        return op, b"\n".join(out)
    if op == "shuffle-lines":
        body = lines[1:] if table else lines
        j = int(rng.integers(0, max(len(body) - 50, 1)))
        seg = body[j:j + 50]
        rng.shuffle(seg)
        body[j:j + 50] = seg
        return op, b"\n".join(([lines[0]] if table else []) + body)
    if op == "swap-fields":
        out = list(lines)
        for i in rng.integers(0, n, size=int(rng.integers(1, 10))).tolist():
            f = out[i].split(b",")
            if len(f) > 1:
                a_, b_ = rng.choice(len(f), 2, replace=False)
                f[a_], f[b_] = f[b_], f[a_]
                out[i] = b",".join(f)
        return op, b"\n".join(out)
    if op == "extreme-number":
        v = EXTREMES[int(rng.integers(0, len(EXTREMES)))]
        text = b
        for s, e in _numeric_spans(b, rng, int(rng.integers(1, 6))):
            text = text[:s] + v + text[e:]
        return f"{op}({v.decode('latin-1')!r})", text
    if op == "encoding":
        kind = str(rng.choice(["bom", "utf-16", "utf-16-le", "cp1252", "nul", "crcrlf", "bare-cr", "latin1-name"]))
        if kind == "bom":
            return f"{op}:{kind}", b"\xef\xbb\xbf" + b
        if kind in ("utf-16", "utf-16-le"):
            return f"{op}:{kind}", b.decode("latin-1").encode(kind)
        if kind == "cp1252":
            return f"{op}:{kind}", b.replace(b"e", "\u00e9".encode("cp1252"), 3)
        if kind == "nul":
            a = bytearray(b)
            for _ in range(int(rng.integers(1, 5))):
                a.insert(int(rng.integers(0, len(a))), 0)
            return f"{op}:{kind}", bytes(a)
        if kind == "crcrlf":
            return f"{op}:{kind}", b.replace(b"\n", b"\r\r\n")
        if kind == "bare-cr":
            return f"{op}:{kind}", b.replace(b"\n", b"\r")
        return f"{op}:{kind}", b.replace(b",", b"\xa0,", 1)
    if op == "truncate":
        return op, b[:int(rng.integers(0, len(b)))]
    if op == "quote":
        a = bytearray(b)
        for _ in range(int(rng.integers(1, 4))):
            a[int(rng.integers(0, len(a))):0] = bytes(rng.choice([b'"', b'""', b'"\n', b"'", b'"a,b"']))
        return op, bytes(a)
    if op == "long-line":
        size = int(rng.choice([10_000, 1_000_000, 20_000_000]))
        i = int(rng.integers(0, n))
        filler = bytes(rng.choice([b"9", b",", b"x", b"1.5,"])) * (size // 4)
        return f"{op}({size})", b"\n".join(lines[:i] + [lines[i] + filler] + lines[i + 1:])
    header, body = lines[0].split(b","), lines[1:]
    rows = [r.split(b",") for r in body]
    c = int(rng.integers(0, len(header)))
    if op == "duplicate-column":
        return op, b"\n".join(b",".join(r + [r[c]]) if len(r) > c else b",".join(r) for r in [header] + rows)
    if op == "missing-column":
        return op, b"\n".join(b",".join(r[:c] + r[c + 1:]) for r in [header] + rows)
    if op == "rename-column":
        header[c] = bytes(rng.choice([header[c].upper(), header[c] + b" ", b"", header[(c + 1) % len(header)]]))
        return op, b"\n".join([b",".join(header)] + body)
    if op == "huge-rows":
        k = int(rng.choice([20, 200, 1000]))
        k = max(1, min(k, MAX_CASE_BYTES // max(len(b), 1)))        # chained, they multiply: capped
        return f"{op}(x{k})", b"\n".join([lines[0]] + [ln for ln in body if ln] * k)
    if op == "header-only":
        return op, lines[0] + b"\n"
    return op, b""                                           # empty


def _mutate_text(rng: np.random.Generator, b: bytes, *, table: bool) -> tuple[str, bytes]:
    names = []
    for _ in range(int(rng.choice([1, 1, 2, 3]))):
        name, b = _text_mutations(rng, b, table=table)
        names.append(name)
        if not b:
            break
    return "+".join(names), b


def _mutate_parquet(rng: np.random.Generator, base: Base) -> tuple[str, bytes]:
    import polars as pl
    raw = base.parquet
    op = str(rng.choice(["byte-flip", "footer-flip", "magic", "truncate", "drop-column", "cast-column",
                         "extreme-values", "nulls", "empty-frame", "huge-rows", "nested-column", "extra-column",
                         "unsorted", "rename-column", "int-overflow", "categorical"]))
    if op in ("byte-flip", "footer-flip", "magic", "truncate"):
        a = bytearray(raw)
        if op == "byte-flip":
            for _ in range(int(rng.integers(1, 9))):
                a[int(rng.integers(0, len(a)))] ^= int(rng.integers(1, 256))
        elif op == "footer-flip":
            flen = int.from_bytes(raw[-8:-4], "little")
            lo = max(len(a) - 8 - flen, 0)
            for _ in range(int(rng.integers(1, 4))):
                a[int(rng.integers(lo, len(a)))] = int(rng.integers(0, 256))
        elif op == "magic":
            a[-4:] = [b"PAR0", b"\x00\x00\x00\x00", b"1RAP"][int(rng.integers(0, 3))]
        else:
            a = a[:int(rng.integers(0, len(a)))]
        return op, bytes(a)
    df: pl.DataFrame = base.frame  # type: ignore[assignment]
    cols = df.columns
    c = cols[int(rng.integers(0, len(cols)))]
    if op == "drop-column":
        df = df.drop(c)
    elif op == "cast-column":
        df = df.with_columns(df[c].cast(pl.Utf8) if rng.random() < 0.5 else (df[c] != df[c]).alias(c))
    elif op == "extreme-values":
        v = float(rng.choice([np.nan, np.inf, -np.inf, 1e308, -0.0, 1e-320]))
        idx = rng.integers(0, df.height, size=int(rng.integers(1, 20)))
        s = df[c]
        if s.dtype.is_numeric():
            arr = s.cast(pl.Float64).to_numpy().copy()
            arr[idx] = v
            df = df.with_columns(pl.Series(c, arr))
        op = f"{op}({v}:{c})"
    elif op == "nulls":
        mask = rng.random(df.height) < rng.choice([0.01, 0.5, 1.0])
        df = df.with_columns(pl.when(pl.Series(mask)).then(None).otherwise(pl.col(c)).alias(c))
    elif op == "empty-frame":
        df = df.head(0)
    elif op == "huge-rows":
        k = int(rng.choice([50, 500]))
        df = pl.concat([df] * k)
        op = f"{op}(x{k})"
    elif op == "nested-column":
        df = df.with_columns(pl.concat_list([pl.col(c), pl.col(c)]).alias(c) if rng.random() < 0.5
                             else pl.struct([pl.col(c)]).alias(c))
    elif op == "extra-column":
        df = df.with_columns(pl.lit("x" * int(rng.choice([1, 100_000]))).alias(str(rng.choice(["extra", c + "_"]))))
    elif op == "unsorted":
        df = df.sample(fraction=1.0, shuffle=True, seed=int(rng.integers(0, 2**31)))
    elif op == "rename-column":
        other = cols[(cols.index(c) + 1) % len(cols)]
        df = df.rename({c: str(rng.choice([c.upper(), c + " ", other + "_2"]))})
    elif op == "int-overflow":
        df = df.with_columns(pl.lit(int(rng.choice([2**63 - 1, -(2**63)]))).cast(pl.Int64).alias(c))
    else:
        df = df.with_columns(df[c].cast(pl.Utf8).cast(pl.Categorical))
    buf = io.BytesIO()
    df.write_parquet(buf, statistics=bool(rng.random() < 0.5))
    return f"{op}:{c}", buf.getvalue()


def _json_paths(obj, path=()) -> Iterator[tuple]:
    yield path
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _json_paths(v, path + (k,))
    elif isinstance(obj, list) and len(obj) <= 12:
        for i, v in enumerate(obj):
            yield from _json_paths(v, path + (i,))


def _set(obj, path, value):
    if not path:
        return value
    parent = obj
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    return obj


def _mutate_result(rng: np.random.Generator, base: Base) -> tuple[str, bytes]:
    raw = base.result
    op = str(rng.choice(["type", "type", "delete-key", "extra-key", "non-finite", "non-finite", "covariance",
                         "nesting", "top-level", "text", "duplicate-key"]))
    if op == "text":
        name, b = _text_mutations(rng, raw, table=False)
        return f"text:{name}", b
    obj = json.loads(raw)
    paths = [p for p in _json_paths(obj) if p]
    p = paths[int(rng.integers(0, len(paths)))]
    where = "/".join(map(str, p))
    if op == "type":
        kinds: list[object] = [None, True, "1.0", "", [], {}, [1, 2], {"a": 1}, 10**30, -1, 0, "nan", "\x1b[31m"]
        v = kinds[int(rng.integers(0, len(kinds)))]
        obj = _set(obj, p, v)
        op = f"type({where}={v!r})"
    elif op == "delete-key":
        parent = obj
        for k in p[:-1]:
            parent = parent[k]
        del parent[p[-1]]
        op = f"delete-key({where})"
    elif op == "extra-key":
        parent = obj
        for k in p[:-1]:
            parent = parent[k]
        if isinstance(parent, dict):
            parent["unexpected"] = [1, {"b": None}]
        op = f"extra-key({where})"
    elif op == "non-finite":
        nums = [q for q in paths if isinstance(_get(obj, q), (int, float)) and not isinstance(_get(obj, q), bool)]
        if nums:
            q = nums[int(rng.integers(0, len(nums)))]
            x = float(rng.choice([np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324]))
            obj = _set(obj, q, x)
            op = f"non-finite({'/'.join(map(str, q))}={x})"
    elif op == "covariance":
        covs = [q for q in paths if "cov" in str(q[-1]).lower()]
        q = covs[int(rng.integers(0, len(covs)))] if covs else ("covariance",)
        shapes: list[object] = [[[1.0, 2.0, 3.0], [1.0, 2.0]], [1.0, 2.0], [], [[1.0] * 3] * 2,
                                [[-1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]], [[1.0] * 40] * 40,
                                [[float("nan")] * 3] * 3, [[1e308] * 3] * 3, "[[1,0],[0,1]]"]
        val = shapes[int(rng.integers(0, len(shapes)))]
        obj = _set(obj, q, val)
        op = f"covariance({'/'.join(map(str, q))}={json.dumps(val)[:40]})"
    elif op == "nesting":
        depth = int(rng.choice([50, 2000, 200_000]))
        text = json.dumps(obj)
        key = json.dumps(str(p[-1])) + ": "
        i = text.find(key)
        if i >= 0:
            j = i + len(key)
            nested = "[" * depth + "1" + "]" * depth
            # replace the value's first character with the nested list (the value stays, after it, as junk
            # only when it was not a number: the text is then invalid, which is a mutation too)
            return f"nesting({where},{depth})", (text[:j] + nested + ", \"_x\": " + text[j:]).encode()
        op = "nesting(none)"
    elif op == "top-level":
        obj = [obj, 1, "x", None, 3.5][int(rng.integers(0, 5))]
        op = f"top-level({type(obj).__name__})"
    else:
        text = json.dumps(obj)
        return "duplicate-key", text.replace("{", '{"method": [1], ', 1).encode()
    return op, json.dumps(obj, allow_nan=True).encode()


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


TABLE_COMMANDS = ("calibrate", "calibrate-lsq", "apply", "verify")
RESULT_COMMANDS = ("report", "export", "apply", "verify")


def _table_argv(cmd: str, name: str, base: Base) -> tuple[list[str], list[str], dict[str, bytes]]:
    t = "{d}/" + name
    if cmd == "calibrate":
        return ["calibrate", t, base.tp, base.la, "--json", "{d}/out/r.json"], ["out/r.json"], {}
    if cmd == "calibrate-lsq":
        return ["calibrate", t, base.tp, base.la, "--method", "lsq", "--json", "{d}/out/r.json"], ["out/r.json"], {}
    if cmd == "apply":
        return (["apply", t, base.la, "--calibration", "{d}/r.json", "--out", "{d}/out/a.csv"], ["out/a.csv"],
                {"r.json": base.result})
    return (["verify", t, "--calibration", "{d}/r.json", "--json", "{d}/out/v.json"], ["out/v.json"],
            {"r.json": base.result})


def _result_argv(cmd: str, base: Base) -> tuple[list[str], list[str], dict[str, bytes]]:
    if cmd == "report":
        return ["report", "{d}/r.json", "--out", "{d}/out/r.html"], ["out/r.html"], {}
    if cmd == "export":
        # the simulated fixes are uncorrected: nothing in the system (export refuses without it)
        return (["export", "{d}/r.json", "--json", "{d}/out/e.json", "--current-alignment",
                 "heading=0,pitch=0,roll=0"], ["out/e.json"], {})
    if cmd == "apply":
        return (["apply", "{d}/s.csv", base.la, "--calibration", "{d}/r.json", "--out", "{d}/out/a.csv"],
                ["out/a.csv"], {"s.csv": base.csv})
    return (["verify", "{d}/s.csv", "--calibration", "{d}/r.json", "--json", "{d}/out/v.json"], ["out/v.json"],
            {"s.csv": base.csv})


def _changed(rng: np.random.Generator, ref: bytes, mutate: Callable[[], tuple[str, bytes]]) -> tuple[str, bytes]:
    """A mutation of ``ref`` that changes it (a drawn one that left it as it was is drawn again)."""
    for _ in range(10):
        name, data = mutate()
        if data != ref:
            return name, data
    a = bytearray(ref)
    a[int(rng.integers(0, len(a)))] ^= 0xFF
    return "byte-flip", bytes(a)


def make_case(base: Base, family: str, index: int, seed: int) -> Case:
    """The case ``index`` of ``family``: the same for the same seed, whatever the counts."""
    rng = np.random.default_rng([seed, FAMILIES.index(family), index])
    if family in ("tables", "parquet"):
        cmd = str(rng.choice(TABLE_COMMANDS))
        name, ref = ("s.csv", base.csv) if family == "tables" else ("s.parquet", base.parquet)
        mutation, data = _changed(rng, ref, lambda: _mutate_text(rng, base.csv, table=True) if family == "tables"
                                  else _mutate_parquet(rng, base))
        argv, outs, extra = _table_argv(cmd, name, base)
        return Case(family, index, mutation, {name: data, **extra}, argv, outs)
    if family == "logs":
        names = sorted(base.logs)
        files = dict(base.logs)
        muts = []
        for name in rng.choice(names, size=int(rng.integers(1, len(names) + 1)), replace=False).tolist():
            ref = base.logs[name]
            m, files[name] = _changed(rng, ref, functools.partial(_mutate_text, rng, ref, table=False))
            muts.append(f"{name}:{m}")
        policy = str(rng.choice(["skip", "raise"]))
        out = str(rng.choice(["out/s.csv", "out/s.parquet"]))
        argv = ["ingest", *("{d}/" + n for n in names), "--out", "{d}/" + out, "--layout", "navipac",
                "--epsg", "3826", "--policy", policy, "--usbl-lever-arm", "0,0,0"]
        return Case(family, index, " ".join(muts), files, argv, [out])
    cmd = str(rng.choice(RESULT_COMMANDS))
    mutation, data = _changed(rng, base.result, lambda: _mutate_result(rng, base))
    argv, outs, extra = _result_argv(cmd, base)
    return Case(family, index, mutation, {"r.json": data, **extra}, argv, outs)


# ----------------------------------------------------------------------------- the valid inputs

def _quiet_main(argv: list[str]) -> int:
    from usblcal.cli import main
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        code = main(argv)
    if code not in (0, 3):
        raise RuntimeError(f"{shlex.join(argv)}: exit {code}: {err.getvalue()}")
    return code


def _thin_csv(b: bytes, every: int) -> bytes:
    lines = b.rstrip(b"\n").split(b"\n")
    return b"\n".join([lines[0]] + lines[1::every]) + b"\n"


def make_base(seed: int, work: Path, thin: int = 10) -> Base:
    """Valid inputs from the simulator: the Chen (2013) sea trial (every ``thin``-th fix, to keep the
    cases small), its calibration and short raw logs of a simulated survey."""
    import polars as pl
    sys.path.insert(0, str(ROOT / "tests"))
    from ingest_sim import simulate_logs  # type: ignore[import-not-found]  # tests/, on the path only now
    work.mkdir(parents=True, exist_ok=True)
    _quiet_main(["simulate", "--out", str(work / "full.csv"), "--truth", str(work / "t.json"), "--seed", str(seed)])
    truth = json.loads((work / "t.json").read_text())
    tp = "--transponder=" + ",".join(repr(float(v)) for v in truth["transponder_n"])
    la = "--lever-arm=" + ",".join(repr(float(v)) for v in truth["lever_arm_b"])
    csv = _thin_csv((work / "full.csv").read_bytes(), thin)
    (work / "s.csv").write_bytes(csv)
    frame = pl.read_csv(work / "s.csv")
    frame.write_parquet(work / "s.parquet")
    _quiet_main(["calibrate", str(work / "s.csv"), tp, la, "--json", str(work / "r.json")])
    logdir = work / "logs"
    logdir.mkdir(exist_ok=True)
    paths, _ = simulate_logs(logdir, half_length=40.0)
    # the first half of each log (two of the four lines): ingest runs in about half the time
    logs = {p.name: b"".join(p.read_bytes().splitlines(keepends=True)[:len(p.read_bytes().splitlines()) // 2])
            for p in paths}
    return Base(csv, (work / "s.parquet").read_bytes(), (work / "r.json").read_bytes(), logs, tp, la, frame)


# ----------------------------------------------------------------------------- running a case

class CaseTimeout(BaseException):
    """The case ran over its time limit (a BaseException: no command catches it)."""


def _on_alarm(signum, frame):
    raise CaseTimeout()


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in d.rglob("*") if p.is_file()}


def peak_rss_mib() -> float:
    """This process's peak resident memory (MiB): VmHWM on Linux (ru_maxrss survives exec, so a
    spawned worker would report its parent's), else ru_maxrss."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_case(case: Case, d: Path, time_limit: float) -> dict:
    """Run ``case`` in the folder ``d`` in this process; its outcome (exit, failures, output)."""
    from usblcal.cli import main
    if d.exists():
        shutil.rmtree(d)
    (d / "out").mkdir(parents=True)
    for name, data in case.files.items():
        (d / name).write_bytes(data)
    argv = case.argv_in(d)
    out, err = io.StringIO(), io.StringIO()
    code: object = None
    failures: list[str] = []
    error = ""
    rss0 = peak_rss_mib()
    t0 = time.perf_counter()
    old = signal.signal(signal.SIGALRM, _on_alarm)
    signal.setitimer(signal.ITIMER_REAL, time_limit)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
    except CaseTimeout:
        failures.append("timeout")
    except MemoryError:
        failures.append("memory")
        error = "MemoryError"
    except RecursionError as exc:
        failures.append("traceback")
        error = f"RecursionError: {exc}"
    except Exception as exc:
        failures.append("traceback")
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        where = f" at {tb.tb_frame.f_code.co_filename.split('src/')[-1]}:{tb.tb_lineno}" if tb else ""
        error = f"{type(exc).__name__}: {str(exc)[:300]}{where}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    seconds = time.perf_counter() - t0
    text_out, text_err = out.getvalue(), err.getvalue()
    if not failures:
        # SystemExit(None) is 0; SystemExit("text") prints the text and exits 1
        status = 0 if code is None else code if isinstance(code, int) else 1
        code = status
        if status not in DOCUMENTED_EXITS[case.command]:
            failures.append("exit-code")
        if "Traceback (most recent call last)" in text_err + text_out:
            failures.append("traceback")
        if status == REFUSAL and not text_err.strip():
            failures.append("silent-refusal")
        if OUT_OF_MEMORY.search(text_err):
            failures.append("memory")             # a refusal that is the memory limit, caught and printed
    after = _snapshot(d)
    new = sorted(set(after) - set(case.files))
    if code == REFUSAL and new:
        failures.append("written-on-refusal")
    if any(PART.match(Path(n).name) for n in new):
        failures.append("leftover-temporary")
    if any(after.get(n) != data for n, data in case.files.items()):
        failures.append("input-modified")
    rss1 = peak_rss_mib()
    # the worker's peak resident memory and how much this case raised it
    return dict(family=case.family, index=case.index, exit=code, failures=failures, error=error,
                seconds=seconds, stdout=text_out[-2000:], stderr=text_err[-2000:], written=new,
                peak_mib=rss1, rise_mib=rss1 - rss0)


def _worker(conn: Connection, scratch: str, memory_mib: int, time_limit: float, log: str) -> None:
    """A worker process: cases in through ``conn``, outcomes out, under the memory limit."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 2)                                # native code writes its aborts to fd 2
    os.environ.setdefault("POLARS_MAX_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MPLBACKEND", "Agg")
    resource.setrlimit(resource.RLIMIT_AS, (memory_mib * MIB, memory_mib * MIB))
    sys.setrecursionlimit(3000)
    import usblcal.cli  # noqa: F401  (imported once, before the first case)
    conn.send("ready")
    d = Path(scratch)
    while True:
        try:
            case = conn.recv()
        except EOFError:
            return
        if case is None:
            return
        if os.environ.get(SELFTEST_ABORT) == f"{case.family}:{case.index}":
            os.abort()                          # the harness's own test of a dying worker
        conn.send(run_case(case, d / "case", time_limit))


@dataclass
class _Slot:
    proc: mp.process.BaseProcess
    conn: Connection
    log: str
    case: Case | None = None
    started: float = 0.0


@dataclass
class Campaign:
    """The outcomes of a campaign, and the reproducers it kept."""
    outcomes: list[dict] = field(default_factory=list)
    seconds: float = 0.0
    kept: dict[str, list[str]] = field(default_factory=dict)

    @property
    def failures(self) -> Counter:
        return Counter(f for o in self.outcomes for f in o["failures"])

    def failing(self) -> list[dict]:
        return [o for o in self.outcomes if o["failures"]]


def _save(case: Case, outcome: dict, keep: Path, cls: str) -> str:
    d = keep / cls / f"{case.family}-{case.index}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    for name, data in case.files.items():
        (d / name).write_bytes(data)
    (d / "argv.txt").write_text(shlex.join(["usblcal", *case.argv_in(Path("."))]) + "\n")
    (d / "outcome.json").write_text(json.dumps({**outcome, "mutation": case.mutation}, indent=1, default=str))
    return str(d)


def run_campaign(base: Base, counts: dict[str, int], *, seed: int = 0, workers: int = 1, memory_mib: int = 4096,
                 time_limit: float = 30.0, keep: Path | None = None, keep_per_class: int = 3,
                 only: list[tuple[str, int]] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Campaign:
    """Run every case of ``counts`` (family -> number of cases) on ``workers`` processes."""
    todo: Iterator[tuple[str, int]] = iter(only if only is not None else
                                           [(f, i) for i in range(max(counts.values(), default=0))
                                            for f in FAMILIES if i < counts.get(f, 0)])
    total = len(only) if only is not None else sum(counts.values())
    res = Campaign()
    ctx = mp.get_context("spawn")
    scratch = Path(tempfile.mkdtemp(prefix="usblcal-fuzz-"))
    slots: list[_Slot] = []
    seen: Counter = Counter()

    def start(k: int) -> _Slot:
        a, b = ctx.Pipe()
        wd = scratch / f"w{k}-{time.monotonic_ns()}"
        wd.mkdir()
        log = str(wd / "stderr.log")
        p = ctx.Process(target=_worker, args=(b, str(wd), memory_mib, time_limit, log), daemon=True)
        p.start()
        b.close()
        if not a.poll(300) or a.recv() != "ready":
            tail = Path(log).read_text(errors="replace")[-2000:] if os.path.exists(log) else ""
            raise RuntimeError(f"a fuzz worker did not start: {tail}")
        return _Slot(p, a, log)

    def record(case: Case, outcome: dict) -> None:
        outcome["mutation"], outcome["argv"] = case.mutation, shlex.join(["usblcal", *case.argv])
        res.outcomes.append(outcome)
        for cls in outcome["failures"]:
            seen[cls] += 1
            if keep is not None and seen[cls] <= keep_per_class:
                res.kept.setdefault(cls, []).append(_save(case, outcome, keep, cls))
        if progress is not None:
            progress(len(res.outcomes), total)

    def feed(s: _Slot) -> bool:
        nxt = next(todo, None)
        if nxt is None:
            s.case = None
            return False
        s.case = make_case(base, nxt[0], nxt[1], seed)
        s.started = time.monotonic()
        with contextlib.suppress(OSError):          # a dead worker: found and recorded by the loop
            s.conn.send(s.case)
        return True

    t0 = time.perf_counter()
    try:
        for k in range(max(1, workers)):
            slots.append(start(k))
            feed(slots[-1])
        while any(s.case is not None for s in slots):
            busy = [s for s in slots if s.case is not None]
            ready = wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout=1.0)
            for k, s in enumerate(slots):
                if s.case is None:
                    continue
                dead = None
                if s.conn in ready:
                    try:
                        record(s.case, s.conn.recv())
                        feed(s)
                        continue
                    except (EOFError, OSError):
                        dead = "abort"
                elif s.proc.sentinel in ready or not s.proc.is_alive():
                    dead = "abort"
                elif time.monotonic() - s.started > time_limit + 30:
                    dead = "timeout"
                if dead is None:
                    continue
                if s.proc.is_alive() and s.proc.pid is not None:
                    os.kill(s.proc.pid, signal.SIGKILL)
                s.proc.join()
                tail = Path(s.log).read_text(errors="replace")[-1000:] if os.path.exists(s.log) else ""
                if dead == "abort" and OUT_OF_MEMORY.search(tail):
                    dead = "memory"
                record(s.case, dict(family=s.case.family, index=s.case.index, exit=s.proc.exitcode, failures=[dead],
                                    error=f"worker {dead} (exit {s.proc.exitcode}): {tail[-300:]}",
                                    seconds=time.monotonic() - s.started, stdout="", stderr=tail, written=[],
                                    peak_mib=float("nan"), rise_mib=float("nan")))
                slots[k] = start(k)
                feed(slots[k])
    finally:
        for s in slots:
            with contextlib.suppress(Exception):
                s.conn.send(None)
        for s in slots:
            s.proc.join(timeout=10)
            if s.proc.is_alive() and s.proc.pid is not None:
                os.kill(s.proc.pid, signal.SIGKILL)
                s.proc.join()
        shutil.rmtree(scratch, ignore_errors=True)
    res.seconds = time.perf_counter() - t0
    return res


# ----------------------------------------------------------------------------- the summary

def summary(res: Campaign, *, examples: int = 3) -> str:
    """The campaign's table: outcomes, failure classes per family, throughput, reproducers."""
    out = []
    n = len(res.outcomes)
    out.append(f"cases: {n} in {res.seconds:.1f} s ({n / max(res.seconds, 1e-9):.1f} cases/s)")
    peak = max((o["peak_mib"] for o in res.outcomes if o["peak_mib"] == o["peak_mib"]), default=float("nan"))
    out.append(f"largest worker peak RSS: {peak:.0f} MiB")
    rises = sorted((o for o in res.outcomes if o["rise_mib"] == o["rise_mib"]), key=lambda o: -o["rise_mib"])
    for o in rises[:3]:
        out.append(f"  raised by {o['rise_mib']:.0f} MiB: {o['family']}:{o['index']} [{o['mutation'][:60]}] "
                   f"{o['argv'].split()[1]} ({o['seconds']:.2f} s)")
    slow = sorted(res.outcomes, key=lambda o: -o["seconds"])[:3]
    out.append("slowest cases: " + ", ".join(f"{o['family']}:{o['index']} {o['seconds']:.1f} s" for o in slow))
    codes = Counter(str(o["exit"]) if not o["failures"] else "failed" for o in res.outcomes)
    out.append("outcome       " + "  ".join(f"{k}: {v}" for k, v in sorted(codes.items())))
    out.append("")
    out.append(f"{'family':10} {'cases':>7} {'exit 0':>7} {'exit 1':>7} {'exit 2':>7} {'exit 3':>7} {'failed':>7}")
    for fam in FAMILIES:
        os_ = [o for o in res.outcomes if o["family"] == fam]
        if not os_:
            continue
        c = Counter(o["exit"] for o in os_ if not o["failures"])
        failed = sum(1 for o in os_ if o["failures"])
        out.append(f"{fam:10} {len(os_):7} {c[0]:7} {c[1]:7} {c[2]:7} {c[3]:7} {failed:7}")
    out.append("")
    out.append(f"{'failure class':20} " + " ".join(f"{f:>8}" for f in FAMILIES) + f" {'all':>8}")
    for cls in FAILURES:
        per = [sum(1 for o in res.outcomes if o["family"] == f and cls in o["failures"]) for f in FAMILIES]
        out.append(f"{cls:20} " + " ".join(f"{v:8}" for v in per) + f" {sum(per):8}")
    for cls in FAILURES:
        bad = [o for o in res.outcomes if cls in o["failures"]]
        if not bad:
            continue
        out.append("")
        out.append(f"{cls}: first {min(examples, len(bad))} of {len(bad)}")
        for o in bad[:examples]:
            why = o["error"] or (o["stderr"].strip().splitlines() or [""])[-1][:200]
            out.append(f"  {o['family']}:{o['index']} exit {o['exit']} [{o['mutation'][:80]}] {o['argv'][:160]}")
            out.append(f"    {why[:300]}")
            if o["written"]:
                out.append(f"    written: {o['written'][:5]}")
        for path in res.kept.get(cls, []):
            out.append(f"    kept: {path}")
    return "\n".join(out)


def _only(text: str) -> list[tuple[str, int]]:
    out = []
    for item in text.split(","):
        fam, _, idx = item.partition(":")
        if fam not in FAMILIES or not idx.isdigit():
            raise argparse.ArgumentTypeError(f"{item!r}: give FAMILY:INDEX, FAMILY one of {', '.join(FAMILIES)}")
        out.append((fam, int(idx)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tables", type=int, default=100_000)
    ap.add_argument("--parquet", type=int, default=10_000)
    ap.add_argument("--logs", type=int, default=1_000)
    ap.add_argument("--results", type=int, default=1_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--memory-mib", type=int, default=4096, help="address-space limit of a worker (MiB)")
    ap.add_argument("--time-limit", type=float, default=30.0, help="seconds per case")
    ap.add_argument("--keep", type=Path, help="save the first reproducers of each failure class here")
    ap.add_argument("--examples", type=int, default=3, help="reproducers shown (and kept) per failure class")
    ap.add_argument("--only", type=_only, help="run only these cases: FAMILY:INDEX[,FAMILY:INDEX...]")
    ap.add_argument("--json", type=Path, help="write every outcome here (JSON lines)")
    a = ap.parse_args(argv)
    counts = {"tables": a.tables, "parquet": a.parquet, "logs": a.logs, "results": a.results}
    work = Path(tempfile.mkdtemp(prefix="usblcal-fuzz-base-"))
    try:
        base = make_base(a.seed, work)
        last = [time.monotonic()]

        def progress(done: int, total: int) -> None:
            if time.monotonic() - last[0] > 10 or done == total:
                last[0] = time.monotonic()
                print(f"  {done}/{total}", file=sys.stderr, flush=True)

        res = run_campaign(base, counts, seed=a.seed, workers=a.workers, memory_mib=a.memory_mib,
                           time_limit=a.time_limit, keep=a.keep, keep_per_class=a.examples, only=a.only,
                           progress=progress)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"usblcal fuzz campaign: seed {a.seed}, workers {a.workers}, memory limit {a.memory_mib} MiB, "
          f"time limit {a.time_limit:g} s")
    print(summary(res, examples=a.examples))
    if a.json:
        a.json.write_text("".join(json.dumps(o, default=str) + "\n" for o in res.outcomes))
    return 1 if res.failing() else 0


if __name__ == "__main__":
    sys.exit(main())
