"""usblcal study --systematic (design/systematic.py): each systematic error in turn on a planned
pattern, each method without and with the matching unknown, trials seeded by index."""

import json

import numpy as np
import pytest

from usblcal.cli import main
from usblcal.design.plan import plan_scenario
from usblcal.design.systematic import (
    SYSTEMATIC_ERRORS,
    SystematicConfig,
    SystematicEffect,
    parse_systematic,
    run_systematic,
    systematic_table,
    systematic_trial,
)
from usblcal.simulate import NOISE_FREE


@pytest.fixture(scope="module")
def noise_free():
    return SystematicConfig(scenario=plan_scenario("chen2013", noise=NOISE_FREE))


def test_a_systematic_effect_is_a_description_and_its_old_name_is_deprecated():
    import usblcal.design.systematic as systematic
    assert all(type(e) is SystematicEffect for e in SYSTEMATIC_ERRORS.values())
    assert not issubclass(SystematicEffect, BaseException)
    with pytest.deprecated_call(match="SystematicError is deprecated: it is named SystematicEffect"):
        old = systematic.SystematicError
    assert old is SystematicEffect
    assert "SystematicError" not in systematic.__all__
    with pytest.raises(AttributeError):
        systematic.NoSuchName  # noqa: B018


def test_parse_systematic_names_sizes_and_refusals():
    assert [n for n, _ in parse_systematic(None)] == list(SYSTEMATIC_ERRORS)
    assert parse_systematic(["latency=0.05", "gyro_bias"]) == (("latency", 0.05), ("gyro_bias", 0.1))
    with pytest.raises(ValueError, match="unknown error 'gyro'"):
        parse_systematic(["gyro=1"])
    with pytest.raises(ValueError, match="range_scale must be between"):
        parse_systematic(["range_scale=0.5"])
    with pytest.raises(ValueError, match="must be a number"):
        parse_systematic(["latency=fast"])
    with pytest.raises(ValueError, match="straight fixes"):
        from dataclasses import replace

        from usblcal.correct.refraction import FixModel
        from usblcal.read.svp import SoundSpeedProfile
        SystematicConfig(scenario=replace(plan_scenario("chen2013"), refraction=FixModel(
            SoundSpeedProfile(np.array([0.0, 300.0]), np.array([1500.0, 1500.0])))))


@pytest.mark.parametrize("name", ["range_scale", "refraction", "array_sound_speed", "transponder", "lever_arm"])
def test_the_matching_unknown_removes_the_bias(noise_free, name):
    """Noise-free: the error biases the fit made without the matching unknown, and the one made
    with it returns the truth (the line method where it can be given the quantity)."""
    out = systematic_trial(0, noise_free, name, SYSTEMATIC_ERRORS[name].size)
    assert np.abs(out["lsq without"][0]).max() > 0.001          # a held transponder 0.5 m off: 0.002 deg
    assert np.abs(out["lsq with"][0]).max() < 1e-5
    if "line with" in out:
        assert np.abs(out["line without"][0]).max() > 0.005 and np.abs(out["line with"][0]).max() < 1e-4
    assert out["lsq without"][1] == "too_large"          # the chi-square test sees the misfit


@pytest.mark.parametrize("name,angles,sign", [("gyro_bias", [0], 1.0), ("motion_bias", [1, 2], -1.0)])
def test_attitude_biases_alias_the_misalignment_one_to_one(noise_free, name, angles, sign):
    size = 0.2
    out = systematic_trial(0, noise_free, name, size)
    assert set(out) == {"line without", "lsq without"}           # no unknown separates them
    for label in out:
        err = out[label][0]
        np.testing.assert_allclose(err[angles], sign * size, atol=0.05 * size)   # to first order: Euler angles
    assert "none: aliases alpha" in systematic_table(run_systematic(
        SystematicConfig(scenario=noise_free.scenario, errors=(("gyro_bias", size),)), 2))


def test_trials_are_seeded_by_index_and_workers_do_not_matter():
    cfg = SystematicConfig(errors=(("range_scale", 0.01),))
    serial = run_systematic(cfg, 3)
    parallel = run_systematic(cfg, 3, workers=2)
    for lab, E in serial.errors[("range_scale", 0.01)].items():
        np.testing.assert_array_equal(E, parallel.errors[("range_scale", 0.01)][lab])
        np.testing.assert_array_equal(E[2], systematic_trial(2, cfg, "range_scale", 0.01)[lab][0])
    rows = serial.rows()
    assert [(r["error"], r["method"]) for r in rows] == [("range_scale", "line"), ("range_scale", "lsq")]
    lsq = rows[1]
    assert lsq["with"]["flagged"] == 0.0 and lsq["without"]["flagged"] == 1.0
    assert lsq["unknown"] == "--solve-range-scale"


def test_cli_study_systematic(tmp_path, capsys):
    out = tmp_path / "sys.json"
    assert main(["study", "--systematic", "refraction=30", "--trials", "2", "--workers", "1", "--line-extent=-400,800",
                 "--json", str(out), "--markdown", str(tmp_path / "sys.md")]) == 0
    text = capsys.readouterr().out
    assert "| refraction | 30 m/s | line |" in text and "lines -400 to +800 m" in text
    d = json.loads(out.read_text())
    assert d["line_extent_m"] == [-400.0, 800.0] and d["run_id"] and len(d["rows"]) == 2
    seed = d["rows"][0]
    assert seed["without"]["bias_deg"][1] > 0.3 > abs(seed["with"]["bias_deg"][1])   # pitch: unbalanced lines
    assert main(["study", "--systematic", "--variation", "chen2013"]) == 2
    assert "separate studies" in capsys.readouterr().err
    assert main(["study", "--systematic", "latency=9"]) == 2
    assert "between -5 and 5 s" in capsys.readouterr().err
    assert main(["study", "--line-extent=-400,800"]) == 2
    assert "only with --systematic" in capsys.readouterr().err
