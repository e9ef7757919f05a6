"""A survey table as the commands read it, with its reader's options (calibrate, apply,
verify, report)."""

from __future__ import annotations

from ._args import read_table, survey_reading, table_input
from ._output import shown_input

__all__ = ["read_survey_of"]


def read_survey_of(args, **extra):
    """The survey of the parsed options (SURVEY, '-': standard input; the reader's settings),
    with a line saying how it was read when it was not the canonical table as written."""
    from ..read.survey import read_survey
    return read_table(read_survey, shown_input(args.survey), table_input(args.survey), **survey_reading(args, **extra))
