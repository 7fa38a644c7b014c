"""Where the swarm may fly: the launch zone around home and the flight boundary (``--boundary``).

* The **launch zone** holds every launch spot, its climb column and the level
  transit between a spot and its slot: the disc around home of radius
  :func:`launch_reach_m` plus the formation radius and a cube diagonal, joined
  (convex hull) to the same disc around the point of the area nearest home.
  A home outside the area thus has a corridor to it; the grids always span
  the zone, so the launch spots never fall off the grid.
* The **flight boundary** (``site.boundary``): ``"none"`` (default) restricts
  nothing beyond obstacles and no-fly zones; ``"area"`` keeps every point of
  every UAV's flight inside the area; a number M inside the area grown by M
  metres.  The launch zone is always part of the boundary (a UAV must reach
  its slot from its spot).  The head plans on cubes lying wholly inside the
  boundary shrunk by the formation radius, so every tail stays inside it;
  every flown segment of every UAV is then checked against it.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.ops import nearest_points

from .errors import SafetyError

_QUAD_SEGS = 16
_TOL_M = 1e-6


def launch_reach_m(formation, swarm_cfg) -> float:
    """Farthest (m) any launch spot may stand from home (the row's far end, or the given spots)."""
    if swarm_cfg.launch_spots_m is not None:
        return float(max(math.hypot(e, n) for e, n in swarm_cfg.launch_spots_m))
    d0 = swarm_cfg.launch_distance_m
    if d0 is None:
        d0 = _radius_m(formation) + swarm_cfg.launch_spacing_m
    return float(d0 + (formation.size - 1) * swarm_cfg.launch_spacing_m)


def launch_zone(area: BaseGeometry, reach_m: float) -> BaseGeometry:
    """Convex hull of the disc of ``reach_m`` around home (0, 0) and the same disc around the area's
    point nearest home (module docstring)."""
    home = Point(0.0, 0.0)
    near = nearest_points(area, home)[0] if not area.intersects(home) else home
    grown = reach_m / math.cos(math.pi / (4 * _QUAD_SEGS))   # circumscribes the true disc
    return shapely.convex_hull(shapely.union(home.buffer(grown, quad_segs=_QUAD_SEGS),
                                             near.buffer(grown, quad_segs=_QUAD_SEGS)))


def flight_boundary(area: BaseGeometry, mode, zone: BaseGeometry) -> BaseGeometry | None:
    """The boundary polygon for ``mode`` (``"none"``, ``"area"`` or metres), the launch zone included."""
    if mode == "none" or mode is None:
        return None
    base = area if mode == "area" else shapely.buffer(area, float(mode), quad_segs=_QUAD_SEGS)
    return shapely.union(base, zone)


def describe(mode) -> str:
    """``--boundary`` value in words, for messages."""
    if mode == "area":
        return "the area"
    return f"the area grown by {float(mode):g} m"


def check_inside(paths, boundary: BaseGeometry | None, names, mode) -> None:
    """Refuse a flight with a segment leaving ``boundary`` (every segment, vertical columns included)."""
    if boundary is None:
        return
    loose = shapely.buffer(boundary, _TOL_M)
    shapely.prepare(loose)
    for name, path in zip(names, paths):
        xy = np.asarray(path, dtype=float)[:, :2]
        for p, q in zip(xy[:-1], xy[1:]):
            seg = Point(*p) if np.allclose(p, q) else LineString([p, q])
            if loose.covers(seg):
                continue
            n = max(2, int(math.ceil(seg.length)) + 1)
            pts = shapely.points(p + np.linspace(0.0, 1.0, n)[:, None] * (q - p))
            by = float(shapely.distance(pts, boundary).max())
            raise SafetyError(f"{name}: the segment from east {p[0]:.1f}, north {p[1]:.1f} m to east "
                              f"{q[0]:.1f}, north {q[1]:.1f} m leaves the flight boundary "
                              f"(--boundary: {describe(mode)}, with the launch zone) by {by:.1f} m; "
                              "widen --boundary or move home")


def outside_share(paths, area: BaseGeometry) -> float:
    """Share (0–1) of the horizontal length of ``paths`` that lies outside ``area``."""
    total = outside = 0.0
    for path in paths:
        xy = np.asarray(path, dtype=float)[:, :2]
        keep = np.r_[True, np.any(np.abs(np.diff(xy, axis=0)) > 1e-9, axis=1)]
        xy = xy[keep]
        if len(xy) < 2:
            continue
        line = LineString(xy)
        total += line.length
        outside += shapely.difference(line, area).length
    return outside / total if total > 0 else 0.0


def plan_limits(site, cfg, formation):
    """(launch zone, flight boundary or None), local metres (gcs/boundary.py)."""
    reach = launch_reach_m(formation, cfg.swarm) + _radius_m(formation) + cfg.grid.cell_m * math.sqrt(2)
    zone = launch_zone(site.area, reach)
    return zone, flight_boundary(site.area, cfg.site.boundary, zone)


def boundary_notes(site, paths, fence) -> tuple[str, ...]:
    """With no flight boundary, a warning when more than 1 % of the flights lies outside the area."""
    share = outside_share(paths, site.area)
    if fence is not None or share <= 0.01:
        return ()
    return (f"{100 * share:.0f} % of the flown distance lies outside the area (--boundary none); "
            "--boundary area keeps every UAV inside it",)


def _radius_m(formation) -> float:
    return float(np.max(np.hypot(formation.offsets_m[:, 0], formation.offsets_m[:, 1])))
