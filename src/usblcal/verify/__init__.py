"""Verify: the spin and transit checks crews run before deciding whether to recalibrate,
the calibration QC on the calibration itself, their thresholds with their sources
(:mod:`.thresholds`), the sanity checks of inputs and results (:mod:`.sanity`), and whether
the fixes fit their declared form (:mod:`.fixes_form`), and the diagnostics read after a
calibration (:mod:`.diagnostics`)."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"Finding": ".sanity", "check_inputs": ".sanity", "check_result": ".sanity", "errors": ".sanity",
            "NOT_A_CALIBRATION_EXIT": ".sanity", "SanityThresholds": ".sanity", "CheckResult": ".checks",
            "VerifyResult": ".checks", "VerifyThresholds": ".checks", "calibration_checks": ".checks",
            "classify_legs": ".checks", "heading_groups": ".checks", "reciprocal_pairs": ".checks",
            "same_survey": ".checks", "survey_fingerprint": ".checks", "verify": ".checks",
            "CalibrationThresholds": ".thresholds", "sources": ".thresholds", "FormCheck": ".fixes_form",
            "FormThresholds": ".fixes_form", "check_fixes_form": ".fixes_form",
            "Diagnostics": ".diagnostics", "diagnostics": ".diagnostics"}

__all__ = ["Finding", "check_inputs", "check_result", "errors", "NOT_A_CALIBRATION_EXIT", "CheckResult", "VerifyResult",
           "VerifyThresholds", "CalibrationThresholds", "SanityThresholds", "sources", "calibration_checks",
           "classify_legs", "heading_groups", "reciprocal_pairs", "same_survey", "survey_fingerprint", "verify",
           "FormCheck", "FormThresholds", "check_fixes_form", "Diagnostics", "diagnostics"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .checks import (
        CheckResult,
        VerifyResult,
        VerifyThresholds,
        calibration_checks,
        classify_legs,
        heading_groups,
        reciprocal_pairs,
        same_survey,
        survey_fingerprint,
        verify,
    )
    from .diagnostics import Diagnostics, diagnostics
    from .fixes_form import FormCheck, FormThresholds, check_fixes_form
    from .sanity import NOT_A_CALIBRATION_EXIT, Finding, SanityThresholds, check_inputs, check_result, errors
    from .thresholds import CalibrationThresholds, sources

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
