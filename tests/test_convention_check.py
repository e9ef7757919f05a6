"""convention-check: simulated target systems, each applying an entered alignment in one
candidate convention to its fixes, are told apart from a zero and an offset survey; the
check refuses when the offsets are too small for the noise or cannot tell the order, and
says how large they must be. The simulated system's rotation is built here from the
convention's definition (test-local rotation matrices), not by the code under test."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from rotations import Rx, Ry, Rz
from scipy.spatial.transform import Rotation

from usblcal.api import calibrate
from usblcal.cli import main
from usblcal.read.survey import write_survey
from usblcal.report.conventions import (
    CONVENTIONS_FORMAT,
    LocalConvention,
    OffsetSurvey,
    candidate_family,
    check_convention,
    read_conventions,
    write_conventions,
)
from usblcal.report.export import VENDORS, export_table, vendor
from usblcal.simulate import chen2013_trial, simulate_survey, system_applies

COMBINED = {"heading": 4.0, "pitch": 5.0, "roll": 6.0}


def system_rotation(conv, entered):
    """What a system following ``conv`` does with the entered values: the rotation it applies
    to its raw fixes, C = M^T R M with R = R_a1(s1 e1) R_a2(s2 e2) R_a3(s3 e3) (transposed
    for a convention that wants the inverse), in usblcal's b axes."""
    f = {"X": Rx, "Y": Ry, "Z": Rz}
    R = np.eye(3)
    for n, s, a in zip(conv.names, conv.signs, conv.sequence):
        R = R @ f[a](math.radians(s * entered.get(n, 0.0)))
    if conv.inverse:
        R = R.T
    M = np.asarray(conv.axes_in_b, dtype=float)
    return M.T @ R @ M


def _sim(seed, **kw):
    return simulate_survey(chen2013_trial(**kw), np.random.default_rng(seed))


def _fit(survey, truth, method="line"):
    return calibrate(survey, truth["transponder_n"], truth["lever_arm_b"], method=method).calibration


@pytest.fixture(scope="module")
def zero():
    sim = _sim(1)
    return sim, _fit(sim.survey, sim.truth)


def _offset(conv, entered, seed=2, **kw):
    sim = _sim(seed, **kw)
    return OffsetSurvey(_fit(system_applies(sim.survey, system_rotation(conv, entered)), sim.truth), entered,
                        f"offset-{seed}")


def _same_values(a, b):
    """Two conventions give the same values to enter for a few calibrations."""
    for x in ((0.99, 5.66, 1.97), (-3.0, 2.0, 7.5), (8.0, -6.0, 5.0)):
        va, vb = a.convert(*x), b.convert(*x)
        if set(va) != set(vb) or not all(abs(va[k] - vb[k]) < 1e-9 for k in va):
            return False
    return True


# Simulated systems: every vendor entry as assumed, and variants the VendorConvention data can
# express (the exact inverse, another order, another sign, another vessel frame).
_K = vendor("kongsberg")
QINSY_INVERSE = dataclasses.replace(_K, inverse=True)         # Qinsy wanting the exact inverse (the correction)
SYSTEMS = [(v.key, v) for v in VENDORS if v.key != "usblcal"] + [
    ("qinsy", QINSY_INVERSE),
    ("kongsberg", dataclasses.replace(_K, sequence="XYZ", names=("roll", "pitch", "heading"))),  # roll first
    ("eiva", dataclasses.replace(vendor("eiva"), signs=(-1.0, 1.0, -1.0))),                  # roll + starboard up
    ("sonardyne", dataclasses.replace(vendor("sonardyne"), signs=(1.0, -1.0, 1.0), inverse=True)),
]


def test_applied_rotation_is_the_inverse_of_convert():
    for v in list(VENDORS) + [c for _, c in SYSTEMS]:
        x = (2.5, -4.0, 7.0)
        vals = v.convert(*x)
        C = Rz(math.radians(x[0])) @ Rx(math.radians(x[1])) @ Ry(math.radians(x[2]))
        assert np.allclose(v.applied_rotation(vals), C, atol=1e-12), v.key
        assert np.allclose(v.applied_rotation(vals), system_rotation(v, vals), atol=1e-12), v.key
    with pytest.raises(ValueError, match="no angle named 'yaw'"):
        _K.applied_rotation({"yaw": 1.0})


def test_family_holds_every_vendor_entry_and_its_variants():
    fam = candidate_family(("heading", "pitch", "roll"))
    assert len(fam) == 288
    for _, conv in SYSTEMS:
        assert sum(_same_values(conv, c) for c in fam) == 1, conv


@pytest.mark.parametrize("key,conv", SYSTEMS, ids=[f"{k}-{i}" for i, (k, _) in enumerate(SYSTEMS)])
def test_recovers_each_simulated_convention(zero, key, conv):
    sim0, cal0 = zero
    chk = check_convention(key, cal0, [_offset(conv, COMBINED)])
    assert chk.decided, chk.summary()
    assert chk.chi2 <= chk.chi2_limit
    assert _same_values(chk.convention, conv)
    assert chk.matches_assumed is _same_values(conv, vendor(key))
    for name, v in COMBINED.items():      # the applied values read back in the decided convention
        assert chk.applied[0]["read_deg"][name] == pytest.approx(v, abs=0.1)
    # the values to enter for the zero survey's calibration, in the decided convention, correct it
    vals = chk.convention.convert(*cal0.misalignment_deg)
    assert np.allclose(system_rotation(conv, vals), cal0.C_bt, atol=1e-9)


def test_the_applied_rotation_is_C_offset_T_C_zero():
    """Noise free, with Chen's (2013) 5.7 deg of pitch as the true mounting: the applied rotation
    is recovered exactly (C_1^T C_0, not C_1 C_0^T, which differs here by about 0.5 deg)."""
    from usblcal.simulate import NOISE_FREE
    truth = _sim(1, noise=NOISE_FREE).truth
    z = _sim(1, noise=NOISE_FREE)
    o = _sim(2, noise=NOISE_FREE)
    A = system_rotation(_K, COMBINED)
    kw = dict(tol_deg=1e-10, max_iter=200)
    c0 = calibrate(z.survey, truth["transponder_n"], truth["lever_arm_b"], **kw).calibration
    c1 = calibrate(system_applies(o.survey, A), truth["transponder_n"], truth["lever_arm_b"], **kw).calibration
    c0 = dataclasses.replace(c0, covariance=np.eye(3) * 1e-6)
    c1 = dataclasses.replace(c1, covariance=np.eye(3) * 1e-6)
    chk = check_convention("kongsberg", c0, [OffsetSurvey(c1, COMBINED)])
    want = np.degrees(Rotation.from_matrix(A).as_rotvec())
    assert np.allclose(chk.applied[0]["rotation_vector_deg"], want, atol=1e-5)
    wrong = np.degrees(Rotation.from_matrix(c1.C_bt @ c0.C_bt.T).as_rotvec())
    assert np.linalg.norm(wrong + want) > 0.3       # the other order is measurably wrong here
    assert chk.decided and _same_values(chk.convention, _K)


def test_single_angle_offsets_decide_signs_but_not_the_order(zero):
    _, cal0 = zero
    offs = [_offset(_K, {"roll": 3.0}, seed=3), _offset(_K, {"heading": 3.0}, seed=4)]
    chk = check_convention("kongsberg", cal0, offs)
    assert not chk.decided
    assert chk.aspects["roll"] == "about forward, + starboard down"
    assert chk.aspects["heading"] == "about up, + clockwise seen from above"
    assert chk.aspects["pitch"] is None and chk.aspects["order"] is None
    text = " ".join(chk.reasons)
    assert "no survey has a pitch offset" in text
    assert "order" in text and "both angles of each pair offset by at least" in text
    assert "NOT DECIDED" in chk.summary()


def _need(reasons, name):
    import re
    for r in reasons:
        if f"the {name} offset entered" in r:
            return float(re.search(r"must be at least ([0-9.]+) deg", r).group(1))
    raise AssertionError(reasons)


def test_refuses_an_offset_too_small_for_the_noise_and_says_how_large(zero):
    _, cal0 = zero
    chk = check_convention("qinsy", cal0, [_offset(vendor("qinsy"), {"roll": 0.03}, seed=5)])
    assert not chk.decided and chk.convention is None
    assert "too small for the noise" in chk.reasons[0]
    need = _need(chk.reasons, "roll")
    assert 0.03 < need < 1.0
    # sigma-sized: with a 4x larger noise the stated minimum grows about 4x
    from usblcal.simulate import Noise
    loud = Noise(sigma_range_m=0.8, sigma_angle_deg=1.0)
    z4 = _sim(1, noise=loud)
    chk4 = check_convention("qinsy", _fit(z4.survey, z4.truth),
                            [_offset(vendor("qinsy"), {"roll": 0.03}, seed=5, noise=loud)])
    assert 2.0 < _need(chk4.reasons, "roll") / need < 8.0
    # an offset of the stated size settles roll's sign and axis
    chk2 = check_convention("qinsy", cal0, [_offset(vendor("qinsy"), {"roll": 1.5 * need}, seed=5)])
    assert chk2.aspects["roll"] == "about forward, + starboard up"


def test_refuses_when_no_convention_explains_the_change(zero):
    _, cal0 = zero
    o = _offset(_K, {"roll": 5.0}, seed=6)         # the crew typed 5 but noted 3
    chk = check_convention("kongsberg", cal0, [OffsetSurvey(o.calibration, {"roll": 3.0}, "mislabelled.csv")])
    assert not chk.decided and chk.chi2 > chk.chi2_limit
    assert "no candidate convention explains" in chk.reasons[0]


def test_bad_inputs_name_what_is_wrong(zero):
    _, cal0 = zero
    with pytest.raises(ValueError, match="no angle named 'yaw'"):
        check_convention("apos", cal0, [OffsetSurvey(cal0, {"yaw": 1.0}, "x.csv")])
    with pytest.raises(ValueError, match="at least one survey"):
        check_convention("apos", cal0, [])
    bare = dataclasses.replace(cal0, covariance=None, covariance_source="not available (one line only)")
    with pytest.raises(ValueError, match="the zero survey: the fit has no covariance"):
        check_convention("apos", bare, [OffsetSurvey(cal0, {"roll": 1.0})])


# ------------------------------------------------------------------ the conventions file, export


def _decided_local(zero, conv, key):
    _, cal0 = zero
    chk = check_convention(key, cal0, [_offset(conv, COMBINED)])
    return LocalConvention.from_check(chk, inputs=[{"role": "zero", "path": "z.csv", "sha256": "00"}])


def test_conventions_file_round_trip_marks_the_row_confirmed_on_this_system(zero, tmp_path):
    inv = QINSY_INVERSE
    local = _decided_local(zero, inv, "qinsy")
    path = tmp_path / "conv.json"
    write_conventions(path, [local])
    doc = json.loads(path.read_text())
    assert doc["format"] == CONVENTIONS_FORMAT and "qinsy" in doc["systems"]
    back = read_conventions(path)
    assert _same_values(back["qinsy"].convention, inv)
    rows = {r.key: r for r in export_table(zero[1], local=back)}
    q = rows["qinsy"]
    assert q.status == "confirmed on this system" and q.confirmed_on["file"] == str(path)
    assert f"confirmed on this system ({local.date}, {path})" == q.source
    assert any("differs from the one usblcal assumed" in n for n in q.notes)
    assert q.values_deg == pytest.approx(inv.convert(*zero[1].misalignment_deg))
    assert rows["kongsberg"].status == "UNCONFIRMED"


@pytest.mark.parametrize("edit,field", [
    (lambda d: d.update(format="other"), "not a usblcal conventions file"),
    (lambda d: d["systems"]["qinsy"]["convention"].update(signs=[1, 2, 1]), "systems.qinsy.convention.signs"),
    (lambda d: d["systems"]["qinsy"]["convention"].update(sequence="ZZY"), "convention.sequence"),
    (lambda d: d["systems"]["qinsy"]["convention"].update(names=["yaw", "pitch", "roll"]), "convention.names"),
    (lambda d: d["systems"]["qinsy"].update(confirmed_on="yesterday"), "confirmed_on"),
    (lambda d: d["systems"]["qinsy"]["convention"].update(axes_in_b=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
     "convention.axes_in_b"),
    (lambda d: d["systems"].update(trimble=d["systems"].pop("qinsy")), "unknown target system 'trimble'"),
])
def test_a_bad_conventions_file_is_refused_naming_the_field(zero, tmp_path, edit, field):
    path = tmp_path / "conv.json"
    write_conventions(path, [_decided_local(zero, vendor("qinsy"), "qinsy")])
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        read_conventions(path)


# ------------------------------------------------------------------ the command line


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("cc")
    z, o = _sim(1), _sim(2)
    write_survey(z.survey, d / "zero.csv")
    q = vendor("qinsy")
    write_survey(system_applies(o.survey, system_rotation(q, COMBINED)), d / "off.csv")
    write_survey(system_applies(o.survey, system_rotation(q, {"roll": 0.03})), d / "small.csv")
    geo = [f"--transponder={','.join(map(str, z.truth['transponder_n']))}",
           f"--lever-arm={','.join(map(str, z.truth['lever_arm_b']))}"]
    return d, geo


def test_cli_convention_check_saves_and_export_marks_confirmed(tables, capsys):
    d, geo = tables
    conv = d / "conv.json"
    rc = main(["convention-check", "--system", "qinsy", "--zero", str(d / "zero.csv"), "--offset", str(d / "off.csv"),
               "--entered", "heading=4,pitch=5,roll=6", *geo, "--save", str(conv)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "DECIDED" in out and f"wrote {conv}" in out
    rec = json.loads(conv.read_text())["systems"]["qinsy"]
    assert [i["role"] for i in rec["inputs"]] == ["zero", "offset"] and all(len(i["sha256"]) == 64
                                                                           for i in rec["inputs"])
    assert rec["inputs"][1]["entered_deg"] == COMBINED
    res = d / "r.json"
    # the zero survey's fixes are uncorrected: nothing was entered in the system
    assert main(["calibrate", str(d / "zero.csv"), *geo, "--json", str(res), "--conventions", str(conv),
                 "--current-alignment", "heading=0,pitch=0,roll=0"]) == 0
    out = capsys.readouterr().out
    assert "Values to enter" in out and "WARNING: Enter the correction in ONE place only" in out
    assert "confirmed on this system" in out and "UNCONFIRMED" in out
    assert "qinsy" in json.loads(res.read_text())["local_conventions"]
    assert main(["export", str(res), "--system", "navipac", "--system", "qinsy", "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert [r["key"] for r in doc["values_to_enter"]] == ["eiva", "qinsy"]
    assert doc["values_to_enter"][1]["status"] == "confirmed on this system"
    assert doc["values_to_enter"][0]["status"] == "UNCONFIRMED"
    assert "ONE place only" in doc["warning"] and "EIVA NaviPac" in cap.err
    assert main(["report", str(res), "--out", str(d / "r.html")]) == 0
    assert "confirmed on this system" in (d / "r.html").read_text()


def test_cli_refuses_a_too_small_offset_and_saves_nothing(tables, capsys):
    d, geo = tables
    conv = d / "none.json"
    rc = main(["convention-check", "--system", "qinsy", "--zero", str(d / "zero.csv"), "--offset",
               str(d / "small.csv"), "--entered", "roll=0.03", *geo, "--save", str(conv)])
    out = capsys.readouterr().out
    assert rc == 3
    assert "too small for the noise" in out and "must be at least" in out and "not written" in out
    assert not conv.exists()


def test_cli_bad_arguments(tables, capsys):
    d, geo = tables
    base = ["convention-check", "--system", "apos", "--zero", str(d / "zero.csv"), "--offset", str(d / "off.csv"),
            *geo]
    with pytest.raises(SystemExit) as e:
        main(base + ["--entered", "roll"])
    assert e.value.code == 2 and "expected NAME=DEG" in capsys.readouterr().err
    assert main(base + ["--entered", "roll=1", "--offset", str(d / "off.csv")]) == 2
    assert "--entered 1" in capsys.readouterr().err
    assert main(base + ["--entered", "yaw=1"]) == 2
    assert "no angle named 'yaw'" in capsys.readouterr().err
    assert main(["export", str(d / "zero.csv")]) == 2


def test_cli_report_and_export_take_conventions(tables, capsys):
    d, geo = tables
    conv = d / "conv-report.json"
    assert main(["convention-check", "--system", "qinsy", "--zero", str(d / "zero.csv"), "--offset",
                 str(d / "off.csv"), "--entered", "heading=4,pitch=5,roll=6", *geo, "--save", str(conv)]) == 0
    res = d / "plain.json"
    assert main(["calibrate", str(d / "zero.csv"), *geo, "--json", str(res)]) == 0
    assert "local_conventions" not in json.loads(res.read_text())
    capsys.readouterr()
    zero = ["--current-alignment", "heading=0,pitch=0,roll=0"]
    assert main(["export", str(res), "--system", "qinsy", *zero]) == 0
    assert "[UNCONFIRMED]" in capsys.readouterr().out
    assert main(["export", str(res), "--system", "qinsy", "--conventions", str(conv), *zero]) == 0
    assert "[confirmed on this system (" in capsys.readouterr().out
    assert main(["report", str(res), "--out", str(d / "plain.html")]) == 0
    assert "confirmed on this system" not in (d / "plain.html").read_text()
    assert main(["report", str(res), "--out", str(d / "conv.html"), "--conventions", str(conv)]) == 0
    html = (d / "conv.html").read_text()
    assert "<b>confirmed on this system</b>" in html and str(conv) in html


def test_cli_export_says_not_a_calibration(tables, capsys):
    d, geo = tables
    res = d / "plain2.json"
    assert main(["calibrate", str(d / "zero.csv"), *geo, "--json", str(res)]) == 0
    r = json.loads(res.read_text())
    r["sanity"] = {"verdict": "not a calibration", "findings": [{"code": "worse-after", "severity": "error",
                                                                 "message": "x"}]}
    res.write_text(json.dumps(r))
    capsys.readouterr()
    assert main(["export", str(res)]) == 3
    out = capsys.readouterr().out
    assert out.startswith("NOT A CALIBRATION") and "worse-after" in out and "do not enter these values" in out


def test_a_confirmed_convention_in_another_order_keeps_the_systems_column_order(zero):
    roll_first = dict(SYSTEMS[5:6])["kongsberg"]
    assert roll_first.names[0] == "roll"
    local = LocalConvention(key="kongsberg", convention=dataclasses.replace(roll_first, confirmed=True),
                            date="2026-12-16", file="k.json")
    row = next(r for r in export_table(zero[1], local={"kongsberg": local}) if r.key == "kongsberg")
    assert list(row.values_deg) == list(row.sigma_deg) == ["heading", "pitch", "roll"]
    want = roll_first.convert(*zero[1].misalignment_deg)
    assert all(row.values_deg[k] == pytest.approx(want[k]) for k in want)
    assert row.notes and row.status == "confirmed on this system"


def test_cli_refuses_a_fit_that_is_not_a_calibration(tables, capsys):
    d, geo = tables
    tp = [float(v) for v in geo[0].split("=")[1].split(",")]
    wrong = f"--transponder={tp[0] + 200},{tp[1]},{tp[2]}"       # 200 m off: the lines disagree
    rc = main(["convention-check", "--system", "qinsy", "--zero", str(d / "zero.csv"), "--offset", str(d / "off.csv"),
               "--entered", "heading=4,pitch=5,roll=6", wrong, geo[1], "--save", str(d / "never.json")])
    err = capsys.readouterr().err
    assert rc == 2 and "zero.csv: the fit is not a calibration" in err and "lines-disagree" in err
    assert not (d / "never.json").exists()
