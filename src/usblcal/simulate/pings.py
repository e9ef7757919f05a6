"""Simulated box-in pings with known truth: two-way travel times to one or more transponders.

The vessel sails circles (and, at radius 0, spins on station) around each transponder;
it keeps moving during every round trip, so the receive pose differs from the transmit
pose. A ping's two-way time is the down leg from the transducer at transmit to the
transponder, the transponder's turn-around delay, and the up leg back to the transducer
at receive, each leg the eigenray through ``speed_scale`` times the profile (by default
the same ray tracer the box-in solver uses; any model of :mod:`usblcal.correct.soundspeed`
can be given). The receive epoch is solved by fixed-point iteration (the up leg depends
on where the vessel is when the reply arrives).
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, asdict, dataclass, field

import numpy as np

from ..correct.soundspeed import ConstantSpeed, HarmonicMean, RayTrace
from ..frames import attitude2C_nb
from ..read.pings import Pings
from ..read.svp import SoundSpeedProfile
from .survey import Motion

__all__ = ["PingTransponder", "PingScenario", "SimulatedPings", "simulate_pings", "layered_profile"]


@dataclass
class PingTransponder:
    """A transponder: id, position in n (E, N, U; U up, below the surface), turn-around delay (s),
    and its own circle radii (None: the scenario's)."""

    id: str
    position_n: tuple[float, float, float]
    turnaround_s: float = 0.0
    radii_m: tuple[float, ...] | None = None


@dataclass
class PingScenario:
    """A box-in: circles of ``radii_m`` about each transponder (0: a spin on station)."""

    transponders: list
    _: KW_ONLY
    radii_m: tuple[float, ...] = (0.0, 300.0, 800.0)
    speed_mps: float = 2.0
    ping_interval_s: float = 4.0
    pings_per_circle: int = 60
    lever_arm_b: tuple[float, float, float] = (1.5, -2.0, -6.0)
    antenna_height_m: float = 3.0
    surface_height_m: float = 0.0
    speed_scale: float = 1.0
    sigma_travel_time_s: float = 0.0
    sigma_gnss_m: float = 0.0
    outlier_fraction: float = 0.0
    outlier_min_s: float = 2e-3
    outlier_max_s: float = 20e-3
    motion: Motion = field(default_factory=Motion)
    start_time_s: float = 1271736000.0

    def to_dict(self) -> dict:
        """The scenario as plain JSON-able values (its fields, in their units)."""
        return asdict(self)


@dataclass
class SimulatedPings:
    """Simulated pings with their truth: ``pings`` as read from a ping table; ``truth`` the
    true transponder positions (E, N, U in n, m), travel-time bias (s) and speed scale;
    ``outlier_mask`` the pings made outliers."""

    pings: Pings
    truth: dict
    outlier_mask: np.ndarray


def layered_profile(kind: str = "strong", max_depth_m: float = 2500.0) -> SoundSpeedProfile:
    """Test profiles: 'strong' (warm mixed layer, a 60 m/s thermocline over 150 m, a sound
    channel minimum near 900 m, pressure gradient below, sampled every 5-50 m), 'linear'."""
    if kind == "linear":
        z = np.array([0.0, max_depth_m])
        return SoundSpeedProfile(z, 1480.0 + 0.017 * z, source="<linear>")
    if kind != "strong":
        raise ValueError(f"unknown profile kind {kind!r}")
    z = np.unique(np.concatenate([np.arange(0.0, 300.0, 5.0), np.arange(300.0, max_depth_m + 1, 50.0)]))
    c = (1535.0 - 60.0 / (1 + np.exp(-(z - 120.0) / 25.0)) - 8.0 * np.exp(-((z - 900.0) / 250.0) ** 2)
         + 0.0165 * np.maximum(z - 900.0, 0.0))
    return SoundSpeedProfile(z, c, source="<strong layered>")


class _Leg:
    """Vessel pose as a function of time (vectorised): a circle of radius R about centre."""

    def __init__(self, centre_en, radius, speed, t0, sc: PingScenario, phases):
        self.c, self.R, self.v, self.t0, self.sc, self.ph = np.asarray(centre_en, float), radius, speed, t0, sc, phases

    def pose(self, t):
        t = np.asarray(t, dtype=float)
        m = self.sc.motion
        if self.R > 0:
            phi = -self.v * (t - self.t0) / self.R + self.ph[4]          # clockwise
            h = self.c + self.R * np.column_stack([np.cos(phi), np.sin(phi)])
            heading = np.degrees(np.arctan2(np.sin(phi), -np.cos(phi)))   # tangent, clockwise from north
        else:                                                             # spin on station, 3 deg/s
            h = self.c + 0.5 * np.column_stack([np.sin(0.01 * (t - self.t0)), np.cos(0.013 * (t - self.t0))])
            heading = 3.0 * (t - self.t0)
        heading = np.mod(heading + m.heading_wander_deg * np.sin(2 * np.pi * t / m.heading_wander_period_s
                                                                 + self.ph[0]), 360)
        pitch = m.pitch_amp_deg * np.sin(2 * np.pi * t / m.pitch_period_s + self.ph[1])
        roll = m.roll_amp_deg * np.sin(2 * np.pi * t / m.roll_period_s + self.ph[2])
        up = self.sc.antenna_height_m + m.heave_amp_m * np.sin(2 * np.pi * t / m.heave_period_s + self.ph[3])
        return np.column_stack([h, up]), np.column_stack([heading, pitch, roll])


def simulate_pings(scenario: PingScenario, profile: SoundSpeedProfile, rng: np.random.Generator, *,
                   model: ConstantSpeed | HarmonicMean | RayTrace | None = None) -> SimulatedPings:
    """Simulate ``scenario`` through ``profile`` (true speed = speed_scale x profile) with ``rng``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed))")
    sc = scenario
    model = model if model is not None else RayTrace(profile, table=False)    # the truth: every ray traced exactly
    lever = np.asarray(sc.lever_arm_b, dtype=float)
    rows = []
    t0 = sc.start_time_s
    for tp in sc.transponders:
        T = np.asarray(tp.position_n, dtype=float)
        for R in (tp.radii_m if tp.radii_m is not None else sc.radii_m):
            leg = _Leg(T[:2], float(R), sc.speed_mps, t0, sc, rng.uniform(0, 2 * np.pi, 5))
            n = sc.pings_per_circle
            interval = (2 * math.pi * R / sc.speed_mps / n) if R > 0 else sc.ping_interval_s
            t_tx = t0 + interval * np.arange(n)

            def transducer(t, leg=leg):
                p, hpr = leg.pose(t)
                return p, hpr, p + np.einsum("nij,j->ni", attitude2C_nb(*hpr.T), lever)

            p_tx, a_tx, P_tx = transducer(t_tx)
            down = model.one_way(P_tx, T, sc.surface_height_m).time_s / sc.speed_scale
            tt = 2 * down + tp.turnaround_s     # the two-way time itself: t_rx - t_tx loses 0.2 us at epoch 1e9 s
            for _ in range(6):
                p_rx, a_rx, P_rx = transducer(t_tx + tt)
                up = model.one_way(P_rx, T, sc.surface_height_m).time_s / sc.speed_scale
                tt = down + tp.turnaround_s + up
            p_rx, a_rx, _ = transducer(t_tx + tt)
            rows.append((np.full(n, tp.id), t_tx, tt, p_tx, a_tx, p_rx, a_rx))
            t0 = t_tx[-1] + 60.0
    ids, t_tx, tt, p_tx, a_tx, p_rx, a_rx = (np.concatenate([r[k] for r in rows]) for k in range(7))
    n = len(t_tx)
    t_rx = t_tx + tt
    if sc.sigma_travel_time_s > 0:
        tt = tt + sc.sigma_travel_time_s * rng.standard_normal(n)
    outliers = np.zeros(n, dtype=bool)
    if sc.outlier_fraction > 0:
        k = int(round(sc.outlier_fraction * n))
        idx = rng.choice(n, size=k, replace=False)
        tt[idx] += rng.uniform(sc.outlier_min_s, sc.outlier_max_s, k)     # late arrivals (multipath)
        outliers[idx] = True
    if sc.sigma_gnss_m > 0:
        p_tx = p_tx + sc.sigma_gnss_m * rng.standard_normal(p_tx.shape)
        p_rx = p_rx + sc.sigma_gnss_m * rng.standard_normal(p_rx.shape)
    pings = Pings(transponder=ids.astype(str), time_tx=t_tx, time_rx=t_rx, travel_time=tt, p_tx=p_tx,
                  attitude_tx=a_tx, p_rx=p_rx, attitude_rx=a_rx, source="<simulated>",
                  meta={"simulated": True, "time_is_utc": True, "receive_pose_given": True})
    truth = {
        "transponders": [{"id": tp.id, "transponder_n": list(map(float, tp.position_n)),
                          "travel_time_bias_s": float(tp.turnaround_s)} for tp in sc.transponders],
        "sound_speed_scale": float(sc.speed_scale), "lever_arm_b": list(map(float, sc.lever_arm_b)),
        "surface_height_m": float(sc.surface_height_m), "n_pings": int(n), "n_outliers": int(outliers.sum()),
        "scenario": sc.to_dict(),
    }
    return SimulatedPings(pings=pings, truth=truth, outlier_mask=outliers)
