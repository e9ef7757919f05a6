"""Vendor exports: a known misalignment simulated, estimated, exported, and compared with the
truth expressed in each vendor's convention, computed here from the convention's definition
(closed-form Euler angles of test-local rotation matrices), not by the exporter's code."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rotations import Rx, Ry, Rz

from usblcal.api import calibrate
from usblcal.report.export import DOUBLE_CORRECTION_WARNING, VENDORS, export_angles, export_table, export_text, vendor
from usblcal.simulate import NOISE_FREE, chen2013_trial, simulate_survey

TRUTH = (3.25, -2.4, 1.7)   # alpha, beta, gamma (deg), usblcal convention
LARGE = (8.0, -6.0, 5.0)


def C_bt(a, b, g):
    """conventions.md: transceiver -> body, Rz(alpha) Rx(beta) Ry(gamma), body x stbd, y fwd, z up."""
    return Rz(math.radians(a)) @ Rx(math.radians(b)) @ Ry(math.radians(g))


# body (stbd, fwd, up) -> Kongsberg (X fwd, Y stbd, Z down)
M_FRD = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])


def hpr_frd(C):
    """Kongsberg: C_frd = Rz(h) Ry(p) Rx(r) about X fwd, Y stbd, Z down (heading-pitch-roll)."""
    R = M_FRD @ C @ M_FRD.T
    p = -math.asin(R[2, 0])
    r = math.atan2(R[2, 1], R[2, 2])
    h = math.atan2(R[1, 0], R[0, 0])
    return {"heading": math.degrees(h), "pitch": math.degrees(p), "roll": math.degrees(r)}


def hpr_attitude(C):
    """Attitude style in body axes: C = Rz(-heading) Rx(pitch) Ry(roll) (heading clockwise)."""
    p = math.asin(C[2, 1])
    r = math.atan2(-C[2, 0], C[2, 2])
    z = math.atan2(-C[0, 1], C[1, 1])
    return {"heading": -math.degrees(z), "pitch": math.degrees(p), "roll": math.degrees(r)}


def truth_in(key, a, b, g):
    C = C_bt(a, b, g)
    if key == "usblcal":
        return {"alpha": a, "beta": b, "gamma": g}
    if key == "kongsberg":
        return hpr_frd(C)
    if key == "qinsy":           # docs/field-reference.md: Qinsy's signs are the opposite of APOS's
        return {k: -v for k, v in hpr_frd(C).items()}
    if key in ("sonardyne", "eiva"):   # stated assumption: the attitude-sensor convention
        return hpr_attitude(C)
    raise KeyError(key)


@pytest.fixture(scope="module", params=[(TRUTH, "line"), (LARGE, "line"), (LARGE, "lsq")],
                ids=["small-line", "large-line", "large-lsq"])
def estimated(request):
    truth, method = request.param
    sim = simulate_survey(chen2013_trial(noise=NOISE_FREE, misalignment_deg=truth), np.random.default_rng(5))
    t = sim.truth
    kw = dict(tol_deg=1e-10, max_iter=200) if method == "line" else dict(method="lsq")
    cal = calibrate(sim.survey, t["transponder_n"], t["lever_arm_b"], **kw)
    return truth, cal.to_dict()


@pytest.mark.parametrize("key", [v.key for v in VENDORS])
def test_round_trip_per_vendor(estimated, key):
    truth, result = estimated
    est = (result["alpha_deg"], result["beta_deg"], result["gamma_deg"])
    assert np.allclose(est, truth, atol=1e-6)          # the estimate recovers the truth
    row = next(r for r in export_table(result) if r.key == key)
    want = truth_in(key, *truth)
    assert set(row.values_deg) == set(want)
    for name, v in want.items():
        assert row.values_deg[name] == pytest.approx(v, abs=1e-5), (key, name)


def test_exported_matrix_reproduces_misalignment():
    """Rebuild C_bt from each vendor's exported numbers using that vendor's definition."""
    for v in VENDORS:
        vals = v.convert(*LARGE)
        x = [math.radians(s * vals[n]) for n, s in zip(v.names, v.signs)]
        f = {"X": Rx, "Y": Ry, "Z": Rz}
        R = f[v.sequence[0]](x[0]) @ f[v.sequence[1]](x[1]) @ f[v.sequence[2]](x[2])
        if v.inverse:
            R = R.T
        M = np.asarray(v.axes_in_b)
        assert np.allclose(M.T @ R @ M, C_bt(*LARGE), atol=1e-12), v.key


def test_kongsberg_first_order_signs():
    """Small angles: APOS heading = -alpha, pitch = beta, roll = gamma; Qinsy the opposite."""
    k = vendor("kongsberg").convert(0.01, 0.02, 0.03)
    q = vendor("qinsy").convert(0.01, 0.02, 0.03)
    assert k["heading"] == pytest.approx(-0.01, abs=1e-6)
    assert k["pitch"] == pytest.approx(0.02, abs=1e-6)
    assert k["roll"] == pytest.approx(0.03, abs=1e-6)
    assert all(q[n] == pytest.approx(-k[n], abs=1e-12) for n in k)


def test_confirmed_flags_and_text():
    flags = {v.key: v.confirmed for v in VENDORS}
    assert flags["usblcal"] is True
    assert not any(flags[k] for k in ("kongsberg", "sonardyne", "qinsy", "eiva"))
    for v in VENDORS:
        assert v.convention and v.source and v.axes
        if not v.confirmed:
            assert v.assumption, v.key
    txt = export_text(export_angles(*TRUTH))
    assert DOUBLE_CORRECTION_WARNING in txt and "UNCONFIRMED" in txt


def test_sigma_propagation():
    cov = np.diag([0.01, 0.04, 0.09])
    rows = {r.key: r for r in export_angles(*TRUTH, cov_deg2=cov)}
    assert rows["usblcal"].sigma_deg["alpha"] == pytest.approx(0.1, rel=1e-4)
    assert rows["kongsberg"].sigma_deg["pitch"] == pytest.approx(0.2, rel=0.02)
    assert rows["qinsy"].sigma_deg["roll"] == pytest.approx(0.3, rel=0.02)
    assert all(v is None for v in export_angles(*TRUTH)[0].sigma_deg.values())
