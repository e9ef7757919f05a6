"""A box-in whose ping table is in a map grid: fitted in true metres, given back in the grid.

The travel times are true metres of water; a map grid's eastings and northings are not (its
point scale factor k is not 1, and its north is not true north). So the pings' antenna
positions and headings go to the local tangent plane about the survey
(:class:`usblcal.align.grid.SurveyGrid`), the box-in is fitted there, and each solved
transponder comes back in the grid, its covariance through the map's Jacobian at it (k
times a rotation by the convergence). Heights, travel times, the sound-speed scale, the
biases and the lever arm are not in the grid and stay as fitted. docs/box-in.md, "In a map
grid".
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .._check import triple
from .._types import Progress, Vector
from ..read.pings import Pings
from ..read.svp import SoundSpeedProfile

__all__ = ["fit_in_grid", "fit_geodetic", "HEIGHTS_AS_GIVEN"]

#: What the box-in takes a ping table's heights for (result JSON ``projection.heights``).
HEIGHTS_AS_GIVEN = "height_tx as the table gives it (ellipsoidal or above MSL: the transponder's height is the same)"


def fit_geodetic(est: Any, pings: Pings, crs: int | str | None, svp: SoundSpeedProfile | None,
                 lever_arm_b: Vector, surface_height: float, progress: Progress | None) -> Any:
    """Fit ``est`` to ``pings`` whose positions are latitude and longitude (WGS 84,
    ``pings.latlon_tx``): projected into the grid ``crs`` when given, else into a local
    transverse Mercator (k = 1, false origin 0) at the data's centre (mean latitude, circular
    mean longitude); true headings turned into that grid. Then fitted as :func:`fit_in_grid`;
    each transponder also comes out in latitude and longitude, and ``est.result_.projection``
    says how the positions were projected. ``est.initial_n`` is read in that grid."""
    from ..align.grid import SurveyGrid, grid_crs, survey_centre
    from ..align.project import ProjectionSpec, Projector, make_projector
    assert pings.latlon_tx is not None
    ll_rx = pings.latlon_tx if pings.latlon_rx is None else pings.latlon_rx
    ll = np.vstack([pings.latlon_tx, ll_rx])
    lat0, lon0 = survey_centre(ll[:, 0], ll[:, 1])
    if crs is not None:
        c, name = grid_crs(crs)
        proj, kind, grid = Projector(c, f"{name} {c.name}"), "epsg", None
    else:
        proj = make_projector(ProjectionSpec("local-tm", origin=(lat0, lon0)), ll[:, 0], ll[:, 1])
        kind = "local-tm"
        grid = SurveyGrid.at(proj.crs, lat0, lon0)
    moved: dict[str, Any] = {}
    for end, latlon, p, att in (("tx", pings.latlon_tx, pings.p_tx, pings.attitude_tx),
                                ("rx", ll_rx, pings.p_rx, pings.attitude_rx)):
        e, n = proj.forward(latlon[:, 0], latlon[:, 1])
        a = np.array(att, dtype=float)
        if pings.meta.get("attitude_given", True):
            a[:, 0] = proj.grid_heading(a[:, 0], latlon[:, 0], latlon[:, 1])
        moved[f"p_{end}"] = np.column_stack([e, n, p[:, 2]])
        moved[f"attitude_{end}"] = a
    projection = {"from": "latitude and longitude, WGS 84", "kind": kind, "crs": proj.description,
                  "centre_lat_deg": lat0, "centre_lon_deg": lon0, "heights": HEIGHTS_AS_GIVEN}
    flat = replace(pings, **moved, latlon_tx=None, latlon_rx=None, meta={**pings.meta, "projection": projection})
    fit_in_grid(est, flat, proj.crs, svp, lever_arm_b, surface_height, progress, grid=grid)
    r = est.result_
    fixes = []
    for t in r.transponders:
        lat, lon = proj.inverse(np.array([t.transponder_n[0]]), np.array([t.transponder_n[1]]))
        fixes.append(replace(t, latitude_deg=float(lat[0]), longitude_deg=float((lon[0] + 180.0) % 360.0 - 180.0)))
    est.result_ = replace(r, transponders=fixes, projection=projection)
    return est


def fit_in_grid(est: Any, pings: Pings, crs: Any, svp: SoundSpeedProfile | None, lever_arm_b: Vector,
                surface_height: float, progress: Progress | None, *, grid: Any = None) -> Any:
    """Fit ``est`` (a :class:`~usblcal.estimate.boxin.BoxIn`) to ``pings`` whose positions
    are in the grid ``crs`` (EPSG code or ``EPSG:code``): in the local plane about the
    pings' antenna positions, the transponders back in the grid (``est.result_.grid`` the
    grid's description). ``est.initial_n`` is read as grid positions. ``grid``: the
    :class:`~usblcal.align.grid.SurveyGrid` to use (default: ``crs`` about the pings). (``est``
    is typed ``Any``: this module is imported by ``boxin``, not the other way round.)"""
    from ..align.grid import SurveyGrid  # here: a box-in without a grid imports no pyproj
    if grid is None:
        p = np.vstack([pings.p_tx, pings.p_rx])
        grid = SurveyGrid.about(crs, p[:, 0], p[:, 1])
    initial = est.initial_n
    est.initial_n = {k: triple(grid.to_plane(v)) for k, v in initial.items()}
    try:
        est.fit(grid.pings_to_plane(pings), svp, lever_arm_b, surface_height, progress)
    finally:
        est.initial_n = initial
    r = est.result_
    names = list(r.correlation_names)
    cov: np.ndarray | None = None if est.covariance_ is None else np.array(est.covariance_, dtype=float)
    one = len(r.transponders) == 1
    params = dict(r.parameters)
    fixes_grid = []
    for t in r.transponders:
        sfx = "" if one else f"[{t.id}]"
        J = grid.jacobian(t.transponder_n)
        cov = grid.covariance_to_grid(names, cov, J, suffix=sfx)
        T = triple(grid.to_grid(t.transponder_n))
        for axis, v in zip("en", T[:2]):
            if f"transponder_{axis}_m{sfx}" in params:
                params[f"transponder_{axis}_m{sfx}"] = v
        fixes_grid.append((t, sfx, T))
    sigma = dict(r.sigma)
    corr = r.correlation
    if cov is not None and cov.shape == (len(names), len(names)):
        sd, corr = grid.sigma_and_correlation(cov)
        sigma.update({n: float(v) for n, v in zip(names, sd) if n in sigma})
    fixes = [replace(t, transponder_n=T, sigma_n_m=triple([float(sigma.get(f"transponder_{a}_m{sfx}", s))
                                                           for a, s in zip("enu", t.sigma_n_m)]))
             for t, sfx, T in fixes_grid]
    est.result_ = replace(r, transponders=fixes, parameters=params, sigma=sigma, correlation=corr,
                          grid=grid.describe())
    if cov is not None:
        est.covariance_ = cov
    est.sigma_ = sigma
    est.transponders_n_ = {f.id: f.transponder_n for f in fixes}
    est.grid_ = grid
    return est
