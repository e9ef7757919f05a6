"""Writing telegrams: the inverse of the readers, for simulated logs, tests and benchmarks.

Every formatter takes arrays in conventions.md and returns a list of sentences with
correct checksums, at the telegram's resolution. ``prefix`` adds a logger layout.
"""

from __future__ import annotations

import functools
import operator

import numpy as np

from .em3000 import EM3000_RECORD
from .tables import tate_bryant2tss

__all__ = ["checksum", "sentence", "hhmmss", "ddmm", "gga", "zda", "rmc", "hdt", "pashr", "prdid", "phtro", "tss1",
           "psimssb", "psimsns", "ptsax", "ptsag", "psonlld", "usbllong", "em3000", "prefix"]


def checksum(body: str) -> str:
    """Two hex digits: XOR of the characters between ``$`` and ``*``."""
    return f"{functools.reduce(operator.xor, body.encode('ascii'), 0):02X}"


def sentence(body: str) -> str:
    """``$body*hh``."""
    return f"${body}*{checksum(body)}"


def hhmmss(t: np.ndarray, decimals: int = 2) -> list[str]:
    """UTC epoch seconds -> hhmmss.ss (rounded to ``decimals``)."""
    q = 10 ** decimals
    ticks = np.round(np.asarray(t, float) * q).astype(np.int64) % (86400 * q)
    s, f = np.divmod(ticks, q)
    h, rem = np.divmod(s, 3600)
    m, sec = np.divmod(rem, 60)
    return [f"{a:02d}{b:02d}{c:02d}.{d:0{decimals}d}" for a, b, c, d in zip(h, m, sec, f)]


def ddmm(deg: np.ndarray, lat: bool, decimals: int = 8) -> tuple[list[str], list[str]]:
    """Degrees -> (ddmm.mmmmmmmm / dddmm.mmmmmmmm, hemisphere letters)."""
    deg = np.asarray(deg, float)
    a = np.abs(deg)
    q = 10 ** decimals
    ticks = np.round(a * 60.0 * q).astype(np.int64)
    d, mt = np.divmod(ticks, 60 * q)
    w = 2 if lat else 3
    txt = [f"{int(x):0{w}d}{int(y) // q:02d}.{int(y) % q:0{decimals}d}" for x, y in zip(d, mt)]
    hemi = np.where(deg < 0, "S" if lat else "W", "N" if lat else "E")
    return txt, list(hemi)


def gga(t, lat, lon, alt, sep, talker: str = "GP", quality: int = 4, satellites: int = 12,
        hdop: float = 0.8) -> list[str]:
    """GGA: time, position (deg), fix quality, satellites, HDOP, altitude and geoid separation (m)."""
    la, ns = ddmm(lat, True)
    lo, ew = ddmm(lon, False)
    return [sentence(f"{talker}GGA,{ts},{a},{b},{c},{d},{quality},{satellites},{hdop:g},{h:.3f},M,{s:.3f},M,,")
            for ts, a, b, c, d, h, s in zip(hhmmss(t), la, ns, lo, ew, alt, sep)]


def _dmy(t) -> list[str]:
    """UTC epoch seconds -> 'dd,mm,yyyy' (the date fields of ZDA, $PTSAX and $PTSAG)."""
    days = np.floor(np.asarray(t, float) / 86400.0).astype("datetime64[D]")
    return [f"{d[8:10]},{d[5:7]},{d[0:4]}" for d in (str(x) for x in days)]


def zda(t, talker: str = "GP") -> list[str]:
    """ZDA: UTC time and date of each epoch ``t`` (s)."""
    return [sentence(f"{talker}ZDA,{ts},{dmy},00,00") for ts, dmy in zip(hhmmss(t), _dmy(t))]


def rmc(t, lat, lon, talker: str = "GP") -> list[str]:
    """RMC with status A and mode D (differential): time, position and the date (ddmmyy)."""
    la, ns = ddmm(lat, True)
    lo, ew = ddmm(lon, False)
    return [sentence(f"{talker}RMC,{ts},A,{a},{b},{c},{d},0.0,0.0,{dmy[0:2]}{dmy[3:5]}{dmy[8:10]},,,D")
            for ts, a, b, c, d, dmy in zip(hhmmss(t), la, ns, lo, ew, _dmy(t))]


def hdt(heading, talker: str = "HE") -> list[str]:
    """HDT: true heading, 0.01 deg."""
    return [sentence(f"{talker}HDT,{h:.2f},T") for h in np.mod(heading, 360.0)]


def pashr(t, heading, pitch, roll, heave) -> list[str]:
    """$PASHR: time, true heading, roll, pitch (0.01 deg) and heave (m)."""
    return [sentence(f"PASHR,{ts},{h:.2f},T,{r:.2f},{p:.2f},{hv:.2f},0.01,0.01,0.02,2,1")
            for ts, h, r, p, hv in zip(hhmmss(t, 3), np.mod(heading, 360.0), roll, pitch, heave)]


def prdid(heading, pitch, roll) -> list[str]:
    """$PRDID pitch (+ bow up), roll (+ heeling to starboard), heading, 0.01 deg."""
    return [sentence(f"PRDID,{p:.2f},{r:.2f},{h:.2f}") for p, r, h in zip(pitch, roll, np.mod(heading, 360.0))]


def phtro(pitch, roll) -> list[str]:
    """Octans $PHTRO: magnitudes with letters M bow up / P bow down, T port up / B port down."""
    return [sentence(f"PHTRO,{abs(p):.3f},{'P' if p < 0 else 'M'},{abs(r):.3f},{'B' if r < 0 else 'T'}")
            for p, r in zip(np.asarray(pitch, float), np.asarray(roll, float))]


def tss1(pitch, roll, heave, status: str = "F") -> list[str]:
    """TSS1 with TSS roll (converted from Tate-Bryant ``roll``), 0.01 deg and 1 cm."""
    r = np.round(tate_bryant2tss(np.asarray(roll, float), np.asarray(pitch, float)) * 100).astype(int)
    p = np.round(np.asarray(pitch, float) * 100).astype(int)
    h = np.round(np.asarray(heave, float) * 100).astype(int)

    def sg(v: int) -> str:
        return f"{'-' if v < 0 else ' '}{abs(v):04d}"
    return [f":00A0F0 {sg(hh)}{status}{sg(rr)} {sg(pp)}" for hh, rr, pp in zip(h, r, p)]


def psimssb(t, tp: str, x, y, depth, orientation: str = "H", coordinates: str = "C") -> list[str]:
    """$PSIMSSB fixes, measured (filter M): Cartesian (C) head-up (H) levelled, x starboard,
    y forward; north-up (N), x east, y north; or UTM (U) easting, northing; depth down."""
    return [sentence(f"PSIMSSB,{ts},{tp},A,,{coordinates},{orientation},M,{a:.3f},{b:.3f},{c:.3f},0.5,N,,")
            for ts, a, b, c in zip(hhmmss(t, 3), x, y, depth)]


def psimsns(t, tp: str, heading, pitch, roll, heave) -> list[str]:
    """$PSIMSNS: time, roll, pitch, heave and heading of the vessel, tagged with ``tp``."""
    return [sentence(f"PSIMSNS,{ts},{tp},1,1,{r:.3f},{p:.3f},{hv:.2f},{h:.3f},,,,")
            for ts, r, p, hv, h in zip(hhmmss(t, 3), roll, pitch, heave, np.mod(heading, 360.0))]


def ptsax(t, tp: str, forward, starboard, depth, sensor_depth: float, first_frame: int = 1) -> list[str]:
    """Exail GAPS $PTSAX relative fixes: X + forward, Y + starboard, depth down (m); the
    array's depth ``sensor_depth``; frame numbers from ``first_frame``."""
    return [sentence(f"PTSAX,#{first_frame + k},{ts},{dmy},{tp},{x:.3f},{y:.3f},F,{d:.3f},1,{sensor_depth:.2f}")
            for k, (ts, dmy, x, y, d) in enumerate(zip(hhmmss(t, 3), _dmy(t), forward, starboard, depth))]


def ptsag(t, tp: str, lat, lon, depth, first_frame: int = 1) -> list[str]:
    """Exail GAPS $PTSAG absolute fixes: lat/lon ddmm.mmmmmmmm, depth down (m), no sensor depth."""
    la, ns = ddmm(lat, True)
    lo, ew = ddmm(lon, False)
    return [sentence(f"PTSAG,#{first_frame + k},{ts},{dmy},{tp},{a},{b},{c},{e},F,{d:.3f},1,9999")
            for k, (ts, dmy, a, b, c, e, d) in enumerate(zip(hhmmss(t, 3), _dmy(t), la, ns, lo, ew, depth))]


def psonlld(t, tp: str, lat, lon, depth) -> list[str]:
    """Sonardyne $PSONLLD absolute fixes: signed decimal degrees (9 decimals), depth down (m)."""
    return [sentence(f"PSONLLD,{ts},{tp},A,{a:.9f},{b:.9f},{d:.3f},1.0,0.8,45.0,0.5,,,,")
            for ts, a, b, d in zip(hhmmss(t, 3), lat, lon, depth)]


def usbllong(current, measured, address: str, x, y, z, propagation_us) -> list[str]:
    """EvoLogics USBLLONG (no $, no checksum): modem clock times (s), device-frame X, Y, Z (m),
    compensated E, N, U and roll, pitch, yaw left 0, one-way propagation time (us)."""
    return [f"USBLLONG,{c:.3f},{m:.3f},{address},{a:.4f},{b:.4f},{e:.4f},0,0,0,0,0,0,{p:.0f},-50,200,0.5"
            for c, m, a, b, e, p in zip(current, measured, x, y, z, propagation_us)]


def em3000(heading, pitch, roll, heave) -> bytes:
    """Kongsberg EM Attitude 3000 binary records (sync and id 0x90): roll (+ port up) and pitch
    (+ bow up) in 0.01 deg, heave in cm (+ up), heading in 0.01 deg (0 to 359.99)."""
    n = len(np.asarray(heading))
    rec = np.zeros(n, dtype=EM3000_RECORD)
    rec["sync"], rec["id"] = 0x90, 0x90
    rec["roll"] = np.round(np.asarray(roll, float) * 100)
    rec["pitch"] = np.round(np.asarray(pitch, float) * 100)
    rec["heave"] = np.round(np.asarray(heave, float) * 100)
    rec["heading"] = np.round(np.mod(np.asarray(heading, float), 360.0) * 100).astype(np.int64) % 36000
    return rec.tobytes()


def prefix(lines: list[str], t_logger, layout: str = "navipac", ident: str = "R1") -> list[str]:
    """Prefix each line with a logger stamp: ``navipac`` or ``iso`` layout."""
    ms = np.round(np.asarray(t_logger, float) * 1000).astype(np.int64)
    dt = ms.astype("datetime64[ms]")
    if layout == "iso":
        return [f"{str(d)}Z {s}" for d, s in zip(dt, lines)]
    if layout == "navipac":
        out = []
        for k, (d, s) in enumerate(zip(dt, lines)):
            x = str(d)  # YYYY-MM-DDTHH:MM:SS.fff
            out.append(f"{ident} {k % 1000} {x[0:4]}:{x[5:7]}:{x[8:10]}:{x[11:13]}:{x[14:16]}:{x[17:23]} {s}")
        return out
    raise ValueError(f"unknown layout {layout!r}")
