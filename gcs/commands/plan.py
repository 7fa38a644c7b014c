"""``gcs plan --area SITE --out DIR``: the product's main job, a flyable mission per UAV."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import InputError
from ..progress import ProgressBar
from ..wording import count
from ._common import DEM_FLAG, PLAN_FLAGS, add_config_flags, add_out_flags, add_site_flags, config_from_args

FLAGS = PLAN_FLAGS + (
    ("--tails", "swarm", "tails", int, "number of tails K (T-UAVs) besides the head (default 4)"),
    ("--formation", "swarm", "shape", str, "formation: ring (default), line, vee, custom"),
    ("--planner", "trajectory", "planner", str, "route planner: qlutp (default) or exact"),
    ("--method", "trajectory", "method", str, "Q-learning variant: qlearning, qlutp, qlutp* (default: learns from its own "
                                                 "flights), qlutp-oracle (ablation handed the exact distance field)"),
    ("--episodes", "trajectory", "episodes", int, "Q-learning episode budget per leg (default 40)"),
    ("--fallback", "trajectory", "fallback", str, "none (default) or exact: use the exact path for a leg "
                                                 "Q-learning did not learn"),
    ("--boundary", "site", "boundary", str, "flight boundary of every leg of every UAV: none (default: only "
                                            "obstacles and no-fly zones; a warning gives the share flown outside "
                                            "the area), area, or M = the area grown by M metres; the launch zone "
                                            "around home is always allowed"),
    DEM_FLAG,
    ("--alt-frame", "site", "alt_frame", str, "relative (default: each UAV's altitudes above its own launch spot, "
                                              "MAV_FRAME_GLOBAL_RELATIVE_ALT) or terrain "
                                              "(MAV_FRAME_GLOBAL_TERRAIN_ALT, needs --dem)"),
)


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan the swarm's missions for a site and write them",
                       description="Turn a site into one flyable mission per UAV: .waypoints and .plan files, "
                                   "manifest.json, plan.geojson, site.geojson (docs/output-files.md). The site "
                                   "format is docs/site-input.md.")
    p.add_argument("--area", required=True, metavar="SITE.geojson", help="the site file")
    add_out_flags(p, "an earlier gcs plan", "planning")
    p.add_argument("--template", default="coverage-hover", metavar="NAME",
                   help="mission template: coverage-hover (default), survey-fast, or a .toml path")
    p.add_argument("--autopilot", default="ardupilot", choices=("ardupilot", "px4"),
                   help="item layout: ardupilot (item 0 is home, default) or px4")
    p.add_argument("--speed", dest="tpl_cruise_speed_m_s", type=float, default=None, metavar="M_S",
                   help="cruise speed in m/s (overrides the template's cruise_speed_m_s)")
    p.add_argument("--dwell-s", dest="tpl_dwell_s", type=float, default=None, metavar="S",
                   help="hover time at each HP in seconds (overrides the template's dwell_s)")
    p.add_argument("--endurance-s", dest="tpl_endurance_s", type=float, default=None, metavar="S",
                   help="the airframe's flight endurance in seconds (overrides the template's endurance_s; its "
                        "reserve_fraction is still kept). HPs that one flight cannot visit within the usable "
                        "endurance are split into sorties, written as uav<sysid>_s<k>.waypoints / .plan")
    p.add_argument("--json", action="store_true", help="print the closing summary as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_site_flags(p)
    add_config_flags(p, FLAGS)
    p.set_defaults(func=run)


def summary(plan, files: list[str], out: str, seconds: float) -> dict:
    """Closing summary of a plan (what ``--json`` prints); figures over every sortie when there are several."""
    from ..plan import flight_time_s
    dep, t = plan.deployment, plan.template
    routes = [s.route for s in plan.sorties]
    times = [max(flight_time_s(p, t, len(s.hps)) for p in s.paths_m) for s in plan.sorties]
    items = {f"uav{sysid}": max(len(s.missions[u].items) for s in plan.sorties)
             for u, sysid in enumerate(plan.formation.sysids)}
    out_d = {
        "out": out, "hps": dep.n_hps, "coverage_rate": round(dep.coverage.rate, 4),
        "covered": int(dep.coverage.covered_count), "users": int(len(plan.site.users)),
        "radius_m": round(plan.radius_m, 1), "radius_altitude_m": plan.coverage_alt_m,
        "coverage_model": "flown", "route_length_m": round(sum(r.length_m for r in routes), 1),
        "route_steps": sum(r.steps for r in routes), "exact_steps": sum(r.exact_steps for r in routes),
        "planner": routes[0].planner, "method": routes[0].method, "legs": leg_sources(routes),
        "flight_time_s": round(max(times), 1),
        "items_per_uav": items,
        "separation_m": round(plan.separation_m, 2) if plan.formation.size > 1 else None, "files": files, "seconds": round(seconds, 2),
        "launch": launch_spots(plan), "warnings": list(plan.site.warnings) + list(plan.notes),
    }
    if getattr(dep, "search", None) is not None:
        out_d["hp_search"] = dep.search.as_dict(timing=True)
    if len(plan.sorties) > 1:
        out_d["sorties"] = {"count": len(plan.sorties), "method": plan.split.method,
                            "flight_time_s": [round(x, 1) for x in times],
                            "usable_endurance_s": round(t.usable_endurance_s, 1)}
    return out_d


def _sorties_line(so: dict) -> str:
    times = ", ".join(f"{x / 60:.1f}" for x in so["flight_time_s"])
    return (f"sorties        {so['count']} ({so['method']}), each within {so['usable_endurance_s'] / 60:.1f} min: "
            f"{times} min; fly them one after the other (--sortie K)\n")


def leg_sources(routes) -> dict[str, int]:
    """How many legs came from where: ``learnt`` (Q-learning's own path), ``exact`` (--planner exact) and
    ``fallback`` (the exact path, because Q-learning did not learn the leg and --fallback exact allowed it)."""
    counts = {"learnt": 0, "exact": 0, "fallback": 0}
    for leg in (leg for route in routes for leg in route.legs):
        counts["fallback" if leg.fallback else "exact" if leg.learned_steps is None else "learnt"] += 1
    return counts


def launch_spots(plan) -> list[dict]:
    """Where each UAV must stand before take-off: lat, lon and its offset from home (east, north, metres)."""
    out = []
    for sysid, role, (e, n) in zip(plan.formation.sysids, plan.formation.roles, plan.spots_m):
        lon, lat = plan.site.frame.to_geodetic(float(e), float(n))
        out.append({"sysid": int(sysid), "role": role, "lat": round(float(lat), 8), "lon": round(float(lon), 8),
                    "east_m": round(float(e), 2), "north_m": round(float(n), 2)})
    return out


def route_source_text(s: dict) -> str:
    """``7 legs learnt by qlutp*`` / ``7 legs exact (--planner exact)`` / ``2 legs learnt by qlearning, 5 ...``."""
    legs = s["legs"]
    parts = []
    if legs["learnt"]:
        parts.append(f"{count(legs['learnt'], 'leg')} learnt by {s['method']}")
    if legs["exact"]:
        parts.append(f"{count(legs['exact'], 'leg')} exact shortest paths (--planner exact)")
    if legs["fallback"]:
        parts.append(f"{count(legs['fallback'], 'leg')} exact fallback ({s['method']} did not learn "
                     f"{'it' if legs['fallback'] == 1 else 'them'})")
    return ", ".join(parts) or "no legs"


def run(args: argparse.Namespace) -> int:
    from ..output import reserve_dir

    t0 = time.perf_counter()
    cfg = config_from_args(args, FLAGS)
    slot = reserve_dir(args.out, force=args.force, inputs=[args.area])   # before any planning
    with slot as folder:
        plan, files = _plan_into(args, cfg, folder)
    s = summary(plan, files, args.out, time.perf_counter() - t0)
    if not args.quiet and not args.json:
        for w in plan.notes:
            print(f"warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(s, indent=2))
    elif not args.quiet:
        print(format_summary(plan, s, args.out, slot.replaces))
    return 0


def _plan_into(args, cfg, folder):
    from ..mission.templates import load_template, override_template
    from ..plan import make_plan
    from ..site import load_site
    from ..writer import write_plan_files

    template = load_template(args.template)
    for flag, key in (("--speed", "cruise_speed_m_s"), ("--dwell-s", "dwell_s"), ("--endurance-s", "endurance_s")):
        template = override_template(template, {key: getattr(args, f"tpl_{key}")}, source=flag)
    bar = ProgressBar("route", unit="legs", quiet=args.quiet or args.json)
    bar.message("reading the site")
    site = load_site(args.area, home=args.home, users=cfg.deploy.users, seed=cfg.seed,
                     repair=not args.strict)
    if cfg.site.dem is not None:
        from ..terrain import with_dem
        bar.message("reading the DEM")
        site = with_dem(site, cfg)
    try:
        site_bytes = Path(args.area).read_bytes()
    except OSError as exc:
        raise InputError(f"{args.area}: cannot read ({exc.strerror})") from None
    if not args.quiet and not args.json:
        for w in site.warnings:
            print(f"warning: {w}", file=sys.stderr)
    bar.message("planning: grids, hovering points")
    def show(what: str, done: int, total: int) -> None:
        bar.unit = "legs" if what == "route" else "steps"
        bar.update(done, total, label=what)

    plan = make_plan(site, cfg, template, args.autopilot, progress=show)
    search = getattr(plan.deployment, "search", None)
    if search is not None and search.note and not args.quiet and not args.json:
        bar.close()
        print(f"warning: {search.note}", file=sys.stderr)
    bar.message("writing")
    files = write_plan_files(plan, folder, site_bytes)
    bar.close()
    return plan, files


def format_summary(plan, s: dict, out: str, replaced: str) -> str:
    """The closing summary printed after the plan is in place."""
    items = ", ".join(f"{k} {v}" for k, v in s["items_per_uav"].items())
    launch = "\n".join(f"  uav{u['sysid']} ({u['role']})  {u['lat']:.7f}, {u['lon']:.7f}  "
                       f"{_offset(u['east_m'], u['north_m'])}" for u in s["launch"])
    return (f"HPs            {s['hps']} (coverage {100 * s['coverage_rate']:.1f} %: {s['covered']}/{s['users']} "
            f"GUs served as flown; r_s = {s['radius_m']:g} m with the head at "
            f"{s['radius_altitude_m']:g} m)\n"
            f"route          {s['route_length_m']:.0f} m, {s['route_steps']} grid steps "
            f"(exact optimum {s['exact_steps']}); {route_source_text(s)}\n"
            f"flight time    {s['flight_time_s'] / 60:.1f} min{' (longest sortie)' if 'sorties' in s else ''} "
            f"at {plan.template.cruise_speed_m_s:g} m/s incl. {plan.template.dwell_s:g} s per HP\n"
            f"items per UAV  {items}\n"
            + (_sorties_line(s["sorties"]) if "sorties" in s else "")
            + (f"separation     {s['separation_m']:.1f} m between the closest two UAV paths\n"
               if s["separation_m"] is not None else "separation     one UAV, nothing to keep apart\n") +
            f"launch spots   place each UAV on its spot before take-off (lat, lon; offset from home)\n{launch}\n"
            f"wrote          {count(len(s['files']), 'file')} to {out}"
            + (f" (replacing {replaced})" if replaced else ""))


def _offset(east: float, north: float) -> str:
    if abs(east) < 0.005 and abs(north) < 0.005:
        return "at home"
    return (f"{abs(east):.1f} m {'east' if east >= 0 else 'west'}, "
            f"{abs(north):.1f} m {'north' if north >= 0 else 'south'} of home")
