"""``--alt-frame terrain`` (issue 13.4): legs that follow the ground are rechecked for separation.

The autopilot holds the height above the ground along each terrain-frame leg, so over a ridge two
stacked UAVs' legs may converge.  Here two crossing legs are flown over a synthetic ridge (where the
crossing UAVs come closer than the minimum separation: refused) and a plane slope (where following
the ground is flying straight: passed).  The expected flights are rebuilt independently: the DEM read
with rasterio at every metre, the height above it interpolated along the leg, pyproj for the frames.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely.geometry import mapping

from dem_helpers import AEQD, ll, ridge, sample_dem, slope, write_dem
from gcs.errors import SafetyError
from gcs.site import load_site
from gcs.terrain import attach_terrain, load_terrain
from gcs.terrain_follow import check_separation, followed_flight

MIN_SEP_M = 10.0
TO_LL = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)
# two legs (aeqd metres, height above the ground below at each end), each flown out and back from a spot
# at its first end: A east–west across the ridge at 100 m, B along the ridge's crest, planned 12 m above A
A = ((-400.0, 0.0), (400.0, 0.0))
B = ((0.0, -400.0), (0.0, 400.0))


def _site(tmp_path):
    area = shapely.box(-500, -500, 500, 500)
    feats = [{"type": "Feature", "properties": {"role": "area"}, "geometry": mapping(ll(area))},
             {"type": "Feature", "properties": {"role": "home"}, "geometry": mapping(ll(shapely.Point(-450, -450)))},
             {"type": "Feature", "properties": {"role": "user"}, "geometry": mapping(ll(shapely.Point(10, 10)))}]
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}), encoding="utf-8")
    return load_site(path)


def _own_flight(dem, ends_m, agl_ends):
    """(N, 3) aeqd east, north, AMSL every metre of the out-and-back leg, the heights above the DEM
    interpolated along it (the take-off column and the landing are far from the other leg)."""
    (p, q), (hp, hq) = np.array(ends_m), agl_ends
    t = np.linspace(0.0, 1.0, int(np.hypot(*(q - p))) + 1)
    xy = np.vstack([p + t[:, None] * (q - p), q + t[:, None] * (p - q)])
    agl = np.concatenate([hp + t * (hq - hp), hq + t * (hp - hq)])
    lon, lat = TO_LL.transform(xy[:, 0], xy[:, 1])
    return np.column_stack([xy, sample_dem(dem, np.column_stack([lon, lat])) + agl])


def _own_separation(fa, fb) -> float:
    from scipy.spatial import cKDTree
    return float(cKDTree(fb).query(fa)[0].min())


def _planner_flight(site, ends_m, agl_ends):
    lon, lat = TO_LL.transform(*np.array(ends_m).T)
    (p, q) = site.frame.lonlat_to_local(np.column_stack([lon, lat]))
    written = np.array([[*p, agl_ends[0]], [*q, agl_ends[1]], [*p, agl_ends[0]]])
    return followed_flight(site, p, written, (agl_ends[0], agl_ends[0]))


def _heights(dem_fn, ends_m, z_planned):
    """Terrain-frame heights written for a leg planned level at z m AMSL (above the ground at each end)."""
    return tuple(z_planned - float(dem_fn(np.array(e), np.array(n))) for e, n in ends_m)


@pytest.mark.parametrize("ground, refused", [(ridge(base_m=100.0, top_m=20.0, east_m=0.0, width_m=60.0), True),
                                             (slope(base_m=100.0, grade=0.08), False)])
def test_crossing_legs_that_follow_the_ground_keep_or_lose_their_separation(tmp_path, ground, refused):
    dem = write_dem(tmp_path / "dem.tif", ground, half_m=1000.0, pixel_m=5.0)
    site = _site(tmp_path)
    site = attach_terrain(site, load_terrain(dem, site.frame))
    za, zb = 200.0, 212.0                                  # planned levels, m AMSL: 12 m apart
    ha, hb = _heights(ground, A, za), _heights(ground, B, zb)
    own = _own_separation(_own_flight(dem, A, ha), _own_flight(dem, B, hb))
    flights = [_planner_flight(site, A, ha), _planner_flight(site, B, hb)]
    if refused:
        assert own < MIN_SEP_M - 1.0                       # over the ridge A rises to 8 m below B
        with pytest.raises(SafetyError, match=r"uavA and uavB, each following the ground, come [0-9.]+ m apart"):
            check_separation(flights, ["uavA", "uavB"], MIN_SEP_M)
    else:
        assert own >= MIN_SEP_M + 1.0                      # on a plane, following the ground is flying straight
        got = check_separation(flights, ["uavA", "uavB"], MIN_SEP_M)
        assert got >= MIN_SEP_M and got == pytest.approx(own, abs=0.5)   # own: nearest pixel, 5 m


def test_the_chord_bound_covers_the_curve_between_samples(tmp_path):
    ground = ridge(base_m=100.0, top_m=60.0, east_m=0.0, width_m=40.0)
    dem = write_dem(tmp_path / "dem.tif", ground, half_m=1000.0, pixel_m=5.0)
    site = _site(tmp_path)
    site = attach_terrain(site, load_terrain(dem, site.frame))
    ha = _heights(ground, A, 200.0)
    coarse = _planner_flight(site, A, ha)
    # the flown curve of the outbound leg sampled 20 times finer, against the sampled polyline
    lon, lat = TO_LL.transform(*np.array(A).T)
    p, q = site.frame.lonlat_to_local(np.column_stack([lon, lat]))
    t = np.linspace(0.0, 1.0, 8001)
    xy = p + t[:, None] * (q - p)
    z = site.terrain.ground_m(xy[:, 0], xy[:, 1]) + ha[0] + t * (ha[1] - ha[0])
    pts = coarse.points_m[coarse.airborne]
    out = pts[: int(np.argmax(np.hypot(*(pts[:, :2] - p).T))) + 1]        # up to the far end
    along = np.hypot(*(out[:, :2] - p).T)
    gap = np.abs(z - np.interp(t * np.hypot(*(q - p)), along, out[:, 2])).max()
    # (samples on every pixel-centre line: between two, the ground is one bilinear piece; 1 mm for the
    # frames' curvature between the test's straight line and the planner's)
    assert gap <= coarse.chord_m + 1e-3, (gap, coarse.chord_m)
