"""Byte transports under a Link: TCP client, UDP listen (udpin), UDP send (udpout), serial (termios).

Each has ``read(timeout_s) -> bytes`` (b"" on timeout, None once the other end closed),
``write(data)`` and ``close()``.  Serial uses termios directly (POSIX), so no extra package.
"""

from __future__ import annotations

import os
import select
import socket


class TcpTransport:
    """A TCP client connection (``tcp:HOST:PORT``, e.g. ArduPilot SITL's 5760)."""

    def __init__(self, host: str, port: int, connect_timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(None)

    def read(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            return b""
        try:
            data = self.sock.recv(65536)
        except (ConnectionError, OSError):
            return None
        return data if data else None

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


class _Udp:
    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peers: list[tuple] = []

    def read(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            return b""
        try:
            data, addr = self.sock.recvfrom(65536)
        except (ConnectionError, OSError):
            return b""  # ICMP port unreachable: the vehicle is not there (yet)
        if addr not in self.peers:
            self.peers.append(addr)
        return data

    def write(self, data: bytes) -> None:
        for addr in self.peers:
            try:
                self.sock.sendto(data, addr)
            except ConnectionError:
                pass

    def close(self) -> None:
        self.sock.close()


class UdpInTransport(_Udp):
    """Listen on ``udpin:HOST:PORT``; answers go to every address heard from."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))


class UdpOutTransport(_Udp):
    """Send to a vehicle listening on ``udpout:HOST:PORT``; its answers come back to our port."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__()
        self.sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
        self.peers = [(socket.gethostbyname(host), port)]

    def read(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            return b""
        try:
            data, _addr = self.sock.recvfrom(65536)
        except (ConnectionError, OSError):
            return b""
        return data


class SerialTransport:
    """A serial device at ``baud`` in raw 8N1 mode (a telemetry radio, a USB autopilot)."""

    def __init__(self, device: str, baud: int) -> None:
        import termios
        import tty
        speed = getattr(termios, f"B{baud}", None)
        if speed is None:
            raise OSError(0, f"unsupported baud rate {baud}")
        self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self.fd)
        attrs = termios.tcgetattr(self.fd)
        attrs[4] = attrs[5] = speed
        attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
        termios.tcsetattr(self.fd, termios.TCSANOW, attrs)

    def read(self, timeout_s: float) -> bytes | None:
        r, _, _ = select.select([self.fd], [], [], timeout_s)
        if not r:
            return b""
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                select.select([], [self.fd], [], 1.0)
                continue
            view = view[n:]

    def close(self) -> None:
        os.close(self.fd)
