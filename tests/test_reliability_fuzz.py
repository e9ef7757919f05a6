"""Issue 20's goal, bounded: a seeded fuzz run of mutated tables, Parquet files, logs and
results through the real commands (benchmarks/fuzz_campaign.py, docs/reliability.md) ends
with no traceback, no abort, exit statuses only in the documented set, nothing written on
a refusal and memory under the limit. The harness's own checks are tested first."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz_campaign as fc  # noqa: E402

COUNTS = {"tables": 300, "parquet": 30, "logs": 30, "results": 100}
SEED = 20


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return fc.make_base(SEED, tmp_path_factory.mktemp("fuzz-base"))


def _unmutated(base, family: str, cmd: str) -> fc.Case:
    if family == "results":
        argv, outs, extra = fc._result_argv(cmd, base)
        return fc.Case(family, 0, "none", {"r.json": base.result, **extra}, argv, outs)
    name, data = ("s.csv", base.csv) if family == "tables" else ("s.parquet", base.parquet)
    argv, outs, extra = fc._table_argv(cmd, name, base)
    return fc.Case(family, 0, "none", {name: data, **extra}, argv, outs)


@pytest.mark.parametrize("family,cmd", [("tables", c) for c in fc.TABLE_COMMANDS]
                         + [("parquet", "calibrate")] + [("results", c) for c in fc.RESULT_COMMANDS])
def test_the_unmutated_inputs_succeed(base, tmp_path, family, cmd):
    """Every command line the campaign uses works on the valid input: its refusals are the mutations'."""
    case = _unmutated(base, family, cmd)
    o = fc.run_case(case, tmp_path / "case", 60.0)
    assert o["failures"] == [], o
    assert o["exit"] in ((0, 1) if cmd == "verify" else (0,)), o["stderr"]   # verify: 1 is a failing check
    assert set(case.outputs) <= set(o["written"])


def test_the_unmutated_logs_are_ingested(base, tmp_path):
    argv = ["ingest", *("{d}/" + n for n in sorted(base.logs)), "--out", "{d}/out/s.csv", "--layout", "navipac",
            "--epsg", "3826", "--policy", "raise", "--usbl-lever-arm", "0,0,0"]
    o = fc.run_case(fc.Case("logs", 0, "none", dict(base.logs), argv, ["out/s.csv"]), tmp_path / "case", 60.0)
    assert o["exit"] == 0 and o["failures"] == [], o["stderr"]
    assert "out/s.csv" in o["written"]


def test_a_case_is_its_seed_and_index(base):
    a, b = fc.make_case(base, "tables", 7, SEED), fc.make_case(base, "tables", 7, SEED)
    assert (a.mutation, a.files, a.argv) == (b.mutation, b.files, b.argv)
    others = [fc.make_case(base, "tables", i, SEED).files["s.csv"] for i in range(8, 20)]
    assert all(o != a.files["s.csv"] for o in others)
    other_seed = fc.make_case(base, "results", 3, SEED + 1).files["r.json"]
    assert other_seed != fc.make_case(base, "results", 3, SEED).files["r.json"]


def test_every_mutation_changes_the_input(base):
    for fam, key, ref in (("tables", "s.csv", base.csv), ("parquet", "s.parquet", base.parquet),
                          ("results", "r.json", base.result)):
        for i in range(40):
            assert fc.make_case(base, fam, i, SEED).files[key] != ref, (fam, i)
    for i in range(10):
        case = fc.make_case(base, "logs", i, SEED)
        assert any(case.files[n] != base.logs[n] for n in base.logs), i


def _fake(monkeypatch, fn):
    import usblcal.cli
    monkeypatch.setattr(usblcal.cli, "main", fn)


def _probe(tmp_path) -> fc.Case:
    return fc.Case("tables", 0, "probe", {"s.csv": b"a,b\n1,2\n"},
                   ["calibrate", "{d}/s.csv", "--json", "{d}/out/r.json"], ["out/r.json"])


@pytest.mark.parametrize("behaviour,expected", [
    ("exit-7", ["exit-code"]),
    ("exit-1", ["exit-code"]),                 # 1 is documented for verify only
    ("raise", ["traceback"]),
    ("print-traceback", ["traceback"]),
    ("memory", ["memory"]),
    ("refuse-out-of-memory", ["memory"]),     # the limit, caught and printed as a refusal
    ("write-then-refuse", ["written-on-refusal"]),
    ("part-left", ["leftover-temporary"]),
    ("modify-input", ["input-modified"]),
    ("silent-refusal", ["silent-refusal"]),
    ("sleep", ["timeout"]),
    ("refuse", []),
    ("succeed", []),
])
def test_the_harness_finds_each_failure_class(tmp_path, monkeypatch, behaviour, expected):
    """The classifier itself: a command that misbehaves in one way is caught as that class."""
    import time

    def fake(argv):
        d = Path(argv[1]).parent
        if behaviour == "exit-7":
            return 7
        if behaviour == "exit-1":
            raise SystemExit(1)
        if behaviour == "raise":
            raise KeyError("x")
        if behaviour == "print-traceback":
            print("Traceback (most recent call last):\n  boom", file=sys.stderr)
            return 2
        if behaviour == "memory":
            raise MemoryError
        if behaviour == "refuse-out-of-memory":
            print("usblcal calibrate: error: memory allocation of 4294967296 bytes failed", file=sys.stderr)
            return 2
        if behaviour == "write-then-refuse":
            (d / "out" / "r.json").write_text("{}")
            print("usblcal calibrate: error: no", file=sys.stderr)
            return 2
        if behaviour == "part-left":
            (d / "out" / ".r.json.123.0.part").write_text("{")
            return 0
        if behaviour == "modify-input":
            Path(argv[1]).write_bytes(b"")
            return 0
        if behaviour == "silent-refusal":
            return 2
        if behaviour == "sleep":
            time.sleep(5)
        if behaviour == "refuse":
            print("usblcal calibrate: error: s.csv line 2: no", file=sys.stderr)
            return 2
        (d / "out" / "r.json").write_text("{}")
        return 0

    _fake(monkeypatch, fake)
    o = fc.run_case(_probe(tmp_path), tmp_path / "case", 0.5)
    assert o["failures"] == expected, o


def test_a_dead_worker_is_an_abort_and_the_campaign_goes_on(base, tmp_path, monkeypatch):
    """A worker that dies (here: killed from inside by a command that aborts) is recorded as
    an abort for its case; the next cases run on a new worker."""
    monkeypatch.setenv(fc.SELFTEST_ABORT, "tables:1")
    res = fc.run_campaign(base, {"tables": 3}, seed=SEED, workers=1, time_limit=30.0, keep=tmp_path / "keep")
    by_index = {o["index"]: o for o in res.outcomes}
    assert sorted(by_index) == [0, 1, 2]
    assert by_index[1]["failures"] == ["abort"]
    assert by_index[0]["failures"] == [] and by_index[2]["failures"] == []
    assert (tmp_path / "keep" / "abort" / "tables-1" / "argv.txt").exists()


@pytest.mark.slow
def test_the_bounded_campaign_meets_the_goal(base, tmp_path):
    """Issue 20's goal on 460 seeded cases (the campaign's full size: docs/reliability.md)."""
    res = fc.run_campaign(base, COUNTS, seed=SEED, workers=1, memory_mib=4096, time_limit=30.0,
                          keep=tmp_path / "keep")
    assert len(res.outcomes) == sum(COUNTS.values())
    assert not res.failing(), "\n" + fc.summary(res)
    # the mutations reach past the readers: some cases still compute
    assert sum(o["exit"] in (0, 1, 3) for o in res.outcomes) > 20
