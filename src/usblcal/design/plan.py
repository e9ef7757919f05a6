"""Survey design: the Cramer-Rao bound of each calibration parameter for a planned pattern.

For a planned pattern (lines, circles, spins, cardinal points, boxes), a depth and a USBL
noise model, the survey is simulated without noise (the vessel's motion is still drawn,
from a seed), and the Fisher information of the joint least squares,
J^T Sigma^-1 J at the truth (plus any priors), is inverted: its diagonal is the smallest
variance any unbiased estimator can reach with those fixes and that noise model. The
crew compares patterns before going to sea.

Patterns are given as text specs (one or more, combined into one survey; ``A+B`` in one
spec also combines A and B):

=================================  =====================================================
spec                               pattern
=================================  =====================================================
``chen2013``                       the eight lines of the Chen 2013 sea trial (courses
                                   358.5, 180, 90, 270, 45, 225, 135, 315; offsets d of
                                   its Table 4, scaled by depth / 297.09 m; half-length =
                                   depth). ``seed``, its old name, works with a warning.
``line:COURSE,OFFSET[,HALF]``      one line: course (deg), signed offset d (m, + the
                                   transponder to port), half-length (m, default depth)
``lines:N[,OFFSET[,HALF]]``        N lines on courses 360/N apart, alternating offsets +-d
``circle:RADIUS[,TURNS]``          a circle around the transponder
``spin[:FIXES]``                   a spin over the transponder, 8 headings
``cardinal:OFFSET[,FIXES]``        4 stations N, E, S, W at OFFSET, 4 headings each
``box:HALF``                       four lines on a box of half-size HALF
=================================  =====================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import _check, _lazy
from ..estimate.backbone import invert_information, parameter_warnings, uncertainty
from ..estimate.lsq import CORRELATION_ADVICE, LSQ_SPACE, LsqCalibrator
from ..simulate.names import OLD_NAMES
from ..simulate.survey import (
    CHEN2013_COURSES_DEG,
    CHEN2013_D_M,
    CHEN2013_MISALIGNMENT_DEG,
    NOISE_FREE,
    CirclePlan,
    LinePlan,
    Noise,
    Scenario,
    box,
    cardinal_points,
    simulate_survey,
    spin,
)

__all__ = ["CHEN2013_DEPTH_M", "parse_pattern", "plan_scenario", "truth_vector", "CrbResult", "cramer_rao", "crb_table",
           "compare_patterns"]

CHEN2013_DEPTH_M = 297.09


def _nums(text: str, spec: str, lo: int, hi: int, ranges=()) -> list[float]:
    """The numbers after ':' of a pattern spec, each finite and inside its range in ``ranges``
    (a name and a Range per position)."""
    parts = [p for p in text.split(",") if p.strip()] if text else []
    if not lo <= len(parts) <= hi:
        raise ValueError(f"pattern {spec!r}: expected {lo}-{hi} comma-separated numbers after ':'")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"pattern {spec!r}: not a number in {text!r}") from None
    for i, v in enumerate(vals):
        name, rng = ranges[i] if i < len(ranges) else ("value", _check.FINITE)
        why = rng.problem(v)
        if why is not None:
            raise ValueError(f"pattern {spec!r}: {name} {why}, got {parts[i].strip()}")
    return vals


_COURSE = ("course", _check.ANGLE_DEG)
_OFFSET = ("offset", _check.Range(-1e5, 1e5, unit="m"))
_HALF = ("half-length", _check.DISTANCE_M)
_FIXES = ("fixes", _check.Range(1, 100_000, integer=True))


def parse_pattern(spec: str, depth_m: float, prefix: str = "") -> list:
    """Survey legs (LinePlan, CirclePlan, StationPlan) of one pattern spec (module docstring)."""
    name, _, rest = spec.strip().partition(":")
    name = _check.renamed("pattern", name.lower(), OLD_NAMES)
    scale = depth_m / CHEN2013_DEPTH_M
    if name == "chen2013":
        _nums(rest, spec, 0, 0)
        return [LinePlan(f"{prefix}L{i + 1}", c, d * scale, half_length_m=depth_m, wander_m=4.0 * scale,
                         crab_deg=(2.0 if i % 2 == 0 else -1.5))
                for i, (c, d) in enumerate(zip(CHEN2013_COURSES_DEG, CHEN2013_D_M))]
    if name == "line":
        v = _nums(rest, spec, 2, 3, (_COURSE, _OFFSET, _HALF))
        return [LinePlan(f"{prefix}L1", v[0], v[1], half_length_m=v[2] if len(v) > 2 else depth_m)]
    if name == "lines":
        v = _nums(rest, spec, 1, 3, (("the number of lines", _check.Range(1, 360, integer=True)), _OFFSET, _HALF))
        n = int(v[0])
        if n < 1 or n != v[0]:
            raise ValueError(f"pattern {spec!r}: the number of lines must be a positive integer")
        off = v[1] if len(v) > 1 else 0.03 * depth_m
        half = v[2] if len(v) > 2 else depth_m
        return [LinePlan(f"{prefix}L{i + 1}", (360.0 * i / n) % 360.0, off * (1 if i % 2 == 0 else -1),
                         half_length_m=half)
                for i in range(n)]
    if name == "circle":
        v = _nums(rest, spec, 1, 2, (("radius", _check.DISTANCE_M), ("turns", _check.Range(0.0, 100.0, lo_open=True))))
        return [CirclePlan(f"{prefix}C1", radius_m=v[0], turns=v[1] if len(v) > 1 else 1.0)]
    if name == "spin":
        v = _nums(rest, spec, 0, 1, (_FIXES,))
        return [spin(f"{prefix}SPIN", fixes_per_heading=int(v[0]) if v else 50)]
    if name == "cardinal":
        v = _nums(rest, spec, 1, 2, (("offset", _check.DISTANCE_M), _FIXES))
        return cardinal_points(v[0], fixes_per_heading=int(v[1]) if len(v) > 1 else 50, prefix=f"{prefix}CP")
    if name == "box":
        v = _nums(rest, spec, 1, 1, (("half-size", _check.DISTANCE_M),))
        return box(v[0], prefix=f"{prefix}B")
    raise ValueError(f"unknown pattern {spec!r}: use chen2013, line:, lines:, circle:, spin, cardinal:, box:")


def plan_scenario(patterns: str | Sequence[str], depth_m: float = CHEN2013_DEPTH_M, *, noise: Noise | None = None,
                  misalignment_deg: Sequence[float] = CHEN2013_MISALIGNMENT_DEG,
                  lever_arm_b: Sequence[float] = (3.5, -2.0, -7.0), fix_interval_s: float | None = None) -> Scenario:
    """A scenario with the transponder at (0, 0, -depth) (local grid) and the given patterns.

    fix_interval_s: default 2 s at the Chen 2013 trial's depth, scaled with depth (so a line of
    half-length = depth keeps about 200 fixes; deeper water also means slower pings)."""
    depth_m = _check.number("depth_m", depth_m, _check.DEPTH_M)
    misalignment_deg = _check.vector("misalignment_deg", misalignment_deg, _check.ANGLE_DEG)
    lever_arm_b = _check.vector("lever_arm_b", lever_arm_b, _check.LEVER_ARM_M)
    fix_interval_s = _check.optional_number("fix_interval_s", fix_interval_s, _check.FIX_INTERVAL_S)
    if noise is not None and not isinstance(noise, Noise):
        raise ValueError(f"noise must be a usblcal.simulate.Noise or None, got {noise!r}")
    if isinstance(patterns, str):
        patterns = [patterns]
    if not patterns or not all(isinstance(p, str) for p in patterns):
        raise ValueError(f"patterns must be one or more pattern specs (strings), got {patterns!r}")
    specs = [patterns] if isinstance(patterns, str) else list(patterns)
    specs = [part for sp in specs for part in sp.split("+")]     # "spin+circle:150" combines two
    legs = []
    for k, sp in enumerate(specs):
        legs += parse_pattern(sp, depth_m, prefix=(f"P{k + 1}" if len(specs) > 1 else ""))
    dt = fix_interval_s if fix_interval_s is not None else 2.0 * depth_m / CHEN2013_DEPTH_M
    return Scenario(lines=legs, transponder_n=(0.0, 0.0, -float(depth_m)),
                    misalignment_deg=_check.triple(misalignment_deg), lever_arm_b=_check.triple(lever_arm_b),
                    fix_interval_s=dt, noise=noise if noise is not None else Noise())


def truth_vector(sc: Scenario, range_scale: float = 1.0) -> np.ndarray:
    """The full parameter vector (estimate.lsq.LSQ_SPACE, internal units: radians) of a scenario."""
    x = np.zeros(len(LSQ_SPACE))
    x[:3] = np.deg2rad(sc.misalignment_deg)
    x[3:6] = sc.transponder_n
    x[6] = range_scale
    x[7:10] = sc.lever_arm_b
    x[10] = sc.latency_s
    return x


@dataclass
class CrbResult:
    """Cramer-Rao bound of the free parameters (output units: degrees for the angles)."""

    names: list
    sigma: dict
    correlation: np.ndarray
    n_fixes: int
    warnings: list
    settings: dict

    def __repr__(self) -> str:
        ang = ", ".join(f"{k.removesuffix('_deg')} {v:.4f}" for k, v in self.sigma.items()
                        if k in ("alpha_deg", "beta_deg", "gamma_deg"))
        return (f"CrbResult(1-sigma {ang} deg; {len(self.names)} free parameters, {self.n_fixes} fixes, "
                f"{len(self.warnings)} warnings)")

    def to_dict(self) -> dict:
        """The bound as plain JSON-able values: the 1-sigma of each free parameter (deg, m, s
        or unitless as named), the correlation matrix with its names, and the warnings."""
        return {"crb_sigma": dict(self.sigma), "correlation": {"names": list(self.names),
                "matrix": [[float(v) for v in row] for row in self.correlation]},
                "n_fixes": self.n_fixes, "warnings": list(self.warnings), "settings": self.settings}


def cramer_rao(scenario: Scenario, calibrator: LsqCalibrator | None = None, *, seed: int = 0) -> CrbResult:
    """The Cramer-Rao bound of ``calibrator``'s free parameters for ``scenario``'s pattern.

    The noise model is the calibrator's (sigma_range_m, sigma_angle_deg); the scenario's
    own noise is not used (the survey is simulated noise-free, motion drawn from ``seed``).
    The bound, its correlations and its warnings come from the same path as a fit's
    (:mod:`usblcal.estimate.backbone`), at a variance factor of 1."""
    seed = _check.integer("seed", seed, _check.SEED)
    cal = calibrator if calibrator is not None else LsqCalibrator()
    sc = replace(scenario, noise=NOISE_FREE)
    sim = simulate_survey(sc, np.random.default_rng(seed))
    x = truth_vector(sc)
    A, names = cal.information(sim.survey, x)
    cov, singular = invert_information(A)
    free = cal.free_index()
    unc = uncertainty(cov, LSQ_SPACE, free)
    warnings = parameter_warnings(LSQ_SPACE, free, unc, singular=singular,
                                  blocks=cal.blocks(sim.survey, x[3:6], x[7:10]), warn_sigma=cal.warn_sigma,
                                  warn_correlation=cal.warn_correlation, advice=CORRELATION_ADVICE)
    return CrbResult(names=names, sigma=unc.sigma, correlation=unc.correlation, n_fixes=len(sim.survey),
                     warnings=warnings, settings={"sigma_range_m": cal.sigma_range_m,
                                                  "sigma_angle_deg": cal.sigma_angle_deg, "free": names,
                                                  "depth_m": -float(scenario.transponder_n[2])})


def crb_table(crb: CrbResult, title: str | None = None) -> str:
    """Plain-text table of the bound."""
    rows = [title or f"Cramer-Rao bound (1-sigma), {crb.n_fixes} fixes", f"{'parameter':<18} {'CRB 1-sigma':>14}"]
    for n in crb.names:
        rows.append(f"{n:<18} {crb.sigma[n]:>14.6f}")
    return "\n".join(rows)


def compare_patterns(specs: Sequence[str], depth_m: float = CHEN2013_DEPTH_M,
                     calibrator: LsqCalibrator | None = None, *,
                     seed: int = 0, **scenario_kw: Any) -> str:
    """Markdown table: one row per pattern spec, the bound of every free parameter and the
    number of warnings (poorly determined or inseparable parameters)."""
    cal = calibrator if calibrator is not None else LsqCalibrator()
    names = cal.free_names()
    head = "| pattern | fixes | " + " | ".join(names) + " | warnings |"
    rows = [head, "|---|---:|" + "---:|" * len(names) + "---:|"]
    for sp in specs:
        b = cramer_rao(plan_scenario(sp, depth_m, **scenario_kw), cal, seed=seed)
        rows.append(f"| {sp} | {b.n_fixes} | " + " | ".join(f"{b.sigma[n]:.4f}" for n in names)
                    + f" | {len(b.warnings)} |")
    return "\n".join(rows)


#: old names of the Chen 2013 trial's constants, read with a DeprecationWarning
__getattr__ = _lazy.deprecated_names(__name__, {"SEED_DEPTH_M": "CHEN2013_DEPTH_M"})
