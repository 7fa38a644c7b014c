"""ArduCopter's flight modes, arming and commands, as the mock plays them (faithful by default).

* Arming is refused while the sensors warm up ("Arm: Need Position Estimate", MAV_RESULT_FAILED) and
  in a mode that does not allow it (AUTO, RTL, LAND, BRAKE: "Arm: Mode not armable"); ArduCopter's
  ``ModeAuto::allows_arming`` is false unless AUTO_OPTIONS says otherwise.  The working sequence is
  GUIDED -> arm -> AUTO -> MISSION_START (measured on ArduCopter SITL).
* AUTO entered while armed on the ground does not take off: MISSION_START does (it also switches to
  AUTO, as ``GCS_MAVLINK_Copter::handle_command_mission_start`` does).  AUTO is refused without a
  mission, and on the ground armed when the mission does not start with a take-off
  ("Auto: Missing Takeoff Cmd").
* GUIDED, BRAKE and LOITER hold position in the air; LAND descends where it is; RTL climbs to
  RTL_ALT (or keeps a higher altitude), flies home and lands; AUTO resumes the mission.
* An armed copter on the ground disarms itself after DISARM_DELAY s ("Disarming motors").

``permissive`` restores the mock's old behaviour: arming in any mode, AUTO + arm takes off.
"""

from __future__ import annotations

from .dialect import mavlink2 as m
from .flight import _NAV, MissionFlight
from .storage import MISSION, Item

MODES = {name: getattr(m, f"COPTER_MODE_{name}") for name in ("STABILIZE", "AUTO", "GUIDED", "LOITER", "RTL",
                                                               "LAND", "BRAKE", "ALT_HOLD", "POSHOLD")}
ARMABLE = {MODES[n] for n in ("STABILIZE", "GUIDED", "LOITER", "ALT_HOLD", "POSHOLD")}
HOLDING = {MODES[n] for n in ("GUIDED", "LOITER", "BRAKE", "ALT_HOLD", "POSHOLD", "STABILIZE")}
#: modes whose HEARTBEAT base_mode carries MAV_MODE_FLAG_GUIDED_ENABLED (GCS_MAVLINK_Copter::base_mode)
GUIDED_FLAG = {MODES[n] for n in ("AUTO", "RTL", "LOITER", "GUIDED", "BRAKE", "POSHOLD")}
FORCE_DISARM = 21196          # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm even in the air


class Copter:
    """The mode / arming logic of one ArduPilot vehicle (``v``: the :class:`~sitl_mock.vehicle.Vehicle`)."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle

    # ------------------------------------------------------------------ arming
    def arm(self, chan, now: float) -> int:
        v = self.v
        if v.booting(now):
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        if v.armed:
            return m.MAV_RESULT_ACCEPTED
        failure = v.warmup().prearm_failure()
        if failure is not None:
            v.statustext(chan, m.MAV_SEVERITY_CRITICAL, f"Arm: {failure}")
            v.statustext(chan, m.MAV_SEVERITY_CRITICAL, f"PreArm: {failure}")
            return m.MAV_RESULT_FAILED
        if v.mode not in ARMABLE and not v.cfg.permissive:
            v.statustext(chan, m.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
            return m.MAV_RESULT_FAILED
        v.set_armed(True, "Arming motors")
        if v.cfg.permissive and v.mode == MODES["AUTO"]:
            self.start_mission()
        return m.MAV_RESULT_ACCEPTED

    def disarm(self, force: bool) -> int:
        v = self.v
        if v.airborne and not force:
            return m.MAV_RESULT_DENIED
        v.set_armed(False, "Disarming motors")
        return m.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ modes
    def set_mode(self, mode: int, chan=None) -> bool:
        """Switch to ``mode`` (a COPTER_MODE); False if ArduCopter would refuse it."""
        v = self.v
        if mode not in MODES.values():
            return False
        if mode == MODES["AUTO"]:
            items = v.items[MISSION]
            if len(items) <= 1:
                return False
            first = next((it for it in items[1:] if it.command in _NAV), items[1])
            if v.armed and not v.airborne and first.command != m.MAV_CMD_NAV_TAKEOFF and not v.cfg.permissive:
                if chan is not None:
                    v.statustext(chan, m.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
                return False
        v.mode = mode
        v.override = None
        if mode == MODES["AUTO"]:
            if v.armed and (v.airborne or v.cfg.permissive) and v.flight is None:
                self.start_mission()
        elif mode in (MODES["LAND"], MODES["RTL"]) and v.armed:
            if not v.airborne:
                v.set_armed(False, "Disarming motors")
            else:
                lat, lon = round(v.pose.lat * 1e7), round(v.pose.lon * 1e7)
                cmd = m.MAV_CMD_NAV_LAND if mode == MODES["LAND"] else m.MAV_CMD_NAV_RETURN_TO_LAUNCH
                here = Item(1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, cmd, 0, 1, 0, 0, 0, 0, lat, lon, 0.0)
                v.override = MissionFlight([v.home_item(), here], v.cfg.home, v.pose, 1, **v.flight_rates())
        return True

    def start_mission(self, first: int = 0) -> None:
        """Run the mission (from ``first`` when > 0), as MISSION_START does once armed in AUTO."""
        v = self.v
        if first > 0:
            v.current_seq = first
        v.override = None
        v.flight = MissionFlight(v.items[MISSION], v.cfg.home, v.pose, v.current_seq, **v.flight_rates())
        v.log_event("mission start")

    # ------------------------------------------------------------------ commands
    def command(self, msg, chan, now: float) -> int | None:
        """Result of a COMMAND_LONG this module handles, or None to let the vehicle handle it."""
        c = msg.command
        if c == m.MAV_CMD_COMPONENT_ARM_DISARM:
            return self.arm(chan, now) if msg.param1 >= 0.5 else self.disarm(round(msg.param2) == FORCE_DISARM)
        if c == m.MAV_CMD_DO_SET_MODE:
            return m.MAV_RESULT_ACCEPTED if self.set_mode(int(msg.param2), chan) else m.MAV_RESULT_FAILED
        if c == m.MAV_CMD_MISSION_START:
            if not self.set_mode(MODES["AUTO"], chan):
                return m.MAV_RESULT_FAILED
            if self.v.armed and (self.v.flight is None or self.v.flight.done):
                self.start_mission(int(msg.param1))
            return m.MAV_RESULT_ACCEPTED
        return None

    def heartbeat_base_mode(self) -> int:
        v = self.v
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_STABILIZE_ENABLED | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if v.mode in GUIDED_FLAG:
            base |= m.MAV_MODE_FLAG_GUIDED_ENABLED
        return base | (m.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0)

    def system_status(self, now: float) -> int:
        """GCS_MAVLINK_Copter::vehicle_system_status: BOOT, then STANDBY on the ground, ACTIVE in the air."""
        v = self.v
        if v.booting(now):
            return m.MAV_STATE_BOOT
        return m.MAV_STATE_ACTIVE if v.airborne else m.MAV_STATE_STANDBY
