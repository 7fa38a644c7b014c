"""Terrain (issue 13.4): a DEM GeoTIFF (any CRS) makes the band and the clearance above the ground.

The synthetic DEMs (a ridge, a slope, a hill) are written here with rasterio; every acceptance check
reads the written .waypoints / .plan / manifest and samples the DEM with rasterio directly, with its
own pyproj + shapely geometry (tests/dem_helpers.py), never the planner's terrain code.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely.geometry import Polygon, mapping, shape

from dem_helpers import AEQD, dem_max_within, hill, ll, ridge, run, sample_dem, slope, write_dem
from gcs.site import load_site
from gcs.terrain import TerrainError, load_terrain

TO_LL = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)
CLEARANCE_M = 10.0
TOL_M = 0.05
SQUARE = Polygon([(0, 0), (2000, 0), (2000, 2000), (0, 2000)])
#: the ridge site: a 130 m ridge across the area, a 40 m building on its flank; band 60–250 m above ground
RIDGE = dict(base_m=200.0, top_m=130.0, east_m=1000.0, width_m=200.0)
# --fallback exact: qlutp* may not learn every leg of the many-layered ridge grid in 40 episodes; the
# manifest records the legs taken from the exact path (the terrain, not the learner, is tested here)
BAND = ("--alt-min", "60", "--alt-max", "250", "--fallback", "exact")
TOWER = shapely.box(1100, 800, 1150, 880)


def write_site(path: Path, home_m=(300.0, 300.0), obstacles=((TOWER, 40.0),), n_users=30) -> Path:
    users = np.random.default_rng(1).uniform(100, 1900, size=(n_users, 2))
    feats = [{"type": "Feature", "properties": {"role": "area"}, "geometry": mapping(ll(SQUARE))},
             {"type": "Feature", "properties": {"role": "home"}, "geometry": mapping(ll(shapely.Point(home_m)))}]
    feats += [{"type": "Feature", "properties": {"role": "user"}, "geometry": mapping(ll(shapely.Point(p)))}
              for p in users]
    feats += [{"type": "Feature", "properties": {"role": "obstacle", "height_m": h}, "geometry": mapping(ll(g))}
              for g, h in obstacles]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}), encoding="utf-8")
    return path


# ---------------------------------------------------------------- the flights, rebuilt independently

def flights_amsl(out: Path, dem: Path, flat: bool = False) -> dict[int, dict]:
    """Per UAV: its launch (lon, lat, AMSL) and the polyline flown as (lon, lat, AMSL) vertices.

    Item 0 (home) holds the launch spot and its elevation; frame-3 altitudes are above it; frame-10
    altitudes are above the ground below (sampled from the DEM at the waypoint); NAV_LAND descends at
    its position.  ``flat``: a plan made without the DEM (home item at 0 m): its altitudes are taken
    above the DEM at its launch spot, as the autopilot would fly them.  ``terrain_agl`` lists, for frame-10 missions, the altitude above ground of each vertex
    (the autopilot follows the ground between them).
    """
    result = {}
    for wp in sorted(out.glob("uav*.waypoints")):
        rows = [line.split("\t") for line in wp.read_text().splitlines()[1:]]
        home = rows[0]
        lat0, lon0, alt0 = float(home[8]), float(home[9]), float(home[10])
        if flat:
            alt0 = float(sample_dem(dem, np.array([[lon0, lat0]]))[0])
        verts, agl = [(lon0, lat0, alt0)], [0.0]
        for r in rows[1:]:
            frame, cmd = int(r[2]), int(r[3])
            if cmd not in (16, 19, 21, 22):            # WAYPOINT, LOITER_TIME, LAND, TAKEOFF
                continue
            lat, lon, alt = float(r[8]), float(r[9]), float(r[10])
            if frame == 3:
                z = alt0 + alt
            else:
                assert frame == 10, frame
                z = float(sample_dem(dem, np.array([[lon, lat]]))[0]) + alt
            if cmd == 22:
                verts.append((lon0, lat0, z))
                agl.append(z - alt0)
            elif cmd == 21:
                verts.append((lon, lat, verts[-1][2]))
                agl.append(agl[-1])
                verts.append((lon, lat, alt0))
                agl.append(0.0)
            else:
                verts.append((lon, lat, z))
                agl.append(alt if frame == 10 else math.nan)
        result[int(wp.stem[3:])] = {"launch": (lon0, lat0, alt0), "vertices": np.array(verts),
                                    "terrain_agl": np.array(agl) if frame == 10 else None}
    return result


def sampled_m(flight: dict, dem: Path, step_m: float = 2.0) -> np.ndarray:
    """(N, 3) east, north (aeqd metres), AMSL samples every ≤ step_m along the flight: straight legs, or
    for a terrain-frame mission the ground below plus the altitude above it interpolated along the leg."""
    vertices_ll, agl = flight["vertices"], flight["terrain_agl"]
    to_m = Transformer.from_crs("EPSG:4326", AEQD, always_xy=True)
    e, n = to_m.transform(vertices_ll[:, 0], vertices_ll[:, 1])
    v = np.column_stack([e, n, vertices_ll[:, 2]])
    out = [v[:1]]
    for k, (p, q) in enumerate(zip(v[:-1], v[1:])):
        m = max(1, int(math.ceil(np.linalg.norm(q - p) / step_m)))
        t = np.arange(1, m + 1)[:, None] / m
        pts = p + t * (q - p)
        if agl is not None and np.hypot(*(q - p)[:2]) > 1e-6:       # a terrain-following leg
            pts[:, 2] = sample_dem(dem, to_lonlat(pts)) + agl[k] + t[:, 0] * (agl[k + 1] - agl[k])
        out.append(pts)
    return np.vstack(out)


def to_lonlat(pts_m: np.ndarray) -> np.ndarray:
    lon, lat = TO_LL.transform(pts_m[:, 0], pts_m[:, 1])
    return np.column_stack([lon, lat])


def obstacle_tops(site_path: Path, dem: Path) -> list[tuple]:
    """(footprint in aeqd metres, top m AMSL = height + the highest DEM pixel under the footprint)."""
    to_m = Transformer.from_crs("EPSG:4326", AEQD, always_xy=True)
    out = []
    for f in json.loads(site_path.read_text())["features"]:
        if f["properties"]["role"] != "obstacle":
            continue
        g = shapely.transform(shape(f["geometry"]), lambda xy: np.column_stack(to_m.transform(xy[:, 0], xy[:, 1])))
        c = g.centroid
        ground = dem_max_within(dem, TO_LL.transform(c.x, c.y), math.dist(g.bounds[:2], g.bounds[2:]) / 2)
        out.append((g, f["properties"]["height_m"] + ground))
    return out


def clearance_violations(out: Path, site_path: Path, dem_file: Path, flat: bool = False) -> list[str]:
    """Every sample of every UAV: ≥ clearance above the DEM (the climb/descent column excepted below the
    clearance above the highest ground within the clearance of its spot) and from every obstacle prism."""
    bad = []
    for sysid, fl in flights_amsl(out, dem_file, flat).items():
        pts = sampled_m(fl, dem_file)
        lon0, lat0, _ = fl["launch"]
        ground = sample_dem(dem_file, to_lonlat(pts))
        column_top = dem_max_within(dem_file, (lon0, lat0), CLEARANCE_M) + CLEARANCE_M
        e0, n0 = Transformer.from_crs("EPSG:4326", AEQD, always_xy=True).transform(lon0, lat0)
        in_column = (np.hypot(pts[:, 0] - e0, pts[:, 1] - n0) < 0.05) & (pts[:, 2] < column_top)
        agl = pts[:, 2] - ground
        low = (agl < CLEARANCE_M - TOL_M) & ~in_column
        if low.any():
            k = int(np.flatnonzero(low)[0])
            bad.append(f"uav{sysid}: {agl[k]:.1f} m above the DEM at {pts[k].round(1)}")
        for g, top in obstacle_tops(site_path, dem_file):
            dh = shapely.distance(g, shapely.points(pts[:, :2]))
            d = np.hypot(dh, np.maximum(0.0, pts[:, 2] - top))
            if (d < CLEARANCE_M - TOL_M).any():
                bad.append(f"uav{sysid}: {d.min():.1f} m from the obstacle (top {top:.1f} m AMSL)")
    return bad


@pytest.fixture(scope="module")
def ridge_case(tmp_path_factory):
    d = tmp_path_factory.mktemp("ridge")
    dem_file = write_dem(d / "ridge.tif", ridge(**RIDGE))
    site = write_site(d / "site.geojson")
    rc, out, err = run("plan", "--area", str(site), "--dem", str(dem_file), "--out", str(d / "p"), "--json", *BAND)
    assert rc == 0, err
    return d, site, dem_file


def test_a_plan_over_a_ridge_keeps_the_clearance_above_the_dem_and_the_obstacle_tops(ridge_case):
    d, site, dem_file = ridge_case
    assert clearance_violations(d / "p", site, dem_file) == []
    # and the check is not vacuous: the same site planned as flat ground flies into the ridge
    rc, _out, err = run("plan", "--area", str(site), "--out", str(d / "flat"), "--quiet", *BAND)
    assert rc == 0, err
    flat = clearance_violations(d / "flat", site, dem_file, flat=True)
    assert any("above the DEM" in v for v in flat) and any("from the obstacle" in v for v in flat)


def test_every_uav_keeps_the_band_above_the_ground_below_its_cruise_points(ridge_case):
    d, _site, dem_file = ridge_case
    for sysid, fl in flights_amsl(d / "p", dem_file).items():
        cruise = fl["vertices"][2:-2]                     # between the climb and the descent
        agl = cruise[:, 2] - sample_dem(dem_file, cruise[:, :2])
        assert agl.min() >= 60.0 - TOL_M and agl.max() <= 250.0 + TOL_M, (sysid, agl.min(), agl.max())


def test_manifest_and_plan_home_carry_each_launch_spots_amsl_elevation(ridge_case):
    d, _site, dem_file = ridge_case
    man = json.loads((d / "p" / "manifest.json").read_text())
    assert man["terrain"]["dem"] == "dem.tif" and (d / "p" / "dem.tif").read_bytes() == dem_file.read_bytes()
    for u in man["uavs"]:
        ground = float(sample_dem(dem_file, np.array([[u["launch"]["lon"], u["launch"]["lat"]]]))[0])
        assert u["launch"]["alt_amsl_m"] == pytest.approx(ground, abs=0.5)
        plan = json.loads((d / "p" / u["plan_file"]).read_text())
        lat, lon, alt = plan["mission"]["plannedHomePosition"]
        assert alt == pytest.approx(u["launch"]["alt_amsl_m"], abs=0.01)


def test_on_a_slope_the_stacked_levels_keep_their_separation_whatever_each_spots_elevation(tmp_path):
    dem = write_dem(tmp_path / "slope.tif", slope(grade=0.08))
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, _out, err = run("plan", "--area", str(site), "--dem", str(dem), "--out", str(tmp_path / "p"), "--quiet",
                        "--alt-min", "60", "--alt-max", "300")
    assert rc == 0, err
    fl = flights_amsl(tmp_path / "p", dem)
    homes = sorted(f["launch"][2] for f in fl.values())
    assert homes[-1] - homes[0] > 2.0                       # the spots stand at different elevations
    levels = sorted(float(np.median(f["vertices"][2:-2, 2])) for f in fl.values())
    assert min(np.diff(levels)) >= 10.0 - TOL_M              # cruise levels (m AMSL) 10 m apart
    paths = [sampled_m(f, dem, 1.0) for f in fl.values()]
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            d = np.linalg.norm(paths[i][::3, None, :] - paths[j][None, ::3, :], axis=2).min()
            assert d >= 10.0 - 1.0, (i, j, d)


def least_separation_m(flights: dict, dem: Path) -> float:
    """Least distance between any two UAVs' flights sampled every metre (nearest samples)."""
    from scipy.spatial import cKDTree
    flown = [sampled_m(f, dem, 1.0) for f in flights.values()]
    return min(float(cKDTree(flown[j]).query(flown[i])[0].min())
               for i in range(len(flown)) for j in range(i + 1, len(flown)))


def as_terrain_following(flights: dict, dem: Path) -> dict:
    """The same items written as heights above the ground below each (frame 10), flown following the ground."""
    out = {}
    for k, f in flights.items():
        v = f["vertices"]
        out[k] = {**f, "terrain_agl": v[:, 2] - sample_dem(dem, v[:, :2])}
    return out


def test_alt_frame_terrain_writes_terrain_frame_items_above_the_ground_below(tmp_path):
    # a slope: along every leg the ground is linear, so following it flies the planned straight legs (a
    # curved ground may bring stacked UAVs together: the ridge test below); the written heights differ
    dem_file = write_dem(tmp_path / "slope.tif", slope(grade=0.06), crs="EPSG:4326")
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, _out, err = run("plan", "--area", str(site), "--dem", str(dem_file), "--out", str(tmp_path / "p"), "--quiet",
                        "--alt-min", "60", "--alt-max", "250", "--alt-frame", "terrain")
    assert rc == 0, err
    for wp in (tmp_path / "p").glob("uav*.waypoints"):
        rows = [r.split("\t") for r in wp.read_text().splitlines()[2:]]
        nav = [r for r in rows if int(r[3]) in (16, 19, 21, 22)]
        assert {int(r[2]) for r in nav} == {10}              # MAV_FRAME_GLOBAL_TERRAIN_ALT
        assert min(float(r[10]) for r in nav if int(r[3]) != 21) >= 60.0 - 10.0 - TOL_M
    assert clearance_violations(tmp_path / "p", site, dem_file) == []
    # every two UAVs, each following the ground along its legs, keep the minimum separation (1 m: the samples)
    assert least_separation_m(flights_amsl(tmp_path / "p", dem_file), dem_file) >= 10.0 - 1.0


def test_alt_frame_terrain_needs_a_dem(tmp_path):
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, _out, err = run("plan", "--area", str(site), "--out", str(tmp_path / "p"), "--alt-frame", "terrain")
    assert rc == 2 and err.count("\n") == 1 and "needs a DEM (--dem FILE.tif)" in err


def test_alt_frame_terrain_for_px4_is_refused_up_front(tmp_path):
    dem = write_dem(tmp_path / "slope.tif", slope())
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, _out, err = run("plan", "--area", str(site), "--dem", str(dem), "--out", str(tmp_path / "p"),
                        "--autopilot", "px4", "--alt-frame", "terrain")
    assert rc == 2 and err.count("\n") == 1 and "MAV_MISSION_UNSUPPORTED_FRAME" in err, err
    assert "--alt-frame relative" in err and not (tmp_path / "p").exists()


def test_the_dem_may_come_from_the_config_file(tmp_path):
    dem = write_dem(tmp_path / "flat.tif", lambda e, n: np.full_like(e, 35.0), crs="EPSG:3857")
    site = write_site(tmp_path / "s.geojson", obstacles=())
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[site]\ndem = "{dem}"\n')
    rc, _out, err = run("plan", "--area", str(site), "--config", str(cfg), "--out", str(tmp_path / "p"), "--quiet")
    assert rc == 0, err
    man = json.loads((tmp_path / "p" / "manifest.json").read_text())
    assert man["terrain"]["home_amsl_m"] == pytest.approx(35.0)


@pytest.mark.parametrize("crs", ["EPSG:32654", "EPSG:4326", "EPSG:3857"])
def test_the_dem_reads_the_same_ground_in_any_crs(tmp_path, crs):
    dem = write_dem(tmp_path / "r.tif", ridge(**RIDGE), crs=crs, pixel_m=5.0)
    site = load_site(write_site(tmp_path / "s.geojson"))
    t = load_terrain(dem, site.frame)
    e = np.linspace(-200, 1500, 30)
    n = np.linspace(-200, 1500, 30)
    truth = ridge(**RIDGE)(e + 300.0, n + 300.0)          # the site frame is centred on home (300, 300)
    assert np.abs(t.elevation_m(e, n) - truth).max() < 2.0
    assert t.home_amsl_m == pytest.approx(ridge(**RIDGE)(np.array(300.0), np.array(300.0)), abs=0.5)


def test_a_dem_that_does_not_cover_the_flight_is_refused_in_one_line(tmp_path):
    dem = write_dem(tmp_path / "small.tif", ridge(**RIDGE), half_m=900.0)
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, _out, err = run("plan", "--area", str(site), "--dem", str(dem), "--out", str(tmp_path / "p"), *BAND)
    assert rc == 2 and err.count("\n") == 1 and "does not cover" in err, err
    assert not (tmp_path / "p").exists()


def test_a_file_that_is_not_a_geotiff_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "dem.tif"
    bad.write_text("not a tiff")
    with pytest.raises(TerrainError, match="cannot read the DEM"):
        load_terrain(bad, load_site(write_site(tmp_path / "s.geojson")).frame)


def test_alt_frame_terrain_over_the_ridge_is_refused_where_the_ground_following_legs_converge(ridge_case):
    d, site, dem_file = ridge_case
    rc, _out, err = run("plan", "--area", str(site), "--dem", str(dem_file), "--out", str(d / "t"), "--quiet",
                        *BAND, "--alt-frame", "terrain")
    assert rc == 1 and err.count("\n") == 1 and "each following the ground, come" in err, err
    assert "swarm.min_separation_m = 10 m" in err and not (d / "t").exists()
    # warranted: the relative plan's items (the same route), written as heights above the ground below
    # and flown following the ground over the 130 m ridge, bring two UAVs within a few metres
    fl = flights_amsl(d / "p", dem_file)
    assert least_separation_m(fl, dem_file) >= 10.0 - 1.0             # as planned (frame 3): kept
    assert least_separation_m(as_terrain_following(fl, dem_file), dem_file) < 10.0 - 1.0


def test_the_review_checks_a_terrain_plan_against_its_dem_and_draws_the_ground(ridge_case, tmp_path):
    d, site, dem_file = ridge_case
    rc, out, _err = run("review", str(d / "p"), "--out", str(tmp_path / "r.html"))
    assert rc == 0, out
    assert "the ground and the obstacle heights beneath the track" in (tmp_path / "r.html").read_text()
    # the same site planned as flat ground, reviewed over the DEM (as if it had been made with it): refused
    flat = tmp_path / "flat"
    assert run("plan", "--area", str(site), "--out", str(flat), "--quiet", *BAND)[0] == 0
    man = json.loads((flat / "manifest.json").read_text())
    (flat / "dem.tif").write_bytes(dem_file.read_bytes())
    home = float(sample_dem(dem_file, np.array([[man["home"]["lon"], man["home"]["lat"]]]))[0])
    man["terrain"] = {"dem": "dem.tif", "source": "ridge.tif", "home_amsl_m": home, "alt_frame": "relative"}
    for u in man["uavs"]:
        g = float(sample_dem(dem_file, np.array([[u["launch"]["lon"], u["launch"]["lat"]]]))[0])
        u["launch"].update(alt_amsl_m=g, ground_above_home_m=g - home)
    (flat / "manifest.json").write_text(json.dumps(man))
    rc, out, _err = run("review", str(flat))
    assert rc == 1 and "obstacles      FAIL" in out, out


def test_gcs_site_dem_reports_the_ground_at_home_over_the_area_and_at_the_given_spots(tmp_path):
    dem = write_dem(tmp_path / "slope.tif", slope(grade=0.05))
    site = write_site(tmp_path / "s.geojson", obstacles=())
    cfg = tmp_path / "c.toml"
    cfg.write_text("[swarm]\ntails = 1\nlaunch_spots_m = [[0.0, 0.0], [100.0, 100.0]]\n")
    rc, out, err = run("site", str(site), "--dem", str(dem), "--config", str(cfg), "--json")
    assert rc == 0, err
    t = json.loads(out)["terrain"]
    man = json.loads(out)["home"]
    home = float(sample_dem(dem, np.array([[man["lon"], man["lat"]]]))[0])
    assert t["home_amsl_m"] == pytest.approx(home, abs=0.5)
    # the area's corners (aeqd metres) are its lowest and highest ground on the slope
    lo, hi = (float(sample_dem(dem, np.array([TO_LL.transform(c, c)]))[0]) for c in (0.0, 2000.0))
    assert t["area_amsl_m"]["min"] == pytest.approx(lo, abs=1.0) and t["area_amsl_m"]["max"] == pytest.approx(hi, abs=1.0)
    spot = float(sample_dem(dem, np.array([TO_LL.transform(400.0, 400.0)]))[0])     # home (300, 300) + (100, 100)
    assert t["launch_spots_amsl_m"][0] == pytest.approx(home, abs=0.5)
    assert t["launch_spots_amsl_m"][1] == pytest.approx(spot, abs=0.5)
    rc, text, _err = run("site", str(site), "--dem", str(dem))
    assert rc == 0 and f"home {t['home_amsl_m']:.1f} m AMSL" in text


def test_gcs_site_warns_when_the_dem_does_not_cover_what_gcs_plan_would_fly(tmp_path):
    dem = write_dem(tmp_path / "small.tif", ridge(**RIDGE), half_m=900.0)
    site = write_site(tmp_path / "s.geojson", obstacles=())
    rc, out, _err = run("site", str(site), "--dem", str(dem))
    assert rc == 0 and "warning: gcs plan will refuse this:" in out and "does not cover" in out
    rc, _out, err = run("site", str(site), "--dem", str(tmp_path / "missing.tif"))
    assert rc == 2 and err.count("\n") == 1 and "cannot read the DEM" in err
