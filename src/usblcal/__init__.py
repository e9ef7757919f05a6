"""usblcal: open calibration of USBL acoustic positioning systems.

The package is laid out like the pipeline:

- ``usblcal.frames``    the one frame and rotation convention (conventions.md)
- ``usblcal.geometry``  tracks, georeferencing, positioning and circular statistics
- ``usblcal.noise``     the navigation noise (heading, attitude, GNSS) of simulator and estimators
- ``usblcal.calibration`` one calibration (angles, transponder, lever arm, scale, latency,
  sound-speed model, covariance, provenance), applied the same way everywhere
- ``usblcal.read``      survey tables and raw logs in
- ``usblcal.align``     time alignment, projection, line splitting
- ``usblcal.correct``   reference course, heading-deviation and cross-track corrections
- ``usblcal.estimate``  misalignment estimators (the line method, least squares)
- ``usblcal.report``    tables, figures, the HTML report, vendor export
- ``usblcal.verify``    spin and transit checks
- ``usblcal.design``    survey design (Cramer-Rao) and Monte Carlo studies
- ``usblcal.simulate``  surveys with known truth
- ``usblcal.errors``    every exception raised for an input or output that cannot be used
"""

from typing import TYPE_CHECKING

from ._lazy import lazy_exports
from ._version import __version__

#: each public name -> the module defining it, imported on first use (PEP 562), so that
#: ``import usblcal`` does not pull polars, matplotlib, pyproj or scipy
_EXPORTS = {"CONVENTION": ".frames", "Calibration": ".calibration", "CalibrationRun": ".api",
            "Provenance": ".calibration", "LineMethodEstimator": ".estimate.line", "LineMethodResult": ".estimate.line",
            "Survey": ".read.survey", "SurveyError": ".read.survey", "apply_calibration": ".api",
            "calibrate": ".api", "load_calibration": ".api", "NavigationNoise": ".noise", "read_survey": ".read.survey",
            "write_survey": ".read.survey",
            "InputError": "._errors", "TableError": ".read._tablespec", "PingTableError": ".read.pings",
            "ProfileError": ".read.svp", "ProfileTableError": ".read.svp", "TideTableError": ".read.tide",
            "WindowsTableError": ".align.lines",
            "IngestError": ".align.ingest", "LogError": ".read.telegrams.errors", "ResultError": "._result",
            "OutputError": "._io", "PdfError": ".report.pdf", "ChromiumNotFound": ".report.pdf",
            "DaskUnavailable": "._parallel"}

__all__ = ["__version__", "CONVENTION", "Calibration", "CalibrationRun", "Provenance", "LineMethodEstimator",
           "LineMethodResult",
           "Survey", "SurveyError", "apply_calibration", "calibrate", "load_calibration", "NavigationNoise",
           "read_survey", "write_survey",
           "InputError", "TableError", "PingTableError", "ProfileError", "ProfileTableError", "TideTableError",
           "WindowsTableError",
           "IngestError", "LogError", "ResultError", "OutputError", "PdfError", "ChromiumNotFound", "DaskUnavailable"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from ._errors import InputError
    from ._io import OutputError
    from ._parallel import DaskUnavailable
    from ._result import ResultError
    from .align.ingest import IngestError
    from .align.lines import WindowsTableError
    from .api import CalibrationRun, apply_calibration, calibrate, load_calibration
    from .calibration import Calibration, Provenance
    from .estimate.line import LineMethodEstimator, LineMethodResult
    from .frames import CONVENTION
    from .noise import NavigationNoise
    from .read._tablespec import TableError
    from .read.pings import PingTableError
    from .read.survey import Survey, SurveyError, read_survey, write_survey
    from .read.svp import ProfileError, ProfileTableError
    from .read.telegrams.errors import LogError
    from .read.tide import TideTableError
    from .report.pdf import ChromiumNotFound, PdfError

#: old names of the line method's classes, read with a DeprecationWarning
_RENAMED = {"SeedEstimator": "LineMethodEstimator", "SeedResult": "LineMethodResult"}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, _RENAMED)
