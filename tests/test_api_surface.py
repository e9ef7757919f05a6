"""The public API's surface: everything exported in ``__all__`` of usblcal and of its
subpackages is documented and fully annotated, and the main results print as one short
line (not a dump of their arrays)."""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import typing

import numpy as np
import pytest

import usblcal

SUBPACKAGES = ["usblcal"] + sorted(f"usblcal.{m.name}" for m in pkgutil.iter_modules(usblcal.__path__) if m.ispkg)
SUBPACKAGES.append("usblcal.read.telegrams")
MAX_REPR = 200


def _exported():
    """(qualified name, object) of every callable exported by a subpackage, with the public
    methods a class defines itself."""
    seen: set[int] = set()
    for pkg in SUBPACKAGES:
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if not callable(obj) or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{pkg}.{name}", obj
            if inspect.isclass(obj):
                for k, v in vars(obj).items():
                    f = v.__func__ if isinstance(v, (classmethod, staticmethod)) else v
                    if not k.startswith("_") and inspect.isfunction(f):
                        yield f"{pkg}.{name}.{k}", f


def _public_names() -> dict:
    """Every name exported by usblcal's subpackages and the typing names: annotations that
    name a type imported only for type checking resolve against these."""
    ns = dict(vars(typing))
    ns["np"] = np
    for pkg in SUBPACKAGES:
        mod = importlib.import_module(pkg)
        ns.update({n: getattr(mod, n) for n in mod.__all__})
    return ns


EXPORTED = list(_exported())
NAMES = _public_names()


def test_the_walk_sees_the_api():
    names = {q for q, _ in EXPORTED}
    for q in ("usblcal.calibrate", "usblcal.Survey", "usblcal.estimate.LsqCalibrator.fit",
              "usblcal.estimate.BoxIn.fit", "usblcal.verify.verify", "usblcal.read.telegrams.read_logs"):
        assert q in names
    assert len(EXPORTED) > 200


def _signature_of(obj):
    """The callable whose signature documents ``obj`` (a class: its own __init__), or None
    when it has none of usblcal's (a builtin's or an Enum's constructor)."""
    if inspect.isclass(obj):
        if issubclass(obj, enum.Enum):
            return None
        init = obj.__init__
        if not inspect.isfunction(init) or not init.__module__.startswith("usblcal"):
            return None
        return init
    return obj


@pytest.mark.parametrize("qual,obj", EXPORTED, ids=[q for q, _ in EXPORTED])
def test_documented_and_annotated(qual, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{qual} has no docstring"
    if inspect.isclass(obj):    # a dataclass without a docstring gets its signature as one
        assert not doc.startswith(obj.__name__ + "("), f"{qual} has no docstring of its own"
    f = _signature_of(obj)
    if f is None:
        return
    hints = typing.get_type_hints(f, globalns=vars(inspect.getmodule(f)), localns=NAMES)
    missing = [p.name for p in inspect.signature(f).parameters.values()
               if p.name not in ("self", "cls") and p.name not in hints]
    assert not missing, f"{qual}: parameters without an annotation: {missing}"
    if not inspect.isclass(obj):
        assert "return" in hints, f"{qual} has no return annotation"


# ---------------------------------------------------------------------------- reprs
@pytest.fixture(scope="module")
def fitted():
    """Real fits of simulated data: the Chen (2013) sea trial by both methods, a box-in, a
    verification, a Cramer-Rao bound and small studies."""
    from usblcal import calibrate
    from usblcal.design import SystematicConfig, cramer_rao, plan_scenario, run_systematic
    from usblcal.design.study import StudyConfig, run_study
    from usblcal.estimate import BoxIn, LsqCalibrator
    from usblcal.simulate import chen2013_trial, simulate_survey
    from usblcal.simulate.pings import PingScenario, PingTransponder, layered_profile, simulate_pings
    from usblcal.simulate.survey import NOISE_FREE
    from usblcal.verify import verify

    sim = simulate_survey(chen2013_trial(), np.random.default_rng(3))
    T, lever = sim.truth["transponder_n"], sim.truth["lever_arm_b"]
    seed = calibrate(sim.survey, T, lever)
    lsq = calibrate(sim.survey, T, lever, method="lsq")
    profile = layered_profile("strong")
    pings = simulate_pings(PingScenario([PingTransponder("DEEP", (431200.0, 6780300.0, -1500.0), 0.0125,
                                                         radii_m=(0.0, 1000.0, 2000.0))], pings_per_circle=20),
                           profile, np.random.default_rng(5)).pings
    box = BoxIn(solve_travel_time_bias=True).fit(pings, profile)
    sc = plan_scenario("chen2013")
    return {"survey": sim.survey, "seed": seed, "lsq": lsq, "box": box, "pings": pings, "profile": profile,
            "verify": verify(sim.survey, seed.calibration),
            "crb": cramer_rao(sc, LsqCalibrator(), seed=0),
            "study": run_study(StudyConfig(n_lines=2, lsq=(("lsq", ()),)), 2, crb=False),
            "systematic": run_systematic(SystematicConfig(scenario=plan_scenario("chen2013", noise=NOISE_FREE),
                                                          errors=(("gyro_bias", 0.1),)), 2)}


def _results(f):
    return {"Survey": f["survey"], "LineMethodResult": f["seed"].result, "LineResult": f["seed"].result.lines[0],
            "LsqResult": f["lsq"].result, "CalibrationRun": f["lsq"], "Calibration": f["lsq"].calibration,
            "BoxInResult": f["box"].result_, "Pings": f["pings"], "SoundSpeedProfile": f["profile"],
            "VerifyResult": f["verify"], "CrbResult": f["crb"], "StudyResult": f["study"],
            "SystematicResult": f["systematic"]}


def test_results_print_as_one_short_line(fitted):
    for name, obj in _results(fitted).items():
        text = repr(obj)
        assert text.startswith(name + "("), text
        assert "\n" not in text and len(text) < MAX_REPR, f"{name}: {len(text)} characters: {text[:300]}"
        assert "array(" not in text, text


def test_reprs_say_what_the_result_is(fitted):
    s, seed, lsq = fitted["survey"], fitted["seed"].result, fitted["lsq"].result
    assert f"{len(s)} fixes on {len(s.line_labels)} lines" in repr(s)
    assert f"alpha={seed.alpha_deg:.4f}" in repr(seed) and f"{len(seed.lines_used)} of {len(seed.lines)} lines" \
        in repr(seed)
    assert f"gamma={lsq.gamma_deg:.4f}" in repr(lsq) and f"{lsq.iterations} iterations" in repr(lsq)
    box = fitted["box"].result_
    assert f"{box.n_used} pings used" in repr(box) and "'DEEP'" in repr(box)
    v = fitted["verify"]
    assert ("PASSED" if v.passed else "FAILED") in repr(v)


def test_reprs_stay_short_for_long_names(fitted):
    import dataclasses
    s = dataclasses.replace(fitted["survey"], source="/very/long/" + "x" * 500 + ".csv")
    assert len(repr(s)) < MAX_REPR and "\n" not in repr(s)
    seed = dataclasses.replace(fitted["seed"].result, roll_from="x" * 300)
    assert len(repr(seed)) < MAX_REPR


# ------------------------------------------------- 3-vectors typed as 3-tuples
def test_triple_takes_exactly_three_numbers():
    from usblcal._check import triple, vector
    assert triple(np.array([1, 2, 3])) == (1.0, 2.0, 3.0)
    assert all(type(v) is float for v in triple([np.float32(1), 2, 3.5]))
    for bad in ([1, 2], [1, 2, 3, 4], np.zeros((2, 3))):
        with pytest.raises(ValueError, match="lever_arm_b must be 3 numbers"):
            triple(bad, "lever_arm_b")
    assert vector("v", [1, 2, 3]) == (1.0, 2.0, 3.0)
    assert vector("v", [1, 2], n=2) == (1.0, 2.0)


def test_reader_vector_setting_is_three_checked_numbers():
    from usblcal.read.telegrams.checks import check_vector
    assert check_vector("usbl_lever_arm", [1, 2, 3], "lever_arm") == (1.0, 2.0, 3.0)
    for bad in (5, [1, 2], [1, 2, 3, 4]):
        with pytest.raises(ValueError, match="usbl_lever_arm must be 3 numbers"):
            check_vector("usbl_lever_arm", bad, "lever_arm")

