"""Correct: reference course, heading deviation (eq 1), cross-track and heave (eq 8)."""

from .soundspeed import ConstantSpeed, HarmonicMean, RayTrace, eigenray, make_model
from .course import LineGeometry, corrected_fixes, fit_course, line_geometry

__all__ = ["ConstantSpeed", "HarmonicMean", "RayTrace", "eigenray", "make_model", "LineGeometry", "corrected_fixes", "fit_course", "line_geometry"]
