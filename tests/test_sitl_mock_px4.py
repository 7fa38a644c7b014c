"""sitl_mock --autopilot px4 on the wire, seen by a raw pymavlink client: what PX4 SITL was measured to do
(issue 15) — frame conversion by request type, the fields it stores differently, MAV_FRAME_MISSION for
commands without a position, strict download order, the un-ACKed download that keeps it busy, Hold at
start, the arming delay, DO_SET_MODE main/sub modes, auto-disarm, HOME_POSITION and no STATUSTEXT."""

from __future__ import annotations

import math
import time

import pytest

from sitl_mock import Fleet, FleetConfig, Timing, VehicleConfig
from sitl_mock import px4
from sitl_mock.dialect import mavlink2 as m
from test_sitl_mock import RawGcs, item_msg, upload_raw

FAST = Timing(rerequest_s=0.2, upload_timeout_s=0.8, heartbeat_s=0.2, position_s=0.05, busy_s=1.5)


@pytest.fixture
def px4_fleet():
    started = []

    def make(**kw):
        kw.setdefault("timing", FAST)
        f = Fleet(FleetConfig(base_port=0, vehicle=VehicleConfig(autopilot="px4", **kw))).start()
        started.append(f)
        return f
    yield make
    for f in started:
        f.stop()


def _ack(g, mtype=0):
    g.send(m.MAVLink_mission_ack_message(1, 1, m.MAV_MISSION_ACCEPTED, mtype))


def _read(g, seq, request=m.MAVLink_mission_request_int_message):
    g.send(request(1, 1, seq, 0))
    kind = "MISSION_ITEM_INT" if request is m.MAVLink_mission_request_int_message else "MISSION_ITEM"
    return g.recv({kind, "MISSION_ACK"}, 1.0)


def _download(g, request=m.MAVLink_mission_request_int_message):
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    count = g.recv({"MISSION_COUNT"}).count
    out = [_read(g, seq, request) for seq in range(count)]
    _ack(g)
    return out


def test_frames_come_back_converted_by_request_type_and_fields_as_px4_stores_them(px4_fleet):
    g = RawGcs(px4_fleet().ports[0])
    nan = math.nan
    items = [item_msg(0, m.MAV_CMD_NAV_TAKEOFF, p=(15, 0, 0, nan), frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT),
             item_msg(1, m.MAV_CMD_NAV_WAYPOINT, p=(3, 2, 5, 90), frame=m.MAV_FRAME_GLOBAL),
             item_msg(2, m.MAV_CMD_DO_CHANGE_SPEED, p=(1, 7.5, -1, 1), x=0, y=0, z=0, frame=m.MAV_FRAME_MISSION),
             item_msg(3, m.MAV_CMD_NAV_LOITER_TIME, p=(60, 0, 0, nan), frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT),
             item_msg(4, m.MAV_CMD_NAV_WAYPOINT, p=(0, 2, 0, nan), frame=m.MAV_FRAME_GLOBAL_INT)]
    assert upload_raw(g, items)[0].type == m.MAV_MISSION_ACCEPTED
    by_int = _download(g)
    assert [b.frame for b in by_int] == [6, 5, 2, 6, 5]
    by_float = _download(g, m.MAVLink_mission_request_message)
    assert [b.frame for b in by_float] == [3, 0, 2, 3, 0]
    assert by_int[0].param1 == 0 and math.isnan(by_int[0].param4)           # TAKEOFF param1 -> 0
    assert (by_int[1].param1, by_int[1].param2, by_int[1].param3, by_int[1].param4) == (3, 2, 0, 90)
    assert (by_int[2].param1, by_int[2].param2, by_int[2].param3, by_int[2].param4) == (1, 7.5, -1, 0)
    assert by_int[3].param1 == 60 and by_int[3].param4 == 0                 # LOITER_TIME NaN -> 0
    assert math.isnan(by_int[4].param4)                                     # WAYPOINT yaw NaN stays NaN


@pytest.mark.parametrize("frame, command, result", [
    (m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_MISSION_UNSUPPORTED),
    (m.MAV_FRAME_MISSION, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_MISSION_ACCEPTED),
    (m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_CMD_DO_CHANGE_SPEED, m.MAV_MISSION_UNSUPPORTED),
    (m.MAV_FRAME_MISSION, m.MAV_CMD_NAV_WAYPOINT, m.MAV_MISSION_UNSUPPORTED),
    (m.MAV_FRAME_LOCAL_NED, m.MAV_CMD_NAV_WAYPOINT, m.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_commands_without_a_position_need_the_mission_frame(px4_fleet, frame, command, result):
    g = RawGcs(px4_fleet().ports[0])
    ack, _ = upload_raw(g, [item_msg(0, m.MAV_CMD_NAV_TAKEOFF), item_msg(1, command, frame=frame)])
    assert ack.type == result


def test_download_answers_only_the_next_item_or_a_repeat_and_aborts_on_anything_else(px4_fleet):
    g = RawGcs(px4_fleet().ports[0])
    upload_raw(g, [item_msg(i) for i in range(5)])
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}).count == 5
    assert _read(g, 0).seq == 0 and _read(g, 0).seq == 0 and _read(g, 1).seq == 1    # next, repeat, next
    refused = _read(g, 3)                                                           # skips item 2
    assert refused.get_type() == "MISSION_ACK" and refused.type == m.MAV_MISSION_ERROR
    assert _read(g, 2) is None and _read(g, 0) is None                              # then ignores requests


def test_an_unacknowledged_download_keeps_px4_busy_even_with_count_0(px4_fleet):
    g = RawGcs(px4_fleet().ports[0])
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}).count == 0
    g.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    g.send(m.MAVLink_mission_clear_all_message(1, 1, 0))
    assert g.recv({"MISSION_REQUEST_INT", "MISSION_ACK"}, 0.8) is None     # both ignored while busy
    time.sleep(FAST.busy_s)
    ack, reqs = upload_raw(g, [item_msg(0), item_msg(1)])                   # after busy_s it listens again
    assert ack.type == m.MAV_MISSION_ACCEPTED and len(reqs) == 2
    g.send(m.MAVLink_mission_request_list_message(1, 1, 0))
    assert g.recv({"MISSION_COUNT"}).count == 2
    _read(g, 0), _read(g, 1), _ack(g)
    g.send(m.MAVLink_mission_count_message(1, 1, 1, 0))                     # ACKed: an upload starts at once
    assert g.recv({"MISSION_REQUEST_INT"}, 1.0).seq == 0


def _command(g, cmd, *params, timeout_s=1.0):
    p = list(params) + [0.0] * (7 - len(params))
    g.send(m.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    return g.recv({"COMMAND_ACK"}, timeout_s, where=lambda a: a.command == cmd).result


def _heartbeat(g):
    """The newest HEARTBEAT: drain what is queued, then wait for the next one."""
    g.recv({"NONE"}, 0.1)
    g.backlog = [x for x in g.backlog if x.get_type() != "HEARTBEAT"]
    return g.recv({"HEARTBEAT"})


def test_starts_in_hold_refuses_to_arm_until_ready_takes_main_and_sub_mode_and_disarms_on_the_ground(px4_fleet):
    speedup = 10.0
    g = RawGcs(px4_fleet(speedup=speedup).ports[0])
    hb = _heartbeat(g)
    assert hb.autopilot == m.MAV_AUTOPILOT_PX4 and hb.custom_mode == px4.HOLD
    assert _command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_TEMPORARILY_REJECTED
    whole = float(px4.AUTO_MISSION)               # the whole custom mode in param2: "Unsupported main mode"
    assert _command(g, m.MAV_CMD_DO_SET_MODE, 1, whole) == m.MAV_RESULT_TEMPORARILY_REJECTED
    time.sleep(px4.ARM_READY_S / speedup + 0.2)
    assert _command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    assert _heartbeat(g).base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    time.sleep(px4.DISARM_PREFLIGHT_S / speedup + 0.5)
    assert not _heartbeat(g).base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED       # COM_DISARM_PRFLT
    assert _command(g, m.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_MISSION) == m.MAV_RESULT_ACCEPTED
    assert _heartbeat(g).custom_mode == px4.AUTO_MISSION


def test_arming_in_auto_mission_takes_off_at_once(px4_fleet):
    f = px4_fleet(speedup=20.0)
    g = RawGcs(f.ports[0])
    upload_raw(g, [item_msg(0, m.MAV_CMD_NAV_TAKEOFF, z=30.0), item_msg(1, m.MAV_CMD_NAV_LAND, z=0.0)])
    time.sleep(px4.ARM_READY_S / 20.0 + 0.2)
    assert _command(g, m.MAV_CMD_DO_SET_MODE, 1, px4.MAIN_AUTO, px4.SUB_MISSION) == m.MAV_RESULT_ACCEPTED
    assert _command(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    time.sleep(0.5)
    assert f.call(lambda: f.vehicle(1).pose.alt_m) > 3.0   # climbing at MPC_Z_V_AUTO_UP (no MISSION_START needed)


def test_home_position_only_once_known_and_no_statustext(px4_fleet):
    g = RawGcs(px4_fleet(home_s=math.inf, max_items=3).ports[0])
    assert _command(g, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION) == m.MAV_RESULT_FAILED
    g.send(m.MAVLink_mission_count_message(1, 1, 4, 0))
    assert g.recv({"MISSION_ACK"}).type == m.MAV_MISSION_NO_SPACE
    assert g.recv({"STATUSTEXT"}, 0.5) is None          # PX4 speaks EVENT, not STATUSTEXT
    g2 = RawGcs(px4_fleet(home_s=0.0).ports[0])
    assert _command(g2, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION) == m.MAV_RESULT_ACCEPTED
    assert g2.recv({"HOME_POSITION"}).latitude == round(VehicleConfig().home[0] * 1e7)


def _int_bits(value: float) -> int:
    import struct
    return struct.unpack("<i", struct.pack("<f", value))[0]


def _float_of(n: int) -> float:
    import struct
    return struct.unpack("<f", struct.pack("<i", n))[0]


def test_parameters_as_px4_serves_them_integers_bytewise_a_wrong_type_or_name_refused_with_a_statustext(px4_fleet):
    f = px4_fleet(params={"GF_ACTION": 3})
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_param_request_read_message(1, 1, b"GF_ACTION", -1))
    pv = g.recv({"PARAM_VALUE"})
    assert pv.param_type == m.MAV_PARAM_TYPE_INT32 and _int_bits(pv.param_value) == 3 != pv.param_value
    g.send(m.MAVLink_param_set_message(1, 1, b"GF_ACTION", 2.0, m.MAV_PARAM_TYPE_REAL32))     # not its type
    assert g.recv({"STATUSTEXT"}).text == "[pm] param types mismatch param: GF_ACTION"
    assert g.recv({"PARAM_VALUE"}, 0.3) is None
    g.send(m.MAVLink_param_set_message(1, 1, b"GF_ACTION", _float_of(2), m.MAV_PARAM_TYPE_INT32))
    assert _int_bits(g.recv({"PARAM_VALUE"}).param_value) == 2
    g.send(m.MAVLink_param_set_message(1, 1, b"RTL_ALT", 3000.0, m.MAV_PARAM_TYPE_INT32))       # ArduPilot's name
    assert g.recv({"STATUSTEXT"}).text == "[pm] unknown param: RTL_ALT"
    g.send(m.MAVLink_param_set_message(1, 1, b"GF_MAX_VER_DIST", 120.5, m.MAV_PARAM_TYPE_REAL32))
    pv = g.recv({"PARAM_VALUE"})
    assert (pv.param_id, pv.param_value, pv.param_type) == ("GF_MAX_VER_DIST", 120.5, m.MAV_PARAM_TYPE_REAL32)
    v = f.vehicles[0]
    assert f.call(lambda: (v.params["GF_ACTION"], v.params["GF_MAX_VER_DIST"])) == (2.0, 120.5)
