"""RTL ends a mission only where every UAV's straight line home is clear at its own level."""

import json

import pytest

from gcs.cli import main
from gcs.mission.waypoints import read_waypoints
from gcs.review import review_plan
from pymavlink.dialects.v20 import ardupilotmega as mav

RTL_TEMPLATE = 'description = "hover, then RTL"\nreturn_mode = "rtl"\nendurance_s = 2400.0\n'


@pytest.fixture(scope="module")
def rtl_template(tmp_path_factory):
    p = tmp_path_factory.mktemp("tpl") / "hover-rtl.toml"
    p.write_text(RTL_TEMPLATE)
    return str(p)


def _plan(tmp_path, template, *extra):
    out = tmp_path / "plan"
    assert main(["plan", "--quiet", "--template", template, "--out", str(out), *extra]) == 0
    return out, json.loads((out / "manifest.json").read_text())


def test_clear_straight_lines_home_end_every_mission_with_rtl(tmp_path, rtl_template):
    # band 40–110 m: the five levels 12 m apart (levels 108 … 60 m) keep every straight line home clear
    out, man = _plan(tmp_path, rtl_template, "--area", "examples/kawasaki_site.geojson",
                     "--alt-min", "40", "--alt-max", "110", "--cell", "10")
    assert man["mission"]["return"] == "rtl"
    for uav in man["uavs"]:
        timing = (mav.MAV_CMD_NAV_DELAY, mav.MAV_CMD_DO_CHANGE_SPEED)       # the formation timing's holds, speeds
        items = [it for it in read_waypoints(out / uav["file"]).items if it.command not in timing]
        assert items[-1].command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
        assert items[-3].command == mav.MAV_CMD_NAV_LOITER_TIME          # the last HP's hover station,
        assert items[-2].command == mav.MAV_CMD_NAV_WAYPOINT             # back in the cruise slot, then home
        assert not any(it.command == mav.MAV_CMD_NAV_LAND for it in items)
    review = review_plan(out)
    assert review.passed, [c for c in review.checks if not c.passed]


def test_a_blocked_line_home_falls_back_to_the_planned_return_and_says_so(tmp_path, rtl_template):
    # the paper site with K-means HPs: a building stands on a tail's straight line home
    out, man = _plan(tmp_path, rtl_template, "--area", "examples/paper_site.geojson", "--hp-method", "kmeans")
    assert man["mission"]["return"] == "planned"
    assert "RTL not used" in man["mission"]["return_note"] and "blocked" in man["mission"]["return_note"]
    for uav in man["uavs"]:
        assert read_waypoints(out / uav["file"]).items[-1].command == mav.MAV_CMD_NAV_LAND


def test_an_rtl_altitude_above_the_lowest_level_is_refused(tmp_path, capsys):
    p = tmp_path / "high-rtl.toml"
    p.write_text(RTL_TEMPLATE + "rtl_alt_m = 170.0\n")
    assert main(["plan", "--quiet", "--template", str(p), "--area", "examples/paper_site.geojson",
                 "--out", str(tmp_path / "plan")]) == 1
    err = capsys.readouterr().err
    assert "rtl_alt_m = 170 m is above the lowest cruise level" in err
    assert not (tmp_path / "plan").exists()
