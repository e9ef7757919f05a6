"""Correct: reference course, heading deviation (eq 1), cross-track and heave (eq 8)."""

from .course import LineGeometry, corrected_fixes, fit_course, line_geometry

__all__ = ["LineGeometry", "corrected_fixes", "fit_course", "line_geometry"]
