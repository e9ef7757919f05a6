"""Estimate: misalignment estimators (the line method; least squares)."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"BoxIn": ".boxin", "BoxInResult": ".boxin", "load_boxin_transponder": ".boxin", "ROLL_FROM": ".line",
            "LineMoments": ".line", "LineResult": ".line", "LineMethodEstimator": ".line", "LineMethodResult": ".line",
            "line_moments": ".line", "roll_increment": ".line", "LsqCalibrator": ".lsq", "LsqResult": ".lsq",
            "JointCalibrator": ".joint", "PingBlock": ".joint"}

__all__ = ["BoxIn", "BoxInResult", "load_boxin_transponder", "ROLL_FROM", "LineMoments", "LineResult",
           "LineMethodEstimator", "LineMethodResult", "line_moments", "roll_increment", "LsqCalibrator", "LsqResult",
           "JointCalibrator", "PingBlock"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .boxin import BoxIn, BoxInResult, load_boxin_transponder
    from .joint import JointCalibrator, PingBlock
    from .line import (
        ROLL_FROM,
        LineMethodEstimator,
        LineMethodResult,
        LineMoments,
        LineResult,
        line_moments,
        roll_increment,
    )
    from .lsq import LsqCalibrator, LsqResult

#: old names of the line method's classes, read with a DeprecationWarning
_RENAMED = {"SeedEstimator": "LineMethodEstimator", "SeedResult": "LineMethodResult"}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, _RENAMED)
