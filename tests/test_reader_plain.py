"""A plain CSV table is read without polars (usblcal.read._table, issue 14): the values, the
reading's metadata, the warnings and every error are those of polars' reading of the same
file, which serves every table that is not plain or has anything to report."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest

from usblcal.read import _table
from usblcal.read._table import _PLAIN_NUMBERS, SurveyError
from usblcal.read.pings import read_pings, write_pings
from usblcal.read.svp import read_svp
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings


def _both(monkeypatch, read, path, **kw):
    """(result or error, warnings) of ``read(path, **kw)`` without and with polars' reading
    forced, and whether the first reading used polars."""
    out = []
    for plain in (True, False):
        monkeypatch.setattr(_table, "_PLAIN_CSV", plain)
        used = []
        real = pl.scan_csv
        monkeypatch.setattr(pl, "scan_csv", lambda *a, used=used, real=real, **k: used.append(1) or real(*a, **k))
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            try:
                got = read(path, **kw)
            except SurveyError as exc:
                got = exc
        monkeypatch.setattr(pl, "scan_csv", real)
        out.append((got, [str(x.message) for x in w], bool(used)))
    return out


def _same(a, b) -> None:
    if isinstance(a, Exception) or isinstance(b, Exception):
        assert type(a) is type(b) and str(a) == str(b), (a, b)
        assert (a.row, a.column, a.file_line) == (b.row, b.column, b.file_line)
        return
    fields = [k for k in vars(a) if k not in ("meta", "source")]
    for k in fields:
        x, y = getattr(a, k), getattr(b, k)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, k
            assert np.array_equal(x.view(np.uint8) if x.dtype.kind == "f" else x,
                                  y.view(np.uint8) if y.dtype.kind == "f" else y), k      # bit for bit
        else:
            assert x == y, k
    assert a.meta == b.meta and a.source == b.source


def _check(monkeypatch, read, path, *, plain: bool | None = None, **kw):
    (a, wa, used_a), (b, wb, _) = _both(monkeypatch, read, path, **kw)
    _same(a, b)
    assert wa == wb
    if plain is not None:
        assert used_a is not plain, "read by polars" if plain else "read without polars"
    return a


@pytest.fixture(scope="module")
def ping_text(tmp_path_factory):
    prof = layered_profile("strong", 600.0)
    sc = PingScenario([PingTransponder("T1", (0.0, 0.0, -500.0), 0.01), PingTransponder("7", (90.0, 0.0, -510.0),
                                                                                        0.01)],
                      radii_m=(0.0, 300.0), pings_per_circle=6)
    sim = simulate_pings(sc, prof, np.random.default_rng(5))
    return write_pings(sim.pings, tmp_path_factory.mktemp("p") / "p.csv").read_text()


def _write(tmp_path, text: str, name: str = "t.csv"):
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return p


def _edit(text: str, row: int, col: str, value: str) -> str:
    lines = text.split("\n")
    names = lines[0].split(",")
    cells = lines[row + 1].split(",")
    cells[names.index(col)] = value
    lines[row + 1] = ",".join(cells)
    return "\n".join(lines)


def test_a_plain_ping_table_is_read_without_polars_with_the_same_result(ping_text, tmp_path, monkeypatch):
    got = _check(monkeypatch, read_pings, _write(tmp_path, ping_text), plain=True)
    assert len(got) == 24 and got.meta["reading"]["kind"] == "csv"
    _check(monkeypatch, read_pings, _write(tmp_path, ping_text.rstrip("\n"), "no_end.csv"), plain=True)
    lines = ping_text.split("\n")
    text = "\n".join([lines[0].upper().replace("TRAVEL_TIME", " Travel_Time "), *lines[1:]])
    _check(monkeypatch, read_pings, _write(tmp_path, text, "case.csv"), plain=True)
    semi = ping_text.replace(",", ";")
    _check(monkeypatch, read_pings, _write(tmp_path, semi, "semi.csv"), plain=True)
    extra = "\n".join([lines[0] + ",note,time_rxx", *(x + ",a b,1" for x in lines[1:] if x), ""])
    got = _check(monkeypatch, read_pings, _write(tmp_path, extra, "extra.csv"), plain=True)
    assert got.meta["reading"]["ignored_columns"] == ["note", "time_rxx"]
    commented = "\n".join(["# a cast", "#", lines[0], *lines[1:4], "# a break", *lines[4:]])
    _check(monkeypatch, read_pings, _write(tmp_path, commented, "comments.csv"), plain=True, comment_prefix="#")
    _check(monkeypatch, read_pings, _write(tmp_path, ping_text, "rad.csv"), angle_units="rad")
    _check(monkeypatch, read_pings, _write(tmp_path, ping_text, "map.csv"),
           columns={"travel_time": "time_rx", "time_rx": ""})


@pytest.mark.parametrize("value", [".5", "1.", "+1.25e0", "1.5E+00", "0001.5", "1.4999999999999999999999", "1.5e-0"])
def test_numbers_written_otherwise_are_read_alike(ping_text, tmp_path, monkeypatch, value):
    text = _edit(_edit(ping_text, 2, "travel_time", value), 3, "heading_tx", value.replace("1", "3"))
    _check(monkeypatch, read_pings, _write(tmp_path, text), plain=True)


@pytest.mark.parametrize("col, value", [
    ("travel_time", ""), ("travel_time", "nan"), ("travel_time", "inf"), ("travel_time", "-1"), ("travel_time", "0"),
    ("travel_time", "31"), ("travel_time", "1_0"), ("travel_time", " 1.5"), ("travel_time", "1e999"),
    ("travel_time", "abc"), ("heading_tx", "400"), ("time_tx", "2010-04-20T03:15:02.5Z"), ("time_tx", "1e11"),
    ("time_tx", "03:15:02"), ("time_rx", "0"), ("transponder", ""), ("transponder", " T1"), ("transponder", "x" * 65),
    ("easting_tx", "1,5"), ("height_tx", "٣")])
def test_a_value_to_report_is_reported_as_polars_reading_reports_it(ping_text, tmp_path, monkeypatch, col, value):
    got = _check(monkeypatch, read_pings, _write(tmp_path, _edit(ping_text, 4, col, value)))
    # spaces are stripped, and a heading of 400 degrees is a heading: read by polars all the same
    assert isinstance(got, SurveyError) is (value not in (" 1.5", "400", " T1")), (col, value)


@pytest.mark.parametrize("change", ["crlf", "bom", "quotes", "blank", "short", "long", "dup", "empty_name",
                                    "no_rows", "trailing_delim", "latin1", "nul"])
def test_tables_that_are_not_plain_are_read_by_polars_alike(ping_text, tmp_path, monkeypatch, change):
    lines = ping_text.rstrip("\n").split("\n")
    text: str | bytes = {
        "crlf": "\r\n".join(lines) + "\r\n",
        "bom": "\ufeff" + ping_text,
        "quotes": "\n".join([lines[0], *lines[1:3], lines[3].replace("T1", '"T1"', 1), *lines[4:]]),
        "blank": "\n".join([*lines[:3], "", *lines[3:]]),
        "short": "\n".join([*lines[:3], lines[3].rsplit(",", 1)[0], *lines[4:]]),
        "long": "\n".join([*lines[:3], lines[3] + ",9", *lines[4:]]),
        "dup": "\n".join([lines[0].replace("roll_rx", "roll_tx"), *lines[1:]]),
        "empty_name": "\n".join([lines[0] + ",", *(x + ",1" for x in lines[1:])]),
        "no_rows": lines[0] + "\n",
        "trailing_delim": "\n".join([lines[0] + ",", *(x + "," for x in lines[1:])]),
        "latin1": ("\n".join([lines[0] + ",note", *(x + ",caf\xe9" for x in lines[1:])])).encode("latin-1"),
        "nul": "\n".join([lines[0], *lines[1:3], lines[3].replace("T1", "T1\x00", 1), *lines[4:]]),
    }[change]
    _check(monkeypatch, read_pings, _write(tmp_path, text), plain=False)


def test_the_profile_plain_and_not(tmp_path, monkeypatch):
    ok = "depth,speed\n0,1500.5\n10,1499.25\n20.5,1498\n"
    _check(monkeypatch, read_svp, _write(tmp_path, ok), plain=True)
    _check(monkeypatch, read_svp, _write(tmp_path, ok.replace("speed", "sped"), "near.csv"))
    for bad in ("depth,speed\n0,1500\n-1,1490\n", "depth,speed\n0,1500\n10,9000\n", "depth,speed\n0,1500\n",
                "depth,speed\n10,1500\n0,1490\n", "Depth;Speed\n0;1500,5\n10;1499\n", "depth\tspeed\n0\t1500\n1\tx\n"):
        _check(monkeypatch, read_svp, _write(tmp_path, bad, "bad.csv"))
    _check(monkeypatch, read_svp, _write(tmp_path, "depth;speed\n0;1500,5\n10;1499\n", "dc.csv"), plain=False,
           decimal_comma=True)


def test_plain_numbers_are_the_numbers_polars_reads():
    rng = np.random.default_rng(7)
    texts = []
    for _ in range(3000):
        x = float(rng.standard_normal() * 10.0 ** rng.integers(-12, 12))
        texts += [repr(x), f"{x:.17g}", f"{x:.3e}", f"{x:.25f}", f"{abs(x):.0f}.", f"+{abs(x)}".replace("+-", "-")]
    texts += ["0", "-0", "00", ".0", "0.", "1e-400", "1e308", "2.2250738585072011e-308", "4.9e-324",
              "123456789012345678901234567890.5"]
    assert all(_PLAIN_NUMBERS.match(t) for t in texts) and _PLAIN_NUMBERS.match("\n".join(texts))
    theirs = pl.Series(texts).cast(pl.Float64, strict=True).to_numpy()
    mine = np.array([float(t) for t in texts])
    assert np.array_equal(mine.view(np.uint8), theirs.view(np.uint8))
    for t in ("nan", "inf", "-inf", "1_0", " 1", "1 ", "", ".", "e5", "1e", "1.2.3", "--1", "0x10", "١", "1,5"):
        assert not _PLAIN_NUMBERS.match(t) and not _PLAIN_NUMBERS.match(f"1\n{t}\n2"), t


def test_the_lazy_polars_is_polars():
    from usblcal._lazy import lazy_module
    stand_in = lazy_module("no_such_module_here")
    with pytest.raises(ModuleNotFoundError):
        stand_in.anything  # noqa: B018
    assert lazy_module("polars") is pl
