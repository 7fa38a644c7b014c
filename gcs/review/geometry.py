"""Geometry of the flown paths against the site: 3D clearance to obstacle prisms, heights beneath a track.

An obstacle is a prism: its footprint (local metres) from the ground (up 0) to
``height_m``.  The 3D distance of a point (e, n, up) to it is
``hypot(d_h, d_v)`` with ``d_h`` the horizontal distance to the footprint
(0 inside) and ``d_v`` = max(up − height, 0) (+ the depth below ground, if any).
"""

from __future__ import annotations

import math

import numpy as np
import shapely

from .load import PlanData, sample_path

SAMPLE_STEP_M = 2.0


def prism_distance(samples: np.ndarray, tree, shapes, heights, start_m: float, below_ground: bool = True):
    """Least 3D distance (m) from ``samples`` (S, 3) to the prisms footprint × [0, height] → (d, sample, prism).

    Pairs are found with the STR tree within a horizontal radius that grows ×4
    until a distance below it turns up: any prism farther horizontally is farther in 3D.
    """
    pts = shapely.points(samples[:, :2])
    r = max(start_m, 1.0)
    while True:
        si, oi = tree.query(pts, predicate="dwithin", distance=r)
        if si.size:
            dh = shapely.distance(pts[si], shapes[oi])
            dv = np.maximum(samples[si, 2] - heights[oi], 0.0)
            if below_ground:        # flat ground at up 0 (with a DEM the ground check is separate)
                dv = dv + np.maximum(-samples[si, 2], 0.0)
            dist = np.hypot(dh, dv)
            k = int(np.argmin(dist))
            if dist[k] < r:
                return float(dist[k]), int(si[k]), int(oi[k])
        if r > 1e7:
            return math.inf, -1, -1
        r *= 4.0


#: obstacle index reported when the least clearance is that above the ground (DEM)
GROUND = -2


def obstacle_clearance(d: PlanData) -> list[tuple[float, np.ndarray | None, int]]:
    """Per UAV: (least 3D clearance m, the sample point (3,), obstacle index or :data:`GROUND`) over its
    path sampled ≤ 2 m; with a DEM the height above the ground counts too (the climb and descent
    columns excepted below the clearance above the highest ground within the clearance of the spot)."""
    obs, t = d.site.obstacles, d.site.terrain
    if not obs and t is None:
        return [(math.inf, None, -1) for _ in d.uavs]
    shapes = np.array([o.footprint for o in obs], dtype=object)
    heights = np.array([o.height_m for o in obs], dtype=float)
    tree = shapely.STRtree(shapes) if obs else None
    need = d.limit("clearance_m")
    out = []
    for u in d.uavs:
        s = sample_path(u.path_m, SAMPLE_STEP_M)
        dist, k, j = (prism_distance(s, tree, shapes, heights, 4.0 * need, below_ground=t is None)
                      if tree is not None else (math.inf, -1, -1))
        if t is not None:
            agl = s[:, 2] - t.ground_m(s[:, 0], s[:, 1])
            column = (np.hypot(s[:, 0] - u.launch_m[0], s[:, 1] - u.launch_m[1]) < 0.05) & \
                     (s[:, 2] < t.highest_near_m(*u.launch_m, need) + need)
            agl[column] = math.inf
            g = int(np.argmin(agl))
            if agl[g] < dist:
                dist, k, j = float(agl[g]), g, GROUND
        out.append((dist, s[k] if k >= 0 else None, j))
    return out


def heights_under(site, xy: np.ndarray) -> np.ndarray:
    """(S,) height (m) of the tallest obstacle whose footprint holds each point of ``xy`` (S, 2); the ground
    elsewhere (0 on flat ground, the DEM's with one)."""
    out = np.zeros(len(xy)) if site.terrain is None or len(xy) == 0 else site.terrain.ground_m(xy[:, 0], xy[:, 1])
    if not site.obstacles or len(xy) == 0:
        return out
    shapes = np.array([o.footprint for o in site.obstacles], dtype=object)
    heights = np.array([o.height_m for o in site.obstacles])
    si, oi = shapely.STRtree(shapes).query(shapely.points(xy), predicate="intersects")
    np.maximum.at(out, si, heights[oi])
    return out
