"""Sorties end to end: a 6 km site planned into several sorties, each within endurance and passing the review.

The checks read the written files with their own parsing and geometry (tab-split
.waypoints, pyproj geodesics, the template's TOML): never the planner's numbers.
"""

from __future__ import annotations

import contextlib
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav
from pyproj import Geod

from gcs.cli import main
from gcs.scenario import dumps_geojson, paper_scenario
from sitl_mock.testing import fleet

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
GEOD = Geod(ellps="WGS84")
SIX_KM = ["--cell", "40", "--planner", "exact", "--quiet"]   # the default --max-hps plans it


def _usable_s(template: str = "coverage-hover", endurance_s: float | None = None) -> float:
    t = tomllib.loads((ROOT / "mission_templates" / f"{template}.toml").read_text())
    return (endurance_s if endurance_s is not None else t["endurance_s"]) * (1.0 - t["reserve_fraction"])


def _items(path: Path) -> list[list[float]]:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("QGC WPL 110")
    return [[float(x) for x in ln.split("\t")] for ln in lines[1:] if ln.strip()]


def _flight(path: Path, launch: dict) -> tuple[float, list[tuple[float, float]]]:
    """(flight time s, loiter lat/lon) of one .waypoints file, flown from its launch spot (own geometry): each
    leg at the DO_CHANGE_SPEED in force (the first one before any), plus the dwell and NAV_DELAY holds."""
    lat, lon, alt = launch["lat"], launch["lon"], 0.0
    rows = _items(path)[1:]                        # row 0 is home
    speeds = [it[5] for it in rows if int(it[3]) == mav.MAV_CMD_DO_CHANGE_SPEED]
    assert speeds and min(speeds) > 0
    flown, dwell, speed, loiters = 0.0, 0.0, speeds[0], []

    def go(la, lo, al):
        nonlocal lat, lon, alt, flown
        h = GEOD.inv(lon, lat, lo, la)[2]
        flown += float(np.hypot(h, al - alt)) / speed
        lat, lon, alt = la, lo, al

    for it in rows:
        cmd, p1, p2, la, lo, al = int(it[3]), it[4], it[5], it[8], it[9], it[10]
        if cmd == mav.MAV_CMD_DO_CHANGE_SPEED:
            speed = p2
        elif cmd == mav.MAV_CMD_NAV_DELAY:
            dwell += p1
        elif cmd == mav.MAV_CMD_NAV_TAKEOFF:
            go(lat, lon, al)
        elif cmd in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME):
            go(la, lo, al)
            if cmd == mav.MAV_CMD_NAV_LOITER_TIME:
                dwell += p1
                loiters.append((la, lo))
        elif cmd == mav.MAV_CMD_NAV_LAND:
            go(la, lo, alt)
            go(la, lo, 0.0)
    return flown + dwell, loiters


@pytest.fixture(scope="module")
def six_km(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("six_km")
    site = d / "site.geojson"
    site.write_text(dumps_geojson(paper_scenario(users=80, seed=3, side_m=6000.0, buildings=120)))
    assert main(["plan", "--area", str(site), "--out", str(d / "plan"), *SIX_KM]) == 0
    return d / "plan"


def test_a_6_km_site_plans_into_several_sorties_each_within_endurance(six_km):
    man = json.loads((six_km / "manifest.json").read_text())
    n = len(man["sorties"])
    assert n >= 2 and man["sortie_split"]["sorties"] == n
    usable = _usable_s()
    sysids = [u["sysid"] for u in man["uavs"]]
    launch = {u["sysid"]: u["launch"] for u in man["uavs"]}
    assert all("file" not in u for u in man["uavs"])          # tools that do not know sorties refuse
    assert not any((six_km / f"uav{s}.waypoints").exists() for s in sysids)
    for k in range(1, n + 1):
        for s in sysids:
            assert (six_km / f"uav{s}_s{k}.waypoints").is_file() and (six_km / f"uav{s}_s{k}.plan").is_file()
            t, _ = _flight(six_km / f"uav{s}_s{k}.waypoints", launch[s])
            assert t <= usable, f"sortie {k} uav{s}: {t:.0f} s > {usable:.0f} s"


def test_the_sorties_together_hover_at_every_hp_exactly_once(six_km):
    man = json.loads((six_km / "manifest.json").read_text())
    head = next(u for u in man["uavs"] if u["role"] == "head")
    seen = []
    for k in range(1, len(man["sorties"]) + 1):
        seen += _flight(six_km / f"uav{head['sysid']}_s{k}.waypoints", head["launch"])[1]
    hps = [(h["lat"], h["lon"]) for h in man["hovering_points"]]
    assert len(seen) == len(hps)
    for la, lo in hps:                       # each HP matched by exactly one loiter, within 1 m
        d = [GEOD.inv(lo, la, b, a)[2] for a, b in seen]
        assert sum(x < 1.0 for x in d) == 1


def test_each_sortie_passes_the_review(six_km, capsys):
    man = json.loads((six_km / "manifest.json").read_text())
    for k in range(1, len(man["sorties"]) + 1):
        assert main(["review", str(six_km), "--sortie", str(k), "--no-html"]) == 0
        out = capsys.readouterr().out
        assert f"13 of 13 checks passed (sortie {k} of {len(man['sorties'])})" in out
    assert main(["review", str(six_km), "--no-html"]) == 0                  # every sortie in turn
    assert capsys.readouterr().out.count("13 of 13 checks passed") == len(man["sorties"])
    assert main(["review", str(six_km), "--sortie", str(len(man["sorties"]) + 1), "--no-html"]) == 2


@pytest.fixture(scope="module")
def paper_sorties(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("paper_sorties") / "plan"
    # 720 s: with the climb at the autopilot's real rate and the synchronised start (gcs/mission/timing.py)
    # HP 3 alone takes 8.0 min out and back, more than 600 s less the reserve
    assert main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet", "--endurance-s", "720",
                 "--speed", "12", "--dwell-s", "40"]) == 0
    return out


def test_speed_dwell_and_endurance_flags_override_the_template(paper_sorties):
    man = json.loads((paper_sorties / "manifest.json").read_text())
    assert man["mission"]["cruise_speed_m_s"] == 12 and man["mission"]["dwell_s"] == 40
    assert man["mission"]["endurance_s"] == 720
    assert man["sortie_split"]["method"] == "exact" and len(man["sorties"]) >= 2
    rows = _items(paper_sorties / "uav1_s1.waypoints")
    assert any(int(r[3]) == mav.MAV_CMD_DO_CHANGE_SPEED and r[5] == 12 for r in rows)
    assert all(r[4] == 40 for r in rows if int(r[3]) == mav.MAV_CMD_NAV_LOITER_TIME)
    usable = _usable_s(endurance_s=720)
    for k in range(1, len(man["sorties"]) + 1):
        for u in man["uavs"]:
            t, _ = _flight(paper_sorties / f"uav{u['sysid']}_s{k}.waypoints", u["launch"])
            assert t <= usable


@pytest.mark.parametrize("flag, value, key", [("--speed", "0", "cruise_speed_m_s"), ("--dwell-s", "-1", "dwell_s"),
                                              ("--endurance-s", "nan", "endurance_s")])
def test_a_bad_template_override_is_refused_naming_its_flag(tmp_path, capsys, flag, value, key):
    assert main(["plan", "--area", str(PAPER), "--out", str(tmp_path / "p"), "--quiet", flag, value]) == 2
    err = capsys.readouterr().err.strip()
    assert flag in err and key in err and "\n" not in err and not (tmp_path / "p").exists()


def test_upload_and_fly_take_one_sortie_at_a_time(paper_sorties, capsys):
    man = json.loads((paper_sorties / "manifest.json").read_text())
    assert main(["upload", str(paper_sorties), "--connect", "tcp:127.0.0.1:9", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "split into" in err and "give --sortie K" in err
    with contextlib.ExitStack() as stack:
        urls = []
        for u in man["uavs"]:
            f = stack.enter_context(fleet(1, sysid_base=u["sysid"], speedup=200.0,
                                          home=(u["launch"]["lat"], u["launch"]["lon"], 0.0)))
            urls += ["--connect", f.urls[0]]
        k = len(man["sorties"])
        assert main(["upload", str(paper_sorties), "--sortie", str(k), "--quiet"] + urls) == 0
        assert main(["fly", str(paper_sorties), "--sortie", str(k), "--timeout-s", "60", "--quiet"] + urls) == 0
    out = capsys.readouterr().out
    assert out.count("ok: verified") == len(man["uavs"])
    hps = len(man["sorties"][k - 1]["hovering_points"])
    for u in man["uavs"]:
        s = u["sysid"]
        assert all(f"sysid {s}: HP {h} reached" in out for h in range(1, hps + 1)) and f"sysid {s}: landed" in out
