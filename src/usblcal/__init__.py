"""usblcal: open calibration of USBL acoustic positioning systems.

The package is laid out like the pipeline:

- ``usblcal.frames``    the one frame and rotation convention (conventions.md)
- ``usblcal.read``      survey tables and raw logs in
- ``usblcal.align``     time alignment, projection, line splitting
- ``usblcal.correct``   reference course, heading-deviation and cross-track corrections
- ``usblcal.estimate``  misalignment estimators (the seed's iterative method, least squares)
- ``usblcal.report``    positioning statistics, tables, figures, reports
- ``usblcal.simulate``  surveys with known truth
"""

__version__ = "0.1.0"

from .api import Calibration, apply_calibration, calibrate, load_calibration  # noqa: E402
from .estimate.seed import SeedEstimator, SeedResult  # noqa: E402
from .frames import CONVENTION  # noqa: E402
from .read.survey import Survey, SurveyError, read_survey, write_survey  # noqa: E402

__all__ = ["__version__", "CONVENTION", "Calibration", "SeedEstimator", "SeedResult", "Survey", "SurveyError",
           "apply_calibration", "calibrate", "load_calibration", "read_survey", "write_survey"]
