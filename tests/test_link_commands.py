"""`gcs upload`, `gcs download` and `gcs fly` against sitl_mock vehicles."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.mission.waypoints import read_waypoints, write_waypoints
from sitl_mock.testing import fleet, sample_mission

QUICK = ["--quiet"]
FORCE = ["--force"]   # these hand-made plan dirs have no site: they test the link, not the review gate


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
        args = ["upload", str(d)] + [a for u in f.urls for a in ("--connect", u)] + QUICK + FORCE
        assert main(args) == 0
    out = capsys.readouterr().out
    assert out.count("ok: verified") == 3 and "sysid" in out.splitlines()[0]


def test_upload_exits_1_naming_the_vehicle_that_has_no_room(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=20)
    with fleet(2, max_items=22) as f:     # uav1 needs 24 items, uav2 25
        args = ["upload", str(d), "--connect", f.urls[0], "--map", f"2={f.urls[1]}"] + QUICK + FORCE
        assert main(args) == 1
    err = capsys.readouterr().err
    assert "gcs: error: sysid 1:" in err and "gcs: error: sysid 2:" in err and "no room for 24" in err


def test_download_writes_the_mission_that_was_uploaded(tmp_path):
    d = _plan_dir(tmp_path, [4])
    out = tmp_path / "back.waypoints"
    with fleet(sysid_base=4) as f:
        assert main(["upload", str(d), "--connect", f.urls[0]] + QUICK + FORCE) == 0
        assert main(["download", "--connect", f.urls[0], "--sysid", "4", "--out", str(out)] + QUICK) == 0
    sent, back = read_waypoints(d / "uav4.waypoints"), read_waypoints(out)
    assert [it.command for it in back.items] == [it.command for it in sent.items]
    assert [(it.x, it.y) for it in back.items[1:]] == [(it.x, it.y) for it in sent.items[1:]]


def test_fly_reports_each_hp_and_every_landing(tmp_path, capsys):
    d = _plan_dir(tmp_path, [1, 2], n=3)
    with fleet(2, speedup=80.0) as f:
        urls = [a for u in f.urls for a in ("--connect", u)]
        assert main(["upload", str(d)] + urls + QUICK + FORCE) == 0
        assert main(["fly", str(d), "--timeout-s", "20"] + urls + QUICK) == 0
    out = capsys.readouterr().out
    assert "sysid 1: HP 1 reached" in out and "sysid 2: HP 1 reached" in out
    assert "sysid 1: landed" in out and "sysid 2: landed" in out


def test_missing_vehicle_is_named_with_the_links_tried(tmp_path, capsys):
    d = _plan_dir(tmp_path, [9])
    with fleet() as f:
        cfg = tmp_path / "link.toml"
        cfg.write_text("[link]\nheartbeat_timeout_s = 0.5\n")
        assert main(["upload", str(d), "--connect", f.urls[0], "--config", str(cfg)] + QUICK + FORCE) == 1
    assert "sysid 9: no HEARTBEAT within 0.5 s on " + f.urls[0] in capsys.readouterr().err


@pytest.fixture(scope="module")
def paper_plan(tmp_path_factory):
    """`gcs plan` of the paper site, made once for the module (tests copy it before changing it)."""
    out = tmp_path_factory.mktemp("paper") / "plan"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--out", str(out)]) == 0
    return out


def _real_plan(tmp_path, paper_plan):
    return Path(shutil.copytree(paper_plan, tmp_path / "plan"))


def _fleet_on_launch_spots(stack, plan_dir, **kw):
    """One mock vehicle per UAV of the plan, standing on its launch spot (as the operator places them)."""
    man = json.loads((plan_dir / "manifest.json").read_text())
    urls = []
    for u in man["uavs"]:
        f = stack.enter_context(fleet(1, sysid_base=u["sysid"], home=(u["launch"]["lat"], u["launch"]["lon"], 0.0),
                                      **kw))
        urls += ["--connect", f.urls[0]]
    return urls


def test_a_planned_swarm_passes_review_uploads_verifies_and_flies_to_landing(tmp_path, paper_plan, capsys):
    d = _real_plan(tmp_path, paper_plan)
    with contextlib.ExitStack() as stack:
        urls = _fleet_on_launch_spots(stack, d, speedup=200.0)
        assert main(["upload", str(d)] + urls + QUICK) == 0            # no --force: the review passes
        assert main(["fly", str(d), "--timeout-s", "60"] + urls + QUICK) == 0
    out = capsys.readouterr().out
    assert out.count("ok: verified") == 5
    for s in range(1, 6):
        assert all(f"sysid {s}: HP {k} reached" in out for k in range(1, 5)) and f"sysid {s}: landed" in out


def test_a_vehicle_away_from_its_launch_spot_is_not_flown(tmp_path, paper_plan, capsys):
    d = _real_plan(tmp_path, paper_plan)
    with fleet(5, speedup=20.0) as f:        # all five stand in Canberra, far from the plan's spots
        urls = [a for u in f.urls for a in ("--connect", u)]
        assert main(["upload", str(d)] + urls + QUICK) == 0
        assert main(["fly", str(d), "--timeout-s", "5"] + urls + QUICK) == 1
    err = capsys.readouterr().err
    assert "sysid 1: stands" in err and "from its launch spot" in err and "place it there" in err


def test_a_plan_that_fails_its_review_is_not_uploaded_without_force(tmp_path, paper_plan, capsys):
    d = _real_plan(tmp_path, paper_plan)
    man = json.loads((d / "manifest.json").read_text())
    man["coverage"]["threshold"] = 0.999                                  # break C5 on purpose
    (d / "manifest.json").write_text(json.dumps(man))
    with fleet(5) as f:
        urls = [a for u in f.urls for a in ("--connect", u)]
        assert main(["upload", str(d)] + urls + QUICK) == 1
        err = capsys.readouterr().err
        assert "fails its review (coverage)" in err and "--force" in err
        back = tmp_path / "back.waypoints"
        assert main(["download", "--connect", f.urls[0], "--sysid", "1", "--out", str(back)] + QUICK) == 0
        assert len(read_waypoints(back).items) <= 1                      # nothing but home: nothing was sent
        assert main(["upload", str(d)] + urls + QUICK + FORCE) == 0
