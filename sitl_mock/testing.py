"""Helpers for tests and benchmarks: a fleet on free ports with fast timers, and sample missions."""

from __future__ import annotations

import contextlib
import dataclasses

from .fleet import Fleet, FleetConfig
from .vehicle import Timing, VehicleConfig

#: vehicle timers scaled down for tests (ArduPilot's are 1 s / 8 s)
FAST_TIMING = Timing(rerequest_s=0.3, upload_timeout_s=2.0, heartbeat_s=0.5, position_s=0.1)


@contextlib.contextmanager
def fleet(vehicles: int = 1, *, udp: bool = False, sysid_base: int = 1, **vehicle_kw):
    """A started :class:`Fleet` on free ports (vehicle options as keywords), stopped on exit."""
    vehicle_kw.setdefault("timing", FAST_TIMING)
    cfg = FleetConfig(vehicles=vehicles, base_port=0, sysid_base=sysid_base, udp=udp,
                      vehicle=VehicleConfig(**vehicle_kw))
    f = Fleet(cfg).start()
    try:
        yield f
    finally:
        f.stop()


def sample_mission(n_waypoints: int, home=(-35.363261, 149.165230, 584.0), autopilot: str = "ardupilot",
                   *, spacing_deg: float = 2e-5, alt_m: float = 50.0, loiter_s: float = 5.0):
    """A Mission: takeoff, ``n_waypoints`` waypoints in a line north, a loiter, land (gcs.mission.items)."""
    from gcs.mission.items import Home, Mission, MissionItem
    from .dialect import mavlink2 as m
    lat, lon, _ = home
    body = [MissionItem.nav(m.MAV_CMD_NAV_TAKEOFF, lat, lon, alt_m)]
    for i in range(n_waypoints):
        body.append(MissionItem.nav(m.MAV_CMD_NAV_WAYPOINT, lat + (i + 1) * spacing_deg, lon, alt_m + 0.25 * (i % 8)))
    body.append(MissionItem.nav(m.MAV_CMD_NAV_LOITER_TIME, lat + n_waypoints * spacing_deg, lon, alt_m, loiter_s))
    body.append(MissionItem.nav(m.MAV_CMD_NAV_LAND, lat, lon, 0.0))
    return Mission.assemble(body, autopilot=autopilot, home=Home.from_deg(*home))


def replace_vehicle(f: Fleet, sysid: int, **changes) -> None:
    """Change a running vehicle's configuration (e.g. its fail mode), on the fleet's loop."""
    v = f.vehicle(sysid)

    def apply():
        v.cfg = dataclasses.replace(v.cfg, **changes)
        if "fail" in changes:
            v.fail.mode = changes["fail"]
        if "fail_ack" in changes:
            v.fail.ack_result = changes["fail_ack"]
    f.call(apply)


def fly_in_sim(missions, autopilot: str, *, dt_s: float = 0.5, max_s: float = 7200.0, reached: list | None = None,
               rtl_alt_m=None):
    """Fly ``missions`` (gcs Missions, head first) together on the mock's kinematics, in simulated time.

    Each vehicle stores its items as the autopilot does (:func:`sitl_mock.storage.store_item`),
    stands at its mission's home and starts at t = 0.  Returns (times (T,), positions (U, T, 3) as
    lat, lon in degrees and altitude above home in metres); a landed vehicle stays where it landed.
    ``reached`` collects (vehicle index, seq, simulated s) of every MISSION_ITEM_REACHED; ``rtl_alt_m``
    (one per mission) is each ArduPilot vehicle's RTL altitude (:meth:`ParamTable.rtl_alt_m`).
    """
    import numpy as np
    from . import px4 as px4m
    from .flight import MissionFlight, Pose
    from .storage import Item, store_item

    flights = []
    for u, mission in enumerate(missions):
        stored = []
        for it in mission.items:
            result, kept = store_item(autopilot, Item(it.seq, it.frame, it.command, it.current, it.autocontinue,
                                                      it.param1, it.param2, it.param3, it.param4, it.x, it.y,
                                                      it.z))
            if kept is None:
                raise ValueError(f"{autopilot} refuses item {it.seq} ({it.command}): result {result}")
            stored.append(kept)
        home = (mission.home.lat_deg, mission.home.lon_deg, 0.0)
        px4 = autopilot == "px4"
        rates = ({"speed_m_s": px4m.SPEED_M_S, "up_m_s": px4m.UP_M_S, "down_m_s": px4m.DOWN_M_S,
                  "land_m_s": px4m.LAND_M_S} if px4 else {})
        if rtl_alt_m is not None and not px4:
            rates["rtl_alt_m"] = float(rtl_alt_m[u])
        flights.append(MissionFlight(stored, home, Pose(home[0], home[1], 0.0), 0 if px4 else 1, px4=px4, **rates))
    times, track = [], []
    t = 0.0
    while t <= max_s:
        times.append(t)
        track.append([(f.pose.lat, f.pose.lon, f.pose.alt_m) for f in flights])
        if all(f.done for f in flights):
            break
        for u, f in enumerate(flights):
            f.step(dt_s)
            if reached is not None:
                reached.extend((u, seq, t + dt_s) for seq in f.reached)
            f.reached.clear()
        t += dt_s
    return np.array(times), np.transpose(np.array(track), (1, 0, 2))
