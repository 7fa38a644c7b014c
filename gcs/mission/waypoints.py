"""QGC WPL 110 (``.waypoints``) writer and tolerant reader.

Format: the header line ``QGC WPL 110``, then one item per line, 12 tab-separated fields
``seq current frame command p1 p2 p3 p4 x y z autocontinue``; row 0 is the home position
(ArduPilot layout; a PX4 mission is written with its home as row 0 and read back with
``autopilot="px4"``).  Mission Planner, pymavlink's ``mavwp.MAVWPLoader`` and QGroundControl
read it.

Writing is deterministic, so write -> read -> write is byte-identical:

* LF line ends, tabs, no comments;
* ``x``/``y`` as exact decimals with exactly 8 decimals: ``x / 1e7`` in global frames (an
  integer written digit by digit, no float rounding), raw in ``MAV_FRAME_MISSION``, ``x / 1e4``
  (metres) in local frames (:func:`gcs.mission.items.xy_scale`);
* params and ``z`` as the shortest decimal that reads back to the same float32, padded to at
  least 6 decimals like Mission Planner's ``%f`` (``0.000000``, ``584.090000``); NaN as ``NaN``.

Reading is as tolerant as Mission Planner and pymavlink: UTF-8 BOM, CRLF/CR line ends, blank
lines, ``#`` comments (whole-line or trailing), spaces or several tabs/spaces between fields,
trailing whitespace, integer fields written as ``16.0``, any frame (0/3/5/10 ...).  A row 0
with command 0 (old Mission Planner home) becomes NAV_WAYPOINT, as pymavlink does.  Sequence
numbers that do not run 0, 1, 2, ... (gaps, repeats) are renumbered in file order — what
pymavlink and MAVSDK do — with one :class:`MissionFormatWarning` naming the first offending
line; ``strict=True`` raises instead.  Values read are wire values: params and z rounded to
float32, x/y scaled as doubles and rounded half away from zero
(what MAVSDK's importer does).  Any error is a
:class:`~gcs.errors.MissionFormatError` naming ``file:line``.
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from decimal import Decimal, InvalidOperation
from pathlib import Path

from ..errors import MissionFormatError
from .items import Mission, MissionItem, for_autopilot, format_f32, mavlink2, round_half_away, xy_scale

HEADER = "QGC WPL 110"
_MIN_DECIMALS = 6


class MissionFormatWarning(UserWarning):
    """A mission file was read with a repair (e.g. renumbered seq); the message says which."""


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` via a temporary file and os.replace()."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _fmt_float(value: float) -> str:
    s = format_f32(value)
    if s == "NaN":
        return s
    whole, _, frac = s.partition(".")
    return f"{whole}.{frac.ljust(_MIN_DECIMALS, '0')}"


def _fmt_xy(value: int, frame: int) -> str:
    units = value * (10 ** 8 // xy_scale(frame))          # exact 1e-8 units
    sign = "-" if units < 0 else ""
    whole, frac = divmod(abs(units), 10 ** 8)
    return f"{sign}{whole}.{frac:08d}"


def format_waypoints(mission: Mission) -> str:
    """The QGC WPL 110 text of ``mission`` (home as row 0; fence/rally items are not part of this format)."""
    items = for_autopilot(mission, "ardupilot").items
    rows = [HEADER]
    for it in items:
        rows.append("\t".join((
            str(it.seq), str(it.current), str(it.frame), str(it.command),
            *(_fmt_float(p) for p in it.params),
            _fmt_xy(it.x, it.frame), _fmt_xy(it.y, it.frame), _fmt_float(it.z), str(it.autocontinue))))
    return "\n".join(rows) + "\n"


def write_waypoints(mission: Mission, path: str | os.PathLike) -> None:
    """Write ``mission`` to ``path`` as QGC WPL 110, atomically."""
    write_text_atomic(path, format_waypoints(mission))


def _int(tok: str, what: str) -> int:
    try:
        return int(tok)
    except ValueError:
        pass
    try:
        d = Decimal(tok)
    except InvalidOperation:
        d = None
    if d is None or not d.is_finite() or d != d.to_integral_value():
        raise MissionFormatError(f"field {what}={tok!r} is not an integer")
    return int(d)


def _float(tok: str, what: str) -> float:
    try:
        return float(tok)
    except ValueError:
        raise MissionFormatError(f"field {what}={tok!r} is not a number") from None


def _xy(tok: str, frame: int, what: str) -> int:
    v = _float(tok, what)
    if not math.isfinite(v):
        raise MissionFormatError(f"field {what}={tok!r} is not a finite number")
    return round_half_away(v * xy_scale(frame))


_NAMES = ("seq", "current", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z",
          "autocontinue")


def _parse_row(fields: list[str]) -> MissionItem:
    seq, current, frame, command = (_int(t, n) for t, n in zip(fields[:4], _NAMES[:4]))
    p = [_float(t, n) for t, n in zip(fields[4:8], _NAMES[4:8])]
    x, y = _xy(fields[8], frame, "x"), _xy(fields[9], frame, "y")
    z = _float(fields[10], "z")
    auto = _int(fields[11], "autocontinue")
    item = MissionItem(seq, frame, command, *p, x, y, z, auto, current)
    return item.to_wire()


def parse_waypoints(text: str, source: str = "<string>", *, autopilot: str = "ardupilot",
                    strict: bool = False) -> Mission:
    """Mission read from QGC WPL 110 ``text`` (``source`` names it in messages); see the module doc."""
    header_seen = False
    rows: list[tuple[int, MissionItem]] = []
    for lineno, raw in enumerate(text.lstrip("\ufeff").splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if not header_seen:
            if " ".join(line.split()) != HEADER:
                hint = " (old column order; re-save it with Mission Planner)" if "WPL 100" in line else ""
                raise MissionFormatError(f"{source}:{lineno}: first line is {line[:40]!r}, expected "
                                         f"{HEADER!r}{hint}")
            header_seen = True
            continue
        fields = line.split()
        if len(fields) != 12:
            raise MissionFormatError(f"{source}:{lineno}: {len(fields)} fields, a QGC WPL 110 item has 12 "
                                     "(seq current frame command p1 p2 p3 p4 lat lon alt autocontinue)")
        try:
            item = _parse_row(fields)
        except MissionFormatError as exc:
            raise MissionFormatError(f"{source}:{lineno}: {exc}") from None
        rows.append((lineno, item))
    if not header_seen:
        raise MissionFormatError(f"{source}: empty file, expected the header {HEADER!r}")

    items: list[MissionItem] = []
    warned = False
    for i, (lineno, item) in enumerate(rows):
        if item.seq != i:
            msg = f"{source}:{lineno}: seq {item.seq} where {i} was expected; items renumbered in file order"
            if strict:
                raise MissionFormatError(msg + " (strict: fix the sequence numbers)")
            if not warned:
                warnings.warn(msg, MissionFormatWarning, stacklevel=2)
                warned = True
            item = MissionItem(i, *_rest(item))
        if i == 0 and item.command == 0:
            item = MissionItem(0, item.frame, mavlink2.MAV_CMD_NAV_WAYPOINT, *_rest(item)[2:])
        items.append(item)
    try:
        mission = Mission(tuple(items), autopilot="ardupilot")
        return for_autopilot(mission, autopilot)
    except MissionFormatError as exc:
        raise MissionFormatError(f"{source}: {exc}") from None


def _rest(item: MissionItem) -> tuple:
    return (item.frame, item.command, *item.params, item.x, item.y, item.z, item.autocontinue, item.current,
            item.mission_type)


def read_waypoints(path: str | os.PathLike, *, autopilot: str = "ardupilot", strict: bool = False) -> Mission:
    """Mission read from the QGC WPL 110 file ``path`` (see :func:`parse_waypoints`)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise MissionFormatError(f"{path}: cannot read the mission file ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionFormatError(f"{path}: not UTF-8/ASCII text (byte {exc.start}); is it a .waypoints file?") \
            from None
    return parse_waypoints(text, str(path), autopilot=autopilot, strict=strict)


__all__ = ["HEADER", "MissionFormatWarning", "format_waypoints", "parse_waypoints", "read_waypoints",
           "write_text_atomic", "write_waypoints"]
