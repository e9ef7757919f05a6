"""Projecting latitude/longitude into the survey grid, and true heading into grid heading.

Three choices: an EPSG code (e.g. 3826, TWD97 / TM2 zone 121 of the Chen 2013 trial), the UTM zone
of the survey's mean position (WGS 84), or a local transverse Mercator centred at a site
(scale 1, false origin 0). GNSS latitude/longitude are taken as WGS 84 (EPSG:4326).

Meridian convergence: pyproj's ``meridian_convergence`` is the angle from true north to
grid north, positive when grid north lies clockwise of true north. At the site of the Chen 2013 trial
(22.5 N, 120 E, west of TM2's 121 E central meridian) pyproj gives -0.383 deg: true north
points 0.383 deg clockwise of grid north, so ``grid heading = true heading - convergence``
(checked against projected meridians in tests/test_ingest_align.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyproj

__all__ = ["ProjectionSpec", "Projector", "make_projector", "utm_epsg"]


@dataclass
class ProjectionSpec:
    """kind: ``"epsg"`` (with ``epsg``), ``"utm"`` (automatic zone) or ``"local-tm"``
    (transverse Mercator at ``origin`` = (lat, lon), default the mean GNSS position, its
    longitude a circular mean)."""

    kind: str = "utm"
    epsg: int | None = None
    origin: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("epsg", "utm", "local-tm"):
            raise ValueError(f"projection kind must be 'epsg', 'utm' or 'local-tm', not {self.kind!r}")
        if self.kind == "epsg" and self.epsg is None:
            raise ValueError("projection kind 'epsg' needs an EPSG code")


def utm_epsg(lat: float, lon: float) -> int:
    """EPSG code of the WGS 84 UTM zone of (lat, lon)."""
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    return (32600 if lat >= 0 else 32700) + zone


class Projector:
    """WGS 84 latitude/longitude <-> grid, and meridian convergence."""

    def __init__(self, crs: pyproj.CRS, description: str):
        self.crs = crs
        self.description = description
        self._fwd = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        self._inv = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        self._proj = pyproj.Proj(crs)

    def forward(self, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(easting, northing) in m of the grid from latitude and longitude in degrees (WGS 84)."""
        e, n = self._fwd.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(e, float), np.asarray(n, float)

    def inverse(self, easting: np.ndarray, northing: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(latitude, longitude) in degrees (WGS 84) of grid easting and northing in m."""
        lon, lat = self._inv.transform(np.asarray(easting, float), np.asarray(northing, float))
        return np.asarray(lat, float), np.asarray(lon, float)

    def convergence(self, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        """pyproj meridian convergence (degrees): grid heading = true heading - this."""
        lon, lat = np.asarray(lon, float), np.asarray(lat, float)
        if lat.size == 0:          # pyproj refuses empty arrays ("must be same size")
            return np.zeros(lat.shape)
        f = self._proj.get_factors(lon, lat)
        return np.asarray(f.meridian_convergence, float)

    def grid_heading(self, true_heading: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        """Heading clockwise from grid north in [0, 360) deg, from one clockwise from true north
        (deg) at latitude and longitude in degrees: the true heading minus the convergence."""
        return np.mod(np.asarray(true_heading, float) - self.convergence(lat, lon), 360.0)


def make_projector(spec: ProjectionSpec, lat: np.ndarray, lon: np.ndarray) -> Projector:
    """The projector for ``spec``; ``lat``/``lon`` (the survey's GNSS positions) pick the UTM
    zone or the local origin: their mean latitude and circular mean longitude
    (:func:`usblcal.align.grid.survey_centre`), so a survey across the antimeridian is
    centred on it."""
    from .grid import survey_centre
    if spec.kind == "epsg":
        assert spec.epsg is not None  # ProjectionSpec refuses kind 'epsg' without a code
        try:
            crs = pyproj.CRS.from_epsg(int(spec.epsg))
        except pyproj.exceptions.CRSError as exc:
            raise ValueError(f"EPSG:{spec.epsg} is not a known CRS: {exc}") from None
        if not crs.is_projected:
            raise ValueError(f"EPSG:{spec.epsg} ({crs.name}) is not a projected CRS")
        return Projector(crs, f"EPSG:{spec.epsg} {crs.name}")
    lat0, lon0 = survey_centre(lat, lon) if spec.origin is None or spec.kind == "utm" else spec.origin
    if spec.kind == "utm":
        code = utm_epsg(lat0, lon0)
        crs = pyproj.CRS.from_epsg(code)
        return Projector(crs, f"EPSG:{code} {crs.name} (automatic UTM)")
    crs = pyproj.CRS.from_proj4(f"+proj=tmerc +lat_0={lat0:.9f} +lon_0={lon0:.9f} +k=1 +x_0=0 +y_0=0 "
                                f"+ellps=WGS84 +units=m +no_defs")
    return Projector(crs, f"local transverse Mercator at {lat0:.6f}, {lon0:.6f} (WGS 84, k=1)")
