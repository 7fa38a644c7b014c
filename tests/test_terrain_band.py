"""Over terrain the altitude band is a safety limit for every flown point, not only for cube centres
(issue 13.4): a smoothed climb may not dip below alt_min above the ground, a level leg over a valley
may not rise above alt_max, and the exact-geometry clearance test may not ignore the ground.

Each case is checked with the test's own geometry: the DEM read with rasterio at every metre of the
segment (nearest pixel, 2 m pixels), the segment's height above it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from pyproj import Transformer
from shapely.geometry import mapping

from dem_helpers import AEQD, ll, sample_dem, write_dem
from gcs.config import GridConfig
from gcs.grid import build_grid
from gcs.site import load_site
from gcs.terrain import attach_terrain, load_terrain
from gcs.trajectory.flown import ExactClearance
from gcs.trajectory.smooth import segment_is_clear

BAND = (120.0, 180.0)
GRID = GridConfig(cell_m=20.0, alt_min_m=BAND[0], alt_max_m=BAND[1], clearance_m=10.0)
TO_LL = Transformer.from_crs(AEQD, "EPSG:4326", always_xy=True)
HOME = (0.0, 0.0)                    # aeqd metres: the site's local frame is centred on home


def _site(tmp_path, ground):
    dem = write_dem(tmp_path / "dem.tif", ground, half_m=1200.0, pixel_m=2.0)
    feats = [{"type": "Feature", "properties": {"role": "area"},
              "geometry": mapping(ll(shapely.box(-400, -400, 800, 400)))},
             {"type": "Feature", "properties": {"role": "home"}, "geometry": mapping(ll(shapely.Point(HOME)))},
             {"type": "Feature", "properties": {"role": "user"}, "geometry": mapping(ll(shapely.Point(10, 10)))}]
    path = tmp_path / "site.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}), encoding="utf-8")
    site = load_site(path)
    return attach_terrain(site, load_terrain(dem, site.frame)), dem


def _own_agl(site, dem, p, q) -> np.ndarray:
    """Height above the DEM (rasterio, nearest pixel) every metre of the segment p → q (local metres)."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    t = np.linspace(0.0, 1.0, int(np.hypot(*(q - p)[:2])) + 1)
    pts = p + t[:, None] * (q - p)
    lonlat = site.frame.local_to_lonlat(pts[:, :2])
    home = float(sample_dem(dem, site.frame.local_to_lonlat(np.zeros((1, 2))))[0])
    return pts[:, 2] - (sample_dem(dem, lonlat) - home)


def step(e, n):
    """Flat at 100 m AMSL west of east = 105 m, 15 m higher east of it (a 4 m ramp)."""
    return 100.0 + 15.0 * np.clip((e - 103.0) / 4.0, 0.0, 1.0)


def valley(e, n):
    """Flat at 100 m AMSL, a 40 m deep trough 100 m wide around east = 300 m."""
    return 100.0 - 40.0 * np.clip(1.0 - np.abs(e - 300.0) / 50.0, 0.0, 1.0)


def test_a_smoothed_climb_onto_higher_ground_may_not_dip_below_the_band(tmp_path):
    site, dem = _site(tmp_path, step)
    world = build_grid(site, GRID)
    i0, j = world.cell_of(30.0, 0.0)
    i1, _ = world.cell_of(170.0, 0.0)
    low = world.centre(i0, j, int(np.flatnonzero(world.free[i0, j])[0]))
    high = world.centre(i1, j, int(np.flatnonzero(world.free[i1, j])[0]))
    assert high[2] - low[2] == pytest.approx(GRID.cell_m)       # one layer up over the 15 m step
    agl = _own_agl(site, dem, low, high)
    assert agl.min() < BAND[0] - 1.0                             # straight there: below alt_min over the step
    assert not segment_is_clear(world, low, high, band_m=BAND)
    climb_first = (low[0], low[1], high[2])                      # climb, then level onto the higher ground
    assert _own_agl(site, dem, climb_first, high).min() >= BAND[0] - 0.05
    assert segment_is_clear(world, climb_first, high, band_m=BAND)


def test_a_level_leg_over_a_valley_may_not_rise_above_the_band(tmp_path):
    site, dem = _site(tmp_path, valley)
    world = build_grid(site, GRID)
    z = 170.0                                                    # within the band over the flat ground
    p, q = (150.0, 0.0, z), (450.0, 0.0, z)
    assert _own_agl(site, dem, p, q).max() > BAND[1] + 1.0       # 210 m above the trough's floor
    assert not segment_is_clear(world, p, q, band_m=BAND)
    assert not ExactClearance(site, world, GRID.clearance_m, BAND).segment_is_clear(p, q)
    p2, q2 = (150.0, 0.0, z), (230.0, 0.0, z)                    # short of the trough: within the band
    assert _own_agl(site, dem, p2, q2).max() <= BAND[1] + 0.05
    assert ExactClearance(site, world, GRID.clearance_m, BAND).segment_is_clear(p2, q2)


def test_the_exact_clearance_test_keeps_the_band_above_the_ground(tmp_path):
    site, dem = _site(tmp_path, step)
    world = build_grid(site, GRID)
    exact = ExactClearance(site, world, GRID.clearance_m, BAND)
    p, q = (40.0, 0.0, 125.0), (300.0, 0.0, 125.0)               # level, onto the step at 125 m
    agl = _own_agl(site, dem, p, q)
    assert agl.min() < BAND[0] - 1.0
    assert not exact.segment_is_clear(p, q)
    p, q = (40.0, 0.0, 140.0), (300.0, 0.0, 140.0)
    assert _own_agl(site, dem, p, q).min() >= BAND[0] - 0.05
    assert exact.segment_is_clear(p, q)
