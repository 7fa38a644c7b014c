"""Writing a :class:`~gcs.plan.SwarmPlan` to its output directory (docs/output-files.md).

``DIR/uav<sysid>.waypoints`` and ``DIR/uav<sysid>.plan`` per UAV (``uav<sysid>_s<k>.*`` per
sortie k when the plan needs several, :mod:`gcs.sortie_files`),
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
from shapely.geometry import mapping

from . import __version__
from .config import ARDUPILOT_FENCE_MARGIN_M
from .fence import default_ceiling_m, fence_clearance
from .swarm import level_step_m
from .mission.items import mavlink2
from .mission.qgc_plan import format_plan
from .mission.timing import RATES
from .mission.waypoints import format_waypoints
from .output import reserve_dir
from .footprint import GUARD_M, inscribed_radius_m, served_by
from .radio import a2a_range_m
from .sortie_files import mission_file

MANIFEST_FORMAT = "gcs-plan/1"
RTL = mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH


def _r(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def _lonlat(plan, pts) -> list[list[float]]:
    pts = np.atleast_2d(np.asarray(pts, dtype=float))
    lon, lat = plan.site.frame.to_geodetic(pts[:, 0], pts[:, 1])
    cols = [np.round(lon, 8), np.round(lat, 8)] + ([np.round(pts[:, 2], 3)] if pts.shape[1] > 2 else [])
    return np.column_stack(cols).tolist()


def _leg_entry(leg) -> dict:
    """One leg of the route: its provenance (``source``: learnt / exact / fallback); ``learned_steps``
    and ``first_optimal_episode`` only for a learnt leg."""
    out = {"from": leg.start, "to": leg.goal, "source": leg.source, "steps": leg.steps,
           "exact_steps": leg.exact_steps}
    if leg.source == "learnt":
        out["learned_steps"] = leg.learned_steps
        out["first_optimal_episode"] = leg.first_optimal_episode
    out.update({"fallback": leg.fallback, "length_m": _r(leg.length_m)})
    return out


def served(plan):
    """Who serves each GU as flown: (visit (M,) 1-based or 0, sysid (M,) or 0, slant_m (M,)), and the
    (H, S, 3) serving stations in visiting order."""
    dep, hover = plan.deployment, plan.hover
    order = list(plan.hp_order)
    cells = None if (dep.cells < 0).any() else dep.cells[order]
    stations = dep.model.stations(dep.hps_m[order], cells)
    hp, st, slant = served_by(plan.site.users, stations, hover.d_jm - GUARD_M)
    sysids = np.array(plan.formation.sysids)[list(hover.servers)]
    return (np.where(hp >= 0, hp + 1, 0), np.where(st >= 0, sysids[np.maximum(st, 0)], 0), slant), stations


def _coverage(plan) -> dict:
    dep, hover, cfg = plan.deployment, plan.hover, plan.config
    (visit, sysid, slant), stations = served(plan)
    ups = sorted({_r(z) for z in stations[:, :, 2].ravel()})
    gus = [{"gu": m, "served": bool(visit[m] > 0), "hp": int(visit[m]) or None, "sysid": int(sysid[m]) or None,
            "slant_m": _r(slant[m]) if np.isfinite(slant[m]) else None} for m in range(len(visit))]
    return {"model": "flown", "radius_m": _r(plan.radius_m), "radius_altitude_m": _r(plan.coverage_alt_m),
            "rate": _r(dep.coverage.rate, 6), "threshold": cfg.deploy.threshold,
            "users": int(len(plan.site.users)), "covered": int(dep.coverage.covered_count),
            "served": int(dep.coverage.covered_count), "altitude_m": _r(plan.coverage_alt_m),
            "station_altitudes_m": ups, "d_jm_m": _r(hover.d_jm), "guard_m": GUARD_M,
            "radius_cap_m": cfg.radio.radius_m, "method": dep.method,
            **({"search": dep.search.as_dict()} if getattr(dep, "search", None) is not None else {}),
            "served_by": gus}


def _legs(route) -> list[dict]:
    return [_leg_entry(leg) for leg in route.legs]


def _fence_entry(sortie, u: int) -> dict:
    """Keys ``fence`` and ``rally`` of UAV ``u`` in ``sortie``: polygons [[lat, lon], ...] exactly as its .plan
    holds them, the ceiling, the margin and the least distances of its flight to them."""
    if not sortie.fences:
        return {}
    fence, mission = sortie.fences[u], sortie.missions[u]
    polys, i = [], 0
    while i < len(mission.fence):
        n = int(mission.fence[i].param1)
        polys.append([[it.x / 1e7, it.y / 1e7] for it in mission.fence[i:i + n]])
        i += n
    clear = fence_clearance(sortie.paths_m[u], fence)
    return {"fence": {"inclusion": polys[0], "exclusions": polys[1:], "ceiling_m": _r(fence.ceiling_m),
                      "margin_m": fence.margin_m,
                      "least_distance_m": {"inclusion": _r(clear.inclusion_m),
                                           "exclusion": _r(clear.exclusion_m) if math.isfinite(clear.exclusion_m)
                                           else None, "ceiling": _r(clear.ceiling_m)}},
            "rally": [{"lat": r.x / 1e7, "lon": r.y / 1e7, "alt_m": r.z} for r in mission.rally]}


def _return(sortie) -> str:
    return "rtl" if sortie.missions[0].items[-1].command == RTL else "planned"


def manifest(plan) -> dict:
    """The manifest; every field is described in docs/output-files.md.

    Several sorties: ``uavs[]`` keeps what they share and ``sorties[]`` lists each one's HPs,
    route and files (:mod:`gcs.sortie_files`).
    """
    f, dep, cfg = plan.formation, plan.deployment, plan.config
    multi = len(plan.sorties) > 1
    hps = dep.hps_m[list(plan.hp_order)]
    hp_ll = _lonlat(plan, hps)
    _, stations = served(plan)
    hp_r = [_r(inscribed_radius_m(st - np.array([*hp[:2], 0.0]), plan.hover.d_jm - GUARD_M))
            for st, hp in zip(stations, hps)]
    uavs = []
    for u in range(f.size):
        e, n, up = (float(v) for v in f.offsets_m[u])
        lon, lat = plan.site.frame.to_geodetic(*plan.spots_m[u])
        entry = {"sysid": f.sysids[u], "role": f.roles[u]}
        if not multi:
            entry.update(_sortie_uav(plan, plan.sorties[0], u, None))
        entry.update({"offset_m": {"east": _r(e), "north": _r(n), "up": _r(up)},
                      "launch": {"lat": _r(lat, 8), "lon": _r(lon, 8), **_launch_elevation(plan, u)},
                      "cruise_alt_m": _r(plan.sorties[0].route.polyline_m[0, 2] + up)})
        if not multi:
            entry["items"] = len(plan.sorties[0].missions[u].items)
            entry.update(_fence_entry(plan.sorties[0], u))
        uavs.append(entry)
    first = plan.sorties[0]
    routes = [s.route for s in plan.sorties]
    out = {
        "format": MANIFEST_FORMAT,
        "generator": f"gcs {__version__}",
        "home": {"lat": _r(plan.site.home_lat, 8), "lon": _r(plan.site.home_lon, 8)},
        "coverage": _coverage(plan),
        "hovering_points": [{"lat": p[1], "lon": p[0], "alt_m": p[2], "radius_m": r}
                            for p, r in zip(hp_ll, hp_r)],
        "limits": {"alt_min_m": cfg.grid.alt_min_m, "alt_max_m": cfg.grid.alt_max_m,
                   "a2a_range_m": _r(a2a_range_m(cfg.radio)), "a2a_margin_m": f.a2a_margin_m,
                   "min_separation_m": f.min_separation_m, "clearance_m": cfg.grid.clearance_m,
                   "level_margin_m": cfg.swarm.level_margin_m, "level_step_m": _r(level_step_m(cfg.swarm)),
                   "launch_tolerance_m": plan.launch_tolerance_m},
        "fence": {"margin_m": cfg.fence.margin_m, "ceiling_m": _r(default_ceiling_m(cfg.fence, cfg.grid)),
                  "ardupilot_fence_margin_m": ARDUPILOT_FENCE_MARGIN_M},
        "route": {"planner": first.route.planner, "method": first.route.method,
                  "length_m": _r(sum(r.length_m for r in routes)), "steps": sum(r.steps for r in routes),
                  "exact_steps": sum(r.exact_steps for r in routes), "legs": [g for r in routes for g in _legs(r)],
                  "flown": first.route.flown,
                  "separation_m": _r(plan.separation_m) if np.isfinite(plan.separation_m) else None},
        "mission": {"template": plan.template.name, "autopilot": plan.autopilot,
                    "cruise_speed_m_s": plan.template.cruise_speed_m_s, "dwell_s": plan.template.dwell_s,
                    "climb_rate_m_s": RATES[plan.autopilot].up_m_s, "descent_rate_m_s": RATES[plan.autopilot].down_m_s,
                    "max_items": plan.template.max_items(plan.autopilot),
                    "endurance_s": plan.template.endurance_s, "reserve_fraction": plan.template.reserve_fraction,
                    "return": _return(first) if not multi else
                    ("rtl" if all(_return(s) == "rtl" for s in plan.sorties) else "planned"),
                    "return_note": first.return_note if not multi else ""},
        "radio": dataclasses.asdict(cfg.radio),
        "boundary": boundary(plan),
        "terrain": terrain(plan),
        "seed": cfg.seed,
        "uavs": uavs,
    }
    if multi:
        out["sortie_split"] = _split_section(plan)
        out["sorties"] = [_sortie_section(plan, k) for k in range(len(plan.sorties))]
    return out


# --------------------------------------------------------------------------- sorties (issue 13)

def _sortie_uav(plan, sortie, u: int, k: int | None) -> dict:
    sysid = plan.formation.sysids[u]
    return {"file": mission_file(sysid, k), "plan_file": mission_file(sysid, k, "plan")}


def _split_section(plan) -> dict:
    split = plan.split
    return {"sorties": len(plan.sorties), "method": split.method,
            "objective": "least total modelled time: t(S) = overhead + exact closed-tour length / speed "
                         "+ dwell x HPs, each t(S) within the usable endurance",
            "model_total_s": _r(split.total_s, 1), "budget_s": _r(split.budget_s, 1),
            "usable_endurance_s": _r(plan.template.usable_endurance_s, 1)}


def _sortie_section(plan, k: int) -> dict:
    from .plan import flight_time_s
    s = plan.sorties[k]
    start = sum(len(o.hps) for o in plan.sorties[:k])
    hp_ll = _lonlat(plan, plan.deployment.hps_m[list(s.hps)])
    uavs = [{"sysid": plan.formation.sysids[u], **_sortie_uav(plan, s, u, k + 1), "items": len(m.items),
             "flight_time_s": _r(flight_time_s(s.paths_m[u], plan.template, len(s.hps)), 1), **_fence_entry(s, u)}
            for u, m in enumerate(s.missions)]
    return {"sortie": k + 1,
            "hp_numbers": list(range(start + 1, start + len(s.hps) + 1)),
            "hovering_points": [{"lat": p[1], "lon": p[0], "alt_m": p[2]} for p in hp_ll],
            "model_time_s": _r(plan.split.times_s[k], 1),
            "route": {"length_m": _r(s.route.length_m), "steps": s.route.steps, "exact_steps": s.route.exact_steps,
                      "legs": _legs(s.route),
                      "separation_m": _r(s.separation_m) if np.isfinite(s.separation_m) else None},
            "return": _return(s), "return_note": s.return_note, "uavs": uavs}


# ---------------------------------------------------------------------------


DEM_FILE = "dem.tif"


def _launch_elevation(plan, u: int) -> dict:
    """The launch spot's ground (m AMSL) and its height above home's ground, with a DEM."""
    t = plan.site.terrain
    if t is None:
        return {}
    g = float(t.ground_m(*plan.spots_m[u])[0])
    return {"alt_amsl_m": _r(g + t.home_amsl_m) + 0.0, "ground_above_home_m": _r(g) + 0.0}


def terrain(plan) -> dict | None:
    """The DEM the plan was made over (copied into the directory as dem.tif), or None on flat ground."""
    t = plan.site.terrain
    if t is None:
        return None
    return {"dem": DEM_FILE, "source": Path(t.path).name, "home_amsl_m": _r(t.home_amsl_m),
            "alt_frame": plan.config.site.alt_frame}


def boundary(plan) -> dict:
    """The flight boundary (``--boundary``) as a GeoJSON geometry in lon/lat (null with ``none``): the
    autopilot's geofence follows it."""
    mode = plan.config.site.boundary
    geom = None
    if plan.boundary_m is not None:
        geom = mapping(shapely.orient_polygons(plan.site.frame.geometry_to_geodetic(plan.boundary_m)))
        geom = json.loads(json.dumps(geom))                 # tuples → lists
        geom["coordinates"] = _round_coords(geom["coordinates"])
    return {"mode": mode if isinstance(mode, str) else float(mode), "polygon": geom}


def _round_coords(c):
    if isinstance(c[0], (int, float)):
        return [round(float(v), 8) for v in c]
    return [_round_coords(v) for v in c]


def plan_geojson(plan) -> dict:
    """Tracks, HPs, coverage circles and launch spots as a GeoJSON FeatureCollection (lon, lat, alt).

    With several sorties every track, HP and circle also carries its ``sortie`` number."""
    f = plan.formation
    multi = len(plan.sorties) > 1
    feats = []
    for u in range(f.size):
        for k, s in enumerate(plan.sorties):
            feats.append({"type": "Feature", "properties": {"kind": "track", "sysid": f.sysids[u], "role": f.roles[u],
                                                            **({"sortie": k + 1} if multi else {})},
                          "geometry": {"type": "LineString", "coordinates": _lonlat(plan, s.paths_m[u])}})
        feats.append({"type": "Feature", "properties": {"kind": "launch", "sysid": f.sysids[u]},
                      "geometry": {"type": "Point", "coordinates": _lonlat(plan, plan.spots_m[u])[0]}})
    (visit, sysid, slant), stations = served(plan)
    d = plan.hover.d_jm - GUARD_M
    which = [k + 1 for k, so in enumerate(plan.sorties) for _ in so.hps]
    for rank, i in enumerate(plan.hp_order):
        tag = {"sortie": which[rank]} if multi else {}
        hp = plan.deployment.hps_m[i]
        discs = [shapely.buffer(shapely.points(st[:2]), float(np.sqrt(d * d - st[2] ** 2)), quad_segs=16)
                 for st in stations[rank] if np.isfinite(st).all() and st[2] < d]
        union = shapely.union_all(discs)
        rings = [np.asarray(g.exterior.coords) for g in getattr(union, "geoms", [union])]
        feats.append({"type": "Feature", "properties": {"kind": "hp", "visit": rank + 1, "alt_m": _r(hp[2]), **tag},
                      "geometry": {"type": "Point", "coordinates": _lonlat(plan, hp[:2])[0]}})
        feats.append({"type": "Feature", "properties": {"kind": "coverage", "visit": rank + 1,
                                                        "radius_m": _r(inscribed_radius_m(
                                                            stations[rank] - np.array([*hp[:2], 0.0]), d)),
                                                        "model": "flown: union of the tails' A2G discs", **tag},
                      "geometry": {"type": "MultiPolygon", "coordinates": [[_lonlat(plan, r)] for r in rings]}})
        for s, st in zip(np.array(f.sysids)[list(plan.hover.servers)], stations[rank]):
            feats.append({"type": "Feature", "properties": {"kind": "station", "visit": rank + 1,
                                                            "sysid": int(s), "alt_m": _r(st[2]), **tag},
                          "geometry": {"type": "Point", "coordinates": _lonlat(plan, st[:2])[0]}})
    for m, xy in enumerate(plan.site.users):
        feats.append({"type": "Feature", "properties": {"kind": "gu", "gu": m, "served": bool(visit[m] > 0),
                                                        "hp": int(visit[m]) or None, "sysid": int(sysid[m]) or None,
                                                        "slant_m": _r(slant[m]) if np.isfinite(slant[m]) else None},
                      "geometry": {"type": "Point", "coordinates": _lonlat(plan, xy)[0]}})
    return {"type": "FeatureCollection", "features": feats}


def _dumps(obj) -> str:
    return json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def write_plan_files(plan, folder: str | Path, site_bytes: bytes) -> list[str]:
    """Write every file of the plan into the (reserved, empty) ``folder``; returns the file names."""
    folder, names = Path(folder), []
    multi = len(plan.sorties) > 1
    for k, sortie in enumerate(plan.sorties):
        for u, m in enumerate(sortie.missions):
            sysid = plan.formation.sysids[u]
            wp, qgc = (mission_file(sysid, k + 1 if multi else None, ext) for ext in ("waypoints", "plan"))
            (folder / wp).write_text(format_waypoints(m), encoding="utf-8", newline="")
            (folder / qgc).write_text(format_plan(m), encoding="utf-8", newline="")
            names += [wp, qgc]
    (folder / "manifest.json").write_text(_dumps(manifest(plan)), encoding="utf-8")
    (folder / "plan.geojson").write_text(_dumps(plan_geojson(plan)), encoding="utf-8")
    (folder / "site.geojson").write_bytes(site_bytes)
    names += ["manifest.json", "plan.geojson", "site.geojson"]
    if plan.site.terrain is not None:
        (folder / DEM_FILE).write_bytes(Path(plan.site.terrain.path).read_bytes())
        names.append(DEM_FILE)
    return names


def write_plan_dir(plan, out_dir: str | Path, site_bytes: bytes, *, force: bool = False) -> list[str]:
    """Write every file of the plan into ``out_dir`` atomically; returns the file names written.

    ``out_dir`` may replace only an earlier plan (or anything with ``force``): :func:`gcs.output.reserve_dir`.
    """
    with reserve_dir(out_dir, force=force) as tmp:
        return write_plan_files(plan, tmp, site_bytes)
