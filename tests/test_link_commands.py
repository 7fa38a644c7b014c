"""`gcs upload`, `gcs download` and `gcs fly` against sitl_mock vehicles."""

from __future__ import annotations

import json

from gcs.cli import main
from gcs.mission.waypoints import read_waypoints, write_waypoints
from sitl_mock.testing import fleet, sample_mission

QUICK = ["--quiet"]


def _plan_dir(tmp_path, sysids, n=6):
    uavs = []
    for i, s in enumerate(sysids):
        mission = sample_mission(n + i, home=(-35.363261, 149.165230 + 5e-5 * i, 584.0), spacing_deg=1e-4,
                                 alt_m=20.0, loiter_s=2.0)
        write_waypoints(mission, tmp_path / f"uav{s}.waypoints")
        uavs.append({"sysid": s, "role": "head" if i == 0 else "tail", "file": f"uav{s}.waypoints",
                     "plan_file": f"uav{s}.plan"})
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "gcs-plan/1", "mission": {"autopilot": "ardupilot"},
                                                        "uavs": uavs}))
    return tmp_path


def test_upload_verifies_every_vehicle_and_prints_a_table(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2, 3])
    with fleet(3) as f:
        args = ["upload", str(d)] + [a for u in f.urls for a in ("--connect", u)] + QUICK
        assert main(args) == 0
    out = capsys.readouterr().out
    assert out.count("ok: verified") == 3 and "sysid" in out.splitlines()[0]


def test_upload_exits_1_naming_the_vehicle_that_has_no_room(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=20)
    with fleet(2, max_items=22) as f:     # uav1 needs 24 items, uav2 25
        args = ["upload", str(d), "--connect", f.urls[0], "--map", f"2={f.urls[1]}"] + QUICK
        assert main(args) == 1
    err = capsys.readouterr().err
    assert "gcs: error: sysid 1:" in err and "gcs: error: sysid 2:" in err and "no room for 24" in err


def test_download_writes_the_mission_that_was_uploaded(tmp_path):
    d = _plan_dir(tmp_path, [4])
    out = tmp_path / "back.waypoints"
    with fleet(sysid_base=4) as f:
        assert main(["upload", str(d), "--connect", f.urls[0]] + QUICK) == 0
        assert main(["download", "--connect", f.urls[0], "--sysid", "4", "--out", str(out)] + QUICK) == 0
    sent, back = read_waypoints(d / "uav4.waypoints"), read_waypoints(out)
    assert [it.command for it in back.items] == [it.command for it in sent.items]
    assert [(it.x, it.y) for it in back.items[1:]] == [(it.x, it.y) for it in sent.items[1:]]


def test_fly_reports_each_hp_and_every_landing(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with fleet(2, speedup=80.0) as f:
        urls = [a for u in f.urls for a in ("--connect", u)]
        assert main(["upload", str(d)] + urls + QUICK) == 0
        assert main(["fly", str(d), "--timeout-s", "20"] + urls + QUICK) == 0
    out = capsys.readouterr().out
    assert "sysid 1: HP 1 reached" in out and "sysid 2: HP 1 reached" in out
    assert "sysid 1: landed" in out and "sysid 2: landed" in out


def test_missing_vehicle_is_named_with_the_links_tried(tmp_path, capsys):
    d = _plan_dir(tmp_path, [9])
    with fleet() as f:
        cfg = tmp_path / "link.toml"
        cfg.write_text("[link]\nheartbeat_timeout_s = 0.5\n")
        assert main(["upload", str(d), "--connect", f.urls[0], "--config", str(cfg)] + QUICK) == 1
    assert "sysid 9: no HEARTBEAT within 0.5 s on " + f.urls[0] in capsys.readouterr().err
