"""``gcs abort DIR --connect URL … [--action hold|land|rtl]``: stop a flight safely, every vehicle at once.

``hold`` (the default) stops each flying vehicle where it is (ArduCopter BRAKE, PX4 AUTO.LOITER);
``land`` lands it where it is; ``rtl`` returns it home in a straight line, allowed only when the
manifest says every straight line home is clear (``mission.return`` = "rtl", decided by `gcs plan`).
A vehicle armed on the ground is disarmed; a disarmed one is left alone.  Each mode change is
confirmed from the vehicle's HEARTBEAT; exit 1 if any vehicle was not confirmed (or not found).
"""

from __future__ import annotations

import sys
import threading
import time

from ..errors import ConfigError, GcsError
from ..link.autopilot import autopilot_for
from ..link.connection import m
from ..link.flight import command
from ..link.telemetry import LANDED_M
from ._vehicles import add_link_flags, add_sortie_flag, link_config, open_links, read_plan_uavs

CONFIRM_S = 5.0


def add_parser(sub) -> None:
    p = sub.add_parser("abort", help="stop a flight: hold (default), land or rtl, every vehicle at once",
                       description="Stop every vehicle of a plan that is flying: hold position (default), land "
                                   "where it is, or return home (rtl: only when the manifest says every straight "
                                   "line home is clear). Vehicles armed on the ground are disarmed.")
    p.add_argument("dir", metavar="DIR", help="the plan directory being flown")
    add_link_flags(p)
    add_sortie_flag(p, "abort")
    p.add_argument("--action", choices=("hold", "land", "rtl"), default="hold",
                   help="hold (default): stop and hold position; land: land where it is; rtl: return home")
    p.set_defaults(func=run)


def _rtl_allowed(directory, sortie) -> bool:
    from .fly import _manifest
    return _manifest(directory, sortie).get("mission", {}).get("return") == "rtl"


def _position(link, sysid: int, autopilot, timeout_s: float = 2.0):
    with link.subscribe(sysid, ("GLOBAL_POSITION_INT",)) as sub:
        autopilot.request_streams(link, sysid)
        end = time.monotonic() + timeout_s
        while (msg := sub.get(end - time.monotonic())) is not None:
            if msg.lat or msg.lon:
                return msg.relative_alt / 1000.0
    return None


def abort_one(link, sysid: int, action: str) -> tuple[bool, str]:
    """(confirmed, what was done) for one vehicle."""
    info = link.vehicles[sysid]
    ap = autopilot_for(info.autopilot_name)
    if not info.armed:
        return True, "disarmed: left alone"
    alt = _position(link, sysid, ap)
    if alt is not None and alt < LANDED_M:
        command(link, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="DISARM")
        return True, "armed on the ground: disarmed"
    ap.set_action(link, sysid, action, command)
    want = ap.action_mode(action)
    end = time.monotonic() + CONFIRM_S
    while time.monotonic() < end:
        now = link.vehicles[sysid]
        if now.custom_mode == want and now.last_heartbeat > time.monotonic() - CONFIRM_S:
            where = f" at {alt:.1f} m" if alt is not None else ""
            return True, {"hold": "holding", "land": "landing where it is", "rtl": "returning home"}[action] + where
        time.sleep(0.05)
    return False, f"mode change accepted but the HEARTBEAT does not confirm it within {CONFIRM_S:g} s"


def run(args) -> int:
    if args.action == "rtl" and not _rtl_allowed(args.dir, args.sortie):
        raise ConfigError(f"--action rtl: {args.dir}/manifest.json does not say every straight line home is clear "
                          "(mission.return is not \"rtl\"); a straight-line return could cross an obstacle — use "
                          "--action hold (default) or --action land")
    _autopilot, uavs = read_plan_uavs(args.dir, args.sortie)
    by_sysid, links = open_links(args, [u.sysid for u in uavs], link_config(args), missing_ok=True)
    rows: dict[int, tuple[bool, str]] = {}
    try:
        def one(s: int) -> None:
            try:
                rows[s] = abort_one(by_sysid[s], s, args.action)
            except GcsError as exc:
                rows[s] = False, str(exc).removeprefix(f"sysid {s}: ")
        threads = [threading.Thread(target=one, args=(s,), name=f"abort {s}") for s in by_sysid]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        for lk in links:
            lk.close()
    for u in uavs:
        ok, what = rows.get(u.sysid, (False, "not found on any link (no HEARTBEAT)"))
        print(f"sysid {u.sysid}: {'ok' if ok else 'FAILED'}: {what}", flush=True)
    failed = [u.sysid for u in uavs if not rows.get(u.sysid, (False,))[0]]
    if failed:
        print(f"gcs: error: abort not confirmed for sysid {', '.join(map(str, failed))}", file=sys.stderr)
    return 1 if failed else 0
