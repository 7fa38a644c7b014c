"""Fly uploaded missions: AUTO, arm, MISSION_START, then follow each vehicle until it lands.

Commands go as COMMAND_LONG and are resent (``confirmation`` counting up) until a COMMAND_ACK,
within the LinkConfig's timeouts.  Following a vehicle reads MISSION_ITEM_REACHED,
MISSION_CURRENT, GLOBAL_POSITION_INT and HEARTBEAT; it has landed once it was armed and its
HEARTBEAT says disarmed again (ArduPilot disarms after touchdown), or PX4-style when it is on
the ground at the end of the mission.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from ..errors import LinkError
from .connection import Link, m
from .mission_protocol import ready_vehicle

#: (sysid, kind, value): kind "reached" (seq), "current" (seq), "landed" (seq of the last item reached)
FlightEvent = Callable[[int, str, int], None]
COPTER_AUTO = m.COPTER_MODE_AUTO
#: PX4 custom modes: main mode in bits 16–23, sub mode in bits 24–31 (px4_custom_mode.h)
PX4_MAIN_AUTO, PX4_SUB_MISSION = 4, 4
PX4_AUTO_MISSION = (PX4_MAIN_AUTO << 16) | (PX4_SUB_MISSION << 24)


@dataclass
class FlightLog:
    """What one vehicle did: items reached (seq, in order), highest altitude (m above home), landed or not."""

    sysid: int
    reached: list[int] = field(default_factory=list)
    max_alt_m: float = 0.0
    last_position: tuple[float, float, float] | None = None   # lat, lon (deg), alt above home (m)
    landed: bool = False
    elapsed_s: float = 0.0
    error: str | None = None


def command(link: Link, sysid: int, cmd: int, *params: float, what: str = "") -> None:
    """Send COMMAND_LONG ``cmd`` until it is acknowledged; LinkError unless MAV_RESULT_ACCEPTED."""
    cfg = link.config
    info = link.wait_heartbeat(sysid, cfg.heartbeat_timeout_s)
    p = list(params) + [0.0] * (7 - len(params))
    name = what or m.enums["MAV_CMD"][cmd].name
    with link.subscribe(sysid, ("COMMAND_ACK",)) as sub:
        for confirmation in range(cfg.max_retries + 1):
            link.send(m.MAVLink_command_long_message(sysid, info.compid, cmd, min(confirmation, 255), *p))
            deadline = time.monotonic() + cfg.timeout_s
            while (msg := sub.get(deadline - time.monotonic())) is not None:
                if msg.command != cmd:
                    continue
                if msg.result == m.MAV_RESULT_ACCEPTED:
                    return
                if msg.result == m.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + cfg.timeout_s
                    continue
                result = m.enums["MAV_RESULT"][msg.result].name
                raise LinkError(f"sysid {sysid}: {name} refused ({result}) — check the vehicle's state "
                                "(pre-arm checks, mode, mission on board)")
    raise LinkError(link.no_answer(sysid, f"no COMMAND_ACK to {name} after {cfg.max_retries + 1} tries"))


def start_mission(link: Link, sysid: int) -> None:
    """Switch to AUTO, arm and start the mission from its first item."""
    info = ready_vehicle(link, sysid)
    if info.autopilot_name == "px4":
        start_px4_mission(link, sysid)
        return
    command(link, sysid, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_AUTO, what="AUTO mode")
    command(link, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="ARM")
    command(link, sysid, m.MAV_CMD_MISSION_START, 0, 0, what="MISSION_START")


def start_px4_mission(link: Link, sysid: int, ready_timeout_s: float | None = None) -> None:
    """PX4: AUTO.MISSION (DO_SET_MODE param1 = custom-mode flag, param2 = main mode, param3 = sub mode),
    then arm, which takes off at once; an arming refused while the estimator settles ("heading estimate
    not stable", the first ~5 s) is retried for up to ``ready_timeout_s`` (default: the boot wait)."""
    command(link, sysid, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_MAIN_AUTO,
            PX4_SUB_MISSION, what="AUTO.MISSION mode")
    end = time.monotonic() + (link.config.boot_wait_s if ready_timeout_s is None else ready_timeout_s)
    while True:
        try:
            command(link, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="ARM")
            return
        except LinkError:
            if time.monotonic() >= end:
                raise
            time.sleep(0.5)


def position(link: Link, sysid: int, timeout_s: float = 3.0) -> tuple[float, float, float]:
    """The vehicle's (lat, lon, alt above home) from its next GLOBAL_POSITION_INT; LinkError if none comes."""
    with link.subscribe(sysid, ("GLOBAL_POSITION_INT",)) as sub:
        msg = sub.get(timeout_s)
    if msg is None:
        raise LinkError(f"sysid {sysid}: no GLOBAL_POSITION_INT within {timeout_s:g} s: is the vehicle's GPS "
                        "ready and its position stream on?")
    return msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0


def follow(link: Link, sysid: int, timeout_s: float, on_event: FlightEvent | None = None, *,
           start: bool = False) -> FlightLog:
    """Follow a vehicle (``start``: start its mission first) until it has landed or ``timeout_s`` passed."""
    log = FlightLog(sysid)
    t0 = time.monotonic()
    was_armed = False
    types = ("MISSION_ITEM_REACHED", "MISSION_CURRENT", "GLOBAL_POSITION_INT", "HEARTBEAT")
    with link.subscribe(sysid, types) as sub:
        if start:
            start_mission(link, sysid)
        while time.monotonic() - t0 < timeout_s:
            msg = sub.get(0.5)
            if msg is None:
                if link.closed:
                    log.error = f"sysid {sysid}: link closed while flying ({link.error})"
                    break
                continue
            kind = msg.get_type()
            if kind == "MISSION_ITEM_REACHED":
                if not log.reached or log.reached[-1] != msg.seq:
                    log.reached.append(msg.seq)
                    if on_event:
                        on_event(sysid, "reached", msg.seq)
            elif kind == "MISSION_CURRENT" and on_event:
                on_event(sysid, "current", msg.seq)
            elif kind == "GLOBAL_POSITION_INT":
                alt = msg.relative_alt / 1000.0
                log.max_alt_m = max(log.max_alt_m, alt)
                log.last_position = (msg.lat / 1e7, msg.lon / 1e7, alt)
            elif kind == "HEARTBEAT" and msg.type != m.MAV_TYPE_GCS:
                armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
                was_armed |= armed
                low = log.last_position is not None and log.last_position[2] < 0.5
                if was_armed and not armed and low:
                    log.landed = True
                    if on_event:
                        on_event(sysid, "landed", log.reached[-1] if log.reached else -1)
                    break
    log.elapsed_s = time.monotonic() - t0
    if not log.landed and log.error is None:
        log.error = (f"sysid {sysid}: not landed after {timeout_s:g} s (last item reached: "
                     f"{log.reached[-1] if log.reached else 'none'})")
    return log


def fly_swarm(links: dict[int, Link], timeout_s: float, on_event: FlightEvent | None = None) -> dict[int, FlightLog]:
    """Start every vehicle (sysid → link), all at once, and follow each until it lands."""
    logs: dict[int, FlightLog] = {}
    lock = threading.Lock()

    def one(sysid: int, link: Link) -> None:
        try:
            log = follow(link, sysid, timeout_s, on_event, start=True)
        except LinkError as exc:
            log = FlightLog(sysid, error=str(exc))
        with lock:
            logs[sysid] = log
    threads = [threading.Thread(target=one, args=item, name=f"fly {item[0]}") for item in links.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return dict(sorted(logs.items()))
