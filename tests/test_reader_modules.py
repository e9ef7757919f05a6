"""The raw-log reader's modules (docs/ingest.md, "The reader's modules"): no import cycles, one
table of conversions and rejection reasons (rules.py) that both engines use, and the compiled
scanner configured from it and given one job object."""

import ast
import functools
from pathlib import Path

import numpy as np
import pytest

from usblcal.read.telegrams import REASONS, ReadSettings, read_log_text, rules
from usblcal.read.telegrams import engine_compiled as ec
from usblcal.read.telegrams import writer as w
from usblcal.read.telegrams.tables import TELEGRAMS, n_fields

PKG = Path(__file__).resolve().parents[1] / "src" / "usblcal" / "read" / "telegrams"
needs_compiled = pytest.mark.skipif(not ec.compiled_available(), reason="the compiled reader (_scan) was not built")


def _imports(path: Path) -> set[str]:
    """The package's modules a module imports when it is imported (not under TYPE_CHECKING)."""
    names = {p.stem for p in PKG.glob("*.py")}
    out = set()

    def walk(node) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and getattr(child.test, "id", "") == "TYPE_CHECKING":
                continue
            if isinstance(child, ast.ImportFrom) and child.level == 1:
                if child.module is None:
                    out.update(a.name for a in child.names if a.name in names)
                else:
                    out.add(child.module.split(".")[0])
            walk(child)
    walk(ast.parse(path.read_text()))
    return out - {path.stem}


def test_reader_modules_import_without_cycles():
    graph = {p.stem: _imports(p) for p in PKG.glob("*.py") if p.stem != "__init__"}
    assert {"framing", "rules", "records", "timing", "settings", "engine_numpy", "engine_compiled"} <= set(graph)
    assert "__init__" not in set().union(*graph.values())

    def reach(start: str, seen: tuple) -> None:
        for m in graph.get(start, ()):
            assert m not in seen, f"import cycle: {' -> '.join(seen + (m,))}"
            reach(m, seen + (m,))
    for m in graph:
        reach(m, (m,))
    assert "parse" not in set().union(*graph.values())          # the public entry is on top
    assert not graph["engine_numpy"] & {"engine_compiled", "settings", "parse"}     # the engines stand apart
    assert not graph["engine_compiled"] & {"engine_numpy", "settings", "parse"}


def test_rules_is_one_consistent_table():
    assert all(r in REASONS for r in rules.LINE_REASONS + rules.FIELD_REASONS)
    assert {k.scanner for k in rules.KINDS.values()} <= set(rules.SCANNER_OPS)
    assert set(rules.SCANNER_CONVERTS) <= set(rules.SCANNER_OPS)
    assert all(k.degrees_max is not None for k in rules.KINDS.values() if k.conversion == "ddmm")
    assert all(f.kind in rules.KINDS for t in TELEGRAMS.values() for f in t.fields)
    bits = list(rules.FLAGS.values())
    assert len(set(bits)) == len(bits) and all(b & (b - 1) == 0 for b in bits)
    blank = np.array([True, False, False, False])
    bad, usable = rules.framing_rejections(blank, np.array([False, True, False, False]),
                                           np.array([False, False, True, False]), np.array([0, 0, 0, -1]))
    assert [r for r, _ in bad] == list(rules.LINE_REASONS[:3]) and [i.tolist() for _, i in bad] == [[1], [2], [3]]
    assert usable.tolist() == [False, False, False, True]


def _gga(hhmmss: str) -> str:
    return w.sentence(f"GPGGA,{hhmmss},2230.00000000,N,12000.00000000,E,4,12,0.8,10.0,M,20.1,M,,")


@needs_compiled
def test_a_conversion_limit_changed_in_rules_changes_both_engines(monkeypatch):
    """The hhmmss limits are read from rules.py by the numpy engine and given to the scanner
    when it is configured: with the last hour lowered to 22, both reject 23:30 alike."""
    text = "\n".join([w.sentence("GPZDA,000000.00,14,12,2026,00,00"), _gga("213000.00"), _gga("233000.00")])
    monkeypatch.setattr(rules, "HMS_LIMITS", (22.0, 59.0, 61.0))
    ec._cscan.configure(**rules.scanner_config())
    try:
        got = [read_log_text(text, ReadSettings(policy="skip", engine=e)) for e in ("compiled", "numpy")]
    finally:
        monkeypatch.undo()
        ec._cscan.configure(**rules.scanner_config())
    for d in got:
        assert d.summary.bad == {"out_of_range": 1} and d.summary.records == {"ZDA": 1, "GGA": 1}
    assert got[0].tables["GGA"].equals(got[1].tables["GGA"])
    assert read_log_text(text, ReadSettings(policy="skip", engine="compiled")).summary.bad == {}


@functools.lru_cache(maxsize=1)
def _golden() -> str:
    return (Path(__file__).parent / "data" / "logs" / "attitude_iso.log").read_text()


@needs_compiled
def test_scanner_takes_operation_codes_and_flags_from_python(monkeypatch):
    """The scanner maps Python's operation codes by name and sets the flag bits it is given:
    other codes and bits, given to both sides, read the golden log the same."""
    settings = ReadSettings(layout="iso", policy="skip", engine="compiled")
    before = read_log_text(_golden(), settings)
    ops = tuple(reversed(rules.SCANNER_OPS))
    flags = {"blank": 16, "layout_bad": 32, "has_checksum": 64, "checksum_ok": 128}
    for name, bit in (("FLAG_BLANK", 16), ("FLAG_LAYOUT_BAD", 32), ("FLAG_HAS_CK", 64), ("FLAG_CK_OK", 128)):
        monkeypatch.setattr(ec, name, bit)
    monkeypatch.setattr(ec, "SCANNER_OPS", ops)
    ec._cscan.configure(**{**rules.scanner_config(), "ops": ops, "flags": flags})
    try:
        after = read_log_text(_golden(), settings)
        nf = n_fields()
        arrays = ec.ScanArrays(4, 4, nf, len(TELEGRAMS))
        good = w.sentence("GPHDT,45.0,T")
        wrong = good[:-2] + ("00" if good[-2:] != "00" else "01")
        buf = ("\n" + good + "\n" + wrong + "\n").encode()
        job = ec.ScanJob(buf, 0, 0, [], 4, 4, None, ec.ScanTables.of_registry(nf), arrays)
        assert ec._cscan.scan(job) == 3
        assert arrays.flags[:3].tolist() == [16, 64 | 128, 64]
    finally:
        monkeypatch.undo()
        ec._cscan.configure(**rules.scanner_config())
    assert before.summary.bad == after.summary.bad and before.summary.records == after.summary.records
    for k, df in before.tables.items():
        assert df.equals(after.tables[k]), k


@needs_compiled
def test_scanner_refuses_bad_configurations():
    cfg = rules.scanner_config()
    with pytest.raises(ValueError, match="no field operation 'sqrt'"):
        ec._cscan.configure(**{**cfg, "ops": cfg["ops"] + ("sqrt",)})
    with pytest.raises(ValueError, match="bit of its own"):
        ec._cscan.configure(**{**cfg, "flags": {**cfg["flags"], "checksum_ok": cfg["flags"]["blank"]}})
    with pytest.raises(ValueError, match="mask bits for 32 fields"):
        ec._cscan.configure(**{**cfg, "mask_fields": 64})
    # a refused configuration leaves the last good one
    assert read_log_text(_gga("000000.00"), ReadSettings(policy="skip", engine="compiled")).summary.bad == {
        "no_date": 1}


@needs_compiled
def test_scanner_job_is_checked_attribute_by_attribute():
    """A job's arrays of the wrong item size, a missing attribute and an operation code the
    scanner was not configured with are refused, naming what was wrong."""
    nf = n_fields()
    tables = ec.ScanTables.of_registry(nf)

    def job(**kw):
        arrays = ec.ScanArrays(4, 4, nf, len(TELEGRAMS))
        for k, v in kw.pop("arrays", {}).items():
            setattr(arrays, k, v)
        return ec.ScanJob(**{**dict(buf=b"x\n", prefix_spaces=0, stamp_mode=0, templates=[], room=4, capacity=4,
                                    caps=None, tables=tables, arrays=arrays), **kw})
    assert ec._cscan.scan(job()) == 1
    with pytest.raises(ValueError, match="stamps: items of 4 bytes, 8 expected"):
        ec._cscan.scan(job(arrays={"stamps": np.zeros(8, np.float32)}))
    with pytest.raises(ValueError, match="caps: items of 4 bytes, 8 expected"):
        ec._cscan.scan(job(caps=np.zeros(len(TELEGRAMS), np.int32)))
    bad = job()
    del bad.arrays.line_of
    with pytest.raises(AttributeError, match="line_of"):
        ec._cscan.scan(bad)
    specs = bytearray(tables.field_specs)
    specs[0] = len(rules.SCANNER_OPS)                     # the first field's operation code
    with pytest.raises(ValueError, match="operation code .* not configured"):
        ec._cscan.scan(job(tables=ec.ScanTables(nf, tables.fields_per_code, bytes(specs), tables.address,
                                                tables.talker, tables.literal, tables.lead)))
    with pytest.raises(TypeError, match="address: item 0"):
        ec._cscan.scan(job(tables=ec.ScanTables(nf, tables.fields_per_code, tables.field_specs, (("GGA", 1),),
                                                tables.talker, tables.literal, tables.lead)))
