"""Local metric frame centred on home.

Azimuthal equidistant projection (pyproj ``+proj=aeqd``) on the WGS 84
ellipsoid, centred on the home point.  Chosen over a tangent-plane ENU because
it is a 2D east/north frame (the planner's ground plane) whose distances from
home are exact geodesic distances, it is defined at every latitude and across
the antimeridian (longitudes are never differenced by hand), and pyproj inverts
it to well below a millimetre within 50 km of home (measured worst round-trip
error ≈ 1e-8 m, see tests/test_geo.py).  Altitudes are separate: metres above
home (MAV_FRAME_GLOBAL_RELATIVE_ALT).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from ._proj import from_pipeline

#: radius (m) within which the frame is promised to round-trip to < 1 mm (tests/test_geo.py)
ROUND_TRIP_RADIUS_M = 50_000.0


def wrap_lon(lon):
    """Longitude(s) in degrees wrapped into [-180, 180] (PROJ may return 180 + 1e-12 at the antimeridian)."""
    lon = np.asarray(lon, dtype=float)
    out = np.where((lon < -180.0) | (lon > 180.0), (lon + 180.0) % 360.0 - 180.0, lon)
    return out if out.ndim else float(out)


def aeqd_proj4(lat0: float, lon0: float) -> str:
    """The frame's CRS as a PROJ string: azimuthal equidistant on WGS 84 centred on (lat0, lon0)."""
    return f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"


def frame_pipelines(lat0: float, lon0: float) -> tuple[str, str]:
    """(forward, inverse) PROJ pipelines between EPSG:4326 (lon, lat order) and the frame.

    They are the operations ``Transformer.from_crs("EPSG:4326", aeqd_proj4(...), always_xy=True)``
    and its reverse resolve to (no datum shift: both are WGS 84), written out so that building a
    frame needs no search of PROJ's database (0.01 s each); ``tests/test_geo.py`` checks that both
    give bit-identical coordinates."""
    aeqd = f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +x_0=0 +y_0=0 +ellps=WGS84"
    return (f"+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step {aeqd}",
            f"+proj=pipeline +step +inv {aeqd} +step +proj=unitconvert +xy_in=rad +xy_out=deg")


@dataclass(frozen=True)
class LocalFrame:
    """East/north metres around (lat0, lon0); ``always_xy`` order everywhere (lon, lat)."""

    lat0: float
    lon0: float
    _fwd: object = field(init=False, repr=False, compare=False)     # gcs._proj.from_pipeline's transformers
    _inv: object = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat0, lon0 = float(self.lat0), float(self.lon0)   # numpy scalars would repr as np.float64(..)
        if not (math.isfinite(lat0) and math.isfinite(lon0) and -90 <= lat0 <= 90 and -180 <= lon0 <= 180):
            raise ValueError(f"LocalFrame centre lat={lat0!r}, lon={lon0!r} is not a valid WGS 84 position")
        object.__setattr__(self, "lat0", lat0)
        object.__setattr__(self, "lon0", lon0)
        fwd, inv = frame_pipelines(lat0, lon0)
        object.__setattr__(self, "_fwd", from_pipeline(fwd))
        object.__setattr__(self, "_inv", from_pipeline(inv))

    def to_local(self, lon, lat):
        """(lon, lat) degrees → (east, north) metres; arrays or scalars."""
        e, n = self._fwd.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return e, n

    def to_geodetic(self, east, north):
        """(east, north) metres → (lon, lat) degrees, lon wrapped to [-180, 180]."""
        lon, lat = self._inv.transform(np.asarray(east, dtype=float), np.asarray(north, dtype=float))
        return wrap_lon(lon), lat

    def lonlat_to_local(self, lonlat: np.ndarray) -> np.ndarray:
        """(N, 2) array of (lon, lat) degrees → (N, 2) array of (east, north) metres, one pyproj call."""
        lonlat = np.asarray(lonlat, dtype=float).reshape(-1, 2)
        e, n = self._fwd.transform(lonlat[:, 0], lonlat[:, 1])
        return np.column_stack([e, n])

    def local_to_lonlat(self, en: np.ndarray) -> np.ndarray:
        """(N, 2) array of (east, north) metres → (N, 2) array of (lon, lat) degrees."""
        en = np.asarray(en, dtype=float).reshape(-1, 2)
        lon, lat = self._inv.transform(en[:, 0], en[:, 1])
        return np.column_stack([wrap_lon(lon), lat])

    def geometry_to_local(self, geom):
        """Shapely geometry (or array of them) in lon/lat degrees → the same shapes in local metres.

        All coordinates go through pyproj in one vectorised call (``shapely.transform``).
        """
        return shapely.transform(geom, self.lonlat_to_local)

    def geometry_to_geodetic(self, geom):
        """Shapely geometry (or array of them) in local metres → lon/lat degrees (lon in [-180, 180])."""
        return shapely.transform(geom, self.local_to_lonlat)


def uniform_points(region: BaseGeometry, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points drawn independently and uniformly in ``region`` (local metres), shape (n, 2).

    This is a Poisson point process conditioned on its count n (the paper's GU
    model, Section IV): rejection sampling in the bounding box, vectorised in
    batches; the result depends only on ``region``, ``n`` and the state of ``rng``.
    """
    if n < 0:
        raise ValueError(f"n = {n} must be >= 0")
    if n == 0:
        return np.empty((0, 2))
    if region.is_empty or region.area <= 0:
        raise ValueError("cannot draw points in a region of zero area")
    minx, miny, maxx, maxy = region.bounds
    fill = region.area / max((maxx - minx) * (maxy - miny), 1e-300)
    shapely.prepare(region)  # in place: a cache for the many contains_xy tests
    kept: list[np.ndarray] = []
    have = 0
    for _ in range(10_000):
        k = int(math.ceil((n - have) / max(fill, 1e-4) * 1.25)) + 16
        xy = rng.uniform((minx, miny), (maxx, maxy), size=(k, 2))
        xy = xy[shapely.contains_xy(region, xy[:, 0], xy[:, 1])]
        kept.append(xy)
        have += len(xy)
        if have >= n:
            break
    else:  # pragma: no cover - needs a region filling < 1e-4 of its box, 10 000 times unlucky
        raise ValueError("could not draw enough points in the region")
    return np.concatenate(kept)[:n]
