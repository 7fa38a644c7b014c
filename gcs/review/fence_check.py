"""The review's ``geofence`` check: the fences written into every ``.plan`` against the flight its items fly.

Read back from the files alone: the ``.plan``'s ``geoFence`` polygons (vertices grouped by
param1, projected into the local frame centred on home), the manifest's ``fence.margin_m`` and
each UAV's ``fence.ceiling_m``, its ``rallyPoints``, and the path rebuilt from its mission items.
It passes when, for every UAV:

* its flight stays inside every inclusion polygon, at least the margin from its edge;
* it stays outside every exclusion polygon by at least the margin;
* it stays at least the margin below the ceiling;
* every no-fly zone of the site is covered by an exclusion polygon (the vehicle knows it);
* a rally point stands at its launch spot;
* the margin is at least 5 m, more than ArduPilot's FENCE_MARGIN (2 m).
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from .load import C, PlanData

TOL_M = 0.02
MIN_MARGIN_M = 5.0
_INCLUSION = C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_EXCLUSION = C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION


def _polygons(d: PlanData, items) -> tuple[list[Polygon], list[Polygon], list[str]]:
    """(inclusion polygons, exclusion polygons, problems) of a .plan's fence items, local metres."""
    inc, exc, bad, i = [], [], [], 0
    while i < len(items):
        it = items[i]
        if it.command not in (_INCLUSION, _EXCLUSION):
            bad.append(f"fence item {i} ({it.command}) is not a polygon vertex")
            i += 1
            continue
        n = int(it.param1)
        group = items[i:i + max(n, 1)]
        if n < 3 or len(group) != n:
            bad.append(f"fence item {i}: a polygon of {n} vertices")
            break
        e, nn = d.site.frame.to_local(np.array([g.lon_deg for g in group]), np.array([g.lat_deg for g in group]))
        (inc if it.command == _INCLUSION else exc).append(Polygon(np.column_stack([e, nn])))
        i += n
    return inc, exc, bad


def _track(path: np.ndarray):
    return LineString(path[:, :2]) if len(path) > 1 and np.ptp(path[:, :2], axis=0).any() else Point(path[0, :2])


def check_geofence(d: PlanData):
    """Every UAV's flight inside its inclusion fence, outside every exclusion and under the ceiling, by the margin."""
    from .checks import CheckResult   # the result type lives with the other checks

    fence = d.manifest.get("fence") or {}
    margin = fence.get("margin_m")
    if not isinstance(margin, (int, float)) or isinstance(margin, bool) or not math.isfinite(margin):
        return CheckResult("geofence", False, "no fence margin", "manifest.json has no fence.margin_m: "
                           "the plan carries no geofence; re-run gcs plan")
    bad = [] if margin >= MIN_MARGIN_M else [f"fence margin {margin:g} m is below {MIN_MARGIN_M:g} m"]
    zones = [z.footprint for z in d.site.nofly]
    least = (math.inf, "")
    for u, mu in zip(d.uavs, d.manifest["uavs"]):
        inc, exc, problems = _polygons(d, u.plan_fence)
        bad += [f"uav{u.sysid}: {p}" for p in problems]
        track = _track(u.path_m)
        if not inc:
            bad.append(f"uav{u.sysid}: its .plan has no inclusion polygon")
        for poly in inc:
            dist = float(shapely.distance(track, poly.exterior)) if poly.contains(track) else -math.inf
            least = min(least, (dist, f"uav{u.sysid} inclusion"))
            if dist < margin - TOL_M:
                bad.append(f"{u.name} " + ("leaves its inclusion fence" if dist == -math.inf else
                                           f"comes {dist:.1f} m from its inclusion fence's edge"))
        for poly in exc:
            dist = -1.0 if poly.intersects(track) else float(shapely.distance(track, poly))
            least = min(least, (dist, f"uav{u.sysid} exclusion"))
            if dist < margin - TOL_M:
                bad.append(f"{u.name} " + ("enters an exclusion fence" if dist < 0 else
                                           f"comes {dist:.1f} m from an exclusion fence"))
        covered = shapely.union_all(exc) if exc else Polygon()
        for z, zone in zip(d.site.nofly, zones):
            if float(shapely.area(shapely.difference(zone, covered))) > 1e-3 * max(float(zone.area), 1.0):
                bad.append(f"uav{u.sysid}: no exclusion fence covers no-fly feature {z.index}")
        ceiling = (mu.get("fence") or {}).get("ceiling_m")
        if not isinstance(ceiling, (int, float)):
            bad.append(f"uav{u.sysid}: manifest.json gives no fence.ceiling_m")
        else:
            below = float(ceiling) - float(u.path_m[:, 2].max())
            least = min(least, (below, f"uav{u.sysid} ceiling"))
            if below < margin - TOL_M:
                bad.append(f"{u.name} climbs to {u.path_m[:, 2].max():.1f} m, {below:.1f} m below its "
                           f"{ceiling:g} m ceiling")
        rally = [d.site.frame.to_local(r.lon_deg, r.lat_deg) for r in u.plan_rally]
        if not any(np.hypot(e - u.launch_m[0], n - u.launch_m[1]) <= 1.0 for e, n in rally):
            bad.append(f"uav{u.sysid}: no rally point at its launch spot")
    dist, where = least
    fig = (f"min {dist:.1f} m ({where}), need ≥ {margin:g} m" if math.isfinite(dist)
           else f"{len(bad)} problems")
    return CheckResult("geofence", not bad, fig, "; ".join(bad[:5]) or
                       "inside every inclusion, outside every exclusion, under the ceiling; rally at each spot")


__all__ = ["check_geofence", "MIN_MARGIN_M"]
