"""Conservative repair of invalid obstacle and no-fly footprints (real building data comes broken).

A self-intersecting ring has no single meaning: GEOS's ``make_valid`` reads it
one way, the even-odd rule another, the non-zero winding rule a third.  For
something to be *flown around*, the safe reading is their union: the repaired
footprint contains every point that any of these readings encloses.  It is the
union of

* the polygonal parts of ``shapely.make_valid`` (GEOS's reading), and
* every bounded face of the noded arrangement of all the polygon's rings
  (``polygonize`` of their noded union): any point enclosed by some reading of
  the rings lies in such a face, so holes of an invalid polygon are filled too;

and, should GEOS fail to node the rings, their convex hull, which contains
every face.  The area is never repaired (a larger area is not "safer").
"""

from __future__ import annotations

import shapely
from shapely.errors import GEOSException
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

_POLYGONAL = ("Polygon", "MultiPolygon")


def conservative_repair(part: Polygon) -> BaseGeometry | None:
    """A valid (Multi)Polygon containing every point any reading of ``part``'s rings encloses; None if none.

    None means the rings enclose no area at all (e.g. every corner on one line).
    """
    pieces = [g for g in shapely.get_parts(shapely.make_valid(part)) if g.geom_type in _POLYGONAL]
    try:
        noded = shapely.union_all(shapely.get_parts(part.boundary))
        faces = list(shapely.get_parts(shapely.polygonize(shapely.get_parts(noded))))
        fixed = shapely.union_all(pieces + faces)
    except GEOSException:   # pragma: no cover - GEOS noding failure: the hull contains every face
        fixed = shapely.convex_hull(part)
    if fixed.geom_type == "GeometryCollection":
        fixed = shapely.union_all([g for g in shapely.get_parts(fixed) if g.geom_type in _POLYGONAL])
    if not fixed.is_valid:  # pragma: no cover - a union of valid faces is valid; belt and braces
        fixed = shapely.convex_hull(fixed)
    if fixed.is_empty or fixed.area <= 0 or fixed.geom_type not in _POLYGONAL:
        return None
    return fixed
