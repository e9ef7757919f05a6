"""Read: survey tables (and, later, raw telegram logs) into validated arrays."""

from .survey import (OPTIONAL_COLUMNS, REQUIRED_COLUMNS, SURVEY_COLUMNS, Survey, SurveyError, read_survey,
                     survey_from_frame, write_survey)

__all__ = ["OPTIONAL_COLUMNS", "REQUIRED_COLUMNS", "SURVEY_COLUMNS", "Survey", "SurveyError", "read_survey",
           "survey_from_frame", "write_survey"]
