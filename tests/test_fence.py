"""Geofences, rally points, the level margin and the launch-spot tolerance of a written plan (issue 12).

The acceptance tests recompute from the written files with their own geometry (json + pyproj +
shapely): each .plan's geoFence / rallyPoints in QGroundControl's format, the flight rebuilt from
the .waypoints rows, the no-fly zones from site.geojson.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely.geometry import LineString, Polygon, shape

from gcs.cli import main
from gcs.mission.items import mavlink2 as C
from gcs.review import review_plan

MARGIN_M = 10.0            # fence.margin_m default
SEP_M = 10.0               # swarm.min_separation_m default
LEVEL_MARGIN_M = 2.0       # swarm.level_margin_m default


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fence") / "paper"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--out", str(out)]) == 0
    return out


@pytest.fixture()
def copy(plan_dir, tmp_path) -> Path:
    dst = tmp_path / "plan"
    shutil.copytree(plan_dir, dst)
    return dst


def _man(d: Path) -> dict:
    return json.loads((d / "manifest.json").read_text())


def _to_local(d: Path):
    home = _man(d)["home"]
    t = Transformer.from_crs("EPSG:4326", f"+proj=aeqd +lat_0={home['lat']} +lon_0={home['lon']} +datum=WGS84",
                             always_xy=True)
    return lambda lat, lon: np.column_stack(t.transform(np.asarray(lon, float), np.asarray(lat, float)))


def _flight(d: Path, u: dict) -> np.ndarray:
    """The whole flight from the .waypoints rows: launch spot, vertical take-off, every nav item, landing."""
    loc = _to_local(d)
    spot = loc([u["launch"]["lat"]], [u["launch"]["lon"]])[0]
    rows = [r.split("\t") for r in (d / u["file"]).read_text().splitlines()[2:]]   # header, home item
    pts = [[*spot, 0.0]]
    for r in rows:
        cmd, lat, lon, alt = int(r[3]), float(r[8]), float(r[9]), float(r[10])
        if cmd == C.MAV_CMD_NAV_TAKEOFF:
            pts.append([*spot, alt])
        elif cmd in (C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LOITER_TIME):
            pts.append([*loc([lat], [lon])[0], alt])
        elif cmd == C.MAV_CMD_NAV_LAND:
            xy = loc([lat], [lon])[0]
            pts += [[*xy, pts[-1][2]], [*xy, 0.0]]
    return np.array(pts)


def test_every_plan_carries_an_inclusion_fence_around_its_whole_flight_with_the_margin(plan_dir):
    man = _man(plan_dir)
    assert man["fence"] == {"margin_m": MARGIN_M, "ceiling_m": 190.0, "ardupilot_fence_margin_m": 2.0}
    assert man["fence"]["margin_m"] >= 5.0 > man["fence"]["ardupilot_fence_margin_m"]
    loc = _to_local(plan_dir)
    for u in man["uavs"]:
        plan = json.loads((plan_dir / u["plan_file"]).read_text())
        fence = plan["geoFence"]
        assert fence["version"] == 2 and fence["circles"] == []
        inc = [p for p in fence["polygons"] if p["inclusion"] is True]
        assert len(inc) == 1 and inc[0]["version"] == 1 and len(inc[0]["polygon"]) >= 3
        ring = np.array(inc[0]["polygon"])
        poly = Polygon(loc(ring[:, 0], ring[:, 1]))
        assert poly.is_valid
        path = _flight(plan_dir, u)
        track = LineString(path[:, :2])
        assert poly.contains(track)
        assert track.distance(poly.exterior) >= MARGIN_M - 0.02            # launch spot and climb included
        assert path[:, 2].max() <= u["fence"]["ceiling_m"] - MARGIN_M
        assert u["fence"]["inclusion"] == inc[0]["polygon"]                # the manifest holds the same fence


def test_every_no_fly_zone_is_an_exclusion_fence_the_flight_keeps_the_margin_from(plan_dir):
    site = json.loads((plan_dir / "site.geojson").read_text())
    zones = [shape(f["geometry"]) for f in site["features"] if f["properties"].get("role") == "nofly"]
    assert len(zones) == 2
    man = _man(plan_dir)
    loc = _to_local(plan_dir)
    for u in man["uavs"]:
        polys = json.loads((plan_dir / u["plan_file"]).read_text())["geoFence"]["polygons"]
        exc = [np.array(p["polygon"]) for p in polys if p["inclusion"] is False]
        assert len(exc) == len(zones)
        for z in zones:                       # each zone (lon, lat) is one exclusion polygon (lat, lon)
            ring = np.array(z.exterior.coords)[:-1]
            assert any(len(e) == len(ring) and np.allclose(e[:, ::-1], ring, atol=2e-7) for e in exc)
        track = LineString(_flight(plan_dir, u)[:, :2])
        for e in exc:
            assert track.distance(Polygon(loc(e[:, 0], e[:, 1]))) >= MARGIN_M - 0.02


def test_each_uav_has_a_rally_point_at_its_launch_spot_at_its_level_in_whole_metres(plan_dir):
    for u in _man(plan_dir)["uavs"]:
        rally = json.loads((plan_dir / u["plan_file"]).read_text())["rallyPoints"]
        assert rally["version"] == 2 and len(rally["points"]) == 1
        lat, lon, alt = rally["points"][0]
        assert (lat, lon) == pytest.approx((u["launch"]["lat"], u["launch"]["lon"]), abs=1.5e-7)
        assert alt == math.trunc(u["cruise_alt_m"]) and u["rally"][0]["alt_m"] == alt


def test_the_plan_reader_reads_the_fence_and_rally_back_as_mission_items(plan_dir):
    from gcs.mission.qgc_plan import format_plan, read_plan

    u = _man(plan_dir)["uavs"][0]
    m = read_plan(plan_dir / u["plan_file"])
    n_inc = len(u["fence"]["inclusion"])
    assert [it.command for it in m.fence[:n_inc]] == [C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * n_inc
    assert all(it.param1 == n_inc for it in m.fence[:n_inc])
    assert {it.command for it in m.fence[n_inc:]} == {C.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
    assert [it.seq for it in m.fence] == list(range(len(m.fence)))
    assert len(m.rally) == 1 and m.rally[0].command == C.MAV_CMD_NAV_RALLY_POINT
    assert format_plan(m) == (plan_dir / u["plan_file"]).read_text()     # byte-identical round trip


def test_stacked_levels_stand_a_margin_above_the_separation_apart(plan_dir):
    man = _man(plan_dir)
    assert man["limits"]["level_margin_m"] == LEVEL_MARGIN_M and man["limits"]["level_step_m"] == 12.0
    alts = sorted(u["cruise_alt_m"] for u in man["uavs"])
    assert np.diff(alts) == pytest.approx([SEP_M + LEVEL_MARGIN_M] * 4)
    paths = [_flight(plan_dir, u) for u in man["uavs"]]
    for i in range(len(paths)):             # cruise legs (above 100 m) of any two UAVs: ≥ 12 m apart vertically
        for j in range(i + 1, len(paths)):
            zi = paths[i][2:-2, 2]
            zj = paths[j][2:-2, 2]
            assert abs(zi.min() - zj.min()) >= SEP_M + LEVEL_MARGIN_M - 1e-3


def _min_dist(a: np.ndarray, b: np.ndarray) -> float:
    """Least distance between two polylines, by sampling both every 0.25 m (independent of the planner)."""
    def sample(p):
        out = [p[0]]
        for s, t in zip(p[:-1], p[1:]):
            n = max(1, int(np.ceil(np.linalg.norm(t - s) / 0.25)))
            out += list(s + (t - s) * (np.arange(1, n + 1)[:, None] / n))
        return np.array(out)
    sa, sb = sample(a), sample(b)
    best = math.inf
    for k in range(0, len(sa), 500):
        best = min(best, float(np.sqrt(((sa[k:k + 500, None, :] - sb[None]) ** 2).sum(-1)).min()))
    return best


def test_the_launch_tolerance_keeps_the_separation_when_every_vehicle_stands_off_its_spot(plan_dir):
    man = _man(plan_dir)
    tol = man["limits"]["launch_tolerance_m"]
    assert tol == 2.5                        # neighbouring spots 15 m apart, separation 10 m: (15 − 10) / 2
    paths = [_flight(plan_dir, u) for u in man["uavs"]]
    spots = np.array([p[0, :2] for p in paths])
    for i in range(len(paths)):              # the two neighbours step towards each other by the tolerance
        for j in range(i + 1, len(paths)):
            step = (spots[j] - spots[i]) / np.linalg.norm(spots[j] - spots[i]) * tol
            pi, pj = paths[i].copy(), paths[j].copy()
            pi[:2, :2] += step               # the take-off column moves; the first transit starts from it
            pj[:2, :2] -= step
            assert _min_dist(pi[:3], pj) >= SEP_M - 0.05 and _min_dist(pj[:3], pi) >= SEP_M - 0.05


def test_a_wider_launch_row_gives_a_wider_tolerance(tmp_path):
    cfg = tmp_path / "wide.toml"
    cfg.write_text("[swarm]\nlaunch_spacing_m = 18.0\n")
    out = tmp_path / "wide"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--config", str(cfg),
                 "--out", str(out)]) == 0
    assert _man(out)["limits"]["launch_tolerance_m"] == 4.0     # (18 − 10) / 2


def test_fly_refuses_a_spot_tolerance_larger_than_the_plan_allows(plan_dir):
    from gcs.commands.fly import spot_tolerance_m
    from gcs.errors import ConfigError

    man = _man(plan_dir)
    assert spot_tolerance_m(man, None) == 2.5
    assert spot_tolerance_m(man, 1.0) == 1.0
    with pytest.raises(ConfigError, match=r"--spot-tolerance-m 5 m is more than the plan allows \(2.5 m"):
        spot_tolerance_m(man, 5.0)
    assert spot_tolerance_m({}, None) == 5.0                          # a hand-written manifest: the old default


# --- the review's geofence check, broken on purpose ------------------------------------------------

def _edit_plan(d: Path, sysid: int, change) -> None:
    p = d / f"uav{sysid}.plan"
    plan = json.loads(p.read_text())
    change(plan)
    p.write_text(json.dumps(plan, indent=4, sort_keys=True) + "\n")


def test_the_written_plan_passes_the_geofence_review(plan_dir):
    r = review_plan(plan_dir)
    assert r.passed and r.check("geofence").passed
    assert r.check("geofence").figure.startswith("min 10.")


def test_an_inclusion_fence_shrunk_onto_the_flight_fails_only_the_geofence_check(copy):
    def shrink(plan):
        poly = next(p for p in plan["geoFence"]["polygons"] if p["inclusion"])
        ring = np.array(poly["polygon"])
        c = ring.mean(axis=0)
        poly["polygon"] = np.round(c + 0.9 * (ring - c), 7).tolist()
    _edit_plan(copy, 3, shrink)
    r = review_plan(copy)
    assert set(r.failed) == {"geofence"}
    assert "uav3 (tail) leaves its inclusion fence" in r.check("geofence").detail


def test_a_missing_no_fly_exclusion_fails_only_the_geofence_check(copy):
    def drop(plan):
        polys = plan["geoFence"]["polygons"]
        polys.remove(next(p for p in polys if not p["inclusion"]))
    _edit_plan(copy, 2, drop)
    r = review_plan(copy)
    assert set(r.failed) == {"geofence"}
    assert "uav2: no exclusion fence covers no-fly feature" in r.check("geofence").detail


def test_a_lowered_ceiling_and_a_missing_rally_point_fail_only_the_geofence_check(copy):
    man = _man(copy)
    man["uavs"][0]["fence"]["ceiling_m"] = 175.0
    (copy / "manifest.json").write_text(json.dumps(man))
    _edit_plan(copy, 4, lambda plan: plan["rallyPoints"].update(points=[]))
    r = review_plan(copy)
    assert set(r.failed) == {"geofence"}
    detail = r.check("geofence").detail
    assert "climbs to 168.0 m, 7.0 m below its 175 m ceiling" in detail and "uav4: no rally point" in detail


# --- the planner's refusals -----------------------------------------------------------------------

@pytest.mark.parametrize("toml, message", [
    ("[fence]\nmargin_m = 60.0\n", "a no-fly exclusion fence, inside fence.margin_m = 60 m"),
    ("[fence]\nceiling_m = 175.0\n", "within fence.margin_m = 10 m of the fence ceiling 175 m"),
])
def test_the_planner_refuses_a_flight_that_would_cut_its_fence_margin(tmp_path, capsys, toml, message):
    cfg = tmp_path / "fence.toml"
    cfg.write_text(toml)
    out = tmp_path / "out"
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--config", str(cfg),
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("gcs: error:") and message in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_fence_margin_below_5_m_is_refused_as_bad_input(tmp_path, capsys):
    cfg = tmp_path / "fence.toml"
    cfg.write_text("[fence]\nmargin_m = 2.0\n")
    assert main(["plan", "--quiet", "--area", "examples/paper_site.geojson", "--config", str(cfg),
                 "--out", str(tmp_path / "o")]) == 2
    assert "fence.margin_m = 2.0 is out of range: it must be >= 5" in capsys.readouterr().err
