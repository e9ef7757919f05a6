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

__all__ = ["fit_in_grid"]


def fit_in_grid(est: Any, pings: Pings, crs: int | str, svp: SoundSpeedProfile | None, lever_arm_b: Vector,
                surface_height: float, progress: Progress | None) -> Any:
    """Fit ``est`` (a :class:`~usblcal.estimate.boxin.BoxIn`) to ``pings`` whose positions
    are in the grid ``crs`` (EPSG code or ``EPSG:code``): in the local plane about the
    pings' antenna positions, the transponders back in the grid (``est.result_.grid`` the
    grid's description). ``est.initial_n`` is read as grid positions. (``est`` is typed
    ``Any``: this module is imported by ``boxin``, not the other way round.)"""
    from ..align.grid import SurveyGrid  # here: a box-in without a grid imports no pyproj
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
