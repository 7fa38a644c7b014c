"""Local frame (aeqd on home): round trips under 1 mm within 50 km, any latitude to ±84°, across ±180°."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod
from shapely.geometry import Polygon, box

from gcs.geo import ROUND_TRIP_RADIUS_M, LocalFrame, uniform_points

GEOD = Geod(ellps="WGS84")

lat0s = st.floats(-84.0, 84.0)
lon0s = st.floats(-180.0, 180.0)
near_dateline = st.one_of(st.floats(179.0, 180.0), st.floats(-180.0, -179.0))
offsets = st.lists(st.tuples(st.floats(-180.0, 180.0), st.floats(0.0, ROUND_TRIP_RADIUS_M)),
                   min_size=1, max_size=64)


def around(lat0, lon0, offs):
    """Points at geodesic (azimuth, distance) from the centre: (lon, lat, distance) arrays."""
    az, dist = np.array(offs).T
    lon, lat, _ = GEOD.fwd(np.full(len(az), lon0), np.full(len(az), lat0), az, dist)
    return lon, lat, dist


def round_trip_error_m(frame, lon, lat):
    e, n = frame.to_local(lon, lat)
    lon2, lat2 = frame.to_geodetic(e, n)
    assert np.all((-180 <= lon2) & (lon2 <= 180))
    return GEOD.inv(lon, lat, lon2, lat2)[2]


@settings(max_examples=60, deadline=None)
@given(lat0s, lon0s, offsets)
def test_round_trip_is_under_a_millimetre_within_50_km(lat0, lon0, offs):
    frame = LocalFrame(lat0, lon0)
    lon, lat, _ = around(lat0, lon0, offs)
    assert round_trip_error_m(frame, lon, lat).max() < 1e-3


@settings(max_examples=40, deadline=None)
@given(lat0s, near_dateline, offsets)
def test_round_trip_is_under_a_millimetre_across_the_antimeridian(lat0, lon0, offs):
    frame = LocalFrame(lat0, lon0)
    lon, lat, _ = around(lat0, lon0, offs)
    assert round_trip_error_m(frame, lon, lat).max() < 1e-3


@settings(max_examples=40, deadline=None)
@given(lat0s, lon0s, offsets)
def test_distance_from_home_is_the_geodesic_distance(lat0, lon0, offs):
    frame = LocalFrame(lat0, lon0)
    lon, lat, dist = around(lat0, lon0, offs)
    e, n = frame.to_local(lon, lat)
    np.testing.assert_allclose(np.hypot(e, n), dist, atol=1e-3)


@settings(max_examples=30, deadline=None)
@given(lat0s, near_dateline)
def test_points_either_side_of_the_antimeridian_are_neighbours(lat0, lon0):
    frame = LocalFrame(lat0, lon0)
    lon, lat, _ = GEOD.fwd([lon0, lon0], [lat0, lat0], [90.0, -90.0], [20_000.0, 20_000.0])
    e, n = frame.to_local(lon, lat)
    assert np.hypot(e[0] - e[1], n[0] - n[1]) == pytest.approx(40_000.0, rel=1e-3)
    assert e[0] > 0 > e[1]


def test_worst_round_trip_error_on_a_dense_sweep_is_nanometres():
    """Figure quoted in gcs/geo.py: sweep of centres to ±84° and across ±180°, 50 km rings."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for lat0 in (-84.0, -60.0, 0.0, 45.0, 84.0):
        for lon0 in (-180.0, -179.99, 0.0, 179.99):
            frame = LocalFrame(lat0, lon0)
            offs = np.column_stack([rng.uniform(-180, 180, 2000), rng.uniform(0, ROUND_TRIP_RADIUS_M, 2000)])
            lon, lat, _ = around(lat0, lon0, offs)
            worst = max(worst, round_trip_error_m(frame, lon, lat).max())
    assert worst < 1e-6


@settings(max_examples=30, deadline=None)
@given(lat0s, lon0s, st.floats(100.0, 20_000.0), st.floats(100.0, 20_000.0))
def test_geometry_round_trip_keeps_the_shape(lat0, lon0, w, h):
    frame = LocalFrame(lat0, lon0)
    local = box(-w / 2, -h / 3, w / 2, 2 * h / 3)
    back = frame.geometry_to_local(frame.geometry_to_geodetic(local))
    assert shapely.hausdorff_distance(local, back) < 1e-3
    assert back.area == pytest.approx(local.area, rel=1e-9)


def test_geometry_transform_is_vectorised_over_arrays():
    frame = LocalFrame(10.0, 20.0)
    geoms = np.array([box(0, 0, 10, 10), shapely.Point(5, 5)])
    out = frame.geometry_to_local(frame.geometry_to_geodetic(geoms))
    assert out.shape == (2,) and shapely.equals_exact(out, geoms, tolerance=1e-6).all()


def test_frame_accepts_numpy_scalars_and_rejects_bad_centres():
    frame = LocalFrame(np.float64(35.0), np.float32(139.0))
    assert type(frame.lat0) is float and frame.lon0 == 139.0
    assert abs(frame.to_local(139.0, 35.0)[0]) < 1e-9
    for lat, lon in ((91.0, 0.0), (0.0, 181.0), (float("nan"), 0.0)):
        with pytest.raises(ValueError):
            LocalFrame(lat, lon)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300))
def test_uniform_points_are_seeded_counted_and_inside(seed, n):
    region = Polygon([(0, 0), (1000, 0), (0, 1000)], [[(100, 100), (300, 100), (100, 300)]])
    a = uniform_points(region, n, np.random.default_rng(seed))
    b = uniform_points(region, n, np.random.default_rng(seed))
    assert a.shape == (n, 2)
    np.testing.assert_array_equal(a, b)
    assert shapely.contains_xy(region, a[:, 0], a[:, 1]).all()


def test_uniform_points_are_uniform():
    region = box(0, 0, 1000, 1000)
    pts = uniform_points(region, 40_000, np.random.default_rng(3))
    counts, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=4, range=[[0, 1000], [0, 1000]])
    assert np.abs(counts / counts.mean() - 1).max() < 0.08


@settings(max_examples=40, deadline=None)
@given(st.floats(-89.9, 89.9), lon0s, offsets)
def test_written_out_pipelines_are_the_operations_the_crs_search_finds(lat0, lon0, offs):
    """Same steps as from_crs resolves to; PROJ rounds the centre there (to ~1e-10°), so within 0.1 mm / 1e-9°."""
    from pyproj import CRS, Transformer

    from gcs.geo import aeqd_proj4, frame_pipelines
    crs = CRS.from_proj4(aeqd_proj4(lat0, lon0))
    fwd = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    inv = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    steps = [Transformer.from_pipeline(p).definition for p in frame_pipelines(lat0, lon0)]
    strip = lambda d: [w.split("=")[0] for w in d.split()]          # noqa: E731 - parameter names, in order
    assert strip(steps[0]) == strip(fwd.definition) and strip(steps[1]) == strip(inv.definition)
    frame = LocalFrame(lat0, lon0)
    lon, lat, _ = around(lat0, lon0, offs)
    e, n = frame.to_local(lon, lat)
    e2, n2 = fwd.transform(lon, lat)
    assert np.allclose(e, e2, rtol=0, atol=1e-4) and np.allclose(n, n2, rtol=0, atol=1e-4)
    lon3, lat3 = frame.to_geodetic(e, n)
    lon4, lat4 = inv.transform(e, n)
    dlon = (lon3 - lon4 + 180.0) % 360.0 - 180.0
    assert np.allclose(lat3, lat4, rtol=0, atol=1e-9) and np.allclose(dlon, 0.0, rtol=0, atol=1e-9)
