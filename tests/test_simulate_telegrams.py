"""``usblcal simulate --telegrams FAMILY``: every family's raw log, ingested, gives back the
simulated survey within the telegrams' resolution, and calibrating it recovers the truth."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from usblcal import calibrate
from usblcal.cli import main
from usblcal.frames import C_bt2misalignment, misalignment2C_bt
from usblcal.simulate import current_rotation, field_output, field_scenario, simulate_survey
from usblcal.simulate.names import ATTITUDE_TELEGRAMS, TELEGRAM_FAMILIES
from usblcal.simulate.telegrams import FAMILY_STREAMS, telegram_log, write_telegram_log

ABSOLUTE = ("ptsag", "psonlld", "psimssb-grid")
DEPTH = 100.0


@pytest.fixture(scope="module")
def field():
    """Chen's (2013) lines at 100 m with the default (field) noise, a Kongsberg system with an
    alignment entered."""
    sc = field_scenario("lines", DEPTH)
    sim = simulate_survey(sc, np.random.default_rng(21))
    return sc, field_output(sim, current_alignment="heading=1.2,pitch=-0.4,roll=0.3", system="kongsberg")


@pytest.mark.parametrize("family", TELEGRAM_FAMILIES)
def test_every_family_ingests_to_the_simulated_survey_and_calibrates_to_the_truth(tmp_path, field, family):
    _ingest_and_check(tmp_path, field, family)


@pytest.mark.parametrize("attitude", ATTITUDE_TELEGRAMS)
def test_every_attitude_telegram_ingests_and_calibrates(tmp_path, field, attitude):
    # an absolute family: its fixes are turned back with the attitude the log holds
    _ingest_and_check(tmp_path, field, "psonlld", attitude)


def _ingest_and_check(tmp_path, field, family, attitude=None):
    sc, fo = field
    log = write_telegram_log(tmp_path / f"{family}.log", fo, family, attitude=attitude)
    assert ("--em3000" in log.ingest_args) == (attitude == "em3000")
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
    # ... and both find the residual within the seeded noise's bound: composed with the entered
    # alignment, the true misalignment
    np.testing.assert_allclose(est, fo.truth["residual_deg"], atol=0.05)
    C_e = current_rotation("heading=1.2,pitch=-0.4,roll=0.3", "kongsberg")
    composed = np.array(C_bt2misalignment(misalignment2C_bt(*est) @ C_e), dtype=float)
    np.testing.assert_allclose(composed, sc.misalignment_deg, atol=0.05)


def test_the_log_names_its_streams_and_is_stamped_in_time_order(field):
    _, fo = field
    for family in TELEGRAM_FAMILIES:
        log = telegram_log(fo, family, layout="iso", nav_per_fix=2)
        stamps = [ln.split(" ", 1)[0] for ln in log.lines]
        assert stamps == sorted(stamps)
        usbl, gnss, att = FAMILY_STREAMS[family]
        body = "\n".join(log.lines)
        for name in [x.strip().split(" ")[0].lstrip("$").upper() for part in (usbl, gnss, att)
                     for x in part.split("+")]:
            name = {"EVOLOGICS": "USBLLONG", "TSS1": ":00A0F0 "}.get(name, name)
            assert name in body, (family, name)
        assert log.windows["line"].to_list() == list(dict.fromkeys(fo.output.line.tolist()))
    with pytest.raises(ValueError, match="telegram family must be one of"):
        telegram_log(fo, "hpr309")
    with pytest.raises(ValueError, match="attitude telegrams must be one of"):
        telegram_log(fo, "psimssb", attitude="hdt+em3000")
    em = telegram_log(fo, "psimssb", attitude="em3000")
    assert em.em3000 is not None and len(em.em3000) == 10 * (int((fo.output.time[-1] - fo.output.time[0]) * 2) + 1)
    assert em.em3000_start == fo.output.time[0] and em.em3000_rate == 2.0
    assert not any("TSS1" in ln or "HDT" in ln or ":00A0F0" in ln for ln in em.lines)


def test_cli_writes_the_log_beside_the_table(tmp_path, capsys):
    out = tmp_path / "spin.csv"
    assert main(["simulate", "--out", str(out), "--pattern", "spin", "--station-fixes", "15", "--depth", "60",
                 "--telegrams", "usbllong", "--noise", "none"]) == 0
    text = capsys.readouterr().out
    assert "usblcal ingest" in text and "--evologics-axes rfu" in text
    assert (tmp_path / "spin.log").exists() and (tmp_path / "spin.windows.csv").exists()
    assert main(["ingest", "--usbl-lever-arm", "0,0,0",
                 str(tmp_path / "spin.log"), "--out", str(tmp_path / "in.csv"), "--epsg", "3826",
                 "--layout", "navipac", "--evologics-axes", "rfu", "--lines", str(tmp_path / "spin.windows.csv")]) == 0
    got, want = pl.read_csv(tmp_path / "in.csv"), pl.read_csv(out)
    assert got.height == want.height == 8 * 15
    np.testing.assert_allclose(got.select("x", "y", "z").to_numpy(), want.select("x", "y", "z").to_numpy(), atol=1e-4)


def test_cli_em3000_attitude_and_what_does_not_fit(tmp_path, capsys):
    out = tmp_path / "box.csv"
    assert main(["simulate", "--out", str(out), "--pattern", "box", "--depth", "80", "--telegrams", "ptsax",
                 "--attitude-telegrams", "em3000"]) == 0
    text = capsys.readouterr().out
    em = tmp_path / "box.em3000.bin"
    assert em.exists() and f"--em3000 {em}," in text
    args = text.split("--out SURVEY.csv ", 1)[1].splitlines()[0].split()
    assert main(["ingest", str(tmp_path / "box.log"), "--out", str(tmp_path / "in.csv"), *args]) == 0
    assert "heading EM3000, attitude EM3000" in capsys.readouterr().out
    got, want = pl.read_csv(tmp_path / "in.csv"), pl.read_csv(out)
    assert got.height == want.height
    np.testing.assert_allclose(got.select("x", "y", "z").to_numpy(), want.select("x", "y", "z").to_numpy(), atol=1e-3)
    assert main(["simulate", "--out", str(tmp_path / "x.csv"), "--attitude-telegrams", "pashr"]) != 0
    assert "give --telegrams too" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "y.csv"), "--truth", str(tmp_path / "y.log"),
                 "--telegrams", "psimssb"]) != 0
    assert "the same file" in capsys.readouterr().err and not (tmp_path / "y.csv").exists()
