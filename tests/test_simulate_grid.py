"""usblcal simulate --crs and simulate-pings --crs (issue 23, section 6): a table written in
a map grid to rehearse with, which calibrate --crs and boxin --crs take back to the truth.

Truths: the simulated misalignment and transponder; the grid's point scale factor from
pyproj (``get_factors``) at the place asked for."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyproj
import pytest

from usblcal.cli import main
from usblcal.simulate.grid import grid_place


@pytest.mark.parametrize("fixes", ["raw", "position"])
def test_simulate_crs_then_calibrate_crs(tmp_path, capsys, fixes):
    s = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(s), "--noise-free", "--crs", "3413", "--at", "84.5,10",
                 "--fixes", fixes]) == 0
    text = capsys.readouterr().out
    assert "in grid EPSG:3413, the transponder at latitude 84.500000, longitude 10.000000" in text
    truth = json.loads((tmp_path / "s.truth.json").read_text())
    k = pyproj.Proj("EPSG:3413").get_factors(10.0, 84.5)
    assert truth["grid"]["scale_factor"] == pytest.approx(np.sqrt(k.meridional_scale * k.parallel_scale), rel=1e-9)
    T = truth["transponder_n"]
    t = pl.read_csv(s)
    assert abs(float(np.mean(t["easting"].to_numpy())) - T[0]) < 2000.0          # the table is in the grid
    lever = ",".join(str(v) for v in truth["lever_arm_b"])
    args = ["calibrate", str(s), "--transponder", ",".join(f"{v:.4f}" for v in T), "--lever-arm", lever,
            "--json", str(tmp_path / "r.json")]
    if fixes == "position":
        args += ["--fixes", "position"]
    assert main([*args, "--crs", "3413"]) == 0
    capsys.readouterr()
    d = json.loads((tmp_path / "r.json").read_text())
    want = (truth["alpha_deg"], truth["beta_deg"], truth["gamma_deg"])
    assert np.allclose(d["calibration"]["misalignment_deg"], want, atol=1e-3)
    assert d["positioning"]["after"]["drms_m"] < 0.02
    assert main(args) == 0                                   # the grid taken as metres: k is 0.972
    capsys.readouterr()
    assert json.loads((tmp_path / "r.json").read_text())["positioning"]["after"]["drms_m"] > 1.0


def test_simulate_pings_crs_then_boxin_crs(tmp_path, capsys):
    p, svp, out = tmp_path / "p.csv", tmp_path / "svp.csv", tmp_path / "b.json"
    assert main(["simulate-pings", "--out", str(p), "--svp-out", str(svp), "--transponder", "100,200,-400",
                 "--radii", "0,200,400,800", "--turnaround", "0.009", "--crs", "32760", "--at", "-10,179.995"]) == 0
    capsys.readouterr()
    truth = json.loads((tmp_path / "p.truth.json").read_text())
    T = truth["transponders"][0]["transponder_n"]
    assert main(["boxin", str(p), "--svp", str(svp), "--lever-arm", "1.5,-2,-6", "--turnaround", "--crs", "32760",
                 "--json", str(out)]) == 0
    capsys.readouterr()
    d = json.loads(out.read_text())
    assert np.max(np.abs(np.subtract(d["transponder_n"], T))) < 1e-3
    assert d["grid"]["crs"] == "EPSG:32760"


def test_grid_place_and_bad_options(tmp_path, capsys):
    lat, lon = grid_place(32760)                # UTM 60S: 174 E to 180 E, 80 S to 0
    assert lat == pytest.approx(-40.0) and lon == pytest.approx(177.0)
    s = tmp_path / "s.csv"
    assert main(["simulate", "--out", str(s), "--at", "10,20"]) == 2
    assert "--at places the simulated survey in the map grid of --crs" in capsys.readouterr().err
    assert main(["simulate", "--out", str(s), "--crs", "3413", "--fixes", "north-up"]) == 2
    assert "north-up fixes turn by true heading" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["simulate", "--out", str(s), "--crs", "3413", "--at", "95,0"])
    assert e.value.code == 2 and "latitude must lie inside" in capsys.readouterr().err
    assert not s.exists()
