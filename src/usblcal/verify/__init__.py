"""Verify: the spin and transit checks crews run before deciding whether to recalibrate."""

from .checks import (CheckResult, VerifyResult, VerifyThresholds, calibration_checks, classify_legs, heading_groups,
                     reciprocal_pairs, verify)

__all__ = ["CheckResult", "VerifyResult", "VerifyThresholds", "calibration_checks", "classify_legs", "heading_groups",
           "reciprocal_pairs", "verify"]
