"""From raw logs to the survey table (and the ping table): the ``usblcal ingest`` pipeline.

1. read every log (:func:`usblcal.read.telegrams.read_logs`), counting bad lines;
2. project GNSS positions (:mod:`.project`); heights ellipsoidal or above the geoid;
3. for every USBL fix epoch, interpolate position, heading and attitude (:mod:`.interp`),
   refusing epochs in a stream gap or outside a stream (counted by reason);
4. true heading -> grid heading by the meridian convergence at the fix;
5. undo what the USBL system applied, so fixes are raw transceiver-frame vectors:
   levelled fixes with the pitch and roll the system used ($PSIMSNS when logged with the
   fix, else the attitude stream at the fix epoch), north-up fixes also with its heading,
   absolute fixes turned back into relative ones with the same navigation data, the lever
   arm and the alignment the system applied (the estimate is then *relative to that
   alignment*);
6. split the survey into lines (:mod:`.lines`), automatically (passes over the transponder
   between turns; every fix left out is counted ``not_on_line:REASON``, REASON one of
   :data:`.lines.REASONS`) or by time windows (``not_on_line:no_window``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import polars as pl
import pyproj

from .._types import Progress
from ..frames import attitude2C_nb, levelled2raw, misalignment2C_bt, predict_fix, rot_z
from ..read.survey import SurveyError
from ..read.telegrams import (
    FRAME_GEODETIC,
    FRAME_GRID,
    FRAME_LEVELLED,
    FRAME_NORTH_UP,
    FRAME_RAW,
    TELEGRAMS,
    IngestSummary,
    LogData,
    ReadSettings,
    read_logs,
)
from ..read.telegrams.checks import check_number, check_vector
from ..read.telegrams.errors import printable
from .interp import bracket, interp_attitude, interp_heading, interp_linear, interp_previous
from .lines import REASONS, UNASSIGNED, LineSplit, line_table, split_track, windows_lines
from .project import ProjectionSpec, Projector, make_projector

__all__ = ["IngestConfig", "IngestResult", "IngestError", "ingest", "ingest_data", "PING_COLUMNS"]


class IngestError(SurveyError):
    """Raw logs that do not make a survey table: no position, heading or attitude stream, no
    fix (of the transponder asked for), fixes of several transponders, no lever arm, no fix
    left after alignment. A bad line of a log is a ``LogError``. A subclass of
    :class:`~usblcal.read.survey.SurveyError` for one release, so that an ``except
    SurveyError`` written for these still catches them."""

PING_COLUMNS = ("transponder", "time_tx", "time_rx", "travel_time", "easting_tx", "northing_tx", "height_tx",
                "heading_tx", "pitch_tx", "roll_tx", "easting_rx", "northing_rx", "height_rx", "heading_rx",
                "pitch_rx", "roll_rx")

_HEADING_ORDER = ("HDT", "PASHR", "PRDID", "EM3000")
_ATTITUDE_ORDER = ("TSS1", "PASHR", "PRDID", "PHTRO", "EM3000")


@dataclass
class IngestConfig:
    """Everything ``usblcal ingest`` needs besides the file names.

    read: layout, policy, per-stream timing and reader options. projection: EPSG / UTM /
    local TM. height: ``"ellipsoidal"`` (GGA altitude + geoid separation) or ``"geoid"``
    (GGA altitude). position_source / heading_source / attitude_source: telegram names
    (None: automatic, see docs). transponder: the transponder code to keep (None: the only
    one). max_gap: default longest gap (s) of any stream around a fix (per stream:
    ``read.streams[name].max_gap``). usbl_attitude_tol: how close (s) a $PSIMSNS record must
    be to its fix. lines: ``"auto"`` (with ``split``), ``"none"`` (one line) or a windows
    DataFrame (line, start, end). usbl_lever_arm: the lever arm (b, m) from the antenna to
    the transceiver, as the USBL system applied it to its absolute fixes; required (None, the
    default, refuses a log with USBL fixes, naming the telegrams: every fix needs it, an
    absolute one to be turned back into a relative one, a relative one to place the
    transponder for the line split; ``(0, 0, 0)`` given is accepted). usbl_alignment: the
    alignment (alpha, beta, gamma, deg) the USBL system applied to its absolute fixes.
    depth_datum_height: height (survey vertical frame) of the surface the USBL
    depths are measured from. ping_turnaround: transponder turn-around (s): the ping table's
    two-way travel_time is 2 x the logged one-way propagation time + ping_turnaround
    (= time_rx - time_tx). Every number is checked against its plausible range
    (:data:`usblcal.read.telegrams.checks.LIMITS`) when the config is made.
    """

    read: ReadSettings = field(default_factory=ReadSettings)
    projection: ProjectionSpec = field(default_factory=ProjectionSpec)
    height: str = "ellipsoidal"
    position_source: str | None = None
    heading_source: str | None = None
    attitude_source: str | None = None
    transponder: str | None = None
    max_gap: float = 2.0
    usbl_attitude_tol: float = 0.05
    lines: str | pl.DataFrame = "auto"
    split: LineSplit = field(default_factory=LineSplit)
    usbl_lever_arm: tuple[float, float, float] | None = None
    usbl_alignment: tuple[float, float, float] = (0.0, 0.0, 0.0)
    depth_datum_height: float = 0.0
    ping_turnaround: float = 0.0
    em3000: list[tuple[str, float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.height not in ("ellipsoidal", "geoid"):
            raise ValueError(f"height must be 'ellipsoidal' or 'geoid', not {self.height!r}")
        self.max_gap = check_number("max_gap", self.max_gap)
        self.usbl_attitude_tol = check_number("usbl_attitude_tol", self.usbl_attitude_tol)
        self.ping_turnaround = check_number("ping_turnaround", self.ping_turnaround)
        self.depth_datum_height = check_number("depth_datum_height", self.depth_datum_height)
        if self.usbl_lever_arm is not None:
            self.usbl_lever_arm = check_vector("usbl_lever_arm", self.usbl_lever_arm, "lever_arm")
        self.usbl_alignment = check_vector("usbl_alignment", self.usbl_alignment, "alignment")
        if not isinstance(self.split, LineSplit):
            raise ValueError(f"split must be a LineSplit, not {self.split!r}")
        self.split.check("split.")
        for i, item in enumerate(self.em3000):
            if not (isinstance(item, tuple) and len(item) == 3):
                raise ValueError(f"em3000[{i}] must be (file, start epoch s, rate Hz), not {item!r}")
            check_number(f"em3000[{i}] start", item[1], "em3000_start")
            check_number(f"em3000[{i}] rate", item[2], "em3000_rate")
        if not (isinstance(self.lines, pl.DataFrame) or self.lines in ("auto", "none")):
            raise ValueError(f"lines must be 'auto', 'none' or a windows table, not {self.lines!r}")
        if self.transponder is not None and not isinstance(self.transponder, str):
            raise ValueError(f"transponder must be a text code, not {self.transponder!r}")


@dataclass
class IngestResult:
    """survey: the survey table (DataFrame, documented columns, raw fixes); pings: the ping
    table (or None); lines: the line table; track: every accepted fix with its label
    (before leaving out off-line fixes); transponder: approximate position in n used for
    the split; projector; summary."""

    survey: pl.DataFrame
    pings: pl.DataFrame | None
    lines: pl.DataFrame
    track: pl.DataFrame
    transponder: np.ndarray
    projector: Projector
    summary: IngestSummary


def _pick(tables: dict[str, pl.DataFrame], name: str | None, order, what: str) -> tuple[str, pl.DataFrame]:
    if name is not None:
        if name not in tables or tables[name].height == 0:
            raise IngestError(f"{what} source {name!r} has no records in these logs "
                              f"(have: {sorted(k for k, v in tables.items() if v.height)})")
        return name, tables[name]
    have = [k for k in order if k in tables and tables[k].height >= 2]
    if not have:
        raise IngestError(f"no {what} stream in these logs (looked for {list(order)}; "
                          f"have: {sorted(k for k, v in tables.items() if v.height)})")
    return have[0], tables[have[0]]


def _refuse(ok: np.ndarray, why: np.ndarray, stream: str, times: np.ndarray, summary: IngestSummary) -> np.ndarray:
    for code, word in ((1, "outside"), (2, "gap")):
        m = ok & (why == code)
        summary.add_refused(f"{word}:{stream}", times[m])
    return ok & (why == 0)


class _Nav:
    """The chosen position, heading and attitude streams, interpolated at any epochs."""

    def __init__(self, proj: Projector, t_pos, E, N, H, head_name, head, att_name, att, config: IngestConfig):
        self.proj, self.t_pos, self.E, self.N, self.H = proj, t_pos, E, N, H
        self.same = head_name == att_name
        self.t_head, self.head = head.get_column("time").to_numpy(), head.get_column("heading").to_numpy()
        self.t_att = att.get_column("time").to_numpy()
        self.att = [att.get_column(c).to_numpy() for c in ("heading", "pitch", "roll")]
        self.streams = ((head_name, self.t_head), (att_name, self.t_att))
        self.config = config

    def check(self, t: np.ndarray, pos_name: str, summary: IngestSummary | None) -> np.ndarray:
        """Epochs interpolable from every stream (refusals counted in ``summary`` if given)."""
        ok = np.ones(t.size, bool)
        for name, ts in ((pos_name, self.t_pos),) + self.streams:
            o, why = bracket(ts, t, self.config.read.stream(name).max_gap or self.config.max_gap)
            ok = _refuse(ok, why, name, t, summary) if summary is not None else ok & o
        return ok

    def at(self, t: np.ndarray):
        """(p (N, 3), true heading, grid heading, pitch, roll) at ``t``."""
        p = np.column_stack([interp_linear(self.t_pos, v, t) for v in (self.E, self.N, self.H)])
        if self.same:
            hd, pitch, roll = interp_attitude(self.t_att, self.att[0], self.att[1], self.att[2], t)
        else:
            hd = interp_heading(self.t_head, self.head, t)
            _, pitch, roll = interp_attitude(self.t_att, None, self.att[1], self.att[2], t)
        lat, lon = self.proj.inverse(p[:, 0], p[:, 1])
        return p, hd, self.proj.grid_heading(hd, lat, lon), pitch, roll


def ingest(paths: list[str | os.PathLike], config: IngestConfig | None = None,
           progress: Progress | None = None) -> IngestResult:
    """Read raw logs and build the survey table (see the module docstring). ``progress(n)``:
    called with the bytes of the text logs as they are read (for a progress bar)."""
    config = config or IngestConfig()
    data = read_logs(paths, config.read, progress=progress)
    if config.em3000:
        from ..read.telegrams import read_em3000
        parts = [read_em3000(p, start=s, rate=r, options=config.read.options, policy=config.read.policy,
                             summary=data.summary) for p, s, r in config.em3000]
        data.tables["EM3000"] = pl.concat(parts).sort("time")
    return ingest_data(data, config)


def ingest_data(data: LogData, config: IngestConfig) -> IngestResult:
    """The alignment and geometry steps on logs already read."""
    tables, summary = data.tables, data.summary
    pos_name, pos = _pick(tables, config.position_source, ("GGA", "RMC"), "position")
    lat, lon = pos.get_column("lat").to_numpy(), pos.get_column("lon").to_numpy()
    proj = make_projector(config.projection, lat, lon)
    E, N = proj.forward(lat, lon)
    alt, sep = pos.get_column("alt").to_numpy(), pos.get_column("sep").to_numpy()
    if config.height == "ellipsoidal":
        if pos_name == "GGA" and np.isnan(sep).any():
            raise IngestError(f"height 'ellipsoidal' needs the GGA geoid separation, empty in "
                              f"{int(np.isnan(sep).sum())} records: use height 'geoid'")
        H = alt + np.nan_to_num(sep)
    else:
        H = alt
    if pos_name == "RMC":
        H = np.zeros_like(E)
        summary.notes.append("positions from RMC: no height, antenna height set to 0")
    t_pos = pos.get_column("time").to_numpy()

    head_name, head = _pick(tables, config.heading_source, _HEADING_ORDER, "heading")
    att_name, att = _pick(tables, config.attitude_source, _ATTITUDE_ORDER, "attitude")
    if head.get_column("heading").is_nan().any():
        raise IngestError(f"heading source {head_name} has no heading field")

    fixes = [v.with_columns(pl.lit(k).alias("telegram")) for k, v in tables.items()
             if TELEGRAMS.get(k) is not None and TELEGRAMS[k].kind == "usbl" and v.height]
    if not fixes:
        raise IngestError(f"no USBL fixes in these logs ({_found(summary)})")
    fx = pl.concat(fixes, how="diagonal_relaxed").sort("time")
    tps = fx.get_column("tp").unique().sort().to_list()
    if config.transponder is None and len(tps) > 1:
        raise IngestError(f"fixes of several transponders {_few(tps)}: choose one (--transponder)")
    if config.transponder is not None:
        other = fx.filter(pl.col("tp") != config.transponder)
        summary.add_refused("other_transponder", other.get_column("time").to_numpy())
        fx = fx.filter(pl.col("tp") == config.transponder)
        if fx.height == 0:
            raise IngestError(f"no fixes of transponder {config.transponder!r} (have {_few(tps)})")
    if config.usbl_lever_arm is None:
        raise IngestError(_NO_LEVER_ARM.format(telegrams=", ".join(_usbl_kinds(fx))))
    t = fx.get_column("time").to_numpy()
    summary.fixes_in = t.size
    nav = _Nav(proj, t_pos, E, N, H, head_name, head, att_name, att, config)
    ok = nav.check(t, pos_name, summary)
    fx = fx.filter(pl.Series(ok))
    t = t[ok]
    p, hd_true, heading, pitch, roll = nav.at(t)

    r_t, valid = _raw_fixes(fx, t, p, hd_true, heading, pitch, roll, tables, proj, config, summary)
    fx, t, p, heading, pitch, roll, r_t = (fx.filter(pl.Series(valid)), t[valid], p[valid], heading[valid],
                                           pitch[valid], roll[valid], r_t[valid])
    hd_true = hd_true[valid]
    if t.size == 0:
        raise IngestError("no fix survived alignment: " + ", ".join(f"{k} {v}" for k, v in summary.refused.items()))

    C = attitude2C_nb(heading, pitch, roll)
    lever = np.asarray(_lever_arm(config), float)
    T_i = p + np.einsum("nij,nj->ni", C, r_t + lever)
    T_apx = np.median(T_i, axis=0)
    if isinstance(config.lines, pl.DataFrame):
        labels = windows_lines(t, config.lines)
        summary.add_refused("not_on_line:no_window", t[labels == UNASSIGNED])
    elif config.lines == "none":
        labels = np.full(t.size, "L1", dtype=object)
    elif config.lines == "auto":
        split = split_track(t, p, T_apx, config.split, depth=float(T_apx[2] - np.median(p[:, 2])))
        labels = split.labels
        for reason in REASONS:
            summary.add_refused(f"not_on_line:{reason}", t[split.reasons == reason])
        summary.notes.append(split.describe())
    else:
        raise ValueError(f"lines must be 'auto', 'none' or a windows table, not {config.lines!r}")
    off = labels == UNASSIGNED
    track = pl.DataFrame({"time": t, "line": labels.astype(str), "easting": p[:, 0], "northing": p[:, 1],
                          "height": p[:, 2], "heading": heading, "pitch": pitch, "roll": roll,
                          "x": r_t[:, 0], "y": r_t[:, 1], "z": r_t[:, 2], **_gnss_quality(pos, t_pos, t)})
    survey = track.filter(~pl.Series(off))
    summary.fixes_out = survey.height
    lt = line_table(t, p, labels, T_apx)
    pings = _pings(fx, t, nav, pos_name, config, summary)
    summary.notes.append(f"projection: {proj.description}; heading {head_name}, attitude {att_name}, "
                         f"position {pos_name}")
    return IngestResult(survey, pings, lt, track, T_apx, proj, summary)


_NO_LEVER_ARM = (
    "give the transceiver's lever arm (--usbl-lever-arm X,Y,Z; IngestConfig.usbl_lever_arm): the GNSS antenna to "
    "the transceiver in the body frame (x starboard, y forward, z up; m), as entered in the USBL system; "
    "--usbl-lever-arm 0,0,0 when the positions are already the transceiver's. These logs hold USBL fixes "
    "({telegrams}), and every fix needs it: an absolute fix (a position) is turned back into a fix relative to the "
    "transceiver with it, and a relative fix places the transponder with it for the line split")


def _lever_arm(config: IngestConfig) -> tuple[float, float, float]:
    """The lever arm of ``config`` (ingest_data refuses a log with fixes when it is None)."""
    assert config.usbl_lever_arm is not None
    return config.usbl_lever_arm


def _usbl_kinds(fx: pl.DataFrame) -> list[str]:
    """'NAME relative' / 'NAME absolute' of the telegrams of the fixes ``fx``."""
    out = []
    for (name, frame), _ in fx.group_by(["telegram", "frame"], maintain_order=True):
        kind = "absolute" if int(frame) in (FRAME_GRID, FRAME_GEODETIC) else "relative"
        out.append(f"${name} {kind}" if not str(name).startswith("USBL") else f"{name} {kind}")
    return sorted(set(out))


#: The position stream's quality columns carried into the survey table (GGA's HDOP and satellites).
GNSS_QUALITY_COLUMNS = ("hdop", "satellites")


def _gnss_quality(pos: pl.DataFrame, t_pos: np.ndarray, t: np.ndarray) -> dict:
    """{column: values at the fixes' epochs} of :data:`GNSS_QUALITY_COLUMNS` the position
    stream has with at least one value (GGA; not RMC): each fix takes the last position
    record's figure at or before it (HDOP and satellites hold until the next record)."""
    out = {}
    for c in GNSS_QUALITY_COLUMNS:
        if c in pos.columns:
            v = pos.get_column(c).cast(pl.Float64).to_numpy()
            if np.isfinite(v).any():
                out[c] = interp_previous(t_pos, v, t)
    return out


def _few(items: list, n: int = 10) -> str:
    """The first n items (escaped) and how many more: a message stays short however many there are."""
    shown = ", ".join(repr(printable(x, 40)) for x in items[:n])
    return f"[{shown}]" + (f" and {len(items) - n} more" if len(items) > n else "")


def _found(summary: IngestSummary) -> str:
    """What the logs gave instead: lines, records per telegram, bad lines by their commonest reasons."""
    recs = ", ".join(f"{k} {v}" for k, v in sorted(summary.records.items())) or "none"
    bad = sorted(summary.bad.items(), key=lambda kv: -kv[1])
    why = ", ".join(f"{printable(k)} {v}" for k, v in bad[:5]) + (f", {len(bad) - 5} more reasons" if len(bad) > 5
                                                                  else "")
    return f"{summary.lines} lines read; records kept: {recs}; bad lines: {why or 'none'}"


def _system_attitude(fx: pl.DataFrame, t: np.ndarray, hd_true, pitch, roll, tables, tol):
    """The attitude the USBL system applied: $PSIMSNS of the same transponder within tol s,
    else the interpolated attitude streams."""
    h, pt, rl = hd_true.copy(), pitch.copy(), roll.copy()
    ns = tables.get("PSIMSNS")
    if ns is not None and ns.height:
        tn = ns.get_column("time").to_numpy()
        tpn = ns.get_column("tp").to_numpy().astype(str)
        tpf = fx.get_column("tp").to_numpy().astype(str)
        for code in np.unique(tpf):
            mf, mn = tpf == code, tpn == code
            if not mn.any():
                continue
            tt = tn[mn]
            j = np.clip(np.searchsorted(tt, t[mf]), 1, max(tt.size - 1, 1))
            jj = np.where(np.abs(tt[np.minimum(j, tt.size - 1)] - t[mf]) < np.abs(tt[j - 1] - t[mf]),
                          np.minimum(j, tt.size - 1), j - 1) if tt.size > 1 else np.zeros(mf.sum(), int)
            close = np.abs(tt[jj] - t[mf]) <= tol
            src = np.flatnonzero(mn)[jj]
            idx = np.flatnonzero(mf)[close]
            h[idx] = ns.get_column("heading").to_numpy()[src[close]]
            pt[idx] = ns.get_column("pitch").to_numpy()[src[close]]
            rl[idx] = ns.get_column("roll").to_numpy()[src[close]]
    return h, pt, rl


def _raw_fixes(fx, t, p, hd_true, heading, pitch, roll, tables, proj: Projector, config: IngestConfig,
               summary: IngestSummary):
    frame = fx.get_column("frame").to_numpy().astype(int)
    v = np.column_stack([fx.get_column(c).to_numpy() for c in ("a", "b", "c")])
    r_t = np.full_like(v, np.nan)
    valid = np.ones(t.size, bool)
    raw = frame == FRAME_RAW
    r_t[raw] = v[raw]
    comp = (frame == FRAME_LEVELLED) | (frame == FRAME_NORTH_UP)
    if comp.any():
        hs, ps, rs = _system_attitude(fx, t, hd_true, pitch, roll, tables, config.usbl_attitude_tol)
        w = v.copy()
        nu = frame == FRAME_NORTH_UP
        if nu.any():
            w[nu] = np.einsum("nij,nj->ni", rot_z(hs[nu], degrees=True), v[nu])
        r_t[comp] = levelled2raw(w[comp], ps[comp], rs[comp])
    absol = (frame == FRAME_GRID) | (frame == FRAME_GEODETIC)
    if absol.any():
        T = np.full_like(v, np.nan)
        g = frame == FRAME_GEODETIC
        if g.any():
            e, n = proj.forward(v[g, 0], v[g, 1])
            T[g] = np.column_stack([e, n, v[g, 2] + config.depth_datum_height])
        u = frame == FRAME_GRID
        if u.any():
            epsg = config.read.options.psimssb_utm_epsg
            assert epsg is not None  # the reader refuses grid fixes when no EPSG code is given
            tr = pyproj.Transformer.from_crs(pyproj.CRS.from_epsg(int(epsg)), proj.crs, always_xy=True)
            e, n = tr.transform(v[u, 0], v[u, 1])
            T[u] = np.column_stack([e, n, v[u, 2] + config.depth_datum_height])
        C = attitude2C_nb(heading[absol], pitch[absol], roll[absol])
        C_bt = misalignment2C_bt(*config.usbl_alignment)
        r_t[absol] = predict_fix(T[absol], p[absol], C, _lever_arm(config), C_bt)
        summary.notes.append(f"{int(absol.sum())} absolute fixes turned back into relative ones with the same "
                             f"navigation data: the estimate is relative to the alignment the USBL system applied "
                             f"({config.usbl_alignment} deg, lever arm {config.usbl_lever_arm} m; depths from the "
                             f"datum at height {config.depth_datum_height:g} m)")
    bad = ~np.all(np.isfinite(r_t), axis=1)
    summary.add_refused("not_finite", t[bad])
    valid &= ~bad
    return r_t, valid


def _pings(fx: pl.DataFrame, t: np.ndarray, nav: _Nav, pos_name: str, config: IngestConfig,
           summary: IngestSummary) -> pl.DataFrame | None:
    """The ping table of fixes that carry a travel time (EvoLogics propagation time, one-way):
    time_rx is the fix epoch; the table's travel_time is two-way, as the ping table's contract
    (docs/box-in.md) and box-in take it: 2 x the one-way time + ping_turnaround, and time_tx =
    time_rx - travel_time."""
    if "travel_time" not in fx.columns:
        return None
    one_way = fx.get_column("travel_time").to_numpy()
    m = np.isfinite(one_way)
    if not m.any():
        return None
    two_way = 2.0 * one_way[m] + config.ping_turnaround
    t_rx = t[m]
    t_tx = t_rx - two_way
    out = {"transponder": fx.get_column("tp").to_numpy().astype(str)[m], "time_tx": t_tx, "time_rx": t_rx,
           "travel_time": two_way}
    ok = nav.check(t_tx, pos_name, None) & nav.check(t_rx, pos_name, None)
    for tag, tq in (("tx", t_tx), ("rx", t_rx)):
        p, _, hd, pt, rl = nav.at(tq)
        out.update({f"easting_{tag}": p[:, 0], f"northing_{tag}": p[:, 1], f"height_{tag}": p[:, 2],
                    f"heading_{tag}": hd, f"pitch_{tag}": pt, f"roll_{tag}": rl})
    summary.add_refused("ping_nav_gap", t_rx[~ok])
    return pl.DataFrame(out).filter(pl.Series(ok)).select(list(PING_COLUMNS))
