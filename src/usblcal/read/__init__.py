"""Read: survey tables (and, later, raw telegram logs) into validated arrays."""

from ._table import Problem
from .pings import Pings, read_pings, write_pings
from .svp import SoundSpeedProfile, read_svp
from .survey import (OPTIONAL_COLUMNS, REQUIRED_COLUMNS, SURVEY_COLUMNS, Survey, SurveyError, read_survey,
                     survey_from_frame, write_survey)

__all__ = ["Problem", "Pings", "read_pings", "write_pings", "SoundSpeedProfile", "read_svp", "OPTIONAL_COLUMNS", "REQUIRED_COLUMNS", "SURVEY_COLUMNS", "Survey", "SurveyError", "read_survey",
           "survey_from_frame", "write_survey"]
