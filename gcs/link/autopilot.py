"""What differs between autopilots when flying: telemetry requests, readiness, the start sequence, abort modes.

``gcs fly`` and ``gcs abort`` talk to a vehicle through the :class:`Autopilot` of its HEARTBEAT
(:func:`autopilot_for`); each subclass says how that autopilot really behaves.

ArduPilot (measured on ArduCopter SITL V4.7.0-dev, issue 15): telemetry flows on a link only after
the link asks for it (REQUEST_DATA_STREAM or MAV_CMD_SET_MESSAGE_INTERVAL); arming is refused for
~38 s after boot ("PreArm: Need Position Estimate") and in AUTO (``ModeAuto::allows_arming``); an
armed copter on the ground disarms after DISARM_DELAY s.  The sequence that flies is GUIDED -> arm ->
AUTO -> MISSION_START, in quick succession.
"""

from __future__ import annotations

from dataclasses import dataclass

from .connection import Link, m

#: abort actions -> ArduCopter modes.  "hold" is BRAKE, QGroundControl's pause for ArduCopter: it stops
#: and holds position without pilot input, where LOITER would follow the (absent) throttle stick.
COPTER_ACTIONS = {"hold": m.COPTER_MODE_BRAKE, "land": m.COPTER_MODE_LAND, "rtl": m.COPTER_MODE_RTL}
#: PX4 custom modes (main, sub): AUTO.LOITER / AUTO.LAND / AUTO.RTL / AUTO.MISSION
PX4_AUTO = 4
PX4_SUB = {"hold": 3, "land": 6, "rtl": 5, "mission": 4}


@dataclass(frozen=True)
class Readiness:
    """What a vehicle's telemetry says about flying now: ``ready``, and a short line of why not."""

    ready: bool
    note: str


class Autopilot:
    """Base: the behaviour every autopilot shares; subclasses override what differs."""

    name = "generic"
    #: telemetry a flight needs: message name -> rate (Hz)
    STREAMS_HZ = {"GLOBAL_POSITION_INT": 4.0, "SYS_STATUS": 2.0, "GPS_RAW_INT": 2.0, "MISSION_CURRENT": 2.0,
                  "EKF_STATUS_REPORT": 2.0}

    def request_streams(self, link: Link, sysid: int) -> None:
        """Ask for every message a flight needs (no answer expected; call again if telemetry stays silent)."""
        info = link.vehicles.get(sysid)
        compid = info.compid if info else 1
        for name, hz in self.STREAMS_HZ.items():
            link.send(m.MAVLink_command_long_message(sysid, compid, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                     getattr(m, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz, 0, 0, 0, 0, 0))

    def readiness(self, t) -> Readiness:
        """From a :class:`~gcs.link.telemetry.Telemetry`: GPS 3D fix, EKF position, pre-arm checks."""
        parts, ready = [], True
        if t.booting:
            return Readiness(False, "booting")
        if t.gps_fix is None:
            parts.append("no GPS_RAW_INT yet")
            ready = False
        elif t.gps_fix < m.GPS_FIX_TYPE_3D_FIX:
            parts.append(f"GPS: no 3D fix ({t.gps_sats} sats)")
            ready = False
        else:
            parts.append(f"GPS 3D fix, {t.gps_sats} sats")
        if t.ekf_flags is None:
            parts.append("no EKF_STATUS_REPORT yet")
            ready = False
        elif not t.ekf_position_ok:
            parts.append("EKF: no position estimate yet")
            ready = False
        else:
            parts.append("EKF ok")
        if t.prearm_ok is False:
            why = t.prearm_text or "failing"
            parts.append(f"pre-arm: {why}")
            ready = False
        elif t.prearm_ok:
            parts.append("pre-arm ok")
        return Readiness(ready, ", ".join(parts))

    def start(self, link: Link, sysid: int, command) -> None:
        """Arm and start the mission from its first item (``command``: gcs.link.flight.command)."""
        raise NotImplementedError(f"sysid {sysid}: flying a {self.name} autopilot is not supported")

    def set_action(self, link: Link, sysid: int, action: str, command) -> None:
        """Switch to the mode of an abort ``action`` (hold / land / rtl)."""
        raise NotImplementedError(f"sysid {sysid}: aborting on a {self.name} autopilot is not supported")

    def action_mode(self, action: str) -> int:
        """The HEARTBEAT custom_mode that confirms ``action``."""
        raise NotImplementedError


class ArduPilot(Autopilot):
    """ArduCopter: streams on request (REQUEST_DATA_STREAM and SET_MESSAGE_INTERVAL), GUIDED -> arm -> AUTO -> start."""

    name = "ardupilot"
    #: REQUEST_DATA_STREAM groups -> rate (Hz): EXTENDED_STATUS (SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT),
    #: POSITION (GLOBAL_POSITION_INT), EXTRA3 (EKF_STATUS_REPORT)
    GROUPS_HZ = {m.MAV_DATA_STREAM_EXTENDED_STATUS: 2, m.MAV_DATA_STREAM_POSITION: 4, m.MAV_DATA_STREAM_EXTRA3: 2}

    def request_streams(self, link: Link, sysid: int) -> None:
        info = link.vehicles.get(sysid)
        compid = info.compid if info else 1
        for stream, hz in self.GROUPS_HZ.items():
            link.send(m.MAVLink_request_data_stream_message(sysid, compid, stream, hz, 1))
        super().request_streams(link, sysid)

    def start(self, link: Link, sysid: int, command) -> None:
        flag = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        command(link, sysid, m.MAV_CMD_DO_SET_MODE, flag, m.COPTER_MODE_GUIDED, what="GUIDED mode")
        command(link, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="ARM")
        command(link, sysid, m.MAV_CMD_DO_SET_MODE, flag, m.COPTER_MODE_AUTO, what="AUTO mode")
        command(link, sysid, m.MAV_CMD_MISSION_START, 0, 0, what="MISSION_START")

    def set_action(self, link: Link, sysid: int, action: str, command) -> None:
        command(link, sysid, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_ACTIONS[action],
                what=f"{m.enums['COPTER_MODE'][COPTER_ACTIONS[action]].name.removeprefix('COPTER_MODE_')} mode")

    def action_mode(self, action: str) -> int:
        return COPTER_ACTIONS[action]


class Px4(Autopilot):
    """PX4: streams unasked on its GCS link; DO_SET_MODE takes param1 = 1, param2 = main mode, param3 = sub mode;
    arming in AUTO.MISSION takes off at once (issue 15; the PX4 side is filled in with point 3)."""

    name = "px4"

    def _mode(self, link: Link, sysid: int, sub: int, command, what: str) -> None:
        command(link, sysid, m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_AUTO, sub, what=what)

    def start(self, link: Link, sysid: int, command) -> None:
        self._mode(link, sysid, PX4_SUB["mission"], command, "AUTO.MISSION mode")
        command(link, sysid, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="ARM")

    def set_action(self, link: Link, sysid: int, action: str, command) -> None:
        name = "LOITER" if action == "hold" else action.upper()
        self._mode(link, sysid, PX4_SUB[action], command, f"AUTO.{name} mode")

    def action_mode(self, action: str) -> int:
        return (PX4_AUTO << 16) | (PX4_SUB[action] << 24)


def autopilot_for(name: str) -> Autopilot:
    """The :class:`Autopilot` of a VehicleInfo.autopilot_name ('ardupilot', 'px4', 'generic')."""
    return {"ardupilot": ArduPilot, "px4": Px4}.get(name, Autopilot)()
