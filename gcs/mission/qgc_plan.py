"""QGroundControl ``.plan`` (JSON) writer and reader.

Written: ``{"fileType": "Plan", "version": 1, "groundStation": "gcs", "mission": {"version": 2,
"firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA | MAV_AUTOPILOT_PX4, "vehicleType", "cruiseSpeed",
"hoverSpeed", "plannedHomePosition": [lat, lon, alt], "items": [SimpleItem ...]}, "geoFence":
{"circles", "polygons", "version": 2}, "rallyPoints": {"points", "version": 2}}``, keys sorted
and indented by 4 like QGC, LF, so write -> read -> write is byte-identical.

Layout rules (they match MAVSDK's ``mission_raw`` QGC importer, which the tests run):

* The home position is ``plannedHomePosition``, never an item.  Read for ArduPilot, it becomes
  item 0 (NAV_WAYPOINT, ``MAV_FRAME_GLOBAL``; MAVSDK says ``MAV_FRAME_GLOBAL_INT``, the same
  frame for an ``_INT`` item); the home item's params/current are not stored.
* ``params`` are the 7 MAVLink params; param5/6 are ``x / 1e7`` degrees (raw integers in
  ``MAV_FRAME_MISSION``); float32 values are written as their shortest decimal; NaN is ``null``
  (read: ``null`` -> NaN, except x/y -> 0, as MAVSDK does).
* ``current`` is not stored: read back, the first item to fly has current=1, the rest 0.
* ``doJumpId`` is the item's ArduPilot seq (first item 1).  DO_JUMP's param1 is written as the
  autopilot's seq verbatim (what MAVSDK uploads); for ArduPilot that equals QGC's doJumpId,
  for PX4 QGC itself would read it one item late.
* A ComplexItem (survey, corridor scan ...) is read as its ``TransectStyleComplexItem.Items``
  (with a :class:`MissionFormatWarning`); one without stored items is an error.
* Fence items: polygon vertices (param1 = vertex count) then circles; rally items: rally points.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import MissionFormatError
from .items import Home, Mission, MissionItem, f32, format_f32, mavlink2, round_half_away, xy_scale
from .waypoints import MissionFormatWarning, write_text_atomic

FIRMWARE_TYPES = {"ardupilot": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mavlink2.MAV_AUTOPILOT_PX4}
_AUTOPILOT_OF = {v: k for k, v in FIRMWARE_TYPES.items()}
GROUND_STATION = "gcs"
_POLY = {mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True,
         mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
_CIRCLE = {mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}
_GLOBAL = mavlink2.MAV_FRAME_GLOBAL


def _num(v: float):
    """JSON number for a double: an int when integral (as QGC writes 15, not 15.0)."""
    return int(v) if v.is_integer() and abs(v) < 1e15 else v


def _f32_json(v: float):
    """JSON value of a float32 wire value: null for NaN, else its shortest decimal."""
    return None if math.isnan(v) else _num(float(format_f32(v)))


def _xy_json(v: int, frame: int):
    scale = xy_scale(frame)
    return v if scale == 1 else _num(v / scale)


def _latlon(x: int, y: int) -> list:
    return [_num(x / 1e7), _num(y / 1e7)]


def fence_polygon(points_deg, inclusion: bool = True) -> tuple[MissionItem, ...]:
    """Fence items of one polygon [(lat, lon) deg ...] (seq 0..; renumber when joining several)."""
    cmd = next(c for c, inc in _POLY.items() if inc == inclusion)
    pts = list(points_deg)
    return tuple(MissionItem(i, _GLOBAL, cmd, len(pts), x=round_half_away(lat * 1e7), y=round_half_away(lon * 1e7),
                             autocontinue=0, mission_type=mavlink2.MAV_MISSION_TYPE_FENCE)
                 for i, (lat, lon) in enumerate(pts))


def fence_circle(lat_deg: float, lon_deg: float, radius_m: float, inclusion: bool = True, seq: int = 0) -> MissionItem:
    """Fence item of a circle of radius_m metres centred on (lat_deg, lon_deg)."""
    cmd = next(c for c, inc in _CIRCLE.items() if inc == inclusion)
    return MissionItem(seq, _GLOBAL, cmd, radius_m, x=round_half_away(lat_deg * 1e7),
                       y=round_half_away(lon_deg * 1e7), autocontinue=0, mission_type=mavlink2.MAV_MISSION_TYPE_FENCE)


def rally_point(lat_deg: float, lon_deg: float, alt_m: float, seq: int = 0) -> MissionItem:
    """Rally item at (lat_deg, lon_deg), alt_m metres above home."""
    return MissionItem(seq, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_CMD_NAV_RALLY_POINT,
                       x=round_half_away(lat_deg * 1e7), y=round_half_away(lon_deg * 1e7), z=alt_m, autocontinue=0,
                       mission_type=mavlink2.MAV_MISSION_TYPE_RALLY)


def _fence_json(fence: tuple[MissionItem, ...]) -> dict:
    polygons, circles, i = [], [], 0
    while i < len(fence):
        it = fence[i]
        if it.command in _POLY:
            n = int(it.param1) if math.isfinite(it.param1) else 0
            group = fence[i:i + n]
            if n < 3 or len(group) != n or any(g.command != it.command or g.param1 != it.param1 for g in group):
                raise MissionFormatError(f"fence item {i}: polygon vertices must come in runs of param1 (>= 3) "
                                         "items of one command")
            polygons.append({"inclusion": _POLY[it.command], "polygon": [_latlon(g.x, g.y) for g in group],
                             "version": 1})
            i += n
        elif it.command in _CIRCLE:
            circles.append({"circle": {"center": _latlon(it.x, it.y), "radius": _f32_json(it.param1)},
                            "inclusion": _CIRCLE[it.command], "version": 1})
            i += 1
        else:
            raise MissionFormatError(f"fence item {i}: command {it.name} cannot be stored in a .plan (only "
                                     "polygon vertices and circles)")
    return {"circles": circles, "polygons": polygons, "version": 2}


def plan_dict(mission: Mission) -> dict:
    """The .plan JSON object of ``mission`` (see the module doc for the layout)."""
    home = mission.home
    if home is None:
        raise MissionFormatError("a .plan needs the home position (plannedHomePosition): give Mission(home=...)")
    items = []
    for i, it in enumerate(mission.flight_items):
        params = [_f32_json(p) for p in it.params] + [_xy_json(it.x, it.frame), _xy_json(it.y, it.frame),
                                                      _f32_json(it.z)]
        items.append({"autoContinue": bool(it.autocontinue), "command": it.command, "doJumpId": i + 1,
                      "frame": it.frame, "params": params, "type": "SimpleItem"})
    for it in mission.rally:
        if it.command != mavlink2.MAV_CMD_NAV_RALLY_POINT or it.frame != mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            raise MissionFormatError(f"rally item {it.seq}: a .plan stores NAV_RALLY_POINT items in "
                                     "GLOBAL_RELATIVE_ALT only")
    return {
        "fileType": "Plan",
        "geoFence": _fence_json(mission.fence),
        "groundStation": GROUND_STATION,
        "mission": {
            "cruiseSpeed": _num(mission.cruise_speed_m_s),
            "firmwareType": FIRMWARE_TYPES[mission.autopilot],
            "hoverSpeed": _num(mission.hover_speed_m_s),
            "items": items,
            "plannedHomePosition": _latlon(home.x, home.y) + [_f32_json(home.alt_m)],
            "vehicleType": mission.vehicle_type,
            "version": 2,
        },
        "rallyPoints": {"points": [_latlon(r.x, r.y) + [_f32_json(r.z)] for r in mission.rally], "version": 2},
        "version": 1,
    }


def format_plan(mission: Mission) -> str:
    """The .plan text of ``mission``: JSON, keys sorted, indent 4, LF, final newline."""
    return json.dumps(plan_dict(mission), indent=4, sort_keys=True, allow_nan=False) + "\n"


def write_plan(mission: Mission, path: str | os.PathLike) -> None:
    """Write ``mission`` to ``path`` as a QGroundControl .plan, atomically."""
    write_text_atomic(path, format_plan(mission))


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _param(v, what: str) -> float:
    if v is None:
        return math.nan
    if not _is_num(v):
        raise MissionFormatError(f"{what}={v!r} is not a number or null")
    return f32(v)


def _coord(v, frame: int, what: str) -> int:
    if v is None:
        return 0
    if not _is_num(v) or not math.isfinite(v):
        raise MissionFormatError(f"{what}={v!r} is not a finite number")
    scale = xy_scale(frame)
    if scale == 1:                                   # raw param5/6: ints exact, floats as MAVSDK (float32, trunc)
        return v if isinstance(v, int) else int(np.float32(v))
    return round_half_away(v * scale)


def _latlon_e7(pt, what: str) -> tuple[int, int]:
    if not isinstance(pt, list) or len(pt) < 2:
        raise MissionFormatError(f"{what}={pt!r} is not a [lat, lon] list")
    return _coord(pt[0], _GLOBAL, what + " lat"), _coord(pt[1], _GLOBAL, what + " lon")


def _simple_item(js, what: str) -> MissionItem:
    if not isinstance(js, dict) or js.get("type") != "SimpleItem":
        raise MissionFormatError(f"{what} is not a SimpleItem")
    missing = [k for k in ("command", "autoContinue", "frame", "params") if k not in js]
    if missing:
        raise MissionFormatError(f"{what} lacks {', '.join(missing)}")
    p = js["params"]
    if not isinstance(p, list) or len(p) != 7:
        raise MissionFormatError(f"{what}: params must be a list of 7 values (null for none)")
    if not (_is_num(js["command"]) and _is_num(js["frame"])):
        raise MissionFormatError(f"{what}: command and frame must be integers")
    frame = int(js["frame"])
    return MissionItem(0, frame, int(js["command"]), *(_param(v, f"{what} param{k + 1}") for k, v in enumerate(p[:4])),
                       _coord(p[4], frame, f"{what} param5"), _coord(p[5], frame, f"{what} param6"),
                       _param(p[6], f"{what} param7"), int(bool(js["autoContinue"])))


def _mission_items(entries, source: str) -> list[MissionItem]:
    if not isinstance(entries, list):
        raise MissionFormatError(f"{source}: mission.items is not a list")
    out = []
    for i, js in enumerate(entries):
        what = f"mission item {i}"
        kind = js.get("type") if isinstance(js, dict) else None
        if kind == "ComplexItem":
            sub = (js.get("TransectStyleComplexItem") or {}).get("Items")
            name = js.get("complexItemType", "?")
            if not isinstance(sub, list):
                raise MissionFormatError(f"{source}: {what} is a {name!r} ComplexItem without stored "
                                         "TransectStyleComplexItem.Items; open and re-save it in QGroundControl")
            warnings.warn(f"{source}: {what} ({name}) read as its {len(sub)} stored simple items",
                          MissionFormatWarning, stacklevel=3)
            out += [_simple_item(s, f"{what}.Items[{k}]") for k, s in enumerate(sub)]
        elif kind == "SimpleItem":
            out.append(_simple_item(js, what))
        else:
            raise MissionFormatError(f"{source}: {what} has type {kind!r}; expected SimpleItem or ComplexItem")
    return out


def _section(root: dict, key: str, source: str):
    sec = root.get(key)
    if sec is None:
        return None
    if not isinstance(sec, dict) or sec.get("version") != 2:
        got = sec.get("version") if isinstance(sec, dict) else sec
        raise MissionFormatError(f"{source}: {key} version {got!r} is not supported (only 2); re-save the "
                                 "plan with a current QGroundControl")
    return sec


def _aux(items: list[MissionItem]) -> tuple[MissionItem, ...]:
    """seq 0.., current on the first, as MAVSDK's importer numbers fence and rally items."""
    return tuple(MissionItem(i, it.frame, it.command, *it.params, it.x, it.y, it.z, it.autocontinue, int(i == 0),
                             it.mission_type) for i, it in enumerate(items))


def _fence(sec, source: str) -> tuple[MissionItem, ...]:
    if sec is None:
        return ()
    fence: list[MissionItem] = []
    for k, poly in enumerate(sec.get("polygons") or []):
        pts = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(pts, list):
            raise MissionFormatError(f"{source}: geoFence.polygons[{k}] has no polygon list")
        inc = bool(poly.get("inclusion", True))
        cmd = next(c for c, i in _POLY.items() if i == inc)
        for j, pt in enumerate(pts):
            x, y = _latlon_e7(pt, f"geoFence.polygons[{k}][{j}]")
            fence.append(MissionItem(0, _GLOBAL, cmd, len(pts), x=x, y=y, autocontinue=0,
                                     mission_type=mavlink2.MAV_MISSION_TYPE_FENCE))
    for k, circ in enumerate(sec.get("circles") or []):
        c = circ.get("circle") if isinstance(circ, dict) else None
        if not isinstance(c, dict):
            raise MissionFormatError(f"{source}: geoFence.circles[{k}] has no circle")
        x, y = _latlon_e7(c.get("center"), f"geoFence.circles[{k}].center")
        cmd = next(cm for cm, i in _CIRCLE.items() if i == bool(circ.get("inclusion")))
        fence.append(MissionItem(0, _GLOBAL, cmd, _param(c.get("radius"), f"geoFence.circles[{k}].radius"),
                                 x=x, y=y, autocontinue=0, mission_type=mavlink2.MAV_MISSION_TYPE_FENCE))
    return _aux(fence)


def _rally(sec, source: str) -> tuple[MissionItem, ...]:
    if sec is None:
        return ()
    out = []
    for k, pt in enumerate(sec.get("points") or []):
        x, y = _latlon_e7(pt, f"rallyPoints.points[{k}]")
        z = _param(pt[2] if len(pt) > 2 else None, f"rallyPoints.points[{k}] alt")
        out.append(MissionItem(0, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_CMD_NAV_RALLY_POINT, x=x,
                               y=y, z=z, autocontinue=0, mission_type=mavlink2.MAV_MISSION_TYPE_RALLY))
    return _aux(out)


def parse_plan(text: str, source: str = "<string>", *, autopilot: str | None = None) -> Mission:
    """Mission read from .plan JSON ``text``; ``autopilot`` overrides the file's firmwareType."""
    try:
        root = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"{source}:{exc.lineno}: not valid JSON ({exc.msg}, column {exc.colno})") from None
    if not isinstance(root, dict) or root.get("fileType") != "Plan":
        raise MissionFormatError(f"{source}: not a QGroundControl plan (fileType must be \"Plan\")")
    if root.get("version") != 1:
        raise MissionFormatError(f"{source}: plan version {root.get('version')!r} is not supported (only 1); "
                                 "re-save the plan with a current QGroundControl")
    mission = root.get("mission")
    if not isinstance(mission, dict):
        raise MissionFormatError(f"{source}: no \"mission\" section, so no mission items; add a mission in "
                                 "QGroundControl's Plan view and save again")
    if mission.get("version") != 2:
        raise MissionFormatError(f"{source}: mission version {mission.get('version')!r} is not supported (only 2)")
    fw = mission.get("firmwareType")
    if autopilot is None:
        if fw not in _AUTOPILOT_OF:
            raise MissionFormatError(f"{source}: firmwareType {fw!r} is neither ArduPilot "
                                     f"({FIRMWARE_TYPES['ardupilot']}) nor PX4 ({FIRMWARE_TYPES['px4']}); "
                                     "pass autopilot='ardupilot' or 'px4'")
        autopilot = _AUTOPILOT_OF[fw]
    try:
        home = None
        hp = mission.get("plannedHomePosition")
        if hp is not None:
            if not isinstance(hp, list) or len(hp) != 3:
                raise MissionFormatError("plannedHomePosition is not [lat, lon, alt]")
            x, y = _latlon_e7(hp, "plannedHomePosition")
            home = Home(x, y, _param(hp[2], "plannedHomePosition alt"))
        body = _mission_items(mission.get("items", []), source)
        if autopilot == "ardupilot":
            if home is None:
                raise MissionFormatError("an ArduPilot plan needs plannedHomePosition (item 0 is home)")
            body.insert(0, home.item())
        first = 1 if autopilot == "ardupilot" else 0
        items = tuple(MissionItem(i, it.frame, it.command, *it.params, it.x, it.y, it.z, it.autocontinue,
                                  int(i == first)) for i, it in enumerate(body))
        meta = {k: float(mission[j]) for k, j in (("cruise_speed_m_s", "cruiseSpeed"),
                                                   ("hover_speed_m_s", "hoverSpeed")) if _is_num(mission.get(j))}
        return Mission(items, autopilot=autopilot, home=home,
                       vehicle_type=int(mission.get("vehicleType", mavlink2.MAV_TYPE_QUADROTOR)),
                       fence=_fence(_section(root, "geoFence", source), source),
                       rally=_rally(_section(root, "rallyPoints", source), source), **meta)
    except MissionFormatError as exc:
        msg = str(exc)
        raise MissionFormatError(msg if msg.startswith(source) else f"{source}: {msg}") from None


def read_plan(path: str | os.PathLike, *, autopilot: str | None = None) -> Mission:
    """Mission read from the QGroundControl .plan file ``path`` (see :func:`parse_plan`)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise MissionFormatError(f"{path}: cannot read the plan file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise MissionFormatError(f"{path}: not UTF-8 text; is it a .plan file?") from None
    return parse_plan(text, str(path), autopilot=autopilot)


__all__ = ["FIRMWARE_TYPES", "GROUND_STATION", "fence_circle", "fence_polygon", "format_plan", "parse_plan",
           "plan_dict", "rally_point", "read_plan", "write_plan"]
