"""The least squares at scale (issue 14): normal equations accumulated block by block over the
fixes, the straight fixes' short cut (no Jacobian formed), and memory that does not grow with
fixes x unknowns."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from normal_sums import assert_short_cut_matches

from usblcal.estimate import fixblock
from usblcal.estimate.backbone import ResidualBlock
from usblcal.estimate.lsq import DEFAULT_CHUNK, PARAM_NAMES, FixBlock, LsqCalibrator
from usblcal.frames import attitude2C_nb, attitude_sincos, sincos2C_nb9
from usblcal.noise import NavigationNoise
from usblcal.simulate import LinePlan, Noise, Scenario, chen2013_trial, simulate_survey

DEG = 1e-9          # degrees: the angles and their sigmas
REL = 1e-9          # the other parameters and sigmas, relative


def _traced_peak(run, *args) -> int:
    """The peak of the memory traced (bytes) while ``run(*args)`` runs."""
    tracemalloc.start()
    try:
        run(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _same(a, b) -> None:
    for k in a.parameters:
        tol = DEG if k.endswith("_deg") else REL * max(1.0, abs(a.parameters[k]))
        assert abs(a.parameters[k] - b.parameters[k]) <= tol, (k, a.parameters[k], b.parameters[k])
    for k in a.sigma:
        tol = DEG if k.endswith("_deg") else REL * max(1.0, abs(a.sigma[k]))
        assert abs(a.sigma[k] - b.sigma[k]) <= tol, (k, a.sigma[k], b.sigma[k])
    np.testing.assert_array_equal(a.used_mask, b.used_mask)
    assert a.rejected == b.rejected
    assert a.variance_factor == pytest.approx(b.variance_factor, rel=1e-9)


@pytest.mark.parametrize("kw", [{}, {"solve_range_scale": True, "solve_lever_arm": True, "sigma_lever_arm_m": 0.1},
                                {"loss": "cauchy"}, {"estimate_transponder": "fixed"},
                                {"solve_latency": True, "navigation_noise": NavigationNoise(sigma_heading_deg=0.05)}],
                         ids=["default", "scale+lever", "cauchy", "fixed-transponder", "latency+nav-noise"])
def test_blocks_of_1000_give_the_dense_one_block_fit(kw):
    """Blocks of 1000 and 777 fixes against all fixes in one block (the
    dense normal equations), with outliers injected so that the robust loss and rejection
    act: the same estimates and sigmas to 1e-9 deg (and the same kept fixes)."""
    sc = chen2013_trial(noise=Noise(outlier_fraction=0.03), fix_interval_s=1.0)
    survey = simulate_survey(sc, np.random.default_rng(5)).survey
    assert len(survey) > 3000
    fits = [LsqCalibrator(chunk_size=c, **kw).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
            for c in (None, 1000, 777)]
    assert fits[0].rejected["total"] > 0.02 * len(survey)
    for other in fits[1:]:
        _same(fits[0], other)


def _away_from_truth(sc) -> np.ndarray:
    """A full parameter vector off the scenario's truth in every straight-fix parameter."""
    x = np.zeros(len(PARAM_NAMES))
    x[:3] = np.deg2rad(np.array(sc.misalignment_deg) + [0.4, -0.3, 0.2])
    x[3:6] = np.array(sc.transponder_n) + [1.5, -2.0, 0.7]
    x[6] = 1.003
    x[7:10] = np.array(sc.lever_arm_b) + [0.05, -0.02, 0.03]
    return x


@pytest.mark.parametrize("free", [[0, 1, 2, 3, 4, 5], list(range(10)), [0, 1, 2, 6, 11, 12]],
                         ids=["angles+transponder", "with-scale-and-lever", "travel-time-columns"])
def test_straight_short_cut_equals_the_jacobian_normal_equations(free):
    """FixBlock.normal_terms (straight fixes: body frame, W^2, no J formed) gives the sums
    J^T W J, J^T W r and the squared norms of the general path (the Jacobian of
    FixBlock.residuals), with and without per-fix weights, away from the truth."""
    sc = chen2013_trial()
    survey = simulate_survey(sc, np.random.default_rng(2)).survey
    fb = FixBlock(survey, 0.2, 0.25, with_rates=False)
    x = _away_from_truth(sc)
    fb.set_start(x)
    idx = np.arange(3, len(survey), 2)
    w = np.random.default_rng(0).uniform(0.1, 1.0, len(idx))
    s_fast = assert_short_cut_matches(fb, x, idx, free, w)
    assert np.array_equal(fb.normal_terms(x, idx, free, jac=False)[0], s_fast)
    # a whitener taken from predicted fixes (the final stage) is honoured too
    fb.set_whitener(x, idx)
    A1, g1 = fb.normal_terms(x, idx, free)[1](w)
    A2, g2 = ResidualBlock.normal_terms(fb, x, idx, free)[1](w)
    np.testing.assert_allclose(A1, A2, rtol=1e-10, atol=1e-10 * np.abs(A2).max())


def test_memory_does_not_grow_with_fixes_times_unknowns():
    """Traced peak memory of a fit with ten unknowns (transponder, range scale, lever arm),
    per fix, with blocks of 2000 fixes: well under the bytes per fix of one Jacobian of all
    fixes (3 x 10 doubles) plus the per-fix arrays the fit keeps, and under a third of what
    the former all-at-once fit held (about 1500 bytes a fix)."""
    rng = np.random.default_rng(0)
    plans = [LinePlan(f"L{i}", float(rng.uniform(0, 360)), float(rng.uniform(-50, 50)), half_length_m=1500.0)
             for i in range(8)]
    sc = Scenario(lines=plans, fix_interval_s=1.0, line_gap_s=60.0, noise=Noise(outlier_fraction=0.01))
    survey = simulate_survey(sc, rng).survey
    n = len(survey)
    est = LsqCalibrator(solve_range_scale=True, solve_lever_arm=True, chunk_size=2000)
    peak = _traced_peak(est.fit, survey, sc.transponder_n, sc.lever_arm_b)
    assert est.result_.rejected["total"] > 0
    assert peak / n < 450, peak / n


def test_chunk_size_is_checked_and_reported():
    sc = chen2013_trial()
    survey = simulate_survey(sc, np.random.default_rng(1)).survey
    assert LsqCalibrator().chunk_size == DEFAULT_CHUNK
    est = LsqCalibrator(chunk_size=500).fit(survey, sc.transponder_n, sc.lever_arm_b)
    assert est.result_.settings["chunk_size"] == 500
    for bad in (0, -3, 2.5, float("nan")):
        with pytest.raises(ValueError, match="chunk_size"):
            LsqCalibrator(chunk_size=bad)
        with pytest.raises(ValueError, match="chunk_size"):
            FixBlock(survey, 0.2, 0.25, chunk_size=bad)


# ---------------------------------------------------------------- 10 M fixes (issue 14, second part)

def _fixes(n_lines: int, half_m: float, seed: int = 0, outliers: float = 0.01):
    rng = np.random.default_rng(seed)
    plans = [LinePlan(f"L{i}", float(rng.uniform(0, 360)), float(rng.uniform(-50, 50)), half_length_m=half_m)
             for i in range(n_lines)]
    sc = Scenario(lines=plans, fix_interval_s=1.0, line_gap_s=60.0, noise=Noise(outlier_fraction=outliers))
    return sc, simulate_survey(sc, rng).survey


def test_a_step_below_the_parameters_resolution_ends_the_iteration():
    """Items whose least-squares solution is not representable in doubles (the mean of
    1e8, 1e8 and 1e8 + one ulp, at a sigma far below the ulp): the step rounds to nothing, so
    the iteration stops there, converged, instead of repeating the same pass to max_iter."""
    from usblcal.estimate.backbone import SolveSettings, solve

    ulp = float(np.spacing(1e8))

    class Items(ResidualBlock):
        robust, k, n = True, 1, 300

        def residuals(self, x, idx=None, jac=True, cols=None):
            rows = np.arange(self.n) if idx is None else np.asarray(idx)
            y = 1e8 + ulp * (rows % 3 == 2)
            r = ((y - x[0]) / 1e-12)[:, None]
            return r, (None if not jac else np.full((len(rows), 1, 1), -1e12))

    sol = solve([Items()], np.array([1e8 + 40 * ulp]), [0],
                SolveSettings(loss="linear", reject_sigma=None, max_iter=50))
    assert sol.converged and sol.iterations < 10, sol.iterations
    assert abs(sol.x[0] - 1e8) <= ulp


@pytest.mark.skipif(fixblock._cnormal is None, reason="the compiled pass was not built")
def test_compiled_pass_equals_the_numpy_short_cut(monkeypatch):
    """The compiled pass (_normal.c) against the numpy short cut on the same fixes, away from
    the truth, with the whitener from the measured and from predicted fixes: the same squared
    norms and raw residuals (the same doubles), normal equations to 1e-13, rejection
    components to 1e-13; a whole fit with both to 1e-9 deg and the same fixes kept."""
    sc = chen2013_trial(noise=Noise(outlier_fraction=0.03))
    survey = simulate_survey(sc, np.random.default_rng(2)).survey
    fb = FixBlock(survey, 0.2, 0.25, with_rates=False)
    assert fb._compiled()
    x = _away_from_truth(sc)
    fb.set_start(x)
    idx = np.arange(3, len(survey), 2, dtype=np.int32)
    w = np.random.default_rng(0).uniform(0.1, 1.0, len(idx))
    for wx in (None, x + 1e-4):
        if wx is not None:
            fb.set_whitener(wx, idx)
        for free in ([0, 1, 2, 3, 4, 5], list(range(10)), [0, 1, 2, 6, 11, 12]):
            got = fb.normal_terms(x, idx, free), fb.rejection_components(x, idx)[0], fb.components(x, idx)[0]
            with monkeypatch.context() as m:
                m.setattr(fixblock, "_cnormal", None)
                assert not fb._compiled()
                ref = fb.normal_terms(x, idx, free), fb.rejection_components(x, idx)[0], fb.components(x, idx)[0]
            assert np.array_equal(got[0][0], ref[0][0]) and np.array_equal(got[2], ref[2])
            np.testing.assert_allclose(got[1], ref[1], rtol=1e-13, atol=1e-13)
            for weights in (None, w):
                (A1, g1), (A2, g2) = got[0][1](weights), ref[0][1](weights)
                np.testing.assert_allclose(A1, A2, rtol=1e-13, atol=1e-13 * np.abs(A2).max())
                np.testing.assert_allclose(g1, g2, rtol=1e-13, atol=1e-13 * np.abs(g2).max())
    for kw in ({}, {"solve_range_scale": True, "solve_lever_arm": True}):
        fast = LsqCalibrator(**kw).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
        monkeypatch.setattr(fixblock, "_cnormal", None)
        slow = LsqCalibrator(**kw).fit(survey, sc.transponder_n, sc.lever_arm_b).result_
        monkeypatch.undo()
        assert fast.rejected["total"] > 0
        _same(fast, slow)


def test_attitude_sines_cosines_give_the_same_matrices():
    """FixBlock keeps 6 numbers a fix (frames.attitude_sincos) and forms C_nb from them a block at
    a time: the same doubles as attitude2C_nb, for any rows."""
    rng = np.random.default_rng(3)
    h, p, r = rng.uniform(-400, 400, (3, 5000))
    full = attitude2C_nb(h, p, r, entry_major=True)
    sc = attitude_sincos(h, p, r)
    assert sc.shape == (6, 5000)
    assert np.array_equal(sincos2C_nb9(sc), full)
    rows = np.sort(rng.choice(5000, 700, replace=False))
    assert np.array_equal(sincos2C_nb9(sc[:, rows]), full[:, rows])


def test_fit_keeps_few_bytes_a_fix():
    """The traced peak of a default fit (transponder free, Huber, rejection; 1 % outliers) with
    blocks of 2000 fixes, on about 34,000 and 67,000 fixes: what the extra fixes add is under
    100 bytes a fix besides the survey (the attitude's sines and cosines, 48; the reason codes,
    kept flags and 32-bit indices; the rejection's two normalised residuals and the squared
    norms the robust spread is the median of): 58 measured. Before: 186 (the rotations, whitener and
    slant ranges as 13 doubles, the reasons as pointers, 64-bit indices, a copy of the line
    labels, every leg's transceiver track)."""
    import scipy.special  # noqa: F401  (imported by the fit's variance test: not a per-fix cost)

    peaks, sizes = [], []
    for lines in (6, 12):
        sc, survey = _fixes(lines, 4200.0)
        est = LsqCalibrator(chunk_size=2000)
        peak = _traced_peak(est.fit, survey, sc.transponder_n, sc.lever_arm_b)
        assert est.result_.rejected["total"] > 0.005 * len(survey)
        peaks.append(peak)
        sizes.append(len(survey))
    assert sizes[1] > 60_000
    per_fix = (peaks[1] - peaks[0]) / (sizes[1] - sizes[0])
    assert per_fix < 100, per_fix


def test_line_groups_keep_no_copy_of_the_labels():
    """Survey.line_selectors checks its cached groups against the label runs, not against a
    copy of every label (a large survey's labels are a tenth of its memory)."""
    _, survey = _fixes(3, 1500.0)
    groups = survey.line_selectors()
    assert len(groups) == 3
    held = sum(v.nbytes for v in survey._groups if isinstance(v, np.ndarray)) - survey.line.nbytes
    assert held < 1000, held
    assert survey.line_selectors() is groups              # still cached
