"""Each UAV's geofence and rally point, and the check that its flight keeps clear of them.

ArduPilot (``AC_PolyFence_loader``, MAV_MISSION_TYPE_FENCE) holds inclusion and exclusion
polygons (``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*``, param1 = the polygon's vertex count) and a
ceiling (the ``FENCE_ALT_MAX`` parameter); it stops or turns back ``FENCE_MARGIN`` (default
2 m) short of a fence.  Each UAV gets:

* an **inclusion polygon**: the convex hull of its whole flight (launch spot, climb, cruise,
  return, landing) grown by ``fence.margin_m`` (default 10 m, at least 5 m — more than
  FENCE_MARGIN, so a vehicle that tracks its mission never reaches the point where the fence
  acts).  The hull is grown with round joins of few chords; since a chord cuts its corner, the
  hull-to-edge distance is measured and the growth raised until it is at least the margin;
* one **exclusion polygon** per no-fly zone polygon (its outer ring: holes are closed, which
  only enlarges the zone);
* the **ceiling** ``fence.ceiling_m`` (default ``grid.alt_max_m + margin_m``);
* one **rally point** at its own launch spot, at its own cruise level in whole metres (ArduPilot
  stores rally altitudes truncated to metres), so an RTL to the rally point keeps the stacking.

:func:`check_fence` proves on the planner's side that every leg stays inside the inclusion
polygon, outside every exclusion and under the ceiling by the margin; ``gcs review`` checks the
same again on the written files (``geofence``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Point, Polygon
from shapely.geometry.polygon import orient

from .config import FenceConfig, GridConfig
from .errors import SafetyError
from .geo import LocalFrame
from .mission.items import Mission, MissionItem, numbered
from .mission.qgc_plan import fence_polygon, rally_point
from .site import Site

#: round joins of at most 22.5° chords (few vertices); the growth is then measured and corrected
_QUAD_SEGS = 4
#: extra growth (m) for lat/lon quantisation (1e-7°, ~1 cm) and straight edges in lat/lon vs local metres
_SLACK_M = 0.5
#: ArduPilot stores a polygon's vertex count in a uint8
MAX_VERTICES = 255


@dataclass(frozen=True)
class Fence:
    """One UAV's geofence and rally points, local metres (east, north) from home."""

    inclusion_m: np.ndarray                 # (V, 2) vertices of the inclusion polygon, ring not closed
    exclusions_m: tuple[np.ndarray, ...]    # (V_k, 2) per no-fly polygon
    ceiling_m: float                        # altitude ceiling above home (m)
    margin_m: float                         # planned distance kept from every fence (m)
    rally_m: np.ndarray                     # (R, 3) east, north, alt above home (m)


def _ring(poly: Polygon) -> np.ndarray:
    xy = np.asarray(poly.exterior.coords, dtype=float)[:-1]
    xy.setflags(write=False)
    return xy


def _polygons(geom) -> list[Polygon]:
    if geom is None or geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def exclusion_rings(site: Site) -> tuple[np.ndarray, ...]:
    """Outer ring (V, 2) of every no-fly polygon; a ring above MAX_VERTICES becomes its convex hull."""
    out = []
    for z in site.nofly:
        for poly in _polygons(z.footprint):
            ring = _ring(Polygon(poly.exterior))
            if len(ring) > MAX_VERTICES:
                ring = _ring(poly.convex_hull)
            if len(ring) > MAX_VERTICES:
                raise SafetyError(f"no-fly feature {z.index}: its convex hull has {len(ring)} vertices, more than "
                                  f"the {MAX_VERTICES} an ArduPilot fence polygon holds; simplify the zone")
            out.append(ring)
    return tuple(out)


def default_ceiling_m(fence_cfg: FenceConfig, grid_cfg: GridConfig) -> float:
    """The altitude ceiling (m above home): ``fence.ceiling_m`` or the band's top plus the margin."""
    return fence_cfg.ceiling_m if fence_cfg.ceiling_m is not None else grid_cfg.alt_max_m + fence_cfg.margin_m


def build_fence(path_m: np.ndarray, spot_m, level_m: float, exclusions: tuple[np.ndarray, ...],
                fence_cfg: FenceConfig, grid_cfg: GridConfig) -> Fence:
    """The fence of one UAV whose whole flight is ``path_m`` (P, 3), launched from ``spot_m`` (module doc)."""
    p = np.asarray(path_m, dtype=float)
    pts = np.vstack([p[:, :2], np.asarray(spot_m, dtype=float).reshape(1, 2)])
    hull = MultiPoint([tuple(q) for q in pts]).convex_hull
    want = fence_cfg.margin_m + _SLACK_M
    grow = want
    for _ in range(8):          # GEOS's chords cut the corners: grow until the measured distance is kept
        inclusion = shapely.buffer(hull, grow, quad_segs=_QUAD_SEGS)
        short = want - float(shapely.distance(hull, inclusion.exterior))
        if short <= 0:
            break
        grow += short + 0.01
    ring = _ring(orient(inclusion, 1.0))
    rally = np.array([[float(spot_m[0]), float(spot_m[1]), float(math.trunc(level_m))]])
    rally.setflags(write=False)
    return Fence(ring, exclusions, float(default_ceiling_m(fence_cfg, grid_cfg)), fence_cfg.margin_m, rally)


@dataclass(frozen=True)
class FenceClearance:
    """Least distances (m) of a flight to its fences: inside the inclusion, to any exclusion, below the ceiling."""

    inclusion_m: float
    exclusion_m: float
    ceiling_m: float

    @property
    def least_m(self) -> float:
        return min(self.inclusion_m, self.exclusion_m, self.ceiling_m)


def fence_clearance(path_m: np.ndarray, fence: Fence) -> FenceClearance:
    """How far the polyline ``path_m`` (P, 3) stays inside the inclusion polygon, outside every exclusion
    and below the ceiling (m; negative inside a fence it must not enter, -inf outside the inclusion)."""
    p = np.asarray(path_m, dtype=float)
    track = LineString(p[:, :2]) if len(p) > 1 and np.ptp(p[:, :2], axis=0).any() else Point(p[0, :2])
    inc = Polygon(fence.inclusion_m)
    inside = float(shapely.distance(track, inc.exterior)) if inc.contains(track) else -math.inf
    excl = math.inf
    for ring in fence.exclusions_m:
        zone = Polygon(ring)
        excl = min(excl, -1.0 if zone.intersects(track) else float(shapely.distance(track, zone)))
    return FenceClearance(inside, excl, float(fence.ceiling_m - p[:, 2].max()))


def check_fence(path_m: np.ndarray, fence: Fence, uav: str) -> FenceClearance:
    """SafetyError unless every leg of ``path_m`` keeps ``fence.margin_m`` from every fence and the ceiling."""
    c = fence_clearance(path_m, fence)
    need = fence.margin_m - 1e-6
    if c.inclusion_m < need:
        how = "leaves" if c.inclusion_m == -math.inf else f"comes {c.inclusion_m:.1f} m from the edge of"
        raise SafetyError(f"{uav}: its flight {how} its inclusion fence, less than fence.margin_m = "
                          f"{fence.margin_m:g} m")
    if c.exclusion_m < need:
        how = "enters" if c.exclusion_m < 0 else f"comes {c.exclusion_m:.1f} m from"
        raise SafetyError(f"{uav}: its flight {how} a no-fly exclusion fence, inside fence.margin_m = "
                          f"{fence.margin_m:g} m: raise grid.clearance_m to at least the margin or lower "
                          "fence.margin_m")
    if c.ceiling_m < need:
        raise SafetyError(f"{uav}: its flight climbs to {fence.ceiling_m - c.ceiling_m:g} m, within "
                          f"fence.margin_m = {fence.margin_m:g} m of the fence ceiling {fence.ceiling_m:g} m: raise "
                          "fence.ceiling_m or lower grid.alt_max_m")
    return c


def _latlon(frame: LocalFrame, xy: np.ndarray) -> list[tuple[float, float]]:
    lon, lat = frame.to_geodetic(xy[:, 0], xy[:, 1])
    return [(float(a), float(o)) for a, o in zip(np.atleast_1d(lat), np.atleast_1d(lon))]


def fence_items(fence: Fence, frame: LocalFrame) -> tuple[tuple[MissionItem, ...], tuple[MissionItem, ...]]:
    """(fence items, rally items) of ``fence``: the inclusion polygon, then each exclusion; seq 0.. each."""
    fitems = list(fence_polygon(_latlon(frame, fence.inclusion_m), inclusion=True))
    for ring in fence.exclusions_m:
        fitems += fence_polygon(_latlon(frame, ring), inclusion=False)
    rally = [rally_point(lat, lon, float(r[2])) for (lat, lon), r in zip(_latlon(frame, fence.rally_m[:, :2]),
                                                                         fence.rally_m)]
    return numbered(fitems, 0), numbered(rally, 0)


def with_fence(mission: Mission, fence: Fence, frame: LocalFrame) -> Mission:
    """``mission`` carrying ``fence``'s fence and rally items."""
    fitems, rally = fence_items(fence, frame)
    return dataclasses.replace(mission, fence=fitems, rally=rally)


__all__ = ["fence_items", "with_fence", "Fence", "FenceClearance", "MAX_VERTICES", "build_fence", "check_fence", "default_ceiling_m",
           "exclusion_rings", "fence_clearance"]
