"""Simulated line surveys with known truth (frames and signs of conventions.md).

A :class:`Scenario` describes the transponder, the true misalignment, the lever arm,
vessel motion, the instruments' noise and the lines to run; :func:`simulate_survey`
turns it into a :class:`~usblcal.read.survey.Survey` of recorded (noisy) data plus the
truth, using only the generator it is given.

Survey legs are lines (:class:`LinePlan`), circles (:class:`CirclePlan`) or stations
held at several headings (:class:`StationPlan`: spins and cardinal points); :func:`box`,
:func:`spin` and :func:`cardinal_points` build the usual patterns. Each line is run
along ``course_deg`` (direction of travel, clockwise from grid north) with the
transceiver passing the transponder at the signed offset ``offset_m`` (Chen's (2013) d:
positive when the transponder lies to port). The track may wander across the course (a
sinusoid), bow into an arc, and the vessel may crab (heading = track tangent + crab).
Pitch, roll and heave follow waves with random phases.

USBL noise follows conventions.md: sigma_range along the line of sight and
sigma_angle (rad) times the slant range in each of the two directions across it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import KW_ONLY, asdict, dataclass, field, replace
from typing import Any

import numpy as np

from .. import _lazy
from ..correct.refraction import FixModel, predict_fixes
from ..frames import attitude2C_nb, misalignment2C_bt, predict_fix, rotate
from ..geometry import NOMINAL_SOUND_SPEED_MPS
from ..noise import NAVIGATION_FIELDS, NavigationNoise
from ..read.survey import Survey
from .names import NOISE_NAMES

__all__ = ["LinePlan", "CirclePlan", "StationPlan", "spin", "cardinal_points", "box", "Noise", "Motion", "Scenario",
           "SimulatedSurvey", "simulate_survey", "usbl_noise", "chen2013_trial", "CHEN2013_TRANSPONDER_N",
           "CHEN2013_MISALIGNMENT_DEG", "CHEN2013_D_M", "NOISE_FREE", "FIELD_NOISE", "NOISE_PRESETS", "system_applies",
           "chen2013_lines"]

#: The transponder of the Chen 2013 trial (TWD97/TM2, U up), its Table 3 mean misalignment and Table 4 offsets d.
CHEN2013_TRANSPONDER_N = (163780.57, 2489603.35, -297.09)
CHEN2013_MISALIGNMENT_DEG = (0.9908, 5.6575, 1.9697)
CHEN2013_D_M = (8.67, 3.71, 13.03, -7.56, 5.38, 5.33, 4.25, 16.99)
#: Course directions chosen for the demo (Chen (2013) gives L1's 358.5 deg; its Figure 5 the rest).
CHEN2013_COURSES_DEG = (358.5, 180.0, 90.0, 270.0, 45.0, 225.0, 135.0, 315.0)


@dataclass
class LinePlan:
    """One planned line: direction, signed pass distance, length, speed and track shape.

    The line runs from ``start_m`` to ``end_m`` along the course, measured from the closest
    approach to the transponder (negative: before it); by default from -half_length_m to
    +half_length_m. Asymmetric extents (e.g. -400 to +800) are unbalanced lines."""

    label: str
    course_deg: float
    offset_m: float
    _: KW_ONLY
    half_length_m: float = 300.0
    speed_mps: float = 1.5
    wander_m: float = 0.0
    wander_wavelength_m: float = 250.0
    arc_sagitta_m: float = 0.0
    crab_deg: float = 0.0
    start_m: float | None = None
    end_m: float | None = None

    @property
    def extent_m(self) -> tuple[float, float]:
        """(start, end) along the course from the closest approach, m."""
        a = -self.half_length_m if self.start_m is None else float(self.start_m)
        b = self.half_length_m if self.end_m is None else float(self.end_m)
        if not b > a:
            raise ValueError(f"line {self.label}: end_m ({b}) must exceed start_m ({a})")
        return a, b


@dataclass(kw_only=True)
class Noise:
    """One-sigma instrument noise (the Chen 2013 sea trial by default): the USBL's, the navigation's
    (:attr:`navigation`, the :class:`~usblcal.noise.NavigationNoise` the estimators take) and
    gross outliers."""

    sigma_range_m: float = 0.20
    sigma_angle_deg: float = 0.25
    sigma_heading_deg: float = 0.10
    sigma_pitch_deg: float = 0.01
    sigma_roll_deg: float = 0.01
    sigma_gnss_h_m: float = 0.01
    sigma_gnss_v_m: float = 0.02
    outlier_fraction: float = 0.0
    outlier_min_m: float = 20.0
    outlier_max_m: float = 100.0

    @property
    def navigation(self) -> NavigationNoise:
        """The heading, pitch, roll and GNSS noise as the estimators take it
        (``LsqCalibrator(navigation_noise=noise.navigation)``)."""
        return NavigationNoise(**{k: getattr(self, k) for k in NAVIGATION_FIELDS})


NOISE_FREE = Noise(sigma_range_m=0.0, sigma_angle_deg=0.0, sigma_heading_deg=0.0, sigma_pitch_deg=0.0,
                   sigma_roll_deg=0.0, sigma_gnss_h_m=0.0, sigma_gnss_v_m=0.0, outlier_fraction=0.0)
#: A present-day survey spread (docs/simulate.md gives each value's reason): a high-accuracy
#: USBL (0.15 deg, 0.15 m), a GNSS-aided INS heading (0.03 deg), a motion sensor (0.01 deg),
#: PPP GNSS (0.05 m horizontal, 0.10 m vertical).
FIELD_NOISE = Noise(sigma_range_m=0.15, sigma_angle_deg=0.15, sigma_heading_deg=0.03, sigma_pitch_deg=0.01,
                    sigma_roll_deg=0.01, sigma_gnss_h_m=0.05, sigma_gnss_v_m=0.10)
#: Named noise settings: ``field`` (FIELD_NOISE), ``chen2013`` (the Chen 2013 sea trial's, Noise()), ``none``.
NOISE_PRESETS = dict(zip(NOISE_NAMES, (FIELD_NOISE, Noise(), NOISE_FREE)))


@dataclass(kw_only=True)
class Motion:
    """Wave-driven vessel motion: amplitudes (deg, m) and periods (s)."""

    pitch_amp_deg: float = 1.5
    pitch_period_s: float = 6.5
    roll_amp_deg: float = 3.0
    roll_period_s: float = 8.0
    heave_amp_m: float = 0.5
    heave_period_s: float = 7.0
    heading_wander_deg: float = 0.5
    heading_wander_period_s: float = 90.0


@dataclass
class Scenario:
    """Everything a simulated survey needs. Angles in degrees, positions in n (ENU)."""

    lines: list  # LinePlan, CirclePlan or StationPlan, run in order
    _: KW_ONLY
    transponder_n: tuple[float, float, float] = CHEN2013_TRANSPONDER_N
    misalignment_deg: tuple[float, float, float] = CHEN2013_MISALIGNMENT_DEG
    lever_arm_b: tuple[float, float, float] = (3.5, -2.0, -7.0)
    antenna_height_m: float = 3.0
    fix_interval_s: float = 2.0
    line_gap_s: float = 300.0
    start_time_s: float = 1271736000.0   # 2010-04-20T04:00:00Z, the Chen 2013 sea trial month
    noise: Noise = field(default_factory=Noise)
    motion: Motion = field(default_factory=Motion)
    #: USBL-to-navigation latency (s): the fix stamped t was measured where the vessel was
    #: at t + latency_s by the navigation and attitude streams (0: none).
    latency_s: float = 0.0
    #: Fixes formed through a water column (ray bending, face speed, system speed;
    #: docs/sound-speed.md); None: straight lines, the exact geometric vector.
    refraction: FixModel | None = None
    #: The ship moves during the ping: a fix's range is the mean of the transmit leg (from
    #: the transceiver where it was at the transmit epoch, the fix's time minus its two-way
    #: time 2 ‖r‖ / c, on the true track) and the receive leg (to it at the fix's time), the
    #: direction the receive pose's. c: the fix model's ``usbl_sound_speed_mps``, else
    #: NOMINAL_SOUND_SPEED_MPS. False (default, as before): both legs from the receive pose
    #: (``meta["ship_motion"]`` says so; a file written from it does not).
    ship_motion: bool = False

    def to_dict(self) -> dict:
        """The scenario as plain JSON-able values (angles in deg, positions in m; the fix
        model by its description)."""
        d = asdict(replace(self, refraction=None))
        d["refraction"] = None if self.refraction is None else self.refraction.describe()
        return d


@dataclass
class SimulatedSurvey:
    """A simulated survey (the recorded data) and its truth."""

    survey: Survey
    truth: dict
    outlier_mask: np.ndarray


def usbl_noise(r_t: np.ndarray, sigma_range_m: float, sigma_angle_rad: float, rng: np.random.Generator) -> np.ndarray:
    """Noise vectors (N, 3) in t with covariance s_r^2 u u^T + (rho s_a)^2 (I - u u^T)."""
    rho = np.linalg.norm(r_t, axis=1)
    u = r_t / rho[:, None]
    ref = np.where(np.abs(u[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    e1 = np.cross(u, ref)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(u, e1)
    z = rng.standard_normal((len(r_t), 3))
    return (sigma_range_m * z[:, :1] * u + (rho * sigma_angle_rad)[:, None] * (z[:, 1:2] * e1 + z[:, 2:3] * e2))


@dataclass
class CirclePlan:
    """Sail a circle of ``radius_m`` about a centre offset (E, N) from the transponder."""

    label: str
    _: KW_ONLY
    radius_m: float = 150.0
    center_en_m: tuple[float, float] = (0.0, 0.0)
    speed_mps: float = 1.5
    turns: float = 1.0
    clockwise: bool = True
    crab_deg: float = 0.0


@dataclass
class StationPlan:
    """Hold station (DP) at an offset (E, N) from the transponder, turning through
    ``headings_deg`` with ``fixes_per_heading`` fixes at each; the vessel drifts slowly
    (``drift_m``). A spin check is a station at (0, 0); cardinal points are four."""

    label: str
    _: KW_ONLY
    offset_en_m: tuple[float, float] = (0.0, 0.0)
    headings_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
    fixes_per_heading: int = 50
    drift_m: float = 0.5


def spin(label: str = "SPIN", headings_deg: Sequence[float] = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0),
         fixes_per_heading: int = 50) -> StationPlan:
    """A spin over the transponder: one station, several headings."""
    return StationPlan(label, offset_en_m=(0.0, 0.0), headings_deg=tuple(headings_deg),
                       fixes_per_heading=fixes_per_heading)


def cardinal_points(offset_m: float, headings_deg: Sequence[float] = (0.0, 90.0, 180.0, 270.0),
                    fixes_per_heading: int = 50, prefix: str = "CP") -> list[StationPlan]:
    """Four stations north, east, south and west of the transponder at ``offset_m``, each
    turning through ``headings_deg`` (Kongsberg APOS's pattern)."""
    pts = {"N": (0.0, offset_m), "E": (offset_m, 0.0), "S": (0.0, -offset_m), "W": (-offset_m, 0.0)}
    return [StationPlan(f"{prefix}{k}", offset_en_m=v, headings_deg=tuple(headings_deg),
                        fixes_per_heading=fixes_per_heading)
            for k, v in pts.items()]


def box(half_size_m: float, half_length_m: float | None = None, clockwise: bool = True,
        prefix: str = "B") -> list[LinePlan]:
    """Four lines forming a box around the transponder, sailed in one sense."""
    L = half_length_m if half_length_m is not None else half_size_m
    courses = (0.0, 90.0, 180.0, 270.0) if clockwise else (0.0, 270.0, 180.0, 90.0)
    # a clockwise box keeps the transponder to starboard: d = -half_size (transponder to starboard)
    sign = -1.0 if clockwise else 1.0
    return [LinePlan(f"{prefix}{i + 1}", c, sign * half_size_m, half_length_m=L) for i, c in enumerate(courses)]


def _track(plan, sc: Scenario, t0: float, rng: np.random.Generator, shift: float = 0.0):
    """Horizontal transceiver track relative to the transponder (n, E N), heading, times
    (the track evaluated ``shift`` seconds after each recorded epoch)."""
    dt = sc.fix_interval_s
    if isinstance(plan, LinePlan):
        s0, s1 = plan.extent_m
        half, mid = (s1 - s0) / 2, (s0 + s1) / 2
        n = int(math.floor(2 * half / (plan.speed_mps * dt))) + 1
        t = t0 + dt * np.arange(n) + shift
        s = s0 + plan.speed_mps * (t - t0)
        ph = rng.uniform(0, 2 * np.pi)
        k = 2 * np.pi / plan.wander_wavelength_m
        u = (s - mid) / half
        cross = plan.offset_m + plan.wander_m * np.sin(k * s + ph) + plan.arc_sagitta_m * (1 - u * u)
        dcross = plan.wander_m * k * np.cos(k * s + ph) - 2 * plan.arc_sagitta_m * u / half
        th = math.radians(plan.course_deg)
        x_c, y_c = np.array([math.cos(th), -math.sin(th)]), np.array([math.sin(th), math.cos(th)])
        h = cross[:, None] * x_c + s[:, None] * y_c
        heading = plan.course_deg + np.degrees(np.arctan(dcross)) + plan.crab_deg
    elif isinstance(plan, CirclePlan):
        length = 2 * np.pi * plan.radius_m * plan.turns
        n = int(math.floor(length / (plan.speed_mps * dt))) + 1
        t = t0 + dt * np.arange(n) + shift
        sgn = -1.0 if plan.clockwise else 1.0
        phi = sgn * plan.speed_mps * (t - t0) / plan.radius_m      # polar angle, counter-clockwise from east
        h = np.asarray(plan.center_en_m) + plan.radius_m * np.column_stack([np.cos(phi), np.sin(phi)])
        vel = sgn * np.column_stack([-np.sin(phi), np.cos(phi)])
        heading = np.degrees(np.arctan2(vel[:, 0], vel[:, 1])) + plan.crab_deg
    elif isinstance(plan, StationPlan):
        m = plan.fixes_per_heading
        n = m * len(plan.headings_deg)
        t = t0 + dt * np.arange(n)
        heading = np.repeat(np.asarray(plan.headings_deg, dtype=float), m)
        t = t + shift
        phs = rng.uniform(0, 2 * np.pi, 2)
        w = 2 * np.pi / max(n * dt, 1.0)
        h = np.asarray(plan.offset_en_m) + plan.drift_m * np.column_stack(
            [np.sin(w * (t - t0) + phs[0]), np.sin(1.7 * w * (t - t0) + phs[1])])
    else:
        raise TypeError(f"unknown survey plan {plan!r}")
    return t, h, heading


def _leg_truth(plan, sc: Scenario, t0: float, rng: np.random.Generator, shift: float = 0.0):
    t, h_rel, heading = _track(plan, sc, t0, rng, shift)
    n = len(t)
    ph = rng.uniform(0, 2 * np.pi, 4)
    m = sc.motion
    heading = np.mod(heading + m.heading_wander_deg * np.sin(2 * np.pi * (t - t0) / m.heading_wander_period_s + ph[0]),
                     360.0)
    pitch = m.pitch_amp_deg * np.sin(2 * np.pi * t / m.pitch_period_s + ph[1])
    roll = m.roll_amp_deg * np.sin(2 * np.pi * t / m.roll_period_s + ph[2])
    heave = m.heave_amp_m * np.sin(2 * np.pi * t / m.heave_period_s + ph[3])
    C_nb = attitude2C_nb(heading, pitch, roll)
    lever_n = C_nb @ np.asarray(sc.lever_arm_b, dtype=float)
    T = np.asarray(sc.transponder_n, dtype=float)
    p = np.empty((n, 3))
    p[:, :2] = T[:2] + h_rel - lever_n[:, :2]
    p[:, 2] = sc.antenna_height_m + heave
    return t, p, heading, pitch, roll, C_nb


def _refracted_fixes(sc: Scenario, label: str, T: np.ndarray, p: np.ndarray, C_nb: np.ndarray,
                     t: np.ndarray) -> np.ndarray:
    """Fixes of one leg formed through ``sc.refraction`` (the transceiver at p + C_nb l; ``t``
    the fixes' times, s, for a fix model with casts in time)."""
    assert sc.refraction is not None  # called only for a scenario with a fix model
    p_tr = p + C_nb @ np.asarray(sc.lever_arm_b, dtype=float)
    pred = predict_fixes(sc.refraction, T, p_tr, C_nb, sc.misalignment_deg, time_s=t)
    if not pred.ok.all():
        raise ValueError(f"leg {label}: {int((~pred.ok).sum())} of {len(p)} fixes have no direct ray through the "
                         f"profile (a shadow zone or an impossible direction at the face); shorten the leg or change "
                         f"the profile")
    return pred.r_t


def _two_way_speed(sc: Scenario) -> float:
    """The speed (m/s) turning a fix's range into its two-way time (Scenario.ship_motion)."""
    c = None if sc.refraction is None else sc.refraction.usbl_sound_speed_mps
    return NOMINAL_SOUND_SPEED_MPS if c is None else float(c)


def _two_leg_fixes(r_rx: np.ndarray, fixes_at, speed_mps: float) -> np.ndarray:
    """Fixes (N, 3) in t whose range is the mean of the two legs: the receive leg ‖r_rx‖ and the
    transmit leg ‖fixes_at(tw)‖ from the pose the two-way time tw = 2 range / c before the
    fix; tw solved by fixed-point iteration (each step gains a factor ship speed / c)."""
    rho_rx = np.linalg.norm(r_rx, axis=1)
    rho = rho_rx
    for _ in range(6):
        rho = 0.5 * (rho_rx + np.linalg.norm(fixes_at(2.0 * rho / speed_mps), axis=1))
    return r_rx * (rho / rho_rx)[:, None]


def simulate_survey(scenario: Scenario, rng: np.random.Generator) -> SimulatedSurvey:
    """Simulate ``scenario`` with the generator ``rng`` (the only source of randomness)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed))")
    sc, nz = scenario, scenario.noise
    C_bt = misalignment2C_bt(*sc.misalignment_deg)
    T = np.asarray(sc.transponder_n, dtype=float)
    parts = []
    t0 = sc.start_time_s
    for plan in sc.lines:
        state = rng.bit_generator.state

        def twin_leg(shift, plan=plan, state=state, t0=t0):
            # the same leg (same random phases) seen ``shift`` seconds after each epoch
            twin = np.random.Generator(type(rng.bit_generator)())
            twin.bit_generator.state = state
            _, p_s, _, _, _, C_s = _leg_truth(plan, sc, t0, twin, shift)
            return p_s, C_s

        def fixes(p_at, C_at, t_at, plan=plan):
            if sc.refraction is None:
                return predict_fix(T, p_at, C_at, sc.lever_arm_b, C_bt)
            return _refracted_fixes(sc, plan.label, T, p_at, C_at, t_at)

        t, p, hd, pt, rl, C_nb = _leg_truth(plan, sc, t0, rng)
        # where the fix was measured: latency_s after its stamp
        p_f, C_nb_f = twin_leg(sc.latency_s) if sc.latency_s else (p, C_nb)
        r_t = fixes(p_f, C_nb_f, t)
        if sc.ship_motion:
            def moved(tw, t=t):
                p_s, C_s = twin_leg(sc.latency_s - tw)
                return fixes(p_s, C_s, t)
            r_t = _two_leg_fixes(r_t, moved, _two_way_speed(sc))
        parts.append((plan.label, t, p, hd, pt, rl, r_t))
        t0 = t[-1] + sc.line_gap_s
    label = np.concatenate([np.full(len(q[1]), q[0]) for q in parts])
    t, p, hd, pt, rl, r_t = (np.concatenate([q[i] for q in parts]) for i in range(1, 7))
    n = len(t)
    if nz.sigma_range_m > 0 or nz.sigma_angle_deg > 0:
        r_t = r_t + usbl_noise(r_t, nz.sigma_range_m, math.radians(nz.sigma_angle_deg), rng)
    outliers = np.zeros(n, dtype=bool)
    if nz.outlier_fraction > 0:
        k = int(round(nz.outlier_fraction * n))
        idx = rng.choice(n, size=k, replace=False)
        direction = rng.standard_normal((k, 3))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        r_t[idx] += direction * rng.uniform(nz.outlier_min_m, nz.outlier_max_m, k)[:, None]
        outliers[idx] = True
    nav = nz.navigation
    hd = np.mod(hd + nav.sigma_heading_deg * rng.standard_normal(n), 360.0)
    pt = pt + nav.sigma_pitch_deg * rng.standard_normal(n)
    rl = rl + nav.sigma_roll_deg * rng.standard_normal(n)
    p = p + np.column_stack([nav.sigma_gnss_h_m * rng.standard_normal((n, 2)),
                             nav.sigma_gnss_v_m * rng.standard_normal(n)])
    survey = Survey(time=t, line=label, p_n=p, heading=hd, pitch=pt, roll=rl, r_t=r_t, source="<simulated>",
                    time_is_utc=True, meta={"simulated": True, "ship_motion": bool(sc.ship_motion)})
    truth = {
        "alpha_deg": sc.misalignment_deg[0], "beta_deg": sc.misalignment_deg[1], "gamma_deg": sc.misalignment_deg[2],
        "transponder_n": list(sc.transponder_n), "lever_arm_b": list(sc.lever_arm_b),
        "latency_s": float(sc.latency_s), "n_fixes": int(n), "n_outliers": int(outliers.sum()),
        "scenario": sc.to_dict(),
    }
    return SimulatedSurvey(survey=survey, truth=truth, outlier_mask=outliers)


def chen2013_lines(half_length_m: float = 300.0, scale: float = 1.0) -> list[LinePlan]:
    """The eight lines of the Chen 2013 trial L1-L8: its courses, its offsets d times ``scale``, each run from
    -half_length_m to +half_length_m (m) about the closest approach, wandering 4 m across the
    course, the vessel crabbing (+2 deg on odd lines, -1.5 deg on even)."""
    return [LinePlan(f"L{i + 1}", c, d * scale, half_length_m=half_length_m, wander_m=4.0,
                     crab_deg=(2.0 if i % 2 == 0 else -1.5))
            for i, (c, d) in enumerate(zip(CHEN2013_COURSES_DEG, CHEN2013_D_M))]


def chen2013_trial(noise: Noise | None = None, **overrides: Any) -> Scenario:
    """The Chen 2013 sea trial: eight lines L1-L8 at the Table 4 offsets d over a transponder
    at 297.09 m depth, the Table 3 mean misalignment, the instrument accuracies of the Chen 2013 trial."""
    sc = Scenario(lines=chen2013_lines(), noise=noise if noise is not None else Noise())
    return replace(sc, **overrides) if overrides else sc


def system_applies(survey: Survey, applied_rotation: np.ndarray | Sequence[Sequence[float]]) -> Survey:
    """The survey as a USBL system outputs it when an alignment is entered in it: the system
    takes the entered values as the transceiver's orientation C_e (3x3, usblcal's b axes,
    transceiver -> vessel; e.g. ``VendorConvention.applied_rotation(values)``) and outputs
    ``C_e r_t`` for each raw fix r_t. A copy; the other columns are unchanged."""
    C = np.asarray(applied_rotation, dtype=float)
    if C.shape != (3, 3) or not np.allclose(C @ C.T, np.eye(3), atol=1e-9):
        raise ValueError("applied_rotation must be a 3x3 rotation matrix")
    return replace(survey, r_t=rotate(C, survey.r_t), meta={**survey.meta, "system_applied": C.tolist()})


#: old names of the Chen 2013 trial's constants, read with a DeprecationWarning
_RENAMED = {"SEED_TRANSPONDER_N": "CHEN2013_TRANSPONDER_N", "SEED_MISALIGNMENT_DEG": "CHEN2013_MISALIGNMENT_DEG",
            "SEED_D_M": "CHEN2013_D_M", "SEED_COURSES_DEG": "CHEN2013_COURSES_DEG", "seed_trial": "chen2013_trial",
            "seed_lines": "chen2013_lines"}

__getattr__ = _lazy.deprecated_names(__name__, _RENAMED)
