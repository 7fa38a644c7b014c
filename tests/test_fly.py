"""`gcs fly` against the faithful ArduCopter mock: streams asked for, warm-up waited out, each vehicle armed and
started promptly (GUIDED -> arm -> AUTO -> MISSION_START), followed to landing, a summary table; failures named."""

from __future__ import annotations

import contextlib
import re
import threading
import time

from gcs.cli import main
from sitl_mock.testing import fleet
from test_link_commands import FORCE, QUICK, _plan_dir

SPEEDUP = 10.0      # the default 38 s warm-up takes 3.8 s; DISARM_DELAY (10 s) is 1 s of wall time


def _fleets(stack, sysids, per_sysid=None, **kw):
    """One mock per sysid, standing where _plan_dir's missions start; options in kw, per sysid in per_sysid."""
    fs = {}
    for i, s in enumerate(sysids):
        opts = {"speedup": SPEEDUP, **kw, **(per_sysid or {}).get(s, {})}
        fs[s] = stack.enter_context(fleet(1, sysid_base=s, home=(-35.363261, 149.165230 + 5e-5 * i, 584.0), **opts))
    return fs


def _urls(fs):
    return [a for f in fs.values() for a in ("--connect", f.urls[0])]


def _events(f):
    v = f.vehicles[0]
    return f.call(lambda: list(v.events))


def test_fly_waits_for_the_warm_up_starts_each_vehicle_promptly_and_ends_with_a_summary(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2])
        assert main(["upload", str(d)] + _urls(fs) + QUICK + FORCE) == 0
        assert main(["fly", str(d), "--timeout-s", "60", "--ready-timeout-s", "60"] + _urls(fs)) == 0
        events = {s: _events(f) for s, f in fs.items()}
        asked = {s: f.call(lambda v=f.vehicles[0]: list(v.stream_requests)) for s, f in fs.items()}
    out = capsys.readouterr().out
    for s in (1, 2):
        assert re.search(rf"sysid {s}: waiting: .*(Need Position Estimate|EKF: no position)", out)
        assert f"sysid {s}: HP 1 reached" in out and f"sysid {s}: landed" in out
        kinds = [e for _, e in events[s]]
        assert kinds == ["armed", "mission start", "disarmed: Disarming motors"]   # no auto-disarm before take-off
        (t_arm, _), (t_start, _) = events[s][:2]
        assert t_arm >= 38.0                                 # not before the warm-up was over
        assert t_start - t_arm < 5.0                         # well inside DISARM_DELAY (simulated seconds)
        assert any("GLOBAL_POSITION_INT" in names for names in asked[s])      # it asked for telemetry
    table = out[out.rindex("sysid  role"):].splitlines()
    assert table[0].split() == ["sysid", "role", "HPs", "flight", "max", "alt", "result"]
    for line, s in zip(table[1:3], (1, 2)):
        cols = line.split()
        assert cols[0] == str(s) and cols[2] == "1/1" and cols[-1] == "landed"
        assert 19.5 <= float(cols[5]) <= 22.5                 # highest altitude: the mission's 20-21.75 m


def test_a_vehicle_that_never_gets_ready_is_named_and_nothing_is_armed(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2], {2: {"warmup_s": 1e6}})
        assert main(["upload", str(d)] + _urls(fs) + QUICK + FORCE) == 0
        assert main(["fly", str(d), "--ready-timeout-s", "6"] + _urls(fs) + QUICK) == 1
        events = [_events(f) for f in fs.values()]
    err = capsys.readouterr().err
    assert "not ready after 6 s" in err and "sysid 2: " in err and "Need Position Estimate" in err
    assert "sysid 1: " not in err.split("not ready")[1] and "nothing was armed" in err
    assert events == [[], []]


def test_a_vehicle_that_disarms_in_flight_is_reported_and_fly_exits_1(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with contextlib.ExitStack() as stack:
        fs = _fleets(stack, [1, 2])
        assert main(["upload", str(d)] + _urls(fs) + QUICK + FORCE) == 0
        v2 = fs[2].vehicles[0]
        done = threading.Event()

        def motor_stop():                       # stop vehicle 2's motors once it has climbed 5 m
            while not done.is_set():
                if fs[2].call(lambda: v2.pose.alt_m) > 5.0:
                    fs[2].call(v2.disarm, "Emergency stop")
                    return
                time.sleep(0.05)
        t = threading.Thread(target=motor_stop, daemon=True)
        t.start()
        try:
            assert main(["fly", str(d), "--timeout-s", "60"] + _urls(fs) + QUICK) == 1
        finally:
            done.set()
            t.join(5)
    cap = capsys.readouterr()
    assert "sysid 1: landed" in cap.out and "sysid 2: DISARMED before completing its mission" in cap.out
    assert re.search(r"gcs: error: sysid 2: disarmed in the air at \d+\.\d m", cap.err)
    assert "sysid 1:" not in cap.err


def test_fly_watches_head_tail_distances_and_reports_a_breach_of_c3(tmp_path, capsys):
    """Head (sysid 1) and a near tail (2) fly side by side 4.6 m apart; tail 3 flies the same track ~146 m east,
    beyond r_ij = 99.4 m: only tail 3 is reported, with its distance (checked here with pyproj)."""
    from pyproj import Geod
    from gcs.mission.waypoints import write_waypoints
    from sitl_mock.testing import sample_mission
    import json
    lat, lon = -35.363261, 149.165230
    homes = {1: (lat, lon, 584.0), 2: (lat, lon + 5e-5, 584.0), 3: (lat, lon + 1.6e-3, 584.0)}
    uavs = []
    for s, home in homes.items():
        write_waypoints(sample_mission(3, home=home, spacing_deg=1e-4, alt_m=20.0, loiter_s=2.0),
                        tmp_path / f"uav{s}.waypoints")
        uavs.append({"sysid": s, "role": "head" if s == 1 else "tail", "file": f"uav{s}.waypoints"})
    (tmp_path / "manifest.json").write_text(json.dumps({"mission": {"autopilot": "ardupilot"}, "uavs": uavs,
                                                        "limits": {"a2a_range_m": 99.403}}))
    with contextlib.ExitStack() as stack:
        fs = {s: stack.enter_context(fleet(1, sysid_base=s, home=h, speedup=SPEEDUP, warmup_s=0.0))
              for s, h in homes.items()}
        assert main(["upload", str(tmp_path)] + _urls(fs) + QUICK + FORCE) == 0
        assert main(["fly", str(tmp_path), "--timeout-s", "60"] + _urls(fs) + QUICK) == 0
    out = capsys.readouterr().out
    apart = Geod(ellps="WGS84").inv(lon, lat, lon + 1.6e-3, lat)[2]
    breach = re.search(r"C3 breach: sysid 3 is (\d+\.\d) m from the head \(sysid 1\), beyond r_ij = 99\.4 m", out)
    assert breach and abs(float(breach.group(1)) - apart) < 30.0, out
    assert "C3 breach: sysid 2" not in out
    far = {int(s): float(d) for s, d in re.findall(r"C3 sysid (\d): farthest (\d+\.\d) m from the head", out)}
    # 4.6 m and 146 m apart, give or take the staggered start and positions sampled 2.5 simulated s apart
    assert far[2] < 30.0 and abs(far[3] - apart) < 30.0
    share = float(re.search(r"C3 sysid 3: .* beyond it [\d.]+ s = (\d+) %", out).group(1))
    assert share == 100
