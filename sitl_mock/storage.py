"""What an autopilot keeps of a mission item, and the state file.

ArduPilot does not store MISSION_ITEM_INT packets: ``AP_Mission::mavlink_int_to_mission_cmd``
packs each into a 15-byte command (a 16-bit ``p1``, altitude in whole centimetres, flags)
and ``mission_cmd_to_mavlink_int`` unpacks it on read-back.  :func:`ardupilot_store` does the
same round trip (Copter build), so a download returns what a real ArduPilot returns: item 0 is
home, LOITER_TIME's param3 comes back as ±1, LAND's param4 as ±1, params held in integer
fields are truncated, frames become their non-INT form.  Rally and fence points follow
``MissionItemProtocol_Rally`` / ``_Fence``.  PX4: :mod:`sitl_mock.px4`.
"""

from __future__ import annotations

import json
import math
import os
import struct
from dataclasses import astuple, dataclass, replace
from pathlib import Path

from .dialect import mavlink2 as m

MISSION, FENCE, RALLY = m.MAV_MISSION_TYPE_MISSION, m.MAV_MISSION_TYPE_FENCE, m.MAV_MISSION_TYPE_RALLY
ACCEPTED = m.MAV_MISSION_ACCEPTED


@dataclass(frozen=True)
class Item:
    """One mission item as MISSION_ITEM_INT carries it (x/y in 1e-7 degrees, z in metres)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MISSION

    @classmethod
    def from_msg(cls, msg) -> "Item":
        """From a MISSION_ITEM_INT message."""
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1,
                   msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z, msg.mission_type)


def f32(v: float) -> float:
    """Round to the nearest float32, as a C ``float`` holds it."""
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _cint(v: float, bits: int, signed: bool) -> int:
    """C cast of a float to an integer field: truncation, then two's-complement wrap."""
    if not math.isfinite(v):
        return 0
    n = int(v) & ((1 << bits) - 1)
    if signed and n >= 1 << (bits - 1):
        n -= 1 << bits
    return n


_CAST = {"f": f32, "u8": lambda v: _cint(v, 8, False), "i8": lambda v: _cint(v, 8, True),
         "u16": lambda v: _cint(v, 16, False), "i16": lambda v: _cint(v, 16, True), "0": lambda v: 0}

C = m  # command enums: C.MAV_CMD_*
#: command -> (storage kind of param1..param4, stored with a location?); Copter build of AP_Mission
_PARAMS: dict[int, tuple[tuple[str, str, str, str], bool]] = {
    C.MAV_CMD_NAV_WAYPOINT: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH: (("0", "0", "0", "0"), False),
    C.MAV_CMD_NAV_TAKEOFF: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_NAV_SPLINE_WAYPOINT: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_NAV_GUIDED_ENABLE: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_NAV_DELAY: (("f", "i8", "i8", "i8"), False),
    C.MAV_CMD_NAV_VTOL_TAKEOFF: (("0", "0", "0", "0"), True),
    C.MAV_CMD_NAV_VTOL_LAND: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_CONDITION_DELAY: (("f", "0", "0", "0"), False),
    C.MAV_CMD_CONDITION_DISTANCE: (("f", "0", "0", "0"), False),
    C.MAV_CMD_CONDITION_YAW: (("f", "f", "i8", "u8"), False),
    C.MAV_CMD_DO_JUMP: (("u16", "i16", "0", "0"), False),
    C.MAV_CMD_DO_CHANGE_SPEED: (("u8", "f", "f", "0"), False),
    C.MAV_CMD_DO_SET_HOME: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_DO_SET_RELAY: (("u8", "i8", "0", "0"), False),
    C.MAV_CMD_DO_REPEAT_RELAY: (("u8", "i16", "f", "0"), False),
    C.MAV_CMD_DO_SET_SERVO: (("u8", "u16", "0", "0"), False),
    C.MAV_CMD_DO_REPEAT_SERVO: (("u8", "u16", "i16", "f"), False),
    C.MAV_CMD_DO_LAND_START: (("0", "0", "0", "0"), True),
    C.MAV_CMD_DO_GO_AROUND: (("0", "0", "0", "0"), True),
    C.MAV_CMD_DO_SET_ROI: (("u16", "0", "0", "0"), True),
    C.MAV_CMD_DO_MOUNT_CONTROL: (("f", "f", "f", "0"), False),
    C.MAV_CMD_DO_SET_CAM_TRIGG_DIST: (("f", "0", "u8", "0"), False),
    C.MAV_CMD_DO_FENCE_ENABLE: (("u16", "0", "0", "0"), False),
    C.MAV_CMD_DO_PARACHUTE: (("u16", "0", "0", "0"), False),
    C.MAV_CMD_DO_GRIPPER: (("u8", "u8", "0", "0"), False),
    C.MAV_CMD_DO_AUX_FUNCTION: (("u16", "u8", "0", "0"), False),
    C.MAV_CMD_DO_GUIDED_LIMITS: (("u16", "f", "f", "f"), False),
    C.MAV_CMD_DO_VTOL_TRANSITION: (("u8", "0", "0", "0"), False),
    C.MAV_CMD_DO_SET_RESUME_REPEAT_DIST: (("u16", "0", "0", "0"), False),
}
_LOITERS = (C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS, C.MAV_CMD_NAV_LOITER_TIME,
            C.MAV_CMD_NAV_LOITER_TO_ALT, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_PAYLOAD_PLACE)
_NAN_P4_OK = (C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_VTOL_TAKEOFF)
_REL = {m.MAV_FRAME_GLOBAL: (0, 0), m.MAV_FRAME_GLOBAL_INT: (0, 0), m.MAV_FRAME_MISSION: (0, 0),
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT: (1, 0), m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: (1, 0),
        m.MAV_FRAME_GLOBAL_TERRAIN_ALT: (1, 1), m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: (1, 1)}
_LOCATION_ALT_MAX_M = 83000


def _loiter_params(it: Item) -> tuple[float, float, float, float]:
    """The special packings of AP_Mission for loiters, LAND and PAYLOAD_PLACE."""
    cmd, p1, p2, p3, p4 = it.command, it.param1, it.param2, it.param3, it.param4
    if cmd == C.MAV_CMD_NAV_LOITER_UNLIM:
        r = _cint(abs(p3), 16, False)
        return 0.0, 0.0, float(-r if p3 < 0 else r), 0.0
    if cmd == C.MAV_CMD_NAV_LOITER_TURNS:
        turns = _cint(min(255.0, p1), 8, False)
        big = abs(p3) > 255
        radius = _cint(min(255.0, abs(p3) * 0.1) if big else abs(p3), 8, False)
        r3 = float(-radius if p3 < 0 else radius) * (10 if big else 1)
        return float(turns), 0.0, r3, 1.0 if p4 > 0 else 0.0
    if cmd == C.MAV_CMD_NAV_LOITER_TIME:
        return float(_cint(p1, 16, False)), 0.0, -1.0 if p3 < 0 else 1.0, 1.0 if p4 > 0 else 0.0
    if cmd == C.MAV_CMD_NAV_LOITER_TO_ALT:
        r = _cint(abs(p2), 16, False)
        return 0.0, float(-r if p2 < 0 else r), 0.0, 1.0 if p4 > 0 else 0.0
    if cmd == C.MAV_CMD_NAV_LAND:
        return float(_cint(p1, 16, False)), 0.0, 0.0, -1.0 if (not math.isnan(p4) and p4 < 0) else 1.0
    return f32(_cint(p1 * 100, 16, False) / 100.0), 0.0, 0.0, 0.0  # PAYLOAD_PLACE: max descent, cm


def ardupilot_store(it: Item) -> tuple[int, Item | None]:
    """(MAV_MISSION_RESULT, the item as ArduPilot returns it on read-back) for a mission item."""
    params = (it.param1, it.param2, it.param3, it.param4)
    for i, p in enumerate(params):
        if math.isinf(p) or (math.isnan(p) and not (i == 3 and it.command in _NAN_P4_OK)):
            return m.MAV_MISSION_INVALID_PARAM1 + i, None
    if it.command in _LOITERS:
        out, located = _loiter_params(it), True
    elif it.command in _PARAMS:
        kinds, located = _PARAMS[it.command]
        out = tuple(float(_CAST[k](p)) for k, p in zip(kinds, params))
    else:
        return m.MAV_MISSION_UNSUPPORTED, None
    frame, x, y, z = m.MAV_FRAME_GLOBAL, 0, 0, 0.0
    if located:
        if abs(it.x) > 900_000_000:
            return m.MAV_MISSION_INVALID_PARAM5_X, None
        if abs(it.y) > 1_800_000_000:
            return m.MAV_MISSION_INVALID_PARAM6_Y, None
        if math.isnan(it.z) or abs(it.z) >= _LOCATION_ALT_MAX_M:
            return m.MAV_MISSION_INVALID_PARAM7, None
        if it.frame not in _REL:
            return m.MAV_MISSION_UNSUPPORTED_FRAME, None
        rel, terrain = _REL[it.frame]
        frame = (m.MAV_FRAME_GLOBAL_TERRAIN_ALT if terrain else
                 m.MAV_FRAME_GLOBAL_RELATIVE_ALT if rel else m.MAV_FRAME_GLOBAL)
        alt_cm = _cint(f32(f32(it.z) * f32(100.0)), 32, True)
        x, y, z = it.x, it.y, f32(alt_cm * f32(0.01))
    return ACCEPTED, Item(it.seq, frame, it.command, 0, 1, *(f32(p) for p in out), x, y, z, MISSION)


def ardupilot_store_rally(it: Item) -> tuple[int, Item | None]:
    """MissionItemProtocol_Rally: RALLY_POINT only, relative frames, altitude in whole metres (int16)."""
    if it.command != C.MAV_CMD_NAV_RALLY_POINT:
        return m.MAV_MISSION_UNSUPPORTED, None
    if it.frame not in (m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        return m.MAV_MISSION_UNSUPPORTED_FRAME, None
    if not -32768 <= it.z <= 32767:
        return m.MAV_MISSION_INVALID_PARAM7, None
    return ACCEPTED, Item(it.seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT, it.command, 0, 1, 0.0, 0.0, 0.0, 0.0,
                          it.x, it.y, float(_cint(it.z, 16, True)), RALLY)


_FENCE_CMDS = (C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
               C.MAV_CMD_NAV_FENCE_RETURN_POINT, C.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
               C.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)


def ardupilot_store_fence(it: Item) -> tuple[int, Item | None]:
    """MissionItemProtocol_Fence: vertex count (uint8) or radius in param1, altitude dropped."""
    if it.frame not in _REL or it.frame == m.MAV_FRAME_MISSION:
        return m.MAV_MISSION_UNSUPPORTED_FRAME, None
    if it.command not in _FENCE_CMDS:
        return m.MAV_MISSION_UNSUPPORTED, None
    if it.command == C.MAV_CMD_NAV_FENCE_RETURN_POINT:
        p1 = 0.0
    elif it.command in _FENCE_CMDS[:2]:
        p1 = float(_cint(it.param1, 8, False))
    else:
        p1 = f32(it.param1)
    return ACCEPTED, Item(it.seq, m.MAV_FRAME_GLOBAL, it.command, 0, 1, p1, 0.0, 0.0, 0.0, it.x, it.y, 0.0, FENCE)


def ardupilot_fence_valid(items: list[Item]) -> bool:
    """``AC_PolyFence_loader::validate_fence`` on a whole fence upload: every polygon a run of param1 (>= 3)
    vertices of one command with the same param1, circles of positive radius.  ArduPilot refuses the
    whole upload otherwise (ACK MAV_MISSION_ERROR, "Fence validation failed") and keeps its old fence."""
    i = 0
    while i < len(items):
        it = items[i]
        if it.command in _FENCE_CMDS[:2]:
            n = int(it.param1)
            run = items[i:i + n]
            if n < 3 or len(run) != n or any(r.command != it.command or int(r.param1) != n for r in run):
                return False
            i += n
            continue
        if it.command in _FENCE_CMDS[3:] and not it.param1 > 0:
            return False
        i += 1
    return True


def store_item(autopilot: str, it: Item) -> tuple[int, Item | None]:
    """Dispatch on autopilot and mission type (PX4: :func:`sitl_mock.px4.px4_store`)."""
    if autopilot == "px4":
        from .px4 import px4_store
        return px4_store(it)
    if it.mission_type == RALLY:
        return ardupilot_store_rally(it)
    if it.mission_type == FENCE:
        return ardupilot_store_fence(it)
    return ardupilot_store(it)


def home_item(lat_e7: int, lon_e7: int, alt_m: float) -> Item:
    """Item 0 as ArduPilot returns it: a WAYPOINT at home, altitude above mean sea level."""
    return Item(0, m.MAV_FRAME_GLOBAL, C.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                lat_e7, lon_e7, f32(int(alt_m * 100) * f32(0.01)), MISSION)


def save_state(path: Path, state: dict[str, list[Item]]) -> None:
    """Write the vehicle's items atomically (temporary file + os.replace)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {k: [list(astuple(i)) for i in v] for k, v in state.items()}
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data), encoding="utf-8")
    os.replace(tmp, path)


def load_state(path: Path) -> dict[str, list[Item]]:
    """Read a state file written by :func:`save_state`; empty if there is none."""
    if not path.exists():
        return {}
    data = json.loads(path.read_text(encoding="utf-8"))
    return {k: [Item(*row) for row in v] for k, v in data.items()}
