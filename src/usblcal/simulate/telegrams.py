"""A simulated survey written as a raw telegram log, in any USBL family ``usblcal ingest`` reads.

:func:`telegram_log` turns a :class:`~usblcal.simulate.system.FieldOutput` (the fixes as the
system outputs them, with its current alignment applied) into the lines of one logger file:
GNSS, heading and attitude, and the USBL telegrams of one family (:data:`FAMILIES`), each
line prefixed by a logger stamp. ``usblcal ingest`` of the log, with the options
:attr:`TelegramLog.ingest_args` names, gives back the survey table of the output (its raw
transceiver-frame fixes) within the telegrams' resolution; :attr:`TelegramLog.windows` (the
line, start, end table of ``ingest --lines``) keeps the simulated legs as lines.

Streams. The navigation is logged ``nav_per_fix`` times per fix interval: at each fix epoch
the recorded (noisy) values of the survey, in between the values interpolated from the two
fixes around (position linearly, heading along the shorter arc, pitch and roll linearly), so
ingest's interpolation at a fix epoch gives back the recorded navigation exactly. Headings
are written true (grid heading + the meridian convergence at the antenna), positions as WGS 84
latitude and longitude of the ``epsg`` grid (the Chen 2013 trial's TWD97 / TM2 by default). Telegrams
with a time of their own are stamped by the logger 10 ms after it; those without (HDT, TSS1,
$PRDID, $PHTRO, USBLLONG's modem clock) are stamped at the measurement, so no latency needs
setting.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl

from .. import _check
from .._io import atomic_path, write_table_atomic, write_text_atomic
from ..frames import attitude2C_nb, georeference, raw2levelled, rot_z, rotate
from ..read.telegrams import writer as w
from .names import ATTITUDE_TELEGRAMS
from .names import TELEGRAM_FAMILIES as FAMILIES
from .system import FieldOutput

__all__ = ["FAMILIES", "FAMILY_STREAMS", "TelegramLog", "telegram_log", "write_telegram_log", "windows_file",
           "em3000_file"]

#: Per family: (its USBL telegrams, its GNSS telegrams, its heading and attitude telegrams by
#: default: one of :data:`~usblcal.simulate.names.ATTITUDE_TELEGRAMS`).
FAMILY_STREAMS: dict[str, tuple[str, str, str]] = dict(zip(FAMILIES, (
    ("$PSIMSSB Cartesian head-up + $PSIMSNS", "GGA + ZDA", "hdt+tss1"),
    ("$PSIMSSB Cartesian north-up (x east) + $PSIMSNS", "GGA + ZDA", "pashr"),
    ("$PSIMSSB U (absolute, the survey's grid)", "GGA + ZDA", "hdt+phtro"),
    ("$PTSAX (raw)", "GGA + ZDA", "hdt+phtro"),
    ("$PTSAG (absolute)", "GGA + ZDA", "prdid"),
    ("$PSONLLD (absolute)", "GGA + ZDA", "hdt+tss1"),
    ("EvoLogics USBLLONG (device frame rfu)", "GGA + RMC", "pashr"),
)))
_SEP_M = 20.0          # geoid separation written in GGA (ingest adds it back: --height ellipsoidal)
_DELAY_S = 0.010       # the logger's stamp after a telegram's own time
_MODEM_DELAY_S = 0.250  # EvoLogics: current time - measurement time
_SOUND_SPEED = 1500.0  # m/s: USBLLONG's one-way propagation time from the slant range


@dataclass
class TelegramLog:
    """A simulated raw log: ``lines`` (the file's text lines, in time order), the ``family``,
    ``windows`` (line, start, end: ``ingest --lines``), ``ingest_args`` (the options ``usblcal
    ingest`` needs for this log, besides the files, ``--out`` and ``--lines``) and ``epsg``.
    With EM3000 attitude: ``em3000`` (the binary file's bytes), its first record's epoch
    ``em3000_start`` (s) and ``em3000_rate`` (records per second)."""

    family: str
    lines: list[str]
    windows: pl.DataFrame
    ingest_args: list[str] = field(default_factory=list)
    epsg: int = 3826
    em3000: bytes | None = None
    em3000_start: float = 0.0
    em3000_rate: float = 0.0

    def __repr__(self) -> str:
        return f"TelegramLog({self.family}, {len(self.lines)} lines, {self.windows.height} lines to ingest)"


def _nav_samples(time: np.ndarray, line: np.ndarray, values: dict[str, np.ndarray], k: int):
    """Navigation at the fix epochs and k - 1 times between each two fixes of a leg, interpolated."""
    n = len(time)
    inside = np.r_[line[1:] == line[:-1], False]          # fix i is followed by a fix of its leg
    count = np.where(inside, k, 1)
    a = np.repeat(np.arange(n), count)
    f = (np.arange(a.size) - np.repeat(np.cumsum(count) - count, count)) / k
    b = np.minimum(a + 1, n - 1)
    t_out = time[a] + f * (time[b] - time[a])
    out = {}
    for name, v in values.items():
        va, vb = v[a], v[b]
        if name == "heading":
            d = (vb - va + 180.0) % 360.0 - 180.0
            out[name] = np.mod(va + f * d, 360.0)
        else:
            out[name] = va + (f[:, None] if v.ndim == 2 else f) * (vb - va)
    return t_out, out


def telegram_log(fo: FieldOutput, family: str, *, attitude: str | None = None, epsg: int = 3826,
                 layout: str = "navipac", nav_per_fix: int = 4, array_depth_m: float = 4.0,
                 transponder_code: str = "B01") -> TelegramLog:
    """The raw log of ``fo`` in ``family`` (:data:`FAMILIES`, streams in :data:`FAMILY_STREAMS`).

    attitude: the heading and attitude telegrams instead of the family's (one of
    :data:`~usblcal.simulate.names.ATTITUDE_TELEGRAMS`; ``em3000`` makes a binary file at
    ``nav_per_fix`` records per fix interval over the whole survey, its records between legs
    interpolated across the gap); epsg: the projected grid the survey's positions are in;
    layout: the logger's line layout, ``navipac`` or ``iso`` (docs/ingest.md); nav_per_fix:
    navigation samples per fix interval; array_depth_m: the GAPS array depth written in
    $PTSAX (ingest ``--ptsax-transceiver-depth``); transponder_code: the transponder's code or
    address."""
    from ..align.project import ProjectionSpec, make_projector  # here: importing simulate costs no pyproj
    family = _check.choice("telegram family", family, FAMILIES)
    layout = _check.choice("layout", layout, ("navipac", "iso"))
    k = _check.integer("nav_per_fix", nav_per_fix, _check.Range(1, 100))
    s = fo.output
    lever = np.asarray(fo.truth["lever_arm_b"], dtype=float)
    proj = make_projector(ProjectionSpec("epsg", epsg=int(epsg)), np.array([0.0]), np.array([0.0]))
    tf = np.asarray(s.time, dtype=float)
    tn, nav = _nav_samples(tf, np.asarray(s.line), {"p": s.p_n, "heading": s.heading, "pitch": s.pitch,
                                                    "roll": s.roll}, k)
    lat, lon = proj.inverse(nav["p"][:, 0], nav["p"][:, 1])
    true_hd = np.mod(nav["heading"] + proj.convergence(lat, lon), 360.0)
    heave = np.zeros(tn.size)
    stamped: list[tuple[float, int, str]] = []       # (logger time, order, telegram)

    def add(times, sentences, delay: float = _DELAY_S):
        stamped.extend((float(t) + delay, len(stamped) + j, x) for j, (t, x) in enumerate(zip(times, sentences)))

    usbl, gnss, att = FAMILY_STREAMS[family]
    att = att if attitude is None else _check.choice("attitude telegrams", attitude, ATTITUDE_TELEGRAMS)
    add(tn, w.gga(tn, lat, lon, nav["p"][:, 2] - _SEP_M, np.full(tn.size, _SEP_M)))
    add(tn, w.rmc(tn, lat, lon) if "RMC" in gnss else w.zda(tn))
    if att.startswith("hdt+"):
        add(tn, w.hdt(true_hd), 0.0)
    if att.endswith("tss1"):
        add(tn, w.tss1(nav["pitch"], nav["roll"], heave), 0.0)
    elif att.endswith("phtro"):
        add(tn, w.phtro(nav["pitch"], nav["roll"]), 0.0)
    elif att == "pashr":
        add(tn, w.pashr(tn, true_hd, nav["pitch"], nav["roll"], heave))
    elif att == "prdid":
        add(tn, w.prdid(true_hd, nav["pitch"], nav["roll"]), 0.0)
    em = _em3000(s, proj, k) if att == "em3000" else None

    fl, fo_lon = proj.inverse(s.p_n[:, 0], s.p_n[:, 1])
    f_true_hd = np.mod(s.heading + proj.convergence(fl, fo_lon), 360.0)
    r = np.asarray(s.r_t, dtype=float)
    args = ["--layout", layout, "--epsg", str(int(epsg))]
    if family in ("psimssb", "psimssb-north"):
        lev = raw2levelled(r, s.pitch, s.roll)
        if family == "psimssb":
            add(tf, w.psimssb(tf, transponder_code, lev[:, 0], lev[:, 1], -lev[:, 2]))
        else:
            nu = rotate(rot_z(-f_true_hd, degrees=True), lev)
            add(tf, w.psimssb(tf, transponder_code, nu[:, 0], nu[:, 1], -nu[:, 2], orientation="N"))
            args += ["--psimssb-north-up", "x-east"]
        add(tf, w.psimsns(tf, transponder_code, f_true_hd, s.pitch, s.roll, np.zeros(tf.size)), 2 * _DELAY_S)
    elif family == "ptsax":
        add(tf, w.ptsax(tf, "1", r[:, 1], r[:, 0], array_depth_m - r[:, 2], array_depth_m))
        args += ["--ptsax-frame", "raw", "--ptsax-transceiver-depth", f"{array_depth_m:g}"]
    elif family == "usbllong":
        clock = tf - tf[0] + 1000.0                  # the modem's clock: seconds since it started
        rho = np.linalg.norm(r, axis=1)
        add(tf, w.usbllong(clock + _MODEM_DELAY_S, clock, transponder_code, r[:, 0], r[:, 1], r[:, 2],
                           rho / _SOUND_SPEED * 1e6), _MODEM_DELAY_S)
        args += ["--evologics-axes", "rfu"]
    else:                                            # absolute: the position the system computed
        T = georeference(s.p_n, attitude2C_nb(s.heading, s.pitch, s.roll), r, lever)
        tl, tlo = proj.inverse(T[:, 0], T[:, 1])    # (not used by the grid form)
        if family == "ptsag":
            add(tf, w.ptsag(tf, "1", tl, tlo, -T[:, 2]))
        elif family == "psimssb-grid":
            add(tf, w.psimssb(tf, transponder_code, T[:, 0], T[:, 1], -T[:, 2], orientation="N", coordinates="U"))
            args += ["--psimssb-utm-epsg", str(int(epsg))]
        else:
            add(tf, w.psonlld(tf, transponder_code, tl, tlo, -T[:, 2]))
    args += ["--usbl-lever-arm", ",".join(f"{v:g}" for v in lever)]   # every family: ingest requires it
    stamped.sort()
    ts = np.array([x[0] for x in stamped])
    text = w.prefix([x[2] for x in stamped], ts, layout)
    labels = list(dict.fromkeys(np.asarray(s.line).tolist()))
    line = np.asarray(s.line)
    windows = pl.DataFrame({"line": labels, "start": [float(tf[line == lab].min()) - 0.5 for lab in labels],
                            "end": [float(tf[line == lab].max()) + 0.5 for lab in labels]})
    log = TelegramLog(family=family, lines=text, windows=windows, ingest_args=args, epsg=int(epsg))
    if em is not None:
        log.em3000, log.em3000_start, log.em3000_rate = em
    return log


def _em3000(s, proj, k: int) -> tuple[bytes, float, float]:
    """EM Attitude 3000 records from the first fix to the last, k per fix interval: the
    recorded attitude at the fix epochs, interpolated between them (and across the gaps
    between legs, where no fix needs it)."""
    tf = np.asarray(s.time, dtype=float)
    same = np.asarray(s.line)[1:] == np.asarray(s.line)[:-1]
    steps = np.diff(tf)[same]
    dt = float(np.median(steps)) if steps.size else 1.0
    rate = k / dt
    tg = tf[0] + np.arange(int(np.floor((tf[-1] - tf[0]) * rate + 1e-9)) + 1) / rate
    e, n = np.interp(tg, tf, s.p_n[:, 0]), np.interp(tg, tf, s.p_n[:, 1])
    la, lo = proj.inverse(e, n)
    hd = np.interp(tg, tf, np.unwrap(np.asarray(s.heading, dtype=float), period=360.0))
    true_hd = np.mod(hd + proj.convergence(la, lo), 360.0)
    data = w.em3000(true_hd, np.interp(tg, tf, s.pitch), np.interp(tg, tf, s.roll), np.zeros(tg.size))
    return data, float(tf[0]), rate


def write_telegram_log(path: str | os.PathLike, fo: FieldOutput, family: str,
                       windows_path: str | os.PathLike | None = None, **options: Any) -> TelegramLog:
    """Write :func:`telegram_log` of ``fo`` to ``path`` (whole or not at all) and its line
    windows to ``windows_path`` (default: ``path`` with ``.windows.csv``), and with EM3000
    attitude the binary file (:func:`em3000_file`); ``options`` as :func:`telegram_log`.
    Returns the log (its ``ingest_args`` then name ``--lines`` and ``--em3000`` too)."""
    log = telegram_log(fo, family, **options)
    wp = windows_path if windows_path is not None else windows_file(path)
    write_text_atomic(path, "\n".join(log.lines) + "\n")
    write_table_atomic(log.windows, wp)
    log.ingest_args = [*log.ingest_args, "--lines", str(wp)]
    if log.em3000 is not None:
        ep = em3000_file(path)
        with atomic_path(ep) as tmp:              # whole or not at all, as every output
            tmp.write_bytes(log.em3000)
        log.ingest_args += ["--em3000", f"{ep},{log.em3000_start!r},{log.em3000_rate!r}"]
    return log


def em3000_file(path: str | os.PathLike) -> str:
    """The EM Attitude 3000 binary file beside a log: ``path`` with ``.em3000.bin``."""
    return str(path).rsplit(".", 1)[0] + ".em3000.bin"


def windows_file(path: str | os.PathLike) -> str:
    """The default line-windows CSV beside a log: ``path`` with ``.windows.csv``."""
    return str(path).rsplit(".", 1)[0] + ".windows.csv"
