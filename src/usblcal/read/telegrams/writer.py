"""Writing telegrams: the inverse of the readers, for simulated logs, tests and benchmarks.

Every formatter takes arrays in conventions.md and returns a list of sentences with
correct checksums, at the telegram's resolution. ``prefix`` adds a logger layout.
"""

from __future__ import annotations

import functools
import operator

import numpy as np

from .tables import tate_bryant2tss

__all__ = ["checksum", "sentence", "hhmmss", "ddmm", "gga", "zda", "hdt", "pashr", "tss1", "psimssb", "psimsns",
           "prefix"]


def checksum(body: str) -> str:
    """Two hex digits: XOR of the characters between $ and *."""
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


def gga(t, lat, lon, alt, sep, talker: str = "GP", quality: int = 4) -> list[str]:
    la, ns = ddmm(lat, True)
    lo, ew = ddmm(lon, False)
    return [sentence(f"{talker}GGA,{ts},{a},{b},{c},{d},{quality},12,0.8,{h:.3f},M,{s:.3f},M,,")
            for ts, a, b, c, d, h, s in zip(hhmmss(t), la, ns, lo, ew, alt, sep)]


def zda(t, talker: str = "GP") -> list[str]:
    days = np.floor(np.asarray(t, float) / 86400.0).astype("datetime64[D]")
    ymd = [str(x) for x in days]
    return [sentence(f"{talker}ZDA,{ts},{d[8:10]},{d[5:7]},{d[0:4]},00,00") for ts, d in zip(hhmmss(t), ymd)]


def hdt(heading, talker: str = "HE") -> list[str]:
    return [sentence(f"{talker}HDT,{h:.2f},T") for h in np.mod(heading, 360.0)]


def pashr(t, heading, pitch, roll, heave) -> list[str]:
    return [sentence(f"PASHR,{ts},{h:.2f},T,{r:.2f},{p:.2f},{hv:.2f},0.01,0.01,0.02,2,1")
            for ts, h, r, p, hv in zip(hhmmss(t, 3), np.mod(heading, 360.0), roll, pitch, heave)]


def tss1(pitch, roll, heave, status: str = "F") -> list[str]:
    """TSS1 with TSS roll (converted from Tate-Bryant ``roll``), 0.01 deg and 1 cm."""
    r = np.round(tate_bryant2tss(np.asarray(roll, float), np.asarray(pitch, float)) * 100).astype(int)
    p = np.round(np.asarray(pitch, float) * 100).astype(int)
    h = np.round(np.asarray(heave, float) * 100).astype(int)

    def sg(v: int) -> str:
        return f"{'-' if v < 0 else ' '}{abs(v):04d}"
    return [f":00A0F0 {sg(hh)}{status}{sg(rr)} {sg(pp)}" for hh, rr, pp in zip(h, r, p)]


def psimssb(t, tp: str, x, y, depth) -> list[str]:
    """$PSIMSSB Cartesian head-up (C, H) levelled fixes: x starboard, y forward, depth down."""
    return [sentence(f"PSIMSSB,{ts},{tp},A,,C,H,M,{a:.3f},{b:.3f},{c:.3f},0.5,N,,")
            for ts, a, b, c in zip(hhmmss(t, 3), x, y, depth)]


def psimsns(t, tp: str, heading, pitch, roll, heave) -> list[str]:
    return [sentence(f"PSIMSNS,{ts},{tp},1,1,{r:.3f},{p:.3f},{hv:.2f},{h:.3f},,,,")
            for ts, r, p, hv, h in zip(hhmmss(t, 3), roll, pitch, heave, np.mod(heading, 360.0))]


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
