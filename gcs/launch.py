"""How far a vehicle may stand off its planned launch spot without eating the plan's margins.

A mission's ``NAV_TAKEOFF`` climbs from wherever the vehicle stands; every later item is a fixed
position.  A vehicle standing ``d`` metres off its spot therefore moves its climb column and its
first transit leg (column top → first slot point) by at most ``d`` (every point of a segment
whose one end moves by ``d`` moves by at most ``d``), and nothing else.  The tolerance is the
largest ``d`` that keeps, with every vehicle possibly off by ``d``:

* the separation: for every pair (u, v) and every segment of u's displaced part and of v's
  whole path, the distance between them, less min_separation_m, halved (both may move towards
  each other).  The displacement is horizontal, so a pair of segments whose altitude ranges are
  at least min_separation_m apart (a transit above another UAV's level) stays apart whatever
  it is, and is skipped;
* the clearance: the horizontal distance from u's displaced part to every no-fly zone and to
  every obstacle standing high enough to matter at that part's altitude, less clearance_m;
* the geofence: ``fence.margin_m`` less ArduPilot's FENCE_MARGIN (2 m), so the vehicle never
  gets within FENCE_MARGIN of its fence.

``gcs fly`` refuses a vehicle farther than this from its spot (manifest ``launch.tolerance_m``).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely

from .config import ARDUPILOT_FENCE_MARGIN_M
from .site import Site
from .swarm import Formation, segment_distance_m

#: points of a whole flight that a vehicle off its spot displaces: ground, column top, first slot point
DISPLACED_POINTS = 3


def displaced_part(path_m: np.ndarray) -> np.ndarray:
    """The part of a whole flight (P, 3) that moves with the vehicle's launch position (module doc)."""
    return np.asarray(path_m, dtype=float)[:DISPLACED_POINTS]


def _clearance_slack(site: Site, part: np.ndarray, clearance_m: float) -> float:
    slack = math.inf
    for p, q in zip(part[:-1], part[1:]):
        seg = shapely.LineString([p[:2], q[:2]]) if np.any(np.abs(p[:2] - q[:2]) > 1e-9) else shapely.Point(p[:2])
        low = min(p[2], q[2])
        shapes = [z.footprint for z in site.nofly] + [o.footprint for o in site.obstacles
                                                       if o.height_m + clearance_m > low]
        if shapes:
            slack = min(slack, float(np.min(shapely.distance(seg, np.array(shapes, dtype=object)) - clearance_m)))
    return slack


def _segment_ends(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (p, p) if len(p) == 1 else (p[:-1], p[1:])


def _pair_distance_m(part: np.ndarray, other: np.ndarray, sep_m: float) -> float:
    """Least 3D distance between segments of ``part`` and ``other`` whose altitude ranges overlap within sep_m."""
    (p1, q1), (p2, q2) = _segment_ends(part), _segment_ends(other)
    p1, q1, p2, q2 = p1[:, None], q1[:, None], p2[None], q2[None]
    low1, high1 = np.minimum(p1[..., 2], q1[..., 2]), np.maximum(p1[..., 2], q1[..., 2])
    low2, high2 = np.minimum(p2[..., 2], q2[..., 2]), np.maximum(p2[..., 2], q2[..., 2])
    gap = np.maximum(np.maximum(low2 - high1, low1 - high2), 0.0)
    near = gap < sep_m
    if not near.any():
        return math.inf
    shape = np.broadcast_shapes(p1.shape, p2.shape)
    pick = [np.broadcast_to(x, shape)[near] for x in (p1, q1, p2, q2)]
    return float(segment_distance_m(*pick).min())


def launch_tolerance_m(site: Site, formation: Formation, paths: Sequence[np.ndarray], clearance_m: float,
                       fence_margin_m: float) -> float:
    """Largest distance (m, floored to 0.1 m, ≥ 0) a vehicle may stand off its launch spot (module doc)."""
    bounds = [fence_margin_m - ARDUPILOT_FENCE_MARGIN_M]
    for u, path in enumerate(paths):
        part = displaced_part(path)
        for v, other in enumerate(paths):
            if v != u:
                bounds.append((_pair_distance_m(part, np.asarray(other, dtype=float), formation.min_separation_m)
                               - formation.min_separation_m) / 2.0)
        bounds.append(_clearance_slack(site, part, clearance_m))
    return max(0.0, math.floor(min(bounds) * 10.0 + 1e-9) / 10.0)


__all__ = ["DISPLACED_POINTS", "displaced_part", "launch_tolerance_m"]
