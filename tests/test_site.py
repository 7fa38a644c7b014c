"""Site input contract (docs/site-input.md): what load_site/parse_site accept, and every rejection."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod
from shapely.geometry import Polygon

from gcs.errors import ConfigError, SiteError
from gcs.site import load_site, parse_site

FIXTURES = Path(__file__).parent / "fixtures" / "sites"
GEOD = Geod(ellps="WGS84")


# ---------------------------------------------------------------- helpers

def rect(lon0, lat0, lon1, lat1):
    return [[lon0, lat0], [lon1, lat0], [lon1, lat1], [lon0, lat1], [lon0, lat0]]


def feat(props, geometry):
    return {"type": "Feature", "properties": props, "geometry": geometry}


def poly(*rings):
    return {"type": "Polygon", "coordinates": [list(r) for r in rings]}


def pt(lon, lat):
    return {"type": "Point", "coordinates": [lon, lat]}


AREA = feat({"role": "area"}, poly(rect(138.99, 34.99, 139.01, 35.01)))
HOME = feat({"role": "home"}, pt(139.0, 35.0))
USER = feat({"role": "user", "id": "u"}, pt(139.005, 35.005))
BUILDING = rect(139.002, 35.002, 139.0025, 35.0025)


def fc(*features):
    """A FeatureCollection: area (0), home (1), a user (2), then ``features`` from index 3."""
    return {"type": "FeatureCollection", "features": copy.deepcopy([AREA, HOME, USER, *features])}


def obstacle(**props):
    return feat({"role": "obstacle", **props}, poly(BUILDING))


def geodesic_area(ring):
    lons, lats = zip(*ring)
    return abs(GEOD.polygon_area_perimeter(lons, lats)[0])


def rejects(data, *fragments, **kw):
    with pytest.raises(SiteError) as err:
        parse_site(data, source="site.geojson", **kw)
    msg = str(err.value)
    assert msg.startswith("site.geojson: ") and "\n" not in msg
    for f in fragments:
        assert f in msg, msg
    return msg


# ---------------------------------------------------------------- accepted input

def test_minimal_fixture_loads_in_local_metres_centred_on_home():
    site = load_site(FIXTURES / "minimal.geojson")
    assert (site.home_lat, site.home_lon) == (35.0, 139.0)
    assert (site.frame.lat0, site.frame.lon0) == (35.0, 139.0)
    assert site.area.geom_type == "Polygon"
    assert site.area.area == pytest.approx(geodesic_area(rect(138.99, 34.99, 139.01, 35.01)), rel=1e-4)
    assert site.area.contains(site.area.centroid) and abs(site.area.centroid.x) < 10
    assert site.users.shape == (2, 2) and site.user_ids == ("a", "b")
    e, n = site.frame.to_local(139.005, 35.005)
    np.testing.assert_allclose(site.users[0], [e, n], atol=1e-9)
    (ob,) = site.obstacles
    assert (ob.index, ob.height_m, ob.name) == (2, 45.0, "tower")
    assert ob.footprint.area == pytest.approx(geodesic_area(BUILDING), rel=1e-4)
    assert [z.index for z in site.nofly] == [3] and site.nofly[0].name == "hospital"
    assert not site.users_generated


def test_users_array_is_read_only():
    site = load_site(FIXTURES / "minimal.geojson")
    assert not site.users.flags.writeable
    with pytest.raises(ValueError):
        site.users[0, 0] = 1.0


def test_users_outside_the_area_are_dropped_with_a_counting_warning():
    site = load_site(FIXTURES / "minimal.geojson")
    assert len(site.users) == 2
    (w,) = site.warnings
    assert "1 of 3 users lie outside the area and were dropped (feature 6)" in w


@pytest.mark.parametrize("props, height_m", [
    ({"height_m": 12.5}, 12.5),
    ({"height_m": 0}, 0.0),
    ({"height": "12"}, 12.0),
    ({"height": "12 m"}, 12.0),
    ({"height": "12.5m"}, 12.5),
    ({"height": 12.5}, 12.5),
    ({"building:levels": 4}, 12.0),
    ({"building:levels": "4"}, 12.0),
    ({"height_m": 30, "height": "99", "building:levels": 50}, 30.0),
    ({"height": None, "building:levels": 2}, 6.0),
])
def test_every_accepted_height_form(props, height_m):
    site = parse_site(fc(obstacle(**props)))
    assert site.obstacles[0].height_m == pytest.approx(height_m)


def test_osm_buildings_without_role_are_obstacles():
    site = load_site(FIXTURES / "osm_buildings.geojson")
    assert [o.height_m for o in site.obstacles] == [12.0, 12.0, 12.5, 12.5, 12.0, 12.0, 30.0]
    assert [o.index for o in site.obstacles] == list(range(2, 9))


def test_building_no_is_not_an_obstacle():
    site = parse_site(fc(feat({"building": "no", "height": 5}, poly(BUILDING))), source="site.geojson")
    assert site.obstacles == ()
    assert site.warnings == ("site.geojson: 1 feature with no properties.role and no building tag skipped (3)",)


def test_multipolygon_obstacle_keeps_its_disjoint_parts():
    a, b = rect(139.002, 35.002, 139.0025, 35.0025), rect(139.004, 35.004, 139.0045, 35.0045)
    site = parse_site(fc(feat({"role": "obstacle", "height_m": 9},
                              {"type": "MultiPolygon", "coordinates": [[a], [b]]})))
    fp = site.obstacles[0].footprint
    assert fp.geom_type == "MultiPolygon" and len(fp.geoms) == 2
    assert fp.area == pytest.approx(geodesic_area(a) + geodesic_area(b), rel=1e-4)


def test_a_user_inside_a_hole_of_the_area_is_outside():
    site = load_site(FIXTURES / "area_with_hole.geojson")
    assert len(site.area.interiors) == 1
    assert site.user_ids == ("outside-hole",)
    assert "1 of 2 users lie outside the area" in site.warnings[0]


def test_antimeridian_split_area_becomes_one_polygon_of_the_right_area():
    site = load_site(FIXTURES / "antimeridian.geojson")
    halves = [rect(179.99, -16.01, 180.0, -15.99), rect(-180.0, -16.01, -179.99, -15.99)]
    assert site.area.geom_type == "Polygon" and not site.area.interiors
    assert site.area.area == pytest.approx(sum(map(geodesic_area, halves)), rel=1e-6)
    minx, _, maxx, _ = site.area.bounds
    assert maxx == pytest.approx(-3 * minx, rel=1e-3)   # home at 179.995: 0.005° to the west edge, 0.015° east
    assert maxx - minx == pytest.approx(GEOD.inv(179.99, -16.0, -179.99, -16.0)[2], rel=1e-4)
    (ob,) = site.obstacles
    assert ob.footprint.geom_type == "Polygon"
    assert site.user_ids == ("east-half", "west-half") and not site.warnings


def test_antimeridian_split_with_unmatched_vertices_on_the_seam_is_one_polygon():
    west = [[179.99, -16.01], [180.0, -16.01], [180.0, -16.0], [180.0, -15.99], [179.99, -15.99],
            [179.99, -16.01]]
    east = rect(-180.0, -16.01, -179.99, -15.99)
    data = {"type": "FeatureCollection", "features": [
        feat({"role": "area"}, {"type": "MultiPolygon", "coordinates": [[west], [east]]}),
        feat({"role": "home"}, pt(-179.995, -16.0)), feat({"role": "user"}, pt(179.995, -16.0))]}
    site = parse_site(data)
    assert site.area.geom_type == "Polygon" and not site.area.interiors
    assert site.area.area == pytest.approx(geodesic_area(west) + geodesic_area(east), rel=1e-6)


def test_poisson_users_are_seeded_inside_the_area_and_read_only():
    data = fc()
    del data["features"][2]
    a = parse_site(data, users=200, seed=7)
    b = parse_site(copy.deepcopy(data), users=200, seed=7)
    c = parse_site(copy.deepcopy(data), users=200, seed=8)
    assert a.users.shape == (200, 2) and a.users_generated
    np.testing.assert_array_equal(a.users, b.users)
    assert not np.array_equal(a.users, c.users)
    assert not a.users.flags.writeable
    assert shapely.contains_xy(a.area, a.users[:, 0], a.users[:, 1]).all()
    assert a.user_ids[:2] == ("ppp0", "ppp1")


def test_poisson_users_avoid_the_holes_of_the_area():
    data = json.loads((FIXTURES / "area_with_hole.geojson").read_text())
    data["features"] = [f for f in data["features"] if f["properties"]["role"] != "user"]
    site = parse_site(data, users=500, seed=1)
    hole = Polygon(site.area.interiors[0])
    assert not shapely.contains_xy(hole, site.users[:, 0], site.users[:, 1]).any()


def test_home_from_the_argument_when_the_file_has_none():
    data = fc()
    del data["features"][1]
    site = parse_site(data, home=(35.001, 139.002))
    assert (site.home_lat, site.home_lon) == (35.001, 139.002)
    e, n = site.frame.to_local(139.002, 35.001)
    assert abs(e) < 1e-6 and abs(n) < 1e-6


def test_home_feature_wins_over_the_argument_with_a_warning():
    site = parse_site(fc(), home=(35.001, 139.002))
    assert (site.home_lat, site.home_lon) == (35.0, 139.0)
    assert any("--home ignored" in w for w in site.warnings)


def test_home_outside_the_area_is_a_warning_with_its_distance():
    data = fc()
    data["features"][1] = feat({"role": "home"}, pt(139.02, 35.0))
    site = parse_site(data, source="site.geojson")
    (w,) = site.warnings
    assert "home (feature 1) is" in w and "m outside the area" in w
    assert float(w.split(" is ")[1].split(" m ")[0]) == pytest.approx(912, rel=0.01)


# ---------------------------------------------------------------- rejections, one each

def test_rejects_a_file_that_is_not_json():
    with pytest.raises(SiteError, match=r"not_json\.geojson: not JSON: .* line 2 column"):
        load_site(FIXTURES / "not_json.geojson")


def test_rejects_a_missing_file():
    with pytest.raises(SiteError, match="no such file"):
        load_site(FIXTURES / "nope.geojson")


def test_rejects_json_that_is_not_a_feature_collection():
    rejects({"type": "Feature", "properties": {}, "geometry": None},
            "not a GeoJSON FeatureCollection", "wrap it")


def test_rejects_a_site_without_area():
    data = fc()
    del data["features"][0]
    rejects(data, "no feature has role 'area'")


def test_rejects_a_second_area():
    rejects(fc(AREA), "feature 3 (area): a second area (the first is feature 0)")


def test_rejects_a_second_home():
    rejects(fc(HOME), "feature 3 (home): a second home point (the first is feature 1)")


def test_rejects_a_self_intersecting_polygon():
    bowtie = [[139.002, 35.002], [139.003, 35.003], [139.003, 35.002], [139.002, 35.003], [139.002, 35.002]]
    msg = rejects(fc(feat({"role": "obstacle", "height_m": 5}, poly(bowtie))),
                  "feature 3 (obstacle): invalid polygon: self-intersection at [139.0025", "edges do not cross",
                  repair=False)
    assert "35.0025" in msg


def test_rejects_a_hole_outside_its_shell():
    ring = rect(139.002, 35.002, 139.003, 35.003)
    rejects(fc(feat({"role": "nofly"}, poly(ring, rect(139.004, 35.004, 139.0045, 35.0045)))),
            "feature 3 (nofly): invalid polygon: hole lies outside shell", repair=False)


def test_rejects_an_empty_polygon():
    rejects(fc(feat({"role": "nofly"}, {"type": "Polygon", "coordinates": []})),
            "feature 3 (nofly): Polygon is empty")


def test_rejects_a_ring_with_fewer_than_four_positions():
    rejects(fc(feat({"role": "nofly"}, poly(rect(139.002, 35.002, 139.003, 35.003)[:2] + [[139.002, 35.002]]))),
            "feature 3 (nofly), ring 0: has 3 positions")


def test_rejects_an_unclosed_ring():
    rejects(fc(feat({"role": "nofly"}, poly(rect(139.002, 35.002, 139.003, 35.003)[:-1] + [[139.0021, 35.002]]))),
            "feature 3 (nofly), ring 0: is not closed")


def test_rejects_a_zero_area_ring():
    line = [[139.002, 35.002], [139.003, 35.003], [139.003, 35.003], [139.002, 35.002]]
    rejects(fc(feat({"role": "nofly"}, poly(line))), "feature 3 (nofly): invalid polygon")


def test_rejects_coordinates_out_of_range():
    rejects(fc(feat({"role": "user"}, pt(200.0, 95.0))), "feature 3 (user): position [200, 95] is out of range")


def test_rejects_projected_metres_with_a_hint():
    rejects(fc(feat({"role": "user"}, pt(389234.5, 3873456.1))), "feature 3 (user)", "projected metres",
            "EPSG:4326")


def test_rejects_swapped_lat_lon_with_a_hint():
    rejects(fc(feat({"role": "user"}, pt(35.0, 139.0))), "feature 3 (user)", "latitude 139", "swap")


def test_rejects_a_nan_literal_in_the_file():
    with pytest.raises(SiteError, match=r"feature 2 \(user\): longitude NaN is not a finite number"):
        load_site(FIXTURES / "nan_coordinate.geojson")


def test_rejects_an_infinity_literal_in_the_file():
    with pytest.raises(SiteError, match=r"feature 2 \(obstacle\): height_m = Infinity is not a finite"):
        load_site(FIXTURES / "infinite_height.geojson")


def test_rejects_a_non_numeric_coordinate():
    rejects(fc(feat({"role": "user"}, pt("139.0", 35.0))), "feature 3 (user)", 'longitude "139.0" is not a number')


def test_rejects_a_negative_height():
    msg = rejects(fc(obstacle(height_m=-5)))
    assert msg == ("site.geojson: feature 3 (obstacle): height_m = -5 is negative; "
                   "give the height in metres above ground")


@pytest.mark.parametrize("props, shown", [({"height_m": "tall"}, 'height_m = "tall"'),
                                          ({"height": "12;15"}, 'height = "12;15"'),
                                          ({"height_m": True}, "height_m = true"),
                                          ({"building:levels": "4 m"}, 'building:levels = "4 m"')])
def test_rejects_a_non_numeric_height(props, shown):
    rejects(fc(obstacle(**props)), "feature 3 (obstacle)", shown, "is not a number")


def test_rejects_an_obstacle_without_height():
    rejects(fc(obstacle()), "feature 3 (obstacle): has no height")


def test_rejects_home_inside_an_obstacle():
    data = fc(feat({"role": "obstacle", "height_m": 10, "name": "hall"},
                   poly(rect(138.999, 34.999, 139.001, 35.001))))
    rejects(data, "home (feature 1) lies inside obstacle feature 3 ('hall')", "move home")


def test_rejects_home_inside_a_nofly_zone():
    rejects(fc(feat({"role": "nofly"}, poly(rect(138.999, 34.999, 139.001, 35.001)))),
            "home (feature 1) lies inside no-fly zone feature 3")


def test_rejects_home_argument_inside_an_obstacle():
    data = fc(feat({"role": "obstacle", "height_m": 10}, poly(BUILDING)))
    del data["features"][1]
    rejects(data, "home (--home 35.0022000,139.0022000) lies inside obstacle feature 2", home=(35.0022, 139.0022))


def test_rejects_an_unknown_role():
    rejects(fc(feat({"role": "tree"}, pt(139.0, 35.0))), "feature 3: unknown role 'tree'", "area, user")


def test_skips_a_feature_without_role_or_building_tag():
    site = parse_site(fc(feat({"name": "x"}, pt(139.0, 35.0))), source="site.geojson")
    assert "1 feature with no properties.role and no building tag skipped (3)" in site.warnings[0]


def test_rejects_a_wrong_geometry_for_the_role():
    rejects(fc(feat({"role": "nofly"}, pt(139.0, 35.0))), "feature 3 (nofly): geometry is 'Point'",
            "needs a Polygon")


def test_rejects_a_site_without_users_and_without_users_n():
    data = fc()
    del data["features"][2]
    rejects(data, "no users", "--users N")


def test_rejects_users_n_when_the_file_has_users():
    rejects(fc(), "has 1 user features and users = 5", users=5)


def test_rejects_a_site_whose_users_are_all_outside():
    data = fc()
    data["features"][2] = feat({"role": "user"}, pt(139.02, 35.0))
    rejects(data, "all 1 users lie outside the area (feature 0)")


def test_rejects_a_site_without_home():
    data = fc()
    del data["features"][1]
    rejects(data, "no home", "--home LAT,LON")


def test_rejects_a_coordinate_far_from_home():
    rejects(fc(feat({"role": "user"}, pt(141.0, 35.0))), "feature 3 (user): position [141.0000000, 35.0000000]",
            "km from home", "within 100 km")


def test_rejects_a_projected_crs_member():
    data = fc()
    data["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32654"}}
    rejects(data, "declares crs", "EPSG:4326")


def test_accepts_a_crs84_crs_member():
    data = fc()
    data["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    assert parse_site(data).area.area > 0


@pytest.mark.parametrize("users", [0, -3, True, 2.5])
def test_rejects_a_bad_users_count(users):
    data = fc()
    del data["features"][2]
    with pytest.raises(ConfigError, match="users"):
        parse_site(data, users=users)


def test_rejection_exit_code_is_that_of_an_input_error():
    with pytest.raises(SiteError) as err:
        parse_site(fc(obstacle(height_m=-1)))
    assert err.value.exit_code == 2


def test_repair_mends_an_invalid_obstacle_by_default_with_a_warning_and_keeps_its_area():
    bowtie = [[139.002, 35.002], [139.003, 35.003], [139.003, 35.002], [139.002, 35.003], [139.002, 35.002]]
    data = fc(feat({"role": "obstacle", "height_m": 5}, poly(bowtie)))
    site = parse_site(data, source="site.geojson")
    fp = site.obstacles[0].footprint
    assert fp.is_valid and fp.geom_type == "MultiPolygon" and len(fp.geoms) == 2
    assert any("feature 3 (obstacle): invalid polygon (self-intersection at [139.0025" in w for w in site.warnings)


def test_repair_never_mends_the_area():
    data = fc()
    data["features"][0] = feat({"role": "area"}, poly([[138.99, 34.99], [139.01, 35.01], [139.01, 34.99],
                                                       [138.99, 35.01], [138.99, 34.99]]))
    with pytest.raises(SiteError, match=r"feature 0 \(area\): invalid polygon: self-intersection"):
        parse_site(data, repair=True)


@settings(max_examples=40, deadline=None)
@given(st.floats(-84.0, 84.0),
       st.one_of(st.floats(-180.0, 180.0), st.floats(179.95, 180.0), st.floats(-180.0, -179.95)),
       st.floats(0.001, 0.05), st.integers(0, 2**31))
def test_users_round_trip_to_their_degrees_anywhere(lat, lon, half_deg, seed):
    """Property: a square area around home, users inside it; local metres map back to the input degrees."""
    rng = np.random.default_rng(seed)
    wrap = lambda x: (x + 180.0) % 360.0 - 180.0  # noqa: E731
    lon0, lon1 = lon - half_deg, lon + half_deg
    lat0, lat1 = lat - half_deg, lat + half_deg
    user_ll = np.column_stack([wrap(rng.uniform(lon0, lon1, 20) * 0.98 + lon * 0.02),
                               rng.uniform(lat0, lat1, 20) * 0.98 + lat * 0.02])
    if lon0 < -180 or lon1 > 180:   # RFC 7946 §3.1.9: split the area at the antimeridian
        cut = 180.0 if lon1 > 180 else -180.0
        a = rect(lon0 if cut > 0 else lon0 + 360, lat0, 180.0, lat1)
        b = rect(-180.0, lat0, lon1 - 360 if cut > 0 else lon1, lat1)
        area_geom = {"type": "MultiPolygon", "coordinates": [[a], [b]]}
    else:
        area_geom = poly(rect(lon0, lat0, lon1, lat1))
    data = {"type": "FeatureCollection", "features": [
        feat({"role": "area"}, area_geom), feat({"role": "home"}, pt(lon, lat)),
        *[feat({"role": "user"}, pt(float(x), float(y))) for x, y in user_ll]]}
    site = parse_site(data)
    assert site.area.geom_type == "Polygon" and len(site.users) == 20 and not site.warnings
    back = site.frame.local_to_lonlat(site.users)
    d = GEOD.inv(user_ll[:, 0], user_ll[:, 1], back[:, 0], back[:, 1])[2]
    assert d.max() < 1e-3
