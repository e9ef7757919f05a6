"""Result files checked at the edge (usblcal._result), and the CLI's output edges.

- every command that reads a result JSON (apply, verify, report, export) and
  ``usblcal.load_calibration`` refuse a tampered result with one line naming the file and
  the key, exit 2, no traceback: any key of the schema given any wrong type, a covariance
  that is negative, non-finite, not symmetric or not positive semi-definite, unknown
  versions and methods, nesting past the bound, a file past the size bound;
- ``-`` reads the result from standard input in every such command;
- a single-valued option given twice is refused;
- console text the stream cannot encode never loses a file output;
- a control character in a label never reaches the HTML raw.
"""

from __future__ import annotations

import copy
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usblcal import _result, load_calibration
from usblcal._result import SCHEMA, ResultError, check_result, json_depth, parse_result
from usblcal.cli import main

TP = "--transponder=163780.57,2489603.35,-297.09"
LA = "--lever-arm=3.5,-2.0,-7.0"


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("schema")
    assert main(["simulate", "--out", str(d / "s.csv"), "--seed", "5"]) == 0
    assert main(["calibrate", str(d / "s.csv"), TP, LA, "--json", str(d / "r.json")]) == 0
    assert main(["calibrate", str(d / "s.csv"), TP, LA, "--method", "lsq", "--json", str(d / "l.json")]) == 0
    return d


@pytest.fixture
def no_figures(monkeypatch):
    import usblcal.report.html as html
    monkeypatch.setattr(html, "report_figures", lambda *a, **k: [])


def _set(doc: dict, path: str, value) -> None:
    *parents, last = path.split(".")
    d = doc
    for p in parents:
        d = d[p]
    d[last] = value


def _commands(sim: Path, result: Path, out: Path) -> list[list[str]]:
    return [["apply", str(sim / "s.csv"), "--calibration", str(result)],
            ["verify", str(sim / "s.csv"), "--calibration", str(result)],
            ["report", str(result), "--out", str(out / "rep.html")],
            ["export", str(result)]]


# ---- the schema, key by key ----------------------------------------------------------------------

# (key, bad value, what the message says)
TAMPERED = [
    ("result_version", 99, "result_version must be one of 1, 2"),
    ("result_version", "2", "result_version must be a number"),
    ("result_version", 0, "result_version must be one of"),
    ("result_version", 2.5, "result_version must be one of"),
    ("method", "magic", "method must be one of"),
    ("calibration.method", "magic", "calibration.method must be one of"),
    ("calibration.parameter_names", "abc", "calibration.parameter_names must be a list"),
    ("calibration.parameter_names", ["alpha_deg", "beta_deg"], "calibration.covariance must have 2 rows"),
    ("calibration.provenance", "me", "calibration.provenance must be an object"),
    ("calibration.provenance", ["me"], "calibration.provenance must be an object"),
    ("calibration.provenance.inputs", "s.csv", "calibration.provenance.inputs must be an object"),
    ("calibration.misalignment_deg", [1, 2], "calibration.misalignment_deg must have 3 values"),
    ("calibration.misalignment_deg", [1, "2", 3], "calibration.misalignment_deg[1] must be a number"),
    ("calibration.lever_arm_b", [1, 2, 5000], "calibration.lever_arm_b[2]"),
    ("calibration.range_scale", 3.0, "calibration.range_scale"),
    ("calibration.latency_s", True, "calibration.latency_s must be a number"),
    ("calibration.transponder_n", [[1], [2], [3]], "calibration.transponder_n[0] must be a number"),
    ("transponder_n", [[1], [2], [3]], "transponder_n[0] must be a number"),
    ("std_deg", "x", "std_deg must be an object"),
    ("std_deg.alpha", "x", "std_deg.alpha must be a number"),
    ("std_deg.beta", -1.0, "std_deg.beta"),
    ("positioning", {"before": 1, "after": "x"}, "positioning.before must be an object"),
    ("positioning.after.drms_m", "x", "positioning.after.drms_m must be a number"),
    ("lines", {"L1": 1}, "lines must be a list"),
    ("lines_used", "L1", "lines_used must be a list"),
    ("warnings", [1], "warnings[0] must be a string"),
    ("roll_from", "y", "roll_from must be one of"),
    ("job", [], "job must be an object"),
    ("calibration", [], "calibration must be an object"),
]


@pytest.mark.parametrize("key, value, says", TAMPERED, ids=[f"{k}={v!r}"[:40] for k, v, _ in TAMPERED])
def test_a_tampered_key_is_refused_naming_it(sim, key, value, says):
    doc = json.loads((sim / "r.json").read_text())
    _set(doc, key, value)
    with pytest.raises(ResultError, match="^r.json: ") as e:
        check_result(doc, source="r.json")
    assert says in str(e.value)


def test_every_row_of_the_schema_refuses_a_value_of_another_kind(sim):
    """The class: every key of the table, given a value of a kind its rule does not take."""
    base = json.loads((sim / "l.json").read_text())
    check_result(copy.deepcopy(base))                      # what usblcal writes passes
    wrong = {"number": "x", "string": 1, "bool": "yes", "object": "x", "list": "x", "vector": "x"}
    tried = 0
    for path, rule in SCHEMA:
        if "[]" in path or "{}" in path:
            continue
        doc = copy.deepcopy(base)
        *parents, last = path.split(".")
        d = doc
        for p in parents:
            d = d.setdefault(p, {}) if isinstance(d.get(p, {}), dict) else None
            if d is None:
                break
        if d is None:
            continue
        d[last] = wrong[rule.kind]
        with pytest.raises(ResultError) as e:
            check_result(doc, source="x.json")
        assert path in str(e.value), (path, str(e.value))
        tried += 1
    assert tried > 60


def test_items_of_lists_and_values_of_objects_are_checked(sim):
    doc = json.loads((sim / "r.json").read_text())
    doc["lines"][3]["alpha_deg"] = "x"
    with pytest.raises(ResultError, match=r"lines\[3\]\.alpha_deg must be a number"):
        check_result(doc)
    doc = json.loads((sim / "r.json").read_text())
    doc["lines"][0]["history"][1]["m_xy"] = [1]
    with pytest.raises(ResultError, match=r"lines\[0\]\.history\[1\]\.m_xy must be a number"):
        check_result(doc)
    doc = json.loads((sim / "l.json").read_text())
    doc["sigma"]["alpha_deg"] = -0.1
    with pytest.raises(ResultError, match=r"sigma\.alpha_deg"):
        check_result(doc)


# ---- the covariance ----------------------------------------------------------------------------

def _cov_doc(sim, C) -> dict:
    doc = json.loads((sim / "r.json").read_text())
    doc["calibration"]["covariance"] = C
    return doc


def test_the_covariance_must_be_a_covariance(sim):
    good = json.loads((sim / "r.json").read_text())["calibration"]["covariance"]
    C = np.asarray(good)
    neg = C.copy()
    neg[1, 1] = -abs(neg[1, 1])
    with pytest.raises(ResultError, match=r"calibration\.covariance\[1\]\[1\] \(beta_deg\): a variance, negative"):
        check_result(_cov_doc(sim, neg.tolist()))
    asym = C.copy()
    asym[0, 2] += 1e-3
    with pytest.raises(ResultError, match=r"calibration\.covariance: not symmetric \(max \|C - C\^T\| = 0\.001\)"):
        check_result(_cov_doc(sim, asym.tolist()))
    # symmetric, positive diagonal, but an eigenvalue below zero
    bad = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert np.linalg.eigvalsh(bad).min() == pytest.approx(-1.0)
    with pytest.raises(ResultError, match=r"calibration\.covariance: not positive semi-definite \(smallest "
                                          r"eigenvalue -1\)"):
        check_result(_cov_doc(sim, bad))
    with pytest.raises(ResultError, match=r"calibration\.covariance\[0\]\[0\] must be a finite number"):
        check_result(_cov_doc(sim, [[None, 0, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ResultError, match=r"calibration\.covariance\[2\] must be a list of 3 numbers"):
        check_result(_cov_doc(sim, [[1, 0, 0], [0, 1, 0], [0, 0]]))
    # a rank-deficient covariance (two lines: rank 1) is a covariance
    v = np.array([0.1, 0.2, -0.1])
    check_result(_cov_doc(sim, np.outer(v, v).tolist()))


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_a_non_finite_value_anywhere_is_refused_naming_its_key(sim, literal):
    text = (sim / "r.json").read_text()
    doc = json.loads(text)
    doc["calibration"]["covariance"][1][1] = "@@"
    bad = json.dumps(doc).replace('"@@"', literal).encode()
    with pytest.raises(ResultError, match=r"calibration\.covariance\[1\]\[1\] must be a finite number"):
        parse_result(bad, source="r.json")
    doc = json.loads(text)
    doc["some_new_key"] = {"deep": [1, "@@"]}              # a key the table does not know: still checked
    bad = json.dumps(doc).replace('"@@"', literal).encode()
    with pytest.raises(ResultError, match=r"some_new_key\.deep\[1\] must be a finite number"):
        parse_result(bad, source="r.json")


def test_unknown_keys_are_tolerated(sim):
    doc = json.loads((sim / "r.json").read_text())
    doc["a_key_of_a_later_version"] = {"x": [1, 2, {"y": "z"}]}
    assert check_result(doc) is doc


# ---- depth and size ----------------------------------------------------------------------------

def test_the_depth_scan_counts_brackets_outside_strings(monkeypatch):
    assert json_depth(b'{"a": [1, {"b": "[[[{{{"}]}') == 3
    assert json_depth(b'{"a": "\\"[[["}') == 1
    assert json_depth(b'{"a": "\\\\", "b": [[1]]}') == 3          # an escaped backslash ends no string
    assert json_depth(b"[" * 1000 + b"]" * 1000, limit=10) > 10
    # random JSON with brackets, quotes and backslashes in its strings, scanned in tiny chunks
    rng = np.random.default_rng(7)

    def value(depth):
        k = rng.integers(0, 4)
        if depth > 6 or k == 0:
            return "".join(rng.choice(list('[]{}"\\ax')) for _ in range(rng.integers(0, 6)))
        if k == 1:
            return [value(depth + 1) for _ in range(rng.integers(0, 3))]
        return {value(7): value(depth + 1) for _ in range(rng.integers(0, 3))}

    def true_depth(v):
        if isinstance(v, list):
            return 1 + max((true_depth(x) for x in v), default=0)
        if isinstance(v, dict):
            return 1 + max((true_depth(x) for x in v.values()), default=0)
        return 0

    monkeypatch.setattr(_result, "_CHUNK", 5)
    for _ in range(500):
        v = value(0)
        assert json_depth(json.dumps(v).encode(), limit=10 ** 9) == true_depth(v), v


@pytest.mark.parametrize("key", ["calibration.provenance", "job", "some_new_key"])
def test_a_result_nested_100000_deep_is_refused_before_parsing(sim, tmp_path, capsys, key, no_figures):
    doc = json.loads((sim / "r.json").read_text())
    _set(doc, key, "@@")
    deep = "[" * 100_000 + "]" * 100_000
    p = tmp_path / "deep.json"
    p.write_text(json.dumps(doc).replace('"@@"', deep))
    for argv in _commands(sim, p, tmp_path):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"deep.json: nested more than {_result.MAX_DEPTH} deep" in err and "Traceback" not in err
    with pytest.raises(ValueError, match="nested more than"):
        load_calibration(p)


def test_a_file_past_the_size_bound_is_refused(sim, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(_result, "MAX_RESULT_BYTES", 1000)
    assert main(["export", str(sim / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "r.json: " in err and "larger than a result file can be (1,000 bytes" in err


def test_what_usblcal_writes_is_within_the_bounds(sim):
    for name in ("r.json", "l.json"):
        data = (sim / name).read_bytes()
        assert json_depth(data) <= _result.MAX_DEPTH // 4   # results nest 5-6 deep: much headroom
        assert len(data) < _result.MAX_RESULT_BYTES / 100


# ---- every reader, through the CLI and the API -------------------------------------------------

CLI_CASES = [
    ("calibration.covariance.neg", "calibration.covariance[0][0] (alpha_deg): a variance, negative"),
    ("result_version", "result_version must be one of 1, 2, got 99"),
    ("calibration.parameter_names", "calibration.parameter_names must be a list, got a string"),
    ("calibration.provenance", "calibration.provenance must be an object, got a string"),
    ("std_deg", "std_deg must be an object, got a string"),
    ("transponder_n", "transponder_n[0] must be a number, got a list"),
]


@pytest.mark.parametrize("case, says", CLI_CASES)
def test_every_reader_refuses_a_tampered_result_in_one_line(sim, tmp_path, capsys, case, says, no_figures):
    doc = json.loads((sim / "r.json").read_text())
    if case == "calibration.covariance.neg":
        doc["calibration"]["covariance"][0][0] *= -1
    else:
        _set(doc, case, {"result_version": 99, "calibration.parameter_names": "abc", "calibration.provenance": "me",
                         "std_deg": "x", "transponder_n": [[1], [2], [3]]}[case])
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    before = sorted(x.name for x in tmp_path.iterdir())
    for argv in _commands(sim, p, tmp_path):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"bad.json: {says}" in err, (argv, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert sorted(x.name for x in tmp_path.iterdir()) == before          # nothing written
    with pytest.raises(ValueError, match=re.escape(f"bad.json: {says}")):
        load_calibration(p)


def test_a_sound_result_reads_the_same_as_before(sim):
    for name in ("r.json", "l.json"):
        cal = load_calibration(sim / name)
        doc = json.loads((sim / name).read_text())
        assert cal.misalignment_deg == tuple(doc["calibration"]["misalignment_deg"])
        assert cal.sigma("alpha_deg") == pytest.approx(doc["calibration"]["covariance"][0][0] ** 0.5)


# ---- standard input ----------------------------------------------------------------------------

def _run(args: list[str], stdin: bytes | None = None, env: dict | None = None, cwd=None):
    import os
    e = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-m", "usblcal", *args], input=stdin, capture_output=True, env=e,
                          cwd=cwd, timeout=120)


def test_dash_reads_the_result_from_standard_input_in_every_reader(sim, tmp_path, monkeypatch, capsys, no_figures):
    data = (sim / "r.json").read_bytes()
    want = load_calibration(sim / "r.json").misalignment_deg

    def feed():
        from usblcal._result import _STDIN_CACHE
        _STDIN_CACHE.clear()
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))

    for argv in (["apply", str(sim / "s.csv"), "--calibration", "-"],
                 ["verify", str(sim / "s.csv"), "--calibration", "-", "--json", str(tmp_path / "v.json")],
                 ["report", "-", "--out", str(tmp_path / "rep.html")],
                 ["export", "-", "--json", str(tmp_path / "e.json"), "--current-alignment", "heading=0,pitch=0,roll=0"]):
        feed()
        rc = main(argv)
        out = capsys.readouterr()
        assert rc in (0, 1), (argv, out.err)          # verify: 1 when a check fails
        assert "error" not in out.err
    e = json.loads((tmp_path / "e.json").read_text())
    assert e["result"] == "standard input"
    assert (e["misalignment_deg"]["alpha"], e["misalignment_deg"]["beta"], e["misalignment_deg"]["gamma"]) == want
    assert json.loads((tmp_path / "v.json").read_text())["result_run_id"] == json.loads(data)["run_id"]
    # two inputs cannot both be standard input; the report needs a name for its output
    feed()
    assert main(["verify", "-", "--calibration", "-"]) == 2
    assert "SURVEY and --calibration both read standard input" in capsys.readouterr().err
    feed()
    assert main(["report", "-"]) == 2
    assert "give the report's name with --out" in capsys.readouterr().err


def test_a_tampered_result_on_standard_input_is_named_so(sim):
    doc = json.loads((sim / "r.json").read_text())
    doc["method"] = "magic"
    r = _run(["export", "-"], stdin=json.dumps(doc).encode())
    assert r.returncode == 2
    assert r.stderr.decode().strip() == ("usblcal export: error: standard input: method must be one of "
                                         "'line-iterative', 'lsq', 'boxin', 'given', got 'magic'")


# ---- options given twice -----------------------------------------------------------------------

def _single_valued(cmd: str) -> list[str]:
    import argparse

    from usblcal.cli import build_parser
    sub = build_parser()._subparsers._group_actions[0].choices[cmd]
    return [max(a.option_strings, key=len) for a in sub._actions
            if type(a).__name__ == "_StoreOnce" or (isinstance(a, argparse._StoreAction) and a.option_strings
                                                      and a.nargs not in ("*", "+"))]


def test_every_single_valued_option_of_every_command_given_twice_is_refused(capsys):
    from usblcal.cli import COMMANDS
    from usblcal.cli._commands import TABLE
    tried = 0
    for mod in COMMANDS:
        cmd = TABLE[mod][0]
        for opt in _single_valued(cmd):
            if opt == "--config":
                continue
            with pytest.raises(SystemExit) as e:
                main([cmd, opt, "1", opt, "2"])
            assert e.value.code == 2
            err = capsys.readouterr().err
            assert f"argument {opt}" in err, (cmd, opt, err)
            tried += 1
    assert tried > 100


def test_json_given_twice_is_refused_and_nothing_is_written(sim, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["export", str(sim / "r.json"), "--json", str(tmp_path / "a.json"), "--json", str(tmp_path / "b.json")])
    assert "argument --json: given twice" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ---- the console's encoding never loses a file ---------------------------------------------------

def test_a_label_the_console_cannot_encode_loses_no_output(sim, tmp_path):
    import polars as pl
    df = pl.read_csv(sim / "s.csv")
    df = df.with_columns(pl.col("line").str.replace("L1", "測線1"))
    df.write_csv(tmp_path / "u.csv")
    for stream in ("stdout", "stderr"):
        out = tmp_path / f"r_{stream}.json"
        args = ["calibrate", str(tmp_path / "u.csv"), TP, LA, "--json", str(out)]
        if stream == "stderr":
            args.append("-q")
        r = _run(args, env={"PYTHONIOENCODING": "cp1252"})
        assert r.returncode == 0, r.stderr.decode("cp1252")
        assert "測線1" in json.loads(out.read_text(encoding="utf-8"))["lines_used"]
        text = (r.stdout + r.stderr).decode("cp1252")
        assert "UnicodeEncodeError" not in text
        if stream == "stderr":                     # -q: the warnings alone, each once, escaped
            assert r.stdout == b"" and text.count("warning: 8 line(s) (\\u6e2c\\u7dda1, L2") == 1, text
    assert "\\u6e2c\\u7dda1" in _run(["calibrate", str(tmp_path / "u.csv"), TP, LA],
                                      env={"PYTHONIOENCODING": "cp1252"}).stdout.decode("cp1252")
    # a table to standard output, on the same console
    r = _run(["apply", str(tmp_path / "u.csv"), "--calibration", str(sim / "r.json"), "--out", "-"],
             env={"PYTHONIOENCODING": "ascii"})
    assert r.returncode == 0 and b"\\u6e2c\\u7dda1" in r.stdout


# ---- control characters in the HTML --------------------------------------------------------------

@pytest.mark.parametrize("ch", ["\x00", "\x1b", "\x07", "\x7f", "\x85", "\u202e", "\u200b"])
def test_a_control_character_in_a_label_never_reaches_the_html_raw(sim, tmp_path, ch, no_figures):
    import polars as pl
    df = pl.read_csv(sim / "s.csv").with_columns(pl.col("line").str.replace("L2", f"L{ch}2"))
    df.write_csv(tmp_path / "c.csv")
    assert main(["calibrate", str(tmp_path / "c.csv"), TP, LA, "--json", str(tmp_path / "c.json"),
                 "--report", str(tmp_path / "c.html")]) == 0
    page = (tmp_path / "c.html").read_text(encoding="utf-8")
    assert ch not in page
    esc = "\\x" + f"{ord(ch):02x}" if ord(ch) < 0x100 else "\\u" + f"{ord(ch):04x}"
    assert f"L{esc}2" in page
    # the JSON keeps the label as it was read (json escapes it), and reads back
    assert f"L{ch}2" in json.loads((tmp_path / "c.json").read_text())["lines_used"]
    load_calibration(tmp_path / "c.json")


# ---- non-finite values that could reach an output ------------------------------------------------

def test_a_transponder_not_below_the_transceiver_is_refused_before_the_fit(tmp_path, capsys):
    # a survey whose fixes agree with a transponder 2 m down, above the transceiver at about -4 m
    assert main(["simulate", "--out", str(tmp_path / "sh.csv"), "--seed", "5", "--depth", "2", "--size", "300"]) == 0
    capsys.readouterr()
    for extra in ([], ["--method", "lsq"]):
        for out in (["--json", str(tmp_path / "sh.json")], ["--report", str(tmp_path / "sh.html")]):
            rc = main(["calibrate", str(tmp_path / "sh.csv"), "--transponder=163780.57,2489603.35,-2", LA,
                       *extra, *out])
            err = capsys.readouterr().err
            assert rc == 2 and "[transponder-above-transceiver]" in err and "mean height -3.99 m" in err, err
    assert not (tmp_path / "sh.json").exists() and not (tmp_path / "sh.html").exists()
    # 1 m deeper than the transceiver is a geometry (weak, but finite)
    from usblcal.read.survey import read_survey
    from usblcal.verify.sanity import check_inputs
    s = read_survey(tmp_path / "sh.csv")
    codes = {f.code for f in check_inputs(s, (163780.57, 2489603.35, -5.0), (3.5, -2.0, -7.0))}
    assert "transponder-above-transceiver" not in codes


def test_the_json_writers_write_a_non_finite_value_as_null_as_the_report_shows_it(tmp_path, caplog):
    from usblcal._io import json_text, write_json_atomic
    from usblcal._text import MISSING
    from usblcal.report._markup import num
    obj = {"a": 1.5, "b": [float("inf"), 2.0], "c": {"d": float("nan")}}
    with caplog.at_level("WARNING"):
        text = json_text(obj, stamp=False, name="x.json")
    assert json.loads(text) == {"a": 1.5, "b": [None, 2.0], "c": {"d": None}}
    assert "x.json: 2 value(s) not finite, written as null: b[0], c.d" in caplog.text
    write_json_atomic(tmp_path / "x.json", obj, stamp=False)
    assert json.loads((tmp_path / "x.json").read_text())["b"] == [None, 2.0]
    assert num(float("inf")) == num(None) == MISSING      # the report: the one placeholder for both
    # what a reader then makes of it: a null where a value is needed is refused, naming the key
    doc = {"calibration": {"misalignment_deg": [1.0, None, 2.0]}}
    with pytest.raises(ResultError, match=r"calibration\.misalignment_deg\[1\] must be a number, got null"):
        check_result(doc)


def _report_and_export_read_or_refuse(doc: dict, folder: Path, capsys, what) -> int:
    """Write ``doc`` and run report and export on it: each reads it (exit 0, or 3 for a
    result whose checks say it is no calibration) or refuses it in one line naming the
    file (or "the result's" block), exit 2, never a traceback. The number of runs."""
    p = folder / "m.json"
    p.write_text(json.dumps(doc))
    argvs = (["report", str(p), "--out", str(folder / "m.html")], ["export", str(p)])
    for argv in argvs:
        rc = main(argv)
        err = capsys.readouterr().err
        names = "m.json: " in err or "the result's " in err        # local_conventions: "the result's ..."
        assert rc in (0, 3) or (rc == 2 and len(err.strip().splitlines()) == 1 and names
                                and "Traceback" not in err), (what, argv[0], rc, err)
    return len(argvs)


def _key_paths(d: dict, where: str = "", depth: int = 2):
    for k, v in d.items():
        p = f"{where}.{k}" if where else k
        yield p
        if isinstance(v, dict) and depth > 1:
            yield from _key_paths(v, p, depth - 1)


@pytest.mark.parametrize("name", ["r.json", "l.json"])
def test_report_and_export_of_any_key_given_any_type_never_trace_back(sim, tmp_path, capsys, name, no_figures):
    """The class of 'report alone breaks on std_deg: "x"': every key two levels deep, deleted
    or given a value of another kind, is read or refused in one line, never a traceback."""
    base = json.loads((sim / name).read_text())
    runs = 0
    for path in _key_paths(base):
        for value in ("del", "x", [1]):
            doc = copy.deepcopy(base)
            *parents, last = path.split(".")
            d = doc
            for p in parents:
                d = d[p]
            if value == "del":
                del d[last]
            else:
                d[last] = value
            runs += _report_and_export_read_or_refuse(doc, tmp_path, capsys, (path, value))
    assert runs > 200


def test_the_verification_and_conventions_files_are_bounded_too(sim, tmp_path, capsys, no_figures):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 50_000 + "]" * 50_000)
    assert main(["report", str(sim / "r.json"), "--out", str(tmp_path / "x.html"), "--verification", str(deep)]) == 2
    assert "deep.json: nested more than 32 deep: not a verification file of usblcal" in capsys.readouterr().err
    assert main(["export", str(sim / "r.json"), "--conventions", str(deep)]) == 2
    assert "deep.json: nested more than 32 deep: not a conventions file of usblcal" in capsys.readouterr().err
    (tmp_path / "list.json").write_text("[1, 2]")
    assert main(["report", str(sim / "r.json"), "--out", str(tmp_path / "x.html"), "--verification",
                 str(tmp_path / "list.json")]) == 2
    assert "list.json: not the checks of usblcal verify --json" in capsys.readouterr().err


def test_the_api_refuses_a_transponder_not_below_the_transceiver_before_the_fit(tmp_path):
    from usblcal import calibrate
    from usblcal.read.survey import read_survey
    assert main(["simulate", "--out", str(tmp_path / "sh.csv"), "--seed", "5", "--depth", "2", "--size", "300"]) == 0
    s = read_survey(tmp_path / "sh.csv")
    for method in ("line", "lsq"):
        with pytest.raises(ValueError, match=r"^\[transponder-above-transceiver\] the transponder's height U = -2\.00"):
            calibrate(s, (163780.57, 2489603.35, -2.0), (3.5, -2.0, -7.0), method=method)
    run = calibrate(s, (163780.57, 2489603.35, -5.0), (3.5, -2.0, -7.0))       # 1 m below: finite
    assert all(np.isfinite(run.calibration.misalignment_deg))


def test_a_strict_narrow_stream_in_process_gets_each_message_once_escaped(sim, tmp_path, monkeypatch):
    """stdout and stderr both strict cp1252 (Python's own stderr is lenient; a wrapper, a
    log capture or a batch's may not be): -q's warnings and the normal output alike."""
    import polars as pl
    pl.read_csv(sim / "s.csv").with_columns(pl.col("line").str.replace("L1", "測線1")).write_csv(tmp_path / "u.csv")
    for quiet in (True, False):
        bufs = {k: io.BytesIO() for k in ("out", "err")}
        streams = {k: io.TextIOWrapper(b, encoding="cp1252", errors="strict", write_through=True)
                   for k, b in bufs.items()}          # kept: a collected wrapper closes its buffer
        monkeypatch.setattr(sys, "stdout", streams["out"])
        monkeypatch.setattr(sys, "stderr", streams["err"])
        out = tmp_path / f"q{quiet}.json"
        rc = main(["calibrate", str(tmp_path / "u.csv"), TP, LA, "--json", str(out)] + (["-q"] if quiet else []))
        monkeypatch.undo()
        text = {k: b.getvalue().decode("cp1252") for k, b in bufs.items()}
        assert rc == 0 and "測線1" in json.loads(out.read_text(encoding="utf-8"))["lines_used"], text
        where = text["err"] if quiet else text["out"]
        assert where.count("warning: 8 line(s) (\\u6e2c\\u7dda1, L2") == 1, where


@pytest.mark.parametrize("data, says", [
    (b"", "not a JSON file"),
    (b"\xff\xfe{}", "not UTF-8 text (byte 1)"),
    (b"[1, 2]", "not a usblcal result (a JSON object with a calibration block), got a list"),
    (b'"x"', "got a string"),
    (b"{}", "not a usblcal result (missing 'alpha_deg')"),
    (b'{"calibration": {}}', "not a usblcal result (missing 'calibration.misalignment_deg')"),
    (b'{"result_version": 2, "alpha_deg": 1, "beta_deg": 2, "gamma_deg": 3}', "result_version 2 needs the "
                                                                               "calibration block"),
])
def test_a_file_that_is_no_result_is_refused_naming_why(data, says):
    with pytest.raises(ResultError) as e:
        parse_result(data, source="f.json")
    assert str(e.value).startswith("f.json: ") and says in str(e.value)


def test_a_bom_is_read(sim):
    data = (sim / "r.json").read_bytes()
    assert parse_result(b"\xef\xbb\xbf" + data, source="r.json")["run_id"] == json.loads(data)["run_id"]


def test_standard_input_is_read_once_per_run(sim, tmp_path, monkeypatch, capsys):
    """Two runs in one process each read their own standard input."""
    for method in ("line-iterative", "lsq"):
        name = "r.json" if method == "line-iterative" else "l.json"
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO((sim / name).read_bytes())))
        assert main(["export", "-", "--json", str(tmp_path / f"{name}.out"),
                     "--current-alignment", "heading=0,pitch=0,roll=0"]) == 0
        assert json.loads((tmp_path / f"{name}.out").read_text())["misalignment_deg"]["alpha"] == \
            json.loads((sim / name).read_text())["alpha_deg"]


@pytest.mark.parametrize("ch", ["\x00", "\x1b", "\x7f", "\x9b"])
def test_a_control_character_in_a_label_never_reaches_a_csv_raw(sim, tmp_path, capsys, ch):
    import polars as pl
    df = pl.read_csv(sim / "s.csv").with_columns(pl.col("line").str.replace("L2", f"L{ch}2"))
    df.write_csv(tmp_path / "c.csv")
    esc = f"L\\x{ord(ch):02x}2"
    assert main(["apply", str(tmp_path / "c.csv"), "--calibration", str(sim / "r.json"),
                 "--out", str(tmp_path / "p.csv")]) == 0
    text = (tmp_path / "p.csv").read_text(encoding="utf-8")
    assert ch not in text and esc in text
    # to standard output the same; Parquet keeps the label as read (a typed string)
    capsys.readouterr()
    assert main(["apply", str(tmp_path / "c.csv"), "--calibration", str(sim / "r.json"), "--out", "-"]) == 0
    out = capsys.readouterr().out
    assert ch not in out and esc in out
    assert main(["apply", str(tmp_path / "c.csv"), "--calibration", str(sim / "r.json"),
                 "--out", str(tmp_path / "p.parquet")]) == 0
    assert f"L{ch}2" in set(pl.read_parquet(tmp_path / "p.parquet")["line"].to_list())


DEEPER = [("job", {"vessel": 5}), ("job", {"systems": "x"}), ("job", {"systems": [1]}),
          ("thresholds", {"calibration": {"residual_sd_m": "x"}}), ("thresholds", {"verify": {"reference": 5}}),
          ("sanity", {"verdict": "not a calibration", "findings": [1]}), ("sanity", {"verdict": 5}),
          ("sanity", {"verdict": "not a calibration", "findings": [{"code": [1], "severity": "error"}]}),
          ("local_conventions", {"kongsberg": {"x": 1}}), ("local_conventions", {"kongsberg": 1}),
          ("survey_fingerprint", {"n_fixes": -1}), ("survey_reading", "x"),
          ("sound_speed", {"model": "x", "geometry": [1]}), ("lines", [{"line": "L1", "history": [1]}]),
          ("lines", [{"line": 5}]), ("lines_used", [5]), ("warnings", "x"), ("transponder_given", [1, 2]),
          ("run_id", 5), ("usblcal_version", [1])]


@pytest.mark.parametrize("key, value", DEEPER, ids=[f"{k}={v!r}"[:40] for k, v in DEEPER])
def test_values_deeper_in_a_block_never_trace_back(sim, tmp_path, capsys, key, value, no_figures):
    doc = json.loads((sim / "r.json").read_text())
    doc[key] = value
    _report_and_export_read_or_refuse(doc, tmp_path, capsys, (key, value))
