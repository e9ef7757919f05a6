"""Alignment and geometry: gaps, interpolation on the rotation, projection, convergence, line split."""

import numpy as np
import polars as pl
import pytest

from ingest_sim import RATE, build_track, track_plan
from usblcal.align import (UNASSIGNED, LineSplit, ProjectionSpec, bracket, interp_attitude, interp_heading, line_table,
                           make_projector, plot_lines, split_lines, utm_epsg, windows_lines)
from usblcal.align.lines import REASONS, split_track
from usblcal.frames import attitude2C_nb


def test_bracket_reasons():
    ts = np.array([0.0, 1.0, 2.0, 10.0, 11.0])
    ok, why = bracket(ts, np.array([-0.5, 0.5, 1.0, 5.0, 10.5, 11.0, 12.0]), max_gap=2.0)
    assert why.tolist() == [1, 0, 0, 2, 0, 0, 1]
    assert ok.tolist() == [False, True, True, False, True, True, False]


def test_heading_interpolated_through_north():
    h = interp_heading(np.array([0.0, 1.0]), np.array([359.0, 1.0]), np.array([0.25, 0.5, 0.75]))
    np.testing.assert_allclose(h, [359.5, 0.0, 0.5], atol=1e-9)


def test_attitude_interpolated_on_the_rotation():
    # across north: per-Euler interpolation would give heading 180 at the midpoint
    hh, pp, rr = interp_attitude(np.array([0.0, 1.0]), np.array([350.0, 10.0]), np.array([2.0, 2.0]),
                                 np.array([-1.0, -1.0]), np.array([0.5]))
    assert abs(((hh[0] + 180) % 360) - 180) < 0.05 and pp[0] == pytest.approx(2.0, abs=0.01)
    # the midpoint is the geodesic midpoint of the two rotations
    C0, C1 = attitude2C_nb(350.0, 2.0, -1.0), attitude2C_nb(10.0, 2.0, -1.0)
    Cm = attitude2C_nb(hh[0], pp[0], rr[0])
    ang = lambda A, B: np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))
    assert ang(C0, Cm) == pytest.approx(ang(Cm, C1), abs=1e-9)
    assert ang(C0, Cm) + ang(Cm, C1) == pytest.approx(ang(C0, C1), abs=1e-9)
    # roll through zero with heading absent: levelling rotation only
    _, p2, r2 = interp_attitude(np.array([0.0, 1.0]), None, np.array([0.0, 0.0]), np.array([-2.0, 2.0]),
                                np.array([0.5]))
    assert r2[0] == pytest.approx(0.0, abs=1e-12) and p2[0] == pytest.approx(0.0, abs=1e-12)


def test_convergence_sign_against_projected_meridian():
    proj = make_projector(ProjectionSpec("epsg", epsg=3826), np.array([22.5]), np.array([120.0]))
    lat, lon = np.array([22.5]), np.array([120.0])
    conv = proj.convergence(lat, lon)[0]
    assert conv == pytest.approx(-0.3827, abs=1e-3)          # about a third of a degree at the Chen trial's site
    e0, n0 = proj.forward(lat, lon)
    e1, n1 = proj.forward(lat + 1e-4, lon)
    az_true_north = np.degrees(np.arctan2(e1 - e0, n1 - n0))[0]   # grid azimuth of true north
    # a vessel heading true north has grid heading = azimuth of true north = true - convergence
    assert proj.grid_heading(np.array([0.0]), lat, lon)[0] == pytest.approx(az_true_north, abs=1e-5)
    assert proj.grid_heading(np.array([90.0]), lat, lon)[0] == pytest.approx(90.0 + az_true_north, abs=1e-5)


def test_projections():
    lat, lon = np.array([22.5, 22.51]), np.array([120.0, 120.01])
    assert utm_epsg(22.5, 120.0) == 32651 and utm_epsg(-33.0, -70.5) == 32719
    p = make_projector(ProjectionSpec("utm"), lat, lon)
    assert "32651" in p.description
    loc = make_projector(ProjectionSpec("local-tm", origin=(22.5, 120.0)), lat, lon)
    e, n = loc.forward(np.array([22.5]), np.array([120.0]))
    assert abs(e[0]) < 1e-6 and abs(n[0]) < 1e-6
    assert loc.convergence(np.array([22.5]), np.array([120.0]))[0] == pytest.approx(0.0, abs=1e-9)
    back = loc.inverse(*loc.forward(lat, lon))
    np.testing.assert_allclose(np.array(back), np.array([lat, lon]), atol=1e-10)
    with pytest.raises(ValueError, match="not a projected"):
        make_projector(ProjectionSpec("epsg", epsg=4326), lat, lon)


def _track():
    """Two straight passes over (0, 0) joined by a turn, 1 Hz."""
    t1 = np.arange(0, 300.0)
    a = np.column_stack([np.full(t1.size, 5.0), -300 + 2.0 * t1])                 # north, 5 m east of T
    ang = np.linspace(0, np.pi, 60)
    turn = np.column_stack([5.0 + 30 - 30 * np.cos(ang), 300 + 30 * np.sin(ang)])  # semicircle
    b = np.column_stack([np.full(t1.size, 65.0), 300 - 2.0 * t1])                  # south, 65 m east
    p = np.vstack([a, turn, b])
    t = np.arange(p.shape[0], dtype=float)
    return t, p


def test_auto_split_finds_straight_runs_over_the_transponder():
    t, p = _track()
    lab = split_lines(t, p, np.array([0.0, 0.0]), LineSplit(window=6.0, min_length=100.0, max_offset=100.0))
    assert set(lab[:280]) == {"L1"} and set(lab[310:350]) == {""} and set(lab[380:640]) == {"L2"}
    # the second pass is 65 m off: refused when the offset limit is 50 m (half a 100 m depth)
    lab2 = split_lines(t, p, np.array([0.0, 0.0]), LineSplit(window=6.0, min_length=100.0), depth=-100.0)
    assert set(lab2) == {"L1", ""}
    tab = line_table(t, p, lab, np.array([0.0, 0.0]))
    assert tab.get_column("line").to_list() == ["L1", "L2"]
    np.testing.assert_allclose(tab.get_column("course").to_list(), [0.0, 180.0], atol=0.01)  # a few turn fixes at the ends
    np.testing.assert_allclose(tab.get_column("offset").to_list(), [5.0, -65.0], atol=0.1)


def test_manual_windows_and_plot(tmp_path):
    t, p = _track()
    w = pl.DataFrame({"line": ["N", "S"], "start": [10.0, 400.0], "end": [200.0, 500.0]})
    lab = windows_lines(t, w)
    assert (lab == "N").sum() == 191 and (lab == "S").sum() == 101 and lab[5] == ""
    with pytest.raises(ValueError, match="overlaps"):
        windows_lines(t, pl.DataFrame({"line": ["a", "b"], "start": [0.0, 50.0], "end": [100.0, 150.0]}))
    out = plot_lines(tmp_path / "split.png", p, lab, np.array([0.0, 0.0]))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _fixes(wander: float, crab: float, seed: int = 12, gnss_sigma: float = 0.02):
    """A simulated continuous survey (tests/ingest_sim.py) sampled at 1 Hz: (t, p, kind, run)."""
    rng = np.random.default_rng(seed)
    xy, kind, run, _ = build_track(track_plan(wander, crab, rng), rng)
    i = np.arange(int(RATE), xy.shape[0] - int(RATE), int(RATE))
    p = xy[i] + rng.normal(0.0, gnss_sigma, (i.size, 2))
    return i / RATE, p, kind[i], run[i]


def _kept(split, kind, run):
    """Per pass: (fraction of its fixes on the line most of them are on, that line, fixes of that line off the pass by kind)."""
    out = {}
    for lab in dict.fromkeys(run[kind == "pass"]):
        m = (kind == "pass") & (run == lab)
        got, n = np.unique(split.labels[m].astype(str), return_counts=True)
        line = str(got[np.argmax(n)])
        extra = (split.labels == line) & ~m
        out[str(lab)] = (n.max() / m.sum(), line, {str(k): int((extra & (kind == k)).sum()) for k in np.unique(kind[extra])})
    return out


@pytest.mark.parametrize("wander,crab", [(4.5, 2.0), (3.0, 10.0), (0.3, 6.0)], ids=["wandering", "crabbing", "calm"])
@pytest.mark.parametrize("seed", [12, 31])
def test_auto_split_keeps_every_fix_of_each_pass(wander, crab, seed):
    """Issue 12: a 5 deg band on the course of each fix cut a wandering track to pieces
    (it kept 28 of 1,600 pass fixes here). Passes between turns keep (nearly) all their fixes;
    turns, the loiter and the runs that never pass the transponder are left out, each
    counted with its reason."""
    t, p, kind, run = _fixes(wander, crab, seed)
    split = split_track(t, p, np.zeros(2), depth=-300.0)
    kept = _kept(split, kind, run)
    assert [v[1] for v in kept.values()] == [f"L{k}" for k in range(1, 9)]        # one line per pass, in order
    assert set(split.labels) == {UNASSIGNED} | {f"L{k}" for k in range(1, 9)}
    for lab, (frac, line, extra) in kept.items():
        assert frac >= 0.99, (lab, frac)
        assert set(extra) <= {"turn"} and extra.get("turn", 0) <= 0.08 * (run == lab).sum(), (lab, extra)
    # the loiter, the transits between passes and the runs that never pass are on no line
    for k, why in (("loiter", "loiter"), ("transit", "no_pass"), ("no_pass", "no_pass")):
        m = kind == k
        assert not (split.labels[m] != UNASSIGNED).any(), k
        assert np.mean(split.reasons[m] == why) > 0.95, (k, np.unique(split.reasons[m], return_counts=True))
    turn = kind == "turn"
    assert np.mean(split.reasons[turn] == "turn") > 0.85
    # every fix is on a line or left out with one reason; the counts add up
    c = split.counts()
    assert set(c) <= set(REASONS) and sum(c.values()) == int((split.labels == UNASSIGNED).sum())
    assert ((split.labels == UNASSIGNED) == (split.reasons != "")).all()
    seg = split.segments
    assert seg.get_column("fixes").sum() == t.size
    assert (seg.get_column("first").to_numpy()[1:] == seg.get_column("last").to_numpy()[:-1] + 1).all()
    sc = split.segment_counts()
    assert sc["line"] == 8 and sc["loiter"] == 1 and sc["no_pass"] >= 2 and sc["turn"] >= 9
    assert "8 lines" in split.describe() and "slow (loiter)" in split.describe()


def test_old_band_split_drops_wandering_passes():
    """The measurement behind the issue, on this simulation: 5 deg of course at the scale
    of the fixes is wander, not a turn (a turn_angle that small over 50 m cuts it too)."""
    t, p, kind, run = _fixes(4.5, 2.0)
    strict = split_track(t, p, np.zeros(2), LineSplit(turn_angle=5.0), depth=-300.0)
    assert min(v[0] for v in _kept(strict, kind, run).values()) < 0.9


def test_auto_split_curves_circles_zigzags_and_short_stretches():
    """A gently curved line is a line (the line method takes curved tracks); a circle is
    cut into arcs of turn_angle (a wide one, 250 m) or is all turn (a tight one, 30 m), and
    far from the transponder none of it is a line; a zigzag is turns and short legs; a line shorter than
    min_length is 'short'. (Gaps of 100 s between them make each its own run.)"""
    ds = 2.0
    s = np.arange(-300.0, 300.0, ds)
    arc = np.column_stack([10.0 + 20.0 * (1 - (s / 300.0) ** 2), s])          # 20 m sagitta over 600 m
    th = np.arange(0, 2 * np.pi, ds / 250.0)
    wide = np.column_stack([600 + 250 * np.cos(th), 250 * np.sin(th)])
    th2 = np.arange(0, 2 * np.pi, ds / 30.0)
    tight = np.column_stack([400 + 30 * np.cos(th2), 30 * np.sin(th2)])
    z = np.arange(-100.0, 100.0, ds / 2)
    zigzag = np.column_stack([25.0 * np.sin(2 * np.pi * z / 50.0), z])          # 200 m, 50 m across, 65 deg
    stub = np.column_stack([np.full(20, -5.0), np.arange(20) * ds - 20.0])     # 38 m over the transponder
    parts = [arc, wide, tight, zigzag, stub]
    p = np.vstack(parts)
    t = np.arange(p.shape[0], dtype=float)
    ends = np.cumsum([len(x) for x in parts])
    for k in ends[:-1]:
        t[k:] += 100.0
    split = split_track(t, p, np.zeros(2), LineSplit(max_offset=100.0))
    first = np.r_[0, ends[:-1]]
    part = lambda m: slice(first[m], ends[m])                                   # noqa: E731
    assert np.mean(split.labels[part(0)] == "L1") > 0.99 and set(split.labels) == {"L1", UNASSIGNED}
    assert set(split.reasons[part(1)]) <= {"no_pass", "turn", "short"} and np.mean(split.reasons[part(1)] == "no_pass") > 0.8
    assert np.mean(split.reasons[part(2)][10:-10] == "turn") > 0.95
    assert set(split.reasons[part(3)]) == {"turn", "short"}              # turns and the short legs between
    assert (split.reasons[part(4)] == "short").all()
    # none of it silently dropped
    assert sum(split.counts().values()) + int((split.labels == "L1").sum()) == t.size


def test_a_stretch_not_straight_enough_is_curved():
    """A bend of 28 deg is no turn, so a V of two 200 m legs is one stretch; its aspect (8)
    makes it a line by default (5), 'curved' when min_aspect asks for 10."""
    leg = np.arange(0.0, 200.0, 2.0)
    c = np.deg2rad(14.0)
    v = np.vstack([np.column_stack([-leg[::-1] * np.sin(c), -leg[::-1] * np.cos(c)]),
                   np.column_stack([-leg[1:] * np.sin(c), leg[1:] * np.cos(c)])])
    t = np.arange(v.shape[0], dtype=float)
    assert (split_track(t, v, np.array([-20.0, 0.0]), LineSplit(max_offset=100.0)).labels == "L1").all()
    bent = split_track(t, v, np.array([-20.0, 0.0]), LineSplit(max_offset=100.0, min_aspect=10.0))
    assert (bent.reasons == "curved").all() and bent.segment_counts() == {"curved": 1}
    assert 7.0 < bent.segments.get_column("aspect")[0] < 9.0


def test_a_gap_in_the_fixes_ends_a_stretch():
    s = np.arange(-300.0, 300.0, 2.0)
    p = np.column_stack([np.full(s.size, 5.0), s])
    t = np.arange(s.size, dtype=float)
    t[s > 100] += 60.0                          # 60 s without fixes 100 m past the transponder
    split = split_track(t, p, np.zeros(2), LineSplit(max_offset=100.0))
    assert (split.labels[s <= 100] == "L1").all() and (split.reasons[s > 100] == "no_pass").all()
    assert split.segments.get_column("status").to_list() == ["line", "no_pass"]
    assert (split_track(t, p, np.zeros(2), LineSplit(max_offset=100.0, max_gap=100.0)).labels == "L1").all()


def test_split_track_refuses_bad_input_and_takes_tiny_tracks():
    t = np.arange(30.0)
    p = np.column_stack([np.zeros(30), 2.0 * t - 30])
    with pytest.raises(ValueError, match="must not decrease"):
        split_track(t[::-1], p, np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        split_track(t, np.where(t[:, None] == 3, np.nan, p), np.zeros(2))
    with pytest.raises(ValueError, match="30 fix times but 29"):
        split_track(t, p[:-1], np.zeros(2))
    with pytest.raises(ValueError, match="split.turn_angle"):
        bad = LineSplit()
        bad.turn_angle = float("nan")
        split_track(t, p, np.zeros(2), bad)
    assert split_track(t[:0], p[:0], np.zeros(2)).segments.height == 0
    one = split_track(t[:1], p[:1], np.zeros(2))
    assert one.reasons.tolist() == ["short"] and one.counts() == {"short": 1}


def test_a_wide_turn_is_cut_like_a_tight_one():
    """A turn of 150 m radius changes course by only 19 deg within 50 m, so the chords do
    not see it; the course of the stretch sweeping through 180 deg still cuts it (before,
    the whole track was one stretch, not straight, and both passes were lost)."""
    s = np.arange(-400.0, 400.0, 2.5)
    a = np.column_stack([np.full(s.size, -150.0), s])                            # north, 150 m west
    th = np.arange(0.0, np.pi, 2.5 / 150.0)[1:]
    turn = np.column_stack([-150.0 * np.cos(th), 400.0 + 150.0 * np.sin(th)])    # to the east, clockwise
    b = np.column_stack([np.full(s.size, 150.0), -s])                            # south, 150 m east
    p = np.vstack([a, turn, b])
    p = p + np.random.default_rng(3).normal(0.0, 0.05, p.shape)
    t = np.arange(p.shape[0], dtype=float)
    split = split_track(t, p, np.zeros(2), LineSplit(max_offset=200.0))
    n = s.size
    assert (split.labels[:n] == "L1").all() and (split.labels[-n:] == "L2").all()
    # each pass takes in at most turn_angle (30 deg) of the turn next to it; the rest is cut
    # into arcs of 30 deg, which do not pass the transponder
    on_turn = split.labels[n:n + turn.shape[0]]
    assert (on_turn == "L1").sum() <= 32 and (on_turn == "L2").sum() <= 32 and (on_turn == UNASSIGNED).sum() >= 120
    assert set(split.reasons[n:n + turn.shape[0]]) <= {"", "turn", "no_pass"}
    tab = line_table(t, p, split.labels, np.zeros(2))
    np.testing.assert_allclose(tab.get_column("course").to_list(), [0.0, 180.0], atol=3.0)


def test_cli_line_options_reach_the_split(tmp_path):
    """--turn-angle (and its former name --course-tol), --turn-length, --min-speed,
    --min-length, --min-aspect and --max-offset set the LineSplit; defaults are LineSplit's."""
    from usblcal.cli import build_parser
    from usblcal.cli.ingest import config_from_args
    log = tmp_path / "a.log"
    log.write_text("\n")
    base = ["ingest", str(log), "--out", str(tmp_path / "s.csv")]
    assert config_from_args(build_parser().parse_args(base)).split == LineSplit()
    args = build_parser().parse_args(base + ["--turn-angle", "20", "--turn-length", "80", "--min-speed", "0.5",
                                             "--min-length", "120", "--min-aspect", "8", "--max-offset", "90"])
    assert config_from_args(args).split == LineSplit(turn_angle=20.0, turn_length=80.0, min_speed=0.5,
                                                     min_length=120.0, min_aspect=8.0, max_offset=90.0)
    assert config_from_args(build_parser().parse_args(base + ["--course-tol", "12"])).split.turn_angle == 12.0
