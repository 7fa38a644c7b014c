"""asyncio transports of the mock: a TCP server or a UDP socket per vehicle, one channel per ground station.

Every packet goes through a :class:`~sitl_mock.faults.LinkFaults` in each direction, so loss,
duplication, reordering and latency apply to whole MAVLink packets on TCP as on UDP.
Outgoing packets are signed when the vehicle has a key (each channel has its own link id).
"""

from __future__ import annotations

import asyncio
import itertools
import socket

from .dialect import new_mav
from .faults import LinkFaults

_stream_ids = itertools.count(1)


class Channel:
    """One ground-station connection of a vehicle; ``write`` puts raw bytes on the wire."""

    def __init__(self, vehicle, loop: asyncio.AbstractEventLoop, write, link_id: int, close=None) -> None:
        self.vehicle = vehicle
        self._close = close
        self.loop = loop
        self._write = write
        self.encoder = new_mav(vehicle.sysid, 1)
        key = vehicle.cfg.signing_key
        if key:
            self.encoder.signing.secret_key = key
            self.encoder.signing.sign_outgoing = True
            self.encoder.signing.link_id = link_id & 0xFF
        self.parser = new_mav(vehicle.sysid, 1)
        sid = next(_stream_ids)
        self.faults_in = LinkFaults(vehicle.cfg.faults, 2 * sid)
        self.faults_out = LinkFaults(vehicle.cfg.faults, 2 * sid + 1)
        self.closed = False
        self.requests_sent: dict[tuple[int, int], float] = {}   # (mission type, seq) -> first request written
        self._last_at = 0.0                                      # loop time of the latest delayed delivery

    def close(self) -> None:
        """Stop sending and close the connection (TCP)."""
        self.closed = True
        if self._close is not None:
            self._close()

    def _pace_s(self, delay: float) -> float:
        """``delay`` plus the vehicle's processing time, rounded up to its next main-loop tick."""
        cfg = self.vehicle.cfg
        delay += cfg.processing_ms / 1000.0
        if cfg.loop_hz > 0:
            period = 1.0 / cfg.loop_hz
            delay += (-(self.loop.time() + delay)) % period
        return delay

    def _time_item(self, msg) -> None:
        """Round trip seen by the vehicle: its MISSION_REQUEST written → the ground station's item read."""
        kind = msg.get_type()
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            sent = self.requests_sent.pop((msg.mission_type, msg.seq), None)
            if sent is not None:
                self.vehicle.item_waits_s.append(self.loop.time() - sent)

    def feed(self, data: bytes) -> None:
        """Bytes from the ground station: parse, then hand each message to the vehicle (through faults)."""
        msgs = self.parser.parse_buffer(data) or []
        for msg in msgs:
            self._time_item(msg)
            for delay in self.faults_in.plan():
                delay = self._pace_s(delay)
                if delay <= 0:
                    self.vehicle.receive(msg, self)
                else:           # strictly later than the last one: packets of one tick keep their order
                    self._last_at = max(self.loop.time() + delay, self._last_at + 1e-9)
                    self.loop.call_at(self._last_at, self._deliver, msg)

    def _deliver(self, msg) -> None:
        if not self.closed:
            self.vehicle.receive(msg, self)

    def send(self, msg) -> None:
        """Pack (and sign) ``msg`` and write it, through the outgoing faults."""
        if self.closed:
            return
        if self.encoder.signing.sign_outgoing:
            self.encoder.signing.timestamp = self.vehicle.next_sign_timestamp()
        buf = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        if msg.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            self.requests_sent.setdefault((msg.mission_type, msg.seq), self.loop.time())
        for delay in self.faults_out.plan():
            if delay <= 0:
                self._safe_write(buf)
            else:
                self.loop.call_later(delay, self._safe_write, buf)

    def _safe_write(self, buf: bytes) -> None:
        if self.closed:
            return
        try:
            self._write(buf)
        except (OSError, RuntimeError):
            self.closed = True


async def serve_tcp(vehicle, host: str, port: int) -> asyncio.AbstractServer:
    """Listen for ground stations on TCP ``host:port`` (port 0: any free port)."""
    loop = asyncio.get_running_loop()
    link_ids = itertools.count()

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        sock = writer.get_extra_info("socket")
        if sock is not None:       # as SITL does: no Nagle delay on small MAVLink packets
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        chan = Channel(vehicle, loop, writer.write, next(link_ids), writer.close)
        vehicle.attach(chan)
        try:
            while True:
                data = await reader.read(65536)
                if not data:
                    break
                chan.feed(data)
        except (ConnectionError, OSError, asyncio.CancelledError):
            pass  # a cancelled handler ends normally (3.11 streams would log a cancelled one)
        finally:
            chan.closed = True
            if chan in vehicle.channels:
                vehicle.channels.remove(chan)
            writer.close()

    return await asyncio.start_server(handle, host, port)


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, vehicle, loop) -> None:
        self.vehicle, self.loop = vehicle, loop
        self.peers: dict[tuple, Channel] = {}
        self.transport = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        chan = self.peers.get(addr)
        if chan is None:
            chan = Channel(self.vehicle, self.loop, lambda b, a=addr: self.transport.sendto(b, a), len(self.peers))
            self.peers[addr] = chan
            self.vehicle.attach(chan)
        chan.feed(data)


class _UdpToGcs(asyncio.DatagramProtocol):
    """PX4's GCS link: one channel that sends to a fixed ground-station address, whoever writes to us."""

    def __init__(self, vehicle, loop, gcs_addr) -> None:
        self.vehicle, self.loop, self.gcs_addr = vehicle, loop, gcs_addr
        self.chan: Channel | None = None

    def connection_made(self, transport) -> None:
        self.chan = Channel(self.vehicle, self.loop, lambda b: transport.sendto(b, self.gcs_addr), 0)
        self.vehicle.attach(self.chan)

    def datagram_received(self, data: bytes, addr) -> None:
        self.chan.feed(data)

    def error_received(self, exc) -> None:
        pass    # nobody listens on the GCS port yet: PX4 keeps sending


async def serve_udp_to_gcs(vehicle, host: str, port: int, gcs_addr: tuple[str, int]):
    """PX4 layout: bind ``host:port`` and send everything to ``gcs_addr`` (a ground station's ``udpin:``)."""
    loop = asyncio.get_running_loop()
    transport, _proto = await loop.create_datagram_endpoint(lambda: _UdpToGcs(vehicle, loop, gcs_addr),
                                                            local_addr=(host, port))
    return transport


async def serve_udp(vehicle, host: str, port: int):
    """Listen on UDP ``host:port``; each sender address becomes a channel (answered where it came from)."""
    loop = asyncio.get_running_loop()
    transport, _proto = await loop.create_datagram_endpoint(lambda: _UdpProtocol(vehicle, loop),
                                                            local_addr=(host, port))
    return transport
