"""Mission item model: validation, float32 wire semantics, names, MAVLink conversion, home layouts."""

import math
import os
from dataclasses import replace

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.errors import MissionFormatError
from strategies import items
from gcs.mission.items import (Home, Mission, MissionItem, command_id, command_name, deg_to_e7, f32, for_autopilot,
                               format_f32, frame_name, from_mavlink, round_half_away, to_mavlink, wire_diff,
                               wire_equal, xy_scale)

M = mavlink2


def _mavlink():
    class Sink:
        def write(self, b):
            pass
    return mavlink2.MAVLink(Sink(), srcSystem=255, srcComponent=190)


def test_nav_stores_lat_lon_as_1e7_ints_and_gives_degrees_back():
    it = MissionItem.nav(M.MAV_CMD_NAV_WAYPOINT, -35.3632621, 149.1652375, 120.5)
    assert (it.x, it.y, it.z) == (-353632621, 1491652375, 120.5)
    assert it.lat_deg == pytest.approx(-35.3632621, abs=1e-12) and it.lon_deg == pytest.approx(149.1652375, abs=1e-12)
    assert it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT and it.autocontinue == 1 and it.current == 0
    assert it.mission_type == M.MAV_MISSION_TYPE_MISSION and it.name == "NAV_WAYPOINT"


def test_cmd_defaults_to_mission_frame_with_raw_x_y():
    it = MissionItem.cmd(M.MAV_CMD_DO_CHANGE_SPEED, 1, 12.0, -1)
    assert it.frame == M.MAV_FRAME_MISSION and xy_scale(it.frame) == 1 and it.params == (1.0, 12.0, -1.0, 0.0)


def test_xy_scale_per_frame_kind():
    assert xy_scale(M.MAV_FRAME_GLOBAL_TERRAIN_ALT) == 10 ** 7
    assert xy_scale(M.MAV_FRAME_MISSION) == 1
    assert xy_scale(M.MAV_FRAME_LOCAL_NED) == 10 ** 4


@pytest.mark.parametrize("kwargs, word", [
    (dict(x=2 ** 31), "x"), (dict(param1=math.inf), "param1"), (dict(z=1e39), "z"), (dict(frame=256), "frame"),
    (dict(current=2), "current"), (dict(x=1.5), "x"), (dict(param2="a"), "param2")])
def test_item_rejects_values_that_do_not_fit_the_message(kwargs, word):
    base = dict(seq=3, frame=0, command=16)
    with pytest.raises(MissionFormatError, match=word):
        MissionItem(**{**base, **kwargs})


def test_nav_rejects_positions_off_the_globe():
    with pytest.raises(MissionFormatError, match="lat=91"):
        MissionItem.nav(M.MAV_CMD_NAV_WAYPOINT, 91, 0, 10)


def test_numpy_numbers_become_plain_python_values():
    it = MissionItem(np.int64(1), np.int32(3), 16, np.float64(0.5), x=np.int64(7))
    assert type(it.seq) is int and type(it.x) is int and type(it.param1) is float


def test_items_with_nan_params_are_equal_and_hash_alike():
    a = MissionItem(0, 3, 16, param4=math.nan)
    b = MissionItem(0, 3, 16, param4=float("nan"))
    assert a == b and hash(a) == hash(b) and a != MissionItem(0, 3, 16)


def test_to_wire_rounds_params_and_z_to_float32():
    it = MissionItem(0, 3, 16, param1=0.1, z=584.09).to_wire()
    assert it.param1 == float(np.float32(0.1)) and it.z == float(np.float32(584.09))


def test_wire_equal_accepts_float32_rounding_and_1cm_alt_but_not_an_int_step():
    a = MissionItem(0, 3, 16, param1=0.1, x=10, y=20, z=150.3)
    assert wire_equal(a, a.to_wire())
    assert wire_equal(a, MissionItem(0, 3, 16, param1=0.1, x=10, y=20, z=150.309))
    assert wire_diff(a, MissionItem(0, 3, 16, param1=0.1, x=11, y=20, z=150.3)) == ["x: 10 != 11"]
    assert wire_diff(a, MissionItem(0, 3, 16, param1=0.1, x=10, y=20, z=150.32))[0].startswith("z:")
    assert not wire_equal(a, MissionItem(0, 3, 16, param1=0.1000001, x=10, y=20, z=150.3))
    assert wire_equal(MissionItem(0, 3, 16, z=math.nan), MissionItem(0, 3, 16, z=math.nan))


def test_format_f32_is_the_shortest_decimal_of_the_float32():
    assert format_f32(f32(0.1)) == "0.1" and format_f32(584.0900268554688) == "584.09"
    assert format_f32(15.0) == "15" and format_f32(math.nan) == "NaN"


def test_rounding_is_half_away_from_zero_like_std_round():
    assert [round_half_away(v) for v in (2.5, -2.5, 0.49999999999999994, -0.5)] == [3, -3, 0, -1]
    assert deg_to_e7(-35.36326215) == -353632622


def test_command_names_round_trip_over_the_whole_mav_cmd_enum():
    assert command_name(M.MAV_CMD_NAV_WAYPOINT) == "NAV_WAYPOINT"
    assert command_name(M.MAV_CMD_NAV_LOITER_TIME) == "NAV_LOITER_TIME"
    assert command_name(65000) == "UNKNOWN_65000"
    for value, entry in M.enums["MAV_CMD"].items():
        if not entry.name.endswith("ENUM_END"):
            assert command_id(command_name(value)) == value
    assert command_id("mav_cmd_nav_land") == M.MAV_CMD_NAV_LAND
    with pytest.raises(MissionFormatError, match="NAV_TELEPORT"):
        command_id("NAV_TELEPORT")
    assert frame_name(3) == "GLOBAL_RELATIVE_ALT"


def test_the_constants_gcs_writes_are_ardupilotmegas():
    # gcs.mission.items takes them from the common dialect (lighter to import), which ardupilotmega includes
    from gcs.mission import items

    assert items.mavlink2.__name__ == "pymavlink.dialects.v20.common"
    for name in dir(items.mavlink2):
        value = getattr(items.mavlink2, name)
        if name.isupper() and isinstance(value, int) and not name.endswith("ENUM_END"):
            assert getattr(M, name) == value, name
    for enum, entries in items.mavlink2.enums.items():
        assert all(M.enums[enum][v].name == e.name for v, e in entries.items() if not e.name.endswith("ENUM_END"))
    assert command_name(M.MAV_CMD_DO_AUX_FUNCTION) == "DO_AUX_FUNCTION"      # ArduPilot's own


@settings(max_examples=60, deadline=None)
@given(items(seq=7), st.integers(1, 255), st.integers(0, 255))
def test_mavlink_round_trip_gives_the_wire_item(item, sysid, compid):
    mav = _mavlink()
    msg = to_mavlink(item, mav, sysid, compid)
    assert (msg.target_system, msg.target_component) == (sysid, compid)
    decoded = _mavlink().parse_buffer(msg.pack(mav))[0]
    back = from_mavlink(decoded)
    assert back == item.to_wire() and wire_equal(back, item)


def test_from_mavlink_refuses_the_float_mission_item():
    mav = _mavlink()
    msg = mav.mission_item_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 1.0, 2.0, 3.0, 0)
    with pytest.raises(MissionFormatError, match="MISSION_ITEM_INT"):
        from_mavlink(msg)


HOME = Home.from_deg(47.3977507, 8.5456075, 488.0)
WPS = [MissionItem.nav(M.MAV_CMD_NAV_TAKEOFF, 47.3977507, 8.5456075, 30),
       MissionItem.nav(M.MAV_CMD_NAV_WAYPOINT, 47.398, 8.546, 120),
       MissionItem.cmd(M.MAV_CMD_DO_JUMP, 2, 3),
       MissionItem.nav(M.MAV_CMD_NAV_LAND, 47.3977507, 8.5456075, 0)]


def test_assemble_for_ardupilot_puts_home_first_and_marks_the_first_flight_item_current():
    m = Mission.assemble(WPS, autopilot="ardupilot", home=HOME)
    assert [it.seq for it in m.items] == [0, 1, 2, 3, 4]
    assert m.items[0] == HOME.item() and m.items[0].frame == M.MAV_FRAME_GLOBAL
    assert [it.current for it in m.items] == [0, 1, 0, 0, 0]
    assert m.home == HOME and m.flight_items == m.items[1:]


def test_assemble_for_px4_has_no_home_item():
    m = Mission.assemble(WPS, autopilot="px4", home=HOME)
    assert len(m.items) == 4 and m.items[0].command == M.MAV_CMD_NAV_TAKEOFF and m.items[0].current == 1
    assert m.home == HOME


def test_ardupilot_home_is_taken_from_item_0():
    m = Mission(Mission.assemble(WPS, home=HOME).items)
    assert m.home == HOME


@pytest.mark.parametrize("mutate, word", [
    (lambda its: its[:2] + its[3:], "seq"),
    (lambda its: [replace(its[0], current=1)] + its[1:], "current"),
    (lambda its: its[:1] + [replace(its[1], mission_type=1)] + its[2:], "mission_type")])
def test_mission_rejects_bad_numbering_flags_and_types(mutate, word):
    its = list(Mission.assemble(WPS, home=HOME).items)
    with pytest.raises(MissionFormatError, match=word):
        Mission(tuple(mutate(its)))


def test_mission_rejects_unknown_autopilot_and_a_home_that_is_not_item_0():
    with pytest.raises(MissionFormatError, match="autopilot"):
        Mission((), autopilot="inav")
    with pytest.raises(MissionFormatError, match="home"):
        Mission(Mission.assemble(WPS, home=HOME).items, home=Home.from_deg(0, 0, 0))
    with pytest.raises(MissionFormatError, match="home="):
        Mission.assemble(WPS, autopilot="ardupilot")


def test_for_autopilot_moves_home_and_shifts_do_jump_targets():
    ap = Mission.assemble(WPS, autopilot="ardupilot", home=HOME)
    px = for_autopilot(ap, "px4")
    assert px == Mission.assemble([WPS[0], WPS[1], replace(WPS[2], param1=1.0), WPS[3]], autopilot="px4", home=HOME)
    assert px.items[2].param1 == 1.0 and ap.items[3].param1 == 2.0
    assert for_autopilot(px, "ardupilot") == ap and for_autopilot(ap, "ardupilot") is ap


def test_for_autopilot_moves_a_current_flag_off_the_stripped_home():
    items = [replace(HOME.item(), current=1)] + [replace(it, seq=i + 1) for i, it in enumerate(WPS)]
    px = for_autopilot(Mission(tuple(items)), "px4")
    assert [it.current for it in px.items] == [1, 0, 0, 0]


def test_px4_mission_without_home_cannot_become_ardupilot():
    with pytest.raises(MissionFormatError, match="home"):
        for_autopilot(Mission.assemble(WPS, autopilot="px4"), "ardupilot")


@settings(max_examples=40, deadline=None)
@given(st.lists(items(), max_size=8), st.sampled_from(["ardupilot", "px4"]))
def test_for_autopilot_round_trip_is_identity(body, autopilot):
    m = Mission.assemble(body, autopilot=autopilot, home=HOME)
    other = "px4" if autopilot == "ardupilot" else "ardupilot"
    there = for_autopilot(m, other)
    assert len(there.items) == len(m.items) + (1 if other == "ardupilot" else -1)
    assert for_autopilot(there, autopilot) == m
