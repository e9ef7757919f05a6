"""The map-grid options: the ``--crs EPSG`` type of every command, and the simulators'
``--crs`` and ``--at`` (``simulate``, ``simulate-pings``: write the table in a grid, the
transponder at a latitude and longitude)."""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from .. import _check
from .._text import comma_fields
from ._args import integer

if TYPE_CHECKING:
    from ..calibration import Calibration

#: argparse type of a ``--crs EPSG`` option: an EPSG code (``usblcal.align.grid.grid_crs``
#: checks it is a known projected CRS when it is used).
epsg_code = integer(_check.Range(1024, 999999, integer=True))


def lat_lon(text: str) -> tuple[float, float]:
    """argparse type: 'LAT,LON' in degrees (latitude inside (-90, 90), longitude in [-180, 360))."""
    parts = comma_fields(text)
    try:
        lat, lon = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON in degrees, got {text!r}") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) < 90.0 and -180.0 <= lon < 360.0):
        raise argparse.ArgumentTypeError(f"latitude must lie inside (-90, 90) and longitude in [-180, 360) deg, "
                                         f"got {text!r}")
    return lat, lon


def add_grid_args(p, what: str, then: str) -> None:
    """--crs EPSG and --at LAT,LON of simulate and simulate-pings: write ``what`` in a map grid."""
    p.add_argument("--crs", type=epsg_code, metavar="EPSG",
                   help=f"write {what} in this map grid (positions projected, headings turned by the convergence): "
                        f"{then}")
    p.add_argument("--at", type=lat_lon, metavar="LAT,LON",
                   help="with --crs: the transponder's latitude and longitude, deg (default: the middle of the "
                        "grid's area of use)")


def grid_place_of(args) -> tuple[float, float] | None:
    """(lat, lon) of --at, or the middle of --crs's area of use; None without --crs (--at
    without --crs is refused)."""
    if getattr(args, "crs", None) is None:
        if getattr(args, "at", None) is not None:
            raise ValueError("--at places the simulated survey in the map grid of --crs: give --crs EPSG too")
        return None
    from ..simulate.grid import grid_place
    lat, lon = args.at if args.at is not None else grid_place(args.crs)
    print(f"in grid EPSG:{args.crs}, the transponder at latitude {lat:.6f}, longitude {lon:.6f}")
    return lat, lon


def print_grid(cal: Calibration, what: str) -> None:
    """Say on the terminal that ``cal``'s fixes are georeferenced in true metres about the
    survey, and ``what`` is back in its grid (nothing without a grid)."""
    g = cal.survey_grid()
    if g is not None:
        print(g.summary(what=what))
