"""One vehicle's telemetry, kept up to date on its own thread: readiness, position, mission progress, landing.

A :class:`Tracker` subscribes to the vehicle's HEARTBEAT, SYS_STATUS, GPS_RAW_INT,
EKF_STATUS_REPORT, STATUSTEXT, GLOBAL_POSITION_INT, MISSION_CURRENT and MISSION_ITEM_REACHED,
asks for the streams again while position reports stay away, and records the flight: take-off
(first report above ``AIRBORNE_M``), highest altitude, items reached, and how it ended — landed
(disarmed on the ground after flying), disarmed in the air, or disarmed on the ground before it
ever took off (ArduCopter's DISARM_DELAY).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from .connection import Link, m

AIRBORNE_M = 1.0          # above this (m above home) the vehicle has taken off
LANDED_M = 0.5            # below this, disarmed, it is on the ground
#: re-request telemetry when no GLOBAL_POSITION_INT came for this long (s)
STREAM_RETRY_S = 2.0
#: a disarm is judged (landed or not) on the first position report after it, or after this long (s)
DISARM_JUDGE_S = 3.0
_EKF_POSITION = m.EKF_POS_HORIZ_ABS | m.EKF_VELOCITY_HORIZ | m.EKF_POS_VERT_ABS
TYPES = ("HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT", "STATUSTEXT", "GLOBAL_POSITION_INT",
         "MISSION_CURRENT", "MISSION_ITEM_REACHED")

#: (sysid, kind, value): kind "reached" (seq), "current" (seq), "landed" / "disarmed" (last seq reached)
FlightEvent = Callable[[int, str, int], None]


@dataclass
class Telemetry:
    """The latest of everything a vehicle told us, and its flight so far (times: time.monotonic())."""

    sysid: int
    booting: bool = True
    armed: bool = False
    custom_mode: int | None = None
    gps_fix: int | None = None
    gps_sats: int = 0
    ekf_flags: int | None = None
    prearm_ok: bool | None = None        # SYS_STATUS MAV_SYS_STATUS_PREARM_CHECK health (None: not reported)
    prearm_text: str = ""                # the last "PreArm: ..." STATUSTEXT, without the prefix
    last_text: str = ""
    position: tuple[float, float, float, float] | None = None   # lat, lon (deg), alt above home, alt AMSL (m)
    t_position: float = 0.0
    current: int | None = None
    reached: list[int] = field(default_factory=list)
    max_alt_m: float = 0.0
    t_started: float | None = None       # we started its mission
    t_takeoff: float | None = None
    t_end: float | None = None
    ended: str | None = None             # "landed", "disarmed in the air", "disarmed before take-off"

    @property
    def ekf_position_ok(self) -> bool:
        f = self.ekf_flags or 0
        return (f & _EKF_POSITION) == _EKF_POSITION and not f & (m.EKF_CONST_POS_MODE | m.EKF_UNINITIALIZED)

    @property
    def airborne(self) -> bool:
        return self.position is not None and self.position[2] > AIRBORNE_M

    @property
    def flight_time_s(self) -> float | None:
        if self.t_takeoff is None:
            return None
        return (self.t_end or time.monotonic()) - self.t_takeoff


class Tracker:
    """Keeps one vehicle's :class:`Telemetry` (``t``) from a background thread until :meth:`stop`."""

    def __init__(self, link: Link, sysid: int, autopilot, on_event: FlightEvent | None = None) -> None:
        self.link, self.sysid, self.autopilot, self.on_event = link, sysid, autopilot, on_event
        self.t = Telemetry(sysid)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._sub = link.subscribe(sysid, TYPES)
        self._thread = threading.Thread(target=self._run, name=f"telemetry {sysid}", daemon=True)
        self._asked = 0.0
        self._disarm_at: float | None = None

    def start(self) -> "Tracker":
        self._ask()
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self._sub.close()

    def mark_started(self) -> None:
        with self.lock:
            self.t.t_started = time.monotonic()

    def snapshot(self) -> Telemetry:
        with self.lock:
            return Telemetry(**{**self.t.__dict__, "reached": list(self.t.reached)})

    def _ask(self) -> None:
        self._asked = time.monotonic()
        try:
            self.autopilot.request_streams(self.link, self.sysid)
        except Exception:       # a closed link: the caller sees it on its own
            pass

    def _event(self, kind: str, value: int) -> None:
        if self.on_event:
            self.on_event(self.sysid, kind, value)

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self._sub.get(0.2)
            now = time.monotonic()
            if self._disarm_at is not None and now - self._disarm_at > DISARM_JUDGE_S:
                with self.lock:
                    event = self._disarmed(self._disarm_at)     # no position since: judge on the last one
                self._event(*event)
            if now - max(self.t.t_position, self._asked) > STREAM_RETRY_S and not self.link.closed:
                self._ask()
            if msg is not None:
                with self.lock:
                    events = self._update(msg, now)
                for kind, value in events:
                    self._event(kind, value)

    def _update(self, msg, now: float) -> list[tuple[str, int]]:
        t, kind, events = self.t, msg.get_type(), []
        if kind == "HEARTBEAT":
            if msg.type == m.MAV_TYPE_GCS:
                return events
            t.booting = msg.system_status in (m.MAV_STATE_BOOT, m.MAV_STATE_UNINIT)
            t.custom_mode = msg.custom_mode
            armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            heard = getattr(msg, "_t_rx", now)
            if not armed and t.t_started is not None and heard > t.t_started and t.ended is None \
                    and self._disarm_at is None:
                self._disarm_at = now      # judged on the next position report: on the ground or not
            t.armed = armed
        elif kind == "SYS_STATUS":
            if msg.onboard_control_sensors_present & m.MAV_SYS_STATUS_PREARM_CHECK:
                t.prearm_ok = bool(msg.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK)
                if t.prearm_ok:
                    t.prearm_text = ""
        elif kind == "GPS_RAW_INT":
            t.gps_fix, t.gps_sats = msg.fix_type, msg.satellites_visible
        elif kind == "EKF_STATUS_REPORT":
            t.ekf_flags = msg.flags
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            t.last_text = text
            if text.startswith("PreArm: "):
                t.prearm_text = text.removeprefix("PreArm: ")
        elif kind == "GLOBAL_POSITION_INT":
            if msg.lat == 0 and msg.lon == 0:
                return events                      # no position estimate yet
            alt = msg.relative_alt / 1000.0
            t.position, t.t_position = (msg.lat / 1e7, msg.lon / 1e7, alt, msg.alt / 1000.0), now
            if self._disarm_at is not None:
                events.append(self._disarmed(self._disarm_at))
            if t.t_started is not None and t.ended is None:
                t.max_alt_m = max(t.max_alt_m, alt)
                if t.t_takeoff is None and alt > AIRBORNE_M:
                    t.t_takeoff = now
        elif kind == "MISSION_CURRENT":
            if msg.seq != t.current:
                t.current = msg.seq
                events.append(("current", msg.seq))
        elif kind == "MISSION_ITEM_REACHED":
            if not t.reached or t.reached[-1] != msg.seq:
                t.reached.append(msg.seq)
                events.append(("reached", msg.seq))
        return events

    def _disarmed(self, now: float) -> tuple[str, int]:
        t = self.t
        self._disarm_at = None
        t.t_end = now
        alt = t.position[2] if t.position else 0.0
        if alt > LANDED_M:
            t.ended = f"disarmed in the air at {alt:.1f} m"
        elif t.t_takeoff is None:
            t.ended = "disarmed before take-off"
        else:
            t.ended = "landed"
        return ("landed" if t.ended == "landed" else "disarmed", t.reached[-1] if t.reached else -1)
