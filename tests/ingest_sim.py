"""A continuous simulated survey written out as telegram logs (for the ingest end-to-end tests).

Truth is a function of time (straight lines over the transponder, wave motion), so every
stream is sampled at its own rate: GGA+ZDA at 10 Hz, TSS1+HDT or PASHR at 50 Hz, $PSIMSSB
(levelled, head-up) at 1 Hz, each line prefixed by a logger stamp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from usblcal.align.project import ProjectionSpec, make_projector
from usblcal.frames import attitude2C_nb, georeference, misalignment2C_bt, predict_fix, raw2levelled, rot_z
from usblcal.read.telegrams import writer as w

T_N = np.array([163780.57, 2489603.35, -297.09])   # the seed's transponder, TWD97/TM2 (EPSG:3826)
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
    pitch = 1.5 * np.sin(2 * np.pi * t / 6.5)
    roll = 3.0 * np.sin(2 * np.pi * t / 8.0 + 0.3)
    heave = 0.5 * np.sin(2 * np.pi * t / 7.0)
    C = attitude2C_nb(hd, pitch, roll)
    p_tr = np.column_stack([E, N, 3.0 + heave])      # transceiver-track shape: antenna follows
    return {"E": p_tr[:, 0], "N": p_tr[:, 1], "H": p_tr[:, 2], "heading": hd, "pitch": pitch, "roll": roll,
            "heave": heave, "C": C}


def simulate_logs(tmp_path, *, attitude: str = "tss1", layout: str = "navipac", t_start: float = 1797206400.0 - 1500.0,
                  usbl: str = "psimssb", roll_bias: float = 0.0, half_length: float = 300.0):
    """Write the logs; return (paths, truth survey DataFrame). Default start: 25 min before
    2026-12-14T00:00Z, so the survey crosses midnight.

    usbl: ``psimssb`` (levelled head-up), ``north`` ($PSIMSSB north-up, x east),
    ``psimsns`` (head-up with the system's attitude in $PSIMSNS), ``psonlld`` (absolute
    lat/lon computed by a system that applied the true alignment and lever arm).
    roll_bias: added to the attitude stream's roll (not to the system's own attitude)."""
    lg = legs(t_start, half_length)
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    C_bt = misalignment2C_bt(*MIS)
    rows = []
    lines_gnss, lines_att, lines_usbl = [], [], []
    for L in lg:
        tg = np.round(np.arange(L.t0, L.t1 + 1e-9, 0.1), 3)
        ta = np.round(np.arange(L.t0, L.t1 + 1e-9, 0.02), 3)
        tf = np.arange(np.ceil(L.t0) + 1.0, L.t1 - 1.0, 1.0)
        g = truth(tg, lg)
        lat, lon = proj.inverse(g["E"], g["N"])
        gl = list(zip(w.gga(tg, lat, lon, g["H"] - SEP, np.full(tg.size, SEP)), w.zda(tg)))
        lines_gnss += [(t, s) for t, pair in zip(tg, gl) for s in pair]
        a = truth(ta, lg)
        la, lo = proj.inverse(a["E"], a["N"])
        true_hd = np.mod(a["heading"] + proj.convergence(la, lo), 360.0)
        if attitude == "tss1":
            att = list(zip(w.tss1(a["pitch"], a["roll"] + roll_bias, a["heave"]), w.hdt(true_hd)))
            lines_att += [(t, s) for t, pair in zip(ta, att) for s in pair]
        elif attitude == "pashr":
            lines_att += list(zip(ta, w.pashr(ta, true_hd, a["pitch"], a["roll"], a["heave"])))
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
    paths = []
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
    for name, lines in (("gnss.log", lines_gnss), ("attitude.log", lines_att), ("usbl.log", lines_usbl)):
        ts = np.array([t for t, _ in lines])
        txt = w.prefix([s for _, s in lines], ts, layout) if layout != "bare" else [s for _, s in lines]
        p = tmp_path / name
        p.write_text("\n".join(txt) + "\n")
        paths.append(p)
    return paths, pl.concat(rows)
