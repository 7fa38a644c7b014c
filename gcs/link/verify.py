"""Verify a read-back: every field of every item, accepting (and reporting) what the autopilot rewrites.

Fields are compared as the wire carries them: lat/lon (x, y) exactly in 1e-7 degrees, altitude
(z) to ``alt_tolerance_m`` (1 cm), params as float32 (NaN equal to NaN), command, frame,
autocontinue and mission type exactly; ``current`` is vehicle state and is not compared.

ArduPilot (Copter) stores items in 15-byte commands (``AP_Mission::mavlink_int_to_mission_cmd``),
so on read-back it returns: item 0 as its home; params it holds in integer fields truncated
(a WAYPOINT's or LOITER_TIME's hold time); params it does not store as 0; LOITER_TIME param3 and
LAND param4 as a direction ±1; loiter cross-track as a 0/1 flag; frames in their non-INT form
(6 → 3, 5 → 0, 11 → 10); DO_/CONDITION_ items without position (frame 0, x = y = z = 0);
altitudes in whole centimetres; autocontinue always 1.  Rally points come back with whole-metre
altitudes and fence points without altitude.  PX4 (``mavlink_mission.cpp``, measured on PX4 SITL)
returns global frames in their *_INT form over MISSION_REQUEST_INT (0 → 5, 3 → 6) and stores
TAKEOFF param1, WAYPOINT param3 and DO_CHANGE_SPEED param4 as 0 and a NaN LOITER_TIME param4 as 0.
A difference of exactly that kind is a *rewrite* (reported, accepted); any other difference is a
*mismatch*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import VerifyError
from ..mission.items import MissionItem, command_name
from .connection import m

C = m
_K, _I, _Z, _S, _F, _N = "keep", "int", "zero", "sign", "flag", "nan0"
#: ArduPilot Copter: what is kept of param1..param4, per command (unlisted commands: kept as sent)
ARDUPILOT_PARAMS: dict[int, tuple[str, str, str, str]] = {
    C.MAV_CMD_NAV_WAYPOINT: (_I, _Z, _Z, _Z), C.MAV_CMD_NAV_LOITER_UNLIM: (_Z, _Z, _I, _Z),
    C.MAV_CMD_NAV_LOITER_TURNS: (_I, _Z, _I, _F), C.MAV_CMD_NAV_LOITER_TIME: (_I, _Z, _S, _F),
    C.MAV_CMD_NAV_RETURN_TO_LAUNCH: (_Z, _Z, _Z, _Z), C.MAV_CMD_NAV_LAND: (_I, _Z, _Z, _S),
    C.MAV_CMD_NAV_TAKEOFF: (_I, _Z, _Z, _Z), C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: (_I, _Z, _Z, _Z),
    C.MAV_CMD_NAV_LOITER_TO_ALT: (_Z, _I, _Z, _F), C.MAV_CMD_NAV_SPLINE_WAYPOINT: (_I, _Z, _Z, _Z),
    C.MAV_CMD_NAV_GUIDED_ENABLE: (_I, _Z, _Z, _Z), C.MAV_CMD_NAV_DELAY: (_K, _I, _I, _I),
    C.MAV_CMD_NAV_VTOL_TAKEOFF: (_Z, _Z, _Z, _Z), C.MAV_CMD_NAV_VTOL_LAND: (_I, _Z, _Z, _Z),
    C.MAV_CMD_NAV_PAYLOAD_PLACE: (_K, _Z, _Z, _Z),
    C.MAV_CMD_CONDITION_DELAY: (_K, _Z, _Z, _Z), C.MAV_CMD_CONDITION_DISTANCE: (_K, _Z, _Z, _Z),
    C.MAV_CMD_CONDITION_YAW: (_K, _K, _I, _I), C.MAV_CMD_DO_JUMP: (_I, _I, _Z, _Z),
    C.MAV_CMD_DO_CHANGE_SPEED: (_I, _K, _K, _Z), C.MAV_CMD_DO_SET_HOME: (_I, _Z, _Z, _Z),
    C.MAV_CMD_DO_SET_RELAY: (_I, _I, _Z, _Z), C.MAV_CMD_DO_REPEAT_RELAY: (_I, _I, _K, _Z),
    C.MAV_CMD_DO_SET_SERVO: (_I, _I, _Z, _Z), C.MAV_CMD_DO_REPEAT_SERVO: (_I, _I, _I, _K),
    C.MAV_CMD_DO_LAND_START: (_Z, _Z, _Z, _Z), C.MAV_CMD_DO_GO_AROUND: (_Z, _Z, _Z, _Z),
    C.MAV_CMD_DO_SET_ROI: (_I, _Z, _Z, _Z), C.MAV_CMD_DO_MOUNT_CONTROL: (_K, _K, _K, _Z),
    C.MAV_CMD_DO_SET_CAM_TRIGG_DIST: (_K, _Z, _I, _Z), C.MAV_CMD_DO_FENCE_ENABLE: (_I, _Z, _Z, _Z),
    C.MAV_CMD_DO_PARACHUTE: (_I, _Z, _Z, _Z), C.MAV_CMD_DO_GRIPPER: (_I, _I, _Z, _Z),
    C.MAV_CMD_DO_AUX_FUNCTION: (_I, _I, _Z, _Z), C.MAV_CMD_DO_GUIDED_LIMITS: (_I, _K, _K, _K),
}
#: ArduPilot keeps a position (frame, x, y, z) only for these commands
ARDUPILOT_LOCATED = frozenset((
    C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM, C.MAV_CMD_NAV_LOITER_TURNS, C.MAV_CMD_NAV_LOITER_TIME,
    C.MAV_CMD_NAV_LAND, C.MAV_CMD_NAV_TAKEOFF, C.MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT,
    C.MAV_CMD_NAV_LOITER_TO_ALT, C.MAV_CMD_NAV_SPLINE_WAYPOINT, C.MAV_CMD_NAV_GUIDED_ENABLE,
    C.MAV_CMD_DO_SET_HOME, C.MAV_CMD_DO_LAND_START, C.MAV_CMD_DO_GO_AROUND, C.MAV_CMD_DO_SET_ROI,
    C.MAV_CMD_NAV_VTOL_TAKEOFF, C.MAV_CMD_NAV_VTOL_LAND, C.MAV_CMD_NAV_PAYLOAD_PLACE))
_NON_INT_FRAME = {C.MAV_FRAME_GLOBAL_INT: C.MAV_FRAME_GLOBAL,
                  C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: C.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  C.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: C.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                  C.MAV_FRAME_MISSION: C.MAV_FRAME_GLOBAL}
_WHY = {_I: "held as an integer", _Z: "not stored", _S: "stored as a direction ±1", _F: "stored as a 0/1 flag",
        _N: "NaN stored as 0"}
#: PX4: what is kept of param1..param4 (unlisted commands: kept as sent)
PX4_PARAMS: dict[int, tuple[str, str, str, str]] = {
    C.MAV_CMD_NAV_TAKEOFF: (_Z, _K, _K, _K), C.MAV_CMD_NAV_WAYPOINT: (_K, _K, _Z, _K),
    C.MAV_CMD_NAV_LOITER_TIME: (_K, _K, _K, _N), C.MAV_CMD_DO_CHANGE_SPEED: (_K, _K, _K, _Z),
}
#: PX4 sends global frames back in their *_INT form over MISSION_REQUEST_INT
_INT_FRAME = {C.MAV_FRAME_GLOBAL: C.MAV_FRAME_GLOBAL_INT,
              C.MAV_FRAME_GLOBAL_RELATIVE_ALT: C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True)
class FieldDiff:
    """One field that came back different: ``rewrite`` True if the autopilot is known to do that."""

    seq: int
    command: str
    field: str
    expected: float
    actual: float
    rewrite: bool
    why: str = ""

    def __str__(self) -> str:
        if self.field == "home":
            return f"item 0: {self.why}"
        why = f" ({self.why})" if self.why else ""
        return f"item {self.seq} {self.command} {self.field}: sent {self.expected:g}, vehicle holds {self.actual:g}{why}"


@dataclass(frozen=True)
class VerifyReport:
    """Outcome of :func:`verify_mission`: ok, counts, leading items that match, mismatches, rewrites."""

    ok: bool
    expected_count: int
    actual_count: int
    matching_prefix: int
    mismatches: tuple[FieldDiff, ...]
    rewrites: tuple[FieldDiff, ...]
    autopilot: str

    def summary(self) -> str:
        """One line: 'verified 120 items …', 'partial mission, 37 of 120 items …' or the first mismatch."""
        n, k = self.expected_count, self.actual_count
        if self.ok:
            extra = (f" ({self.autopilot} rewrote {len(self.rewrites)} field"
                     f"{'s' if len(self.rewrites) != 1 else ''} as it is known to)") if self.rewrites else ""
            return f"verified {n} items{extra}"
        if k < n and self.matching_prefix >= k:
            return f"partial mission, {k} of {n} items — upload again"
        if k != n:
            return f"the vehicle holds {k} items, {n} expected ({self.matching_prefix} leading items match) — upload again"
        more = f" (+{len(self.mismatches) - 1} more)" if len(self.mismatches) > 1 else ""
        return f"{self.mismatches[0]}{more} — upload again"

    def raise_for(self, sysid: int) -> None:
        """Raise VerifyError('sysid N: …') unless the vehicle holds exactly the mission."""
        if not self.ok:
            raise VerifyError(f"sysid {sysid}: {self.summary()}")


def _f32_same(a: float, b: float) -> bool:
    fa, fb = np.float32(a), np.float32(b)
    return bool(fa == fb or (np.isnan(fa) and np.isnan(fb)))


def _param_rewrite(kind: str, sent: float, got: float) -> bool:
    """Is ``got`` what ArduPilot makes of ``sent`` for a param stored as ``kind``?"""
    if kind == _Z:
        return got == 0.0
    if kind == _S:
        return got in (-1.0, 1.0) and (got < 0) == (not math.isnan(sent) and sent < 0)
    if kind == _F:
        return got == (1.0 if (not math.isnan(sent) and sent > 0) else 0.0)
    if kind == _N:
        return math.isnan(sent) and got == 0.0
    if kind == _I:
        return math.isfinite(sent) and got == float(int(got)) and abs(got) == math.trunc(abs(sent))
    return False


def _compare(e: MissionItem, a: MissionItem, autopilot: str, alt_tol: float) -> list[FieldDiff]:
    out: list[FieldDiff] = []
    name = command_name(e.command)
    ardu, px4 = autopilot == "ardupilot", autopilot == "px4"

    def diff(fld, ev, av, rewrite, why=""):
        out.append(FieldDiff(e.seq, name, fld, float(ev), float(av), rewrite, why))

    if a.command != e.command:
        diff("command", e.command, a.command, False, f"vehicle holds {command_name(a.command)}")
        return out
    if a.mission_type != e.mission_type:
        diff("mission_type", e.mission_type, a.mission_type, False)
    mt = e.mission_type
    located = not ardu or mt != m.MAV_MISSION_TYPE_MISSION or e.command in ARDUPILOT_LOCATED
    if ardu and not located:
        for fld in ("frame", "x", "y", "z"):
            ev, av = getattr(e, fld), getattr(a, fld)
            if av != ev:
                diff(fld, ev, av, av == 0, "ArduPilot keeps no position for this command")
    else:
        if a.frame != e.frame:
            ok = ardu and (_NON_INT_FRAME.get(e.frame, e.frame) == a.frame or
                           (mt == m.MAV_MISSION_TYPE_FENCE and a.frame == m.MAV_FRAME_GLOBAL))
            ok_px4 = px4 and _INT_FRAME.get(e.frame) == a.frame
            diff("frame", e.frame, a.frame, ok or ok_px4, "returned in its non-INT form" if ok else
                 "PX4: returned in its *_INT form" if ok_px4 else "")
        for fld in ("x", "y"):
            if getattr(a, fld) != getattr(e, fld):
                diff(fld, getattr(e, fld), getattr(a, fld), False, "lat/lon must match to 1e-7°")
        if not abs(a.z - e.z) <= alt_tol + 1e-4 and not (math.isnan(a.z) and math.isnan(e.z)):
            if ardu and mt == m.MAV_MISSION_TYPE_FENCE:
                diff("z", e.z, a.z, a.z == 0, "fence points keep no altitude")
            elif ardu and mt == m.MAV_MISSION_TYPE_RALLY:
                diff("z", e.z, a.z, a.z == math.trunc(e.z), "rally altitude held in whole metres")
            else:
                diff("z", e.z, a.z, False, f"altitude must match to {alt_tol * 100:g} cm")
    if ardu and mt == m.MAV_MISSION_TYPE_MISSION:
        kinds = ARDUPILOT_PARAMS.get(e.command, (_K,) * 4)
    elif ardu and mt == m.MAV_MISSION_TYPE_RALLY:
        kinds = (_Z,) * 4
    elif ardu and mt == m.MAV_MISSION_TYPE_FENCE:
        kinds = (_I if e.command in (C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                     C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION) else _K, _Z, _Z, _Z)
    elif px4 and mt == m.MAV_MISSION_TYPE_MISSION:
        kinds = PX4_PARAMS.get(e.command, (_K,) * 4)
    else:
        kinds = (_K,) * 4
    who = "ArduPilot" if ardu else "PX4"
    for i, (kind, ev, av) in enumerate(zip(kinds, e.params, a.params), start=1):
        if not _f32_same(ev, av):
            ok = kind != _K and _param_rewrite(kind, ev, av)
            diff(f"param{i}", ev, av, ok, f"{who}: {_WHY[kind]}" if ok else "")
    if a.autocontinue != e.autocontinue:
        diff("autocontinue", e.autocontinue, a.autocontinue, ardu and a.autocontinue == 1,
             "ArduPilot always returns 1" if ardu else "")
    return out


def verify_mission(expected: Sequence[MissionItem], actual: Sequence[MissionItem], autopilot: str, *,
                   alt_tolerance_m: float = 0.01) -> VerifyReport:
    """Compare the read-back ``actual`` with the uploaded ``expected`` items (see the module docstring)."""
    mismatches: list[FieldDiff] = []
    rewrites: list[FieldDiff] = []
    prefix, prefix_open = 0, True
    for i, (e, a) in enumerate(zip(expected, actual)):
        if (i == 0 and autopilot == "ardupilot" and e.mission_type == m.MAV_MISSION_TYPE_MISSION
                and a.command == m.MAV_CMD_NAV_WAYPOINT):
            if (a.x, a.y) != (e.x, e.y) or abs(a.z - e.z) > alt_tolerance_m:
                rewrites.append(FieldDiff(0, "NAV_WAYPOINT", "home", 0, 0, True,
                                          f"item 0 is the vehicle's home: {a.x / 1e7:.7f}, {a.y / 1e7:.7f}, "
                                          f"{a.z:.2f} m AMSL"))
            diffs = []
        else:
            diffs = _compare(e, a, autopilot, alt_tolerance_m)
        bad = [d for d in diffs if not d.rewrite]
        mismatches += bad
        rewrites += [d for d in diffs if d.rewrite]
        if prefix_open and not bad:
            prefix += 1
        else:
            prefix_open = False
    ok = not mismatches and len(expected) == len(actual)
    return VerifyReport(ok, len(expected), len(actual), prefix, tuple(mismatches), tuple(rewrites), autopilot)
