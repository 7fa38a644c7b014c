"""N mock vehicles in one process, on one asyncio loop (in the caller's thread or a background one)."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from .transport import serve_tcp, serve_udp
from .vehicle import Vehicle, VehicleConfig

TICK_S = 0.02


@dataclass(frozen=True)
class FleetConfig:
    """``vehicles`` copies of ``vehicle`` (sysid ``sysid_base + i``) on ports ``base_port + 10·i``."""

    vehicles: int = 1
    base_port: int = 5760
    sysid_base: int = 1
    udp: bool = False
    host: str = "127.0.0.1"
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    #: east offset between the homes of consecutive vehicles (m), so a swarm does not share one spot
    home_spacing_m: float = 5.0
    #: (sysid, lat, lon) of each vehicle, e.g. a plan's launch spots (:func:`plan_spots`); overrides the above
    spots: tuple[tuple[int, float, float], ...] = ()


def plan_spots(directory: str | Path) -> tuple[str, tuple[tuple[int, float, float], ...]]:
    """(autopilot, (sysid, lat, lon) per UAV) of a ``gcs plan`` directory's manifest.json."""
    d = Path(directory)
    try:
        man = json.loads((d / "manifest.json").read_text(encoding="utf-8"))
        spots = tuple((int(u["sysid"]), float(u["launch"]["lat"]), float(u["launch"]["lon"])) for u in man["uavs"])
    except FileNotFoundError:
        raise ValueError(f"{d}: no manifest.json — give a directory written by `gcs plan --out DIR`") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{d}/manifest.json: cannot read the UAVs' sysid and launch spot ({exc})") from None
    if not spots:
        raise ValueError(f"{d}/manifest.json lists no UAVs")
    return str(man.get("mission", {}).get("autopilot", "ardupilot")), spots


class Fleet:
    """Start with :meth:`start` (background thread) or :meth:`run` (blocking); stop with :meth:`stop`."""

    def __init__(self, cfg: FleetConfig) -> None:
        self.cfg = cfg
        self.vehicles: list[Vehicle] = []
        lat, lon, alt = cfg.vehicle.home
        spots = cfg.spots or tuple(
            (cfg.sysid_base + i, lat, lon + cfg.home_spacing_m * i / (111319.49 * math.cos(math.radians(lat))))
            for i in range(cfg.vehicles))
        for sysid, s_lat, s_lon in spots:
            self.vehicles.append(Vehicle(dataclasses.replace(cfg.vehicle, sysid=sysid, home=(s_lat, s_lon, alt))))
        self.ports: list[int] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._servers: list = []
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._error: BaseException | None = None

    @property
    def urls(self) -> list[str]:
        """Connection strings a ground station uses, one per vehicle."""
        scheme = "udpout" if self.cfg.udp else "tcp"
        return [f"{scheme}:{self.cfg.host}:{p}" for p in self.ports]

    def vehicle(self, sysid: int) -> Vehicle:
        return next(v for v in self.vehicles if v.sysid == sysid)

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        try:
            for i, v in enumerate(self.vehicles):
                port = 0 if self.cfg.base_port == 0 else self.cfg.base_port + 10 * i
                if self.cfg.udp:
                    tr = await serve_udp(v, self.cfg.host, port)
                    self.ports.append(tr.get_extra_info("sockname")[1])
                else:
                    srv = await serve_tcp(v, self.cfg.host, port)
                    self.ports.append(srv.sockets[0].getsockname()[1])
                    tr = srv
                self._servers.append(tr)
        except BaseException as exc:  # report bind errors to start()
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        while not self._stop.is_set():
            now = time.monotonic()
            for v in self.vehicles:
                v.tick(now)
            try:
                await asyncio.wait_for(self._stop.wait(), TICK_S)
            except asyncio.TimeoutError:
                pass
        for s in self._servers:
            s.close()
        for v in self.vehicles:
            for ch in list(v.channels):
                ch.close()
            v.flush()
        me = asyncio.current_task()
        pending = [t for t in asyncio.all_tasks() if t is not me]
        for t in pending:
            t.cancel()
        await asyncio.gather(*pending, return_exceptions=True)

    def run(self) -> None:
        """Serve in this thread until :meth:`stop` (or Ctrl-C)."""
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._loop.close()

    def start(self, timeout_s: float = 10.0) -> "Fleet":
        """Serve in a background thread; returns once every port is bound."""
        self._thread = threading.Thread(target=self.run, name="sitl_mock", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise RuntimeError("sitl_mock did not start in time")
        if self._error is not None:
            raise self._error
        return self

    def stop(self) -> None:
        """Stop serving and write every state file."""
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            try:
                self._loop.call_soon_threadsafe(self._stop.set)
            except RuntimeError:
                pass
        if self._thread is not None:
            self._thread.join(10)

    def call(self, fn, *args):
        """Run ``fn(*args)`` on the fleet's loop (thread-safe access to vehicle state) and return its result."""
        done = threading.Event()
        box: list = []

        def run():
            try:
                box.append(fn(*args))
            finally:
                done.set()
        self._loop.call_soon_threadsafe(run)
        done.wait(10)
        return box[0] if box else None

    def __enter__(self) -> "Fleet":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def write_ports_file(self, path: Path) -> None:
        """JSON ``{"vehicles": [{"sysid": 1, "port": 5760, "url": "tcp:127.0.0.1:5760"}, …]}``, atomically."""
        data = {"udp": self.cfg.udp, "vehicles": [
            {"sysid": v.sysid, "port": p, "url": u} for v, p, u in zip(self.vehicles, self.ports, self.urls)]}
        tmp = Path(str(path) + ".tmp")
        tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
        os.replace(tmp, path)
