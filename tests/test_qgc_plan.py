"""QGroundControl .plan writer/reader: layout, determinism, MAVSDK mission_raw interop, real files."""

import json
import math
import os
import warnings
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import pytest

import shared_data
from hypothesis import given, settings, strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.errors import MissionFormatError
from strategies import items
from gcs.mission.items import Home, Mission, MissionItem
from gcs.mission.qgc_plan import (fence_circle, fence_polygon, format_plan, parse_plan, plan_dict, rally_point,
                                  read_plan, write_plan)
from gcs.mission.waypoints import MissionFormatWarning

FIXTURES = Path(__file__).parent / "fixtures" / "missions"
SHARED = shared_data.SHARED / "missions_plan"
LAT, LON = st.floats(-84, 84), st.floats(-180, 180)


@st.composite
def missions(draw):
    home = Home(draw(st.integers(-840_000_000, 840_000_000)), draw(st.integers(-1_800_000_000, 1_800_000_000)),
                draw(st.floats(-400, 5000, width=32)))
    fence = []
    for _ in range(draw(st.integers(0, 2))):
        fence += fence_polygon(draw(st.lists(st.tuples(LAT, LON), min_size=3, max_size=6)), draw(st.booleans()))
    for _ in range(draw(st.integers(0, 2))):
        fence.append(fence_circle(draw(LAT), draw(LON), draw(st.floats(1, 5000, width=32)), draw(st.booleans())))
    rally = [rally_point(draw(LAT), draw(LON), draw(st.floats(0, 500, width=32)))
             for _ in range(draw(st.integers(0, 3)))]
    return Mission.assemble(draw(st.lists(items(), max_size=10)), autopilot=draw(st.sampled_from(["ardupilot", "px4"])),
                            home=home, vehicle_type=draw(st.sampled_from([1, 2, 13, 14, 20])),
                            cruise_speed_m_s=draw(st.floats(0.5, 40)), hover_speed_m_s=draw(st.floats(0.5, 20)),
                            fence=fence, rally=rally)


HOME = Home.from_deg(47.3977507, 8.5456075, 488.0)
WPS = [MissionItem.nav(M.MAV_CMD_NAV_TAKEOFF, 47.3977507, 8.5456075, 30, 15),
       MissionItem.nav(M.MAV_CMD_NAV_WAYPOINT, 47.39777106, 8.5466122, 120.25),
       MissionItem.cmd(M.MAV_CMD_DO_DIGICAM_CONTROL, 1, x=1),
       MissionItem.nav(M.MAV_CMD_NAV_LOITER_TIME, 47.39827377, 8.54660532, 150, 30, param4=math.nan),
       MissionItem.nav(M.MAV_CMD_NAV_LAND, 47.3977507, 8.5456075, 0)]


def _plan(autopilot="ardupilot"):
    return Mission.assemble(WPS, autopilot=autopilot, home=HOME,
                            fence=fence_polygon([(47.39, 8.54), (47.40, 8.54), (47.40, 8.55)]) +
                            (fence_circle(47.3975, 8.5450, 50.0, inclusion=False),),
                            rally=[rally_point(47.3976, 8.5452, 30.0)])


def test_plan_layout_has_the_qgc_keys_and_values():
    d = json.loads(format_plan(_plan()))
    assert (d["fileType"], d["version"], d["groundStation"]) == ("Plan", 1, "gcs")
    m = d["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == \
        (2, M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_TYPE_QUADROTOR)
    assert (m["cruiseSpeed"], m["hoverSpeed"], m["plannedHomePosition"]) == (15, 5, [47.3977507, 8.5456075, 488])
    assert len(m["items"]) == 5 and [it["doJumpId"] for it in m["items"]] == [1, 2, 3, 4, 5]
    assert m["items"][0] == {"autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
                             "params": [15, 0, 0, 0, 47.3977507, 8.5456075, 30], "type": "SimpleItem"}
    assert m["items"][2]["params"][4] == 1 and m["items"][3]["params"][3] is None
    assert d["geoFence"]["version"] == 2 and len(d["geoFence"]["polygons"][0]["polygon"]) == 3
    assert d["geoFence"]["circles"] == [{"circle": {"center": [47.3975, 8.545], "radius": 50}, "inclusion": False,
                                         "version": 1}]
    assert d["rallyPoints"] == {"points": [[47.3976, 8.5452, 30]], "version": 2}
    assert json.loads(format_plan(_plan("px4")))["mission"]["firmwareType"] == M.MAV_AUTOPILOT_PX4


def test_plan_text_is_sorted_indented_and_ends_with_a_newline():
    text = format_plan(_plan())
    assert text == json.dumps(json.loads(text), indent=4, sort_keys=True) + "\n" and "\r" not in text


def test_params_are_float32_shortest_decimals():
    m = Mission.assemble([MissionItem.cmd(M.MAV_CMD_DO_CHANGE_SPEED, 0.1, 12.3)], home=HOME)
    assert plan_dict(m)["mission"]["items"][0]["params"][:2] == [0.1, 12.3]
    assert parse_plan(format_plan(m)).items[1].param1 == MissionItem(0, 2, 178, 0.1).to_wire().param1


@settings(max_examples=60, deadline=None)
@given(missions())
def test_write_read_write_is_byte_identical_and_items_equal(mission):
    text = format_plan(mission)
    back = parse_plan(text)
    assert back == mission
    assert format_plan(back) == text


def test_write_is_atomic_and_refuses_a_px4_mission_without_home(tmp_path):
    path = tmp_path / "uav1.plan"
    write_plan(_plan(), path)
    assert read_plan(path) == _plan() and os.listdir(tmp_path) == ["uav1.plan"]
    with pytest.raises(MissionFormatError, match="home"):
        write_plan(Mission.assemble(WPS, autopilot="px4"), path)
    assert read_plan(path) == _plan() and os.listdir(tmp_path) == ["uav1.plan"]


def test_reads_a_survey_complex_item_as_its_stored_items_with_fence_and_rally():
    with pytest.warns(MissionFormatWarning, match="survey"):
        m = read_plan(FIXTURES / "survey_fence_rally.plan")
    assert m.autopilot == "px4" and m.home == Home(525200000, 134050000, 34.0)
    assert [it.command for it in m.items] == [22, 16, 206, 16, 206, 20]
    assert [it.current for it in m.items] == [1, 0, 0, 0, 0, 0]
    assert (m.cruise_speed_m_s, m.hover_speed_m_s) == (12.0, 4.5)
    assert [it.command for it in m.fence] == [M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4 + \
        [M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    assert m.fence[4].param1 == 300.5 and [r.z for r in m.rally] == [25.0, 30.5]
    with pytest.warns(MissionFormatWarning):
        ap = read_plan(FIXTURES / "survey_fence_rally.plan", autopilot="ardupilot")
    assert ap.items[0] == Home(525200000, 134050000, 34.0).item() and len(ap.items) == 7


@pytest.mark.parametrize("name, words", [
    ("complex_without_items.plan", "mission item 1 is a 'fwLandingPattern' ComplexItem without stored"),
    ("mission_version_1.plan", "mission version 1 is not supported"),
    ("broken_json.plan", r"broken_json\.plan:5: not valid JSON"),
    ("missing.plan", "cannot read")])
def test_bad_plans_are_refused_naming_the_file(name, words):
    with pytest.raises(MissionFormatError, match=words):
        read_plan(FIXTURES / name)


def test_unknown_firmware_needs_an_explicit_autopilot():
    d = plan_dict(_plan())
    d["mission"]["firmwareType"] = 0
    with pytest.raises(MissionFormatError, match="firmwareType 0"):
        parse_plan(json.dumps(d))
    assert parse_plan(json.dumps(d), autopilot="ardupilot") == _plan()


# --- MAVSDK 4.x mission_raw QGC importer (fixture mavsdk_importers in conftest.py) ---------------------


def _from_mavsdk(it, home_frame_fix: bool) -> MissionItem:
    frame = M.MAV_FRAME_GLOBAL if home_frame_fix and it.frame == M.MAV_FRAME_GLOBAL_INT else it.frame
    return MissionItem(it.seq, frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                       it.autocontinue, it.current, it.mission_type)


def _assert_mavsdk_imports(importers, mission: Mission, text: str) -> None:
    data = importers[mission.autopilot].import_qgroundcontrol_mission_from_string(text)
    got = [_from_mavsdk(it, i == 0 and mission.autopilot == "ardupilot") for i, it in enumerate(data.mission_items)]
    assert got == list(mission.items)
    assert tuple(_from_mavsdk(it, False) for it in data.geofence_items) == mission.fence
    assert tuple(_from_mavsdk(it, False) for it in data.rally_items) == mission.rally


def test_mavsdk_imports_a_written_file_with_the_same_items(mavsdk_importers, tmp_path):
    for autopilot in ("ardupilot", "px4"):
        path = tmp_path / f"{autopilot}.plan"
        write_plan(_plan(autopilot), path)
        data = mavsdk_importers[autopilot].import_qgroundcontrol_mission(str(path))
        assert len(data.mission_items) == len(_plan(autopilot).items)
        _assert_mavsdk_imports(mavsdk_importers, _plan(autopilot), path.read_text())


def test_mavsdk_imports_do_jump_targets_verbatim_for_ardupilot(mavsdk_importers):
    m = Mission.assemble(WPS[:2] + [MissionItem.cmd(M.MAV_CMD_DO_JUMP, 2, 3)], home=HOME)
    _assert_mavsdk_imports(mavsdk_importers, m, format_plan(m))


@settings(max_examples=30, deadline=None)
@given(missions())
def test_every_written_plan_imports_in_mavsdk_with_the_same_items(mavsdk_importers, mission):
    _assert_mavsdk_imports(mavsdk_importers, mission, format_plan(mission))


VALID = ["ArduPilotSITL-ArduCopter.plan", "example-mission.plan", "qgroundcontrol_sample.plan",
         "qgroundcontrol_sample_with_digicam_control.plan", "qgroundcontrol_sample_with_survey.plan"]
INVALID = {"qgroundcontrol_sample_without_mission.plan": 'no "mission" section',
           "qgroundcontrol_sample_wrong_overall_version.plan": "plan version 42 is not supported"}


@shared_data.needs_shared(SHARED)
@pytest.mark.parametrize("name", VALID)
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_reads_real_plans_as_mavsdk_does(mavsdk_importers, name, autopilot):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MissionFormatWarning)
        m = read_plan(SHARED / name, autopilot=autopilot)
    _assert_mavsdk_imports(mavsdk_importers, m, (SHARED / name).read_text())
    text = format_plan(m)
    assert parse_plan(text) == m and format_plan(parse_plan(text)) == text


@shared_data.needs_shared(SHARED)
@pytest.mark.parametrize("name", sorted(INVALID))
def test_rejects_the_invalid_real_plans_like_mavsdk(mavsdk_importers, name):
    from mavsdk.plugins.mission_raw import MissionRawError

    with pytest.raises(MissionFormatError, match=INVALID[name]) as info:
        read_plan(SHARED / name)
    assert name in str(info.value)
    with pytest.raises(MissionRawError):
        mavsdk_importers["ardupilot"].import_qgroundcontrol_mission(str(SHARED / name))


def test_home_item_params_and_current_are_not_stored():
    m = _plan()
    odd = Mission((replace(m.items[0], param1=3.0),) + m.items[1:], fence=m.fence, rally=m.rally)
    assert parse_plan(format_plan(odd)) == m
