"""The MAVLink 2 dialect object the mock speaks, and ArduPilot-style signature checks.

pymavlink is imported as a dialect module (no ``mavutil`` globals).  Incoming
signatures are checked here rather than by pymavlink because pymavlink records
a stream's timestamp *before* checking the signature, so one forged packet
with a large timestamp would lock a genuine ground station out; ArduPilot's
``mavlink_signature_check`` checks the signature first, then the timestamp.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

#: 1 January 2015 00:00:00 UTC, the epoch of MAVLink 2 signing timestamps
SIGNING_EPOCH_S = 1420070400.0
#: a new stream's first timestamp may lag the newest timestamp seen by at most one minute
NEW_STREAM_LAG = 6000 * 1000


def signing_now() -> int:
    """Current time as a MAVLink 2 signing timestamp (units of 10 µs since 2015)."""
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


def new_mav(sysid: int, compid: int) -> "mavlink2.MAVLink":
    """A MAVLink 2 encoder/parser with robust parsing (bad bytes become MAVLink_bad_data)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


class SignatureChecker:
    """Accept or reject incoming packets as ArduPilot does with a secret key set."""

    def __init__(self, key: bytes, require: bool) -> None:
        self.key = key
        self.require = require
        self.timestamp = signing_now()
        self._streams: dict[tuple[int, int, int], int] = {}
        self.rejected = {"unsigned": 0, "bad_signature": 0, "replay": 0}

    def accept(self, msg) -> bool:
        """True if ``msg`` (a decoded pymavlink message) may be processed."""
        buf = bytes(msg._msgbuf)
        signed = buf[0] == mavlink2.PROTOCOL_MARKER_V2 and bool(buf[2] & mavlink2.MAVLINK_IFLAG_SIGNED)
        if not signed:
            if self.require:
                self.rejected["unsigned"] += 1
                return False
            return True
        sig = hashlib.sha256(self.key + buf[:-6]).digest()[:6]
        if sig != buf[-6:]:
            self.rejected["bad_signature"] += 1
            return False
        link_id = buf[-13]
        lo, hi = struct.unpack("<IH", buf[-12:-6])
        ts = lo + (hi << 32)
        key = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(key)
        if last is None:
            if ts + NEW_STREAM_LAG < self.timestamp:
                self.rejected["replay"] += 1
                return False
        elif ts <= last:
            self.rejected["replay"] += 1
            return False
        self._streams[key] = ts
        self.timestamp = max(self.timestamp, ts)
        return True
