"""Simulated surveys written out as telegram logs (for the ingest end-to-end tests).

:func:`simulate_logs`: truth is a function of time (straight lines over the transponder,
wave motion), so every stream is sampled at its own rate: GGA+ZDA at 10 Hz, TSS1+HDT or
PASHR at 50 Hz, $PSIMSSB (levelled, head-up) at 1 Hz, each line prefixed by a logger stamp.

:func:`simulate_track_logs`: one continuous track (:func:`track_plan`, :func:`build_track`)
of eight passes wandering across their courses with the vessel crabbing, joined by turns,
with a loiter, transits and runs that never pass the transponder, sampled at 20 Hz
(GNSS 10 Hz, fixes 1 Hz, optional USBL noise from a seeded generator); its truth says
what every fix is (``kind``) for the line-split tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from usblcal.align.project import ProjectionSpec, make_projector
from usblcal.frames import attitude2C_nb, georeference, misalignment2C_bt, predict_fix, raw2levelled, rot_z
from usblcal.read.telegrams import writer as w
from usblcal.simulate.survey import usbl_noise

T_N = np.array([163780.57, 2489603.35, -297.09])   # the transponder of Chen's (2013) trial, TWD97/TM2 (EPSG:3826)
MIS = (0.9908, 5.6575, 1.9697)
LEVER = (3.5, -2.0, -7.0)
SEP = 20.0


@dataclass
class Leg:
    label: str
    course: float
    offset: float
    t0: float
    half_length: float = 300.0
    speed: float = 2.0

    @property
    def t1(self) -> float:
        return self.t0 + 2 * self.half_length / self.speed


def legs(t_start: float, half_length: float = 300.0) -> list[Leg]:
    out, t = [], t_start
    for k, (c, d) in enumerate(((0.0, 8.0), (90.0, -12.0), (180.0, 5.0), (270.0, 15.0))):
        leg = Leg(f"L{k + 1}", c, d, t, half_length)
        out.append(leg)
        t = leg.t1 + 120.0
    return out


def truth(t: np.ndarray, lg: list[Leg]) -> dict:
    """Antenna position (grid), grid heading, pitch, roll, heave at times t (inside legs)."""
    t = np.asarray(t, float)
    E = np.full(t.size, np.nan)
    N = E.copy()
    hd = E.copy()
    for L in lg:
        m = (t >= L.t0 - 1e-9) & (t <= L.t1 + 1e-9)
        s = -L.half_length + L.speed * (t[m] - L.t0)
        th = np.deg2rad(L.course)
        cross = L.offset + 2.0 * np.sin(2 * np.pi * s / 200.0)
        E[m] = T_N[0] + cross * np.cos(th) + s * np.sin(th)
        N[m] = T_N[1] - cross * np.sin(th) + s * np.cos(th)
        hd[m] = np.mod(L.course + 1.5 + 0.5 * np.sin(2 * np.pi * t[m] / 90.0), 360.0)
    g = _waves(t, hd)
    g.update(E=E, N=N, H=3.0 + g["heave"])     # transceiver-track shape: antenna follows
    return g


def _waves(t: np.ndarray, hd: np.ndarray) -> dict:
    """Wave motion at times t with grid heading hd: heading, pitch, roll, heave and C_nb."""
    pitch = 1.5 * np.sin(2 * np.pi * t / 6.5)
    roll = 3.0 * np.sin(2 * np.pi * t / 8.0 + 0.3)
    heave = 0.5 * np.sin(2 * np.pi * t / 7.0)
    return {"heading": hd, "pitch": pitch, "roll": roll, "heave": heave, "C": attitude2C_nb(hd, pitch, roll)}


def _nav_lines(proj, tg, g, ta, a, attitude: str, roll_bias: float = 0.0, gnss_quality: tuple = (12, 0.8)
               ) -> tuple[list, list]:
    """(stamp, sentence) lines: GGA+ZDA at tg (truth g), attitude at ta (truth a); GGA with
    ``gnss_quality`` (satellites, HDOP)."""
    lat, lon = proj.inverse(g["E"], g["N"])
    gl = list(zip(w.gga(tg, lat, lon, g["H"] - SEP, np.full(tg.size, SEP), satellites=gnss_quality[0],
                        hdop=gnss_quality[1]), w.zda(tg)))
    gnss = [(t, s) for t, pair in zip(tg, gl) for s in pair]
    la, lo = proj.inverse(a["E"], a["N"])
    true_hd = np.mod(a["heading"] + proj.convergence(la, lo), 360.0)
    att = []
    if attitude == "tss1":
        pairs = list(zip(w.tss1(a["pitch"], a["roll"] + roll_bias, a["heave"]), w.hdt(true_hd)))
        att = [(t, s) for t, pair in zip(ta, pairs) for s in pair]
    elif attitude == "pashr":
        att = list(zip(ta, w.pashr(ta, true_hd, a["pitch"], a["roll"], a["heave"])))
    return gnss, att


def _write(tmp_path, layout: str, streams) -> list:
    """Write (name, [(stamp, sentence)]) streams as log files; their paths."""
    paths = []
    for name, lines in streams:
        ts = np.array([t for t, _ in lines])
        txt = w.prefix([s for _, s in lines], ts, layout) if layout != "bare" else [s for _, s in lines]
        p = tmp_path / name
        p.write_text("\n".join(txt) + "\n")
        paths.append(p)
    return paths


def simulate_logs(tmp_path, *, attitude: str = "tss1", layout: str = "navipac", t_start: float = 1797206400.0 - 1500.0,
                  usbl: str = "psimssb", roll_bias: float = 0.0, half_length: float = 300.0,
                  gnss_quality: tuple = (12, 0.8)):
    """Write the logs; return (paths, truth survey DataFrame). Default start: 25 min before
    2026-12-14T00:00Z, so the survey crosses midnight.

    usbl: ``psimssb`` (levelled head-up), ``north`` ($PSIMSSB north-up, x east),
    ``psimsns`` (head-up with the system's attitude in $PSIMSNS), ``psonlld`` (absolute
    lat/lon computed by a system that applied the true alignment and lever arm).
    roll_bias: added to the attitude stream's roll (not to the system's own attitude).
    gnss_quality: (satellites, HDOP) written in every GGA."""
    lg = legs(t_start, half_length)
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    C_bt = misalignment2C_bt(*MIS)
    rows = []
    lines_gnss, lines_att, lines_usbl = [], [], []
    for L in lg:
        tg = np.round(np.arange(L.t0, L.t1 + 1e-9, 0.1), 3)
        ta = np.round(np.arange(L.t0, L.t1 + 1e-9, 0.02), 3)
        tf = np.arange(np.ceil(L.t0) + 1.0, L.t1 - 1.0, 1.0)
        gnss, att = _nav_lines(proj, tg, truth(tg, lg), ta, truth(ta, lg), attitude, roll_bias, gnss_quality)
        lines_gnss += gnss
        lines_att += att
        f = truth(tf, lg)
        r_t = predict_fix(T_N, np.column_stack([f["E"], f["N"], f["H"]]), f["C"], LEVER, C_bt)
        lev = raw2levelled(r_t, f["pitch"], f["roll"])
        fl, fo = proj.inverse(f["E"], f["N"])
        f_true_hd = np.mod(f["heading"] + proj.convergence(fl, fo), 360.0)
        if usbl in ("psimssb", "psimsns"):
            lines_usbl += list(zip(tf, w.psimssb(tf, "B01", lev[:, 0], lev[:, 1], -lev[:, 2])))
        if usbl == "psimsns":
            lines_usbl += list(zip(tf, w.psimsns(tf, "B01", f_true_hd, f["pitch"], f["roll"], f["heave"])))
        if usbl == "north":
            nu = np.einsum("nij,nj->ni", rot_z(-f_true_hd, degrees=True), lev)
            lines_usbl += list(zip(tf,
                                   [w.sentence(f"PSIMSSB,{ts},B01,A,,C,N,M,{a:.3f},{b:.3f},{c:.3f},0.5,N,,")
                                    for ts, a, b, c in zip(w.hhmmss(tf, 3), nu[:, 0], nu[:, 1], -nu[:, 2])]))
        if usbl == "psonlld":
            Tg = georeference(np.column_stack([f["E"], f["N"], f["H"]]), f["C"], r_t, LEVER, C_bt)
            tl, tlo = proj.inverse(Tg[:, 0], Tg[:, 1])
            lines_usbl += list(zip(tf, [w.sentence(f"PSONLLD,{ts},1101,A,{a:.9f},{b:.9f},{-c:.3f},1.0,0.8,45.0,0.5,,,,")
                                        for ts, a, b, c in zip(w.hhmmss(tf, 3), tl, tlo, Tg[:, 2])]))
        lab = np.full(tf.size, L.label)
        rows.append(pl.DataFrame({"time": tf, "line": lab, "easting": f["E"], "northing": f["N"], "height": f["H"],
                                  "heading": f["heading"], "pitch": f["pitch"], "roll": f["roll"],
                                  "x": r_t[:, 0], "y": r_t[:, 1], "z": r_t[:, 2]}))
    if attitude == "em3000":      # one binary file at 50 Hz over the whole survey (no times in it)
        ta = np.round(np.arange(lg[0].t0, lg[-1].t1 + 1e-9, 0.02), 3)
        a = truth(ta, lg)
        hd = np.nan_to_num(a["heading"])
        E, N = np.where(np.isfinite(a["E"]), a["E"], T_N[0]), np.where(np.isfinite(a["N"]), a["N"], T_N[1])
        la, lo = proj.inverse(E, N)
        true_hd = np.mod(hd + proj.convergence(la, lo), 360.0)
        rec = np.zeros(ta.size, dtype=[("sync", "u1"), ("id", "u1"), ("roll", "<i2"), ("pitch", "<i2"),
                                       ("heave", "<i2"), ("heading", "<u2")])
        rec["sync"], rec["id"] = 0x90, 0x90
        rec["roll"] = np.round(a["roll"] * 100)
        rec["pitch"] = np.round(a["pitch"] * 100)
        rec["heave"] = np.round(a["heave"] * 100)
        rec["heading"] = np.round(true_hd * 100) % 36000
        (tmp_path / "attitude.bin").write_bytes(rec.tobytes())
        lines_att = [(ta[0], w.sentence("GPTXT,01,01,01,no attitude telegrams"))]
    paths = _write(tmp_path, layout, (("gnss.log", lines_gnss), ("attitude.log", lines_att), ("usbl.log", lines_usbl)))
    return paths, pl.concat(rows)


# ----------------------------------------------------------------------------- continuous tracks
# A whole survey as one track sampled at RATE Hz: passes over the transponder (wandering
# across the course, the vessel crabbing) joined by turns (Dubins: arcs of radius TURN_R
# and straight transits), a loiter near the transponder and runs that never pass it.

RATE = 20.0                    # Hz: attitude; GNSS every 2nd sample, a fix every RATE-th
TURN_R = 40.0                  # m
SEED_COURSES = (358.5, 180.0, 90.0, 270.0, 45.0, 225.0, 135.0, 315.0)
SEED_D = (8.67, 3.71, 13.03, -7.56, 5.38, 5.33, 4.25, 16.99)


def _axes(course: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, x): direction of travel and starboard, (E, N), of a course (deg clockwise from grid north)."""
    c = np.deg2rad(course)
    return np.array([np.sin(c), np.cos(c)]), np.array([np.cos(c), -np.sin(c)])


@dataclass
class Run:
    """A straight run along ``course`` at signed offset from the transponder (starboard of it
    positive, Chen's (2013) d), from along-track ``start`` to ``end`` m (0: closest approach),
    wandering across the course by sum(a sin(2 pi s / wavelength + phase)) and crabbing."""

    kind: str                       # "pass" (over the transponder) or "no_pass"
    label: str
    course: float
    offset: float
    start: float = -250.0
    end: float = 250.0
    speed: float = 2.5
    crab: float = 0.0
    wander: tuple = ()              # ((amplitude m, wavelength m, phase rad), ...)

    def at(self, s: np.ndarray) -> np.ndarray:
        u, x = _axes(self.course)
        cross = self.offset + sum(a * np.sin(2 * np.pi * s / wl + ph) for a, wl, ph in self.wander)
        return s[:, None] * u + np.asarray(cross + 0.0 * s)[:, None] * x

    def points(self, s0: float = 0.0) -> np.ndarray:
        """Positions (relative to the transponder) every speed / RATE m, from s0 m past the start."""
        s = np.arange(self.start + s0, self.end, self.speed / RATE)
        return self.at(s)


def _dubins(p0, c0, p1, c1, r: float = TURN_R) -> tuple[list, float]:
    """The shortest circle-straight-circle path from (p0, course c0) to (p1, course c1):
    ([(kind, length, function of arc length -> point)], total length)."""
    psi0, psi1 = np.pi / 2 - np.deg2rad(c0), np.pi / 2 - np.deg2rad(c1)      # CCW from east
    side = {"L": 1.0, "R": -1.0}
    best = None
    for kind in ("LSL", "RSR", "LSR", "RSL"):
        k0, k1 = side[kind[0]], side[kind[2]]
        ca = np.asarray(p0) + k0 * r * np.array([-np.sin(psi0), np.cos(psi0)])
        cb = np.asarray(p1) + k1 * r * np.array([-np.sin(psi1), np.cos(psi1)])
        v = cb - ca
        dist, th = float(np.hypot(*v)), float(np.arctan2(v[1], v[0]))
        if k0 == k1:
            psis, ell = th, dist
        else:
            if dist < 2 * r:
                continue
            ell = float(np.sqrt(dist ** 2 - 4 * r ** 2))
            psis = th + k0 * np.arctan2(2 * r, ell)
        a1 = np.mod(k0 * (psis - psi0), 2 * np.pi)
        a2 = np.mod(k1 * (psi1 - psis), 2 * np.pi)
        total = r * (a1 + a2) + ell
        if best is None or total < best[0]:
            best = (total, ca, cb, k0, k1, psis, ell, a1, a2)
    total, ca, cb, k0, k1, psis, ell, a1, a2 = best

    def arc(c, k, psi):
        return lambda s: c + k * r * np.column_stack([np.sin(psi + k * s / r), -np.cos(psi + k * s / r)])
    start = ca + k0 * r * np.array([np.sin(psis), -np.cos(psis)])
    parts = [("turn", r * a1, arc(ca, k0, psi0)),
             ("transit", ell, lambda s: start + s[:, None] * np.array([np.cos(psis), np.sin(psis)])),
             ("turn", r * a2, arc(cb, k1, psis))]
    return parts, total


def _drift(p0, duration: float, rng: np.random.Generator) -> np.ndarray:
    """A loiter: drifting at about 0.06 m/s, meandering, for ``duration`` s."""
    t = np.arange(0.0, duration, 1.0 / RATE)
    d = rng.uniform(0, 2 * np.pi)
    w = 2 * np.pi * t / duration
    return np.asarray(p0) + 0.06 * np.column_stack([t * np.sin(d) + 15 * np.sin(w), t * np.cos(d) + 10 * (1 - np.cos(w))])


def track_plan(wander: float, crab: float, rng: np.random.Generator) -> list:
    """The eight seed passes (courses and offsets of the Chen (2013) sea trial, 500 m each), a loiter
    after the fourth, then a run 400 m off the transponder and one that stops 120 m short
    of it. wander: the largest cross-track excursion (m; two sinusoids); crab: the largest
    heading offset from course (deg, changing sign and size from run to run)."""
    def wv():
        ph = rng.uniform(0, 2 * np.pi, 2)
        return ((0.65 * wander, rng.uniform(140, 220), ph[0]), (0.35 * wander, rng.uniform(45, 80), ph[1]))

    def cr():
        return float(crab * rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.0))
    plan = [Run("pass", f"L{k + 1}", c, d, crab=cr(), wander=wv()) for k, (c, d) in enumerate(zip(SEED_COURSES, SEED_D))]
    plan.insert(4, ("loiter", np.array([-60.0, -70.0]), 90.0, 240.0, 225.0))   # (at, arrive on, s, leave on)
    plan += [Run("no_pass", "far", 225.0, 400.0, crab=cr(), wander=wv()),
             Run("no_pass", "short", 110.0, 10.0, start=-500.0, end=-120.0, crab=cr(), wander=wv())]
    return plan


def build_track(plan: list, rng: np.random.Generator, speed: float = 2.5, turn_radius: float = TURN_R):
    """Dense samples (RATE Hz) of the planned track: positions (relative to the transponder,
    (n, 2)), kind ("pass", "turn", "transit", "loiter", "no_pass"), run label and crab per sample."""
    pts, kind, label, crab = [], [], [], []

    def add(p, k, lab, c):
        pts.append(p)
        kind.extend([k] * len(p))
        label.extend([lab] * len(p))
        crab.append(np.full(len(p), np.nan) if c is None else np.full(len(p), c))

    here = course = None
    rest = 0.0                            # arc length left over from the last step (m)
    for item in plan:
        if isinstance(item, Run):
            a = item.at(np.array([item.start]))[0]
            c_in = item.course
        else:
            a, c_in = item[1], item[2]
        if here is not None:              # the turn onto it
            parts, _ = _dubins(here, course, a, c_in, turn_radius)
            for k, length, f in parts:
                s = np.arange(rest, length, speed / RATE)
                if s.size:
                    add(f(s), k, "", None)
                rest = (s[-1] + speed / RATE - length) if s.size else rest - length
        if isinstance(item, Run):
            p = item.points(rest)
            add(p, item.kind, item.label, item.crab)
            here, course = item.at(np.array([item.end]))[0], item.course
            rest = 0.0
        else:
            p = _drift(a, item[3], rng)
            add(p, "loiter", "", None)
            here, course, rest = p[-1], item[4], 0.0
    p = np.vstack(pts)
    c = np.concatenate(crab)
    i = np.arange(c.size)
    known = np.isfinite(c)
    c = np.interp(i, i[known], c[known])       # the crab changes through the turns
    return p, np.array(kind), np.array(label), c


def simulate_track_logs(tmp_path, *, wander: float = 4.5, crab: float = 2.0, seed: int = 12,
                        sigma_range: float = 0.05, sigma_angle_deg: float = 0.05, attitude: str = "tss1",
                        layout: str = "navipac", t_start: float = 1797206400.0 - 1500.0):
    """Write logs of a continuous survey (:func:`track_plan`) with USBL noise on the fixes;
    return (paths, truth): every fix's truth (the fixes as written, before the telegrams'
    rounding) with its ``kind`` and ``line`` (the pass label; "" off the passes)."""
    rng = np.random.default_rng(seed)
    xy, kind, label, crab_deg = build_track(track_plan(wander, crab, rng), rng)
    n = xy.shape[0]
    t = np.round(t_start + np.arange(n) / RATE, 3)
    vel = np.gradient(xy, axis=0)
    cog = np.rad2deg(np.arctan2(vel[:, 0], vel[:, 1]))
    loiter = kind == "loiter"
    cog[loiter] = 200.0 + 20.0 * np.sin(2 * np.pi * (t[loiter] - t[loiter][0]) / 300.0)   # weathervaning
    hd = np.mod(cog + crab_deg + 0.3 * np.sin(2 * np.pi * t / 90.0), 360.0)
    E, N = T_N[0] + xy[:, 0], T_N[1] + xy[:, 1]
    g = _waves(t, hd)
    g.update(E=E, N=N, H=3.0 + g["heave"])
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    step = int(RATE)
    ig = np.arange(0, n, 2)
    fi = np.arange(step, n - step, step)
    C_bt = misalignment2C_bt(*MIS)
    p_f = np.column_stack([E[fi], N[fi], g["H"][fi]])
    r_t = predict_fix(T_N, p_f, g["C"][fi], LEVER, C_bt)
    r_t = r_t + usbl_noise(r_t, sigma_range, np.deg2rad(sigma_angle_deg), rng)
    lev = raw2levelled(r_t, g["pitch"][fi], g["roll"][fi])
    usbl = list(zip(t[fi], w.psimssb(t[fi], "B01", lev[:, 0], lev[:, 1], -lev[:, 2])))
    gnss, att = _nav_lines(proj, t[ig], {k: v[ig] for k, v in g.items()}, t, g, attitude)
    paths = _write(tmp_path, layout, (("gnss.log", gnss), ("attitude.log", att), ("usbl.log", usbl)))
    truth = pl.DataFrame({"time": t[fi], "kind": kind[fi], "line": np.where(kind[fi] == "pass", label[fi], ""),
                          "run": label[fi], "easting": E[fi], "northing": N[fi], "height": g["H"][fi],
                          "heading": hd[fi], "pitch": g["pitch"][fi], "roll": g["roll"][fi],
                          "x": r_t[:, 0], "y": r_t[:, 1], "z": r_t[:, 2]})
    return paths, truth
