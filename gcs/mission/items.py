"""Mission items as MAVLink carries them (``MISSION_ITEM_INT``), and a whole mission.

A :class:`MissionItem` holds exactly the fields of a ``MISSION_ITEM_INT``: ``x``/``y`` are
int32 (for a global frame latitude/longitude in 1e-7 degrees), ``param1..4`` and ``z`` are
*float32 on the wire*.  The dataclass stores them as Python floats as given, so a planner's
``z = 150.3`` stays readable; :meth:`MissionItem.to_wire` rounds them to float32 (what a
vehicle or a file read back holds) and :func:`wire_equal` compares two items the way a
read-back should be judged: ints exactly, params as float32, ``z`` to 1 cm, NaN equal to NaN.

How ``x``/``y`` scale to a number in a text file depends on the frame (:func:`xy_scale`):
1e7 for global frames, 1 for ``MAV_FRAME_MISSION`` (a DO command's raw param5/6, as QGC
and MAVSDK treat it) and 1e4 for local frames (metres * 1e4, as the MAVLink spec says).

Home: ArduPilot keeps the home position as mission item 0 (uploaded, then overwritten by the
vehicle); PX4 has no home item.  :class:`Mission` records which layout its items follow and
:func:`for_autopilot` converts, shifting ``DO_JUMP`` targets by the inserted/removed item.
"""

from __future__ import annotations

import math
import operator
import os
from dataclasses import dataclass, replace
from typing import Iterable, Sequence

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
# constants from the common dialect: ardupilotmega's values, faster to import (issue 10); names: _names
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from ..errors import MissionFormatError  # noqa: E402

AUTOPILOTS = ("ardupilot", "px4")
#: alt tolerance of :func:`wire_equal` (m): float32 keeps ~6e-5 m at 500 m
WIRE_ALT_TOL_M = 0.01

_GLOBAL_FRAMES = frozenset((
    mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_INT,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
_INT32 = (-(2 ** 31), 2 ** 31 - 1)
_F32_MAX = float(np.finfo(np.float32).max)
_F32_OVERFLOW = 2.0 ** 128 - 2.0 ** 103          # |v| from here on rounds to float32 inf


def xy_scale(frame: int) -> int:
    """Int units per file unit of x/y in ``frame``: 10**7 (global, deg), 1 (MISSION, raw), 10**4 (local, m)."""
    if frame in _GLOBAL_FRAMES:
        return 10 ** 7
    if frame == mavlink2.MAV_FRAME_MISSION:
        return 1
    return 10 ** 4


def f32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a Python float (NaN stays NaN)."""
    return float(np.float32(value))


def format_f32(value: float) -> str:
    """Shortest positional decimal that reads back (via double, as strtod+cast does) to the same float32."""
    if math.isnan(value):
        return "NaN"
    return np.format_float_positional(np.float32(value), unique=True, trim="-")


def _f32_param(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MissionFormatError(f"mission item {what}={value!r} is not a number; give a float") from None
    if not math.isnan(v) and not abs(v) < _F32_OVERFLOW:
        raise MissionFormatError(f"mission item {what}={v!r} does not fit a float32; give a finite value "
                                 f"within ±{_F32_MAX:.3g} (or NaN)")
    return v


def _int_field(value, what: str, lo: int, hi: int) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise MissionFormatError(f"mission item {what}={value!r} is not an integer") from None
    if not lo <= v <= hi:
        raise MissionFormatError(f"mission item {what}={v} is outside [{lo}, {hi}]")
    return int(v)


def _f32_key(v: float):
    """Equality/hash key of a float field: NaN equal to NaN."""
    return ("nan",) if math.isnan(v) else (v + 0.0,)


_INT_FIELDS = (("seq", 0, 65535), ("frame", 0, 255), ("command", 0, 65535), ("x", *_INT32), ("y", *_INT32),
               ("autocontinue", 0, 1), ("current", 0, 1), ("mission_type", 0, 255))


@dataclass(frozen=True, eq=False)
class MissionItem:
    """One ``MISSION_ITEM_INT``: x/y int32 (1e-7 deg in global frames), params and z float32 on the wire.

    Equality compares every field exactly (NaN equal to NaN); see :func:`wire_equal` for the
    float32-aware comparison a read-back needs.
    """

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1
    current: int = 0
    mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        # the fields already of the right type and range are kept as they are (the plan builds thousands);
        # the others go through the converters, which also word the error
        put = object.__setattr__
        for name, lo, hi in _INT_FIELDS:
            v = getattr(self, name)
            if type(v) is not int or not lo <= v <= hi:
                put(self, name, _int_field(v, name if name == "seq" else f"seq {self.seq} {name}", lo, hi))
        for name in ("param1", "param2", "param3", "param4", "z"):
            v = getattr(self, name)
            if type(v) is not float or not (v != v or abs(v) < _F32_OVERFLOW):
                put(self, name, _f32_param(v, f"seq {self.seq} {name}"))

    def _key(self):
        return (self.seq, self.frame, self.command, *map(_f32_key, self.params), self.x, self.y,
                _f32_key(self.z), self.autocontinue, self.current, self.mission_type)

    def __eq__(self, other):
        return self._key() == other._key() if isinstance(other, MissionItem) else NotImplemented

    def __hash__(self):
        return hash(self._key())

    @property
    def params(self) -> tuple[float, float, float, float]:
        """(param1, param2, param3, param4)."""
        return (self.param1, self.param2, self.param3, self.param4)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (``x`` / 1e7; meaningful in global frames)."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (``y`` / 1e7; meaningful in global frames)."""
        return self.y / 1e7

    @property
    def name(self) -> str:
        """The command's name without ``MAV_CMD_``, e.g. ``"NAV_WAYPOINT"``."""
        return command_name(self.command)

    @classmethod
    def nav(cls, command: int, lat_deg: float, lon_deg: float, alt_m: float, param1: float = 0.0,
            param2: float = 0.0, param3: float = 0.0, param4: float = 0.0, *,
            frame: int = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, seq: int = 0, current: int = 0,
            autocontinue: int = 1) -> "MissionItem":
        """A positional item at (lat_deg, lon_deg) degrees, alt_m metres in ``frame`` (default: above home)."""
        lat, lon = float(lat_deg), float(lon_deg)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise MissionFormatError(f"mission item {command_name(command)}: lat={lat_deg!r}, lon={lon_deg!r} "
                                     "is not a WGS 84 position (|lat| <= 90, |lon| <= 180)")
        return cls(seq, frame, command, param1, param2, param3, param4, deg_to_e7(lat), deg_to_e7(lon),
                   alt_m, autocontinue, current)

    @classmethod
    def cmd(cls, command: int, param1: float = 0.0, param2: float = 0.0, param3: float = 0.0,
            param4: float = 0.0, *, x: int = 0, y: int = 0, z: float = 0.0,
            frame: int = mavlink2.MAV_FRAME_MISSION, seq: int = 0, current: int = 0,
            autocontinue: int = 1) -> "MissionItem":
        """A non-positional (DO_/CONDITION_) item; in ``MAV_FRAME_MISSION`` x/y are raw param5/param6."""
        return cls(seq, frame, command, param1, param2, param3, param4, x, y, z, autocontinue, current)

    def to_wire(self) -> "MissionItem":
        """This item with params and z rounded to float32: what a vehicle or a file gives back."""
        return replace(self, param1=f32(self.param1), param2=f32(self.param2), param3=f32(self.param3),
                       param4=f32(self.param4), z=f32(self.z))


def round_half_away(value: float) -> int:
    """Nearest integer, halves away from zero (C's ``std::round``, as MAVSDK scales x/y)."""
    a = abs(value)
    n = math.floor(a)
    n += a - n >= 0.5
    return int(n if value >= 0 else -n)


def deg_to_e7(deg: float) -> int:
    """Degrees to int 1e-7 degrees, rounded to nearest (the MISSION_ITEM_INT x/y of a global frame)."""
    return round_half_away(float(deg) * 1e7)


@dataclass(frozen=True, eq=False)
class Home:
    """Home (launch) position: lat/lon as int 1e-7 deg, alt_m metres AMSL (z of ArduPilot's item 0).

    ``alt_m`` may be NaN: unknown (a .plan's ``null``); equality treats NaN as equal to NaN.
    """

    x: int
    y: int
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _int_field(self.x, "home x", -900_000_000, 900_000_000))
        object.__setattr__(self, "y", _int_field(self.y, "home y", -1_800_000_000, 1_800_000_000))
        object.__setattr__(self, "alt_m", _f32_param(self.alt_m, "home alt_m"))

    def __eq__(self, other):
        return ((self.x, self.y, _f32_key(self.alt_m)) == (other.x, other.y, _f32_key(other.alt_m))
                if isinstance(other, Home) else NotImplemented)

    def __hash__(self):
        return hash((self.x, self.y, _f32_key(self.alt_m)))

    @classmethod
    def from_deg(cls, lat_deg: float, lon_deg: float, alt_m: float = 0.0) -> "Home":
        """Home at (lat_deg, lon_deg) degrees and alt_m metres."""
        return cls(deg_to_e7(lat_deg), deg_to_e7(lon_deg), alt_m)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees."""
        return self.y / 1e7

    def item(self, seq: int = 0) -> MissionItem:
        """ArduPilot's home item: NAV_WAYPOINT in MAV_FRAME_GLOBAL (alt AMSL), params 0, current 0."""
        return MissionItem(seq, mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_CMD_NAV_WAYPOINT, x=self.x, y=self.y,
                           z=self.alt_m)


def _check_list(items: tuple, mission_type: int, what: str) -> None:
    for i, it in enumerate(items):
        if not isinstance(it, MissionItem):
            raise MissionFormatError(f"mission {what}[{i}] is a {type(it).__name__}, not a MissionItem")
        if it.seq != i:
            raise MissionFormatError(f"mission {what}[{i}] has seq {it.seq}; seq must run 0, 1, 2, ... "
                                     "(renumber with Mission.assemble or dataclasses.replace)")
        if it.mission_type != mission_type:
            raise MissionFormatError(f"mission {what}[{i}] has mission_type {it.mission_type}, expected "
                                     f"{mavlink2.enums['MAV_MISSION_TYPE'][mission_type].name}")
    if sum(it.current for it in items) > 1:
        raise MissionFormatError(f"mission {what}: more than one item has current=1; mark at most one")


@dataclass(frozen=True)
class Mission:
    """A vehicle's mission: items (+ geofence and rally items) in one autopilot's layout.

    ``autopilot`` "ardupilot": ``items[0]`` is the home item and ``home`` is taken from it when
    not given (and must agree with it when given).  "px4": no home item; ``home`` is optional
    (a .plan needs it).  ``fence``/``rally`` hold MAV_MISSION_TYPE_FENCE/RALLY items.
    """

    items: tuple[MissionItem, ...]
    autopilot: str = "ardupilot"
    home: Home | None = None
    vehicle_type: int = mavlink2.MAV_TYPE_QUADROTOR
    cruise_speed_m_s: float = 15.0
    hover_speed_m_s: float = 5.0
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()

    def __post_init__(self) -> None:
        for name in ("items", "fence", "rally"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.autopilot not in AUTOPILOTS:
            raise MissionFormatError(f"mission autopilot {self.autopilot!r} is unknown; use one of {AUTOPILOTS}")
        _check_list(self.items, mavlink2.MAV_MISSION_TYPE_MISSION, "items")
        _check_list(self.fence, mavlink2.MAV_MISSION_TYPE_FENCE, "fence")
        _check_list(self.rally, mavlink2.MAV_MISSION_TYPE_RALLY, "rally")
        for name in ("cruise_speed_m_s", "hover_speed_m_s"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise MissionFormatError(f"mission {name}={v!r} must be a positive number of m/s")
            object.__setattr__(self, name, v)
        if self.autopilot == "ardupilot" and self.items:
            h0 = self.items[0]
            if self.home is None:
                object.__setattr__(self, "home", Home(h0.x, h0.y, h0.z))
            elif (self.home.x, self.home.y) != (h0.x, h0.y) or not _alt_same(self.home.alt_m, h0.z):
                raise MissionFormatError("ardupilot mission: home does not match item 0 (the home item); "
                                         "build it with Mission.assemble or pass home=None")

    @classmethod
    def assemble(cls, items: Iterable[MissionItem], *, autopilot: str = "ardupilot", home: Home | None = None,
                 **meta) -> "Mission":
        """Mission from the items to fly (no home item): seq renumbered, home item 0 added for ArduPilot.

        ``current`` is 1 on the first item to fly and 0 elsewhere (what QGC/MAVSDK produce), and
        on the first fence/rally item; ``meta`` are the other Mission fields (vehicle_type,
        cruise_speed_m_s, fence, rally ...).
        """
        body = list(items)
        if autopilot == "ardupilot":
            if home is None:
                raise MissionFormatError("Mission.assemble(autopilot='ardupilot') needs home= (item 0 is home)")
            body.insert(0, home.item())
        first = 1 if autopilot == "ardupilot" else 0
        out = numbered(body, first)
        for name in ("fence", "rally"):             # numbered as MAVSDK's .plan importer does
            meta[name] = numbered(meta.get(name, ()), 0)
        return cls(out, autopilot=autopilot, home=home, **meta)

    @property
    def flight_items(self) -> tuple[MissionItem, ...]:
        """The items after the home item (all items for PX4)."""
        return self.items[1:] if self.autopilot == "ardupilot" else self.items


def numbered(items: Iterable[MissionItem], first: int) -> tuple[MissionItem, ...]:
    """``items`` with seq 0, 1, … and ``current`` set on item ``first`` only (items already so are kept)."""
    return tuple(it if it.seq == i and it.current == (i == first) else replace(it, seq=i, current=int(i == first))
                 for i, it in enumerate(items))


def _renumber(items: Sequence[MissionItem], jump_shift: int) -> tuple[MissionItem, ...]:
    out = []
    for i, it in enumerate(items):
        if it.command == mavlink2.MAV_CMD_DO_JUMP and jump_shift:
            it = replace(it, param1=it.param1 + jump_shift)
        out.append(replace(it, seq=i))
    return tuple(out)


def for_autopilot(mission: Mission, autopilot: str) -> Mission:
    """``mission`` in ``autopilot``'s layout: add (ArduPilot) or strip (PX4) the home item 0.

    DO_JUMP targets (param1, a seq) move by the inserted/removed item.  A current flag on a
    stripped home item moves to the new first item.  PX4 → ArduPilot needs ``mission.home``.
    """
    if autopilot not in AUTOPILOTS:
        raise MissionFormatError(f"autopilot {autopilot!r} is unknown; use one of {AUTOPILOTS}")
    if autopilot == mission.autopilot:
        return mission
    if autopilot == "px4":
        items = _renumber(mission.items[1:], -1)
        if mission.items and mission.items[0].current and items and not any(it.current for it in items):
            items = (replace(items[0], current=1),) + items[1:]
        return replace(mission, items=items, autopilot="px4")
    if mission.home is None:
        raise MissionFormatError("PX4 mission has no home position; give Mission(home=Home.from_deg(...)) "
                                 "before converting to ArduPilot (item 0 is home)")
    items = _renumber((mission.home.item(),) + mission.items, +1)
    return replace(mission, items=items, autopilot="ardupilot")


def _names():
    """pymavlink's ardupilotmega dialect (common's enums and ArduPilot's), imported at the first name asked for."""
    from pymavlink.dialects.v20 import ardupilotmega
    return ardupilotmega


def command_name(command: int) -> str:
    """MAV_CMD name without the prefix, e.g. 16 -> ``"NAV_WAYPOINT"``; unknown -> ``"UNKNOWN_<n>"``."""
    entry = _names().enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"UNKNOWN_{command}"


def command_id(name: str) -> int:
    """MAV_CMD value of ``"NAV_WAYPOINT"`` or ``"MAV_CMD_NAV_WAYPOINT"`` (case-insensitive)."""
    full = name.strip().upper()
    full = full if full.startswith("MAV_CMD_") else "MAV_CMD_" + full
    value = getattr(_names(), full, None)
    if not isinstance(value, int) or full.endswith("ENUM_END"):
        raise MissionFormatError(f"MAVLink command {name!r} is unknown; use a MAV_CMD name such as NAV_WAYPOINT")
    return value


def frame_name(frame: int) -> str:
    """MAV_FRAME name without the prefix, e.g. 3 -> ``"GLOBAL_RELATIVE_ALT"``."""
    entry = _names().enums["MAV_FRAME"].get(frame)
    return entry.name.removeprefix("MAV_FRAME_") if entry is not None else f"UNKNOWN_{frame}"


def to_mavlink(item: MissionItem, mav, target_system: int, target_component: int):
    """The ``MISSION_ITEM_INT`` message for ``item``, encoded by ``mav`` (a MAVLink 2 ``ardupilotmega.MAVLink``)."""
    return mav.mission_item_int_encode(target_system, target_component, item.seq, item.frame, item.command,
                                       item.current, item.autocontinue, item.param1, item.param2, item.param3,
                                       item.param4, item.x, item.y, item.z, item.mission_type)


def from_mavlink(msg) -> MissionItem:
    """The item of a received ``MISSION_ITEM_INT`` message (params and z are float32 values)."""
    if msg.get_type() != "MISSION_ITEM_INT":
        raise MissionFormatError(f"expected a MISSION_ITEM_INT message, got {msg.get_type()}; "
                                 "gcs speaks the *_INT mission protocol only")
    return MissionItem(msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4, msg.x,
                       msg.y, msg.z, msg.autocontinue, msg.current, getattr(msg, "mission_type", 0))


def _alt_same(a: float, b: float) -> bool:
    return abs(a - b) <= WIRE_ALT_TOL_M or (math.isnan(a) and math.isnan(b))


def _f32_same(a: float, b: float) -> bool:
    fa, fb = np.float32(a), np.float32(b)
    return bool(fa == fb or (np.isnan(fa) and np.isnan(fb)))


def wire_diff(a: MissionItem, b: MissionItem) -> list[str]:
    """Fields where ``a`` and ``b`` differ on the wire: ints exactly, params float32, z to 1 cm."""
    out = [f"{n}: {getattr(a, n)} != {getattr(b, n)}"
           for n in ("seq", "frame", "command", "x", "y", "autocontinue", "current", "mission_type")
           if getattr(a, n) != getattr(b, n)]
    out += [f"{n}: {getattr(a, n)!r} != {getattr(b, n)!r}" for n in ("param1", "param2", "param3", "param4")
            if not _f32_same(getattr(a, n), getattr(b, n))]
    if not _alt_same(a.z, b.z):
        out.append(f"z: {a.z!r} != {b.z!r}")
    return out


def wire_equal(a: MissionItem, b: MissionItem) -> bool:
    """True when ``a`` and ``b`` are the same item on the wire (see :func:`wire_diff`)."""
    return not wire_diff(a, b)


__all__ = ["AUTOPILOTS", "WIRE_ALT_TOL_M", "Home", "Mission", "MissionItem", "command_id", "command_name",
           "deg_to_e7", "f32", "for_autopilot", "format_f32", "frame_name", "from_mavlink", "numbered", "round_half_away",
           "to_mavlink", "wire_diff", "wire_equal", "xy_scale", "mavlink2"]
