"""Report: positioning statistics, text tables and figures of a calibration."""

from .positioning import PositioningStats, georeference_survey, positioning_stats
from .tables import iteration_table, lines_table, positioning_table

__all__ = ["PositioningStats", "georeference_survey", "positioning_stats", "iteration_table", "lines_table",
           "positioning_table"]
