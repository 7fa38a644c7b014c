"""MAVLink 2 signing: the secret key, one monotonic timestamp shared by every link, signature checks.

The key is 32 bytes written as 64 hexadecimal characters (the form ``python -m sitl_mock
--signing-key HEX`` and MAVProxy's ``signing setup`` take), read from a file or from the
``GCS_SIGNING_KEY`` environment variable.  Timestamps count 10 µs since 2015-01-01 UTC; every
signed packet of this process, on any link, takes the next value of one clock, so no two
packets ever share one and none goes backwards.  Incoming signatures are checked signature
first, then timestamp (as ArduPilot's ``mavlink_signature_check`` does).
"""

from __future__ import annotations

import hashlib
import os
import struct
import threading
import time
from pathlib import Path

from ..errors import ConfigError

SIGNING_EPOCH_S = 1420070400.0
ENV_VAR = "GCS_SIGNING_KEY"
_IFLAG_SIGNED = 0x01
_NEW_STREAM_LAG = 6000 * 1000


def parse_key(text: str, source: str) -> bytes:
    """64 hex characters → the 32-byte key; ConfigError naming ``source`` otherwise."""
    t = "".join(text.split())
    try:
        key = bytes.fromhex(t)
    except ValueError:
        raise ConfigError(f"{source}: a MAVLink 2 signing key is 64 hexadecimal characters (32 bytes); "
                          "this is not hexadecimal — write the key as e.g. `openssl rand -hex 32` prints it") from None
    if len(key) != 32:
        raise ConfigError(f"{source}: a MAVLink 2 signing key is 64 hexadecimal characters (32 bytes), "
                          f"got {len(t)} characters")
    return key


def load_key(path: str | Path | None = None, *, env: dict | None = None) -> bytes | None:
    """The signing key from ``path`` if given, else from $GCS_SIGNING_KEY, else None (no signing)."""
    if path is not None:
        p = Path(path)
        try:
            return parse_key(p.read_text(encoding="utf-8"), str(p))
        except FileNotFoundError:
            raise ConfigError(f"{p}: signing key file not found (--signing-key FILE)") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read the signing key: {exc}") from None
    value = (os.environ if env is None else env).get(ENV_VAR)
    if value:
        return parse_key(value, f"${ENV_VAR}")
    return None


class SigningClock:
    """A strictly increasing signing timestamp, shared by every link of the process (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last = 0

    def next(self) -> int:
        """The next timestamp: max(now, last + 1), in units of 10 µs since 2015-01-01 UTC."""
        now = int((time.time() - SIGNING_EPOCH_S) * 100_000)
        with self._lock:
            self._last = max(self._last + 1, now)
            return self._last

    def observe(self, ts: int) -> None:
        """Never send a timestamp below one already seen on a link (as MAVLink 2 requires)."""
        with self._lock:
            self._last = max(self._last, ts)


#: the process-wide clock every :class:`~gcs.link.connection.Link` signs with
CLOCK = SigningClock()


def is_signed(msgbuf: bytes) -> bool:
    """True if the raw MAVLink 2 packet carries a signature."""
    return len(msgbuf) > 2 and msgbuf[0] == 0xFD and bool(msgbuf[2] & _IFLAG_SIGNED)


class Verifier:
    """Checks incoming signed packets against ``key``; remembers per-stream timestamps."""

    def __init__(self, key: bytes, clock: SigningClock = CLOCK) -> None:
        self.key = key
        self.clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = 0

    def check(self, msgbuf: bytes, sysid: int, compid: int) -> str | None:
        """None if the packet's signature and timestamp are good, else why not ('bad signature', 'replay')."""
        if hashlib.sha256(self.key + msgbuf[:-6]).digest()[:6] != msgbuf[-6:]:
            return "bad signature"
        lo, hi = struct.unpack("<IH", msgbuf[-12:-6])
        ts = lo + (hi << 32)
        stream = (msgbuf[-13], sysid, compid)
        last = self._streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + _NEW_STREAM_LAG < self._newest):
            return "replay"
        self._streams[stream] = ts
        self._newest = max(self._newest, ts)
        self.clock.observe(ts)
        return None
