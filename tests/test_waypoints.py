"""QGC WPL 110 writer/reader: deterministic text, tolerant reading, pymavlink interop, real files."""

import math
import os
import tempfile
import warnings
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest

import shared_data
from hypothesis import given, settings, strategies as st
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as M

from gcs.errors import MissionFormatError
from strategies import items
from gcs.mission.items import Home, Mission, MissionItem, round_half_away, xy_scale
from gcs.mission.waypoints import (HEADER, MissionFormatWarning, format_waypoints, parse_waypoints, read_waypoints,
                                   write_waypoints)

FIXTURES = Path(__file__).parent / "fixtures" / "missions"
SHARED = shared_data.SHARED / "missions_waypoints"


@st.composite
def missions(draw):
    home = Home(draw(st.integers(-840_000_000, 840_000_000)), draw(st.integers(-1_800_000_000, 1_800_000_000)),
                draw(st.floats(-400, 5000, width=32)))
    return Mission.assemble(draw(st.lists(items(), max_size=12)), autopilot=draw(st.sampled_from(["ardupilot", "px4"])),
                            home=home)


def _pymavlink_matches(path, mission_items):
    """Load ``path`` with pymavlink's MAVWPLoader and compare every field with ``mission_items``."""
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission_items)
    for w, it in zip(loader.wpoints, mission_items):
        scale = xy_scale(it.frame)
        assert (w.seq, w.current, w.frame, w.command, w.autocontinue) == \
            (it.seq, it.current, it.frame, it.command, it.autocontinue)
        assert (round_half_away(w.x * scale), round_half_away(w.y * scale)) == (it.x, it.y)
        for k in range(1, 5):
            np.testing.assert_array_equal(np.float32(getattr(w, f"param{k}")), np.float32(getattr(it, f"param{k}")))
        np.testing.assert_array_equal(np.float32(w.z), np.float32(it.z))


HOME = Home.from_deg(-35.3632621, 149.1652375, 584.0)


def _small():
    return Mission.assemble([MissionItem.nav(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 20),
                             MissionItem.nav(M.MAV_CMD_NAV_WAYPOINT, -35.36213670, 149.1652367, 150.3),
                             MissionItem.cmd(M.MAV_CMD_DO_CHANGE_SPEED, 1, 12.5, -1),
                             MissionItem.nav(M.MAV_CMD_NAV_LOITER_TIME, -35.3621367, 149.1643998, 150, 30,
                                             param4=math.nan)], home=HOME)


def test_writer_produces_the_documented_text():
    assert format_waypoints(_small()) == (
        "QGC WPL 110\n"
        "0\t0\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.36326210\t149.16523750\t584.000000\t1\n"
        "1\t1\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t0.00000000\t0.00000000\t20.000000\t1\n"
        "2\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t-35.36213670\t149.16523670\t150.300000\t1\n"
        "3\t0\t2\t178\t1.000000\t12.500000\t-1.000000\t0.000000\t0.00000000\t0.00000000\t0.000000\t1\n"
        "4\t0\t3\t19\t30.000000\t0.000000\t0.000000\tNaN\t-35.36213670\t149.16439980\t150.000000\t1\n")


@pytest.mark.parametrize("x, text", [(-1, "-0.00000010"), (1_799_999_999, "179.99999990"), (0, "0.00000000"),
                                     (-900_000_000, "-90.00000000")])
def test_lat_lon_are_written_exactly_with_8_decimals(x, text):
    m = Mission.assemble([MissionItem(0, 3, 16, x=x, y=x)], home=HOME)
    assert format_waypoints(m).splitlines()[2].split("\t")[8:10] == [text, text]


def test_mission_frame_x_is_raw_and_local_frame_x_is_metres():
    m = Mission.assemble([MissionItem(0, M.MAV_FRAME_MISSION, 203, x=1), MissionItem(0, M.MAV_FRAME_LOCAL_NED, 16,
                                                                                      x=12345)], home=HOME)
    rows = format_waypoints(m).splitlines()
    assert rows[2].split("\t")[8] == "1.00000000" and rows[3].split("\t")[8] == "1.23450000"
    assert parse_waypoints(format_waypoints(m)) == m


@settings(max_examples=60, deadline=None)
@given(missions())
def test_write_read_write_is_byte_identical_and_items_equal(mission):
    text = format_waypoints(mission)
    back = parse_waypoints(text, autopilot=mission.autopilot)
    assert back.items == mission.items and back.home == mission.home
    assert format_waypoints(back) == text


@settings(max_examples=25, deadline=None)
@given(missions())
def test_every_written_file_loads_in_pymavlink_with_the_same_items(mission):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "uav1.waypoints"
        write_waypoints(mission, path)
        assert os.listdir(tmp) == ["uav1.waypoints"]              # no temporary left behind
        _pymavlink_matches(path, read_waypoints(path).items)
        assert read_waypoints(path, autopilot=mission.autopilot) == \
            Mission(mission.items, autopilot=mission.autopilot, home=mission.home)


def test_nan_param_survives_pymavlink(tmp_path):
    write_waypoints(_small(), tmp_path / "m.waypoints")
    loader = mavwp.MAVWPLoader()
    loader.load(str(tmp_path / "m.waypoints"))
    assert math.isnan(loader.wpoints[4].param4)


def test_reader_tolerates_bom_crlf_comments_spaces_and_odd_numbers():
    m = read_waypoints(FIXTURES / "quirks.waypoints")
    assert [it.seq for it in m.items] == list(range(8))
    assert [it.frame for it in m.items] == [0, 3, 3, 5, 10, 2, 0, 3]
    assert [it.command for it in m.items] == [16, 22, 16, 16, 16, 178, 19, 21]
    assert m.home == Home(525200000, 134050000, 34.5)
    assert m.items[1].param1 == 15.0 and m.items[1].z == 30.0
    assert (m.items[2].x, m.items[2].y) == (525210001, 134061234) and math.isnan(m.items[2].param4)
    assert (m.items[4].x, m.items[4].y, m.items[4].z) == (525220000, 134080000, 25.0)
    assert m.items[5].params == (1.0, 12.5, -1.0, 0.0)
    assert (m.items[6].x, m.items[6].y, m.items[6].autocontinue) == (-1, -1_799_999_999, 0)
    assert m.items[3].z == np.float32(40.25)
    assert parse_waypoints(format_waypoints(m)) == m


def test_seq_gaps_and_repeats_are_renumbered_with_one_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = read_waypoints(FIXTURES / "seq_gap.waypoints")
    assert [it.seq for it in m.items] == [0, 1, 2, 3, 4]
    assert [w.category for w in caught] == [MissionFormatWarning]
    assert "seq_gap.waypoints:4: seq 3 where 2 was expected" in str(caught[0].message)
    with pytest.raises(MissionFormatError, match="seq_gap.waypoints:4"):
        read_waypoints(FIXTURES / "seq_gap.waypoints", strict=True)


def test_mission_planner_home_with_command_0_becomes_nav_waypoint():
    m = read_waypoints(FIXTURES / "home_cmd0.waypoints")
    assert m.items[0].command == M.MAV_CMD_NAV_WAYPOINT and m.home == Home(356800000, 1397600000, 40.0)


def test_px4_reading_strips_the_home_row():
    m = read_waypoints(FIXTURES / "home_cmd0.waypoints", autopilot="px4")
    assert len(m.items) == 1 and m.items[0].seq == 0 and m.home.x == 356800000


@pytest.mark.parametrize("name, where", [
    ("bad_field_count.waypoints", r"bad_field_count\.waypoints:4: 11 fields"),
    ("bad_number.waypoints", r"bad_number\.waypoints:3: field x='ten'"),
    ("bad_header.waypoints", r"bad_header\.waypoints:1: .*QGC WPL 100.*re-save"),
    ("missing.waypoints", r"missing\.waypoints: cannot read")])
def test_errors_name_the_file_and_line(name, where):
    with pytest.raises(MissionFormatError, match=where):
        read_waypoints(FIXTURES / name)


def test_two_current_items_are_refused_with_the_file_name():
    text = f"{HEADER}\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t1\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n"
    with pytest.raises(MissionFormatError, match="m.txt: .*current"):
        parse_waypoints(text, "m.txt")


def test_failed_write_leaves_the_old_file_untouched(tmp_path):
    path = tmp_path / "uav1.waypoints"
    path.write_text("old")
    with pytest.raises(MissionFormatError, match="home"):
        write_waypoints(Mission.assemble([MissionItem(0, 3, 16)], autopilot="px4"), path)
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["uav1.waypoints"]


def _shared_files():
    return sorted(p for p in SHARED.rglob("*") if p.is_file()) if SHARED.is_dir() else []


@shared_data.needs_shared(SHARED)
def test_reads_every_real_waypoints_file_like_pymavlink():
    files = _shared_files()
    assert len(files) >= 23
    for path in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MissionFormatWarning)
            m = read_waypoints(path)
        assert m.items, path
        _pymavlink_matches(path, m.items)
        text = format_waypoints(m)
        assert format_waypoints(parse_waypoints(text)) == text
        assert parse_waypoints(text) == m
