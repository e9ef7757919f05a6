"""A USBL system that applies the alignment entered in it before it outputs its fixes.

A HiPAP, Ranger 2 or GAPS turns every raw fix by the alignment entered in it (at least the
nominal values of the installation drawing) and outputs the turned fix. :func:`system_output`
makes such a system's survey from a simulated one, the alignment given as the crew would
type it: values in the named system's own convention (the table of
:mod:`usblcal.report.export`). A calibration of its output is the residual; composed with
the entered alignment it gives the true mounting (docs/conventions.md).
"""

from __future__ import annotations

from ..read.survey import Survey
from .survey import system_applies

__all__ = ["system_output"]


def system_output(survey: Survey, current_deg: dict[str, float], system: str = "usblcal") -> Survey:
    """``survey`` (raw transceiver-frame fixes) as ``system`` (a key or alias of the vendor
    table, e.g. ``apos``) outputs it with ``current_deg`` ({the system's angle name: deg},
    all three) entered as its alignment: each fix r_t becomes C_cur r_t, C_cur the rotation
    the system's convention gives those values (``VendorConvention.applied_rotation``,
    transceiver -> body in usblcal's b). A copy; the survey's ``meta`` records what was
    entered under ``system_alignment``."""
    from dataclasses import replace

    from ..frames import misalignment2C_bt
    from ..report.alignment import current_alignment
    cur = current_alignment(system, current_deg, source="simulated system")
    out = system_applies(survey, misalignment2C_bt(*cur.misalignment_deg))
    return replace(out, meta={**out.meta, "system_alignment": cur.to_dict()})
