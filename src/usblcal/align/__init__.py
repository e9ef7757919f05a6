"""Align: time alignment and interpolation, projection, line splitting, the ingest pipeline."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

#: each public name -> its module, imported on first use (usblcal._lazy)
_EXPORTS = {"PING_COLUMNS": ".ingest", "IngestConfig": ".ingest", "IngestResult": ".ingest", "ingest": ".ingest",
            "ingest_data": ".ingest", "bracket": ".interp", "interp_attitude": ".interp", "interp_heading": ".interp",
            "interp_linear": ".interp", "REASONS": ".lines", "UNASSIGNED": ".lines", "LineSplit": ".lines",
            "TrackSplit": ".lines", "line_table": ".lines", "plot_lines": ".lines", "read_windows": ".lines",
            "split_lines": ".lines", "split_track": ".lines", "windows_lines": ".lines", "ProjectionSpec": ".project",
            "Projector": ".project", "make_projector": ".project", "utm_epsg": ".project",
            "SurveyGrid": ".grid", "WORKED_IN": ".grid", "grid_crs": ".grid", "survey_centre": ".grid",
            "IngestError": ".ingest", "WindowsTableError": ".lines"}

__all__ = ["PING_COLUMNS", "IngestConfig", "IngestResult", "ingest", "ingest_data", "bracket", "interp_attitude",
           "interp_heading", "interp_linear", "REASONS", "UNASSIGNED", "LineSplit", "TrackSplit", "line_table",
           "plot_lines", "read_windows", "split_lines", "split_track", "windows_lines", "ProjectionSpec", "Projector",
           "make_projector", "utm_epsg", "SurveyGrid", "WORKED_IN", "grid_crs", "survey_centre", "IngestError",
           "WindowsTableError"]

if TYPE_CHECKING:     # the same names for type checkers (tests/test_lazy_imports.py keeps the two equal)
    from .grid import WORKED_IN, SurveyGrid, grid_crs, survey_centre
    from .ingest import PING_COLUMNS, IngestConfig, IngestError, IngestResult, ingest, ingest_data
    from .interp import bracket, interp_attitude, interp_heading, interp_linear
    from .lines import (
        REASONS,
        UNASSIGNED,
        LineSplit,
        TrackSplit,
        WindowsTableError,
        line_table,
        plot_lines,
        read_windows,
        split_lines,
        split_track,
        windows_lines,
    )
    from .project import ProjectionSpec, Projector, make_projector, utm_epsg

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
