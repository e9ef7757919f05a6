"""Old keyword spellings (issue 22): each still works for one release, with a
DeprecationWarning naming the new one, and gives the same estimator as the new spelling."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from usblcal import calibrate
from usblcal._deprecate import rename, renamed_keywords
from usblcal.estimate.boxin import BOXIN_RENAMES, BoxIn
from usblcal.estimate.joint import JOINT_RENAMES, JointCalibrator
from usblcal.estimate.lsq import LSQ_RENAMES, LsqCalibrator
from usblcal.simulate import chen2013_trial, simulate_survey


@renamed_keywords({"old": "new"})
def _f(a, *, new=1, other=2):
    return a, new, other


def test_the_helper_maps_the_old_name_and_warns_naming_the_new_one():
    assert _f(0, new=5) == (0, 5, 2)
    with pytest.warns(DeprecationWarning, match=r"_f: old is deprecated .*; use new") as rec:
        assert _f(0, old=7) == (0, 7, 2)
    assert rec[0].filename == __file__          # the warning points at the caller's line
    with pytest.raises(TypeError, match="both old .* and new"):
        _f(0, old=1, new=2)
    with pytest.raises(TypeError):
        _f(0, bogus=1)
    assert list(inspect.signature(_f).parameters) == ["a", "new", "other"]


def test_an_old_spelling_through_calibrate_points_at_the_caller():
    sc = chen2013_trial()
    s = simulate_survey(sc, np.random.default_rng(1)).survey
    with pytest.warns(DeprecationWarning, match="range_scale is deprecated") as rec:
        old = calibrate(s, sc.transponder_n, sc.lever_arm_b, method="lsq", range_scale=True)
    assert [r.filename for r in rec] == [__file__]
    new = calibrate(s, sc.transponder_n, sc.lever_arm_b, method="lsq", solve_range_scale=True)
    assert old.misalignment_deg == new.misalignment_deg and "range_scale" in new.result.parameters
    with pytest.warns(DeprecationWarning) as rec:
        JointCalibrator(latency=True)
    assert rec[0].filename == __file__


def test_rename_leaves_new_names_alone():
    assert rename({"x": 1}, {"old": "new"}, "here") == {"x": 1}


def _settings(est) -> dict:
    return {k: v for k, v in vars(est).items() if not k.startswith("_")}


# an old spelling, its value, and the new spelling
LSQ_OLD = [("range_scale", True), ("lever_arm", True), ("latency", True), ("transponder_sigma", (1.0, 2.0, 3.0)),
           ("lever_arm_sigma", 0.5)]
BOXIN_OLD = [("model", "harmonic"), ("fit_bias", True), ("fit_scale", True), ("fit_lever_arm", True)]
JOINT_OLD = [("fit_bias", True), ("fit_sound_speed", True), ("range_scale", True)]


@pytest.mark.parametrize("cls, renames, old, value", [(LsqCalibrator, LSQ_RENAMES, o, v) for o, v in LSQ_OLD]
                         + [(BoxIn, BOXIN_RENAMES, o, v) for o, v in BOXIN_OLD]
                         + [(JointCalibrator, {**LSQ_RENAMES, **JOINT_RENAMES}, o, v) for o, v in JOINT_OLD])
def test_an_old_spelling_gives_the_estimator_of_the_new_one(cls, renames, old, value):
    new = renames[old]
    extra = {"estimate_transponder": "prior"} if new == "sigma_transponder_m" else {}
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated.*use {new}"):
        est_old = cls(**{old: value}, **extra)
    est_new = cls(**{new: value}, **extra)
    assert _settings(est_old) == _settings(est_new)
    if not extra:
        assert _settings(est_new) != _settings(cls())       # the setting took effect
    own = inspect.signature(cls.__mro__[1] if old in LSQ_RENAMES and cls is JointCalibrator else cls).parameters
    assert old not in own and new in own


def test_solved_quantities_have_one_name_in_every_estimator():
    lsq, box, joint = (set(inspect.signature(c).parameters) for c in (LsqCalibrator, BoxIn, JointCalibrator))
    assert {"solve_range_scale", "solve_latency", "solve_lever_arm", "solve_array_sound_speed"} <= lsq
    assert {"solve_travel_time_bias", "solve_sound_speed_scale", "solve_lever_arm", "sound_model"} <= box
    assert {"solve_travel_time_bias", "solve_sound_speed_scale", "sound_model"} <= joint
    for params in (lsq, box, joint):
        assert not {p for p in params if p.startswith("fit_")}
