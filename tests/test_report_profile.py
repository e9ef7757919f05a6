"""The report shows the sound-velocity profile a calibration used, as a figure with its
source, and no profile figure without one."""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl

from usblcal.api import calibrate
from usblcal.correct.refraction import FixModel
from usblcal.read.svp import SoundSpeedProfile, svp_from_frame
from usblcal.report.figures import profile_figure
from usblcal.report.html import report_figures
from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey


def _profile() -> SoundSpeedProfile:
    prof = svp_from_frame(pl.DataFrame({"depth": [0.0, 100.0, 400.0], "speed": [1540.0, 1520.0, 1500.0]}))
    return dataclasses.replace(prof, source="cast-0412.csv")


def test_profile_figure_draws_depth_down_with_the_two_depths():
    fig = profile_figure(np.array([0.0, 100.0, 400.0]), np.array([1540.0, 1520.0, 1500.0]), "cast.csv",
                         transceiver_depth_m=7.0, transponder_depth_m=297.09)
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo > hi >= -30.0 and lo >= 400.0                     # depth increases downwards, all shown
    assert ax.get_xlabel() == "sound speed (m/s)" and "depth (m" in ax.get_ylabel()
    labels = ax.get_legend_handles_labels()[1]
    assert "transceiver 7.0 m" in labels and "transponder 297.1 m" in labels
    x0, x1 = ax.get_xlim()
    assert x0 <= 1500.0 and x1 >= 1540.0


def test_the_report_has_the_profile_figure_only_when_a_profile_was_used():
    model = FixModel(_profile())
    sc = dataclasses.replace(chen2013_trial(noise=NOISE_FREE), refraction=model)
    sim = simulate_survey(sc, np.random.default_rng(1))
    run = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b, refraction=model, tol_deg=1e-9, max_iter=200)
    figs = report_figures(run.to_dict(), sim.survey, run.calibration)
    svp = [(fid, cap) for fid, cap, _ in figs if "sound-velocity-profile" in fid]
    assert len(svp) == 1 and "cast-0412.csv" in svp[0][1]
    plain = calibrate(sim.survey, sc.transponder_n, sc.lever_arm_b)
    assert not [f for f, _, _ in report_figures(plain.to_dict(), sim.survey, plain.calibration)
                if "sound-velocity-profile" in f]
