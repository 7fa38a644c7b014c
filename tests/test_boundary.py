"""Home anywhere sensible and the flight boundary (issue 13.2 and 13.3).

Sites are built here in metres around (35 N, 139 E) and written as GeoJSON; every check reads the
written ``.waypoints`` and redoes the geometry with its own pyproj + shapely code.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import shapely
from pyproj import CRS, Transformer
from shapely.geometry import LineString, Polygon, mapping, shape

from dem_helpers import ll, run
from gcs.boundary import check_inside
from gcs.cli import main
from gcs.errors import SafetyError

ROOT = Path(__file__).resolve().parents[1]
LAT0, LON0 = 35.0, 139.0
AEQD = CRS.from_proj4(f"+proj=aeqd +lat_0={LAT0} +lon_0={LON0} +datum=WGS84 +units=m +no_defs")
TO_LL = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)
TO_M = Transformer.from_crs("EPSG:4326", AEQD, always_xy=True)
#: the L: two 3 km × 500 m arms meeting at the south-west corner (metres around (35 N, 139 E))
L_AREA = Polygon([(0, 0), (3000, 0), (3000, 500), (500, 500), (500, 3000), (0, 3000)])


def feature(role, geom, **props):
    return {"type": "Feature", "properties": {"role": role, **props}, "geometry": mapping(ll(geom))}


def write_site(path: Path, area, users_m, home_m=None, obstacles=()) -> Path:
    feats = [feature("area", area)] + [feature("user", shapely.Point(p)) for p in users_m]
    if home_m is not None:
        feats.append(feature("home", shapely.Point(home_m)))
    feats += [feature("obstacle", g, height_m=h) for g, h in obstacles]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}), encoding="utf-8")
    return path


def flown_points_m(out: Path, step_m: float = 2.0) -> dict[int, np.ndarray]:
    """Every UAV's flight rebuilt from its .waypoints (launch → items → land), sampled ≤ step_m, metres."""
    flights = {}
    for wp in sorted(out.glob("uav*.waypoints")):
        rows = [line.split("\t") for line in wp.read_text().splitlines()[1:]]
        pts = []
        for r in rows:
            cmd, lat, lon = int(r[3]), float(r[8]), float(r[9])
            if cmd in (16, 19, 21, 22) and (lat, lon) != (0.0, 0.0):   # WAYPOINT, LOITER_TIME, LAND, TAKEOFF
                pts.append(TO_M.transform(lon, lat))
        v = np.array(pts)
        samples = [v[:1]]
        for p, q in zip(v[:-1], v[1:]):
            n = max(1, int(math.ceil(np.linalg.norm(q - p) / step_m)))
            samples.append(p + (np.arange(1, n + 1)[:, None] / n) * (q - p))
        flights[int(wp.stem[3:])] = np.vstack(samples)
    return flights


@pytest.fixture(scope="module")
def l_site(tmp_path_factory) -> Path:
    rng = np.random.default_rng(3)
    north = np.column_stack([rng.uniform(50, 450, 12), rng.uniform(1500, 2950, 12)])    # north arm
    east = np.column_stack([rng.uniform(1500, 2950, 12), rng.uniform(50, 450, 12)])     # east arm
    return write_site(tmp_path_factory.mktemp("l") / "l.geojson", L_AREA, np.vstack([north, east]),
                      home_m=(250.0, 250.0))


# ---------------------------------------------------------------- the flight boundary (13.3)

def test_with_boundary_area_every_sampled_point_of_every_uav_lies_inside_the_l(l_site, tmp_path):
    rc, out, err = run("plan", "--area", str(l_site), "--out", str(tmp_path / "p"), "--json", "--boundary", "area")
    assert rc == 0, err
    flights = flown_points_m(tmp_path / "p")
    assert len(flights) == 5
    for sysid, pts in flights.items():
        inside = shapely.intersects_xy(L_AREA.buffer(0.05), pts[:, 0], pts[:, 1])   # 1e-7° storage ≈ 1 cm
        assert inside.all(), (sysid, pts[~inside][:3])
    man = json.loads((tmp_path / "p" / "manifest.json").read_text())
    fence = shape(man["boundary"]["polygon"])
    assert man["boundary"]["mode"] == "area"
    assert fence.buffer(1e-6).covers(ll(L_AREA).buffer(-1e-6))          # the geofence is the area (+ launch zone)
    assert json.loads(out)["warnings"] == []
    assert run("review", str(tmp_path / "p"))[0] == 0


def test_without_boundary_the_plan_warns_of_the_share_flown_outside_the_area(l_site, tmp_path):
    rc, out, err = run("plan", "--area", str(l_site), "--out", str(tmp_path / "p"), "--json")
    assert rc == 0, err
    (warning,) = [w for w in json.loads(out)["warnings"] if "outside the area" in w]
    share = float(re.match(r"(\d+) % of the flown distance lies outside the area", warning).group(1))
    flights = flown_points_m(tmp_path / "p", step_m=1.0)
    lines = [LineString(p) for p in flights.values()]
    measured = 100 * sum(shapely.difference(g, L_AREA).length for g in lines) / sum(g.length for g in lines)
    assert share > 5 and abs(share - measured) <= 1.0
    assert json.loads((tmp_path / "p" / "manifest.json").read_text())["boundary"] == {"mode": "none",
                                                                                      "polygon": None}


def test_boundary_in_metres_keeps_every_uav_within_the_grown_area(l_site, tmp_path):
    rc, _out, err = run("plan", "--area", str(l_site), "--out", str(tmp_path / "p"), "--quiet", "--boundary", "150")
    assert rc == 0, err
    grown = L_AREA.buffer(150.05)
    for sysid, pts in flown_points_m(tmp_path / "p").items():
        assert shapely.intersects_xy(grown, pts[:, 0], pts[:, 1]).all(), sysid


@pytest.mark.parametrize("value", ["inside", "-5", "nan"])
def test_a_bad_boundary_value_is_one_line_naming_the_flag(l_site, tmp_path, value):
    rc, _out, err = run("plan", "--area", str(l_site), "--out", str(tmp_path / "p"), "--boundary", value)
    assert rc == 2 and err.count("\n") == 1 and "site.boundary (--boundary)" in err, err


def test_boundary_default_is_stated_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--boundary area|M|none" in text and "none (default" in text


def test_a_segment_leaving_the_boundary_is_refused_with_the_uav_and_the_distance():
    fence = Polygon([(0, 0), (100, 0), (100, 100), (0, 100)])
    inside = np.array([[10.0, 10, 0], [10, 10, 50], [90, 90, 50]])
    check_inside([inside], fence, ["uav1 (head)"], "area")
    leaves = np.array([[10.0, 10, 0], [10, 10, 50], [130, 50, 50], [10, 10, 50]])
    with pytest.raises(SafetyError, match=r"uav2 \(tail\): the segment from east 10.0, north 10.0 m to east "
                                          r"130.0, north 50.0 m leaves the flight boundary .* by 30.0 m"):
        check_inside([inside, leaves], fence, ["uav1 (head)", "uav2 (tail)"], "area")


# ---------------------------------------------------------------- home outside the area (13.2)

SQUARE = Polygon([(0, 0), (2000, 0), (2000, 2000), (0, 2000)])


@pytest.mark.parametrize("home_m", [(1000.0, -150.0), (-400.0, 1000.0), (2650.0, 1300.0), (-300.0, -300.0)])
@pytest.mark.parametrize("boundary", ["none", "area"])
def test_a_home_150_to_650_m_outside_the_area_plans_and_passes_review(tmp_path, home_m, boundary):
    rng = np.random.default_rng(1)
    site = write_site(tmp_path / "s.geojson", SQUARE, rng.uniform(100, 1900, size=(30, 2)), home_m=home_m)
    rc, out, err = run("plan", "--area", str(site), "--out", str(tmp_path / "p"), "--json", "--boundary", boundary)
    assert rc == 0, err
    assert any("outside the area" in w for w in json.loads(out)["warnings"])
    assert run("review", str(tmp_path / "p"))[0] == 0
    home = np.array(home_m)
    for sysid, pts in flown_points_m(tmp_path / "p").items():   # takes off and lands near home
        assert np.linalg.norm(pts[0] - home) < 200 and np.linalg.norm(pts[-1] - home) < 200, sysid


def test_a_blocked_launch_row_names_what_blocks_it(tmp_path):
    """Home in a courtyard: a tall ring of building around it leaves no launch spot free."""
    courtyard = shapely.Point(1000, -300).buffer(400).difference(shapely.Point(1000, -300).buffer(30))
    rng = np.random.default_rng(1)
    site = write_site(tmp_path / "s.geojson", SQUARE, rng.uniform(100, 1900, size=(30, 2)), home_m=(1000, -300),
                      obstacles=[(courtyard, 500.0)])
    rc, _out, err = run("plan", "--area", str(site), "--out", str(tmp_path / "p"), "--quiet")
    assert rc != 0 and err.count("\n") == 1
    assert "launch row: every candidate bearing was refused" in err
    assert "stands within 10 m of obstacle feature 32" in err, err
