"""``gcs site SITE``: validate a site and print its summary."""

from __future__ import annotations

import argparse
import dataclasses
import json

from ._common import DEM_FLAG, PLAN_FLAGS, add_config_flags, add_site_flags, config_from_args

FLAGS = PLAN_FLAGS + (DEM_FLAG,)


def add_parser(sub) -> None:
    p = sub.add_parser("site", help="validate a site GeoJSON and print a summary",
                       description="Validate a site (docs/site-input.md) and print area, users, obstacles, "
                                   "no-fly zones, the grid at the configured Δl and the derived radii; with "
                                   "--dem, the ground elevation at home, over the area and the launch zone.")
    p.add_argument("site", metavar="SITE.geojson", help="the site file")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_site_flags(p)
    add_config_flags(p, FLAGS)
    p.set_defaults(func=run)


def site_summary(site, cfg) -> dict:
    """The figures ``gcs site`` prints, as a dict (units in the keys)."""
    from ..errors import ConfigError
    from ..grid import estimate_grid_bytes, grid_dimensions
    from ..hover import swarm_coverage
    from ..radio import link_budget
    from ..terrain import TerrainError

    tallest = max(site.obstacles, key=lambda o: o.height_m, default=None)
    warnings = list(site.warnings)
    try:
        nx, ny, nz = grid_dimensions(site, cfg.grid)
    except TerrainError as exc:
        warnings.append(f"gcs plan will refuse this: {exc}")
        nx, ny, nz = grid_dimensions(dataclasses.replace(site, terrain=None), cfg.grid)
    alt = min(max(cfg.radio.altitude_m, cfg.grid.alt_min_m), cfg.grid.alt_max_m)  # h inside the band
    budget = link_budget(dataclasses.replace(cfg.radio, radius_m=None), alt)
    try:
        cov = swarm_coverage(cfg)
    except ConfigError as exc:
        warnings.append(f"gcs plan will refuse this: {exc}")
        cov = swarm_coverage(dataclasses.replace(cfg, radio=dataclasses.replace(cfg.radio, radius_m=None)))
    return {
        "site": site.source,
        "home": {"lat": site.home_lat, "lon": site.home_lon},
        "area_km2": round(site.area.area / 1e6, 6),
        "users": int(len(site.users)),
        "obstacles": len(site.obstacles),
        "tallest_obstacle": None if tallest is None else
        {"feature": tallest.index, "name": tallest.name, "height_m": tallest.height_m},
        "nofly_zones": len(site.nofly),
        "grid": {"cell_m": cfg.grid.cell_m, "shape": [nx, ny, nz],
                 "alt_min_m": cfg.grid.alt_min_m, "alt_max_m": cfg.grid.alt_max_m,
                 "memory_mib": round(estimate_grid_bytes(nx, ny, nz) / 2**20, 3)},
        "radio": {"altitude_m": budget.altitude_m, "a2a_range_m": round(budget.a2a_range_m, 3),
                  "a2g_range_m": round(budget.a2g_max_distance_m, 3), "tail_radius_m": round(budget.tail_radius_m, 3),
                  "paper_radius_m": round(budget.swarm_radius_m, 3),
                  "swarm_radius_m": round(cov.radius_m, 3), "model_radius_m": round(cov.model_radius_m, 3),
                  "hover_altitude_m": cov.head_alt_m, "station_altitudes_m": list(cov.station_alts_m),
                  "station_reach_m": round(cov.reach_m, 3), "radius_overridden": cov.capped},
        "terrain": None if site.terrain is None else terrain_summary(site, cfg),
        "warnings": warnings,
    }


def terrain_summary(site, cfg) -> dict:
    """Ground elevations (m AMSL) from the DEM: at home, over the area, over the launch zone (the disc
    where ``gcs plan`` may put the launch row) and at every given ``swarm.launch_spots_m``."""
    import numpy as np
    import shapely

    from ..boundary import launch_reach_m
    from ..radio import a2a_range_m
    from ..swarm import build_formation

    t = site.terrain
    xy = t.centres_m.reshape(-1, 2)
    v = t.values.reshape(-1)
    ok = np.isfinite(v)

    def span(region) -> dict | None:
        inside = ok & shapely.contains_xy(region, xy[:, 0], xy[:, 1])
        if not inside.any():
            return None
        return {"min": round(float(v[inside].min()), 2), "max": round(float(v[inside].max()), 2)}

    reach = launch_reach_m(build_formation(cfg.swarm, cfg.grid, a2a_range_m(cfg.radio)), cfg.swarm)
    spots = cfg.swarm.launch_spots_m
    amsl = [] if spots is None else t.elevation_m(*np.asarray(spots, dtype=float).T)
    return {"dem": t.path, "home_amsl_m": round(t.home_amsl_m, 2), "area_amsl_m": span(site.area),
            "launch_zone_radius_m": round(reach, 1),
            "launch_zone_amsl_m": span(shapely.Point(0.0, 0.0).buffer(reach, quad_segs=16)),
            "launch_spots_amsl_m": None if spots is None else [round(float(z), 2) for z in amsl]}


def run(args: argparse.Namespace) -> int:
    from ..site import load_site

    cfg = config_from_args(args, FLAGS)
    from ..terrain import with_dem

    site = load_site(args.site, home=args.home, users=cfg.deploy.users, seed=cfg.seed,
                     repair=not args.strict)
    s = site_summary(with_dem(site, cfg), cfg)
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    for w in s["warnings"]:
        print(f"warning: {w}")
    t = s["tallest_obstacle"]
    g, r = s["grid"], s["radio"]
    lines = [
        f"site          {s['site']}",
        f"home          {s['home']['lat']:.7f}, {s['home']['lon']:.7f}",
        f"area          {s['area_km2']:.3f} km²",
        f"users (GUs)   {s['users']}",
        f"obstacles     {s['obstacles']}" + ("" if t is None else
                                             f" (tallest: feature {t['feature']}, {t['height_m']:.1f} m)"),
        f"no-fly zones  {s['nofly_zones']}",
        f"grid          {g['shape'][0]} × {g['shape'][1]} × {g['shape'][2]} cubes of {g['cell_m']:g} m, "
        f"band {g['alt_min_m']:g}–{g['alt_max_m']:g} m, {g['memory_mib']:.1f} MiB",
        f"radio at h={r['altitude_m']:g} m  r_ij {r['a2a_range_m']:.1f} m, d_jm {r['a2g_range_m']:.1f} m, "
        f"r_j {r['tail_radius_m']:.1f} m (paper's r_j + r_ij = {r['paper_radius_m']:.1f} m)",
        f"coverage      r_s {r['swarm_radius_m']:.1f} m as flown" + (" (--radius)" if r["radius_overridden"] else "")
        + f": head hovering at {r['hover_altitude_m']:g} m, tails at "
        f"{min(r['station_altitudes_m']):g}–{max(r['station_altitudes_m']):g} m within "
        f"{r['station_reach_m']:.1f} m of it",
    ]
    lines += _terrain_lines(s["terrain"])
    print("\n".join(lines))
    return 0


def _terrain_lines(t: dict | None) -> list[str]:
    if t is None:
        return []
    rng = (lambda r: "no DEM pixel" if r is None else f"{r['min']:.1f}–{r['max']:.1f} m")
    out = [f"ground (DEM)  {t['dem']}: home {t['home_amsl_m']:.1f} m AMSL, area {rng(t['area_amsl_m'])}, "
           f"launch zone (≤ {t['launch_zone_radius_m']:g} m from home) {rng(t['launch_zone_amsl_m'])} AMSL"]
    if t["launch_spots_amsl_m"] is not None:
        out.append("launch spots  " + ", ".join(f"{z:.1f}" for z in t["launch_spots_amsl_m"]) + " m AMSL "
                   "(swarm.launch_spots_m, head first)")
    return out
