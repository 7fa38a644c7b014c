"""sitl_mock on the wire, seen by a raw pymavlink client: the mission protocol as ArduPilot does it,
BOOT, capacity, DENIED, rewrites on storage, fence/rally, PX4 mode, persistence, signing, faults, flight, CLI."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from sitl_mock import FailMode, FaultConfig, Fleet, FleetConfig, Timing, VehicleConfig
from sitl_mock.dialect import mavlink2 as m, new_mav
from sitl_mock.storage import Item, ardupilot_store

FAST = Timing(rerequest_s=0.2, upload_timeout_s=0.8, heartbeat_s=0.2, position_s=0.05)
ROOT = Path(__file__).resolve().parents[1]


class RawGcs:
    """A bare MAVLink 2 ground station on one TCP socket (optionally signing with ``key``)."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190, key: bytes | None = None) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2)
        self.mav = new_mav(sysid, compid)
        if key:
            self.mav.signing.secret_key, self.mav.signing.sign_outgoing = key, True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        self.backlog: list = []

    def send(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendall(buf)
        return buf

    def recv(self, types, timeout_s: float = 2.0, where=lambda msg: True):
        end = time.monotonic() + timeout_s
        while True:
            for i, msg in enumerate(self.backlog):
                if msg.get_type() in types and where(msg):
                    return self.backlog.pop(i)
            left = end - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                return None
            self.backlog += [x for x in (self.mav.parse_buffer(data) or []) if x.get_type() != "BAD_DATA"]

    def close(self) -> None:
        self.sock.close()


def item_msg(seq, command=m.MAV_CMD_NAV_WAYPOINT, p=(0, 0, 0, 0), x=-353600000, y=1491600000, z=50.0,
             frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mtype=0, target=1):
    return m.MAVLink_mission_item_int_message(target, 1, seq, frame, command, 0, 1, *p, x + seq, y, z, mtype)


def upload_raw(gcs: RawGcs, items, mtype=0):
    """Answer every request until the final ACK; returns (ack, requests seen)."""
    gcs.send(m.MAVLink_mission_count_message(1, 1, len(items), mtype))
    reqs = []
    while True:
        msg = gcs.recv({"MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"}, where=lambda x: x.mission_type == mtype)
        if msg is None or msg.get_type() == "MISSION_ACK":
            return msg, reqs
        reqs.append(msg)
        gcs.send(items[msg.seq])


def download_raw(gcs: RawGcs, mtype=0):
    gcs.send(m.MAVLink_mission_request_list_message(1, 1, mtype))
    count = gcs.recv({"MISSION_COUNT"}).count
    out = []
    for seq in range(count):
        gcs.send(m.MAVLink_mission_request_int_message(1, 1, seq, mtype))
        out.append(gcs.recv({"MISSION_ITEM_INT"}, where=lambda x, s=seq: x.seq == s))
    return out


@pytest.fixture
def fleet():
    started = []

    def make(**kw):
        fleet_kw = {k: kw.pop(k) for k in ("vehicles", "udp") if k in kw}
        f = Fleet(FleetConfig(base_port=0, vehicle=VehicleConfig(timing=FAST, **kw), **fleet_kw)).start()
        started.append(f)
        return f
    yield make
    for f in started:
        f.stop()


def test_heartbeat_reports_boot_then_standby_and_count_gets_no_space_while_booting(fleet):
    f = fleet(boot_s=0.6)
    g = RawGcs(f.ports[0])
    hb = g.recv({"HEARTBEAT"})
    assert hb.system_status == m.MAV_STATE_BOOT and hb.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA
    g.send(m.MAVLink_mission_count_message(1, 1, 3, 0))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_NO_SPACE
    assert g.recv({"HEARTBEAT"}, 2.0, where=lambda h: h.system_status == m.MAV_STATE_STANDBY) is not None
    ack, reqs = upload_raw(g, [item_msg(i) for i in range(3)])
    assert ack.type == m.MAV_MISSION_ACCEPTED and [r.seq for r in reqs] == [0, 1, 2]


def test_items_are_requested_with_mission_request_and_rerequested_after_the_interval(fleet):
    f = fleet()
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    first = g.recv({"MISSION_REQUEST"})
    t0 = time.monotonic()
    again = g.recv({"MISSION_REQUEST"})
    assert first.seq == again.seq == 0
    assert 0.15 <= time.monotonic() - t0 <= 1.5


def test_wrong_sequence_gets_invalid_sequence_and_the_transfer_goes_on(fleet):
    f = fleet()
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    assert g.recv({"MISSION_REQUEST"}).seq == 0
    g.send(item_msg(1))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_INVALID_SEQUENCE
    g.send(item_msg(0))
    assert g.recv({"MISSION_REQUEST"}, where=lambda r: r.seq == 1) is not None
    g.send(item_msg(1))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_ACCEPTED


def test_interrupted_upload_times_out_with_cancelled_and_leaves_a_partial_mission(fleet):
    f = fleet()
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_mission_count_message(1, 1, 5, 0))
    for seq in range(3):
        assert g.recv({"MISSION_REQUEST"}, where=lambda r, s=seq: r.seq == s) is not None
        g.send(item_msg(seq))
    ack = g.recv({"MISSION_ACK"}, 2.0)
    assert ack.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert g.recv({"STATUSTEXT"}, where=lambda t: "upload timeout" in t.text) is not None
    items = download_raw(g)
    assert len(items) == 3 and items[2].x == -353600000 + 2


def test_count_above_capacity_gets_no_space_and_a_statustext(fleet):
    f = fleet(max_items=10)
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_mission_count_message(1, 1, 11, 0))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_NO_SPACE
    assert "Only 10 items" in g.recv({"STATUSTEXT"}).text


def test_second_ground_station_is_denied_during_a_transfer(fleet):
    f = fleet()
    a, b = RawGcs(f.ports[0], sysid=255), RawGcs(f.ports[0], sysid=254)
    a.send(m.MAVLink_mission_count_message(1, 1, 4, 0))
    assert a.recv({"MISSION_REQUEST"}).seq == 0
    b.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    assert b.recv({"MISSION_ACK"}).type == m.MAV_MISSION_DENIED
    b.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert b.recv({"MISSION_ACK"}).type == m.MAV_MISSION_DENIED


def test_download_returns_home_as_item_0_and_the_fields_ardupilot_rewrites(fleet):
    f = fleet(home=(-35.363261, 149.165230, 584.0))
    g = RawGcs(f.ports[0])
    items = [item_msg(0, x=0, y=0, z=0),
             item_msg(1, m.MAV_CMD_NAV_TAKEOFF, z=30.0),
             item_msg(2, m.MAV_CMD_NAV_LOITER_TIME, p=(12.7, 0, 0, 0), z=12.345),
             item_msg(3, m.MAV_CMD_DO_CHANGE_SPEED, p=(1, 7.5, -1, 3), frame=m.MAV_FRAME_MISSION, x=0, y=0, z=0),
             item_msg(4, m.MAV_CMD_NAV_LAND, z=0)]
    ack, _ = upload_raw(g, items)
    assert ack.type == m.MAV_MISSION_ACCEPTED
    back = download_raw(g)
    assert (back[0].x, back[0].y, back[0].z, back[0].frame) == (-353632610, 1491652300, 584.0, m.MAV_FRAME_GLOBAL)
    assert back[1].frame == m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert (back[2].param1, back[2].param3, back[2].param4) == (12.0, 1.0, 0.0)
    assert abs(back[2].z - 12.34) < 1e-5
    assert (back[3].param1, back[3].param2, back[3].param3, back[3].param4, back[3].x, back[3].frame) == \
        (1.0, 7.5, -1.0, 0.0, 0, m.MAV_FRAME_GLOBAL)
    assert back[4].param4 == 1.0 and all(it.autocontinue == 1 for it in back)


def test_clear_all_set_current_and_mission_current(fleet):
    f = fleet()
    g = RawGcs(f.ports[0])
    upload_raw(g, [item_msg(i) for i in range(4)])
    g.send(m.MAVLink_mission_set_current_message(1, 1, 2))
    assert g.recv({"MISSION_CURRENT"}, where=lambda c: c.seq == 2) is not None
    g.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_ACCEPTED
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}).count == 0


def test_fence_is_committed_only_when_complete_and_rally_altitude_is_whole_metres(fleet):
    f = fleet()
    g = RawGcs(f.ports[0])
    fence = [item_msg(i, m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p=(3, 0, 0, 0), mtype=1) for i in range(3)]
    assert upload_raw(g, fence, mtype=1)[0].type == m.MAV_MISSION_ACCEPTED
    g.send(m.MAVLink_mission_count_message(1, 1, 3, 1))        # a second fence upload, interrupted
    g.recv({"MISSION_REQUEST"}, where=lambda r: r.mission_type == 1)
    g.send(item_msg(0, m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, p=(99, 0, 0, 0), mtype=1))
    assert g.recv({"MISSION_ACK"}, 2.0, where=lambda a: a.mission_type == 1).type == m.MAV_MISSION_OPERATION_CANCELLED
    back = download_raw(g, 1)
    assert [b.command for b in back] == [m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 3
    rally = [item_msg(0, m.MAV_CMD_NAV_RALLY_POINT, z=42.9, mtype=2)]
    assert upload_raw(g, rally, mtype=2)[0].type == m.MAV_MISSION_ACCEPTED
    assert download_raw(g, 2)[0].z == 42.0


def test_px4_mode_has_no_home_item_and_requests_items_with_request_int(fleet):
    f = fleet(autopilot="px4")
    g = RawGcs(f.ports[0])
    assert g.recv({"HEARTBEAT"}).autopilot == m.MAV_AUTOPILOT_PX4
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}).count == 0
    ack, reqs = upload_raw(g, [item_msg(i, m.MAV_CMD_NAV_LOITER_TIME, p=(12.7, 0, 0, 0)) for i in range(2)])
    assert ack.type == m.MAV_MISSION_ACCEPTED and {r.get_type() for r in reqs} == {"MISSION_REQUEST_INT"}
    back = download_raw(g)
    assert back[0].x == -353600000 and abs(back[0].param1 - 12.7) < 1e-5 and back[0].param3 == 0


def test_missions_persist_in_the_state_dir_across_restarts(tmp_path):
    cfg = FleetConfig(base_port=0, vehicle=VehicleConfig(timing=FAST, state_dir=tmp_path))
    with Fleet(cfg) as f:
        g = RawGcs(f.ports[0])
        upload_raw(g, [item_msg(i) for i in range(6)])
        g.close()
    assert (tmp_path / "vehicle1.json").exists()
    with Fleet(cfg) as f:
        back = download_raw(RawGcs(f.ports[0]))
    assert len(back) == 6 and back[5].x == -353600000 + 5


def test_signing_required_ignores_unsigned_wrong_key_and_replayed_packets(fleet):
    key = hashlib.sha256(b"good").digest()
    f = fleet(signing_key=key, require_signing=True)
    unsigned = RawGcs(f.ports[0])
    assert unsigned.recv({"HEARTBEAT"}).get_signed() is False  # we hold no key: pymavlink does not check
    unsigned.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    wrong = RawGcs(f.ports[0], key=hashlib.sha256(b"bad").digest())
    wrong.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert unsigned.recv({"MISSION_COUNT"}, 0.5) is None and wrong.recv({"MISSION_COUNT"}, 0.3) is None
    good = RawGcs(f.ports[0], key=key)
    raw = good.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert good.recv({"MISSION_COUNT"}) is not None
    good.sock.sendall(raw)                              # the same packet again: a replayed timestamp
    assert good.recv({"MISSION_COUNT"}, 0.4) is None
    assert f.vehicles[0].checker.rejected == {"unsigned": 1, "bad_signature": 1, "replay": 1}


def test_faults_drop_duplicate_and_delay_packets(fleet):
    f = fleet(faults=FaultConfig(loss=1.0))
    assert RawGcs(f.ports[0]).recv({"HEARTBEAT"}, 0.5) is None
    f = fleet(faults=FaultConfig(duplicate=1.0, latency_ms=80))
    g = RawGcs(f.ports[0])
    t0 = time.monotonic()
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}) is not None
    assert time.monotonic() - t0 >= 0.15            # 80 ms each way
    assert g.recv({"MISSION_COUNT"}, 0.5) is not None  # and again: duplicated


def test_flight_takes_off_flies_loiters_and_lands_reporting_each_item_reached(fleet):
    f = fleet(speedup=40.0, warmup_s=0.0)
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 10, 1))
    lat0, lon0 = -353632610, 1491652300
    items = [item_msg(0, x=0, y=0, z=0),
             item_msg(1, m.MAV_CMD_NAV_TAKEOFF, x=lat0 - 1, y=lon0, z=20.0),
             item_msg(2, x=lat0 + 5000 - 2, y=lon0, z=30.0),                       # ~55 m north
             item_msg(3, m.MAV_CMD_NAV_LOITER_TIME, p=(5, 0, 0, 0), x=lat0 + 5000 - 3, y=lon0 + 5000, z=30.0),
             item_msg(4, m.MAV_CMD_NAV_LAND, x=lat0 - 4, y=lon0, z=0.0)]
    assert upload_raw(g, items)[0].type == m.MAV_MISSION_ACCEPTED
    for cmd, p1, p2 in [(m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_GUIDED), (m.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0),
                        (m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_AUTO), (m.MAV_CMD_MISSION_START, 0, 0)]:
        g.send(m.MAVLink_command_long_message(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0))
        assert g.recv({"COMMAND_ACK"}, where=lambda a, c=cmd: a.command == c).result == m.MAV_RESULT_ACCEPTED
    reached, top = [], 0.0
    end = time.monotonic() + 15
    while len(reached) < 4 and time.monotonic() < end:
        msg = g.recv({"MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT"}, 1.0)
        if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append(msg.seq)
        elif msg is not None:
            top = max(top, msg.relative_alt / 1000)
    assert reached == [1, 2, 3, 4] and 29.0 <= top <= 31.0
    v = f.vehicles[0]
    assert f.call(lambda: (v.armed, round(v.pose.alt_m, 2))) == (False, 0.0)
    assert g.recv({"MISSION_CURRENT"}, 2.0, where=lambda c: c.mission_state == m.MISSION_STATE_COMPLETE)


def test_udp_vehicles_answer_the_address_they_hear_from(fleet):
    f = fleet(vehicles=2, udp=True)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(2)
    mav = new_mav(255, 190)
    s.sendto(m.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav), ("127.0.0.1", f.ports[1]))
    msgs = mav.parse_buffer(s.recvfrom(4096)[0])
    assert msgs[0].get_type() == "HEARTBEAT" and msgs[0].get_srcSystem() == 2


def test_command_line_serves_n_vehicles_and_writes_the_ports_file(tmp_path):
    ports = tmp_path / "ports.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "sitl_mock", "--vehicles", "2", "--base-port", "0", "--sysid-base",
                          "7", "--boot-s", "0", "--ports-file", str(ports)], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 10
        while not ports.exists() and time.monotonic() < end:
            time.sleep(0.05)
        data = json.loads(ports.read_text())
        assert [v["sysid"] for v in data["vehicles"]] == [7, 8]
        hb = RawGcs(data["vehicles"][1]["port"]).recv({"HEARTBEAT"})
        assert hb.get_srcSystem() == 8
    finally:
        p.terminate()
        p.wait(10)
    assert p.returncode == 0


@settings(max_examples=60, deadline=None)
@given(cmd=st.sampled_from([m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_LAND,
                            m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LOITER_TURNS, m.MAV_CMD_DO_CHANGE_SPEED]),
       params=st.lists(st.floats(-1000, 1000, allow_nan=False, width=32), min_size=4, max_size=4),
       lat=st.integers(-900_000_000, 900_000_000), alt=st.floats(-500, 5000, width=32))
def test_ardupilot_storage_round_trip_keeps_fields_and_position_to_a_centimetre(cmd, params, lat, alt):
    it = Item(1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, *params, lat, 1491652300, alt)
    res, once = ardupilot_store(it)
    assert res == m.MAV_MISSION_ACCEPTED
    twice = ardupilot_store(once)[1]
    # float32 z * 100 truncated to cm, as AP_Mission does, may lose 1 cm more on a second round trip
    assert dataclasses.replace(twice, z=once.z) == once and abs(twice.z - once.z) <= 0.0101
    if cmd != m.MAV_CMD_DO_CHANGE_SPEED:
        assert once.x == lat and abs(once.z - alt) < 0.01 + 1e-3 and once.frame == m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert all(math.isfinite(p) for p in (once.param1, once.param2, once.param3, once.param4))


def test_fail_modes_parse_by_qgroundcontrol_name_with_or_without_the_prefix():
    assert FailMode.parse("FailWriteRequest1NoResponse") is FailMode.FailWriteRequest1NoResponse
    assert FailMode.parse("writefinalackerrorack") is FailMode.FailWriteFinalAckErrorAck
    with pytest.raises(ValueError, match="known: FailNone, FailReadRequestListNoResponse"):
        FailMode.parse("FailEverything")
