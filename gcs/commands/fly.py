"""``gcs fly DIR --connect URL …``: check the vehicles, wait until they are ready, start each, follow to landing.

Before anything flies: every vehicle's autopilot matches the plan's, holds exactly its mission, has the
parameters the plan depends on, and (once its position is known) stands on its launch spot.  Then
each vehicle is started in launch order and followed to landing, watching C3 (head–tail within r_ij);
a summary table ends it.  Ctrl-C stops following and changes nothing in the air.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

from ..errors import ConfigError, GcsError, LinkError, SafetyError, VerifyError
from ..link import SwarmFlight, download_mission, verify_mission
from ..link.connection import m
from ._c3 import C3Watch
from ._vehicles import (ProgressBars, add_link_flags, add_sortie_flag, check_autopilots, link_args, link_config,
                        open_links, read_plan_uavs)


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="fly an uploaded plan: check, wait until ready, arm, start, follow until landed",
                       description="Check every vehicle (autopilot, mission on board, parameters, launch spot), "
                                   "wait until each is ready (GPS fix, EKF, pre-arm), arm and start each in "
                                   "launch order, and follow the swarm until every vehicle has landed, reporting "
                                   "each hovering point (HP) reached and any breach of C3. Exit 1 if any vehicle "
                                   "did not complete its mission. Ctrl-C stops following and changes nothing "
                                   "in the air (use gcs abort).")
    p.add_argument("dir", metavar="DIR", help="the plan directory that was uploaded")
    add_link_flags(p)
    add_sortie_flag(p, "fly")
    p.add_argument("--timeout-s", type=float, default=3600.0, help="give up following after this (default 3600)")
    p.add_argument("--ready-timeout-s", type=float, default=120.0,
                   help="wait this long for every vehicle to be ready to arm (default 120)")
    p.add_argument("--spot-tolerance-m", type=float, default=None,
                   help="each vehicle must stand this close to its planned launch spot (m; default: the plan's "
                        "manifest limits.launch_tolerance_m, derived from its separation, clearance and fence "
                        f"margins; {FALLBACK_TOLERANCE_M:g} m for a manifest without it); may only be lowered")
    p.add_argument("--set-params", action="store_true",
                   help="set the vehicle parameters the plan needs (then read them back) instead of refusing")
    p.set_defaults(func=run)


def geodesic_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """WGS 84 geodesic distance in metres (pyproj)."""
    from pyproj import Geod
    return float(Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)[2])


#: launch-spot tolerance (m) for a plan directory whose manifest does not state one (written by hand)
FALLBACK_TOLERANCE_M = 5.0


def spot_tolerance_m(manifest: dict, requested: float | None) -> float:
    """The launch-spot tolerance (m): the plan's ``limits.launch_tolerance_m`` (gcs/launch.py), or ``requested``
    if smaller; a larger request is refused — it would let a vehicle eat the margins the plan checked."""
    import math
    plan = (manifest.get("limits") or {}).get("launch_tolerance_m")
    if requested is not None and not (math.isfinite(requested) and requested >= 0):
        raise ConfigError(f"--spot-tolerance-m {requested!r}: give a distance in metres >= 0")
    if not isinstance(plan, (int, float)) or isinstance(plan, bool):
        return FALLBACK_TOLERANCE_M if requested is None else requested
    if requested is not None and requested > plan + 1e-9:
        raise ConfigError(f"--spot-tolerance-m {requested:g} m is more than the plan allows ({plan:g} m, manifest "
                          "limits.launch_tolerance_m): a vehicle that far off its spot could eat the separation, "
                          "clearance or fence margin the plan checked; re-plan with a wider swarm.launch_spacing_m")
    return float(plan if requested is None else requested)


def check_on_spot(uav, pos, tolerance_m: float) -> None:
    """Refuse to fly a vehicle that does not stand at its launch spot (its mission's home item).

    The missions climb vertically from their own spots, which keep the swarm's climb columns apart;
    a vehicle armed elsewhere would fly its first leg from the wrong place.
    """
    home = uav.mission.home
    if home is None or pos is None:
        return
    lat, lon, alt = pos[:3]
    d = geodesic_m(lat, lon, home.lat_deg, home.lon_deg)
    if d > tolerance_m or alt > 2.0:
        raise SafetyError(f"sysid {uav.sysid}: stands {d:.1f} m from its launch spot ({home.lat_deg:.7f}, "
                          f"{home.lon_deg:.7f}) at {alt:.1f} m: place it there on the ground before flying "
                          f"(manifest.json uavs[].launch); the plan allows {tolerance_m:g} m")


def _hp_seqs(uav) -> list[int]:
    return [it.seq for it in uav.mission.items if it.command == m.MAV_CMD_NAV_LOITER_TIME]


def _summary(uavs, logs) -> list[str]:
    rows = [f"{'sysid':>5}  {'role':<4}  {'HPs':>5}  {'flight':>8}  {'max alt':>8}  result"]
    for u in uavs:
        log = logs[u.sysid]
        hps = _hp_seqs(u)
        got = sum(1 for s in hps if s in log.reached)
        ft = f"{log.flight_time_s:.1f} s" if log.flight_time_s is not None else "-"
        result = "landed" if log.landed and got == len(hps) else (log.error or "landed").removeprefix(
            f"sysid {u.sysid}: ")
        if log.landed and got < len(hps):
            result = f"landed, {len(hps) - got} HP(s) not reached"
        rows.append(f"{u.sysid:>5}  {u.role:<4}  {got:>2}/{len(hps):<2}  {ft:>8}  {log.max_alt_m:>6.1f} m  {result}")
    return rows


def _complete(u, log) -> bool:
    return log.landed and all(s in log.reached for s in _hp_seqs(u))


def _manifest(directory, sortie: int | None = None) -> dict:
    """The (sortie's) manifest; {} if unreadable (read_plan_uavs has already said why)."""
    from ..sortie_files import sortie_manifest
    try:
        return sortie_manifest(json.loads((Path(directory) / "manifest.json").read_text(encoding="utf-8")), sortie)
    except (OSError, ValueError, GcsError):
        return {}


def preflight(args, autopilot: str, uavs, by_sysid, cfg) -> None:
    """Autopilot, mission on board, parameters: refuse (GcsError) before anything is armed."""
    from ._params import check_params
    check_autopilots(autopilot, uavs, by_sysid)
    for u in uavs:
        back = download_mission(by_sysid[u.sysid], u.sysid)
        report = verify_mission(u.mission.items, back, by_sysid[u.sysid].vehicles[u.sysid].autopilot_name,
                                alt_tolerance_m=cfg.alt_tolerance_m)
        if not report.ok:
            raise VerifyError(f"sysid {u.sysid}: {report.summary()} — not flying; run `gcs upload` first")
    check_params(_manifest(args.dir, args.sortie), uavs, by_sysid, set_them=args.set_params,
                 say=None if args.quiet else print)


def run(args) -> int:
    autopilot, uavs = read_plan_uavs(args.dir, args.sortie)
    manifest = _manifest(args.dir, args.sortie)
    tolerance = spot_tolerance_m(manifest, args.spot_tolerance_m)
    cfg = link_config(args)
    by_sysid, links = open_links(args, [u.sysid for u in uavs], cfg)
    hp_of = {u.sysid: {seq: k + 1 for k, seq in enumerate(_hp_seqs(u))} for u in uavs}
    lock = threading.Lock()

    def say(text: str) -> None:
        with lock:
            print(text, flush=True)

    def on_event(sysid: int, kind: str, value: int) -> None:
        if kind == "reached" and value in hp_of[sysid]:
            say(f"sysid {sysid}: HP {hp_of[sysid][value]} reached (item {value})")
        elif kind == "reached" and not args.quiet:
            say(f"sysid {sysid}: item {value} reached")
        elif kind == "landed":
            say(f"sysid {sysid}: landed")
        elif kind == "disarmed":
            say(f"sysid {sysid}: DISARMED before completing its mission (last item reached: {value})")
    flight = started = None
    starting_done = False
    try:
        preflight(args, autopilot, uavs, by_sysid, cfg)
        flight = SwarmFlight(by_sysid, on_event)
        wait_ready(flight, uavs, args)
        tel = flight.telemetry()
        for u in uavs:
            check_on_spot(u, tel[u.sysid].position, tolerance)
        started = []
        flight_started = flight.start([u.sysid for u in uavs], on_started=lambda s, dt: (
            started.append(s), say(f"sysid {s}: armed and started ({dt:.1f} s)")))
        starting_done = True
        watch = _c3_watch(uavs, manifest, say)
        flight.follow(flight_started, args.timeout_s, watch=watch.update if watch else None)
        logs = flight.logs(args.timeout_s)
    except KeyboardInterrupt:
        starting = None
        if started is not None and not starting_done:     # interrupted between two vehicles' starts
            starting = next((u.sysid for u in uavs if u.sysid not in started), None)
        _interrupted(args, started or [], starting)
        return 130
    except GcsError:
        raise
    finally:
        if flight is not None:
            flight.close()
        for lk in links:
            lk.close()
    for line in _summary(uavs, logs) + (watch.summary() if watch else []):
        say(line)
    failed = [logs[u.sysid].error or f"sysid {u.sysid}: HPs not all reached" for u in uavs
              if not _complete(u, logs[u.sysid])]
    if flight.errors and len(flight_started) < len(uavs):
        left = [u.sysid for u in uavs if u.sysid not in flight_started]
        failed.append(f"sysid {', '.join(map(str, left))} not started")
    for text in dict.fromkeys(failed):
        print(f"gcs: error: {text}", file=sys.stderr)
    return 1 if failed else 0


def _c3_watch(uavs, manifest, say) -> C3Watch | None:
    heads = [u.sysid for u in uavs if u.role == "head"]
    r = manifest.get("limits", {}).get("a2a_range_m")
    if len(heads) != 1 or not r:
        return None
    return C3Watch(heads[0], [u.sysid for u in uavs if u.role != "head"], float(r), say)


def wait_ready(flight: SwarmFlight, uavs, args) -> None:
    """Wait for every vehicle, one progress line each (redrawn on a terminal, printed on change otherwise)."""
    bars = ProgressBars([u.sysid for u in uavs], args.quiet)
    shown: dict[int, str] = {}
    t0 = time.monotonic()

    def progress(state) -> None:
        for s, r in state.items():
            note = ("ready: " if r.ready else "waiting: ") + r.note
            bars.update(s, int(r.ready), 1, note)
            if not bars.on and not args.quiet and shown.get(s) != note:
                shown[s] = note
                print(f"sysid {s}: {note} ({time.monotonic() - t0:.1f} s)", flush=True)
    try:
        flight.wait_ready(args.ready_timeout_s, progress)
    finally:
        bars.close()


def _interrupted(args, started: list[int], starting: int | None) -> None:
    """Ctrl-C: nothing is sent; say which vehicles fly on and how to stop them."""
    connect = " ".join(link_args(args) + ([f"--sortie {args.sortie}"] if args.sortie else []))
    lines = []
    if started:
        lines.append(f"gcs fly: interrupted — stopped following. Nothing was sent to the vehicles: sysid "
                     f"{', '.join(map(str, started))} fly on with their missions.")
    else:
        lines.append("gcs fly: interrupted before any vehicle was started; nothing more was sent.")
    if starting is not None:
        lines.append(f"sysid {starting} was being started: if it armed, it stands armed on the ground and "
                     "disarms itself after DISARM_DELAY s (or disarm it with the command below).")
    if started or starting is not None:
        lines.append(f"To stop them: gcs abort {args.dir} {connect} [--action hold|land|rtl] (hold by default)")
    print("\n".join(lines), file=sys.stderr, flush=True)
