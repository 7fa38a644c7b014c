"""Site input as it comes (issue 13.1): repairs, --strict, Point obstacles, MultiPoint users, skipped
features and role aliases."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from gcs.cli import main
from gcs.errors import SiteError
from gcs.geojson import DEFAULT_POINT_RADIUS_M
from gcs.repair import conservative_repair
from gcs.site import parse_site

AREA = {"type": "Feature", "properties": {"role": "area"},
        "geometry": {"type": "Polygon", "coordinates": [[[138.99, 34.99], [139.01, 34.99], [139.01, 35.01],
                                                          [138.99, 35.01], [138.99, 34.99]]]}}
HOME = {"type": "Feature", "properties": {"role": "home"}, "geometry": {"type": "Point", "coordinates": [139.0, 35.0]}}
USER = {"type": "Feature", "properties": {"role": "user", "id": "u"},
        "geometry": {"type": "Point", "coordinates": [139.005, 35.005]}}
BOWTIE = [[139.002, 35.002], [139.003, 35.003], [139.003, 35.002], [139.002, 35.003], [139.002, 35.002]]


def feat(props, geometry):
    return {"type": "Feature", "properties": props, "geometry": geometry}


def fc(*features):
    return {"type": "FeatureCollection", "features": copy.deepcopy([AREA, HOME, USER, *features])}


def square(lon, lat, d=0.0005):
    return {"type": "Polygon", "coordinates": [[[lon, lat], [lon + d, lat], [lon + d, lat + d], [lon, lat + d],
                                                [lon, lat]]]}


# ---------------------------------------------------------------- role aliases, skipped features

@pytest.mark.parametrize("spelling, role", [("no-fly", "nofly"), ("no_fly", "nofly"), ("nofly", "nofly"),
                                            ("No-Fly", "nofly"), ("building", "obstacle"),
                                            ("obstacle", "obstacle"), (" Building ", "obstacle")])
def test_common_role_spellings_are_aliases(spelling, role):
    site = parse_site(fc(feat({"role": spelling, "height_m": 7}, square(139.002, 35.002))))
    assert len(site.obstacles if role == "obstacle" else site.nofly) == 1
    assert site.warnings == ()


@pytest.mark.parametrize("typo", ["obstacles", "no fly zone", "nfz", "buildings", 3])
def test_an_unrecognised_role_is_still_an_error(typo):
    with pytest.raises(SiteError, match="feature 3: unknown role"):
        parse_site(fc(feat({"role": typo, "height_m": 7}, square(139.002, 35.002))))


def test_features_without_role_or_building_tag_are_skipped_with_one_counted_warning():
    road = feat({"highway": "primary"}, {"type": "LineString", "coordinates": [[139.0, 35.0], [139.01, 35.01]]})
    site = parse_site(fc(road, feat({"building": "yes", "height": 9}, square(139.002, 35.002)), road,
                         feat({"landuse": "grass"}, square(139.004, 35.004)), feat({}, None)), source="osm.geojson")
    assert [o.index for o in site.obstacles] == [4]
    assert site.warnings == ("osm.geojson: 4 features with no properties.role and no building tag skipped "
                             "(3, 5, 6, 7)",)


# ---------------------------------------------------------------- Point obstacles, MultiPoint users

def _local_centre(site, lon, lat):
    e, n = site.frame.to_local(lon, lat)
    return Point(float(e), float(n))


@pytest.mark.parametrize("props, radius", [({"height_m": 40}, DEFAULT_POINT_RADIUS_M),
                                           ({"height_m": 40, "radius_m": 12.5}, 12.5),
                                           ({"role": "building", "height": "40 m", "radius_m": 1}, 1.0)])
def test_a_point_obstacle_stands_on_a_disc_of_its_radius(props, radius):
    props = {"role": "obstacle", **props}
    site = parse_site(fc(feat(props, {"type": "Point", "coordinates": [139.003, 35.003]})))
    (mast,) = site.obstacles
    assert mast.height_m == 40.0
    c = _local_centre(site, 139.003, 35.003)
    # the polygon contains the whole disc (circumscribes it) and is not much larger
    assert mast.footprint.contains(c.buffer(radius - 1e-6, quad_segs=256))
    assert c.distance(mast.footprint.exterior) == pytest.approx(radius, rel=0.01)
    assert math.pi * radius ** 2 < mast.footprint.area < 1.01 * math.pi * radius ** 2


def test_a_multipoint_obstacle_is_one_disc_per_point():
    site = parse_site(fc(feat({"role": "obstacle", "height_m": 30},
                              {"type": "MultiPoint", "coordinates": [[139.003, 35.003], [139.004, 35.003]]})))
    fp = site.obstacles[0].footprint
    for lon in (139.003, 139.004):
        assert fp.contains(_local_centre(site, lon, 35.003).buffer(DEFAULT_POINT_RADIUS_M - 1e-6, quad_segs=64))


@pytest.mark.parametrize("props, needle", [({"radius_m": -2, "height_m": 5}, "radius_m = -2 is not a positive"),
                                           ({"radius_m": "big", "height_m": 5}, 'radius_m = "big"'),
                                           ({"radius_m": 3}, "has no height")])
def test_a_bad_point_obstacle_is_refused_naming_it(props, needle):
    with pytest.raises(SiteError, match="feature 3 \\(obstacle\\)") as err:
        parse_site(fc(feat({"role": "obstacle", **props}, {"type": "Point", "coordinates": [139.003, 35.003]})))
    assert needle in str(err.value)


def test_multipoint_users_are_one_user_per_point():
    multi = feat({"role": "user", "id": "qgis"}, {"type": "MultiPoint", "coordinates": [
        [139.001, 35.001], [139.002, 35.001], [139.05, 35.05], [139.003, 35.001]]})
    site = parse_site(fc(multi), source="s.geojson")
    assert site.user_ids == ("u", "qgis.0", "qgis.1", "qgis.3")
    assert len(site.users) == 4
    assert site.warnings == ("s.geojson: 1 of 5 users lie outside the area and were dropped (feature 3)",)


def test_an_empty_multipoint_of_users_is_refused():
    with pytest.raises(SiteError, match="feature 3 \\(user\\): MultiPoint is empty"):
        parse_site(fc(feat({"role": "user"}, {"type": "MultiPoint", "coordinates": []})))


# ---------------------------------------------------------------- repairs and --strict

def test_each_repair_is_a_warning_naming_the_feature():
    site = parse_site(fc(feat({"role": "obstacle", "height_m": 5}, {"type": "Polygon", "coordinates": [BOWTIE]}),
                         feat({"role": "nofly"}, {"type": "Polygon", "coordinates": [BOWTIE]})), source="s.geojson")
    assert len(site.warnings) == 2
    assert site.warnings[0].startswith("s.geojson: feature 3 (obstacle): invalid polygon (self-intersection")
    assert site.warnings[1].startswith("s.geojson: feature 4 (nofly): invalid polygon (self-intersection")
    assert all("repaired conservatively" in w for w in site.warnings)


def test_strict_refuses_instead_of_repairing():
    with pytest.raises(SiteError, match="feature 3 \\(obstacle\\): invalid polygon: self-intersection"):
        parse_site(fc(feat({"role": "obstacle", "height_m": 5}, {"type": "Polygon", "coordinates": [BOWTIE]})),
                   repair=False)


def test_the_area_is_never_repaired():
    data = fc()
    data["features"][0]["geometry"]["coordinates"] = [[[138.99, 34.99], [139.01, 35.01], [139.01, 34.99],
                                                      [138.99, 35.01], [138.99, 34.99]]]
    with pytest.raises(SiteError, match="feature 0 \\(area\\): invalid polygon: self-intersection"):
        parse_site(data)


@pytest.mark.parametrize("command", ["site", "plan"])
def test_strict_flag_makes_both_commands_refuse(tmp_path, capsys, command):
    path = tmp_path / "s.geojson"
    path.write_text(json.dumps(fc(feat({"role": "obstacle", "height_m": 5},
                                       {"type": "Polygon", "coordinates": [BOWTIE]}))))
    argv = ["site", str(path)] if command == "site" else ["plan", "--area", str(path), "--out",
                                                           str(tmp_path / "out")]
    assert main(argv + ["--strict"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "feature 3 (obstacle): invalid polygon: self-intersection" in err
    assert not (tmp_path / "out").exists()


def test_site_command_reports_the_repair_as_a_warning(tmp_path, capsys):
    path = tmp_path / "s.geojson"
    path.write_text(json.dumps(fc(feat({"role": "obstacle", "height_m": 5},
                                       {"type": "Polygon", "coordinates": [BOWTIE]}))))
    assert main(["site", str(path)]) == 0
    out = capsys.readouterr().out
    assert "warning: " in out and "feature 3 (obstacle): invalid polygon (self-intersection" in out


# ---------------------------------------------------------------- the conservative-repair property

def _winding_numbers(ring: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Winding number of the closed polyline ``ring`` around each point (sum of signed angles)."""
    a = ring[:-1][None, :, :] - pts[:, None, :]
    b = ring[1:][None, :, :] - pts[:, None, :]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = (a * b).sum(axis=2)
    return np.rint(np.arctan2(cross, dot).sum(axis=1) / (2 * np.pi)).astype(int)


def _crossings(ring: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Number of ring edges a ray due east of each point crosses (even-odd rule)."""
    p, q = ring[:-1][None], ring[1:][None]
    x, y = pts[:, None, 0], pts[:, None, 1]
    straddle = (p[..., 1] > y) != (q[..., 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = p[..., 0] + (y - p[..., 1]) * (q[..., 0] - p[..., 0]) / (q[..., 1] - p[..., 1])
    return (straddle & (xc > x)).sum(axis=1)


_corner = st.tuples(st.integers(0, 40), st.integers(0, 40))


@settings(max_examples=150, deadline=None)
@given(st.lists(_corner, min_size=3, max_size=9), st.integers(0, 2**31))
def test_the_repaired_footprint_contains_every_point_any_reading_of_the_ring_encloses(corners, seed):
    """Property: for a random (often self-intersecting) ring, every point inside under the non-zero
    winding rule, the even-odd rule or GEOS's make_valid lies in the repaired footprint."""
    ring = np.array(corners + [corners[0]], dtype=float) * 2.5
    part = Polygon(ring)
    fixed = conservative_repair(part)
    rng = np.random.default_rng(seed)
    lo, hi = ring.min(axis=0) - 1, ring.max(axis=0) + 1
    pts = np.vstack([rng.uniform(lo, hi, size=(400, 2)),
                     np.array([[x, y] for x in np.arange(lo[0], hi[0], 1.37) for y in np.arange(lo[1], hi[1], 1.37)])])
    on_edge = shapely.distance(shapely.LineString(ring), shapely.points(pts)) < 1e-6
    pts = pts[~on_edge]
    enclosed = (_winding_numbers(ring, pts) != 0) | (_crossings(ring, pts) % 2 == 1)
    made_valid = shapely.make_valid(part)
    enclosed |= shapely.intersects_xy(made_valid, pts[:, 0], pts[:, 1]) & (made_valid.area > 0)
    if fixed is None:
        assert not enclosed.any()
        return
    assert fixed.is_valid and fixed.geom_type in ("Polygon", "MultiPolygon")
    inside = shapely.intersects_xy(fixed, pts[:, 0], pts[:, 1])
    assert inside[enclosed].all(), pts[enclosed & ~inside][:5]


def test_the_repair_fills_the_centre_of_a_pentagram_that_make_valid_leaves_out():
    star = [(math.sin(4 * math.pi * k / 5) * 10, math.cos(4 * math.pi * k / 5) * 10) for k in range(6)]
    fixed = conservative_repair(Polygon(star))
    assert fixed.contains(Point(0, 0)) and fixed.is_valid
