"""Read and set vehicle parameters (MAVLink parameter protocol: PARAM_REQUEST_READ, PARAM_SET, PARAM_VALUE).

A read sends PARAM_REQUEST_READ by name and waits for the PARAM_VALUE of that name; a set sends
PARAM_SET and waits for the PARAM_VALUE the vehicle answers with (ArduPilot sends the value it now
holds), both resent within the LinkConfig's timeouts.  ArduPilot does not answer a name it does not
have: after the retries that is a LinkError saying so.  ArduPilot sends every value as a float
(MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT); PX4 packs integers byte-wise into the float field, both ways
(:func:`decode`, :func:`encode`), and ignores a PARAM_SET whose type is not the parameter's.
"""

from __future__ import annotations

import struct
import time

from ..errors import LinkError
from .connection import Link, m

_INT_TYPES = {m.MAV_PARAM_TYPE_INT8: "<b", m.MAV_PARAM_TYPE_UINT8: "<B", m.MAV_PARAM_TYPE_INT16: "<h",
              m.MAV_PARAM_TYPE_UINT16: "<H", m.MAV_PARAM_TYPE_INT32: "<i", m.MAV_PARAM_TYPE_UINT32: "<I"}


def _name(raw) -> str:
    text = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\x00", 1)[0]


def decode(msg, bytewise: bool) -> float:
    """PARAM_VALUE's value: the float itself (ArduPilot), or, ``bytewise`` (PX4), an integer in its bytes."""
    if not bytewise or msg.param_type not in _INT_TYPES:
        return float(msg.param_value)
    raw = struct.pack("<f", msg.param_value)
    fmt = _INT_TYPES[msg.param_type]
    return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])


def encode(value: float, kind: int, bytewise: bool) -> float:
    """PARAM_SET's value: the number itself (ArduPilot), or, ``bytewise`` (PX4), an integer's bytes in the float."""
    if not bytewise or kind not in _INT_TYPES:
        return float(value)
    fmt = _INT_TYPES[kind]
    return struct.unpack("<f", struct.pack(fmt, int(value)).ljust(4, b"\x00"))[0]


def _exchange(link: Link, sysid: int, name: str, send, what: str) -> float:
    cfg = link.config
    info = link.wait_heartbeat(sysid, cfg.heartbeat_timeout_s)
    bytewise = info.autopilot_name == "px4"
    with link.subscribe(sysid, ("PARAM_VALUE",)) as sub:
        for _ in range(cfg.max_retries + 1):
            send(info.compid, bytewise)
            deadline = time.monotonic() + cfg.timeout_s
            while (msg := sub.get(deadline - time.monotonic())) is not None:
                if _name(msg.param_id) == name:
                    return decode(msg, bytewise)
    raise LinkError(link.no_answer(sysid, f"no PARAM_VALUE for {name} after {cfg.max_retries + 1} {what} "
                                          "(does this vehicle have that parameter?)"))


def read_param(link: Link, sysid: int, name: str) -> float:
    """The value of parameter ``name`` on vehicle ``sysid``; LinkError if it does not answer."""
    return _exchange(link, sysid, name, lambda compid, _: link.send(
        m.MAVLink_param_request_read_message(sysid, compid, name.encode(), -1)), "requests")


def set_param(link: Link, sysid: int, name: str, value: float, kind: int = m.MAV_PARAM_TYPE_REAL32) -> float:
    """Set ``name`` (of type ``kind``: PX4 refuses another) to ``value`` and return what the vehicle now holds
    (read back from its PARAM_VALUE)."""
    return _exchange(link, sysid, name, lambda compid, bytewise: link.send(
        m.MAVLink_param_set_message(sysid, compid, name.encode(), encode(value, kind, bytewise), kind)), "PARAM_SETs")
