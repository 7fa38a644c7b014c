"""ArduCopter's and PX4's parameters and the MAVLink parameter protocol, as each autopilot serves them.

PARAM_REQUEST_READ (by name, or by index when ``param_index`` >= 0) answers one PARAM_VALUE;
PARAM_REQUEST_LIST streams them all; PARAM_SET stores the value (rounded to the parameter's type,
as AP_Param does: an integer gets 0.01 added away from zero, is truncated and clamped to its type)
and answers PARAM_VALUE with what is now held, on every link.  An unknown name, a NaN or an infinite
value gets no answer and changes nothing, as ``GCS_MAVLINK::handle_param_set`` does.  Values travel
as floats (ArduPilot sets MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT).

Defaults and types are ArduCopter 4.x's (RTL_ALT is an AP_Int32 in cm); the mock's flight reads
WPNAV_SPEED_UP / _DN, RTL_ALT, DISARM_DELAY and, with the fence on, FENCE_ALT_MAX - FENCE_MARGIN as a
cap of the RTL altitude (``ModeRTL::compute_return_target``).

PX4 (``mavlink_parameters.cpp``; ``--autopilot px4``) packs an INT32 parameter's bytes into the float
field, both ways (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).  A PARAM_SET of an unknown name
answers the STATUSTEXT "[pm] unknown param: NAME", one whose param_type is not the parameter's
"[pm] param types mismatch param: NAME", and neither sets anything nor sends a PARAM_VALUE; otherwise
the raw value is stored and sent back.  Its table holds the multicopter defaults the mock flies
(MPC_XY_CRUISE, MPC_Z_V_AUTO_UP / _DN, MPC_LAND_SPEED, RTL_RETURN_ALT, COM_DISARM_PRFLT) and the
geofence's GF_ACTION / GF_MAX_VER_DIST.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from . import px4 as px4m
from .dialect import mavlink2 as m

I8, I16, I32, F = m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_INT16, m.MAV_PARAM_TYPE_INT32, m.MAV_PARAM_TYPE_REAL32

#: name -> (type, ArduCopter default)
ARDUCOPTER_PARAMS: dict[str, tuple[int, float]] = {
    "DISARM_DELAY": (I8, 10),          # s on the ground armed before auto-disarm (0: never)
    "FENCE_ENABLE": (I8, 0),
    "FENCE_TYPE": (I8, 7),             # bit 0 max altitude, bit 1 circle, bit 2 polygon, bit 3 min altitude
    "FENCE_ACTION": (I8, 1),           # 0 report, 1 RTL or land, 2 land, 3 SmartRTL or RTL or land, 4 brake or land
    "FENCE_ALT_MAX": (F, 100.0),       # m
    "FENCE_RADIUS": (F, 300.0),        # m
    "FENCE_MARGIN": (F, 2.0),          # m
    "RTL_ALT": (I32, 1500),            # cm: RTL climbs to at least this, never descends (0: current altitude)
    "RTL_ALT_FINAL": (I16, 0),         # cm
    "RTL_CLIMB_MIN": (I16, 0),         # cm climbed at least on entering RTL
    "RTL_SPEED": (I16, 0),             # cm/s (0: WPNAV_SPEED)
    "LAND_SPEED": (I16, 50),           # cm/s below LAND_ALT_LOW
    "WPNAV_SPEED": (F, 1000.0),        # cm/s
    "WPNAV_SPEED_UP": (F, 250.0),      # cm/s
    "WPNAV_SPEED_DN": (F, 150.0),      # cm/s
    "WPNAV_RADIUS": (F, 200.0),        # cm
    "ARMING_CHECK": (I32, 1),
}


#: name -> (type, PX4 multicopter default)
PX4_PARAMS: dict[str, tuple[int, float]] = {
    "COM_DISARM_PRFLT": (F, px4m.DISARM_PREFLIGHT_S),    # s armed on the ground before auto-disarm
    "GF_ACTION": (I32, 2),             # 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land
    "GF_MAX_HOR_DIST": (F, 0.0),       # m from home (0: off)
    "GF_MAX_VER_DIST": (F, 0.0),       # m above home (0: off)
    "MPC_LAND_SPEED": (F, px4m.LAND_M_S),
    "MPC_XY_CRUISE": (F, px4m.SPEED_M_S),
    "MPC_Z_V_AUTO_DN": (F, px4m.DOWN_M_S),
    "MPC_Z_V_AUTO_UP": (F, px4m.UP_M_S),
    "RTL_DESCEND_ALT": (F, 30.0),      # m
    "RTL_RETURN_ALT": (F, 60.0),       # m: Return climbs to it unless higher already
}


def _typed(kind: int, value: float) -> float:
    """What AP_Param keeps of ``value`` for a parameter of ``kind`` (integers are truncated and clamped)."""
    if kind == F:
        return float(value)
    lo, hi = {I8: (-128, 127), I16: (-32768, 32767), I32: (-2**31, 2**31 - 1)}[kind]
    return float(max(lo, min(hi, int(value + math.copysign(0.01, value)))))


@dataclass
class ParamTable:
    """One vehicle's parameters (name -> value) in their ArduPilot order."""

    values: dict[str, float]
    kinds: dict[str, int]
    px4: bool = False

    @classmethod
    def ardupilot(cls, overrides: dict[str, float] | None = None, *, px4: bool = False) -> "ParamTable":
        """ArduCopter's table (``px4``: PX4's) with ``overrides``; ValueError naming an unknown parameter."""
        table = PX4_PARAMS if px4 else ARDUCOPTER_PARAMS
        kinds = {k: t for k, (t, _) in table.items()}
        values = {k: _typed(t, v) for k, (t, v) in table.items()}
        for k, v in (overrides or {}).items():
            if k not in kinds:
                raise ValueError(f"unknown parameter {k!r}; known: {', '.join(kinds)}")
            values[k] = _typed(kinds[k], v)
        return cls(values, kinds, px4)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def flight_rates(self) -> dict:
        """Speeds (m/s) and RTL altitude of the mock's kinematic flight (:class:`~sitl_mock.flight.MissionFlight`)."""
        v = self.values
        if self.px4:
            return {"speed_m_s": v["MPC_XY_CRUISE"], "up_m_s": v["MPC_Z_V_AUTO_UP"], "down_m_s": v["MPC_Z_V_AUTO_DN"],
                    "land_m_s": v["MPC_LAND_SPEED"], "rtl_alt_m": v["RTL_RETURN_ALT"], "px4": True}
        return {"speed_m_s": v["WPNAV_SPEED"] / 100, "up_m_s": v["WPNAV_SPEED_UP"] / 100,
                "down_m_s": v["WPNAV_SPEED_DN"] / 100, "land_m_s": v["LAND_SPEED"] / 100,
                "rtl_alt_m": self.rtl_alt_m(), "px4": False}

    def disarm_delay_s(self) -> float:
        """Seconds armed on the ground before the vehicle disarms itself (0: never)."""
        return self.values["COM_DISARM_PRFLT" if self.px4 else "DISARM_DELAY"]

    def rtl_alt_m(self) -> float:
        """The altitude RTL climbs to (m; it never descends): PX4's RTL_RETURN_ALT, or ArduCopter's RTL_ALT capped
        at FENCE_ALT_MAX - FENCE_MARGIN when the altitude fence is on, as ``ModeRTL::compute_return_target`` does."""
        if self.px4:
            return self.values["RTL_RETURN_ALT"]
        alt = self.values["RTL_ALT"] / 100.0
        if self.values["FENCE_ENABLE"] >= 1 and int(self.values["FENCE_TYPE"]) & 1:
            alt = min(alt, self.values["FENCE_ALT_MAX"] - self.values["FENCE_MARGIN"])
        return alt

    def message(self, name: str):
        names = list(self.values)
        value = self.values[name]
        if self.px4 and self.kinds[name] == I32:             # the integer's bytes in the float field
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return m.MAVLink_param_value_message(name.encode(), value, self.kinds[name], len(names), names.index(name))

    def _px4_set(self, msg, name: str, send, broadcast) -> None:
        if name not in self.values:
            send(m.MAVLink_statustext_message(m.MAV_SEVERITY_INFO, f"[pm] unknown param: {name}".encode()))
        elif msg.param_type != self.kinds[name]:
            send(m.MAVLink_statustext_message(m.MAV_SEVERITY_INFO, f"[pm] param types mismatch param: {name}"
                                              .encode()))
        else:
            raw = msg.param_value
            self.values[name] = (float(struct.unpack("<i", struct.pack("<f", raw))[0]) if self.kinds[name] == I32
                                 else float(raw))
            broadcast(self.message(name))

    @staticmethod
    def _name(raw) -> str:
        text = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
        return text.split("\x00", 1)[0]

    def handle(self, msg, send, broadcast) -> bool:
        """Serve PARAM_REQUEST_READ / _LIST / PARAM_SET; True if ``msg`` was one of them."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_READ":
            names = list(self.values)
            name = names[msg.param_index] if 0 <= msg.param_index < len(names) else self._name(msg.param_id)
            if name in self.values:
                send(self.message(name))
            return True
        if kind == "PARAM_REQUEST_LIST":
            for name in self.values:
                send(self.message(name))
            return True
        if kind == "PARAM_SET":
            name = self._name(msg.param_id)
            if self.px4:
                self._px4_set(msg, name, send, broadcast)
            elif name in self.values and math.isfinite(msg.param_value):
                self.values[name] = _typed(self.kinds[name], msg.param_value)
                broadcast(self.message(name))       # ArduPilot tells every link of the change
            return True
        return False
