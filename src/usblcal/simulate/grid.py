"""A simulated survey recorded in a map grid whose scale is not 1 (docs/simulate.md, "In a map grid").

:func:`simulate_survey` works in true metres: its frame n is flat, true north up. A real
survey table is in a map grid, whose point scale factor is not 1 and whose north is not
true north. :func:`survey_in_grid` takes the simulated truth as a local tangent plane
about the transponder (transverse Mercator, k = 1, true north there: ``usblcal.align.grid``)
placed at a latitude and longitude, and writes the survey as a grid would hold it: each
position projected into the grid, each heading turned by the grid's convergence at its
point. The fixes, attitude and heights are unchanged (they are not in the grid).
:func:`pings_in_grid` does the same for a box-in's pings (travel times unchanged), and
:func:`field_output_in_grid` for the table ``usblcal simulate --crs`` writes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .pings import SimulatedPings
from .survey import SimulatedSurvey
from .system import FieldOutput, field_output

__all__ = ["survey_in_grid", "pings_in_grid", "field_output_in_grid", "GRID_FORMS", "grid_place"]

#: The fixes' forms ``field_output_in_grid`` writes: the north-up form is turned by a heading,
#: which a grid survey holds as grid heading but a system turns by true heading (docs/limits.md).
GRID_FORMS = ("raw", "levelled", "position")


def survey_in_grid(sim: SimulatedSurvey, crs: int | str, lat_deg: float, lon_deg: float) -> SimulatedSurvey:
    """``sim`` with its survey in the map grid ``crs`` (an EPSG code or ``EPSG:code``), its
    transponder at latitude ``lat_deg`` and longitude ``lon_deg`` (degrees, the grid's datum).

    The truth's positions (frame n, true metres) are taken about the transponder's E and N
    in the local tangent plane there. The truth gains ``transponder_grid`` (the transponder
    in the grid, E, N, U in m), ``transponder_true_n`` (as simulated) and ``grid`` (the
    grid's description at the transponder: ``usblcal.align.grid.SurveyGrid.describe``);
    its ``transponder_n`` becomes the grid position, as a user would give it."""
    from ..align.grid import SurveyGrid  # here: importing simulate costs no pyproj
    grid = SurveyGrid.at(crs, lat_deg, lon_deg)
    T = np.asarray(sim.truth["transponder_n"], dtype=float)
    s = sim.survey
    p_plane = s.p_n - np.array([T[0], T[1], 0.0])
    p_grid = grid.to_grid(p_plane)
    heading = grid.heading_to_grid(s.heading, p_plane)
    T_grid = [*grid.centre_grid, float(T[2])]
    survey = replace(s, p_n=p_grid, heading=heading, meta={**s.meta, "simulated_grid": grid.name})
    truth = {**sim.truth, "transponder_n": T_grid, "transponder_grid": T_grid, "transponder_true_n": list(T),
             "grid": grid.describe()}
    return SimulatedSurvey(survey=survey, truth=truth, outlier_mask=sim.outlier_mask)


def pings_in_grid(sim: SimulatedPings, crs: int | str, lat_deg: float, lon_deg: float) -> SimulatedPings:
    """``sim`` with its pings in the map grid ``crs`` (an EPSG code or ``EPSG:code``), the
    middle of its transponders (the mean of their E and N) at latitude ``lat_deg`` and
    longitude ``lon_deg`` (degrees, the grid's datum).

    The simulated positions (true metres) are taken as the local tangent plane there; the
    antenna positions at transmit and receive go to the grid, their headings turn by the
    grid's convergence at each point. Each truth transponder's ``transponder_n`` becomes its
    grid position (``transponder_true_n``: as simulated); the truth gains ``grid``."""
    from ..align.grid import SurveyGrid  # here: importing simulate costs no pyproj
    grid = SurveyGrid.at(crs, lat_deg, lon_deg)
    tps = sim.truth["transponders"]
    c = np.array([*np.mean([t["transponder_n"][:2] for t in tps], axis=0), 0.0])
    p = sim.pings
    att_tx, att_rx = np.array(p.attitude_tx, float), np.array(p.attitude_rx, float)
    att_tx[:, 0] = grid.heading_to_grid(att_tx[:, 0], p.p_tx - c)
    att_rx[:, 0] = grid.heading_to_grid(att_rx[:, 0], p.p_rx - c)
    pings = replace(p, p_tx=grid.to_grid(p.p_tx - c), p_rx=grid.to_grid(p.p_rx - c), attitude_tx=att_tx,
                    attitude_rx=att_rx, meta={**p.meta, "simulated_grid": grid.name})
    truth_tps = [{**t, "transponder_n": [float(v) for v in grid.to_grid(np.asarray(t["transponder_n"], float) - c)],
                  "transponder_true_n": list(t["transponder_n"])} for t in tps]
    truth = {**sim.truth, "transponders": truth_tps, "grid": grid.describe()}
    return SimulatedPings(pings=pings, truth=truth, outlier_mask=sim.outlier_mask)


def field_output_in_grid(sim: SimulatedSurvey, crs: int | str, lat_deg: float, lon_deg: float, *,
                         current_alignment: str | dict | None = None, system: str = "usblcal",
                         fixes: str = "raw") -> FieldOutput:
    """:func:`usblcal.simulate.system.field_output` of ``sim`` written in the map grid ``crs``,
    its transponder at ``lat_deg``, ``lon_deg`` (as :func:`survey_in_grid`).

    The system's output is formed in true metres; then the table's antenna positions go to
    the grid, its headings turn by the convergence at each, and the position form's
    transponder positions are the true ones projected into the grid. ``fixes``: one of
    :data:`GRID_FORMS` (ValueError for another)."""
    import polars as pl

    from ..align.grid import SurveyGrid  # here: importing simulate costs no pyproj
    if fixes not in GRID_FORMS:
        raise ValueError(f"fixes {fixes!r} in a map grid: the simulator writes {', '.join(GRID_FORMS)} "
                         f"(north-up fixes turn by true heading, which the table does not hold)")
    out = field_output(sim, current_alignment=current_alignment, system=system, fixes=fixes)
    grid = SurveyGrid.at(crs, lat_deg, lon_deg)
    T = np.asarray(sim.truth["transponder_n"], dtype=float)
    t = out.table
    p = np.column_stack([t["easting"].to_numpy() - T[0], t["northing"].to_numpy() - T[1]])
    g = grid.to_grid(p)
    cols = [pl.Series("easting", g[:, 0]), pl.Series("northing", g[:, 1]),
            pl.Series("heading", grid.heading_to_grid(t["heading"].to_numpy(), p))]
    if fixes == "position":
        q = grid.to_grid(np.column_stack([t["fix_easting"].to_numpy() - T[0], t["fix_northing"].to_numpy() - T[1]]))
        cols += [pl.Series("fix_easting", q[:, 0]), pl.Series("fix_northing", q[:, 1])]
    in_grid = survey_in_grid(sim, crs, lat_deg, lon_deg)
    truth = {**out.truth, **{k: in_grid.truth[k] for k in ("transponder_n", "transponder_grid", "transponder_true_n",
                                                             "grid")}}
    return replace(out, simulated=in_grid, table=t.with_columns(*cols), truth=truth)


def grid_place(crs: int | str) -> tuple[float, float]:
    """(latitude, longitude) in degrees of the middle of the map grid ``crs``'s area of use
    (pyproj's ``area_of_use``; across the antimeridian, its middle there), where
    ``usblcal simulate --crs`` places the transponder when ``--at`` is not given. ValueError
    when the CRS has no area of use."""
    from ..align.grid import grid_crs
    c, name = grid_crs(crs)
    a = c.area_of_use
    if a is None:
        raise ValueError(f"{name} has no area of use: say where the transponder is (--at LAT,LON)")
    east = a.east if a.east >= a.west else a.east + 360.0
    lon = (0.5 * (a.west + east) + 180.0) % 360.0 - 180.0
    return 0.5 * (a.south + a.north), lon
