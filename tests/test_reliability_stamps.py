"""Issue 20, "nothing lost", for the times of a raw log: one glitched stamp costs that record,
not the rest of the stream.

The class: every telegram family and time source the ingest reads (a sentence's time of day
dated by ZDA, by the logger's date or by ``--date``; a logger stamp; a ZDA's own time and
date), a glitch forwards and backwards, at the first record, the last and two in a row; a real
midnight rollover still rolls the date and a real clock step is kept and counted.
"""

from __future__ import annotations

import numpy as np
import pytest
from ingest_sim import simulate_logs

from usblcal.read.telegrams import ReaderOptions, ReadSettings, read_log_text
from usblcal.read.telegrams import writer as w
from usblcal.read.telegrams.parse import compiled_available
from usblcal.read.telegrams.timing import BACKWARDS, DUPLICATE, JUMP, KEEP, LOOKAHEAD, OVERLAP, STEP, order_decisions

ENGINES = ["compiled", "numpy"] if compiled_available() else ["numpy"]
T0 = 1797206400.0 + 8 * 3600 + 37 * 60          # 2026-12-14T08:37:00Z
N = 120


# ----------------------------------------------------------------------------- the rule itself

@pytest.mark.parametrize("t,codes", [
    ([1, 2, 99, 3, 4, 5], [KEEP, KEEP, JUMP, KEEP, KEEP, KEEP]),                  # forward glitch
    ([1, 2, -5, 3, 4, 5], [KEEP, KEEP, BACKWARDS, KEEP, KEEP, KEEP]),             # backward glitch
    ([99, 1, 2, 3, 4], [JUMP, KEEP, KEEP, KEEP, KEEP]),                           # at the first record
    ([-86400, 1, 2, 3, 4], [JUMP, KEEP, KEEP, KEEP, KEEP]),                       # first, a day early
    ([1, 2, 3, 4, 99], [KEEP, KEEP, KEEP, KEEP, JUMP]),                           # at the last, unconfirmed
    ([1, 2, 3, 4, -99], [KEEP, KEEP, KEEP, KEEP, BACKWARDS]),
    ([1, 2, 99, 98, 3, 4, 5, 6], [KEEP, KEEP, JUMP, JUMP, KEEP, KEEP, KEEP, KEEP]),   # two in a row
    ([1, 2, 99, 100, 3, 4, 5, 6], [KEEP, KEEP, JUMP, JUMP, KEEP, KEEP, KEEP, KEEP]),
    ([1, 2, 3, -5, -4, 4, 5, 6], [KEEP, KEEP, KEEP, BACKWARDS, BACKWARDS, KEEP, KEEP, KEEP]),
    ([99, 99.5, 1, 2, 3, 4, 5], [JUMP, JUMP, KEEP, KEEP, KEEP, KEEP, KEEP]),
    ([1, 2, 99, 99.5, 100, 3, 4, 5, 6, 7], [KEEP, KEEP] + [JUMP] * 3 + [KEEP] * 5),   # three in a row
    ([1, 2, 3, -9, -8, -7, 4, 5, 6, 7, 8], [KEEP] * 3 + [BACKWARDS] * 3 + [KEEP] * 5),
    ([1, 2, 99, 99.5, 100, 100.5, 3, 4, 5, 6, 7, 8], [KEEP, KEEP] + [OVERLAP] * 4 + [STEP] + [KEEP] * 5),  # four
    ([1, 2, 3, 1000, 1001, 1002, 1003, 1004], [KEEP, KEEP, KEEP, STEP, KEEP, KEEP, KEEP, KEEP]),   # step forward
    ([1000, 1001, 1002, 900, 901, 902, 903, 904], [OVERLAP] * 3 + [STEP] + [KEEP] * 4),          # step back
    ([1, 2, 2, 3], [KEEP, KEEP, DUPLICATE, KEEP]),
    ([0, 7200], [KEEP, KEEP]),                                                    # sparse: no jump
    ([0, 7200, 14400, 21600], [KEEP] * 4),
    ([0, 1000, 1001, 1002, 1003], [JUMP] + [KEEP] * 4),                           # first, far from the rest
])
def test_order_decisions(t, codes):
    code, steps = order_decisions(np.array(t, float))
    assert code.tolist() == codes
    assert steps.tolist() == [i for i, c in enumerate(codes) if c == STEP]


def test_order_decisions_keep_a_strictly_increasing_stream_and_cost_a_glitch_one_record():
    rng = np.random.default_rng(20)
    for _ in range(200):
        t = np.cumsum(rng.uniform(0.05, 2.0, 300))
        k = rng.choice(300, size=int(rng.integers(1, 4)), replace=False)
        k = k[np.min(np.abs(k[:, None] - k[None, :]) + 99 * np.eye(k.size, dtype=int), axis=1) > LOOKAHEAD]
        t[k] += rng.choice([-1, 1], k.size) * rng.uniform(3600, 40000, k.size)
        code, _ = order_decisions(t)
        kept = (code == KEEP) | (code == STEP)
        assert np.flatnonzero(~kept).tolist() == sorted(k.tolist())
        assert np.all(np.diff(t[kept]) > 0)
    t = rng.permutation(np.arange(5000.0))           # no order at all: still increasing, still fast
    code, _ = order_decisions(t)
    kept = (code == KEEP) | (code == STEP)
    assert np.all(np.diff(t[kept]) > 0)


# ----------------------------------------------------------------------------- every time source in a log

def _stamp(t):
    return w.prefix(["x"] * len(t), t, "iso")


def _log(kind: str, tt: np.ndarray, tl: np.ndarray, zda_every: int = 10) -> tuple[str, str]:
    """A log of ``kind`` records at the sentence times ``tt`` and logger stamps ``tl``; ZDA every
    ``zda_every`` records (0: none). Returns (text, layout)."""
    n = tt.size
    lat, lon = np.full(n, 22.5), np.full(n, 120.0)
    sent = {"GGA": lambda: w.gga(tt, lat, lon, np.full(n, 10.0), np.full(n, 20.0)),
            "PSIMSSB": lambda: w.psimssb(tt, "B01", np.full(n, 12.5), np.full(n, -3.25), np.full(n, 297.0)),
            "PASHR": lambda: w.pashr(tt, np.full(n, 45.0), np.full(n, 1.0), np.full(n, 2.0), np.zeros(n)),
            "HDT": lambda: w.hdt(np.full(n, 45.0)),
            "ZDA": lambda: w.zda(tt),
            "PTSAX": lambda: [w.sentence(f"PTSAX,{k},{h},{z.split(',')[2]},{z.split(',')[3]},{z.split(',')[4]},3,"
                                         "10.00,-4.00,1,250.00,1,248.0")
                              for k, (h, z) in enumerate(zip(w.hhmmss(tt, 3), w.zda(tt)))],
            "USBLLONG": lambda: [f"USBLLONG,{1000 + k + 0.5:.3f},{1000 + k:.3f},2,10.0000,-4.0000,250.0000,0,0,0,0,0,0,"
                                 "170000,-50,200,0.5" for k in range(n)]}[kind]()
    lines, stamps = [], []
    for k in range(n):
        if zda_every and k % zda_every == 0 and kind != "ZDA":
            lines.append(w.zda(np.array([T0 + k]))[0])
            stamps.append(T0 + k)
        lines.append(sent[k])
        stamps.append(tl[k])
    return "\n".join(w.prefix(lines, np.array(stamps), "iso")) + "\n", "iso"


SOURCES = {   # name: (telegram, where the glitch goes, ZDA every, ReadSettings extra)
    "GGA dated by ZDA": ("GGA", "sentence", 10, {}),
    "PSIMSSB dated by ZDA": ("PSIMSSB", "sentence", 10, {}),
    "PASHR dated by ZDA": ("PASHR", "sentence", 10, {}),
    "GGA dated by the logger": ("GGA", "sentence", 0, {}),
    "GGA dated by a glitched logger date": ("GGA", "logger date", 0, {}),
    "GGA dated by --date": ("GGA", "sentence", 0, {"layout": "bare", "date": "2026-12-14"}),
    "HDT logger stamps": ("HDT", "logger", 0, {}),
    "GGA on logger stamps": ("GGA", "logger", 10, {"streams": {"GGA": {"source": "logger"}}}),
    "ZDA times": ("ZDA", "sentence", 0, {}),
    "PTSAX own dates": ("PTSAX", "sentence", 0, {}),
    "USBLLONG modem clock on logger stamps": ("USBLLONG", "logger", 0, {}),
}
DATED = ("ZDA", "PTSAX")
GLITCHES = {"+3 h": 3 * 3600.0, "-3 h": -3 * 3600.0, "+20 min": 1200.0, "-1 day": -86400.0, "+1 day": 86400.0}
WHERE = {"first": [0], "middle": [57], "last": [N - 1], "two in a row": [40, 41], "two apart": [20, 90]}


def _settings(extra: dict, engine: str) -> ReadSettings:
    from usblcal.read.telegrams import StreamSettings
    extra = dict(extra)
    layout = extra.pop("layout", "iso")
    streams = {k: StreamSettings(time_source=v["source"]) for k, v in extra.pop("streams", {}).items()}
    opts = ReaderOptions(ptsax_frame="raw", ptsax_transceiver_depth=0.0, evologics_axes="rfu")
    return ReadSettings(layout=layout, policy="skip", engine=engine, streams=streams, options=opts, **extra)


def _read(source: str, tt, tl, engine):
    kind, _, zda_every, extra = SOURCES[source]
    text, _ = _log(kind, tt, tl, zda_every)
    if extra.get("layout") == "bare":
        text = "\n".join(ln.split(" ", 1)[1] for ln in text.splitlines()) + "\n"
    d = read_log_text(text, _settings(extra, engine))
    return kind, d


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("where", list(WHERE))
@pytest.mark.parametrize("glitch", list(GLITCHES))
@pytest.mark.parametrize("source", list(SOURCES))
def test_a_glitched_time_costs_that_record_only(source, glitch, where, engine):
    kind, place, _, extra = SOURCES[source]
    if place == "sentence" and kind not in DATED and abs(GLITCHES[glitch]) == 86400.0:
        pytest.skip("a time of day without its date cannot be a day off")
    tt = T0 + np.arange(N, dtype=float)
    tl = tt + 0.01
    bad = WHERE[where]
    if place == "sentence":
        tt[bad] += GLITCHES[glitch]
    else:
        tl[bad] += GLITCHES[glitch]
    if place == "logger date" and abs(GLITCHES[glitch]) < 43200:
        bad = []                 # a stamp hours off still gives the time of day its right date
    kind, d = _read(source, tt, tl, engine)
    got = d.tables[kind]
    assert got.height == N - len(bad), d.summary.bad
    assert sorted(got.get_column("lineno").to_list()) == got.get_column("lineno").to_list()
    times = got.get_column("time").to_numpy()
    good = np.delete(np.arange(N, dtype=float), bad)
    offset = (0.01 if place == "logger" else 0.0) - (0.5 if kind == "USBLLONG" else 0.0)   # the modem's delay
    np.testing.assert_allclose(times, T0 + good + offset, atol=1e-6)
    s = d.summary
    assert sum(s.bad.get(r, 0) for r in ("time_jump", "time_backwards")) == len(bad), s.bad
    assert not s.decisions, s.decisions
    assert s.lines == s.blank + s.n_bad + sum(s.records.values())


@pytest.mark.parametrize("engine", ENGINES)
def test_a_glitched_zda_date_dates_nothing(engine):
    """A ZDA a day off (its day field) is refused, and the records after it are dated by the
    ZDA before it."""
    text, _ = _log("GGA", T0 + np.arange(N, dtype=float), T0 + np.arange(N) + 0.01, 10)
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if "ZDA" in ln and i > 30)
    lines[k] = lines[k].split(" ", 1)[0] + " " + w.zda(np.array([T0 + 86400.0 + 40]))[0]
    d = read_log_text("\n".join(lines) + "\n", ReadSettings(layout="iso", policy="skip", engine=engine))
    np.testing.assert_allclose(d.tables["GGA"].get_column("time").to_numpy(), T0 + np.arange(N), atol=1e-6)
    assert d.summary.bad == {"time_jump": 1}


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("source", ["GGA dated by ZDA", "GGA dated by --date", "GGA dated by the logger"])
def test_a_real_midnight_rollover_still_rolls_the_date(source, engine):
    midnight = 1797206400.0
    tt = midnight - 60.0 + np.arange(N, dtype=float)
    kind, _, zda_every, extra = SOURCES[source]
    text, _ = _log(kind, tt, tt + 0.01, 0)
    if zda_every:          # ZDAs of the same times
        lines = text.splitlines()
        zda = w.prefix(w.zda(tt[::10]), tt[::10], "iso")
        lines = [x for pair in zip(zda, *[lines[i::10] for i in range(10)]) for x in pair]
        text = "\n".join(lines) + "\n"
    if extra.get("layout") == "bare":
        text = "\n".join(ln.split(" ", 1)[1] for ln in text.splitlines()) + "\n"
        extra = dict(extra, date="2026-12-13")
    d = read_log_text(text, _settings(extra, engine))
    np.testing.assert_allclose(d.tables["GGA"].get_column("time").to_numpy(), tt, atol=1e-6)
    assert d.summary.n_bad == 0
    assert d.summary.decisions == ({"midnight_rollover": 1} if "date" in extra else {})


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("source", ["GGA dated by ZDA", "HDT logger stamps", "PSIMSSB dated by ZDA"])
@pytest.mark.parametrize("step", [600.0, -20.0])
def test_a_real_clock_step_is_kept_and_counted(source, step, engine):
    tt = T0 + np.arange(N, dtype=float)
    tt[50:] += step
    kind, place, _, extra = SOURCES[source]
    tl = tt + 0.01 if place == "logger" else T0 + np.arange(N) + 0.01
    kind, d = _read(source, tt if place == "sentence" else T0 + np.arange(N, dtype=float), tl, engine)
    times = d.tables[kind].get_column("time").to_numpy()
    assert np.all(np.diff(times) > 0)
    assert d.summary.decisions == {"clock_step": 1}
    lost = 0 if step > 0 else int(-step)            # a step back: the records before it that it overlaps
    assert d.summary.bad == ({"clock_overlap": lost} if lost else {})
    assert times.size == N - lost
    np.testing.assert_allclose(times[-(N - 50):], tt[50:] + (0.01 if place == "logger" else 0.0), atol=1e-6)


# ----------------------------------------------------------------------------- the cases, end to end

@pytest.mark.parametrize("telegram,stamp,where", [("PSIMSSB", "235900.000", "usbl.log"),
                                                  ("GGA", "235959.00", "gnss.log")])
def test_one_glitched_stamp_costs_one_record_end_to_end(tmp_path, telegram, stamp, where):
    from usblcal.align import IngestConfig, ProjectionSpec, ingest
    (tmp_path / "clean").mkdir()
    (tmp_path / "glitch").mkdir()
    paths, _ = simulate_logs(tmp_path / "clean", layout="navipac", t_start=T0)
    config = IngestConfig(read=ReadSettings(layout="navipac", policy="skip"),
                          projection=ProjectionSpec("epsg", epsg=3826), usbl_lever_arm=(0.0, 0.0, 0.0))
    clean = ingest(paths, config)
    glitched = []
    for p in paths:
        text = p.read_text().splitlines()
        if p.name == where:
            rows = [i for i, ln in enumerate(text) if f"${'GP' if telegram == 'GGA' else ''}{telegram}," in ln]
            k = rows[len(rows) // 3]
            head, body = text[k].split("$", 1)
            f = body.split("*", 1)[0].split(",")
            f[1] = stamp
            text[k] = head + w.sentence(",".join(f))
        q = tmp_path / "glitch" / p.name
        q.write_text("\n".join(text) + "\n")
        glitched.append(q)
    res = ingest(glitched, config)
    s = res.summary
    assert sum(s.bad.get(r, 0) for r in ("time_jump", "time_backwards")) == 1, s.bad
    assert s.records[telegram] == clean.summary.records[telegram] - 1
    assert res.survey.height >= clean.survey.height - 1


@pytest.mark.parametrize("policy", ["skip", "warn", "raise"])
def test_usblcal_ingest_says_what_it_decided_without_a_traceback(tmp_path, capsys, policy):
    """The command on logs with a glitched $PSIMSSB stamp and a 2 MB line in the GNSS log:
    exit 0, both counted in the summary, the survey written (``raise``: exit 2 on the first
    bad line, named)."""
    from usblcal.cli import main
    paths, _ = simulate_logs(tmp_path, layout="navipac", t_start=T0)
    usbl = paths[2].read_text().splitlines()
    k = len(usbl) // 3
    head, body = usbl[k].split("$", 1)
    f = body.split("*", 1)[0].split(",")
    f[1] = "235900.000"
    usbl[k] = head + w.sentence(",".join(f))
    paths[2].write_text("\n".join(usbl) + "\n")
    gnss = paths[0].read_bytes().split(b"\n")
    gnss.insert(len(gnss) // 2, b"R1 1 2026:12:14:08:40:00.000 $GPGGA," + b"9," * (1 << 20))
    paths[0].write_bytes(b"\n".join(gnss))
    rc = main(["ingest", *map(str, paths), "--out", str(tmp_path / "s.csv"), "--layout", "navipac",
               "--epsg", "3826", "--policy", policy, "--usbl-lever-arm", "0,0,0"])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.out + cap.err
    if policy == "raise":
        assert rc == 2 and "line_too_long" in cap.err and "gnss.log, line" in cap.err
        return
    assert rc == 0, cap.err
    assert "bad: 2" in cap.out and "line_too_long" in cap.out      # dated by the logger: 8.8 h back
    assert "time_backwards" in cap.out
    assert (tmp_path / "s.csv").is_file()
