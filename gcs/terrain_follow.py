"""``--alt-frame terrain``: the flights as the autopilot flies them, rechecked before they are written.

With MAV_FRAME_GLOBAL_TERRAIN_ALT the autopilot holds a height above the ground *along* each leg
(ArduPilot's waypoint controller interpolates the target height above terrain between the leg's
two items and adds the terrain under the vehicle), so a leg is not the straight line the planner
checked: it rises over a ridge and sinks into a valley.  Over curved ground two stacked UAVs'
legs may then converge or cross, and a leg may cut an obstacle's clearance.  This module

* samples every UAV's flown curve, ``z(t) = g(x(t)) + h_p + t (h_q − h_p)`` (g the DEM's ground,
  h the written heights), every ≤ ``step_m`` of each leg, climb and descent included;
* bounds the gap between the curve and the polyline through its samples by the largest
  midpoint gap (the samples include every crossing of the DEM's pixel-centre lines, so the
  ground between two samples is one bilinear piece, a quadratic along the leg);
* refuses a leg below the clearance above ground or within the clearance of an obstacle
  prism, and a pair of UAVs whose flown curves come closer than the minimum separation: the
  least polyline distance (exact, segment to segment) less both curves' chord bounds.

The check assumes the autopilot's terrain data are the DEM; any difference between them
(e.g. SRTM tiles on the vehicle) moves the flown heights by as much (docs/site-input.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from .errors import SafetyError

STEP_M = 2.0     # sampling step along each flown leg (m)


@dataclass(frozen=True)
class FollowedFlight:
    """One UAV's whole flight as flown in the terrain frame (east, north, up above home's ground)."""

    points_m: np.ndarray     # (N, 3) samples: spot on the ground → climb → legs → descent → spot
    agl_m: np.ndarray        # (N,) height above the ground below each sample
    chord_m: float           # bound on the gap between the flown curve and the sampled polyline
    airborne: slice          # the samples from the top of the climb to the top of the descent


def followed_flight(site, spot_m, written: np.ndarray, at_spot, step_m: float = STEP_M) -> FollowedFlight:
    """Sample the terrain-frame flight of a UAV launched at ``spot_m`` whose nav items are ``written``
    ((N, 3): east, north, height above the ground below) and who climbs to / descends from ``at_spot``."""
    e0, n0 = (float(v) for v in spot_m)
    verts = np.vstack([[e0, n0, 0.0], [e0, n0, at_spot[0]], np.asarray(written, dtype=float),
                       [e0, n0, at_spot[1]], [e0, n0, 0.0]])
    xy, agl, mid_xy, mid_agl, first = [verts[:1, :2]], [verts[:1, 2]], [], [], 0
    t = site.terrain
    for k, (p, q) in enumerate(zip(verts[:-1], verts[1:])):
        tt = t.line_params(p, q, step_m)
        ts, tm = tt[1:], 0.5 * (tt[:-1] + tt[1:])
        xy.append(p[:2] + ts[:, None] * (q[:2] - p[:2]))
        agl.append(p[2] + ts * (q[2] - p[2]))
        mid_xy.append(p[:2] + tm[:, None] * (q[:2] - p[:2]))
        mid_agl.append(p[2] + tm * (q[2] - p[2]))
        if k == 0:
            first = len(ts)
        last_leg = len(ts)
    xy, agl = np.vstack(xy), np.concatenate(agl)
    mid_xy, mid_agl = np.vstack(mid_xy), np.concatenate(mid_agl)
    ground = t.ground_m(np.concatenate([xy[:, 0], mid_xy[:, 0]]), np.concatenate([xy[:, 1], mid_xy[:, 1]]))
    z, z_mid = ground[:len(xy)] + agl, ground[len(xy):] + mid_agl
    chord = float(np.abs(z_mid - 0.5 * (z[:-1] + z[1:])).max()) if len(z) > 1 else 0.0
    last = len(xy) - 1 - last_leg
    pts = np.column_stack([xy, z])
    pts.setflags(write=False)
    return FollowedFlight(pts, agl, chord, slice(first, last + 1))


def check_clearance(site, flight: FollowedFlight, clearance_m: float, uav: str) -> None:
    """Refuse a flight whose airborne part comes below the clearance above the ground or within the
    clearance of an obstacle prism (its footprint up to its top, standing on its own ground)."""
    agl = flight.agl_m[flight.airborne]
    pts = flight.points_m[flight.airborne]
    low = int(np.argmin(agl))
    if agl[low] < clearance_m - 1e-6:
        raise SafetyError(f"{uav}: with --alt-frame terrain a leg following the ground comes {agl[low]:.1f} m above "
                          f"it at east {pts[low, 0]:.1f}, north {pts[low, 1]:.1f} m, inside the {clearance_m:g} m "
                          "clearance; use --alt-frame relative")
    if not site.obstacles:
        return
    tree = shapely.STRtree([o.footprint for o in site.obstacles])
    points = shapely.points(pts[:, :2])
    reach = clearance_m + flight.chord_m
    hit_p, hit_o = tree.query(points, predicate="dwithin", distance=reach)
    if not len(hit_p):
        return
    tops = np.array([site.obstacles[k].height_m for k in hit_o])
    dh = shapely.distance(points[hit_p], np.array([site.obstacles[k].footprint for k in hit_o]))
    d = np.hypot(dh, np.maximum(0.0, pts[hit_p, 2] - flight.chord_m - tops))
    k = int(np.argmin(d))
    if d[k] < clearance_m - 1e-6:
        raise SafetyError(f"{uav}: with --alt-frame terrain a leg following the ground comes {d[k]:.1f} m from "
                          f"obstacle feature {site.obstacles[hit_o[k]].index}, inside the {clearance_m:g} m "
                          "clearance; use --alt-frame relative")


def _pair_distance(a: FollowedFlight, b: FollowedFlight):
    """Least distance between the sampled polylines of two flights (exact) and the closest points."""
    from scipy.spatial import cKDTree

    from .separation import closest_points

    pa, pb = a.points_m, b.points_m
    ta, tb = cKDTree(pa), cKDTree(pb)
    nearest = float(tb.query(pa)[0].min())
    la = float(np.linalg.norm(np.diff(pa, axis=0), axis=1).max(initial=0.0))
    lb = float(np.linalg.norm(np.diff(pb, axis=0), axis=1).max(initial=0.0))
    # the closest points of two segments lie within half a segment of one of each one's ends
    pairs = ta.sparse_distance_matrix(tb, nearest + 0.5 * (la + lb) + 1e-9, output_type="ndarray")
    i, j = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
    si = np.clip(np.concatenate([i - 1, i, i - 1, i]), 0, max(len(pa) - 2, 0))
    sj = np.clip(np.concatenate([j - 1, j - 1, j, j]), 0, max(len(pb) - 2, 0))
    ea, eb = np.minimum(si + 1, len(pa) - 1), np.minimum(sj + 1, len(pb) - 1)
    d, c1, c2 = closest_points(pa[si], pa[ea], pb[sj], pb[eb])
    k = int(np.argmin(d))
    return float(d[k]), np.array([c1[k], c2[k]])


def check_separation(flights, names, min_separation_m: float) -> float:
    """Least distance (m, a lower bound) between any two UAVs' flown curves; SafetyError below the minimum."""
    best = (math.inf, -1, -1, None)
    for i in range(len(flights)):
        for j in range(i + 1, len(flights)):
            d, where = _pair_distance(flights[i], flights[j])
            d -= flights[i].chord_m + flights[j].chord_m
            if d < best[0]:
                best = (d, i, j, where)
    d, i, j, where = best
    if d < min_separation_m - 1e-6:
        (e1, n1, u1), (e2, n2, u2) = where
        raise SafetyError(f"with --alt-frame terrain {names[i]} and {names[j]}, each following the ground, come "
                          f"{max(d, 0.0):.1f} m apart, less than swarm.min_separation_m = {min_separation_m:g} m, "
                          f"at (east {e1:.1f}, north {n1:.1f}, up {u1:.1f}) / (east {e2:.1f}, north {n2:.1f}, "
                          f"up {u2:.1f}) m: the ground between their items differs; use --alt-frame relative")
    return d


def check_terrain_flights(site, cfg, formation, spots, tracks) -> float:
    """Every UAV's terrain-frame flight (clearance above ground and obstacles) and every pair's separation;
    returns the least separation flown (m)."""
    from .terrain import mission_altitudes, spot_ground_m

    flights = []
    for u, (spot, track, g) in enumerate(zip(np.asarray(spots, dtype=float), tracks, spot_ground_m(site, spots))):
        written, at_spot, _home = mission_altitudes(site, track, g, "terrain")
        flight = followed_flight(site, spot, written, at_spot)
        check_clearance(site, flight, cfg.grid.clearance_m, formation.name(u))
        flights.append(flight)
    names = [formation.name(u) for u in range(formation.size)]
    return check_separation(flights, names, formation.min_separation_m) if len(flights) > 1 else math.inf
