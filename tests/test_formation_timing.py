"""Formation kept in time (issue 15, point 5): a plan with stacked levels flown on the mock's kinematics keeps
every tail within r_ij of the head at every sampled moment; without the timing pass it does not.

Distances are recomputed here from the written files, the mock's positions and pyproj's geodesic; r_ij from
the paper's free-space A2A link budget (eq. 5–8), not from the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pyproj import Geod

import gcs.flights
from gcs.cli import main
from gcs.commands._vehicles import read_plan_uavs
from gcs.mission.items import Home, MissionItem
from gcs.mission.templates import load_template
from gcs.mission.timing import RATES, synchronise, timeline, unsynchronised
from sitl_mock.dialect import mavlink2 as m
from sitl_mock.testing import fly_in_sim

#: eq. (5)–(8): free space, 2.4 GHz, 20 dBm, 0 dBi, P_0 = -60 dBm -> d = λ/(4π)·10^((P_t - P_0)/20)
R_IJ_M = 299792458.0 / 2.4e9 / (4 * math.pi) * 10 ** ((20 + 60) / 20)


def _head_tail_m(pos: np.ndarray) -> np.ndarray:
    """(K, T) 3D head–tail distances, only where one of the two is airborne (else 0)."""
    g = Geod(ellps="WGS84")
    head, out = pos[0], []
    for tail in pos[1:]:
        h = np.asarray(g.inv(head[:, 1], head[:, 0], tail[:, 1], tail[:, 0])[2])
        d = np.hypot(h, head[:, 2] - tail[:, 2])
        out.append(np.where((head[:, 2] > 0.5) | (tail[:, 2] > 0.5), d, 0.0))
    return np.array(out)


def _plan(tmp_path, autopilot):
    out = tmp_path / f"plan-{autopilot}"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--autopilot", autopilot,
                 "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_stacked_levels_keep_every_tail_within_r_ij_at_all_times_in_a_mock_flight(tmp_path, autopilot):
    d = _plan(tmp_path, autopilot)
    ap, uavs = read_plan_uavs(d)
    levels = {round(max(it.z for it in u.mission.items)) for u in uavs}
    assert len(levels) == len(uavs) > 1                                      # stacked levels
    times, pos = fly_in_sim([u.mission for u in uavs], ap)
    assert times[-1] < 7200 and np.all(pos[:, -1, 2] == 0.0)                 # every UAV landed
    dist = _head_tail_m(pos)
    assert dist.max() <= R_IJ_M, f"a tail is {dist.max():.1f} m from the head (r_ij {R_IJ_M:.1f} m)"


def test_without_the_timing_pass_the_lower_levels_run_ahead_and_break_c3(tmp_path, monkeypatch):
    monkeypatch.setattr(gcs.flights, "synchronise", unsynchronised)
    d = _plan(tmp_path, "px4")
    ap, uavs = read_plan_uavs(d)
    assert not any(it.command == m.MAV_CMD_NAV_DELAY for u in uavs for it in u.mission.items)
    _times, pos = fly_in_sim([u.mission for u in uavs], ap)
    assert _head_tail_m(pos).max() > 1.5 * R_IJ_M


def test_every_uav_leaves_its_climb_and_each_nav_point_together(tmp_path):
    d = _plan(tmp_path, "ardupilot")
    ap, uavs = read_plan_uavs(d)
    events: list = []
    times, pos = fly_in_sim([u.mission for u in uavs], ap, dt_s=0.2, reached=events)
    left = []
    for u in range(len(uavs)):
        moving = np.hypot(*(pos[u][:, :2] - pos[u][0, :2]).T) > 1e-5       # left the column above the spot
        left.append(times[np.argmax(moving)])
    assert max(left) - min(left) <= 1.0, left
    nav = (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME)
    leave = []          # per UAV: when it leaves each cruise nav point (its item, or a hold right after it)
    for u, uav in enumerate(uavs):
        seqs = [it.seq for it in uav.mission.items if it.command in nav]
        done = {seq: t for v, seq, t in events if v == u}
        bounds = seqs + [next(it.seq for it in uav.mission.items if it.command == m.MAV_CMD_NAV_LAND)]
        leave.append([max(t for s, t in done.items() if a <= s < b) for a, b in zip(bounds, bounds[1:])])
    assert len({len(x) for x in leave}) == 1 and len(leave[0]) > 8
    spread = np.ptp(np.array(leave), axis=0)       # the mock's 0.1 s steps add up to ~0.1 s a leg
    assert spread.max() <= 0.5 + 0.1 * len(spread), spread


def _wp(lat, lon, alt, cmd=m.MAV_CMD_NAV_WAYPOINT, p1=0.0):
    return MissionItem.nav(cmd, lat, lon, alt, p1)


def test_a_longer_tail_leg_slows_the_others_and_the_start_waits_for_the_highest():
    t = load_template("coverage-hover")
    lat0, lon0 = 35.0, 139.0
    dlat = 1000.0 / 111_195.0                                   # ~1 km north
    head = [_wp(lat0, lon0, 100.0, m.MAV_CMD_NAV_TAKEOFF), _wp(lat0 + 1e-4, lon0, 100.0),
            _wp(lat0 + dlat, lon0, 100.0, m.MAV_CMD_NAV_LOITER_TIME, 60.0),
            _wp(lat0, lon0, 100.0), _wp(lat0, lon0, 0.0, m.MAV_CMD_NAV_LAND)]
    tail = [_wp(lat0, lon0 + 1e-3, 50.0, m.MAV_CMD_NAV_TAKEOFF), _wp(lat0 + 1e-4, lon0 + 1e-3, 50.0),
            _wp(lat0 + 1.25 * dlat, lon0 + 1e-3, 50.0, m.MAV_CMD_NAV_LOITER_TIME, 60.0),
            _wp(lat0, lon0 + 1e-3, 50.0), _wp(lat0, lon0 + 1e-3, 0.0, m.MAV_CMD_NAV_LAND)]
    from gcs.mission.items import Mission
    missions = [Mission.assemble(b, autopilot="ardupilot", home=Home.from_deg(b[0].lat_deg, b[0].lon_deg))
                for b in (head, tail)]
    synced, timing = synchronise(missions, t, "ardupilot")
    up = RATES["ardupilot"].up_m_s
    assert timing.holds_s[0] == pytest.approx(timing.start_s - 100 / up, abs=0.1)
    assert timing.holds_s[1] == pytest.approx(timing.start_s - 50 / up, abs=0.1)
    # section 2 (slot -> HP): the tail flies 1.25 km at the cruise speed, the head 1 km slower
    assert timing.speeds_m_s[1][2] == pytest.approx(t.cruise_speed_m_s, abs=1e-3)
    assert timing.speeds_m_s[0][2] == pytest.approx(t.cruise_speed_m_s * 0.8, rel=0.02)
    arrive = [timeline(list(s.flight_items), t.cruise_speed_m_s, RATES["ardupilot"]) for s in synced]
    loiter = [next(i for i, it in enumerate(s.flight_items) if it.command == m.MAV_CMD_NAV_LOITER_TIME)
              for s in synced]
    assert arrive[0][loiter[0]] == pytest.approx(arrive[1][loiter[1]], abs=0.5)
