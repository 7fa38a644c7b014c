"""gcs against the PX4-faithful mock: upload verified through PX4's frame conversions and field rewrites,
strictly sequential read-back (robust to reordering), every download ACKed, home from HOME_POSITION."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from gcs.cli import main
from gcs.config import LinkConfig
from gcs.link import connect, download_mission, upload_mission, verify_mission
from gcs.mission.items import MissionItem
from gcs.mission.waypoints import read_waypoints
from sitl_mock import FaultConfig, Timing
from sitl_mock.dialect import mavlink2 as m
from sitl_mock.params import PX4_PARAMS
from sitl_mock.testing import FAST_TIMING, fleet, sample_mission

CFG = LinkConfig(timeout_s=0.25, min_timeout_s=0.02, max_retries=8, final_ack_retries=2,
                 heartbeat_timeout_s=3.0, boot_wait_s=5.0)
QUICK = ["--quiet"]


@pytest.fixture(scope="module")
def px4_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("px4plan") / "plan"
    assert main(["plan", "--area", "examples/paper_site.geojson", "--autopilot", "px4", "--out", str(out)]) == 0
    return out


def test_gcs_upload_verifies_a_px4_plan_and_lists_px4s_conversions(px4_plan, capsys):
    man = json.loads((px4_plan / "manifest.json").read_text())
    up = PX4_PARAMS["MPC_Z_V_AUTO_UP"][1]                        # PX4's default climb rate
    with fleet(5, autopilot="px4", params={"MPC_Z_V_AUTO_UP": up - 1.0}) as f:
        args = ["upload", str(px4_plan)] + [a for u in f.urls for a in ("--connect", u)]
        assert main(args) == 1                                   # the plan's timing climbs at PX4's rate
        err = capsys.readouterr().err
        assert all(f"sysid {s}: MPC_Z_V_AUTO_UP = {up - 1:g}, needs {up:g} (the plan's timing assumes {up:g} m/s)"
                   in err for s in range(1, 6))
        assert main(args + ["--set-params"]) == 0
        held = [f.vehicle(s).items[0] for s in range(1, 6)]
        params = {s: f.call(lambda v=f.vehicle(s): {k: v.params[k] for k in ("MPC_Z_V_AUTO_UP", "GF_MAX_VER_DIST",
                                                                              "GF_ACTION")}) for s in range(1, 6)}
    out = capsys.readouterr().out
    assert man["mission"]["climb_rate_m_s"] == up
    for u in man["uavs"]:            # the fence's ceiling set with the fence; Hold on a breach (PX4's default)
        assert params[u["sysid"]] == {"MPC_Z_V_AUTO_UP": up, "GF_MAX_VER_DIST": u["fence"]["ceiling_m"],
                                      "GF_ACTION": PX4_PARAMS["GF_ACTION"][1]}
    assert out.count("set GF_MAX_VER_DIST 0 -> ") == 5
    assert out.count("ok: verified") == 5, out
    assert "kept as px4 stores them: NAV_TAKEOFF frame" in out and "PX4: returned in its *_INT form" in out
    assert all(len(items) > 0 and items[0].command == m.MAV_CMD_NAV_TAKEOFF for items in held)


def test_px4_field_rewrites_are_accepted_and_reported_others_are_not():
    base = sample_mission(3, autopilot="px4")
    items = list(base.items)
    items[0] = dataclasses.replace(items[0], param1=15.0)                               # TAKEOFF pitch
    items[1] = dataclasses.replace(items[1], param3=5.0)                                # WAYPOINT pass radius
    items[4] = dataclasses.replace(items[4], param4=math.nan)                           # LOITER_TIME
    items.insert(1, MissionItem.cmd(m.MAV_CMD_DO_CHANGE_SPEED, 1, 7.5, -1, 1))          # param4 -> 0
    items.append(MissionItem.cmd(m.MAV_CMD_NAV_RETURN_TO_LAUNCH))                       # frame 2: accepted
    items = [dataclasses.replace(it, seq=i) for i, it in enumerate(items)]
    with fleet(autopilot="px4") as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, items)
        back = download_mission(link, 1)
    report = verify_mission(items, back, "px4")
    assert report.ok, report.summary()
    got = {(d.command, d.field) for d in report.rewrites if d.field != "frame"}
    assert got == {("NAV_TAKEOFF", "param1"), ("NAV_WAYPOINT", "param3"), ("NAV_LOITER_TIME", "param4"),
                   ("DO_CHANGE_SPEED", "param4")}
    assert not verify_mission(items, back, "ardupilot").ok          # the same read-back is no ArduPilot's
    wrong = [dataclasses.replace(back[2], param2=back[2].param2 + 1) if i == 2 else b for i, b in enumerate(back)]
    assert not verify_mission(items, wrong, "px4").ok


def test_read_back_is_sequential_so_loss_duplicates_and_reordering_do_not_defeat_a_px4_download():
    mission = sample_mission(60, autopilot="px4")
    faults = FaultConfig(loss=0.05, duplicate=0.3, reorder=0.05, seed=3)
    patient = dataclasses.replace(CFG, max_retries=40)         # a loaded machine: room for many resends
    with fleet(autopilot="px4", faults=faults) as f, connect(f.urls[0], config=patient) as link:
        upload_mission(link, 1, mission.items)
        for _ in range(3):
            back = download_mission(link, 1)
            assert verify_mission(mission.items, back, "px4").ok


def test_every_download_is_acknowledged_so_px4_takes_an_upload_at_once():
    slow = dataclasses.replace(FAST_TIMING, busy_s=60.0)        # un-ACKed, it would stay busy for a minute
    mission = sample_mission(4, autopilot="px4")
    with fleet(autopilot="px4", timing=slow) as f, connect(f.urls[0], config=CFG) as link:
        assert download_mission(link, 1) == []
        upload_mission(link, 1, mission.items)
        assert len(download_mission(link, 1)) == len(mission.items)
        upload_mission(link, 1, mission.items[:2])


def test_download_takes_home_from_home_position(tmp_path):
    mission = sample_mission(5, autopilot="px4")
    out = tmp_path / "back.waypoints"
    with fleet(autopilot="px4", home_s=0.0) as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, mission.items)
        link.close()
        assert main(["download", "--connect", f.urls[0], "--sysid", "1", "--out", str(out)] + QUICK) == 0
        home = f.vehicle(1).cfg.home
    back = read_waypoints(out, autopilot="px4")
    assert (back.home.x, back.home.y) == (round(home[0] * 1e7), round(home[1] * 1e7))
    assert abs(back.home.alt_m - home[2]) < 0.01
    assert [it.command for it in back.items] == [it.command for it in mission.items]


def test_download_without_a_px4_home_says_so_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "back.waypoints"
    with fleet(autopilot="px4", home_s=math.inf) as f:
        assert main(["download", "--connect", f.urls[0], "--sysid", "1", "--out", str(out)] + QUICK) == 1
    err = capsys.readouterr().err
    assert "reports no home position (HOME_POSITION)" in err and "not written" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def _px4_plan_dir(tmp_path, sysids):
    import json
    from gcs.mission.waypoints import write_waypoints
    uavs = []
    for i, s in enumerate(sysids):
        mission = sample_mission(3 + i, home=(-35.363261, 149.165230 + 5e-5 * i, 584.0), spacing_deg=1e-4,
                                 alt_m=20.0, loiter_s=2.0, autopilot="px4")
        write_waypoints(mission, tmp_path / f"uav{s}.waypoints")
        uavs.append({"sysid": s, "role": "head" if i == 0 else "tail", "file": f"uav{s}.waypoints"})
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "gcs-plan/1", "mission": {"autopilot": "px4"},
                                                        "uavs": uavs}))
    return tmp_path


def test_fly_puts_px4_vehicles_in_auto_mission_arms_them_and_follows_them_to_landing(tmp_path, capsys):
    d = _px4_plan_dir(tmp_path, [1, 2])
    with fleet(2, autopilot="px4", speedup=40.0) as f:
        urls = [a for u in f.urls for a in ("--connect", u)]
        assert main(["upload", str(d), "--force"] + urls + QUICK) == 0
        assert main(["fly", str(d), "--timeout-s", "30"] + urls + QUICK) == 0
        modes = [f.vehicle(s).mode for s in (1, 2)]
        reached = [f.vehicle(s).reached_log for s in (1, 2)]
    out = capsys.readouterr().out
    assert "sysid 1: HP 1 reached" in out and "sysid 2: landed" in out and "sysid 1: landed" in out
    from sitl_mock import px4
    assert modes == [px4.AUTO_MISSION] * 2
    assert reached[0][0] == 0 and reached[0][-1] == len(read_waypoints(d / "uav1.waypoints", autopilot="px4").items) - 1


def _free_udp_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_one_udpin_link_sees_every_px4_vehicle_sending_to_the_gcs_port(tmp_path, capsys):
    from sitl_mock import Fleet, FleetConfig, VehicleConfig
    d = _px4_plan_dir(tmp_path, [1, 2, 3])
    port = _free_udp_port()
    cfg = FleetConfig(vehicles=3, base_port=0, gcs_udp_port=port,
                      vehicle=VehicleConfig(autopilot="px4", timing=FAST_TIMING))
    with Fleet(cfg) as f:
        assert set(f.urls) == {f"udpin:127.0.0.1:{port}"}
        assert main(["upload", str(d), "--force", "--connect", f.urls[0]]) == 0
        held = [len(f.vehicle(s).items[0]) for s in (1, 2, 3)]
    out = capsys.readouterr().out
    assert out.count("ok: verified") == 3 and held == [6, 7, 8]


def test_px4_start_sets_auto_mission_by_main_and_sub_mode_and_retries_an_early_arming_refusal():
    from gcs.link import command
    from gcs.link.autopilot import autopilot_for
    from sitl_mock import px4
    mission = sample_mission(2, autopilot="px4")
    with fleet(autopilot="px4", speedup=2.0) as f, connect(f.urls[0], config=CFG) as link:
        upload_mission(link, 1, mission.items)
        t0 = f.call(lambda: f.vehicle(1).sim_t)
        assert t0 < px4.ARM_READY_S                       # arming is still refused ("heading estimate not stable")
        autopilot_for("px4").start(link, 1, command)
        v = f.vehicle(1)
        state = f.call(lambda: (v.armed, v.mode, v.sim_t, v.flight is not None))
    assert state[0] and state[1] == px4.AUTO_MISSION and state[2] >= px4.ARM_READY_S and state[3]
