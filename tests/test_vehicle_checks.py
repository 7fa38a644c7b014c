"""Checks before flight (issue 15 point 4): the vehicle's autopilot must be the plan's, both ways, for upload and
fly; the parameters the plan depends on are read, a mismatch refused, and --set-params sets and reads them back."""

from __future__ import annotations

import contextlib
import json

from gcs.cli import main
from gcs.mission.waypoints import write_waypoints
from sitl_mock.storage import MISSION
from sitl_mock.testing import fleet, sample_mission
from test_fly import _events, _fleets, _urls
from test_link_commands import FORCE, QUICK, _plan_dir


def _px4_plan_dir(tmp_path):
    mission = sample_mission(3, autopilot="px4", spacing_deg=1e-4, alt_m=20.0, loiter_s=2.0)
    write_waypoints(mission, tmp_path / "uav1.waypoints")
    (tmp_path / "manifest.json").write_text(json.dumps({"mission": {"autopilot": "px4"}, "uavs": [
        {"sysid": 1, "role": "head", "file": "uav1.waypoints"}]}))
    return tmp_path


def test_an_ardupilot_plan_is_refused_by_a_px4_vehicle_before_anything_is_sent(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1])
    with fleet(autopilot="px4") as f:
        v = f.vehicles[0]
        assert main(["upload", str(d), "--connect", f.urls[0]] + QUICK + FORCE) == 1
        err = capsys.readouterr().err
        assert "sysid 1: the vehicle's HEARTBEAT says PX4 but the plan is for ArduPilot (--autopilot ardupilot)" in err
        assert "re-plan with --autopilot px4" in err and "nothing was sent" in err
        assert f.call(lambda: len(v.items[MISSION])) == 0
        assert main(["fly", str(d), "--connect", f.urls[0]] + QUICK) == 1
        assert "HEARTBEAT says PX4 but the plan is for ArduPilot" in capsys.readouterr().err
        assert f.call(lambda: (v.armed, len(v.events))) == (False, 0)


def test_a_px4_plan_is_refused_by_an_ardupilot_vehicle(tmp_path, capsys):
    d = _px4_plan_dir(tmp_path)
    with fleet() as f:
        v = f.vehicles[0]
        assert main(["upload", str(d), "--connect", f.urls[0]] + QUICK + FORCE) == 1
        err = capsys.readouterr().err
        assert "sysid 1: the vehicle's HEARTBEAT says ArduPilot but the plan is for PX4 (--autopilot px4)" in err
        assert f.call(lambda: len(v.items[MISSION])) == 1        # its home item only: nothing was uploaded
        assert main(["fly", str(d), "--connect", f.urls[0]] + QUICK) == 1
        assert "HEARTBEAT says ArduPilot but the plan is for PX4" in capsys.readouterr().err


def test_parameters_the_plan_cannot_fly_with_are_refused_then_set_and_read_back(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    bad = {"DISARM_DELAY": 2, "WPNAV_SPEED_UP": 500, "FENCE_ENABLE": 1, "FENCE_ALT_MAX": 15}
    # vehicle 2 flies up to 20.75 m (sample_mission: 20 m + 0.25 m per waypoint, 4 waypoints): a 10 m margin -> 31 m
    wants = ("sysid 2: DISARM_DELAY = 2, needs 10", "sysid 2: WPNAV_SPEED_UP = 500, needs 250",
             "sysid 2: FENCE_ALT_MAX = 15, needs 31 (the mission climbs to 20.8 m)",
             "sysid 2: FENCE_ACTION = 1, needs 5", "--set-params")
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2], {2: {"params": bad}}, warmup_s=0.0)
        urls = _urls(fs)
        v1, v2 = fs[1].vehicles[0], fs[2].vehicles[0]
        assert main(["upload", str(d)] + urls + QUICK + FORCE) == 1           # the upload checks them too,
        err = capsys.readouterr().err
        assert all(text in err for text in wants) and "sysid 1:" not in err    # (vehicle 1 has the defaults)
        assert fs[1].call(lambda: len(v1.items[MISSION])) == fs[2].call(lambda: len(v2.items[MISSION])) == 1
        assert main(["upload", str(d), "--set-params"] + urls + FORCE) == 0   # before anything is sent
        assert "sysid 2: DISARM_DELAY set 2 -> 10 (read back)" in capsys.readouterr().out
        fs[2].call(lambda: v2.params.values.update({**bad, "FENCE_ACTION": 1.0}))   # changed since
        assert main(["fly", str(d)] + urls + QUICK) == 1
        err = capsys.readouterr().err
        assert all(text in err for text in wants) and "sysid 1:" not in err
        assert _events(fs[1]) == [] and _events(fs[2]) == []      # nothing armed
        assert main(["fly", str(d), "--set-params", "--timeout-s", "60"] + urls) == 0
        out = capsys.readouterr().out
        assert "sysid 2: DISARM_DELAY set 2 -> 10 (read back)" in out
        assert "sysid 2: WPNAV_SPEED_UP set 500 -> 250 (read back)" in out
        held = fs[2].call(lambda: {k: v2.params[k] for k in ("DISARM_DELAY", "WPNAV_SPEED_UP", "FENCE_ALT_MAX",
                                                             "FENCE_ACTION")})
        assert held == {"DISARM_DELAY": 10.0, "WPNAV_SPEED_UP": 250.0, "FENCE_ALT_MAX": 31.0, "FENCE_ACTION": 5.0}
        assert "sysid 2: landed" in out


def test_the_climb_and_descent_rates_checked_are_the_manifests(tmp_path):
    from gcs.commands._params import expected
    from gcs.commands._vehicles import read_plan_uavs
    from sitl_mock.params import ARDUCOPTER_PARAMS
    _, (uav,) = read_plan_uavs(_plan_dir(tmp_path, [1]))
    defaults = {k: v for k, (_, v) in ARDUCOPTER_PARAMS.items()}
    assert expected(uav, {"mission": {}}, defaults) == []                       # ArduCopter's 2.5 / 1.5 m/s
    found = expected(uav, {"mission": {"climb_rate_m_s": 3.0, "descent_rate_m_s": 1.5}}, defaults)
    assert [(mm.name, mm.value, mm.want) for mm in found] == [("WPNAV_SPEED_UP", 250, 300)]
    assert "the plan's timing assumes 3 m/s" in str(found[0])


def test_a_px4_vehicle_returns_at_its_own_level_and_its_defaults_fly_a_px4_plan(tmp_path):
    from pathlib import Path
    from gcs.commands._params import expected_px4
    from gcs.commands._vehicles import PlannedUav
    from gcs.mission.items import Home, Mission, MissionItem
    from sitl_mock.dialect import mavlink2 as m
    from sitl_mock.params import PX4_PARAMS
    lat, lon = -35.363261, 149.165230
    body = [MissionItem.nav(m.MAV_CMD_NAV_TAKEOFF, lat, lon, 37.5), MissionItem.nav(m.MAV_CMD_NAV_WAYPOINT, lat + 1e-4,
                                                                                     lon, 37.5),
            MissionItem.cmd(m.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    uav = PlannedUav(1, "head", Path("uav1.waypoints"),
                     Mission.assemble(body, autopilot="px4", home=Home.from_deg(lat, lon, 584.0)))
    defaults = {k: v for k, (_, v) in PX4_PARAMS.items()}
    found = expected_px4(uav, {"mission": {}}, defaults)
    assert [(mm.name, mm.value, mm.want) for mm in found] == [("RTL_RETURN_ALT", defaults["RTL_RETURN_ALT"], 37.5)]
    assert expected_px4(uav, {"mission": {}}, {**defaults, "RTL_RETURN_ALT": 37.5}) == []
