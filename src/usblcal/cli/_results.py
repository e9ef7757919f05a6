"""A result JSON as the commands read it: :func:`load_result` (the checked dict) and
:func:`calibration_of` (its calibration, with the command line's overrides)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._errors import UsageError

if TYPE_CHECKING:
    from ..calibration import Calibration

__all__ = ["load_result", "calibration_of"]


def load_result(path) -> dict:
    """A result JSON written by usblcal, as a dict, checked at the edge (its schema,
    ``usblcal._result``) and as a calibration (:meth:`Calibration.from_dict`); ``-``
    (``input_result``) is standard input."""
    from .._result import read_result
    from ..calibration import Calibration
    result = read_result(path)
    Calibration.from_dict(result, source="standard input" if getattr(path, "is_stdin", False) else str(path))
    return result


def calibration_of(args, path_attr: str = "calibration") -> Calibration:
    """The calibration of --calibration RESULT.json (or --angles), with --transponder and
    --lever-arm overriding its own; the overrides are said on the terminal."""
    from ..api import load_calibration
    from ..calibration import Calibration
    path = getattr(args, path_attr, None)
    if path:
        cal = load_calibration(path)
        for opt, given, own in (("--transponder", args.transponder, cal.transponder_n),
                                ("--lever-arm", args.lever_arm, cal.lever_arm_b)):
            if given is not None and own is not None and tuple(given) != tuple(own):
                print(f"note: {opt} {','.join(f'{v:g}' for v in given)} replaces the result's "
                      f"{','.join(f'{v:g}' for v in own)}")
        cal = cal.with_geometry(transponder_n=args.transponder, lever_arm_b=args.lever_arm)
    else:
        cal = Calibration(misalignment_deg=args.angles, transponder_n=args.transponder,
                          lever_arm_b=args.lever_arm or (0.0, 0.0, 0.0))
    if cal.transponder_n is None:
        raise UsageError(f"{path or '--angles'}: no transponder position; give --transponder E,N,U")
    return cal
