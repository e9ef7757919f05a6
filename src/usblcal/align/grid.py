"""The survey's map grid and the true metres the estimators work in.

A map grid is not the world: its point scale factor k is not 1 (UTM 0.9996 to about
1.001, polar stereographic far more), and its north is not true north (the meridian
convergence). The fixes are true metres. So a survey whose positions are in a grid is
turned, for the fit, into a local tangent plane about the survey's centre: a transverse
Mercator projection on the grid's own ellipsoid, its central meridian and origin there, true
scale (k = 1) and true north at the centre (k - 1 is x^2 / 2R^2 at x east or west of it:
1.2e-8 at 1 km, 5e-8 at 2 km). Each grid position goes
there exactly (the grid's inverse, then the plane's forward), each grid heading turns by
the difference of the two convergences at its own point, and heights stay as they are.
The fit's transponder goes back into the grid the same way, its covariance through the
map's Jacobian (k times a rotation by the convergence there). docs/survey-table.md, "Grid
and true metres".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import pyproj
from pyproj.crs import ProjectedCRS
from pyproj.crs.coordinate_operation import TransverseMercatorConversion

from ..frames import attitude2C_nb, georeference, misalignment2C_bt, predict_fix
from ..geometry import circular_stats_deg
from ..read.pings import Pings
from ..read.survey import Survey

__all__ = ["SurveyGrid", "WORKED_IN", "grid_crs", "survey_centre"]

#: What the estimators work in when a survey's grid is known (result JSON ``grid.worked_in``).
WORKED_IN = "local tangent plane about the survey centre (transverse Mercator, k = 1 and true north there)"


def grid_crs(crs: int | str | pyproj.CRS) -> tuple[pyproj.CRS, str]:
    """(the projected CRS, its name as ``EPSG:code`` or its PROJ text) of an EPSG code, an
    ``EPSG:code`` or PROJ text, or a ``pyproj.CRS``; ValueError naming it when it is not a
    known projected CRS."""
    try:
        c = crs if isinstance(crs, pyproj.CRS) else (pyproj.CRS.from_epsg(crs) if isinstance(crs, int)
                                                     else pyproj.CRS.from_user_input(crs))
    except pyproj.exceptions.CRSError as exc:
        raise ValueError(f"{crs!r} is not a known CRS: {exc}") from None
    if not c.is_projected:
        raise ValueError(f"{crs!r} ({c.name}) is not a projected CRS: the survey's positions must be a map grid")
    code = c.to_epsg()
    return c, (f"EPSG:{code}" if code is not None else c.to_string())


def survey_centre(lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[float, float]:
    """(latitude, longitude) in degrees of the middle of a survey's positions: the mean
    latitude and the circular mean longitude in [-180, 180), so a survey across the
    antimeridian is centred on it, not on the Greenwich meridian."""
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if not ok.any():
        raise ValueError("no finite position to find the survey's centre from")
    lon0 = circular_stats_deg(lon[ok])[0]
    return float(np.mean(lat[ok])), float((lon0 + 180.0) % 360.0 - 180.0)


@dataclasses.dataclass(frozen=True, eq=False)
class SurveyGrid:
    """A survey's map grid (``crs``) and the local tangent plane about its centre.

    name: the grid as ``EPSG:code``; centre_lat_deg, centre_lon_deg: the plane's origin
    (WGS 84 or the grid's own datum, degrees); centre_grid: its (easting, northing) in the
    grid, m; scale_factor and convergence_deg: the grid's point scale factor and meridian
    convergence there (grid heading = true heading - convergence). Build it with
    :meth:`about`."""

    crs: pyproj.CRS
    name: str
    centre_lat_deg: float
    centre_lon_deg: float
    centre_grid: tuple[float, float]
    scale_factor: float
    convergence_deg: float

    @classmethod
    def about(cls, crs: int | str | pyproj.CRS, easting: np.ndarray, northing: np.ndarray) -> SurveyGrid:
        """The grid ``crs`` (see :func:`grid_crs`) about the middle of the survey's grid
        positions (easting, northing in m): the centre of their bounding box, which a grid
        has continuous even across the antimeridian. ValueError when they are not in it."""
        c, name = grid_crs(crs)
        e, n = np.asarray(easting, float), np.asarray(northing, float)
        ok = np.isfinite(e) & np.isfinite(n)
        if not ok.any():
            raise ValueError(f"{name}: no finite easting and northing to centre the survey on")
        e0 = 0.5 * (float(e[ok].min()) + float(e[ok].max()))
        n0 = 0.5 * (float(n[ok].min()) + float(n[ok].max()))
        inv = pyproj.Transformer.from_crs(c, c.geodetic_crs, always_xy=True)
        lon0, lat0 = (float(v) for v in inv.transform(e0, n0))
        lon_all, lat_all = inv.transform(e[ok], n[ok])
        if not (np.all(np.isfinite(lon_all)) and np.all(np.isfinite(lat_all)) and abs(lat0) <= 90.0):
            raise ValueError(f"{name}: the survey's eastings and northings are not in that projection "
                             f"(centre {e0:.1f}, {n0:.1f} has no latitude and longitude)")
        return cls.at(c, lat0, lon0)

    @classmethod
    def at(cls, crs: int | str | pyproj.CRS, lat_deg: float, lon_deg: float) -> SurveyGrid:
        """The grid ``crs`` with its local plane centred at latitude and longitude (degrees,
        on the grid's datum)."""
        c, name = grid_crs(crs)
        lat0, lon0 = float(lat_deg), float((float(lon_deg) + 180.0) % 360.0 - 180.0)
        if not abs(lat0) < 90.0:
            raise ValueError(f"the survey's centre latitude must lie inside (-90, 90) deg, not {lat_deg!r}")
        e0, n0 = (float(v) for v in pyproj.Transformer.from_crs(c.geodetic_crs, c, always_xy=True)
                  .transform(lon0, lat0))
        f = pyproj.Proj(c).get_factors(lon0, lat0)
        k = float(np.sqrt(f.meridional_scale * f.parallel_scale))
        if not (np.isfinite(e0) and np.isfinite(n0) and np.isfinite(k)):
            raise ValueError(f"{name}: latitude {lat0:.6f}, longitude {lon0:.6f} is outside the projection")
        return cls(c, name, lat0, lon0, (e0, n0), k, float(f.meridian_convergence))

    # ------------------------------------------------------------------ the plane
    @property
    def plane(self) -> pyproj.CRS:
        """The local tangent plane: transverse Mercator at the centre on the grid's datum, k = 1."""
        return self._cache("_plane", lambda: ProjectedCRS(
            conversion=TransverseMercatorConversion(self.centre_lat_deg, self.centre_lon_deg, 0.0, 0.0, 1.0),
            geodetic_crs=self.crs.geodetic_crs, name="usblcal local tangent plane"))

    def _cache(self, key: str, make):
        d = self.__dict__
        if key not in d:
            object.__setattr__(self, key, make())
        return d[key]

    def _transformer(self, to_plane: bool) -> pyproj.Transformer:
        key = "_to_plane" if to_plane else "_to_grid"
        a, b = (self.crs, self.plane) if to_plane else (self.plane, self.crs)
        return self._cache(key, lambda: pyproj.Transformer.from_crs(a, b, always_xy=True))

    def _convergence_difference(self, x: np.ndarray, y: np.ndarray, in_grid: bool) -> np.ndarray:
        """Grid convergence minus the plane's at points (x, y) of the grid (``in_grid``) or
        the plane, degrees: local heading = grid heading + this."""
        src = self.crs if in_grid else self.plane
        geo = self._cache("_geo_" + str(in_grid),
                          lambda: pyproj.Transformer.from_crs(src, src.geodetic_crs, always_xy=True))
        lon, lat = geo.transform(np.asarray(x, float), np.asarray(y, float))
        lon, lat = np.atleast_1d(np.asarray(lon, float)), np.atleast_1d(np.asarray(lat, float))
        if lon.size == 0:
            return np.zeros(0)
        g = self._cache("_proj_grid", lambda: pyproj.Proj(self.crs)).get_factors(lon, lat)
        p = self._cache("_proj_plane", lambda: pyproj.Proj(self.plane)).get_factors(lon, lat)
        return np.asarray(g.meridian_convergence, float) - np.asarray(p.meridian_convergence, float)

    def _move(self, p: np.ndarray, to_plane: bool) -> np.ndarray:
        p = np.array(p, dtype=float)
        one = p.ndim == 1
        q = np.atleast_2d(p).copy()
        if q.shape[1] < 2:
            raise ValueError("positions need an easting and a northing")
        x, y = self._transformer(to_plane).transform(q[:, 0], q[:, 1])
        q[:, 0], q[:, 1] = x, y
        if not np.all(np.isfinite(q[:, :2])):
            bad = int(np.flatnonzero(~np.isfinite(q[:, :2]).all(axis=1))[0])
            raise ValueError(f"{self.name}: position {bad} ({p.reshape(-1, p.shape[-1])[bad, 0]:.3f}, "
                             f"{p.reshape(-1, p.shape[-1])[bad, 1]:.3f}) cannot be projected")
        return q[0] if one else q

    def to_plane(self, p_grid: np.ndarray | Sequence[float]) -> np.ndarray:
        """Grid positions (E, N[, U], m; one or (N, 2|3)) in the local plane (true metres, U as given)."""
        return self._move(np.asarray(p_grid, float), True)

    def to_grid(self, p_plane: np.ndarray | Sequence[float]) -> np.ndarray:
        """Local-plane positions (x east, y north[, U], m) back in the grid."""
        return self._move(np.asarray(p_plane, float), False)

    def heading_to_plane(self, heading_deg: np.ndarray, p_grid: np.ndarray) -> np.ndarray:
        """Grid headings (deg, clockwise from grid north) at grid positions ``p_grid`` as
        headings clockwise from the plane's north, in [0, 360)."""
        p = np.atleast_2d(np.asarray(p_grid, float))
        return np.mod(np.asarray(heading_deg, float) + self._convergence_difference(p[:, 0], p[:, 1], True), 360.0)

    def heading_to_grid(self, heading_deg: np.ndarray, p_plane: np.ndarray) -> np.ndarray:
        """Headings clockwise from the plane's north at plane positions as grid headings."""
        p = np.atleast_2d(np.asarray(p_plane, float))
        return np.mod(np.asarray(heading_deg, float) - self._convergence_difference(p[:, 0], p[:, 1], False), 360.0)

    def jacobian(self, p_plane: np.ndarray | Sequence[float]) -> np.ndarray:
        """d(grid E, N)/d(plane x, y) at a plane position (2x2): k times a rotation."""
        p = np.asarray(p_plane, float)[:2]
        h = 1.0
        cols = [(self.to_grid(p + h * d) - self.to_grid(p - h * d)) / (2 * h) for d in np.eye(2)]
        return np.column_stack(cols)

    @staticmethod
    def covariance_to_grid(names: Sequence[str], cov: np.ndarray | None, J: np.ndarray,
                           suffix: str = "") -> np.ndarray | None:
        """A covariance over ``names`` with its ``transponder_e_m``/``transponder_n_m`` rows
        and columns (each name followed by ``suffix``, e.g. ``"[B1]"`` for one of several
        transponders) taken through the 2x2 Jacobian ``J`` (:meth:`jacobian`) into the grid;
        as given when it has not both (or is None)."""
        if cov is None:
            return None
        names = list(names)
        C = np.array(cov, dtype=float)
        e, n = f"transponder_e_m{suffix}", f"transponder_n_m{suffix}"
        if e not in names or n not in names or C.shape != (len(names),) * 2:
            return C
        A = np.eye(len(names))
        i = [names.index(e), names.index(n)]
        A[np.ix_(i, i)] = J
        return A @ C @ A.T

    @staticmethod
    def sigma_and_correlation(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(1-sigma, correlation matrix) of a covariance (a zero sigma gives zero correlations)."""
        C = np.asarray(cov, dtype=float)
        sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
        with np.errstate(divide="ignore", invalid="ignore"):
            corr = np.where(np.outer(sd, sd) > 0, C / np.outer(sd, sd), 0.0)
        return sd, corr

    # ------------------------------------------------------------------ surveys
    def survey_to_plane(self, survey: Survey) -> Survey:
        """``survey`` with its positions and headings in the local plane (a copy;
        ``meta["grid"]`` says so); everything else as it was, but fixes read from transponder
        positions (``fixes="position"``, the reader's ``meta["reading"]["fixes"]``): those
        positions are grid positions too, so each fix is formed again in the plane
        (:meth:`position_fixes_to_plane`)."""
        p = self.to_plane(survey.p_n)
        hd = self.heading_to_plane(survey.heading, survey.p_n)
        r_t = self.position_fixes_to_plane(survey, p, hd)
        return dataclasses.replace(survey, p_n=p, heading=hd, r_t=r_t, meta={**survey.meta, "grid": self.describe()})

    def position_fixes_to_plane(self, survey: Survey, p_plane: np.ndarray, heading_plane: np.ndarray) -> np.ndarray:
        """The fixes of ``survey`` for its antenna at ``p_plane`` with ``heading_plane`` (the
        plane's): those read from transponder positions in the grid (``fixes="position"``)
        are turned back into those positions with the reader's lever arm and alignment, taken
        to the plane and made fixes again there; other forms' fixes are returned as they are
        (they are not in the grid)."""
        info = ((survey.meta.get("reading") or {}).get("fixes") or {})
        if info.get("form") != "position":
            return survey.r_t
        lever = np.asarray(info.get("lever_arm_b", (0.0, 0.0, 0.0)), dtype=float)
        a = info.get("alignment_deg") or {}
        C_bt = misalignment2C_bt(float(a.get("alpha", 0.0)), float(a.get("beta", 0.0)), float(a.get("gamma", 0.0)))
        T_grid = georeference(survey.p_n, attitude2C_nb(survey.heading, survey.pitch, survey.roll), survey.r_t,
                              lever, C_bt)
        return predict_fix(self.to_plane(T_grid), p_plane, attitude2C_nb(heading_plane, survey.pitch, survey.roll),
                           lever, C_bt)

    def survey_to_grid(self, survey: Survey) -> Survey:
        """A survey whose positions and headings are in the local plane, in the grid (a copy)."""
        p = self.to_grid(survey.p_n)
        hd = self.heading_to_grid(survey.heading, survey.p_n)
        meta = {k: v for k, v in survey.meta.items() if k != "grid"}   # its fixes: as in the plane
        return dataclasses.replace(survey, p_n=p, heading=hd, meta=meta)

    def pings_to_plane(self, pings: Pings) -> Pings:
        """``pings`` with their antenna positions and headings (transmit and receive) in the
        local plane (a copy); travel times, pitch and roll as they were."""
        att_tx, att_rx = np.array(pings.attitude_tx, float), np.array(pings.attitude_rx, float)
        att_tx[:, 0] = self.heading_to_plane(att_tx[:, 0], pings.p_tx)
        att_rx[:, 0] = self.heading_to_plane(att_rx[:, 0], pings.p_rx)
        return dataclasses.replace(pings, p_tx=self.to_plane(pings.p_tx), p_rx=self.to_plane(pings.p_rx),
                                   attitude_tx=att_tx, attitude_rx=att_rx, meta={**pings.meta, "grid": self.describe()})

    def summary(self, what: str = "transponder") -> str:
        """One line for the console: the grid, its scale and convergence, what the fit worked
        in, and that ``what`` came back in the grid."""
        return (f"grid {self.name}: point scale factor {self.scale_factor:.6f}, convergence "
                f"{self.convergence_deg:+.4f} deg at the survey centre ({self.centre_lat_deg:.5f}, "
                f"{self.centre_lon_deg:.5f}); worked in the {WORKED_IN}: positioning in true metres, the "
                f"{what} back in {self.name}")

    def lines_note(self) -> str:
        """One line for the console under the per-line table: where its courses and d are."""
        return (f"courses and d are in the local plane: true metres, clockwise from true north at the survey "
                f"centre ({self.centre_lat_deg:.5f}, {self.centre_lon_deg:.5f}), not from {self.name}'s grid north")

    def describe(self) -> dict[str, Any]:
        """The result JSON's ``grid`` block (docs/json-result.md)."""
        return {"crs": self.name, "centre_lat_deg": self.centre_lat_deg, "centre_lon_deg": self.centre_lon_deg,
                "centre_grid_m": list(self.centre_grid), "scale_factor": self.scale_factor,
                "convergence_deg": self.convergence_deg, "worked_in": WORKED_IN}

    def __repr__(self) -> str:
        return (f"SurveyGrid({self.name}, centre {self.centre_lat_deg:.5f}, {self.centre_lon_deg:.5f}; "
                f"k {self.scale_factor:.6f}, convergence {self.convergence_deg:+.4f} deg)")
