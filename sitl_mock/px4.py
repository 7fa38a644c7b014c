"""What PX4 does that ArduPilot does not, as measured on PX4 SITL (main 02e73e3b6f, SIH quadrotor; issue 15).

Storage (``px4_store``): items are kept as sent (float32 params) except TAKEOFF param1 → 0,
WAYPOINT param3 → 0, LOITER_TIME param4 NaN → 0 and DO_CHANGE_SPEED param4 → 0; a command with
a position takes a global frame (0, 3, 5 or 6), one without (RTL, DO_*, NAV_DELAY) only
MAV_FRAME_MISSION (2): an RTL in frame 6 is refused as UNSUPPORTED.  Frames come back by request
type (``download_frame``): over MISSION_REQUEST_INT 0 → 5 and 3 → 6, over MISSION_REQUEST 6 → 3
and 5 → 0.  There is no home item: home is only HOME_POSITION, known once the estimator has a
position (after the warm-up).  A download (``Px4Download``) answers only the next seq or a
repeat of the last; any other request aborts it with an error ACK ("WPM: REJ. CMD: Req. WP was
unexpected") and later requests are ignored.  A download must be ACKed (even with count 0), or
the vehicle stays busy ``Timing.busy_s`` (5 s) ignoring MISSION_CLEAR_ALL and MISSION_COUNT.

Flight: the vehicle starts in Hold (AUTO.LOITER); MAV_CMD_DO_SET_MODE takes param1 =
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = main mode, param3 = sub mode (a whole custom mode in
param2 is an unsupported main mode: TEMPORARILY_REJECTED); arming is refused (TEMPORARILY_REJECTED)
for the first ``ARM_READY_S`` of simulated time ("heading estimate not stable"); arming in
AUTO.MISSION takes off at once; an armed vehicle that has not taken off disarms after
``DISARM_PREFLIGHT_S`` (COM_DISARM_PRFLT).  PX4 reports through EVENT messages, which this
dialect does not carry: in px4 mode the mock sends no STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .dialect import mavlink2 as m
from .storage import ACCEPTED, Item, f32

MAIN_AUTO, SUB_LOITER, SUB_MISSION = 4, 3, 4
#: main modes PX4 knows (px4_custom_mode.h: MANUAL … RATTITUDE / TERMINATION)
MAIN_MODES = range(1, 10)
#: simulated seconds after start before arming is accepted (measured: refused at ~2 s, accepted at 5–7 s)
ARM_READY_S = 5.0
#: COM_DISARM_PRFLT: an armed vehicle that does not take off disarms after this (simulated seconds)
DISARM_PREFLIGHT_S = 10.0
#: PX4 flight speeds (multicopter defaults): MPC_XY_CRUISE, MPC_Z_V_AUTO_UP, MPC_Z_V_AUTO_DN, MPC_LAND_SPEED
SPEED_M_S, UP_M_S, DOWN_M_S, LAND_M_S = 5.0, 3.0, 1.5, 0.7


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT custom_mode of PX4 main mode ``main`` and sub mode ``sub`` (px4_custom_mode union)."""
    return (main << 16) | (sub << 24)


HOLD = custom_mode(MAIN_AUTO, SUB_LOITER)
AUTO_MISSION = custom_mode(MAIN_AUTO, SUB_MISSION)

_GLOBAL = (m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT,
           m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
_RELATIVE = (m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
#: mission commands PX4 stores with a position (mavlink_mission.cpp, global-frame branch)
POSITIONAL = frozenset((
    m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_UNLIM, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_LOITER_TURNS,
    m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LOITER_TO_ALT, m.MAV_CMD_NAV_VTOL_TAKEOFF,
    m.MAV_CMD_NAV_VTOL_LAND, m.MAV_CMD_DO_SET_ROI_LOCATION, m.MAV_CMD_DO_LAND_START, m.MAV_CMD_CONDITION_GATE,
    m.MAV_CMD_NAV_FENCE_RETURN_POINT, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, m.MAV_CMD_NAV_RALLY_POINT))
#: commands PX4 takes in MAV_FRAME_MISSION (no position)
NON_POSITIONAL = frozenset((
    m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_NAV_DELAY, m.MAV_CMD_DO_JUMP, m.MAV_CMD_DO_CHANGE_SPEED,
    m.MAV_CMD_DO_SET_HOME, m.MAV_CMD_DO_SET_SERVO, m.MAV_CMD_DO_SET_ACTUATOR, m.MAV_CMD_DO_DIGICAM_CONTROL,
    m.MAV_CMD_DO_MOUNT_CONFIGURE, m.MAV_CMD_DO_MOUNT_CONTROL, m.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    m.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, m.MAV_CMD_DO_SET_ROI_NONE, m.MAV_CMD_DO_VTOL_TRANSITION,
    m.MAV_CMD_DO_GRIPPER, m.MAV_CMD_DO_WINCH, m.MAV_CMD_CONDITION_DELAY,
    m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, m.MAV_CMD_IMAGE_START_CAPTURE, m.MAV_CMD_IMAGE_STOP_CAPTURE,
    m.MAV_CMD_VIDEO_START_CAPTURE, m.MAV_CMD_VIDEO_STOP_CAPTURE, m.MAV_CMD_DO_CHANGE_ALTITUDE))


def px4_store(it: Item) -> tuple[int, Item | None]:
    """(MAV_MISSION_RESULT, the item as PX4 returns it) for an item PX4 is sent (see the module docstring)."""
    p1, p2, p3, p4 = (f32(p) for p in (it.param1, it.param2, it.param3, it.param4))
    if it.frame == m.MAV_FRAME_MISSION:
        if it.command not in NON_POSITIONAL:
            return m.MAV_MISSION_UNSUPPORTED, None
    elif it.frame in _GLOBAL:
        if it.command not in POSITIONAL:
            return m.MAV_MISSION_UNSUPPORTED, None
    else:
        return m.MAV_MISSION_UNSUPPORTED_FRAME, None
    if it.command == m.MAV_CMD_NAV_TAKEOFF:
        p1 = 0.0
    elif it.command == m.MAV_CMD_NAV_WAYPOINT:
        p3 = 0.0
    elif it.command == m.MAV_CMD_NAV_LOITER_TIME and math.isnan(p4):
        p4 = 0.0
    elif it.command == m.MAV_CMD_DO_CHANGE_SPEED:
        p4 = 0.0
    return ACCEPTED, replace(it, current=0, param1=p1, param2=p2, param3=p3, param4=p4, z=f32(it.z))


def download_frame(frame: int, over_int: bool) -> int:
    """The frame PX4 sends back for a stored ``frame``: *_INT over MISSION_REQUEST_INT, plain over MISSION_REQUEST."""
    if frame not in _GLOBAL:
        return frame
    rel = frame in _RELATIVE
    if over_int:
        return m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if rel else m.MAV_FRAME_GLOBAL_INT
    return m.MAV_FRAME_GLOBAL_RELATIVE_ALT if rel else m.MAV_FRAME_GLOBAL


@dataclass
class Px4Download:
    """One download in progress: who asked, how many items, the next seq it may ask for, last activity."""

    chan: object
    dest: tuple[int, int]
    count: int
    next_seq: int = 0
    t_last: float = 0.0

    def accepts(self, seq: int) -> bool:
        """PX4 answers the next item or a repeat of the last one, nothing else."""
        return seq == self.next_seq or (seq == self.next_seq - 1 and seq >= 0)


def set_mode_result(param1: float, param2: float, param3: float) -> tuple[int, int | None]:
    """(MAV_RESULT, new custom_mode or None) for MAV_CMD_DO_SET_MODE as PX4's commander takes it."""
    if not int(param1) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return m.MAV_RESULT_UNSUPPORTED, None
    main, sub = int(param2), int(param3)
    if main not in MAIN_MODES:
        return m.MAV_RESULT_TEMPORARILY_REJECTED, None       # "Unsupported main mode"
    if main == MAIN_AUTO and sub == 0:
        sub = SUB_LOITER
    return m.MAV_RESULT_ACCEPTED, custom_mode(main, sub if main == MAIN_AUTO else 0)


__all__ = ["ARM_READY_S", "AUTO_MISSION", "DISARM_PREFLIGHT_S", "HOLD", "Px4Download", "custom_mode",
           "download_frame", "px4_store", "set_mode_result"]
