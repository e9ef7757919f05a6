"""``usblcal simulate --telegrams FAMILY``: every family's raw log, ingested, gives back the
simulated survey within the telegrams' resolution, and calibrating it recovers the truth."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from usblcal import calibrate
from usblcal.cli import main
from usblcal.simulate import field_output, field_scenario, simulate_survey
from usblcal.simulate.names import TELEGRAM_FAMILIES
from usblcal.simulate.telegrams import FAMILY_STREAMS, telegram_log, write_telegram_log

ABSOLUTE = ("ptsag", "psonlld", "psimssb-grid")
DEPTH = 100.0


@pytest.fixture(scope="module")
def field():
    """The seed's lines at 100 m with the default (field) noise, a Kongsberg system with an
    alignment entered."""
    sc = field_scenario("lines", DEPTH)
    sim = simulate_survey(sc, np.random.default_rng(21))
    return sc, field_output(sim, current_alignment="heading=1.2,pitch=-0.4,roll=0.3", system="kongsberg")


@pytest.mark.parametrize("family", TELEGRAM_FAMILIES)
def test_every_family_ingests_to_the_simulated_survey_and_calibrates_to_the_truth(tmp_path, field, family):
    sc, fo = field
    log = write_telegram_log(tmp_path / f"{family}.log", fo, family)
    out = tmp_path / "survey.csv"
    assert main(["ingest", str(tmp_path / f"{family}.log"), "--out", str(out), *log.ingest_args]) == 0
    got = pl.read_csv(out)
    want = fo.output
    assert got.height == len(want) and got["line"].to_list() == want.line.tolist()
    np.testing.assert_allclose(got["time"].to_numpy(), want.time, atol=1e-6)
    # GGA: 1e-8 minutes of arc (2e-5 m), altitude 1 mm
    np.testing.assert_allclose(got.select("easting", "northing").to_numpy(), want.p_n[:, :2], atol=1e-4)
    np.testing.assert_allclose(got["height"].to_numpy(), want.p_n[:, 2], atol=6e-4)
    # heading, pitch and roll: 0.01 deg in HDT, TSS1, $PASHR and $PRDID, 0.001 deg in $PHTRO
    d_hd = (got["heading"].to_numpy() - want.heading + 180.0) % 360.0 - 180.0
    assert np.abs(d_hd).max() <= 0.005 + 1e-6
    for c in ("pitch", "roll"):
        assert np.abs(got[c].to_numpy() - getattr(want, c)).max() <= 0.0051
    # fixes: 1 mm in the relative telegrams (unlevelled with the system's own 0.001 deg attitude);
    # an absolute fix is turned back with the logged 0.01 deg navigation: up to slant range x 0.005 deg
    rho = np.linalg.norm(want.r_t, axis=1)
    tol = rho * np.radians(0.0051) * 2 + 2e-3 if family in ABSOLUTE else 2.5e-3
    err = np.linalg.norm(got.select("x", "y", "z").to_numpy() - want.r_t, axis=1)
    assert np.all(err <= tol), (family, err.max())
    # usblcal calibrate of the ingested survey finds the residual of the system's alignment
    tp = ",".join(map(str, sc.transponder_n))
    la = ",".join(map(str, sc.lever_arm_b))
    assert main(["calibrate", str(out), f"--transponder={tp}", f"--lever-arm={la}", "--json",
                 str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    est = np.array([r["alpha_deg"], r["beta_deg"], r["gamma_deg"]])
    direct = calibrate(want, sc.transponder_n, sc.lever_arm_b).calibration
    # the ingested survey calibrates as the simulated one does, to the telegrams' resolution ...
    np.testing.assert_allclose(est, [direct.alpha_deg, direct.beta_deg, direct.gamma_deg], atol=0.01)
    # ... and both find the residual within the seeded noise's bound
    np.testing.assert_allclose(est, fo.truth["residual_deg"], atol=0.05)


def test_the_log_names_its_streams_and_is_stamped_in_time_order(field):
    _, fo = field
    for family in TELEGRAM_FAMILIES:
        log = telegram_log(fo, family, layout="iso", nav_per_fix=2)
        stamps = [ln.split(" ", 1)[0] for ln in log.lines]
        assert stamps == sorted(stamps)
        usbl, gnss, att = FAMILY_STREAMS[family]
        body = "\n".join(log.lines)
        for name in [x.strip().split(" ")[0].lstrip("$") for part in (usbl, gnss, att) for x in part.split("+")]:
            name = {"EvoLogics": "USBLLONG", "TSS1": ":00A0F0 "}.get(name, name)
            assert name in body, (family, name)
        assert log.windows["line"].to_list() == list(dict.fromkeys(fo.output.line.tolist()))
    with pytest.raises(ValueError, match="telegram family must be one of"):
        telegram_log(fo, "hpr309")


def test_cli_writes_the_log_beside_the_table(tmp_path, capsys):
    out = tmp_path / "spin.csv"
    assert main(["simulate", "--out", str(out), "--pattern", "spin", "--station-fixes", "15", "--depth", "60",
                 "--telegrams", "usbllong", "--noise", "none"]) == 0
    text = capsys.readouterr().out
    assert "usblcal ingest" in text and "--evologics-axes rfu" in text
    assert (tmp_path / "spin.log").exists() and (tmp_path / "spin.windows.csv").exists()
    assert main(["ingest", str(tmp_path / "spin.log"), "--out", str(tmp_path / "in.csv"), "--epsg", "3826",
                 "--layout", "navipac", "--evologics-axes", "rfu", "--lines", str(tmp_path / "spin.windows.csv")]) == 0
    got, want = pl.read_csv(tmp_path / "in.csv"), pl.read_csv(out)
    assert got.height == want.height == 8 * 15
    np.testing.assert_allclose(got.select("x", "y", "z").to_numpy(), want.select("x", "y", "z").to_numpy(), atol=1e-4)
