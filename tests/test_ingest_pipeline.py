"""The ingest pipeline: undoing motion compensation, absolute fixes, gaps, pings, the CLI."""

import numpy as np
import polars as pl
import pytest
from ingest_sim import LEVER, MIS, T_N, simulate_logs

from usblcal.align import IngestConfig, ProjectionSpec, ingest
from usblcal.read.survey import SurveyError
from usblcal.read.telegrams import ReaderOptions, ReadSettings
from usblcal.read.telegrams import writer as w

EPSG = ProjectionSpec("epsg", epsg=3826)


def _cfg(**opts):
    return IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="navipac", policy="raise", options=ReaderOptions(**opts)),
                        projection=EPSG, lines="none")


def _fix_error(truth, survey):
    j = truth.join(survey, on="time", suffix="_i")
    return j.height, max(float(np.abs(j.get_column(c) - j.get_column(c + "_i")).max()) for c in ("x", "y", "z"))


def test_north_up_fixes_rotated_back(tmp_path):
    paths, truth = simulate_logs(tmp_path, usbl="north", half_length=120.0)
    with pytest.raises(Exception, match="needs_option"):
        ingest(paths, _cfg())
    res = ingest(paths, _cfg(psimssb_north_up_axes="x-east"))
    n, err = _fix_error(truth, res.survey)
    assert n == truth.height and err < 0.06   # + heading resolution (0.01 deg) at up to 300 m


def test_system_attitude_from_psimsns_is_used(tmp_path):
    # the attitude stream has a 0.5 deg roll bias; the USBL system used the true attitude
    paths, truth = simulate_logs(tmp_path, usbl="psimsns", roll_bias=0.5, half_length=120.0)
    res = ingest(paths, _cfg())
    n, err = _fix_error(truth, res.survey)
    assert n == truth.height and err < 0.04
    j = truth.join(res.survey, on="time", suffix="_i")
    assert float((j.get_column("roll_i") - j.get_column("roll")).mean()) == pytest.approx(0.5, abs=0.01)
    # without $PSIMSNS the attitude stream is used, and its bias shows in the fixes (~ 300 m x 0.5 deg)
    paths2, truth2 = simulate_logs(tmp_path / "b" if (tmp_path / "b").mkdir() is None else None,
                                   usbl="psimssb", roll_bias=0.5, half_length=120.0)
    _, err2 = _fix_error(truth2, ingest(paths2, _cfg()).survey)
    assert 2.0 < err2 < 3.0


def test_absolute_fixes_back_to_relative(tmp_path):
    paths, truth = simulate_logs(tmp_path, usbl="psonlld", layout="iso", half_length=120.0)
    cfg = IngestConfig(read=ReadSettings(layout="iso", policy="raise"), projection=EPSG, lines="none",
                       usbl_lever_arm=LEVER, usbl_alignment=MIS)
    res = ingest(paths, cfg)
    n, err = _fix_error(truth, res.survey)
    assert n == truth.height and err < 0.06       # attitude telegram resolution (0.01 deg) at ~300 m
    assert any("relative to the alignment the USBL system applied" in s for s in res.summary.notes)
    # with no applied alignment declared, the fixes are the body-frame ones: the estimate is then ~0
    from usblcal.estimate.line import LineMethodEstimator
    from usblcal.read.survey import survey_from_frame
    cfg.usbl_alignment, cfg.lines = (0.0, 0.0, 0.0), "auto"
    s = ingest(paths, cfg).survey
    r = LineMethodEstimator().fit(survey_from_frame(s), T_N, LEVER).result_
    np.testing.assert_allclose([r.alpha_deg, r.beta_deg, r.gamma_deg], [0, 0, 0], atol=2e-3)


def test_gap_in_a_stream_refuses_fixes(tmp_path):
    paths, truth = simulate_logs(tmp_path, half_length=120.0)
    gnss = paths[0].read_text().splitlines()
    t_all = truth.get_column("time").to_numpy()
    t_gap0, t_gap1 = t_all[100] - 0.45, t_all[104] + 0.45          # drop 5.9 s of GNSS
    kept = []
    for ln in gnss:
        d = ln.split(" ")[2]
        t = float(np.datetime64(f"{d[0:4]}-{d[5:7]}-{d[8:10]}T{d[11:13]}:{d[14:16]}:{d[17:]}", "ms")
                  .astype(np.int64)) / 1e3
        if not (t_gap0 < t < t_gap1):
            kept.append(ln)
    paths[0].write_text("\n".join(kept) + "\n")
    res = ingest(paths, _cfg())
    assert res.summary.refused == {"gap:GGA": 5}
    assert res.survey.height == truth.height - 5


def test_pings_from_evologics(tmp_path):
    t0 = 1797206400.0
    tg = t0 + np.arange(0, 20.0, 0.1)
    lat = 22.5 + (tg - t0) * 1e-6
    lon = np.full(tg.size, 120.0)
    lines = [s for pair in zip(w.gga(tg, lat, lon, np.full(tg.size, 1.0), np.full(tg.size, 20.0)), w.zda(tg))
             for s in pair]
    stamps = list(np.repeat(tg, 2))
    ta = t0 + np.arange(0, 20.0, 0.05)
    lines += w.pashr(ta, np.full(ta.size, 10.0), np.zeros(ta.size), np.zeros(ta.size), np.zeros(ta.size))
    stamps += list(ta)
    tf = t0 + np.arange(2.0, 18.0, 1.0)
    lines += [f"USBLLONG,{100 + k:.3f},{100 + k - 0.25:.3f},7,1.0,2.0,-200.0,0,0,0,0,0,0,134000,-50,200,0.5"
              for k in range(tf.size)]
    stamps += list(tf + 0.25)
    o = np.argsort(stamps, kind="stable")
    p = tmp_path / "evo.log"
    p.write_text("\n".join(w.prefix([lines[i] for i in o], np.asarray(stamps)[o], "iso")) + "\n")
    cfg = IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="iso", policy="raise", options=ReaderOptions(evologics_axes="rfu")),
                       projection=ProjectionSpec("local-tm", origin=(22.5, 120.0)), lines="none")
    res = ingest([p], cfg)
    pings = res.pings
    assert pings.columns[:4] == ["transponder", "time_tx", "time_rx", "travel_time"]
    assert pings.height == tf.size
    np.testing.assert_allclose(pings.get_column("time_rx"), tf, atol=1e-6)
    np.testing.assert_allclose(pings.get_column("travel_time"), 0.268)     # two-way: 2 x the logged 134000 us
    np.testing.assert_allclose(pings.get_column("time_tx"), tf - 0.268, atol=1e-6)
    # northing along the meridian at 1e-6 deg/s: about 0.1106 m/s from the origin
    np.testing.assert_allclose(pings.get_column("northing_rx"), (tf - t0) * 0.11062, rtol=2e-3)
    np.testing.assert_allclose(pings.get_column("heading_tx"), 10.0, atol=1e-6)   # local TM: no convergence at lon0
    np.testing.assert_allclose(res.survey.select("x", "y", "z").to_numpy()[0], [1.0, 2.0, -200.0])


def test_several_transponders_need_a_choice(tmp_path):
    paths, truth = simulate_logs(tmp_path, half_length=120.0)
    txt = paths[2].read_text().splitlines()
    other = [ln.replace(",B01,", ",B02,") for ln in txt[:5]]
    fixed = [ln.split(" ", 3) for ln in other]
    other = [" ".join(f[:3]) + " " + w.sentence(f[3][1:f[3].index("*")]) for f in fixed]
    paths[2].write_text("\n".join(txt + other) + "\n")
    with pytest.raises(SurveyError, match="several transponders"):
        ingest(paths, _cfg())
    res = ingest(paths, IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="navipac", policy="raise"), projection=EPSG,
                                     transponder="B01", lines="none"))
    assert res.summary.refused == {"other_transponder": 5}


def test_cli_ingest_then_calibrate(tmp_path, capsys):
    from usblcal.cli import main
    paths, truth = simulate_logs(tmp_path, half_length=120.0)
    out = tmp_path / "survey.parquet"
    rc = main(["ingest", "--usbl-lever-arm", "0,0,0",
               *map(str, paths), "--out", str(out), "--layout", "navipac", "--epsg", "3826",
               "--policy", "raise"])
    text = capsys.readouterr().out
    assert rc == 0 and out.exists()
    assert (tmp_path / "survey.lines.csv").exists() and (tmp_path / "survey.lines.png").exists()
    assert "records kept per telegram" in text and "PSIMSSB" in text
    assert "the table is in grid EPSG:3826 (point scale factor 0.9999" in text and "give --crs 3826" in text
    df = pl.read_parquet(out)
    assert df.columns == ["time", "line", "easting", "northing", "height", "heading", "pitch", "roll", "x", "y", "z",
                          "hdop", "satellites"]
    rc = main(["calibrate", str(out), "--transponder", ",".join(map(str, T_N)), "--lever-arm",
               ",".join(map(str, LEVER))])
    text = capsys.readouterr().out
    assert rc == 0 and "alpha = 0.99" in text
    rc = main(["calibrate", str(out), "--transponder", ",".join(map(str, T_N)), "--lever-arm",
               ",".join(map(str, LEVER)), "--crs", "3826"])
    text = capsys.readouterr().out
    assert rc == 0 and "alpha = 0.99" in text and "grid EPSG:3826: point scale factor" in text
    # under the default policy (warn), bad lines are warned about on stderr, once per reason
    noisy = tmp_path / "noisy.log"
    noisy.write_text(paths[2].read_text() + "R1 9 2026:12:14:00:00:00.000 $GPGGA,1*00\n")
    rc = main(["ingest", "--usbl-lever-arm", "0,0,0",
               str(paths[0]), str(paths[1]), str(noisy), "--out", str(tmp_path / "n.csv"),
               "--layout", "navipac", "--epsg", "3826"])
    cap = capsys.readouterr()
    assert rc == 0 and cap.err.count("usblcal ingest: warning:") == 1 and "[checksum]" in cap.err
    assert "checksum" in cap.out and "noisy.log:" in cap.out
    # a broken file under --policy raise: error naming file and line, nothing written
    bad = tmp_path / "bad.log"
    bad.write_text("R1 1 2026:12:14:00:00:00.000 $GPGGA,1*00\n")
    out2 = tmp_path / "nothing.csv"
    rc = main(["ingest", str(bad), "--out", str(out2), "--layout", "navipac", "--policy", "raise"])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.log, line 1" in err and not out2.exists()


def test_geoid_heights_and_windows_via_cli(tmp_path, capsys):
    from usblcal.cli import main
    paths, truth = simulate_logs(tmp_path, half_length=120.0)
    lines = truth.group_by("line", maintain_order=True).agg(pl.col("time").min().alias("start"),
                                                             pl.col("time").max().alias("end"))
    win = tmp_path / "windows.csv"
    lines.write_csv(win)
    out = tmp_path / "s.csv"
    rc = main(["ingest", "--usbl-lever-arm", "0,0,0",
               *map(str, paths), "--out", str(out), "--layout", "navipac", "--epsg", "3826",
               "--height", "geoid", "--lines", str(win), "--policy", "raise"])
    assert rc == 0, capsys.readouterr().err
    df = pl.read_csv(out)
    assert df.height == truth.height                          # windows keep every fix
    j = truth.join(df, on="time", suffix="_i")
    # geoid heights: GGA altitude only, the 20 m separation left out
    np.testing.assert_allclose(j.get_column("height_i"), j.get_column("height") - 20.0, atol=1e-3)
    assert (j.get_column("line") == j.get_column("line_i")).all()


def test_em3000_binary_as_heading_and_attitude(tmp_path):
    paths, truth = simulate_logs(tmp_path, attitude="em3000", half_length=120.0)
    start = float(truth.get_column("time").min()) - 1.0     # the first leg starts 1 s before its first fix
    cfg = IngestConfig(usbl_lever_arm=(0.0, 0.0, 0.0),
            read=ReadSettings(layout="navipac", policy="skip"), projection=EPSG, lines="none",
                       em3000=[(str(tmp_path / "attitude.bin"), start, 50.0)])
    res = ingest([paths[0], paths[2]], cfg)
    assert "heading EM3000, attitude EM3000" in res.summary.notes[-1]
    n, err = _fix_error(truth, res.survey)
    assert n == truth.height and err < 0.06


def test_cli_ingest_engines_give_the_same_table(tmp_path):
    from usblcal.cli import main
    from usblcal.read.telegrams import compiled_available
    if not compiled_available():
        pytest.skip("the compiled reader (_scan) was not built")
    paths, _ = simulate_logs(tmp_path, half_length=60.0)
    outs = []
    for engine in ("compiled", "numpy"):
        out = tmp_path / f"survey-{engine}.parquet"
        assert main(["ingest", "--usbl-lever-arm", "0,0,0",
                     *map(str, paths), "--out", str(out), "--layout", "navipac", "--epsg", "3826",
                     "--policy", "raise", "--engine", engine]) == 0
        outs.append(pl.read_parquet(out))
    assert outs[0].height > 100 and outs[0].equals(outs[1])
