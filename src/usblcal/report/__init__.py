"""Report: text tables, figures, the HTML report and vendor export of a calibration
(positioning statistics are :mod:`usblcal.geometry`'s)."""

from .tables import iteration_table, lines_table, positioning_table

__all__ = ["iteration_table", "lines_table", "positioning_table"]
