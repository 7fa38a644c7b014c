"""gcs review: a freshly planned example passes every check; each mission broken on purpose fails exactly its check.

The plan is made once per module with the real CLI (``gcs plan``), copied to a
fresh folder per test, and broken by rewriting its files the way a person (or a
bug) could: the .waypoints and .plan of a UAV are rewritten together and the
manifest's item count kept in step, so that only the intended fault remains.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.cli import main
from gcs.errors import MissionFormatError, SafetyError
from gcs.mission.items import Mission, deg_to_e7
from gcs.mission.qgc_plan import format_plan, read_plan
from gcs.mission.waypoints import format_waypoints, read_waypoints
from gcs.review import build_html, read_plan_dir, refuse_if_failed, review_plan, write_report
from gcs.review.geometry import prism_distance
from gcs.review.load import C, flown_path, sample_path

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
KAWASAKI = ROOT / "examples" / "kawasaki_site.geojson"
ALL_CHECKS = {"files", "obstacles", "no_fly", "altitude_band", "a2a_range", "separation", "coverage",
              "link_budget", "mission_items", "endurance", "way_home", "nav_points", "geofence"}


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("review") / "paper"
    assert main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture
def copy(plan_dir, tmp_path) -> Path:
    d = tmp_path / "plan"
    shutil.copytree(plan_dir, d)
    return d


@pytest.fixture(scope="module")
def data(plan_dir):
    return read_plan_dir(plan_dir)


def write_mission(d: Path, sysid: int, items) -> None:
    """Rewrite uav<sysid>.waypoints and .plan with ``items`` (renumbered) and the manifest's item count."""
    old = read_waypoints(d / f"uav{sysid}.waypoints")
    fenced = read_plan(d / f"uav{sysid}.plan", autopilot=old.autopilot)     # keep its geofence and rally points
    items = tuple(dataclasses.replace(it, seq=i) for i, it in enumerate(items))
    m = Mission(items, autopilot=old.autopilot, cruise_speed_m_s=old.cruise_speed_m_s, fence=fenced.fence,
                rally=fenced.rally)
    (d / f"uav{sysid}.waypoints").write_text(format_waypoints(m), newline="")
    (d / f"uav{sysid}.plan").write_text(format_plan(m), newline="")
    edit_manifest(d, lambda man: [u.update(items=len(items)) for u in man["uavs"] if u["sysid"] == sysid])


def edit_manifest(d: Path, change) -> None:
    path = d / "manifest.json"
    man = json.loads(path.read_text())
    change(man)
    path.write_text(json.dumps(man, indent=2))


def moved(data, item, de: float, dn: float):
    """``item`` moved ``de`` east and ``dn`` north (m) in the plan's local frame."""
    e, n = data.site.frame.to_local(item.lon_deg, item.lat_deg)
    lon, lat = data.site.frame.to_geodetic(float(e) + de, float(n) + dn)
    return dataclasses.replace(item, x=deg_to_e7(float(lat)), y=deg_to_e7(float(lon)))


def failed(d: Path, **kw) -> set[str]:
    return set(review_plan(d, **kw).failed)


def cruise_seqs(u, cmd=None) -> list[int]:
    return [s for s, c, m in zip(u.nav_seq, u.nav_cmd, u.cruise_mask) if m and (cmd is None or c == cmd)]


# --- a good plan ---------------------------------------------------------------------------------------

def test_fresh_paper_plan_passes_every_check(plan_dir):
    r = review_plan(plan_dir)
    assert {c.name for c in r.checks} == ALL_CHECKS
    assert r.passed, [(c.name, c.figure, c.detail) for c in r.checks if not c.passed]
    assert min(r.clearance_m) >= r.data.limit("clearance_m")


@pytest.mark.skipif(not KAWASAKI.is_file(), reason="examples/kawasaki_site.geojson not in this checkout")
def test_fresh_kawasaki_plan_passes_every_check(tmp_path):
    out = tmp_path / "kawasaki"
    assert main(["plan", "--area", str(KAWASAKI), "--out", str(out), "--quiet", "--alt-min", "30",
                 "--alt-max", "100", "--cell", "10"]) == 0
    r = review_plan(out)
    assert r.passed, [(c.name, c.figure, c.detail) for c in r.checks if not c.passed]


def test_flown_path_climbs_vertically_and_lands_at_the_launch_spot(data):
    for u in data.uavs:
        p = u.path_m
        assert np.allclose(p[0], [*u.launch_m, 0.0], atol=0.02)          # on the ground at its spot
        assert np.allclose(p[1, :2], u.launch_m, atol=0.02) and p[1, 2] > 100   # straight up
        assert np.allclose(p[-1], [*u.launch_m, 0.0], atol=0.02)         # back down on the spot
        assert u.nav_cmd[0] == C.MAV_CMD_NAV_TAKEOFF and u.nav_cmd[-1] == C.MAV_CMD_NAV_LAND


def test_path_samples_are_at_most_two_metres_apart(data):
    for u in data.uavs:
        s = sample_path(u.path_m, 2.0)
        assert np.linalg.norm(np.diff(s, axis=0), axis=1).max() <= 2.0 + 1e-9
        assert np.allclose(s[[0, -1]], u.path_m[[0, -1]])


_coord = st.floats(-200, 200, allow_nan=False)
_box = st.tuples(_coord, _coord, st.floats(1, 60), st.floats(1, 60), st.floats(0, 150))


@settings(max_examples=60, deadline=None)
@given(boxes=st.lists(_box, min_size=1, max_size=6),
       points=st.lists(st.tuples(_coord, _coord, st.floats(0, 250)), min_size=1, max_size=20))
def test_prism_distance_is_the_exact_least_3d_distance(boxes, points):
    """The STR-tree search with a growing radius finds the same minimum as brute force over box prisms."""
    shapes = np.array([shapely.box(x, y, x + w, y + h) for x, y, w, h, _ in boxes], dtype=object)
    heights = np.array([b[4] for b in boxes])
    pts = np.array(points)
    lo = np.array([[x, y] for x, y, *_ in boxes])
    hi = lo + np.array([[w, h] for _, _, w, h, _ in boxes])
    dxy = np.maximum(np.maximum(lo[None] - pts[:, None, :2], pts[:, None, :2] - hi[None]), 0.0)
    dz = np.maximum(pts[:, None, 2] - heights[None], 0.0)
    brute = np.sqrt((dxy ** 2).sum(axis=2) + dz ** 2).min()
    got, k, j = prism_distance(pts, shapely.STRtree(shapes), shapes, heights, start_m=5.0)
    assert got == pytest.approx(brute, abs=1e-9)


def test_landing_without_a_position_comes_down_where_the_vehicle_is(data):
    head = data.uavs[data.head]
    items = list(head.mission.items)
    items[-1] = dataclasses.replace(items[-1], x=0, y=0)
    items[-2] = moved(data, items[-2], 0.0, 40.0)
    path = flown_path(Mission(tuple(items)), data.site, head.launch_m)[0]
    assert np.allclose(path[-1], [head.launch_m[0], head.launch_m[1] + 40.0, 0.0], atol=0.05)
    assert np.allclose(path[-2][:2], path[-1][:2]) and path[-2][2] > 100     # a vertical descent


# --- each check failing on its own ---------------------------------------------------------------------

def test_waypoint_moved_into_a_building_fails_only_the_obstacle_check(copy, data):
    head = data.uavs[data.head]
    tall = [o for o in data.site.obstacles if o.height_m > head.nav_m[:, 2].max()]
    assert tall, "the example needs a building taller than the cruise levels"
    best = None
    for seq in cruise_seqs(head, C.MAV_CMD_NAV_WAYPOINT)[:-1]:
        p = head.nav_m[head.nav_seq.index(seq), :2]
        for o in tall:
            v = np.asarray(o.footprint.representative_point().coords[0]) - p
            if best is None or np.hypot(*v) < np.hypot(*best[1]):
                best = (seq, v, o)
    seq, v, o = best
    for u in data.uavs:     # the same item of every UAV moves by the same vector: the formation holds
        items = list(u.mission.items)
        items[seq] = moved(data, items[seq], *v)
        write_mission(copy, u.sysid, items)
    r = review_plan(copy)
    assert set(r.failed) == {"obstacles"}
    assert f"obstacle feature {o.index}" in r.check("obstacles").detail


def _clear_2d(xy: np.ndarray, data, alt_m: float, keep_m: float, column_xy) -> bool:
    """The 2D polyline keeps ``keep_m`` from obstacles taller than alt_m − keep_m and no-fly zones, and
    more than the separation from the climb column at ``column_xy``."""
    line = shapely.LineString(xy)
    shapes = [o.footprint for o in data.site.obstacles if o.height_m > alt_m - keep_m]
    shapes += [z.footprint for z in data.site.nofly]
    return (all(line.distance(s) >= keep_m for s in shapes)
            and line.distance(shapely.Point(column_xy)) > data.limit("min_separation_m"))


def test_tail_pushed_out_of_a2a_range_fails_only_the_a2a_check(copy, data):
    tail = data.uavs[1]                       # the highest tail: only the head's column reaches its level
    track = cruise_seqs(tail)[:-1]            # the shifted route, not the return above the spot
    head = data.uavs[data.head]
    for ang in np.radians(np.arange(0, 360, 30)):
        shift = 200.0 * np.array([np.sin(ang), np.cos(ang)])
        items = list(tail.mission.items)
        for s in track:
            items[s] = moved(data, items[s], *shift)
        path = flown_path(Mission(tuple(items), cruise_speed_m_s=10.0), data.site, tail.launch_m)[0]
        if _clear_2d(path[:, :2], data, float(tail.nav_m[1, 2]), 20.0, head.launch_m):
            break
    else:
        pytest.fail("no clear direction to push the tail in")
    write_mission(copy, tail.sysid, items)
    r = review_plan(copy)
    assert set(r.failed) == {"a2a_range", "link_budget", "geofence"}   # the link is evaluated at the flown
    assert "leaves its inclusion fence" in r.check("geofence").detail      # distance; 200 m out, it leaves its fence
    assert float(r.check("a2a_range").figure.split()[1]) > 150


def test_landing_dropped_fails_only_the_way_home_check(copy, data):
    for u in data.uavs:
        assert u.mission.items[-1].command == C.MAV_CMD_NAV_LAND
        write_mission(copy, u.sysid, u.mission.items[:-1])
    r = review_plan(copy)
    assert set(r.failed) == {"way_home"}
    assert "not NAV_LAND" in r.check("way_home").detail


def test_landing_away_from_the_launch_spot_fails_the_way_home_check(copy, data):
    head = data.uavs[data.head]
    items = list(head.mission.items)
    items[-1] = moved(data, items[-1], 0.0, 3.0)
    items[-2] = moved(data, items[-2], 0.0, 3.0)   # still descending straight down, 3 m off its spot
    write_mission(copy, head.sysid, items)
    assert failed(copy) - {"geofence"} == {"way_home"}    # its spot is at the fence's edge: 3 m may cut the margin


def test_waypoint_above_the_band_fails_only_the_altitude_check(copy, data):
    head = data.uavs[data.head]
    seq = cruise_seqs(head, C.MAV_CMD_NAV_WAYPOINT)[1]
    items = list(head.mission.items)
    items[seq] = dataclasses.replace(items[seq], z=data.limit("alt_max_m") + 15.0)
    write_mission(copy, head.sysid, items)
    r = review_plan(copy)
    assert set(r.failed) == {"altitude_band", "geofence"}   # 15 m above the band: within 10 m of the ceiling
    assert "below its 190 m ceiling" in r.check("geofence").detail
    assert f"item {seq}" in r.check("altitude_band").detail


def test_raised_threshold_fails_only_the_coverage_check(copy):
    edit_manifest(copy, lambda m: m["coverage"].update(threshold=0.99))
    r = review_plan(copy)
    assert set(r.failed) == {"coverage"}
    assert "need ≥ 0.99" in r.check("coverage").figure


def test_tail_level_close_to_the_head_fails_only_the_separation_check(copy, data):
    tail = data.uavs[1]
    items = list(tail.mission.items)
    for s in cruise_seqs(tail) + [tail.nav_seq[0]]:      # take-off and cruise 10 m higher: 2 m below the head
        items[s] = dataclasses.replace(items[s], z=items[s].z + 10.0)
    write_mission(copy, tail.sysid, items)
    r = review_plan(copy)
    assert set(r.failed) == {"separation"}
    assert r.check("separation").figure.startswith("min 2.0 m")


def test_no_fly_zone_over_an_hp_fails_only_the_no_fly_check(copy, data):
    site = json.loads((copy / "site.geojson").read_text())
    e, n = data.hps_m[0, :2]
    sq = np.array([[e - 15, n - 15], [e + 15, n - 15], [e + 15, n + 15], [e - 15, n + 15], [e - 15, n - 15]])
    ring = np.column_stack(data.site.frame.to_geodetic(sq[:, 0], sq[:, 1])).tolist()
    site["features"].append({"type": "Feature", "properties": {"role": "nofly"},
                             "geometry": {"type": "Polygon", "coordinates": [ring]}})
    (copy / "site.geojson").write_text(json.dumps(site))
    r = review_plan(copy)
    assert set(r.failed) == {"no_fly", "geofence"}          # the vehicles' fences do not know the new zone
    assert "no exclusion fence covers no-fly feature" in r.check("geofence").detail
    assert "enters a no-fly zone" in r.check("no_fly").detail


def test_too_many_items_for_the_autopilot_fails_only_the_items_check(copy, data):
    edit_manifest(copy, lambda m: m["mission"].update(max_items=len(data.uavs[0].mission.items) - 1))
    assert failed(copy) == {"mission_items"}


def test_short_endurance_fails_only_the_endurance_check(copy):
    assert failed(copy, endurance_s=300.0) == {"endurance"}
    assert failed(copy, endurance_s=3600.0) == set()


def test_the_manifests_radius_is_not_trusted_coverage_comes_from_the_files(copy):
    before = review_plan(copy).check("coverage").figure
    edit_manifest(copy, lambda m: m["coverage"].update(radius_m=700.0))
    r = review_plan(copy)
    assert r.passed and r.check("coverage").figure == before


def test_a_manifest_claiming_more_coverage_than_the_files_serve_fails_coverage(copy):
    edit_manifest(copy, lambda m: m["coverage"].update(rate=1.0))
    r = review_plan(copy)
    assert set(r.failed) == {"coverage"}
    assert "the manifest claims Υ = 1.000, the files serve" in r.check("coverage").detail


def test_tail_not_hovering_at_an_hp_fails_only_the_nav_points_check(copy, data):
    tail = data.uavs[-1]
    seq = cruise_seqs(tail, C.MAV_CMD_NAV_LOITER_TIME)[0]
    items = list(tail.mission.items)
    items[seq] = dataclasses.replace(items[seq], command=C.MAV_CMD_NAV_WAYPOINT, param1=0.0)
    write_mission(copy, tail.sysid, items)
    assert failed(copy) == {"nav_points"}


def test_plan_file_differing_from_its_waypoints_fails_only_the_files_check(copy, data):
    u = data.uavs[2]
    items = list(u.mission.items)
    items[3] = dataclasses.replace(items[3], z=items[3].z + 1.0)
    m = Mission(tuple(items), cruise_speed_m_s=u.mission.cruise_speed_m_s, fence=u.plan_fence, rally=u.plan_rally)
    (copy / u.plan_file).write_text(format_plan(m), newline="")
    r = review_plan(copy)
    assert set(r.failed) == {"files"}
    assert "item 3" in r.check("files").detail


# --- command line, report, upload guard ----------------------------------------------------------------

def test_cli_prints_an_aligned_table_writes_the_report_and_exits_0(plan_dir, tmp_path, capsys):
    out = tmp_path / "r.html"
    assert main(["review", str(plan_dir), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [ln for ln in lines if ln.split(" ")[0] in ALL_CHECKS]
    assert len(rows) == len(ALL_CHECKS)
    assert len({ln.index("PASS") for ln in rows}) == 1        # the result column is aligned
    assert out.is_file() and out.read_text().startswith("<!DOCTYPE html>")


def test_cli_exits_1_on_a_failing_check_and_names_it(copy, capsys):
    edit_manifest(copy, lambda m: m["coverage"].update(threshold=0.99))
    assert main(["review", str(copy)]) == 1
    out = capsys.readouterr().out
    assert any(ln.startswith("coverage") and "FAIL" in ln for ln in out.splitlines())
    assert (copy / "review.html").is_file()


def test_cli_exits_2_on_a_missing_or_malformed_plan_dir(copy, tmp_path, capsys):
    assert main(["review", str(tmp_path / "nowhere")]) == 2
    (copy / "uav3.waypoints").unlink()
    assert main(["review", str(copy)]) == 2
    assert "uav3.waypoints" in capsys.readouterr().err
    (copy / "manifest.json").write_text("{not json")
    with pytest.raises(MissionFormatError, match="manifest.json"):
        review_plan(copy)


def test_refuse_if_failed_lets_a_good_plan_through_and_stops_a_bad_one(plan_dir, copy):
    assert refuse_if_failed(plan_dir).passed
    edit_manifest(copy, lambda m: m["coverage"].update(threshold=0.99))
    with pytest.raises(SafetyError, match="coverage.*--force"):
        refuse_if_failed(copy)


def test_report_shows_every_check_and_command_names(plan_dir, tmp_path):
    r = review_plan(plan_dir)
    text = write_report(r, tmp_path / "r.html").read_text()
    for c in r.checks:
        assert f'data-check="{c.name}"' in text
    for name in ("NAV_TAKEOFF", "DO_CHANGE_SPEED", "NAV_LOITER_TIME", "NAV_LAND"):
        assert f"<td>{name}</td>" in text
    assert text.count('<table class="mission">') == len(r.data.uavs)
    assert '<svg id="map"' in text and '<svg id="profile"' in text and '<canvas id="view3d"' in text
    assert build_html(r) == text                                   # same plan, same bytes


# --- coverage as flown and the operator's floors (issue 11) -------------------------------------------

def test_tails_moved_inward_to_their_cruise_slots_fail_coverage(copy, data):
    """Loitering in the cruise slots (30 m ring) instead of the service stations leaves GUs unserved."""
    head = data.uavs[data.head]
    head_loiters = head.nav_m[head.loiter_mask]
    for u in data.uavs:
        if u.role != "tail":
            continue
        items = list(u.mission.items)
        for k, seq in enumerate(cruise_seqs(u, C.MAV_CMD_NAV_LOITER_TIME)):
            e, n, _ = u.nav_m[list(u.nav_seq).index(seq)]
            target = head_loiters[k, :2] + u.offset_m[:2]
            items[seq] = moved(data, items[seq], target[0] - e, target[1] - n)
        write_mission(copy, u.sysid, items)
    r = review_plan(copy)
    assert "coverage" in r.failed
    assert "GUs are farther than d_jm from every tail hover position" in r.check("coverage").detail
    assert r.covered.sum() < data.manifest["coverage"]["covered"]


def test_a_plan_made_at_clearance_2_fails_a_review_at_a_stricter_clearance(tmp_path):
    out = tmp_path / "c2"          # a 10 m grid: at 20 m the rasterisation alone keeps > 10 m here
    assert main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet", "--clearance", "2",
                 "--cell", "10"]) == 0
    assert review_plan(out).passed                           # its own (looser) limit
    # the 10 m geofence margin already keeps every flight 10 m from the no-fly zones; the obstacles
    # are kept only the plan's 2 m (the least is 19.0 m here): a 20 m floor fails
    r = review_plan(out, clearance_m=20.0)
    assert r.failed and r.failed <= {"obstacles", "no_fly"}
    assert all("need ≥ 20 m" in r.check(c).figure for c in r.failed)


def test_operator_floors_override_the_manifest(plan_dir):
    r = review_plan(plan_dir, min_separation_m=15.0, threshold=0.99, radio={"rate_threshold_bps": 9e6})
    assert {"separation", "coverage"} <= r.failed
    assert "need ≥ 15 m" in r.check("separation").figure and "need ≥ 0.99" in r.check("coverage").figure
    assert "R_Th 9.00" in r.check("link_budget").figure           # GUs served only within the new d_jm
    assert r.covered.sum() < review_plan(plan_dir).covered.sum()


def test_a_stricter_a2a_threshold_fails_the_link_at_the_flown_distance(plan_dir):
    r = review_plan(plan_dir, radio={"threshold_dbm": -55.0})
    assert {"a2a_range", "link_budget"} <= r.failed
    assert "< P_0 -55 dBm" in r.check("link_budget").figure


def test_gcs_review_takes_the_floors_on_the_command_line(plan_dir, capsys):
    assert main(["review", str(plan_dir), "--no-html", "--clearance", "60"]) == 1
    out = capsys.readouterr().out
    assert "need ≥ 60 m" in out
    assert main(["review", str(plan_dir), "--no-html", "--radio", "nonsense=1"]) == 2
    assert "unknown key 'radio.nonsense'" in capsys.readouterr().err


def test_a_radius_beyond_the_link_model_is_refused_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r800"
    assert main(["plan", "--area", str(PAPER), "--out", str(out), "--quiet", "--radius", "800"]) == 2
    err = capsys.readouterr().err
    assert "--radius) = 800 m is beyond what the link model serves: r_s = " in err
    assert not out.exists()


def test_the_review_map_marks_each_gu_served_and_by_which_tail(plan_dir, tmp_path):
    r = review_plan(plan_dir)
    tails = {u.sysid for u in r.data.uavs if u.role == "tail"}
    assert set(r.served_by[r.covered]) <= tails and not r.served_by[~r.covered].any()
    page = build_html(r)
    assert page.count("served by uav") == int(r.covered.sum())
    assert page.count(": not served</title>") == int((~r.covered).sum())


def test_a_manifest_claiming_a_larger_hp_footprint_than_the_loiters_give_is_named(copy):
    edit_manifest(copy, lambda m: m["hovering_points"][0].update(radius_m=m["hovering_points"][0]["radius_m"] + 50))
    r = review_plan(copy)
    assert r.passed            # Υ is counted from the served GUs; the r_s figure is only reported
    assert "the manifest says HP 1 serves r_s = " in r.check("coverage").detail


def test_the_review_recomputes_each_hps_r_s_from_the_loiters(plan_dir):
    from gcs.review.coverage import hp_radii_m
    d = read_plan_dir(plan_dir)
    radii = hp_radii_m(d)
    for got, hp in zip(radii, d.manifest["hovering_points"]):
        assert abs(got - hp["radius_m"]) < 0.1          # the plan's figure, recomputed from the files
    assert "r_s from the files" in review_plan(plan_dir).check("coverage").detail
