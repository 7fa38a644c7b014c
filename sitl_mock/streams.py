"""Telemetry streams per link, as ArduPilot's GCS_MAVLINK schedules them.

ArduPilot sends periodic telemetry on a link only after that link asked for it: each serial
port has its own stream rates (SRn_* parameters, 0 in SITL's defaults for a second port), set by
REQUEST_DATA_STREAM (a group of messages at a rate) or MAV_CMD_SET_MESSAGE_INTERVAL (one message,
an interval in µs; -1 stops it, 0 restores the default).  HEARTBEAT, STATUSTEXT, COMMAND_ACK,
MISSION_ITEM_REACHED and the mission protocol are not streams: they go out unasked.

The groups below are ArduPilot's ``GCS_MAVLINK::all_stream_entries`` restricted to what the
mock produces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .dialect import mavlink2 as m

#: MAV_DATA_STREAM group -> messages (ArduCopter's GCS_Copter.cpp STREAM_* lists)
STREAM_GROUPS: dict[int, tuple[str, ...]] = {
    m.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    m.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT",),
    m.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    m.MAV_DATA_STREAM_EXTRA3: ("EKF_STATUS_REPORT",),
}
STREAMED = frozenset(name for group in STREAM_GROUPS.values() for name in group)
_IDS = {getattr(m, f"MAVLINK_MSG_ID_{name}"): name for name in STREAMED}
#: what a link gets unasked: nothing on ArduPilot; PX4 streams its "normal" mavlink mode (rates in Hz)
PX4_DEFAULT_RATES_HZ = {"GLOBAL_POSITION_INT": 5.0, "SYS_STATUS": 1.0, "GPS_RAW_INT": 1.0,
                        "MISSION_CURRENT": 1.0, "EKF_STATUS_REPORT": 1.0, "VFR_HUD": 4.0}
#: the mock's old behaviour (``permissive``): position at 4 Hz, the rest at 1 Hz, unasked
PERMISSIVE_RATES_HZ = {"GLOBAL_POSITION_INT": 4.0, "SYS_STATUS": 1.0, "GPS_RAW_INT": 1.0,
                       "MISSION_CURRENT": 1.0, "EKF_STATUS_REPORT": 1.0}


@dataclass
class LinkStreams:
    """The periodic messages of one link: message name -> interval (wall s), and when each is due."""

    intervals: dict[str, float] = field(default_factory=dict)
    due: dict[str, float] = field(default_factory=dict)

    @classmethod
    def with_rates(cls, rates_hz: dict[str, float]) -> "LinkStreams":
        return cls({k: 1.0 / v for k, v in rates_hz.items() if v > 0})

    def set_rate(self, name: str, rate_hz: float) -> None:
        if rate_hz <= 0:
            self.intervals.pop(name, None)
            self.due.pop(name, None)
        else:
            self.intervals[name] = 1.0 / rate_hz
            self.due.pop(name, None)

    def request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM: a group (MAV_DATA_STREAM_ALL: every group) at ``rate_hz``, or stopped."""
        groups = STREAM_GROUPS.values() if stream_id == m.MAV_DATA_STREAM_ALL else [STREAM_GROUPS.get(stream_id, ())]
        for group in groups:
            for name in group:
                self.set_rate(name, float(rate_hz) if start else 0.0)

    def set_message_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL; False for a message the vehicle cannot stream (DENIED)."""
        name = _IDS.get(int(msg_id))
        if name is None:
            return False
        self.set_rate(name, 0.0 if interval_us <= 0 else 1e6 / interval_us)
        return True

    def take_due(self, now: float) -> list[str]:
        """Messages due at ``now`` (each then scheduled one interval later)."""
        out = []
        for name, iv in self.intervals.items():
            t = self.due.get(name, now)
            if now >= t:
                out.append(name)
                self.due[name] = t + iv if t + iv > now else now + iv
        return out


def position(v, now: float):
    """GLOBAL_POSITION_INT of vehicle ``v``."""
    p, home_alt = v.pose, v.cfg.home[2]
    if not v.warmup().done:        # no EKF origin yet: ArduPilot sends its (empty) location anyway
        return m.MAVLink_global_position_int_message(int((now - v.t0) * 1000) & 0xFFFFFFFF,
                                                     0, 0, 0, 0, 0, 0, 0, 65535)
    hdg = int(math.degrees(math.atan2(p.ve, p.vn)) % 360 * 100) if (p.vn or p.ve) else 65535
    return m.MAVLink_global_position_int_message(
        int((now - v.t0) * 1000) & 0xFFFFFFFF, round(p.lat * 1e7), round(p.lon * 1e7),
        round((p.alt_m + home_alt) * 1000), round(p.alt_m * 1000),
        round(p.vn * 100), round(p.ve * 100), round(p.vd * 100), hdg)


def telemetry(v, name: str, now: float):
    """The streamed message ``name`` of vehicle ``v`` now (None if the mock cannot produce it)."""
    w = v.warmup()
    p = v.pose
    if name == "GLOBAL_POSITION_INT":
        return position(v, now)
    if name == "MISSION_CURRENT":
        return v._mission_current()
    if name == "SYS_STATUS":
        return w.sys_status()
    if name == "EKF_STATUS_REPORT":
        return w.ekf_status_report()
    if name == "GPS_RAW_INT":
        return w.gps_raw_int(int((now - v.t0) * 1e6), round(p.lat * 1e7), round(p.lon * 1e7),
                             round((p.alt_m + v.cfg.home[2]) * 1000))
    if name == "VFR_HUD":
        return m.MAVLink_vfr_hud_message(0.0, math.hypot(p.vn, p.ve), 0, 0, p.alt_m + v.cfg.home[2], -p.vd)
    return None
