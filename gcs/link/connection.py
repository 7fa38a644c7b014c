"""MAVLink connections: connection strings, transports, and a :class:`Link` that routes messages by sysid.

Connection strings are written as pymavlink and MAVProxy write them: ``tcp:HOST:PORT``,
``udpin:HOST:PORT`` (listen; ``udp:`` is the same), ``udpout:HOST:PORT`` (send to a vehicle
listening there), and a serial device with its baud rate, ``/dev/ttyUSB0:57600`` or
``/dev/ttyUSB0,57600``.  A link reads on its own thread, checks MAVLink 2 signatures when it has
a key, keeps the last HEARTBEAT of every vehicle it hears (:meth:`Link.vehicles`), sends our own
HEARTBEAT at 1 Hz, and hands each message to the subscriptions that asked for its sysid and type.
"""

from __future__ import annotations

import os
import queue
import re
import threading
import time
from collections import defaultdict, deque
from dataclasses import dataclass

from ..config import LinkConfig
from ..errors import ConfigError, LinkError
from . import signing
from .transports import SerialTransport, TcpTransport, UdpInTransport, UdpOutTransport

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

m = mavlink2


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string: ``kind`` is tcp, udpin, udpout or serial."""

    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def __str__(self) -> str:
        return f"{self.device}:{self.baud}" if self.kind == "serial" else f"{self.kind}:{self.host}:{self.port}"


_NET = re.compile(r"^(tcp|udpin|udpout|udp):(?P<host>[^:]*):(?P<port>\d+)$")
_SERIAL = re.compile(r"^(?:serial:)?(?P<dev>(?:/dev/|COM|com)[^:,]*)(?:[:,](?P<baud>\d+))?$")


def parse_url(url: str) -> ConnectionSpec:
    """``tcp:127.0.0.1:5760`` / ``udpin:0.0.0.0:14550`` / ``udpout:…`` / ``/dev/ttyUSB0,57600`` → spec."""
    text = url.strip()
    mt = _NET.match(text)
    if mt:
        kind = "udpin" if mt.group(1) == "udp" else mt.group(1)
        host = mt.group("host") or ("0.0.0.0" if kind == "udpin" else "127.0.0.1")
        port = int(mt.group("port"))
        if not 0 < port < 65536:
            raise ConfigError(f"connection {url!r}: port {port} is out of range 1-65535")
        return ConnectionSpec(kind, host, port)
    ms = _SERIAL.match(text)
    if ms:
        return ConnectionSpec("serial", device=ms.group("dev"), baud=int(ms.group("baud") or 57600))
    raise ConfigError(f"connection {url!r} not understood: use tcp:HOST:PORT, udpin:HOST:PORT, "
                      "udpout:HOST:PORT or a serial device with its baud rate, e.g. /dev/ttyUSB0:57600")


@dataclass
class VehicleInfo:
    """What the last HEARTBEAT of a vehicle said, and when (time.monotonic())."""

    sysid: int
    compid: int
    autopilot: int
    vehicle_type: int
    system_status: int
    base_mode: int
    custom_mode: int
    last_heartbeat: float
    signed: bool

    @property
    def autopilot_name(self) -> str:
        """'ardupilot', 'px4' or 'generic' (governs what the vehicle rewrites on storage)."""
        return {m.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot", m.MAV_AUTOPILOT_PX4: "px4"}.get(self.autopilot, "generic")

    @property
    def booting(self) -> bool:
        return self.system_status in (m.MAV_STATE_BOOT, m.MAV_STATE_UNINIT)

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)


class Subscription:
    """Messages of ``types`` from ``sysid`` (None: any), queued while the subscription is open."""

    def __init__(self, link: "Link", sysid: int | None, types: frozenset[str]) -> None:
        self.link, self.sysid, self.types = link, sysid, types
        self.q: queue.Queue = queue.Queue()

    def get(self, timeout_s: float):
        """The next message, or None after ``timeout_s``."""
        try:
            return self.q.get(timeout=max(timeout_s, 0.0))
        except queue.Empty:
            return None

    def close(self) -> None:
        self.link._unsubscribe(self)

    def __enter__(self) -> "Subscription":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _open_transport(spec: ConnectionSpec):
    try:
        if spec.kind == "tcp":
            return TcpTransport(spec.host, spec.port)
        if spec.kind == "udpin":
            return UdpInTransport(spec.host, spec.port)
        if spec.kind == "udpout":
            return UdpOutTransport(spec.host, spec.port)
        return SerialTransport(spec.device, spec.baud)
    except OSError as exc:
        hint = ("is the vehicle (or `python -m sitl_mock`) running and listening there?" if spec.kind == "tcp"
                else "is the port free?" if spec.kind == "udpin" else "check the device and its permissions")
        raise LinkError(f"cannot open {spec}: {exc.strerror or exc} — {hint}") from None


class Link:
    """One MAVLink connection; see the module docstring.  Use :func:`connect` to make one."""

    def __init__(self, spec: ConnectionSpec, transport, *, signing_key: bytes | None, config: LinkConfig) -> None:
        self.spec, self.url, self.transport, self.config = spec, str(spec), transport, config
        self.signing_key = signing_key
        self._enc = mavlink2.MAVLink(None, srcSystem=config.source_system, srcComponent=config.source_component)
        if signing_key:
            self._enc.signing.secret_key = signing_key
            self._enc.signing.sign_outgoing = True
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._verifier = signing.Verifier(signing_key) if signing_key else None
        self._send_lock = threading.Lock()
        self._subs: tuple[Subscription, ...] = ()
        self._subs_lock = threading.Lock()
        #: sysid -> callable run on the reader thread for each of its messages, before any subscription
        self._responders: dict[int, object] = {}
        #: time.monotonic() when the reader got the bytes it is parsing now (for response latencies)
        self.t_read = 0.0
        self._vehicles: dict[int, VehicleInfo] = {}
        self.texts: dict[int, deque[str]] = defaultdict(lambda: deque(maxlen=20))
        self.signed_seen: set[int] = set()
        self.bad_signatures: dict[int, int] = defaultdict(int)
        self.packets_in = 0
        #: recent round trips (s) measured by mission transfers on this link, seeding the next one
        self.rtt_samples = None
        self.closed = False
        self.error: str | None = None
        self._t_hb = 0.0
        self._thread = threading.Thread(target=self._reader, name=f"link {spec}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        """Pack (signing it when we have a key) and write one message."""
        if self.closed:
            raise LinkError(f"{self.url}: link is closed{': ' + self.error if self.error else ''}")
        with self._send_lock:
            if self.signing_key:
                self._enc.signing.timestamp = signing.CLOCK.next()
            buf = msg.pack(self._enc)
            self._enc.seq = (self._enc.seq + 1) % 256
            try:
                self.transport.write(buf)
            except OSError as exc:
                self.error = str(exc)
                raise LinkError(f"{self.url}: cannot send: {exc} — the connection was lost") from None

    def _send_heartbeat(self) -> None:
        try:
            self.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE, 3))
        except LinkError:
            pass

    # ------------------------------------------------------------------ receiving
    def _reader(self) -> None:
        self._send_heartbeat()
        self._t_hb = time.monotonic()
        while not self.closed:
            try:
                data = self.transport.read(0.1)
            except OSError as exc:
                data, self.error = None, str(exc)
            if data is None:
                self.error = self.error or "closed by the other end"
                self.closed = True
                break
            if data:
                self.t_read = time.monotonic()
                for msg in self._parser.parse_buffer(data) or []:
                    self._dispatch(msg)
            now = time.monotonic()
            if now - self._t_hb >= 1.0:
                self._t_hb = now
                self._send_heartbeat()

    def _dispatch(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        buf = bytes(msg._msgbuf)
        signed = signing.is_signed(buf)
        if signed:
            self.signed_seen.add(sysid)
            if self._verifier is not None and self._verifier.check(buf, sysid, compid) is not None:
                self.bad_signatures[sysid] += 1
                return
        self.packets_in += 1
        msg._t_rx = time.monotonic()          # when it arrived (subscribers may read their queues later)
        if kind == "HEARTBEAT":
            if msg.type != m.MAV_TYPE_GCS and msg.autopilot != m.MAV_AUTOPILOT_INVALID:
                self._vehicles[sysid] = VehicleInfo(sysid, compid, msg.autopilot, msg.type, msg.system_status,
                                                    msg.base_mode, msg.custom_mode, time.monotonic(), signed)
        elif kind == "STATUSTEXT":
            self.texts[sysid].append(msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace"))
        responder = self._responders.get(sysid)
        if responder is not None:
            responder(msg)
        for sub in self._subs:
            if (sub.sysid is None or sub.sysid == sysid) and kind in sub.types:
                sub.q.put(msg)

    def subscribe(self, sysid: int | None, types) -> Subscription:
        """Start queueing messages of ``types`` (names such as 'MISSION_ACK') from ``sysid``."""
        sub = Subscription(self, sysid, frozenset(types))
        with self._subs_lock:
            self._subs = self._subs + (sub,)
        return sub

    def respond(self, sysid: int, fn) -> None:
        """Run ``fn(msg)`` on the reader thread for every message of ``sysid`` as soon as it is parsed
        (``fn=None`` stops): a mission upload answers each request from there without a thread hop."""
        if fn is None:
            self._responders.pop(sysid, None)
        else:
            self._responders[sysid] = fn

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._subs_lock:
            self._subs = tuple(s for s in self._subs if s is not sub)

    # ------------------------------------------------------------------ vehicles
    @property
    def vehicles(self) -> dict[int, VehicleInfo]:
        """sysid → last HEARTBEAT of every vehicle heard on this link."""
        return dict(self._vehicles)

    def wait_heartbeat(self, sysid: int, timeout_s: float, *, ready: bool = False) -> VehicleInfo:
        """The vehicle's HEARTBEAT (with ``ready``: one not in BOOT); LinkError after ``timeout_s``."""
        end = time.monotonic() + timeout_s
        while True:
            info = self._vehicles.get(sysid)
            if info is not None and (not ready or not info.booting):
                return info
            if time.monotonic() >= end or self.closed:
                break
            time.sleep(0.02)
        if info is not None:
            raise LinkError(f"sysid {sysid}: still booting after {timeout_s:g} s (HEARTBEAT says "
                            f"{m.enums['MAV_STATE'][info.system_status].name}) — wait and try again")
        raise LinkError(self.no_answer(sysid, f"no HEARTBEAT within {timeout_s:g} s"))

    def no_answer(self, sysid: int, what: str) -> str:
        """A one-line error for a silent vehicle, saying what signing has to do with it."""
        base = f"sysid {sysid}: {what} on {self.url}"
        if self.closed:
            return f"{base}: the link closed ({self.error})"
        if self.bad_signatures.get(sysid) or (self.bad_signatures and sysid not in self._vehicles):
            n = sum(self.bad_signatures.values())
            return (f"{base}; {n} packets failed the MAVLink 2 signature check — the vehicle uses another "
                    "signing key: check the signing key (--signing-key FILE / $GCS_SIGNING_KEY)")
        if sysid in self.signed_seen and not self.signing_key:
            return (f"{base}; the vehicle signs its packets (MAVLink 2 signing) and ignores unsigned ones — "
                    "give it its signing key: check the signing key (--signing-key FILE / $GCS_SIGNING_KEY)")
        if not self._vehicles:
            return (f"{base}; nothing heard on this link — check the connection string, that the vehicle is on, "
                    "and, if it requires MAVLink 2 signing, check the signing key")
        seen = ", ".join(str(s) for s in sorted(self._vehicles))
        return f"{base}; heard sysid {seen} — check the sysid (or, if the vehicle requires signing, the key)"

    def close(self) -> None:
        """Stop the reader thread and close the transport."""
        self.closed = True
        if threading.current_thread() is not self._thread:
            self._thread.join(2)
        try:
            self.transport.close()
        except OSError:
            pass

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def connect(url: str, *, signing_key: bytes | None = None, config: LinkConfig | None = None) -> Link:
    """Open the connection string ``url`` (see :func:`parse_url`) and start reading it."""
    spec = parse_url(url)
    return Link(spec, _open_transport(spec), signing_key=signing_key, config=config or LinkConfig())


def discover(link: Link, timeout_s: float, *, expect: int | None = None) -> dict[int, VehicleInfo]:
    """Vehicles heard on ``link`` within ``timeout_s`` (returns early once ``expect`` of them are heard)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not link.closed:
        if expect is not None and len(link.vehicles) >= expect:
            break
        time.sleep(0.02)
    return link.vehicles


__all__ = ["ConnectionSpec", "Link", "Subscription", "VehicleInfo", "connect", "discover", "parse_url"]
