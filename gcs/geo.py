"""Local metric frame centred on home.

Azimuthal equidistant projection (pyproj ``+proj=aeqd``) on the WGS 84
ellipsoid, centred on the home point.  Chosen over a tangent-plane ENU because
it is a 2D east/north frame (the planner's ground plane) whose distances from
home are exact geodesic distances, it is defined at every latitude and across
the antimeridian (longitudes are never differenced by hand), and pyproj inverts
it to well below a millimetre within 50 km of home.  Altitudes are separate:
metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyproj import CRS, Transformer


@dataclass(frozen=True)
class LocalFrame:
    """East/north metres around (lat0, lon0); ``always_xy`` order everywhere (lon, lat)."""

    lat0: float
    lon0: float
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        crs = CRS.from_proj4(f"+proj=aeqd +lat_0={self.lat0!r} +lon_0={self.lon0!r} "
                             "+x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs")
        object.__setattr__(self, "_fwd", Transformer.from_crs("EPSG:4326", crs, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(crs, "EPSG:4326", always_xy=True))

    def to_local(self, lon, lat):
        """(lon, lat) degrees → (east, north) metres; arrays or scalars."""
        e, n = self._fwd.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return e, n

    def to_geodetic(self, east, north):
        """(east, north) metres → (lon, lat) degrees, lon wrapped to [-180, 180]."""
        lon, lat = self._inv.transform(np.asarray(east, dtype=float), np.asarray(north, dtype=float))
        return lon, lat
