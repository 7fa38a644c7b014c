"""A 5-vehicle swarm uploaded, verified and flown on sitl_mock to landing, through gcs.link."""

from __future__ import annotations

import threading

import pytest

from gcs.config import LinkConfig
from gcs.errors import LinkError
from gcs.link import command, connect, download_mission, fly_swarm, upload_mission, verify_mission
from sitl_mock.dialect import mavlink2 as m
from sitl_mock.testing import fleet, sample_mission

CFG = LinkConfig(timeout_s=0.3, min_timeout_s=0.02, max_retries=8, heartbeat_timeout_s=3.0)


def test_five_vehicle_swarm_is_uploaded_verified_and_flown_to_landing():
    homes = [(-35.363261, 149.165230 + 5e-5 * i, 584.0) for i in range(5)]
    missions = {s: sample_mission(3 + s, home=homes[s - 1], spacing_deg=1e-4, alt_m=20.0, loiter_s=3.0)
                for s in range(1, 6)}
    events, lock = [], threading.Lock()

    def on_event(sysid, kind, value):
        with lock:
            events.append((sysid, kind, value))
    with fleet(5, speedup=60.0) as f:
        links = {s: connect(u, config=CFG) for s, u in zip(range(1, 6), f.urls)}
        try:
            for s, lk in links.items():
                upload_mission(lk, s, missions[s].items)
                assert verify_mission(missions[s].items, download_mission(lk, s), "ardupilot").ok
            logs = fly_swarm(links, timeout_s=20.0, on_event=on_event)
        finally:
            for lk in links.values():
                lk.close()
    for s, log in logs.items():
        n = len(missions[s].items)
        assert log.error is None and log.landed, log.error
        assert log.reached == list(range(1, n))               # takeoff, every waypoint, loiter, land
        assert 19.0 <= log.max_alt_m <= 22.5 and log.last_position[2] < 0.5
        assert (s, "landed", n - 1) in events


def test_a_refused_command_names_the_vehicle_and_the_result():
    with fleet(boot_s=5.0) as f, connect(f.urls[0], config=CFG) as link:
        with pytest.raises(LinkError, match=r"sysid 1: ARM refused \(MAV_RESULT_TEMPORARILY_REJECTED\)"):
            command(link, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="ARM")
