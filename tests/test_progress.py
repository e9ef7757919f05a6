"""Progress of long work (issue 12): the library reports through a callback (study trials,
box-in pings modelled, ingest bytes read); the command line draws a tqdm bar on standard
error only when it is a terminal and -q is not given."""

from __future__ import annotations

import io

import numpy as np

from usblcal.cli import main
from usblcal.estimate.boxin import BoxIn
from usblcal.read.pings import write_pings
from usblcal.read.telegrams import ReadSettings, read_logs
from usblcal.simulate import CHEN2013_TRANSPONDER_N
from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings

from ingest_sim import simulate_logs

PROFILE = layered_profile("strong")


class _Tty(io.StringIO):
    def isatty(self):
        return True


def _pings(tmp_path):
    sc = PingScenario([PingTransponder("B01", CHEN2013_TRANSPONDER_N, 0.01)], radii_m=(0.0, 150.0, 300.0),
                      pings_per_circle=12, lever_arm_b=(3.5, -2.0, -7.0))
    return simulate_pings(sc, PROFILE, np.random.default_rng(2))


def test_ingest_reports_every_byte_read(tmp_path):
    paths, _ = simulate_logs(tmp_path)
    seen = []
    read_logs(paths, ReadSettings(layout="navipac", policy="skip"), progress=seen.append)
    assert sum(seen) == sum(p.stat().st_size for p in paths)
    assert len(seen) >= len(paths)


def test_boxin_reports_pings_modelled(tmp_path):
    sim = _pings(tmp_path)
    seen = []
    est = BoxIn(sound_model="raytrace").fit(sim.pings, PROFILE, (3.5, -2.0, -7.0), progress=seen.append)
    assert sum(seen) >= len(sim.pings) and all(n > 0 for n in seen)
    assert est._block.progress is None           # the callback is not kept after the fit
    again = BoxIn(sound_model="raytrace").fit(sim.pings, PROFILE, (3.5, -2.0, -7.0))
    assert again.result_.transponders[0].transponder_n == est.result_.transponders[0].transponder_n


def test_cli_bars_on_a_terminal_only(tmp_path, capsys, monkeypatch):
    sim = _pings(tmp_path)
    pings = write_pings(sim.pings, tmp_path / "pings.csv")
    svp = tmp_path / "svp.csv"
    PROFILE.to_frame().write_csv(svp)
    boxin = ["boxin", str(pings), "--svp", str(svp), "--lever-arm", "3.5,-2,-7"]
    study = ["study", "--variation", "lines", "--trials", "2", "--workers", "1"]
    logs, _ = simulate_logs(tmp_path)
    ingest = ["ingest", *map(str, logs), "--out", str(tmp_path / "s.csv"), "--layout", "navipac", "--epsg", "3826",
              "--usbl-lever-arm", "0,0,0"]
    for argv, words in ((boxin, "box-in"), (study, "study: "), (ingest, "reading logs")):
        assert main(argv) == 0
        err = capsys.readouterr().err
        assert words not in err and "\r" not in err             # stderr is not a terminal: no bar
        tty = _Tty()
        monkeypatch.setattr("sys.stderr", tty)
        assert main(argv) == 0
        assert words in tty.getvalue(), argv[0]
        quiet = _Tty()
        monkeypatch.setattr("sys.stderr", quiet)
        assert main(argv + ["-q"]) == 0
        assert words not in quiet.getvalue()
        monkeypatch.undo()
        capsys.readouterr()
