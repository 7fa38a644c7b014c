"""gcs.link against sitl_mock: upload, read back, verify; NO_SPACE, DENIED, BOOT, partial missions,
PX4, fence/rally, UDP, a lossy link, and a swarm uploaded at once."""

from __future__ import annotations

import dataclasses
import socket
import threading
import time

import pytest

from gcs.config import LinkConfig
from gcs.errors import LinkError, UploadError, VerifyError
from gcs.link import (FENCE, RALLY, connect, discover, download_mission, upload_mission, verify_mission)
from gcs.mission.items import MissionItem
from sitl_mock import FaultConfig, Timing
from sitl_mock.dialect import mavlink2 as m, new_mav
from sitl_mock.testing import fleet, sample_mission

CFG = LinkConfig(timeout_s=0.25, min_timeout_s=0.02, max_retries=8, final_ack_retries=2,
                 heartbeat_timeout_s=3.0, boot_wait_s=5.0)


def test_upload_read_back_and_verify_an_ardupilot_mission_reporting_what_it_rewrites():
    mission = sample_mission(30, home=(-35.36, 149.16, 600.0))    # the mock's home is elsewhere
    with fleet() as f, connect(f.urls[0], config=CFG) as link:
        seen = []
        res = upload_mission(link, 1, mission.items, progress=lambda done, total: seen.append((done, total)))
        back = download_mission(link, 1)
    assert res.count == 34 and res.autopilot == "ardupilot" and seen[-1] == (34, 34)
    report = verify_mission(mission.items, back, "ardupilot")
    assert report.ok, report.summary()
    fields = {(d.seq, d.field) for d in report.rewrites}
    assert {(32, "param3"), (33, "param4")} <= fields          # LOITER_TIME param3 and LAND param4 come back as 1
    assert any(d.field == "home" for d in report.rewrites)      # item 0 is the vehicle's own home
    assert "verified 34 items" in report.summary()


def test_px4_mission_comes_back_with_no_home_item_and_int_frames():
    mission = sample_mission(10, autopilot="px4")
    with fleet(autopilot="px4") as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, mission.items)
        back = download_mission(link, 1)
    report = verify_mission(mission.items, back, "px4")
    assert report.ok and back[0].command == m.MAV_CMD_NAV_TAKEOFF
    assert {(d.field, d.expected, d.actual) for d in report.rewrites} == {("frame", 3.0, 6.0)}


def test_verify_reports_a_partial_mission_and_a_wrong_field():
    mission = sample_mission(116)
    items = list(mission.items)
    rep = verify_mission(items, items[:37], "ardupilot")
    assert not rep.ok and rep.summary() == "partial mission, 37 of 120 items — upload again"
    with pytest.raises(VerifyError, match=r"^sysid 3: partial mission, 37 of 120 items — upload again$"):
        rep.raise_for(3)
    moved = items[:5] + [dataclasses.replace(items[5], x=items[5].x + 1)] + items[6:]
    rep = verify_mission(items, moved, "ardupilot")
    assert not rep.ok and rep.mismatches[0].field == "x" and "item 5" in rep.summary()
    lower = items[:5] + [dataclasses.replace(items[5], z=items[5].z - 0.02)] + items[6:]
    assert not verify_mission(items, lower, "ardupilot").ok
    close = items[:5] + [dataclasses.replace(items[5], z=items[5].z - 0.009)] + items[6:]
    assert verify_mission(items, close, "ardupilot").ok


def test_interrupted_upload_leaves_a_partial_mission_that_verify_names():
    mission = sample_mission(116)
    with fleet(sysid_base=3, timing=Timing(rerequest_s=0.3, upload_timeout_s=0.6)) as f:
        link = connect(f.urls[0], config=CFG)

        def cut(done, total):
            if done == 37:
                link.transport.close()
        with pytest.raises(LinkError):
            upload_mission(link, 3, mission.items, progress=cut)
        link.close()
        with connect(f.urls[0], config=CFG) as link2:
            back = download_mission(link2, 3)
    rep = verify_mission(mission.items, back, "ardupilot")
    held = len(back)        # the reader thread answers requests itself: a few more may go out before the cut
    assert 37 <= held < 120
    with pytest.raises(VerifyError, match=f"sysid 3: partial mission, {held} of 120 items — upload again"):
        rep.raise_for(3)


def test_too_many_items_fail_with_no_space_and_the_vehicle_statustext():
    with fleet(max_items=10) as f, connect(f.urls[0], config=CFG) as link:
        with pytest.raises(UploadError, match=r"sysid 1: the vehicle has no room for 14 mission items .*"
                                              r"Only 10 items are supported"):
            upload_mission(link, 1, sample_mission(10).items)


def test_second_ground_station_is_denied_while_another_uploads():
    with fleet() as f, connect(f.urls[0], config=CFG) as link:
        other = socket.create_connection(("127.0.0.1", f.ports[0]))
        mav = new_mav(254, 190)
        other.sendall(m.MAVLink_mission_count_message(1, 1, 5, 0).pack(mav))
        time.sleep(0.1)
        with pytest.raises(UploadError, match="DENIED .*another ground station"):
            upload_mission(link, 1, sample_mission(3).items)
        other.close()


def test_upload_waits_for_a_booting_vehicle_to_reach_standby():
    with fleet(boot_s=1.0) as f, connect(f.urls[0], config=CFG) as link:
        t0 = time.monotonic()
        assert link.wait_heartbeat(1, 2.0).booting
        upload_mission(link, 1, sample_mission(3).items)
        assert time.monotonic() - t0 >= 0.8


def test_fence_and_rally_round_trip():
    fence = [MissionItem.nav(m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, -35.36 + d, 149.16 + e, 0, 4,
                             seq=i, frame=m.MAV_FRAME_GLOBAL_INT)
             for i, (d, e) in enumerate([(0, 0), (0.01, 0), (0.01, 0.01), (0, 0.01)])]
    fence = [dataclasses.replace(it, mission_type=FENCE) for it in fence]
    rally = [dataclasses.replace(MissionItem.nav(m.MAV_CMD_NAV_RALLY_POINT, -35.365, 149.17, 40.0), mission_type=RALLY)]
    with fleet() as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, fence, mission_type=FENCE)
        upload_mission(link, 1, rally, mission_type=RALLY)
        fence_back = download_mission(link, 1, mission_type=FENCE)
        rally_back = download_mission(link, 1, mission_type=RALLY)
        assert len(download_mission(link, 1)) == 1       # the mission itself is untouched (home only)
    assert verify_mission(fence, fence_back, "ardupilot").ok
    assert verify_mission(rally, rally_back, "ardupilot").ok and rally_back[0].z == 40.0


def test_udp_vehicles_are_discovered_by_sysid_and_take_uploads():
    with fleet(3, udp=True, sysid_base=11) as f:
        links = [connect(u, config=CFG) for u in f.urls]
        try:
            found = [discover(lk, 2.0, expect=1) for lk in links]
            assert [sorted(d) for d in found] == [[11], [12], [13]]
            upload_mission(links[2], 13, sample_mission(5).items)
            assert len(download_mission(links[2], 13)) == 9
        finally:
            for lk in links:
                lk.close()


def test_lossy_duplicating_reordering_link_still_uploads_exactly():
    mission = sample_mission(60)
    faults = FaultConfig(loss=0.3, duplicate=0.1, reorder=0.05, latency_ms=2, seed=7)
    cfg = dataclasses.replace(CFG, max_retries=40)
    with fleet(faults=faults) as f, connect(f.urls[0], config=cfg) as link:
        res = upload_mission(link, 1, mission.items)
        back = download_mission(link, 1)
    assert res.resends > 0
    assert verify_mission(mission.items, back, "ardupilot").ok


def test_five_vehicles_uploaded_at_once_all_verify():
    missions = {s: sample_mission(20 + s) for s in range(1, 6)}
    with fleet(5) as f:
        links = {s: connect(u, config=CFG) for s, u in zip(range(1, 6), f.urls)}
        errors, backs = [], {}

        def one(s):
            try:
                upload_mission(links[s], s, missions[s].items)
                backs[s] = download_mission(links[s], s)
            except Exception as exc:  # noqa: BLE001 — collected and asserted below
                errors.append(exc)
        threads = [threading.Thread(target=one, args=(s,)) for s in links]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        for lk in links.values():
            lk.close()
    assert errors == []
    assert all(verify_mission(missions[s].items, backs[s], "ardupilot").ok for s in missions)


def test_no_vehicle_with_that_sysid_names_the_sysids_heard():
    with fleet() as f, connect(f.urls[0], config=dataclasses.replace(CFG, heartbeat_timeout_s=0.5)) as link:
        with pytest.raises(LinkError, match="sysid 9: no HEARTBEAT within 0.5 s .* heard sysid 1"):
            upload_mission(link, 9, sample_mission(2).items)


def test_connecting_to_a_closed_port_says_what_to_check():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(LinkError, match=f"cannot open tcp:127.0.0.1:{port}: .*running"):
        connect(f"tcp:127.0.0.1:{port}")
