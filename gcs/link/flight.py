"""Fly uploaded missions: ask for telemetry, wait until every vehicle is ready, start each, follow to landing.

:class:`SwarmFlight` does it in steps the CLI can show and interrupt: :meth:`~SwarmFlight.wait_ready`
(GPS fix, EKF position, pre-arm; bounded), :meth:`~SwarmFlight.start` (each vehicle armed and
started promptly, in launch order, by its :class:`~gcs.link.autopilot.Autopilot`: on ArduCopter
GUIDED -> arm -> AUTO -> MISSION_START, since an armed copter that does not take off disarms
after DISARM_DELAY), :meth:`~SwarmFlight.follow` (until every started vehicle has ended), then
:meth:`~SwarmFlight.logs`.  Commands go as COMMAND_LONG, resent (``confirmation`` counting up) until
a COMMAND_ACK, within the LinkConfig's timeouts.  Nothing here is sent in the air except by
:meth:`start`: stopping a SwarmFlight (or Ctrl-C) leaves every vehicle flying its mission.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from ..errors import LinkError
from .autopilot import Autopilot, Readiness, autopilot_for
from .connection import Link, m
from .telemetry import FlightEvent, Telemetry, Tracker
from .transfer import ready_vehicle


@dataclass
class FlightLog:
    """What one vehicle did: items reached (seq, in order), highest altitude (m above home), how it ended."""

    sysid: int
    reached: list[int] = field(default_factory=list)
    max_alt_m: float = 0.0
    last_position: tuple[float, float, float] | None = None   # lat, lon (deg), alt above home (m)
    landed: bool = False
    elapsed_s: float = 0.0
    error: str | None = None
    flight_time_s: float | None = None
    started: bool = False


def command(link: Link, sysid: int, cmd: int, *params: float, what: str = "") -> None:
    """Send COMMAND_LONG ``cmd`` until it is acknowledged; LinkError unless MAV_RESULT_ACCEPTED."""
    cfg = link.config
    info = link.wait_heartbeat(sysid, cfg.heartbeat_timeout_s)
    p = list(params) + [0.0] * (7 - len(params))
    name = what or m.enums["MAV_CMD"][cmd].name
    n_texts = len(link.texts[sysid])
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
                time.sleep(0.05)          # the vehicle's reason comes as STATUSTEXT, often just after
                texts = list(link.texts[sysid])[n_texts:]
                said = f' (vehicle says: "{texts[-1]}")' if texts else ""
                raise LinkError(f"sysid {sysid}: {name} refused ({result}){said} — check the vehicle's state "
                                "(pre-arm checks, mode, mission on board)")
    raise LinkError(link.no_answer(sysid, f"no COMMAND_ACK to {name} after {cfg.max_retries + 1} tries"))


def position(link: Link, sysid: int, timeout_s: float = 3.0) -> tuple[float, float, float]:
    """The vehicle's (lat, lon, alt above home) from its next GLOBAL_POSITION_INT; LinkError if none comes."""
    autopilot = autopilot_for(link.vehicles[sysid].autopilot_name) if sysid in link.vehicles else Autopilot()
    with link.subscribe(sysid, ("GLOBAL_POSITION_INT",)) as sub:
        autopilot.request_streams(link, sysid)
        end = time.monotonic() + timeout_s
        while (msg := sub.get(end - time.monotonic())) is not None:
            if msg.lat or msg.lon:
                return msg.lat / 1e7, msg.lon / 1e7, msg.relative_alt / 1000.0
    raise LinkError(f"sysid {sysid}: no GLOBAL_POSITION_INT with a position within {timeout_s:g} s: is the "
                    "vehicle's GPS ready and its position stream on?")


class SwarmFlight:
    """One flight of several vehicles (sysid -> link); see the module docstring.  Close it when done."""

    def __init__(self, links: dict[int, Link], on_event: FlightEvent | None = None) -> None:
        self.links = links
        self.autopilots: dict[int, Autopilot] = {}
        for s, lk in links.items():
            info = ready_vehicle(lk, s)
            self.autopilots[s] = autopilot_for(info.autopilot_name)
        self.trackers = {s: Tracker(lk, s, self.autopilots[s], on_event).start() for s, lk in links.items()}
        self.errors: dict[int, str] = {}
        self.t0 = time.monotonic()

    def telemetry(self) -> dict[int, Telemetry]:
        return {s: tr.snapshot() for s, tr in self.trackers.items()}

    def readiness(self) -> dict[int, Readiness]:
        return {s: self.autopilots[s].readiness(t) for s, t in self.telemetry().items()}

    def wait_ready(self, timeout_s: float, progress: Callable[[dict[int, Readiness]], None] | None = None,
                   poll_s: float = 0.1) -> dict[int, Readiness]:
        """Wait until every vehicle is ready; LinkError naming those that are not after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            state = self.readiness()
            if progress:
                progress(state)
            if all(r.ready for r in state.values()):
                return state
            if time.monotonic() >= end:
                late = "; ".join(f"sysid {s}: {r.note}" for s, r in state.items() if not r.ready)
                raise LinkError(f"not ready after {timeout_s:g} s (--ready-timeout-s) — {late} — nothing was armed")
            time.sleep(poll_s)

    def start(self, order: list[int], on_started: Callable[[int, float], None] | None = None) -> list[int]:
        """Arm and start each vehicle in ``order``; stop at the first that fails (it is disarmed if it armed).

        Returns the sysids started; the failure, if any, is in :attr:`errors`."""
        started = []
        for s in order:
            lk, t_arm = self.links[s], time.monotonic()
            try:
                self.autopilots[s].start(lk, s, command)
            except LinkError as exc:
                self.errors[s] = str(exc)
                self._disarm_on_ground(s)
                break
            self.trackers[s].mark_started()
            started.append(s)
            if on_started:
                on_started(s, time.monotonic() - t_arm)
        return started

    def _disarm_on_ground(self, sysid: int) -> None:
        t = self.trackers[sysid].snapshot()
        if t.armed and not t.airborne:
            try:
                command(self.links[sysid], sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, what="DISARM")
            except LinkError:
                pass

    def follow(self, sysids: list[int], timeout_s: float, watch: Callable[[dict[int, Telemetry]], None] | None = None,
               poll_s: float = 0.2) -> None:
        """Until every vehicle of ``sysids`` has ended its flight (or ``timeout_s``); ``watch`` sees each poll."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            tel = self.telemetry()
            if watch:
                watch(tel)
            if all(tel[s].ended is not None for s in sysids):
                return
            if any(self.links[s].closed for s in sysids if tel[s].ended is None):
                for s in sysids:
                    if self.links[s].closed and tel[s].ended is None:
                        self.errors.setdefault(s, f"sysid {s}: link closed while flying ({self.links[s].error})")
                return
            time.sleep(poll_s)

    def logs(self, timeout_s: float) -> dict[int, FlightLog]:
        out = {}
        for s, t in self.telemetry().items():
            landed = t.ended == "landed"
            error = self.errors.get(s)
            if error is None and t.t_started is None:
                error = f"sysid {s}: not started"
            elif error is None and not landed:
                error = (f"sysid {s}: {t.ended}" if t.ended else f"sysid {s}: not landed after {timeout_s:g} s") \
                    + f" (last item reached: {t.reached[-1] if t.reached else 'none'})"
            pos = t.position[:3] if t.position else None
            out[s] = FlightLog(s, list(t.reached), t.max_alt_m, pos, landed, time.monotonic() - self.t0, error,
                               t.flight_time_s, t.t_started is not None)
        return dict(sorted(out.items()))

    def close(self) -> None:
        for tr in self.trackers.values():
            tr.stop()


def fly_swarm(links: dict[int, Link], timeout_s: float, on_event: FlightEvent | None = None, *,
              ready_timeout_s: float = 120.0) -> dict[int, FlightLog]:
    """Wait for every vehicle (sysid -> link) to be ready, start them in sysid order, follow until landed."""
    flight = SwarmFlight(links, on_event)
    try:
        flight.wait_ready(ready_timeout_s)
        started = flight.start(sorted(links))
        flight.follow(started, timeout_s)
        return flight.logs(timeout_s)
    finally:
        flight.close()
