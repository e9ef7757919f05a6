"""Simulate: surveys with known truth, for tests, demos and survey design."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"PingScenario": ".pings", "PingTransponder": ".pings", "SimulatedPings": ".pings", "layered_profile":
            ".pings", "simulate_pings": ".pings", "NOISE_FREE": ".survey", "CHEN2013_D_M": ".survey",
            "CHEN2013_MISALIGNMENT_DEG": ".survey", "CHEN2013_TRANSPONDER_N": ".survey", "CirclePlan": ".survey",
            "LinePlan": ".survey", "Motion": ".survey", "Noise": ".survey", "Scenario":
            ".survey", "StationPlan": ".survey", "box": ".survey", "cardinal_points": ".survey", "spin":
            ".survey", "SimulatedSurvey": ".survey", "chen2013_trial": ".survey", "simulate_survey": ".survey",
            "system_applies": ".survey", "usbl_noise": ".survey", "FIELD_NOISE": ".survey", "NOISE_PRESETS":
            ".survey", "chen2013_lines": ".survey", "PATTERNS": ".patterns", "pattern": ".patterns",
            "field_scenario": ".patterns", "spin_pattern": ".patterns", "star": ".patterns", "FIXES_FORMS":
            ".system", "alignment_values": ".system", "current_rotation": ".system", "system_output":
            ".system", "residual_misalignment": ".system", "fixes_table": ".system", "fix_columns":
            ".system", "FieldOutput": ".system", "field_output": ".system",
            "TelegramLog": ".telegrams", "telegram_log": ".telegrams", "write_telegram_log": ".telegrams",
            "survey_in_grid": ".grid", "pings_in_grid": ".grid"}

__all__ = ["PingScenario", "PingTransponder", "SimulatedPings", "layered_profile", "simulate_pings", "NOISE_FREE",
           "CHEN2013_D_M", "CHEN2013_MISALIGNMENT_DEG", "CHEN2013_TRANSPONDER_N", "CirclePlan", "LinePlan", "Motion",
           "Noise", "Scenario", "StationPlan", "box", "cardinal_points", "spin", "SimulatedSurvey",
           "chen2013_trial", "simulate_survey", "system_applies", "usbl_noise", "FIELD_NOISE", "NOISE_PRESETS",
           "chen2013_lines", "PATTERNS", "pattern", "field_scenario", "spin_pattern", "star", "FIXES_FORMS",
           "alignment_values", "current_rotation", "system_output", "residual_misalignment", "fixes_table",
           "fix_columns", "FieldOutput", "field_output",
           "TelegramLog", "telegram_log", "write_telegram_log", "survey_in_grid", "pings_in_grid"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .grid import pings_in_grid, survey_in_grid
    from .patterns import PATTERNS, field_scenario, pattern, spin_pattern, star
    from .pings import PingScenario, PingTransponder, SimulatedPings, layered_profile, simulate_pings
    from .survey import (
        CHEN2013_D_M,
        CHEN2013_MISALIGNMENT_DEG,
        CHEN2013_TRANSPONDER_N,
        FIELD_NOISE,
        NOISE_FREE,
        NOISE_PRESETS,
        CirclePlan,
        LinePlan,
        Motion,
        Noise,
        Scenario,
        SimulatedSurvey,
        StationPlan,
        box,
        cardinal_points,
        chen2013_lines,
        chen2013_trial,
        simulate_survey,
        spin,
        system_applies,
        usbl_noise,
    )
    from .system import (
        FIXES_FORMS,
        FieldOutput,
        alignment_values,
        current_rotation,
        field_output,
        fix_columns,
        fixes_table,
        residual_misalignment,
        system_output,
    )
    from .telegrams import TelegramLog, telegram_log, write_telegram_log

#: old names of the Chen 2013 trial's constants, read with a DeprecationWarning
_RENAMED = {"SEED_TRANSPONDER_N": "CHEN2013_TRANSPONDER_N", "SEED_MISALIGNMENT_DEG": "CHEN2013_MISALIGNMENT_DEG",
            "SEED_D_M": "CHEN2013_D_M", "seed_trial": "chen2013_trial", "seed_lines": "chen2013_lines"}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, _RENAMED)
