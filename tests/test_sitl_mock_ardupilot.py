"""sitl_mock behaves as ArduCopter SITL was measured to (issue 15): telemetry only on request, per link;
a warm-up refusing to arm; arming refused in AUTO; auto-disarm on the ground; HEARTBEAT; parameters; --plan."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from sitl_mock import Fleet, FleetConfig, VehicleConfig
from sitl_mock.dialect import mavlink2 as m
from test_sitl_mock import FAST, ROOT, RawGcs, item_msg, upload_raw


@pytest.fixture
def fleet():
    started = []

    def make(**kw):
        f = Fleet(FleetConfig(base_port=0, vehicle=VehicleConfig(timing=FAST, **kw))).start()
        started.append(f)
        return f
    yield make
    for f in started:
        f.stop()


def cmd(g: RawGcs, command: int, *params: float, timeout_s: float = 2.0):
    p = list(params) + [0.0] * (7 - len(params))
    g.send(m.MAVLink_command_long_message(1, 1, command, 0, *p))
    return g.recv({"COMMAND_ACK"}, timeout_s, where=lambda a: a.command == command).result


def texts(g: RawGcs, timeout_s: float = 0.5) -> list[str]:
    out = []
    while (t := g.recv({"STATUSTEXT"}, timeout_s)) is not None:
        out.append(t.text)
    return out


def test_telemetry_flows_only_on_the_link_that_asked_for_it(fleet):
    f = fleet(warmup_s=0.0)
    a, b = RawGcs(f.ports[0], sysid=255), RawGcs(f.ports[0], sysid=254)
    assert a.recv({"HEARTBEAT"}) is not None and b.recv({"HEARTBEAT"}) is not None     # HEARTBEAT: unasked
    types = {"GLOBAL_POSITION_INT", "SYS_STATUS", "GPS_RAW_INT", "EKF_STATUS_REPORT", "MISSION_CURRENT"}
    assert a.recv(types, 0.8) is None and b.recv(types, 0.1) is None
    a.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_POSITION, 10, 1))
    assert a.recv({"GLOBAL_POSITION_INT"}, 1.0) is not None
    assert b.recv({"GLOBAL_POSITION_INT"}, 0.6) is None                                 # per link
    assert cmd(b, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_GPS_RAW_INT, 100_000) == m.MAV_RESULT_ACCEPTED
    assert b.recv({"GPS_RAW_INT"}, 1.0) is not None and b.recv({"GLOBAL_POSITION_INT"}, 0.3) is None
    a.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_POSITION, 0, 0))    # stop
    a.recv(set(), 0.4)                      # read what was already on its way, then forget it
    a.backlog.clear()
    assert a.recv({"GLOBAL_POSITION_INT"}, 0.6) is None


def test_arming_is_refused_while_the_sensors_warm_up_then_accepted_after_38_simulated_seconds(fleet):
    speedup = 20.0
    f = fleet(speedup=speedup)                      # default warm-up: 38 s of simulated time
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_request_data_stream_message(1, 1, m.MAV_DATA_STREAM_ALL, 10, 1))
    assert cmd(g, m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_GUIDED) == m.MAV_RESULT_ACCEPTED
    early = g.recv({"EKF_STATUS_REPORT"}), g.recv({"SYS_STATUS"})
    assert cmd(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_FAILED
    said = texts(g, 0.3)
    assert "Arm: Need Position Estimate" in said and "PreArm: Need Position Estimate" in said
    assert not early[0].flags & m.EKF_POS_HORIZ_ABS
    assert not early[1].onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK
    t_sim = None
    fixes = []
    end = time.monotonic() + 30
    while time.monotonic() < end:
        gps = g.recv({"GPS_RAW_INT"}, 0.5)
        fixes.append(gps.fix_type)
        if cmd(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED:
            t_sim = f.call(lambda: f.vehicles[0].sim_t)
            break
    assert t_sim is not None and 38.0 <= t_sim <= 38.0 + 0.5 * speedup + 10      # sampled every ~0.5 s
    assert fixes[0] < m.GPS_FIX_TYPE_3D_FIX <= fixes[-1]                           # the GPS got its fix meanwhile
    assert "Arming motors" in texts(g, 0.3)
    late = g.recv({"EKF_STATUS_REPORT"}, where=lambda e: e.flags & m.EKF_POS_HORIZ_ABS)
    status = g.recv({"SYS_STATUS"}, where=lambda s: s.onboard_control_sensors_health & m.MAV_SYS_STATUS_PREARM_CHECK)
    assert late is not None and status is not None


def test_arming_in_auto_is_refused_as_ardupilot_refuses_it(fleet):
    f = fleet(warmup_s=0.0)
    g = RawGcs(f.ports[0])
    assert upload_raw(g, [item_msg(0), item_msg(1, m.MAV_CMD_NAV_TAKEOFF), item_msg(2)])[0].type == 0
    assert cmd(g, m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_AUTO) == m.MAV_RESULT_ACCEPTED
    assert cmd(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_FAILED
    assert "Arm: Mode not armable" in texts(g, 0.3)


def test_an_armed_copter_left_on_the_ground_disarms_itself_after_disarm_delay(fleet):
    speedup = 10.0
    f = fleet(warmup_s=0.0, speedup=speedup)
    g = RawGcs(f.ports[0])
    assert cmd(g, m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_GUIDED) == m.MAV_RESULT_ACCEPTED
    assert cmd(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
    hb = g.recv({"HEARTBEAT"}, where=lambda h: h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == m.MAV_STATE_STANDBY          # armed, but landed: STANDBY, as ArduCopter says
    g.backlog = [x for x in g.backlog if x.get_type() == "STATUSTEXT"]
    assert g.recv({"HEARTBEAT"}, 5.0, where=lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    events = f.call(lambda: list(f.vehicles[0].events))
    (t_arm, _), (t_dis, why) = events[0], events[1]
    assert why == "disarmed: Disarming motors" and 10.0 <= t_dis - t_arm <= 10.0 + 0.1 * speedup
    assert "Disarming motors" in texts(g, 0.3)


def test_heartbeat_is_ardupilots_for_a_copter_on_the_ground_and_in_the_air(fleet):
    f = fleet(warmup_s=0.0, speedup=20.0)
    g = RawGcs(f.ports[0])
    hb = g.recv({"HEARTBEAT"})
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (
        m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_ARDUPILOTMEGA, m.COPTER_MODE_STABILIZE, m.MAV_STATE_STANDBY)
    assert hb.base_mode == (m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_STABILIZE_ENABLED
                            | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
    lat0, lon0 = -353632610, 1491652300
    items = [item_msg(0), item_msg(1, m.MAV_CMD_NAV_TAKEOFF, x=lat0, y=lon0, z=30.0),
             item_msg(2, m.MAV_CMD_NAV_LOITER_TIME, p=(60, 0, 0, 0), x=lat0, y=lon0, z=30.0)]
    assert upload_raw(g, items)[0].type == m.MAV_MISSION_ACCEPTED
    for c, p1, p2 in [(m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_GUIDED), (m.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0),
                      (m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_AUTO), (m.MAV_CMD_MISSION_START, 0, 0)]:
        assert cmd(g, c, p1, p2) == m.MAV_RESULT_ACCEPTED
    up = g.recv({"HEARTBEAT"}, 3.0, where=lambda h: h.system_status == m.MAV_STATE_ACTIVE)
    assert up.custom_mode == m.COPTER_MODE_AUTO
    assert up.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED and up.base_mode & m.MAV_MODE_FLAG_GUIDED_ENABLED


def test_parameters_are_read_and_set_as_ardupilot_serves_them(fleet):
    f = fleet(params={"DISARM_DELAY": 7})
    g = RawGcs(f.ports[0])
    g.send(m.MAVLink_param_request_read_message(1, 1, b"DISARM_DELAY", -1))
    pv = g.recv({"PARAM_VALUE"})
    assert (pv.param_id, pv.param_value, pv.param_type) == ("DISARM_DELAY", 7.0, m.MAV_PARAM_TYPE_INT8)
    g.send(m.MAVLink_param_request_read_message(1, 1, b"", pv.param_index))
    assert g.recv({"PARAM_VALUE"}).param_id == "DISARM_DELAY"                          # by index
    g.send(m.MAVLink_param_set_message(1, 1, b"RTL_ALT", 2000.7, m.MAV_PARAM_TYPE_INT32))
    pv = g.recv({"PARAM_VALUE"})                                  # RTL_ALT is an AP_Int32 (cm), echoed as a float
    assert (pv.param_id, pv.param_value, pv.param_type) == ("RTL_ALT", 2000.0, m.MAV_PARAM_TYPE_INT32)
    g.send(m.MAVLink_param_set_message(1, 1, b"RTL_ALT", 2999.995, m.MAV_PARAM_TYPE_INT32))
    assert g.recv({"PARAM_VALUE"}).param_value == 3000.0          # AP_Param adds 0.01 before truncating
    g.send(m.MAVLink_param_set_message(1, 1, b"FENCE_ALT_MAX", 123.456789, m.MAV_PARAM_TYPE_REAL32))
    pv = g.recv({"PARAM_VALUE"})
    assert pv.param_value == float(np.float32(123.456789)) and pv.param_type == m.MAV_PARAM_TYPE_REAL32
    for name, value in ((b"NO_SUCH_PARAM", 1.0), (b"RTL_ALT", float("nan")), (b"FENCE_ALT_MAX", float("inf"))):
        g.send(m.MAVLink_param_set_message(1, 1, name, value, m.MAV_PARAM_TYPE_REAL32))
        assert g.recv({"PARAM_VALUE"}, 0.3) is None               # ArduPilot: ignored, no answer
    g.send(m.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    assert g.recv({"PARAM_VALUE"}, 0.5) is None                                        # ArduPilot: silence
    assert f.call(lambda: (f.vehicles[0].params["RTL_ALT"], f.vehicles[0].params["FENCE_ALT_MAX"])) == (
        3000.0, float(np.float32(123.456789)))


def test_plan_flag_starts_one_vehicle_per_uav_with_its_sysid_at_its_launch_spot(tmp_path):
    uavs = [{"sysid": 3, "launch": {"lat": 35.001, "lon": 139.002}}, {"sysid": 7, "launch": {"lat": 35.0015, "lon": 139.0}}]
    (tmp_path / "manifest.json").write_text(json.dumps({"mission": {"autopilot": "ardupilot"}, "uavs": uavs}))
    ports = tmp_path / "ports.json"
    p = subprocess.Popen([sys.executable, "-m", "sitl_mock", "--plan", str(tmp_path), "--base-port", "0", "--boot-s",
                          "0", "--ports-file", str(ports)], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 20
        while not ports.exists() and time.monotonic() < end:
            time.sleep(0.05)
        data = json.loads(ports.read_text())
        assert [v["sysid"] for v in data["vehicles"]] == [3, 7]
        for v, u in zip(data["vehicles"], uavs):
            g = RawGcs(v["port"], sysid=255)
            g.send(m.MAVLink_command_long_message(u["sysid"], 1, m.MAV_CMD_REQUEST_MESSAGE, 0,
                                                  m.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
            home = g.recv({"HOME_POSITION"}, 5.0)
            assert home.get_srcSystem() == u["sysid"]
            assert (home.latitude, home.longitude) == (round(u["launch"]["lat"] * 1e7), round(u["launch"]["lon"] * 1e7))
            g.close()
    finally:
        p.terminate()
        p.wait(10)


def test_permissive_mode_is_the_old_mock_telemetry_unasked_and_arming_at_once(fleet):
    f = fleet(permissive=True)
    g = RawGcs(f.ports[0])
    assert g.recv({"GLOBAL_POSITION_INT"}, 1.0) is not None                          # nobody asked
    assert cmd(g, m.MAV_CMD_DO_SET_MODE, 1, m.COPTER_MODE_AUTO) == m.MAV_RESULT_FAILED  # no mission yet
    assert cmd(g, m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED          # no warm-up
