"""End-to-end ``gcs plan`` (issue 5, "Done when"): the files it writes obey the mission rules.

Every check reads only what ``gcs plan --out DIR`` wrote (``uav<N>.waypoints``, ``uav<N>.plan``,
``manifest.json``) and the site's raw GeoJSON, and does its geometry with code of its own
(json + pyproj + shapely + numpy, below) — none of the planner's modules, only the file-format
readers — so it checks what would really be flown:

* a UAV's flight is rebuilt from its items: launch spot (ArduPilot: item 0, home) on the ground,
  ``NAV_TAKEOFF`` = vertical climb, straight lines to every ``NAV_WAYPOINT`` / ``NAV_LOITER_TIME``,
  ``NAV_LAND`` = fly level above its position, then descend vertically;
* obstacles are prisms (footprint × [0, height]); the 3D distance of a point to a prism is
  √(d_h² + max(0, z − h)²), d_h its horizontal distance to the footprint;
* every segment is sampled at ≤ 1 m, and level segments and vertical columns are also checked
  exactly (segment ↔ polygon distances); no-fly zones (closed at every altitude) are checked
  exactly on each segment's ground track; path separation uses exact segment–segment distances.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

import numpy as np
import pytest
import shapely
from pymavlink.dialects.v20 import ardupilotmega as M
from pyproj import CRS, Transformer
from shapely.geometry import shape

from gcs.cli import main
from gcs.mission.qgc_plan import read_plan
from gcs.mission.waypoints import read_waypoints

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_M = 1.0            # sample spacing along every segment (≤ 2 m)
TOL_M = 0.02              # positions are stored to 1e-7° (≈ 1 cm)
DEFAULT_CLEARANCE_M = 10.0
DEFAULT_SEPARATION_M = 10.0
# A2A range of the default link budget (Friis, a = 2): c / (4π f_c) · 10^((P_T + G_t + G_r − P_0) / 20)
A2A_RANGE_M = 299_792_458.0 / (4 * math.pi * 2.4e9) * 10 ** ((20.0 + 0.0 + 0.0 + 60.0) / 20)
NAV_MOVES = (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME)


@dataclass(frozen=True)
class Case:
    name: str
    site: Path
    flags: tuple[str, ...]
    band_m: tuple[float, float]


CASES = {
    "paper": Case("paper", ROOT / "examples" / "paper_site.geojson", (), (120.0, 180.0)),
    "kawasaki": Case("kawasaki", ROOT / "examples" / "kawasaki_site.geojson",
                     ("--alt-min", "30", "--alt-max", "100", "--cell", "10"), (30.0, 100.0)),
    # the same buildings as exported, with their three self-intersecting footprints left in
    "kawasaki_raw": Case("kawasaki_raw", ROOT / "examples" / "kawasaki_raw_site.geojson",
                         ("--config", str(ROOT / "examples" / "kawasaki.toml")), (30.0, 100.0)),
}
ROLE_SPELLINGS = {"building": "obstacle", "no-fly": "nofly", "no_fly": "nofly"}


def run_gcs(*argv: str) -> tuple[int, str, str]:
    """``gcs argv…`` in-process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


# ---------------------------------------------------------------------------- the site, read independently

@dataclass
class SiteShapes:
    to_local: Transformer
    home_ll: tuple[float, float] | None          # (lon, lat) of the home feature
    footprints: np.ndarray                       # shapely polygons, local metres
    heights_m: np.ndarray
    nofly: np.ndarray
    users_m: np.ndarray                          # (M, 2)

    def local(self, lon, lat) -> np.ndarray:
        e, n = self.to_local.transform(np.asarray(lon, dtype=float), np.asarray(lat, dtype=float))
        return np.column_stack([np.atleast_1d(e), np.atleast_1d(n)])


def _height_m(props: dict) -> float:
    for key, scale in (("height_m", 1.0), ("height", 1.0), ("building:levels", 3.0)):
        v = props.get(key)
        if v is None:
            continue
        if isinstance(v, str):
            v = float(re.match(r"\s*([0-9.]+)", v).group(1))
        return float(v) * scale
    raise AssertionError(f"obstacle without a height: {props}")


def load_site_shapes(path: Path, manifest_home: dict) -> SiteShapes:
    """Obstacles, no-fly zones and GUs of the raw GeoJSON in an aeqd frame centred on home."""
    feats = json.loads(path.read_text(encoding="utf-8"))["features"]
    home = [f["geometry"]["coordinates"] for f in feats if f["properties"].get("role") == "home"]
    lon0, lat0 = home[0] if home else (manifest_home["lon"], manifest_home["lat"])
    crs = CRS.from_proj4(f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +datum=WGS84 +units=m +no_defs")
    tf = Transformer.from_crs("EPSG:4326", crs, always_xy=True)

    def project(geom):
        g = shapely.transform(shape(geom), lambda xy: np.column_stack(tf.transform(xy[:, 0], xy[:, 1])))
        # a broken footprint: its convex hull holds every point any reading of its rings encloses
        return g if g.is_valid else shapely.convex_hull(g)

    obstacles, heights, nofly, users = [], [], [], []
    for f in feats:
        props = f.get("properties") or {}
        role = props.get("role", "obstacle" if "building" in props else None)
        role = ROLE_SPELLINGS.get(role, role)
        if role == "obstacle":
            obstacles.append(project(f["geometry"]))
            heights.append(_height_m(props))
        elif role == "nofly":
            nofly.append(project(f["geometry"]))
        elif role == "user":
            users.append(f["geometry"]["coordinates"])
    users_ll = np.array(users, dtype=float).reshape(-1, 2)
    site = SiteShapes(tf, tuple(home[0]) if home else None, np.array(obstacles, dtype=object),
                      np.array(heights, dtype=float), np.array(nofly, dtype=object), np.zeros((0, 2)))
    site.users_m = site.local(users_ll[:, 0], users_ll[:, 1]) if len(users_ll) else np.zeros((0, 2))
    return site


# ---------------------------------------------------------------------------- flights, rebuilt from the items

@dataclass
class Flight:
    sysid: int
    launch_m: np.ndarray                          # (2,) east, north
    vertices_m: np.ndarray                        # (K, 3) the polyline flown, ground to ground
    nav: list = field(default_factory=list)       # (command, east, north, alt, param1) of every nav item


def rebuild_flight(sysid: int, mission, launch_ll: tuple[float, float], site: SiteShapes) -> Flight:
    """The polyline a vehicle flies for ``mission`` (see the module docstring); asserts the item rules."""
    launch = site.local(*launch_ll)[0]
    pos = np.array([launch[0], launch[1], 0.0])
    verts, nav = [pos.copy()], []
    items = list(mission.flight_items)
    assert items[0].command == M.MAV_CMD_NAV_TAKEOFF, f"uav{sysid}: the first item is {items[0].name}"
    for k, it in enumerate(items):
        if it.command in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND) or it.command in NAV_MOVES:
            assert it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT, f"uav{sysid} item {it.seq}: frame {it.frame}"
            e, n = site.local(it.lon_deg, it.lat_deg)[0]
            nav.append((it.command, e, n, float(it.z), float(it.param1)))
        if it.command == M.MAV_CMD_NAV_TAKEOFF:
            assert k == 0
            assert np.hypot(e - pos[0], n - pos[1]) < TOL_M, f"uav{sysid}: takeoff away from its launch spot"
            pos = np.array([pos[0], pos[1], float(it.z)])
        elif it.command in NAV_MOVES:
            pos = np.array([e, n, float(it.z)])
        elif it.command == M.MAV_CMD_NAV_LAND:
            assert k == len(items) - 1, f"uav{sysid}: NAV_LAND is not the last item"
            if np.hypot(e - pos[0], n - pos[1]) > 1e-9:
                verts.append(np.array([e, n, pos[2]]))
            pos = np.array([e, n, 0.0])
        else:
            name = M.enums["MAV_CMD"][it.command].name
            assert not name.startswith("MAV_CMD_NAV_") and it.command != M.MAV_CMD_DO_JUMP, \
                f"uav{sysid} item {it.seq}: {name} is not modelled by this check"
            continue                                   # DO_/CONDITION_ items: no motion
        verts.append(pos.copy())
    assert items[-1].command == M.MAV_CMD_NAV_LAND
    v = np.array(verts)
    keep = np.r_[True, np.any(np.abs(np.diff(v, axis=0)) > 1e-9, axis=1)]
    return Flight(sysid, launch, v[keep], nav)


def sample(vertices: np.ndarray, step_m: float = SAMPLE_M) -> np.ndarray:
    """Points along the polyline, at most ``step_m`` apart, every vertex included."""
    out = [vertices[:1]]
    for p, q in zip(vertices[:-1], vertices[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(q - p) / step_m)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(p + t * (q - p))
    return np.vstack(out)


def prism_distance_m(points: np.ndarray, site: SiteShapes, within_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(distance, obstacle index) of every (point, obstacle) pair closer than ``within_m`` horizontally."""
    tree = shapely.STRtree(site.footprints)
    pts = shapely.points(points[:, :2])
    pi, gi = tree.query(pts, predicate="dwithin", distance=within_m)
    dh = shapely.distance(pts[pi], site.footprints[gi])
    dv = np.maximum(0.0, points[pi, 2] - site.heights_m[gi])
    return np.hypot(dh, dv), gi


def seg_seg_distance(p1, q1, p2, q2) -> np.ndarray:
    """Exact distances between every segment [p1, q1] (M, 3) and every [p2, q2] (K, 3): (M, K).

    Closest points of two segments (Ericson, Real-Time Collision Detection §5.1.9), vectorised;
    no segment may have zero length.
    """
    d1, d2 = (q1 - p1)[:, None, :], (q2 - p2)[None, :, :]
    r = p1[:, None, :] - p2[None, :, :]
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12 * a * e, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
        t = np.clip(t, 0.0, 1.0)
    gap = (p1[:, None, :] + s[..., None] * d1) - (p2[None, :, :] + t[..., None] * d2)
    return np.linalg.norm(gap, axis=-1)


# ---------------------------------------------------------------------------- running the plan once per site

@dataclass
class Written:
    case: Case
    out: Path
    summary: dict
    manifest: dict
    site: SiteShapes
    waypoints: dict                               # sysid → Mission (from .waypoints)
    plans: dict                                   # sysid → Mission (from .plan)
    flights: dict                                 # sysid → Flight

    @property
    def head(self) -> dict:
        (h,) = [u for u in self.manifest["uavs"] if u["role"] == "head"]
        return h


def read_written(case: Case, out: Path, summary: dict) -> Written:
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    site = load_site_shapes(case.site, manifest["home"])
    wps, plans, flights = {}, {}, {}
    for u in manifest["uavs"]:
        wp = read_waypoints(out / u["file"])
        wps[u["sysid"]] = wp
        plans[u["sysid"]] = read_plan(out / u["plan_file"])
        home = wp.items[0]
        assert home.command == M.MAV_CMD_NAV_WAYPOINT and home.frame == M.MAV_FRAME_GLOBAL
        flights[u["sysid"]] = rebuild_flight(u["sysid"], wp, (home.lon_deg, home.lat_deg), site)
    return Written(case, out, summary, manifest, site, wps, plans, flights)


@pytest.fixture(scope="module", params=list(CASES))
def written(request, tmp_path_factory) -> Written:
    case = CASES[request.param]
    if not case.site.exists():
        pytest.skip(f"{case.site.name} is not there yet (examples/make_kawasaki_site.py makes it)")
    out = tmp_path_factory.mktemp(case.name) / "plan"
    rc, stdout, stderr = run_gcs("plan", "--area", str(case.site), "--out", str(out), "--json", *case.flags)
    assert rc == 0, stderr
    return read_written(case, out, json.loads(stdout))


# ---------------------------------------------------------------------------- the rules

def test_writes_a_mission_pair_per_uav_one_head_and_a_manifest(written):
    names = sorted(p.name for p in written.out.iterdir())
    uavs = written.manifest["uavs"]
    assert len(uavs) == 5                                   # default: a head and 4 tails
    assert [u["role"] for u in uavs].count("head") == 1 and {u["role"] for u in uavs} == {"head", "tail"}
    expected = {"manifest.json", "plan.geojson", "site.geojson"}
    expected |= {u["file"] for u in uavs} | {u["plan_file"] for u in uavs}
    assert set(names) == expected == {f"uav{u['sysid']}.waypoints" for u in uavs} | \
        {f"uav{u['sysid']}.plan" for u in uavs} | {"manifest.json", "plan.geojson", "site.geojson"}
    assert written.manifest["format"] == "gcs-plan/1"
    assert (written.out / "site.geojson").read_bytes() == written.case.site.read_bytes()


def test_waypoints_files_are_qgc_wpl_110_and_load_in_pymavlink(written):
    from pymavlink import mavwp

    for u in written.manifest["uavs"]:
        path = written.out / u["file"]
        lines = path.read_text(encoding="utf-8").splitlines()
        assert lines[0] == "QGC WPL 110"
        for k, line in enumerate(lines[1:]):
            f = line.split("\t")
            assert len(f) == 12 and int(f[0]) == k
            assert all(len(v.split(".")[1]) >= 7 for v in f[8:10]), line
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(path)) == len(lines) - 1 == len(written.waypoints[u["sysid"]].items)
        assert loader.wp(0).x == pytest.approx(u["launch"]["lat"], abs=1.5e-7)


def test_plan_files_hold_the_same_items_as_the_waypoints(written):
    for sysid, wp in written.waypoints.items():
        plan = written.plans[sysid]
        assert plan.autopilot == "ardupilot"
        assert [it.to_wire() for it in plan.flight_items] == list(wp.flight_items)
        assert (plan.home.x, plan.home.y) == (wp.items[0].x, wp.items[0].y)


def test_each_flight_climbs_at_its_launch_spot_and_lands_back_there(written):
    spots = []
    for u in written.manifest["uavs"]:
        fl = written.flights[u["sysid"]]
        v = fl.vertices_m
        assert v[0, 2] == 0.0 and v[-1, 2] == 0.0
        assert np.allclose(v[1, :2], v[0, :2]) and v[1, 2] > 0             # NAV_TAKEOFF: straight up
        assert np.allclose(v[-2, :2], v[-1, :2]) and v[-2, 2] > 0          # NAV_LAND: straight down
        assert np.hypot(*(v[-1, :2] - fl.launch_m)) < TOL_M               # on its own launch spot
        launch = written.site.local(u["launch"]["lon"], u["launch"]["lat"])[0]
        assert np.hypot(*(launch - fl.launch_m)) < TOL_M
        spots.append(fl.launch_m)
    spots = np.array(spots)
    d = np.linalg.norm(spots[:, None] - spots[None], axis=2) + np.eye(len(spots)) * 1e9
    assert d.min() >= DEFAULT_SEPARATION_M - TOL_M                       # no two UAVs share a spot


def test_cruise_altitudes_stay_inside_the_band(written):
    lo, hi = written.case.band_m
    assert (written.manifest["limits"]["alt_min_m"], written.manifest["limits"]["alt_max_m"]) == (lo, hi)
    for fl in written.flights.values():
        cruise = [alt for cmd, _e, _n, alt, _p in fl.nav if cmd != M.MAV_CMD_NAV_LAND]
        assert lo - 1e-3 <= min(cruise) and max(cruise) <= hi + 1e-3, (fl.sysid, min(cruise), max(cruise))
        airborne = fl.vertices_m[1:-1]
        assert airborne[:, 2].min() >= lo - 1e-3 and airborne[:, 2].max() <= hi + 1e-3


def test_every_sample_keeps_the_clearance_from_every_obstacle(written):
    clearance = DEFAULT_CLEARANCE_M
    assert written.manifest["limits"]["clearance_m"] == clearance
    site = written.site
    for fl in written.flights.values():
        pts = sample(fl.vertices_m)
        assert np.linalg.norm(np.diff(pts, axis=0), axis=1).max() <= 2.0
        d, gi = prism_distance_m(pts, site, clearance)
        assert d.size == 0 or d.min() >= clearance - TOL_M, \
            f"uav{fl.sysid}: {d.min():.2f} m from obstacle {gi[np.argmin(d)]}"
        # exact, for level segments (distance of the segment to the footprint) and vertical columns
        v = fl.vertices_m
        for p, q in zip(v[:-1], v[1:]):
            if abs(p[2] - q[2]) < 1e-9:
                line = shapely.linestrings([p[:2], q[:2]]) if np.any(p[:2] != q[:2]) else shapely.points(p[:2])
                near = shapely.STRtree(site.footprints).query(line, predicate="dwithin", distance=clearance)
                dh = shapely.distance(line, site.footprints[near])
                dv = np.maximum(0.0, p[2] - site.heights_m[near])
                assert np.all(np.hypot(dh, dv) >= clearance - TOL_M), f"uav{fl.sysid}: level segment {p} → {q}"
            elif np.allclose(p[:2], q[:2]):
                near = shapely.STRtree(site.footprints).query(shapely.points(p[:2]), predicate="dwithin",
                                                              distance=clearance)
                dh = shapely.distance(shapely.points(p[:2]), site.footprints[near])
                dv = np.maximum(0.0, min(p[2], q[2]) - site.heights_m[near])
                assert np.all(np.hypot(dh, dv) >= clearance - TOL_M), f"uav{fl.sysid}: column at {p[:2]}"


def test_no_flight_enters_a_no_fly_zone(written):
    site = written.site
    if len(site.nofly) == 0:
        pytest.skip("the site has no no-fly zone")
    tree = shapely.STRtree(site.nofly)
    for fl in written.flights.values():
        pts = shapely.points(sample(fl.vertices_m)[:, :2])
        assert tree.query(pts, predicate="intersects").size == 0, f"uav{fl.sysid}"
        v = fl.vertices_m[:, :2]
        moving = np.any(v[1:] != v[:-1], axis=1)
        tracks = shapely.linestrings(np.stack([v[:-1], v[1:]], axis=1)[moving])
        assert tree.query(tracks, predicate="intersects").size == 0, f"uav{fl.sysid}: ground track"


def test_every_tail_stays_within_a2a_range_of_the_head_at_every_nav_item(written):
    assert written.manifest["limits"]["a2a_range_m"] == pytest.approx(A2A_RANGE_M, abs=0.01)
    head = written.flights[written.head["sysid"]]
    for fl in written.flights.values():
        assert [c for c, *_ in fl.nav] == [c for c, *_ in head.nav]
        a = np.array([(e, n, z) for _c, e, n, z, _p in fl.nav])
        b = np.array([(e, n, z) for _c, e, n, z, _p in head.nav])
        assert np.linalg.norm(a - b, axis=1).max() <= A2A_RANGE_M, f"uav{fl.sysid}"


def test_paths_of_any_two_uavs_keep_the_minimum_separation(written):
    assert written.manifest["limits"]["min_separation_m"] == DEFAULT_SEPARATION_M
    flights = list(written.flights.values())
    for i, fi in enumerate(flights):
        for fj in flights[i + 1:]:
            a, b = fi.vertices_m, fj.vertices_m
            d = seg_seg_distance(a[:-1], a[1:], b[:-1], b[1:])
            assert d.min() >= DEFAULT_SEPARATION_M - TOL_M, f"uav{fi.sysid} / uav{fj.sysid}: {d.min():.3f} m"


def test_every_tail_flies_the_heads_route_shifted_by_its_offset_and_hovers_within_c3_at_the_hps(written):
    head = written.flights[written.head["sysid"]]
    hps = written.manifest["hovering_points"]
    dwell = written.manifest["mission"]["dwell_s"]
    reach = written.manifest["limits"]["a2a_range_m"] - written.manifest["limits"]["a2a_margin_m"]

    def track(fl):            # cruise items between the take-off and the way back above the launch spot
        body = [x for x in fl.nav if x[0] in NAV_MOVES]
        assert np.hypot(body[-1][1] - fl.launch_m[0], body[-1][2] - fl.launch_m[1]) < TOL_M
        return body[:-1]

    head_track = track(head)
    head_loiters = np.array([(e, n, z) for c, e, n, z, _p in head_track if c == M.MAV_CMD_NAV_LOITER_TIME])
    hp_m = np.column_stack([written.site.local([h["lon"] for h in hps], [h["lat"] for h in hps]),
                            [h["alt_m"] for h in hps]])
    assert len(head_loiters) == len(hps) >= 1
    assert np.abs(head_loiters - hp_m).max() < TOL_M                        # manifest order = visiting order
    loiter = np.array([c == M.MAV_CMD_NAV_LOITER_TIME for c, *_ in head_track])
    for u in written.manifest["uavs"]:
        fl = written.flights[u["sysid"]]
        t = track(fl)
        assert [c for c, *_ in t] == [c for c, *_ in head_track]
        off = np.array([u["offset_m"]["east"], u["offset_m"]["north"], u["offset_m"]["up"]])
        shift = np.array([x[1:4] for x in t]) - np.array([x[1:4] for x in head_track])
        assert np.abs(shift[~loiter] - off).max() < 2 * TOL_M, f"uav{u['sysid']}: not the head's route + offset"
        # at an HP: its own level, within r_ij - margin of the head (C3), the slot before and after
        assert np.abs(shift[loiter, 2] - off[2]).max() < TOL_M
        assert np.linalg.norm(shift[loiter], axis=1).max() <= reach + TOL_M
        assert all(p == dwell for c, *_r, p in t if c == M.MAV_CMD_NAV_LOITER_TIME)


def a2g_range_m(radio: dict) -> float:
    """d_jm of eq. (10) solved for d, from the manifest's radio parameters (our own arithmetic)."""
    p_w = 10 ** ((radio["gu_power_dbm"] - 30) / 10)
    noise_w = 10 ** ((radio["noise_dbm_hz"] - 30) / 10) * radio["bandwidth_hz"]
    spectral = 2 ** (radio["rate_threshold_bps"] / radio["bandwidth_hz"]) - 1
    return math.sqrt(p_w * 10 ** (radio["beta0_db"] / 10) / (noise_w * spectral))


def test_tails_serve_the_required_share_of_ground_users_as_flown(written):
    cov = written.manifest["coverage"]
    users = written.site.users_m
    assert cov["users"] == len(users) and cov["model"] == "flown"
    d_jm = a2g_range_m(written.manifest["radio"])
    tails = [u["sysid"] for u in written.manifest["uavs"] if u["role"] == "tail"]
    st = np.array([(e, n, z) for s in tails for c, e, n, z, _p in written.flights[s].nav
                   if c == M.MAV_CMD_NAV_LOITER_TIME])
    slant = np.sqrt(((users[:, None] - st[None, :, :2]) ** 2).sum(axis=2) + st[None, :, 2] ** 2).min(axis=1)
    served = int((slant <= d_jm).sum())
    assert cov["covered"] <= served                      # the manifest never claims more than is flown
    assert served >= math.ceil(cov["threshold"] * len(users) - 1e-9)
    by = {g["gu"]: g["sysid"] for g in cov["served_by"] if g["served"]}
    assert len(by) == cov["covered"] and set(by.values()) <= set(tails)


def test_json_summary_matches_the_written_files(written):
    s = written.summary
    assert sorted(s["files"]) == sorted(p.name for p in written.out.iterdir())
    assert s["hps"] == len(written.manifest["hovering_points"])
    assert s["items_per_uav"] == {f"uav{u['sysid']}": len(written.waypoints[u["sysid"]].items)
                                  for u in written.manifest["uavs"]}
    assert s["exact_steps"] <= s["route_steps"]
    assert s["separation_m"] >= DEFAULT_SEPARATION_M - TOL_M


def test_same_inputs_and_seed_give_byte_identical_directories(written, tmp_path):
    again = tmp_path / "again"
    rc, _out, err = run_gcs("plan", "--area", str(written.case.site), "--out", str(again), "--quiet",
                            *written.case.flags)
    assert rc == 0, err
    names = sorted(p.name for p in written.out.iterdir())
    assert sorted(p.name for p in again.iterdir()) == names
    for name in names:
        assert (again / name).read_bytes() == (written.out / name).read_bytes(), name


# ---------------------------------------------------------------------------- failures, PX4 (paper site)

PAPER = CASES["paper"].site


@pytest.mark.parametrize("flags", [("--tails", "8"), ("--threshold", "1", "--max-hps", "1")],
                         ids=["levels-do-not-fit-the-band", "coverage-unreachable"])
def test_an_impossible_plan_fails_with_one_error_line_and_writes_nothing(flags, tmp_path):
    out = tmp_path / "plan"
    rc, stdout, stderr = run_gcs("plan", "--area", str(PAPER), "--out", str(out), *flags)
    assert rc != 0 and stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("gcs: error: ") and "Traceback" not in stderr
    assert list(tmp_path.iterdir()) == []                  # no directory, no temporary left over


def test_a_failed_plan_leaves_an_existing_output_directory_untouched(tmp_path):
    out = tmp_path / "plan"
    out.mkdir()
    (out / "keep.txt").write_text("old plan")
    rc, _o, _e = run_gcs("plan", "--area", str(PAPER), "--out", str(out), "--tails", "8")
    assert rc != 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan"] and (out / "keep.txt").read_text() == "old plan"


def _imported(importer, path: Path) -> list[tuple]:
    data = importer.import_qgroundcontrol_mission(str(path))
    return [(it.command, it.frame, it.x, it.y, round(it.z, 3)) for it in data.mission_items]


def test_px4_output_has_no_home_item_and_imports_like_the_ardupilot_one(written, mavsdk_importers, tmp_path):
    if written.case.name != "paper":
        pytest.skip("run once, on the paper site")
    out = tmp_path / "px4"
    rc, _o, err = run_gcs("plan", "--area", str(PAPER), "--out", str(out), "--autopilot", "px4", "--quiet")
    assert rc == 0, err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["mission"]["autopilot"] == "px4"
    for u in manifest["uavs"]:
        plan = read_plan(out / u["plan_file"])
        wp = read_waypoints(out / u["file"], autopilot="px4")
        assert plan.autopilot == "px4" and plan.items[0].command == M.MAV_CMD_NAV_TAKEOFF
        assert wp.items[0].command == M.MAV_CMD_NAV_TAKEOFF
        assert [it.to_wire() for it in plan.items] == list(wp.items)
        ardu = written.waypoints[u["sysid"]].flight_items          # the same flight as the ArduPilot plan
        assert [(i.command, i.frame, i.x, i.y, i.z, i.params) for i in wp.items] == \
            [(i.command, i.frame, i.x, i.y, i.z, i.params) for i in ardu]
        px4 = _imported(mavsdk_importers["px4"], out / u["plan_file"])
        assert px4[0][0] == M.MAV_CMD_NAV_TAKEOFF and len(px4) == len(plan.items)
        ap = _imported(mavsdk_importers["ardupilot"], written.out / u["plan_file"])
        assert ap[0][0] == M.MAV_CMD_NAV_WAYPOINT and ap[1:] == px4        # ArduPilot: home item 0 first


# ---------------------------------------------------------------------------- the checker's own geometry

def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(5)
    p1, q1, p2, q2 = (rng.uniform(-10, 10, (6, 3)) for _ in range(4))
    q2[0] = p2[0] + [0.0, 0.0, 3.0]                                   # a vertical column
    q1[1] = p1[1] + 2.0 * (q2[1] - p2[1])                             # parallel segments
    exact = seg_seg_distance(p1, q1, p2, q2)
    t = np.linspace(0, 1, 801)[:, None]
    for i in range(6):
        a = p1[i] + t * (q1[i] - p1[i])
        for j in range(6):
            b = p2[j] + t * (q2[j] - p2[j])
            brute = np.linalg.norm(a[:, None] - b[None], axis=2).min()
            assert exact[i, j] <= brute + 1e-9 and exact[i, j] >= brute - 0.03


def test_prism_distance_is_horizontal_below_the_top_and_slanted_above():
    square = shapely.box(0, 0, 10, 10)
    site = SiteShapes(None, None, np.array([square], dtype=object), np.array([20.0]), np.array([], dtype=object),
                      np.zeros((0, 2)))
    pts = np.array([[13.0, 5.0, 5.0], [13.0, 5.0, 24.0], [5.0, 5.0, 30.0], [40.0, 5.0, 5.0]])
    d, gi = prism_distance_m(pts, site, 15.0)
    assert np.allclose(sorted(d), [3.0, 5.0, 10.0]) and set(gi) == {0}


def test_the_site_as_exported_plans_with_one_warning_per_repaired_footprint(tmp_path):
    """examples/kawasaki_raw_site.geojson keeps bd_demo.json's self-intersecting footprints: gcs plan
    repairs each with a warning naming it (the written files are checked by every rule above), and
    --strict refuses the site instead."""
    site = CASES["kawasaki_raw"]
    rc, stdout, stderr = run_gcs("plan", "--area", str(site.site), "--out", str(tmp_path / "p"), "--json",
                                 *site.flags)
    assert rc == 0, stderr
    warnings = json.loads(stdout)["warnings"]
    repaired = sorted(int(re.search(r"feature (\d+) \(obstacle\): invalid polygon", w).group(1))
                      for w in warnings if "repaired conservatively" in w)
    feats = json.loads(site.site.read_text(encoding="utf-8"))["features"]
    invalid = [i for i, f in enumerate(feats) if not shape(f["geometry"]).is_valid]
    assert repaired and set(repaired) <= set(invalid)
    rc, _out, err = run_gcs("plan", "--area", str(site.site), "--out", str(tmp_path / "q"), "--strict", *site.flags)
    assert rc == 2 and "invalid polygon: self-intersection" in err and not (tmp_path / "q").exists()
