"""RTL ends a mission only where every UAV's straight line home is clear at its own level."""

import json
import math

import numpy as np
import pytest

from gcs.cli import main
from gcs.commands._vehicles import read_plan_uavs
from gcs.mission.waypoints import read_waypoints
from gcs.review import review_plan
from pymavlink.dialects.v20 import ardupilotmega as mav
from sitl_mock.fleet import Fleet, FleetConfig, plan_spots
from sitl_mock.params import ARDUCOPTER_PARAMS
from sitl_mock.storage import MISSION
from sitl_mock.testing import FAST_TIMING, fly_in_sim
from sitl_mock.vehicle import VehicleConfig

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


@pytest.fixture(scope="module")
def kawasaki_rtl(tmp_path_factory, rtl_template):
    # band 40–110 m: the five levels 12 m apart (levels 108 … 60 m) keep every straight line home clear
    return _plan(tmp_path_factory.mktemp("rtl"), rtl_template, "--area", "examples/kawasaki_site.geojson",
                 "--alt-min", "40", "--alt-max", "110", "--cell", "10")


def test_clear_straight_lines_home_end_every_mission_with_rtl(kawasaki_rtl):
    out, man = kawasaki_rtl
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


def test_the_manifest_records_the_climb_and_descent_rates_the_timing_assumed(kawasaki_rtl):
    out, man = kawasaki_rtl
    up, down = man["mission"]["climb_rate_m_s"], man["mission"]["descent_rate_m_s"]
    # every UAV climbs straight to its level, then holds (NAV_DELAY) until one common moment: a UAV d metres
    # lower holds d / climb rate longer than the head
    first = {}
    for uav in man["uavs"]:
        items = read_waypoints(out / uav["file"]).items
        hold = next(it for it in items if it.command == mav.MAV_CMD_NAV_DELAY)
        first[uav["sysid"]] = (items[hold.seq - 1].z, hold.param1)
    (z0, h0), *rest = first.values()
    assert rest and all(abs((h - h0) * up - (z0 - z)) < 0.3 for z, h in rest)
    assert (up * 100, down * 100) == (ARDUCOPTER_PARAMS["WPNAV_SPEED_UP"][1], ARDUCOPTER_PARAMS["WPNAV_SPEED_DN"][1])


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


def _return_level(mission) -> float:
    """Altitude of the last nav point with a position before the mission's final RTL (m above home)."""
    assert mission.items[-1].command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
    return [it.z for it in mission.items[:-1] if (it.x or it.y) and it.command in
            (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME)][-1]


def _way_home(missions, rtl_alt_m):
    """Fly the missions on the mock's kinematics; (least distance between two UAVs from the first RTL on (m),
    each UAV's (lowest, highest) altitude from its own RTL on, before its descent)."""
    reached = []
    t, pos = fly_in_sim(missions, "ardupilot", rtl_alt_m=rtl_alt_m, reached=reached)
    start = [min(tt for k, seq, tt in reached if k == u and seq == len(m.items) - 2) for u, m in enumerate(missions)]
    lat0, lon0 = pos[0, 0, 0], pos[0, 0, 1]
    k = math.pi / 180 * 6378137.0
    xyz = np.stack([(pos[:, :, 1] - lon0) * k * math.cos(math.radians(lat0)), (pos[:, :, 0] - lat0) * k,
                    pos[:, :, 2]], axis=-1)
    k0 = int(np.searchsorted(t, min(start)))
    least = min(float(np.linalg.norm(xyz[a, k0:] - xyz[b, k0:], axis=1).min())
                for a in range(len(missions)) for b in range(a))
    bands = []
    for u, t_u in enumerate(start):
        z = pos[u, int(np.searchsorted(t, t_u)):, 2]
        top = int(np.nonzero(z >= z.max() - 0.5)[0][-1]) + 1          # until the descent starts
        bands.append((float(z[:top].min()), float(z[:top].max())))
    return least, bands


def test_upload_sets_rtl_alt_per_vehicle_to_its_level_so_the_way_home_keeps_the_stacking(kawasaki_rtl, capsys):
    out, man = kawasaki_rtl
    _, uavs = read_plan_uavs(out)
    levels = {u.sysid: _return_level(u.mission) for u in uavs}
    want = {s: math.floor(z * 100 + 1e-6) for s, z in levels.items()}
    sep = man["limits"]["min_separation_m"]
    cfg = FleetConfig(vehicles=len(uavs), base_port=0, spots=plan_spots(out)[1],
                      vehicle=VehicleConfig(timing=FAST_TIMING))
    with Fleet(cfg) as f:
        urls = [a for url in f.urls for a in ("--connect", url)]
        assert main(["upload", str(out), "--quiet"] + urls) == 1              # ArduCopter's RTL_ALT 1500 cm
        err = capsys.readouterr().err
        for s in levels:
            assert f"sysid {s}: RTL_ALT = 1500, needs {want[s]} (cm: its own return level" in err
        assert all(n == 1 for n in f.call(lambda: [len(v.items[MISSION]) for v in f.vehicles]))   # nothing sent
        assert main(["upload", str(out), "--quiet", "--set-params"] + urls) == 0
        held = f.call(lambda: {v.sysid: (v.params["RTL_ALT"], v.params.rtl_alt_m()) for v in f.vehicles})
    assert {s: h[0] for s, h in held.items()} == want
    assert len(set(want.values())) == len(want)                  # one level per UAV ...
    least, bands = _way_home([u.mission for u in uavs], [held[u.sysid][1] for u in uavs])
    for u, (lo, hi) in zip(uavs, bands):                          # ... each flown home at its own level
        assert levels[u.sysid] - 1.0 <= lo <= hi <= levels[u.sysid] + 1.0, (u.sysid, lo, hi)   # waypoint: ±0.5 m
    assert least >= sep
    # one RTL_ALT for all, above every level (under the fence): they all climb to it and meet on the way home
    common, bands = _way_home([u.mission for u in uavs], [max(levels.values()) + 7.0] * len(uavs))
    assert common < sep and len({round(hi) for _, hi in bands}) == 1
