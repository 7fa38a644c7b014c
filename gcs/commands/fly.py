"""``gcs fly DIR --connect URL …``: check each vehicle holds its mission, start them all, follow to landing."""

from __future__ import annotations

import sys
import threading

from ..errors import ConfigError, GcsError, SafetyError, VerifyError
from ..link import download_mission, fly_swarm, verify_mission
from ..link.flight import position
from ..link.connection import m
from ._vehicles import add_link_flags, add_sortie_flag, link_config, open_links, read_plan_uavs


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="fly an uploaded plan: verify, arm, start, follow until landed",
                       description="Read back and verify every vehicle's mission, then switch each to AUTO, arm it, "
                                   "start its mission and follow the swarm until every vehicle has landed, "
                                   "reporting each hovering point (HP) reached.")
    p.add_argument("dir", metavar="DIR", help="the plan directory that was uploaded")
    add_link_flags(p)
    add_sortie_flag(p, "fly")
    p.add_argument("--timeout-s", type=float, default=3600.0, help="give up following after this (default 3600)")
    p.add_argument("--spot-tolerance-m", type=float, default=None,
                   help="each vehicle must stand this close to its planned launch spot (m; default: the plan's "
                        "manifest limits.launch_tolerance_m, derived from its separation, clearance and fence "
                        f"margins; {FALLBACK_TOLERANCE_M:g} m for a manifest without it); may only be lowered")
    p.set_defaults(func=run)


#: launch-spot tolerance (m) for a plan directory whose manifest does not state one (written by hand)
FALLBACK_TOLERANCE_M = 5.0


def spot_tolerance_m(plan_dir, requested: float | None) -> float:
    """The launch-spot tolerance (m): the plan's ``limits.launch_tolerance_m`` (gcs/launch.py), or ``requested``
    if smaller; a larger request is refused — it would let a vehicle eat the margins the plan checked."""
    import json
    import math
    from pathlib import Path

    try:
        limits = json.loads((Path(plan_dir) / "manifest.json").read_text(encoding="utf-8")).get("limits") or {}
    except (OSError, ValueError):
        limits = {}
    plan = limits.get("launch_tolerance_m")
    if requested is not None and not (math.isfinite(requested) and requested >= 0):
        raise ConfigError(f"--spot-tolerance-m {requested!r}: give a distance in metres >= 0")
    if not isinstance(plan, (int, float)) or isinstance(plan, bool):
        return FALLBACK_TOLERANCE_M if requested is None else requested
    if requested is not None and requested > plan + 1e-9:
        raise ConfigError(f"--spot-tolerance-m {requested:g} m is more than the plan allows ({plan:g} m, manifest "
                          "limits.launch_tolerance_m): a vehicle that far off its spot could eat the separation, "
                          "clearance or fence margin the plan checked; re-plan with a wider swarm.launch_spacing_m")
    return float(plan if requested is None else requested)


def check_on_spot(link, uav, tolerance_m: float) -> None:
    """Refuse to fly a vehicle that does not stand at its launch spot (its mission's home item).

    The missions climb vertically from their own spots, which keep the swarm's climb columns apart;
    a vehicle armed elsewhere would fly its first leg from the wrong place.
    """
    home = uav.mission.home
    if home is None:
        return
    lat, lon, alt = position(link, uav.sysid)
    d = geodesic_m(lat, lon, home.lat_deg, home.lon_deg)
    if d > tolerance_m or alt > 2.0:
        raise SafetyError(f"sysid {uav.sysid}: stands {d:.1f} m from its launch spot ({home.lat_deg:.7f}, "
                          f"{home.lon_deg:.7f}) at {alt:.1f} m: place it there on the ground before flying "
                          f"(manifest.json uavs[].launch); the plan allows {tolerance_m:g} m")


def geodesic_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """WGS 84 geodesic distance in metres (pyproj)."""
    from pyproj import Geod
    return float(Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)[2])


def run(args) -> int:
    _autopilot, uavs = read_plan_uavs(args.dir, args.sortie)
    tolerance = spot_tolerance_m(args.dir, args.spot_tolerance_m)
    cfg = link_config(args)
    by_sysid, links = open_links(args, [u.sysid for u in uavs], cfg)
    hp_of: dict[int, dict[int, int]] = {}      # sysid -> seq of a NAV_LOITER_TIME -> HP number (1-based)
    for u in uavs:
        loiters = [it.seq for it in u.mission.items if it.command == m.MAV_CMD_NAV_LOITER_TIME]
        hp_of[u.sysid] = {seq: k + 1 for k, seq in enumerate(loiters)}
    lock = threading.Lock()

    def on_event(sysid: int, kind: str, value: int) -> None:
        with lock:
            if kind == "reached" and value in hp_of[sysid]:
                print(f"sysid {sysid}: HP {hp_of[sysid][value]} reached (item {value})", flush=True)
            elif kind == "reached" and not args.quiet:
                print(f"sysid {sysid}: item {value} reached", flush=True)
            elif kind == "landed":
                print(f"sysid {sysid}: landed", flush=True)
    try:
        for u in uavs:
            back = download_mission(by_sysid[u.sysid], u.sysid)
            report = verify_mission(u.mission.items, back, by_sysid[u.sysid].vehicles[u.sysid].autopilot_name,
                                    alt_tolerance_m=cfg.alt_tolerance_m)
            if not report.ok:
                raise VerifyError(f"sysid {u.sysid}: {report.summary()} — not flying; run `gcs upload` first")
            check_on_spot(by_sysid[u.sysid], u, tolerance)
        logs = fly_swarm(by_sysid, args.timeout_s, on_event)
    except GcsError:
        raise
    finally:
        for lk in links:
            lk.close()
    failed = [log.error for log in logs.values() if not log.landed]
    for text in failed:
        print(f"gcs: error: {text}", file=sys.stderr)
    return 1 if failed else 0
