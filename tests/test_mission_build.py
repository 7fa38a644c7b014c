"""Mission items of one UAV: take-off at its spot, speed, track, loiter at HPs, back, land at its spot."""

import dataclasses

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from gcs.errors import SafetyError
from gcs.geo import LocalFrame
from gcs.mission.build import build_mission
from gcs.mission.templates import load_template

FRAME = LocalFrame(35.0, 139.0)
TRACK = np.array([[0.0, 0.0, 150.0], [400.0, 0.0, 150.0], [400.0, 300.0, 150.0], [0.0, 0.0, 150.0]])
SPOT = (30.0, -40.0)


def _latlon(e, n):
    lon, lat = FRAME.to_geodetic(e, n)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


def test_items_fly_takeoff_speed_track_loiters_return_and_land_at_the_launch_spot():
    t = load_template("coverage-hover")
    m = build_mission(FRAME, SPOT, TRACK, [1, 2], t, "ardupilot")
    cmds = [it.command for it in m.items]
    assert cmds == [mav.MAV_CMD_NAV_WAYPOINT,                                   # home, item 0
                    mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_DO_CHANGE_SPEED,
                    mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LOITER_TIME,
                    mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LAND]
    spot = _latlon(*SPOT)
    assert (m.items[0].x, m.items[0].y) == spot == (m.items[1].x, m.items[1].y) == (m.items[-1].x, m.items[-1].y)
    assert m.items[1].z == 150.0 and m.items[-1].z == 0.0 and m.items[-2].z == 150.0
    assert m.items[2].param2 == t.cruise_speed_m_s
    assert [it.param1 for it in m.items[4:6]] == [t.dwell_s, t.dwell_s]
    assert (m.items[4].x, m.items[4].y) == _latlon(400.0, 0.0)
    assert all(it.frame == mav.MAV_FRAME_GLOBAL_RELATIVE_ALT for it in m.items[1:] if it.command != mav.MAV_CMD_DO_CHANGE_SPEED)


def test_px4_missions_have_no_home_item():
    m = build_mission(FRAME, SPOT, TRACK, [1], load_template("coverage-hover"), "px4")
    assert m.items[0].command == mav.MAV_CMD_NAV_TAKEOFF and m.home is not None


def test_a_low_takeoff_altitude_climbs_the_rest_vertically_above_the_spot():
    t = dataclasses.replace(load_template("coverage-hover"), takeoff_alt_m=20.0)
    m = build_mission(FRAME, SPOT, TRACK, [1], t, "ardupilot")
    assert (m.items[1].command, m.items[1].z) == (mav.MAV_CMD_NAV_TAKEOFF, 20.0)
    assert (m.items[2].command, m.items[2].z) == (mav.MAV_CMD_NAV_WAYPOINT, 150.0)
    assert (m.items[2].x, m.items[2].y) == _latlon(*SPOT)


def test_a_mission_beyond_the_autopilot_item_limit_is_refused():
    t = dataclasses.replace(load_template("coverage-hover"), max_items_ardupilot=8)
    with pytest.raises(SafetyError, match="uav3: the mission has 9 items, more than the 8 ardupilot holds"):
        build_mission(FRAME, SPOT, TRACK, [1], t, "ardupilot", uav="uav3")
