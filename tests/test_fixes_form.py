"""The fixes' form of a survey table (docs/survey-table.md, "The fixes' form"): every form
read back into raw transceiver-frame fixes, the position form's inversion, the form column,
and the check that the data fit the declared form."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from usblcal.api import calibrate
from usblcal.cli import main
from usblcal.frames import (
    attitude2C_nb,
    georeference,
    misalignment2C_bt,
    northup2raw,
    predict_fix,
    raw2levelled,
    raw2northup,
)
from usblcal.read.survey import FIX_FORM_COLUMNS, SurveyError, read_survey, survey_from_frame
from usblcal.simulate import Motion, simulate_survey
from usblcal.simulate.patterns import field_scenario
from usblcal.simulate.system import field_output, fixes_table
from usblcal.verify.checks import calibration_checks
from usblcal.verify.fixes_form import FormThresholds, check_fixes_form

FORMS = ("raw", "levelled", "north-up", "position")


def _sim(noise="none", motion: Motion | None = None, seed: int = 3, **kw):
    sc = field_scenario("lines", noise=noise, **kw)
    if motion is not None:
        sc = dataclasses.replace(sc, motion=motion)
    return sc, simulate_survey(sc, np.random.default_rng(seed))


# ---- frames: unit vectors and round trips --------------------------------------------------

def test_northup_unit_vectors():
    # heading 90 deg, level: the body's forward axis points east, starboard points south
    assert np.allclose(raw2northup([0.0, 1.0, 0.0], 90.0, 0.0, 0.0), [1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(raw2northup([1.0, 0.0, 0.0], 90.0, 0.0, 0.0), [0.0, -1.0, 0.0], atol=1e-12)
    # pitch bow-up: forward tilts up; roll starboard-down: starboard tilts down
    assert raw2northup([0.0, 1.0, 0.0], 0.0, 10.0, 0.0)[2] > 0
    assert raw2northup([1.0, 0.0, 0.0], 0.0, 0.0, 10.0)[2] < 0
    # north-up is the levelled fix turned by the heading
    r = np.array([[3.0, -4.0, -300.0]])
    lev = raw2levelled(r, 2.0, -3.0)
    nu = raw2northup(r, 37.0, 2.0, -3.0)
    assert np.allclose(nu[0, :2], [np.cos(np.radians(37)) * lev[0, 0] + np.sin(np.radians(37)) * lev[0, 1],
                                   -np.sin(np.radians(37)) * lev[0, 0] + np.cos(np.radians(37)) * lev[0, 1]])
    assert np.allclose(northup2raw(nu, 37.0, 2.0, -3.0), r, atol=1e-9)


def test_position_inversion_signs():
    # a transponder 300 m straight below a level vessel heading east, antenna = origin,
    # lever arm 2 m to starboard: the fix is 2 m to port and 300 m down
    p = np.zeros((1, 3))
    C = attitude2C_nb(90.0, 0.0, 0.0)[None]
    lever = np.array([2.0, 0.0, 0.0])
    T = georeference(p, C, [[-2.0, 0.0, -300.0]], lever)
    assert np.allclose(T, [[0.0, 0.0, -300.0]], atol=1e-12)       # starboard of an east-heading vessel is south
    assert np.allclose(predict_fix(T, p, C, lever), [[-2.0, 0.0, -300.0]], atol=1e-12)
    # with an alignment C_e applied by the software, the inversion undoes it too
    C_e = misalignment2C_bt(1.0, -0.5, 0.3)
    r = np.array([[10.0, -20.0, -290.0]])
    T = georeference(p, C, r, lever, C_e)
    assert np.allclose(predict_fix(T, p, C, lever, C_e), r, atol=1e-9)


# ---- the reader: each form back to raw fixes ------------------------------------------------

@pytest.mark.parametrize("form", FORMS)
def test_each_form_reads_back_to_raw(tmp_path, form):
    sc, sim = _sim()
    out = field_output(sim, fixes=form)
    path = tmp_path / f"{form}.csv"
    out.table.write_csv(path)
    kw = {"position_lever_arm_b": sc.lever_arm_b} if form == "position" else {}
    s = read_survey(path, fixes=form, **kw)
    assert np.allclose(s.r_t, sim.survey.r_t, atol=1e-6)
    assert s.meta["reading"]["fixes"]["form"] == form


def test_levelled_is_another_name(tmp_path):
    _, sim = _sim()
    path = tmp_path / "lev.csv"
    field_output(sim, fixes="levelled").table.write_csv(path)
    a = read_survey(path, levelled=True)
    b = read_survey(path, fixes="levelled")
    c = read_survey(path, fixes="head-up")
    assert np.array_equal(a.r_t, b.r_t) and np.array_equal(a.r_t, c.r_t)
    with pytest.raises(ValueError, match="contradict"):
        read_survey(path, levelled=True, fixes="raw")


def test_form_column_must_agree(tmp_path):
    _, sim = _sim()
    path = tmp_path / "lev.csv"
    field_output(sim, fixes="levelled").table.write_csv(path)
    with pytest.raises(SurveyError, match=r"fix_form column says 'levelled' but the fixes were declared raw.*"
                                          r"--fixes levelled") as e:
        read_survey(path)
    assert e.value.row == 0 and e.value.column == "fix_form"


def test_columns_of_another_form_are_named(tmp_path):
    sc, sim = _sim()
    path = tmp_path / "pos.csv"
    field_output(sim, fixes="position").table.drop("fix_form").write_csv(path)
    with pytest.raises(SurveyError, match=r"declared raw .* but the table has fix_easting.*--fixes position"):
        read_survey(path)
    with pytest.raises(ValueError, match="needs the lever arm the navigation software used"):
        read_survey(path, fixes="position")
    with pytest.raises(ValueError, match="go with fixes='position'"):
        read_survey(path, position_lever_arm_b=sc.lever_arm_b)


def test_position_mapped_columns_and_alignment_text(tmp_path):
    sc, sim = _sim()
    out = field_output(sim, fixes="position", current_alignment="heading=1.5,pitch=-0.4,roll=0.7")
    df = out.table.rename({"fix_easting": "BeaconE", "fix_northing": "BeaconN", "fix_height": "BeaconH"})
    path = tmp_path / "pos.csv"
    df.write_csv(path)
    s = read_survey(path, fixes="position", position_lever_arm_b=sc.lever_arm_b,
                    columns={"fix_easting": "BeaconE", "fix_northing": "BeaconN", "fix_height": "BeaconH"},
                    position_alignment_deg="heading=1.5,pitch=-0.4,roll=0.7")
    assert np.allclose(s.r_t, sim.survey.r_t, atol=1e-6)     # the software's alignment undone: raw fixes
    info = s.meta["reading"]["fixes"]
    assert info["alignment"] == "given" and info["alignment_deg"] == {"alpha": 1.5, "beta": -0.4, "gamma": 0.7}
    zero = read_survey(path, fixes="position", position_lever_arm_b=sc.lever_arm_b,
                       columns={"fix_easting": "BeaconE", "fix_northing": "BeaconN", "fix_height": "BeaconH"})
    assert np.allclose(zero.r_t, out.output.r_t, atol=1e-6)   # not given: the system's output, C_e r_t
    assert zero.meta["reading"]["fixes"]["alignment"].startswith("zero (not given)")


def test_position_round_trip_calibrates_to_truth(tmp_path):
    sc, sim = _sim(misalignment_deg=(2.0, -1.5, 0.8))
    path = tmp_path / "pos.parquet"
    fixes_table(sim.survey, "position", sc.lever_arm_b).write_parquet(path)
    s = read_survey(path, fixes="position", position_lever_arm_b=sc.lever_arm_b)
    cal = calibrate(s, sc.transponder_n, sc.lever_arm_b, tol_deg=1e-10, max_iter=200).calibration
    assert abs(cal.alpha_deg - 2.0) < 1e-6 and abs(cal.beta_deg + 1.5) < 1e-6 and abs(cal.gamma_deg - 0.8) < 1e-6


def test_north_up_in_x_y_z_columns():
    _, sim = _sim()
    df = field_output(sim, fixes="north-up").table.rename({"fix_east": "x", "fix_north": "y", "fix_up": "z"})
    s = survey_from_frame(df, fixes="north-up")
    assert np.allclose(s.r_t, sim.survey.r_t, atol=1e-9)
    assert s.meta["reading"]["fixes"]["columns"] == ["x", "y", "z"]


def test_survey_from_frame_takes_the_form():
    sc, sim = _sim()
    df = field_output(sim, fixes="north-up").table
    s = survey_from_frame(df, fixes="north-up")
    assert np.allclose(s.r_t, sim.survey.r_t, atol=1e-9)
    with pytest.raises(ValueError, match="leave fix_axes out"):
        survey_from_frame(df, fixes="north-up", fix_axes="SFD")


# ---- the form check: the data decide whether the declared form can be right ---------------

def _table_as(sim, truth: str, declared: str):
    """The survey of ``sim`` written in the form ``truth`` and read as ``declared`` (a vector
    table read as another vector form: the columns renamed as that form has them)."""
    df = field_output(sim, fixes=truth).table.drop("fix_form", strict=False)
    have, want = FIX_FORM_COLUMNS[truth], FIX_FORM_COLUMNS[declared]
    df = df.rename(dict(zip(have, want))) if have != want else df
    return survey_from_frame(df, fixes=declared)


VECTOR_FORMS = ("raw", "levelled", "north-up")


@pytest.fixture(scope="module")
def moving():
    sc, sim = _sim(noise="field", seed=11, outlier_fraction=0.02)
    return sc, sim


@pytest.mark.parametrize("truth", VECTOR_FORMS)
@pytest.mark.parametrize("declared", VECTOR_FORMS)
def test_each_declaration_is_checked_by_the_data(moving, truth, declared):
    sc, sim = moving
    assert float(np.std(sim.survey.pitch)) > 0.5 and float(np.std(sim.survey.roll)) > 1.0
    chk = check_fixes_form(_table_as(sim, truth, declared), sc.transponder_n, sc.lever_arm_b)
    if truth == declared:
        assert chk.verdict == "consistent" and not chk.refused and chk.finding() is None
    else:
        assert chk.verdict == "wrong form" and chk.fits_form == truth
        f = chk.finding()
        assert f is not None and f.severity == "error" and f.code == "fixes-form"
        assert f"declare --fixes {truth}" in chk.message
        follows = {frozenset(("raw", "levelled")): "follow the pitch and roll",
                   frozenset(("levelled", "north-up")): "follow the heading"}.get(frozenset((truth, declared)),
                                                                                 "follow the heading, pitch and roll")
        assert follows in chk.message
    # the fits: the true reading leaves the noise (0.15 deg at about 300 m: about 1.2 m), a wrong one metres
    assert chk.fit(truth).rms_m < 2.0
    assert all(f.rms_m > 5.0 for f in chk.fits if f.form != truth)
    d = chk.to_dict()
    assert d["declared"] == declared and d["checked"] == list(VECTOR_FORMS) and set(d["figures"]) == set(VECTOR_FORMS)


def test_a_calm_survey_cannot_tell_levelled_from_raw():
    calm = Motion(pitch_amp_deg=0.0, roll_amp_deg=0.0, heave_amp_m=0.0)
    sc, sim = _sim(noise="field", motion=calm, seed=5)
    for truth, declared in (("levelled", "raw"), ("raw", "levelled"), ("raw", "raw")):
        chk = check_fixes_form(_table_as(sim, truth, declared), sc.transponder_n, sc.lever_arm_b)
        assert chk.verdict == "cannot tell apart" and not chk.refused, (truth, declared, chk.message)
        assert "the vessel moved too little" in chk.message
        other = "levelled" if declared == "raw" else "raw"
        assert chk.fit(other).separation_m < 0.5 * chk.fit(declared).rms_m
        f = chk.finding()
        assert f is not None and f.severity == "warning" and f.code == "fixes-form-undecided"
    # north-up read as head-up still follows the heading, which a line pattern turns through
    chk = check_fixes_form(_table_as(sim, "north-up", "levelled"), sc.transponder_n, sc.lever_arm_b)
    assert chk.verdict == "wrong form" and chk.fits_form == "north-up"
    # raw fixes declared north-up: refused, and both forms the data cannot tell apart are named
    chk = check_fixes_form(_table_as(sim, "raw", "north-up"), sc.transponder_n, sc.lever_arm_b)
    assert chk.verdict == "wrong form" and chk.fits_form in ("raw", "levelled")
    assert "--fixes raw" in chk.message and "--fixes levelled" in chk.message and "cannot tell" in chk.message


def test_position_fixes_are_not_checked(moving):
    sc, sim = moving
    s = survey_from_frame(field_output(sim, fixes="position").table, fixes="position",
                          position_lever_arm_b=sc.lever_arm_b)
    chk = check_fixes_form(s, sc.transponder_n, sc.lever_arm_b)
    assert chk.verdict == "not checked" and chk.finding() is None and "positions" in chk.message


def test_a_large_survey_is_subsampled(moving):
    sc, sim = moving
    s = _table_as(sim, "levelled", "raw")
    chk = check_fixes_form(s, sc.transponder_n, sc.lever_arm_b, thresholds=FormThresholds(form_max_fixes=300))
    assert chk.n_fixes == 300 and chk.verdict == "wrong form" and chk.fits_form == "levelled"
    with pytest.raises(ValueError, match="form_worse_factor"):
        FormThresholds(form_worse_factor=1.0)


# ---- the command line -------------------------------------------------------------------------

def _calibrate(args, tmp_path, capsys):
    rc = main(["calibrate", *map(str, args), "--transponder", ",".join(map(str, SC_T)), "--lever-arm", "3.5,-2,-7"])
    return rc, capsys.readouterr()


SC_T = (163780.57, 2489603.35, -297.09)


@pytest.fixture(scope="module")
def levelled_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("lev") / "lev.csv"
    assert main(["simulate", "--out", str(path), "--fixes", "levelled", "--seed", "4"]) == 0
    return path


def test_cli_refuses_a_levelled_table_declared_raw(levelled_csv, tmp_path, capsys):
    out = tmp_path / "r.json"
    rc, cap = _calibrate([levelled_csv, "--columns", "fix_form=", "--json", out], tmp_path, capsys)
    assert rc == 3
    assert "NOT A CALIBRATION: [fixes-form]" in cap.out and "declare --fixes levelled" in cap.out
    res = json.loads(out.read_text())
    assert res["fixes_form"]["verdict"] == "wrong form" and res["fixes_form"]["fits_form"] == "levelled"
    assert res["sanity"]["verdict"] == "not a calibration"
    assert any(f["code"] == "fixes-form" and f["option"] == "--fixes levelled" for f in res["sanity"]["findings"])
    row = next(c for c in calibration_checks(res) if c.check == "fixes: form")
    assert not row.passed and not row.advisory


@pytest.mark.parametrize("how", [["--fixes", "levelled"], ["--levelled"], ["--levelled", "--fixes", "levelled"]])
def test_cli_accepts_the_declared_form(levelled_csv, tmp_path, capsys, how):
    out = tmp_path / "r.json"
    rc, cap = _calibrate([levelled_csv, *how, "--json", out], tmp_path, capsys)
    assert rc == 0, cap.out + cap.err
    res = json.loads(out.read_text())
    assert res["fixes_form"]["verdict"] == "consistent"
    assert res["survey_reading"]["fixes"]["form"] == "levelled"
    row = next(c for c in calibration_checks(res) if c.check == "fixes: form")
    assert row.passed


def test_cli_form_options_conflict_and_position_needs_its_lever_arm(levelled_csv, tmp_path, capsys):
    rc, cap = _calibrate([levelled_csv, "--levelled", "--fixes", "raw"], tmp_path, capsys)
    assert rc == 2 and "contradicts --fixes raw" in cap.err
    rc, cap = _calibrate([levelled_csv, "--fixes", "levelled", "--position-lever-arm", "1,2,3"], tmp_path, capsys)
    assert rc == 2 and "goes with --fixes position" in cap.err
    assert main(["apply", str(levelled_csv), "--angles", "0,0,0", "--transponder", "0,0,-300",
                 "--fixes", "position"]) == 2
    assert "needs the lever arm the navigation software used" in capsys.readouterr().err


def test_cli_position_with_the_alignment_the_software_applied(tmp_path, capsys):
    """The navigation software applied an alignment: the fixes turned back from its positions
    keep it (a residual), and composed with --current-alignment the value to enter is the truth."""
    path = tmp_path / "pos.csv"
    assert main(["simulate", "--out", str(path), "--fixes", "position", "--noise", "none",
                 "--current-alignment", "heading=1,pitch=0.5,roll=-0.3"]) == 0
    truth = json.loads(path.with_suffix(".truth.json").read_text())
    out = tmp_path / "r.json"
    rc, cap = _calibrate([path, "--fixes", "position", "--current-alignment", "heading=1,pitch=0.5,roll=-0.3",
                          "--tol", "1e-9", "--max-iter", "200", "--json", out], tmp_path, capsys)
    assert rc == 0, cap.out + cap.err
    res = json.loads(out.read_text())
    for k, r in zip(("alpha_deg", "beta_deg", "gamma_deg"), truth["residual_deg"]):
        assert abs(res[k] - r) < 1e-6                 # what the fit measures: the residual
    for k, n in (("alpha_deg", "alpha"), ("beta_deg", "beta"), ("gamma_deg", "gamma")):
        assert abs(res["alignment"]["new_deg"][n] - truth[k]) < 1e-6   # composed: the whole misalignment
    assert res["fixes_form"]["verdict"] == "not checked"


def test_job_file_key_fixes(levelled_csv, tmp_path, capsys):
    job = tmp_path / "job.toml"
    job.write_text(f'[calibrate]\nsurvey = "{levelled_csv}"\ntransponder = "{",".join(map(str, SC_T))}"\n'
                   f'lever_arm = "3.5,-2,-7"\nfixes = "levelled"\njson = "{tmp_path / "r.json"}"\n')
    assert main(["calibrate", "--config", str(job)]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["fixes_form"]["declared"] == "levelled"
    job.write_text(job.read_text().replace('fixes = "levelled"', 'fixes = "sideways"'))
    assert main(["calibrate", "--config", str(job)]) == 2
    assert "sideways" in capsys.readouterr().err


# ---- ingest: the transceiver's lever arm is never assumed ----------------------------------

@pytest.mark.parametrize("family", ["psimssb", "psimssb-north", "psimssb-grid", "ptsax", "ptsag", "psonlld",
                                    "usbllong"])
def test_ingest_needs_the_lever_arm(tmp_path, capsys, family):
    from usblcal.simulate.telegrams import write_telegram_log
    sc, sim = _sim(noise="chen2013", seed=2)
    log = write_telegram_log(tmp_path / f"{family}.log", field_output(sim), family)
    args = list(log.ingest_args)
    k = args.index("--usbl-lever-arm")
    without = args[:k] + args[k + 2:]
    out = tmp_path / "s.csv"
    assert main(["ingest", str(tmp_path / f"{family}.log"), "--out", str(out), *without]) == 2
    err = capsys.readouterr().err
    assert "give the transceiver's lever arm (--usbl-lever-arm X,Y,Z" in err and not out.exists()
    kind = "absolute" if family in ("ptsag", "psonlld", "psimssb-grid") else "relative"
    assert kind in err
    assert main(["ingest", str(tmp_path / f"{family}.log"), "--out", str(out), *without,
                 "--usbl-lever-arm", "0,0,0"]) == 0
    assert out.exists()


def test_batch_manifest_column_fixes(levelled_csv, tmp_path, capsys):
    """A batch manifest's `fixes` column reaches each survey's calibrate; a wrong form is that
    survey's exit status 3, and the batch's."""
    m = tmp_path / "manifest.csv"
    t = ",".join(map(str, SC_T))
    m.write_text(f'name,survey,transponder,lever_arm,fixes,columns\nright,{levelled_csv},"{t}","3.5,-2,-7",levelled,\n'
                 f'wrong,{levelled_csv},"{t}","3.5,-2,-7",raw,fix_form=\n')
    out = tmp_path / "out"
    assert main(["batch", str(m), "--out", str(out), "--workers", "1", "--no-report"]) == 3
    capsys.readouterr()
    right = json.loads(next((out / "right").glob("*.json")).read_text())
    wrong = json.loads(next((out / "wrong").glob("*.json")).read_text())
    assert right["fixes_form"]["verdict"] == "consistent"
    assert wrong["fixes_form"]["verdict"] == "wrong form" and wrong["fixes_form"]["fits_form"] == "levelled"


def test_position_alignment_left_out_is_said_in_the_provenance(tmp_path, capsys):
    path = tmp_path / "pos.csv"
    assert main(["simulate", "--out", str(path), "--fixes", "position", "--noise", "none"]) == 0
    out = tmp_path / "r.json"
    rc, cap = _calibrate([path, "--fixes", "position", "--json", out], tmp_path, capsys)
    warned = [ln for ln in cap.out.lower().splitlines() if ln.startswith("warning") and "alignment" in ln
              and "enter the correction" not in ln]
    assert rc == 0 and not warned and not cap.err      # the zero alignment is said, not warned
    said = json.loads(out.read_text())["calibration"]["provenance"]["inputs"]["fixes_form"]
    assert said.startswith("position: ") and "not given, so zero" in said and "3.5,-2,-7" in said


def test_report_reads_the_survey_in_the_calibration_s_form(levelled_csv, tmp_path, capsys):
    out = tmp_path / "r.json"
    rc, _ = _calibrate([levelled_csv, "--fixes", "levelled", "--json", out], tmp_path, capsys)
    assert rc == 0
    assert main(["report", str(out), "--survey", str(levelled_csv), "--out", str(tmp_path / "r.html")]) == 0
    assert "read as levelled, as the calibration read them" in capsys.readouterr().out
    html = (tmp_path / "r.html").read_text()
    assert "fixes: form" in html and "declared levelled: consistent" in html        # the Calibration QC row
    assert main(["report", str(out), "--survey", str(levelled_csv), "--fixes", "raw",
                 "--out", str(tmp_path / "r2.html")]) == 2
    assert "the calibration read this survey's fixes as levelled" in capsys.readouterr().err


def test_convention_check_refuses_a_table_of_another_form(levelled_csv, tmp_path, capsys):
    t = ",".join(map(str, SC_T))
    rc = main(["convention-check", "--system", "usblcal", "--zero", str(levelled_csv), "--offset", str(levelled_csv),
               "--entered", "heading=1", "--transponder", t, "--lever-arm", "3.5,-2,-7", "--columns", "fix_form="])
    assert rc == 2 and "declare --fixes levelled" in capsys.readouterr().err
