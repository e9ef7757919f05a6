"""Read: survey, ping, sound-velocity and tide tables, and raw telegram logs (:mod:`.telegrams`), into validated
arrays."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"Problem": "._table", "ColumnWarning": "._table", "TableFormat": "._table", "TableLimits": "._table",
            "Pings": ".pings", "read_pings": ".pings", "write_pings": ".pings", "SoundSpeedProfile": ".svp",
            "read_svp": ".svp", "TideTable": ".tide", "TideTableError": ".tide", "read_tide": ".tide",
            "FIX_AXES": ".survey",
            "OPTIONAL_COLUMNS": ".survey", "REQUIRED_COLUMNS": ".survey",
            "SURVEY_COLUMNS": ".survey", "Survey": ".survey", "SurveyError": ".survey", "parse_fix_axes": ".survey",
            "read_survey": ".survey", "survey_from_frame": ".survey", "write_survey": ".survey",
            "TableError": "._table", "PingTableError": ".pings", "ProfileError": ".svp", "ProfileTableError": ".svp",
            "LogError": ".telegrams"}

__all__ = ["Problem", "ColumnWarning", "TableFormat", "TableLimits", "Pings", "read_pings", "write_pings",
           "SoundSpeedProfile", "read_svp", "TideTable", "TideTableError", "read_tide",
           "FIX_AXES", "OPTIONAL_COLUMNS", "REQUIRED_COLUMNS", "SURVEY_COLUMNS",
           "Survey", "SurveyError", "parse_fix_axes", "read_survey", "survey_from_frame", "write_survey",
           "TableError", "PingTableError", "ProfileError", "ProfileTableError", "LogError"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from ._table import ColumnWarning, Problem, TableError, TableFormat, TableLimits
    from .pings import Pings, PingTableError, read_pings, write_pings
    from .survey import (
        FIX_AXES,
        OPTIONAL_COLUMNS,
        REQUIRED_COLUMNS,
        SURVEY_COLUMNS,
        Survey,
        SurveyError,
        parse_fix_axes,
        read_survey,
        survey_from_frame,
        write_survey,
    )
    from .svp import ProfileError, ProfileTableError, SoundSpeedProfile, read_svp
    from .telegrams import LogError
    from .tide import TideTable, TideTableError, read_tide

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
