"""Writing a :class:`~gcs.plan.SwarmPlan` to its output directory (DESIGN.md §4).

``DIR/uav<sysid>.waypoints`` and ``DIR/uav<sysid>.plan`` per UAV,
``DIR/manifest.json``, ``DIR/plan.geojson`` (tracks, HPs, coverage circles,
launch spots, for QGIS) and ``DIR/site.geojson`` (a copy of the input).  The
directory is written atomically; the same plan gives the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import shapely

from . import __version__
from .config import ARDUPILOT_FENCE_MARGIN_M
from .fence import default_ceiling_m, fence_clearance
from .swarm import level_step_m
from .mission.items import mavlink2
from .mission.qgc_plan import format_plan
from .mission.waypoints import format_waypoints
from .output import atomic_directory
from .radio import a2a_range_m

MANIFEST_FORMAT = "gcs-plan/1"
RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH


def _r(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def _lonlat(plan, pts) -> list[list[float]]:
    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    lon, lat = plan.site.frame.to_geodetic(pts[:, 0], pts[:, 1])
    cols = [np.round(lon, 8), np.round(lat, 8)] + ([np.round(pts[:, 2], 3)] if pts.shape[1] > 2 else [])
    return np.column_stack(cols).tolist()


def _fence_entry(plan, u: int) -> dict:
    """Manifest keys ``fence`` and ``rally`` of UAV ``u``: polygons [[lat, lon], ...] exactly as the .plan holds them."""
    if not plan.fences:
        return {}
    fence, mission = plan.fences[u], plan.missions[u]
    polys, i = [], 0
    while i < len(mission.fence):
        n = int(mission.fence[i].param1)
        polys.append([[it.x / 1e7, it.y / 1e7] for it in mission.fence[i:i + n]])
        i += n
    clear = fence_clearance(plan.paths_m[u], fence)
    return {"fence": {"inclusion": polys[0], "exclusions": polys[1:], "ceiling_m": _r(fence.ceiling_m),
                      "margin_m": fence.margin_m,
                      "least_distance_m": {"inclusion": _r(clear.inclusion_m),
                                           "exclusion": _r(clear.exclusion_m) if math.isfinite(clear.exclusion_m)
                                           else None, "ceiling": _r(clear.ceiling_m)}},
            "rally": [{"lat": r.x / 1e7, "lon": r.y / 1e7, "alt_m": r.z} for r in mission.rally]}


def manifest(plan) -> dict:
    """The manifest of DESIGN.md §4 (more keys than the contract, none changing its meaning)."""
    f, dep, route, cfg = plan.formation, plan.deployment, plan.route, plan.config
    hps = dep.hps_m[list(plan.hp_order)]
    hp_ll = _lonlat(plan, hps)
    uavs = []
    for u, m in enumerate(plan.missions):
        e, n, up = (float(v) for v in f.offsets_m[u])
        lon, lat = plan.site.frame.to_geodetic(*plan.spots_m[u])
        uavs.append({"sysid": f.sysids[u], "role": f.roles[u], "file": f"uav{f.sysids[u]}.waypoints",
                     "plan_file": f"uav{f.sysids[u]}.plan",
                     "offset_m": {"east": _r(e), "north": _r(n), "up": _r(up)},
                     "launch": {"lat": _r(lat, 8), "lon": _r(lon, 8)},
                     "cruise_alt_m": _r(route.polyline_m[0, 2] + up), "items": len(m.items),
                     **_fence_entry(plan, u)})
    legs = [{"from": leg.start, "to": leg.goal, "steps": leg.steps, "exact_steps": leg.exact_steps,
             "learned_steps": leg.learned_steps, "fallback": leg.fallback, "length_m": _r(leg.length_m)}
            for leg in route.legs]
    return {
        "format": MANIFEST_FORMAT,
        "generator": f"gcs {__version__}",
        "home": {"lat": _r(plan.site.home_lat, 8), "lon": _r(plan.site.home_lon, 8)},
        "coverage": {"radius_m": _r(plan.radius_m), "rate": _r(dep.coverage.rate, 6),
                     "threshold": cfg.deploy.threshold, "users": int(len(plan.site.users)),
                     "covered": int(dep.coverage.covered_count), "altitude_m": _r(plan.coverage_alt_m),
                     "method": dep.method},
        "hovering_points": [{"lat": p[1], "lon": p[0], "alt_m": p[2]} for p in hp_ll],
        "limits": {"alt_min_m": cfg.grid.alt_min_m, "alt_max_m": cfg.grid.alt_max_m,
                   "a2a_range_m": _r(a2a_range_m(cfg.radio)), "a2a_margin_m": f.a2a_margin_m,
                   "min_separation_m": f.min_separation_m, "clearance_m": cfg.grid.clearance_m,
                   "level_margin_m": cfg.swarm.level_margin_m, "level_step_m": _r(level_step_m(cfg.swarm)),
                   "launch_tolerance_m": plan.launch_tolerance_m},
        "fence": {"margin_m": cfg.fence.margin_m, "ceiling_m": _r(default_ceiling_m(cfg.fence, cfg.grid)),
                  "ardupilot_fence_margin_m": ARDUPILOT_FENCE_MARGIN_M},
        "route": {"planner": route.planner, "method": route.method, "length_m": _r(route.length_m),
                  "steps": route.steps, "exact_steps": route.exact_steps, "legs": legs,
                  "separation_m": _r(plan.separation_m) if np.isfinite(plan.separation_m) else None},
        "mission": {"template": plan.template.name, "autopilot": plan.autopilot,
                    "cruise_speed_m_s": plan.template.cruise_speed_m_s, "dwell_s": plan.template.dwell_s,
                    "max_items": plan.template.max_items(plan.autopilot),
                    "endurance_s": plan.template.endurance_s, "reserve_fraction": plan.template.reserve_fraction,
                    "return": "rtl" if plan.missions[0].items[-1].command == RTL else "planned",
                    "return_note": plan.return_note},
        "radio": dataclasses.asdict(cfg.radio),
        "seed": cfg.seed,
        "uavs": uavs,
    }


def plan_geojson(plan) -> dict:
    """Tracks, HPs, coverage circles and launch spots as a GeoJSON FeatureCollection (lon, lat, alt)."""
    f = plan.formation
    feats = []
    for u, path in enumerate(plan.paths_m):
        feats.append({"type": "Feature", "properties": {"kind": "track", "sysid": f.sysids[u], "role": f.roles[u]},
                      "geometry": {"type": "LineString", "coordinates": _lonlat(plan, path)}})
        feats.append({"type": "Feature", "properties": {"kind": "launch", "sysid": f.sysids[u]},
                      "geometry": {"type": "Point", "coordinates": _lonlat(plan, plan.spots_m[u])[0]}})
    for rank, i in enumerate(plan.hp_order):
        hp = plan.deployment.hps_m[i]
        circle = shapely.buffer(shapely.points(hp[:2]), plan.radius_m, quad_segs=16)
        ring = np.asarray(circle.exterior.coords)
        feats.append({"type": "Feature", "properties": {"kind": "hp", "visit": rank + 1, "alt_m": _r(hp[2])},
                      "geometry": {"type": "Point", "coordinates": _lonlat(plan, hp[:2])[0]}})
        feats.append({"type": "Feature", "properties": {"kind": "coverage", "visit": rank + 1,
                                                        "radius_m": _r(plan.radius_m)},
                      "geometry": {"type": "Polygon", "coordinates": [_lonlat(plan, ring)]}})
    return {"type": "FeatureCollection", "features": feats}


def _dumps(obj) -> str:
    return json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def write_plan_dir(plan, out_dir: str | Path, site_bytes: bytes) -> list[str]:
    """Write every file of the plan into ``out_dir`` atomically; returns the file names written."""
    names = []
    with atomic_directory(out_dir) as tmp:
        for u, m in enumerate(plan.missions):
            sysid = plan.formation.sysids[u]
            (tmp / f"uav{sysid}.waypoints").write_text(format_waypoints(m), encoding="utf-8", newline="")
            (tmp / f"uav{sysid}.plan").write_text(format_plan(m), encoding="utf-8", newline="")
            names += [f"uav{sysid}.waypoints", f"uav{sysid}.plan"]
        (tmp / "manifest.json").write_text(_dumps(manifest(plan)), encoding="utf-8")
        (tmp / "plan.geojson").write_text(_dumps(plan_geojson(plan)), encoding="utf-8")
        (tmp / "site.geojson").write_bytes(site_bytes)
        names += ["manifest.json", "plan.geojson", "site.geojson"]
    return names
