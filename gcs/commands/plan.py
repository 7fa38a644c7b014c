"""``gcs plan --area SITE --out DIR``: the product's main job, a flyable mission per UAV."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import InputError
from ..progress import ProgressBar
from ._common import PLAN_FLAGS, add_config_flags, add_site_flags, config_from_args

FLAGS = PLAN_FLAGS + (
    ("--tails", "swarm", "tails", int, "number of tails K (T-UAVs) besides the head (default 4)"),
    ("--formation", "swarm", "shape", str, "formation: ring (default), line, vee, custom"),
    ("--planner", "trajectory", "planner", str, "route planner: qlutp (default) or exact"),
    ("--method", "trajectory", "method", str, "Q-learning variant: qlearning, qlutp, qlutp* (default)"),
    ("--episodes", "trajectory", "episodes", int, "Q-learning episode budget per leg (default 40)"),
    ("--fallback", "trajectory", "fallback", str, "none (default) or exact: use the exact path for a leg "
                                                 "Q-learning did not learn"),
    ("--boundary", "site", "boundary", str, "flight boundary of every leg of every UAV: none (default: only "
                                            "obstacles and no-fly zones; a warning gives the share flown outside "
                                            "the area), area, or M = the area grown by M metres; the launch zone "
                                            "around home is always allowed"),
)


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="plan the swarm's missions for a site and write them",
                       description="Turn a site into one flyable mission per UAV: .waypoints and .plan files, "
                                   "manifest.json, plan.geojson (DESIGN.md §4).")
    p.add_argument("--area", required=True, metavar="SITE.geojson", help="the site file")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (replaced atomically)")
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
        "radius_m": round(plan.radius_m, 1), "route_length_m": round(sum(r.length_m for r in routes), 1),
        "route_steps": sum(r.steps for r in routes), "exact_steps": sum(r.exact_steps for r in routes),
        "planner": routes[0].planner, "method": routes[0].method, "flight_time_s": round(max(times), 1),
        "items_per_uav": items,
        "separation_m": round(plan.separation_m, 2) if plan.formation.size > 1 else None, "files": files, "seconds": round(seconds, 2),
    }
    if len(plan.sorties) > 1:
        out_d["sorties"] = {"count": len(plan.sorties), "method": plan.split.method,
                            "flight_time_s": [round(x, 1) for x in times],
                            "usable_endurance_s": round(t.usable_endurance_s, 1)}
    return out_d


def _sorties_line(so: dict) -> str:
    times = ", ".join(f"{x / 60:.1f}" for x in so["flight_time_s"])
    return (f"sorties        {so['count']} ({so['method']}), each within {so['usable_endurance_s'] / 60:.1f} min: "
            f"{times} min; fly them one after the other (--sortie K)\n")


def run(args: argparse.Namespace) -> int:
    from ..mission.templates import load_template, override_template
    from ..plan import make_plan
    from ..site import load_site
    from ..writer import write_plan_dir

    t0 = time.perf_counter()
    cfg = config_from_args(args, FLAGS)
    template = load_template(args.template)
    for flag, key in (("--speed", "cruise_speed_m_s"), ("--dwell-s", "dwell_s"), ("--endurance-s", "endurance_s")):
        template = override_template(template, {key: getattr(args, f"tpl_{key}")}, source=flag)
    bar = ProgressBar("route", unit="legs", quiet=args.quiet or args.json)
    bar.message("reading the site")
    site = load_site(args.area, home=args.home, users=cfg.deploy.users, seed=cfg.seed,
                     repair=not args.strict)
    try:
        site_bytes = Path(args.area).read_bytes()
    except OSError as exc:
        raise InputError(f"{args.area}: cannot read ({exc.strerror})") from None
    if not args.quiet and not args.json:
        for w in site.warnings:
            print(f"warning: {w}", file=sys.stderr)
    bar.message("planning: grids, hovering points")
    plan = make_plan(site, cfg, template, args.autopilot,
                     progress=lambda what, done, total: bar.update(done, total, label=what))
    bar.message("writing")
    files = write_plan_dir(plan, args.out, site_bytes)
    bar.close()
    s = summary(plan, files, args.out, time.perf_counter() - t0)
    s["warnings"] = list(site.warnings) + list(plan.notes)
    if not args.quiet and not args.json:
        for w in plan.notes:
            print(f"warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(s, indent=2))
    elif not args.quiet:
        items = ", ".join(f"{k} {v}" for k, v in s["items_per_uav"].items())
        print(f"HPs            {s['hps']} (coverage {100 * s['coverage_rate']:.1f} %: {s['covered']}/{s['users']} "
              f"GUs within r_s = {s['radius_m']:g} m)\n"
              f"route          {s['route_length_m']:.0f} m, {s['route_steps']} grid steps "
              f"(exact optimum {s['exact_steps']}), {s['planner']}/{s['method']}\n"
              f"flight time    {s['flight_time_s'] / 60:.1f} min{' (longest sortie)' if 'sorties' in s else ''} "
              f"at {plan.template.cruise_speed_m_s:g} m/s "
              f"incl. {plan.template.dwell_s:g} s per HP\n"
              f"items per UAV  {items}\n"
              + (_sorties_line(s["sorties"]) if "sorties" in s else "")
              + (f"separation     {s['separation_m']:.1f} m between the closest two UAV paths\n"
                 if s["separation_m"] is not None else "separation     one UAV, nothing to keep apart\n") +
              f"wrote          {len(files)} files to {args.out}")
    return 0
