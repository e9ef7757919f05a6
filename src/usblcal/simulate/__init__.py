"""Simulate: surveys with known truth, for tests, demos and survey design."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"PingScenario": ".pings", "PingTransponder": ".pings", "SimulatedPings": ".pings", "layered_profile":
            ".pings", "simulate_pings": ".pings", "NOISE_FREE": ".survey", "SEED_D_M": ".survey",
            "SEED_MISALIGNMENT_DEG": ".survey", "SEED_TRANSPONDER_N": ".survey", "CirclePlan": ".survey", "LinePlan":
            ".survey", "Motion": ".survey", "Noise": ".survey", "Scenario": ".survey", "StationPlan": ".survey",
            "box": ".survey", "cardinal_points": ".survey", "spin": ".survey", "SimulatedSurvey": ".survey",
            "seed_trial": ".survey", "simulate_survey": ".survey", "system_applies": ".survey",
            "usbl_noise": ".survey"}

__all__ = ["PingScenario", "PingTransponder", "SimulatedPings", "layered_profile", "simulate_pings", "NOISE_FREE",
           "SEED_D_M", "SEED_MISALIGNMENT_DEG", "SEED_TRANSPONDER_N", "CirclePlan", "LinePlan", "Motion", "Noise",
           "Scenario", "StationPlan", "box", "cardinal_points", "spin", "SimulatedSurvey", "seed_trial",
           "simulate_survey", "system_applies", "usbl_noise"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .pings import PingScenario, PingTransponder, SimulatedPings, layered_profile, simulate_pings
    from .survey import (
        NOISE_FREE,
        SEED_D_M,
        SEED_MISALIGNMENT_DEG,
        SEED_TRANSPONDER_N,
        CirclePlan,
        LinePlan,
        Motion,
        Noise,
        Scenario,
        SimulatedSurvey,
        StationPlan,
        box,
        cardinal_points,
        seed_trial,
        simulate_survey,
        spin,
        system_applies,
        usbl_noise,
    )

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
