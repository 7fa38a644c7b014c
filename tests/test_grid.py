"""Voxel grid, eq. (1)-(2): counts, conservative blocking, no-fly columns, memory refusal."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st
from shapely.affinity import rotate
from shapely.geometry import MultiPolygon, Polygon, box

from gcs.config import GridConfig
from gcs.errors import ConfigError, GridTooLargeError, SiteError
from gcs.geo import LocalFrame
from gcs.grid import PLANNER_BYTES_PER_CUBE, Grid, build_grid, estimate_grid_bytes, grid_dimensions
from gcs.site import NoFlyZone, Obstacle, Site

FRAME = LocalFrame(35.0, 139.0)


def make_site(area=box(0, 0, 200, 200), obstacles=(), nofly=()) -> Site:
    obs = tuple(Obstacle(index=n, footprint=fp, height_m=h) for n, (fp, h) in enumerate(obstacles))
    nfz = tuple(NoFlyZone(index=100 + n, footprint=fp) for n, fp in enumerate(nofly))
    return Site(source="test.geojson", frame=FRAME, home_lat=35.0, home_lon=139.0, area=area,
                users=np.zeros((0, 2)), user_ids=(), obstacles=obs, nofly=nfz)


CFG = GridConfig()   # Δl 20 m, band 120-180 m, clearance 10 m


# ---------------------------------------------------------------- eq. (1) counts

@pytest.mark.parametrize("side_m, n", [(2000.0, 100), (2010.0, 101), (1990.0, 100), (20.0, 1), (5.0, 1)])
def test_horizontal_count_is_ceil_of_length_over_cell(side_m, n):
    grid = build_grid(make_site(area=box(0, 0, side_m, side_m)), CFG)
    assert grid.shape == (n, n, 4)


def test_float_noise_in_the_extent_adds_no_column():
    site = make_site(area=box(-1000.0000000001, 0, 1000.0, 2000.0 + 1e-10))
    assert grid_dimensions(site, CFG)[:2] == (100, 100)


def test_paper_band_gives_four_layers_at_its_centres():
    grid = build_grid(make_site(), CFG)
    np.testing.assert_array_equal(grid.z_m, [120.0, 140.0, 160.0, 180.0])


@pytest.mark.parametrize("lo, hi, want", [(120, 190, [120, 140, 160, 180]), (120, 120, [120]),
                                          (30, 100, [30, 40, 50, 60, 70, 80, 90, 100])])
def test_every_layer_centre_is_inside_the_band(lo, hi, want):
    cell = 10.0 if lo == 30 else 20.0
    cfg = dataclasses.replace(CFG, alt_min_m=lo, alt_max_m=hi, cell_m=cell)
    np.testing.assert_array_equal(build_grid(make_site(), cfg).z_m, want)


def test_margins_grow_the_bbox_on_every_side():
    site = make_site(area=Polygon([(-100, 50), (300, 50), (0, 450)]))   # bbox 400 x 400
    grid = build_grid(site, dataclasses.replace(CFG, margin_m=30.0), extra_margin_m=10.0)
    assert (grid.x0, grid.y0) == (-140.0, 10.0)
    assert grid.shape[:2] == (24, 24)                                    # ceil(480 / 20)
    np.testing.assert_allclose(grid.x_m[:2], [-130.0, -110.0])
    np.testing.assert_allclose(grid.y_m[-1], 10.0 + 23.5 * 20.0)


def test_inverted_band_and_empty_area_are_named_errors():
    with pytest.raises(ConfigError, match="grid.alt_min_m = 200"):
        build_grid(make_site(), dataclasses.replace(CFG, alt_min_m=200.0))
    with pytest.raises(SiteError, match="test.geojson: the area is empty"):
        build_grid(make_site(area=Polygon()), CFG)
    with pytest.raises(ConfigError, match="extra_margin_m"):
        build_grid(make_site(), CFG, extra_margin_m=-1.0)


# ---------------------------------------------------------------- eq. (2) blocking

def test_empty_site_is_all_free_with_minus_inf_ceiling():
    grid = build_grid(make_site(), CFG)
    assert not grid.blocked.any() and np.all(grid.top_m == -np.inf)


def test_obstacle_exactly_at_clearance_from_a_cell_blocks_it():
    # cell i = 4 spans x ∈ [80, 100]; the obstacle's west edge is exactly 10 m (the clearance) east of it
    grid = build_grid(make_site(obstacles=[(box(110, 110, 150, 150), 300.0)]), CFG)
    assert grid.blocked[4, 6].all() and grid.top_m[4, 6] == 310.0
    assert not grid.blocked[3, 6].any()                  # 30 m away


def test_obstacle_just_beyond_clearance_leaves_the_cell_free():
    grid = build_grid(make_site(obstacles=[(box(110.2, 110, 150, 150), 300.0)]), CFG)
    assert not grid.blocked[4, 6].any() and grid.blocked[5, 6].all()


def test_corner_clearance_is_a_circle_not_a_square():
    a = 10 / math.sqrt(2)        # obstacle corner at exactly 10 m diagonally from cell (4, 4)'s corner
    touching = build_grid(make_site(obstacles=[(box(100 + a, 100 + a, 160, 160), 300.0)]), CFG)
    assert touching.blocked[4, 4].all()
    beyond = build_grid(make_site(obstacles=[(box(100 + 1.02 * a, 100 + 1.02 * a, 160, 160), 300.0)]), CFG)
    assert not beyond.blocked[4, 4].any()                # 10.2 m: outside the circumscribed arc (≤ 10.11 m)
    assert beyond.blocked[4, 5].all() and beyond.blocked[5, 4].all()


def test_layer_is_free_only_when_its_bottom_is_at_height_plus_clearance():
    # layers 120/140/160/180 have bottoms 110/130/150/170; ceiling = height + 10
    grid = build_grid(make_site(obstacles=[(box(90, 90, 110, 110), 125.0)]), CFG)
    np.testing.assert_array_equal(grid.blocked[5, 5], [True, True, False, False])
    grid = build_grid(make_site(obstacles=[(box(90, 90, 110, 110), 120.0)]), CFG)
    np.testing.assert_array_equal(grid.blocked[5, 5], [True, False, False, False])   # 130 is not > 130


def test_nofly_columns_are_blocked_at_every_layer_and_dilated_by_clearance():
    grid = build_grid(make_site(nofly=[box(110, 110, 130, 130)]), CFG)
    assert np.isposinf(grid.top_m[5, 5]) and grid.blocked[5, 5].all()
    assert grid.blocked[4, 5].all()                         # within 10 m of the zone
    assert not grid.blocked[3, 5].any()
    assert not grid.blocked[7, 7].any()                     # diagonal corner: 10·√2 m from the zone
    assert grid.blocked.any(axis=2).sum() == grid.blocked.all(axis=2).sum() == 4 * 4 - 4


def test_multipolygon_obstacle_blocks_under_each_part_not_between():
    mp = MultiPolygon([box(20, 20, 40, 40), box(160, 160, 180, 180)])
    grid = build_grid(make_site(obstacles=[(mp, 500.0)]), dataclasses.replace(CFG, clearance_m=0.0))
    assert grid.blocked[1, 1].all() and grid.blocked[8, 8].all()
    assert not grid.blocked[4, 4].any() and not grid.blocked[1, 8].any()


def test_highest_obstacle_wins_a_shared_column():
    obstacles = [(box(45, 45, 55, 55), 100.0), (box(50, 50, 58, 58), 150.0), (box(42, 42, 44, 44), 90.0)]
    grid = build_grid(make_site(obstacles=obstacles), CFG)
    assert grid.top_m[2, 2] == 160.0


def test_obstacle_outside_the_grid_reaches_in_through_its_clearance():
    grid = build_grid(make_site(obstacles=[(box(205, 50, 260, 70), 300.0), (box(900, 900, 950, 950), 300.0)]),
                      CFG)
    assert grid.blocked[9, 2].all() and grid.blocked[9, 3].all()   # y ∈ [40, 80] of column 9
    assert grid.blocked.any(axis=2).sum() == 2


def test_arrays_are_read_only():
    grid = build_grid(make_site(obstacles=[(box(90, 90, 110, 110), 125.0)]), CFG)
    for arr in (grid.blocked, grid.top_m, grid.z_m):
        with pytest.raises(ValueError):
            arr[(0,) * arr.ndim] = arr[(0,) * arr.ndim]


def test_grid_helpers_agree_with_blocked():
    grid = build_grid(make_site(obstacles=[(box(90, 90, 110, 110), 125.0)]), CFG)
    np.testing.assert_array_equal(grid.free_mask_layer(1), ~grid.blocked[:, :, 1])
    np.testing.assert_array_equal(grid.is_free([5, 5, -1, 10, 0], [5, 5, 0, 0, 0], [1, 2, 0, 0, 4]),
                                  [False, True, False, False, False])
    assert grid.nbytes() == 10 * 10 * 4 + 10 * 10 * 8 + 4 * 8


rect = st.builds(lambda x, y, w, h, ang: rotate(box(x, y, x + w, y + h), ang, origin="centroid"),
                 st.floats(-30, 230), st.floats(-30, 230), st.floats(1, 80), st.floats(1, 80), st.floats(0, 90))


@settings(max_examples=80, deadline=None)
@given(parts=st.lists(st.tuples(rect, st.floats(0, 220)), min_size=1, max_size=4),
       clearance=st.floats(0, 25), cell=st.sampled_from([10.0, 20.0, 15.0]))
def test_free_cubes_keep_the_clearance_and_blocked_cubes_are_near_an_obstacle(parts, clearance, cell):
    cfg = dataclasses.replace(CFG, cell_m=cell, clearance_m=clearance)
    grid = build_grid(make_site(obstacles=parts), cfg)
    nx, ny, nz = grid.shape
    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    x, y, z = grid.centre(i.ravel(), j.ravel(), k.ravel())
    half = cell / 2
    cubes = shapely.box(x - half, y - half, x + half, y + half)
    centres = shapely.points(x, y)
    blocked = grid.blocked.ravel()
    near_any = np.zeros(blocked.shape, bool)
    for fp, h in parts:
        below = z - half < h + clearance                         # cube bottom under the ceiling
        # free cube: its centre (and in fact its whole square) keeps the clearance, or it is above
        ok_centre = (shapely.distance(centres, fp) >= clearance) | (z >= h + clearance)
        ok_square = (shapely.distance(cubes, fp) >= clearance * (1 - 1e-9)) | ~below
        assert np.all(ok_centre[~blocked]) and np.all(ok_square[~blocked])
        # the dilation circumscribes GEOS's arcs: at most clearance / cos(3π/64) (grid._dilate)
        near_any |= below & (shapely.distance(cubes, fp) <= clearance / math.cos(3 * math.pi / 64) + 1e-6)
    assert np.all(near_any[blocked])                             # no cube blocked without cause


# ---------------------------------------------------------------- memory

def test_estimate_counts_grid_and_planner_bytes():
    site = make_site(area=box(0, 0, 2000, 2000))
    assert grid_dimensions(site, CFG) == (100, 100, 4)
    assert PLANNER_BYTES_PER_CUBE >= 6 * 8 + 6 * 4                     # at least the Q- and transition tables
    assert estimate_grid_bytes(100, 100, 4) == 100 * 100 * 4 * (1 + PLANNER_BYTES_PER_CUBE) + 100 * 100 * 8


def test_too_large_grid_is_refused_with_dimensions_size_and_a_cell_that_fits():
    site = make_site(area=box(0, 0, 2000, 2000))
    cfg = dataclasses.replace(CFG, max_memory_mb=1.0)
    with pytest.raises(GridTooLargeError) as exc:
        build_grid(site, cfg)
    msg = str(exc.value)
    size = f"{estimate_grid_bytes(100, 100, 4) / 2 ** 20:.1f} MiB"
    assert "100 x 100 x 4 cubes" in msg and size in msg and "grid.max_memory_mb = 1 MiB" in msg
    hint = float(re.search(r"--cell ([0-9.]+)", msg).group(1))
    assert hint > 20.0
    fitted = dataclasses.replace(cfg, cell_m=hint)
    assert estimate_grid_bytes(*grid_dimensions(site, fitted)) <= 2 ** 20
    assert isinstance(build_grid(site, fitted), Grid)


def test_refusal_happens_before_allocating_a_huge_grid():
    site = make_site(area=box(0, 0, 1e6, 1e6))                     # 2e6 x 2e6 columns at 0.5 m
    cfg = dataclasses.replace(CFG, cell_m=0.5)
    assert grid_dimensions(site, cfg) == (2_000_000, 2_000_000, 121)
    with pytest.raises(GridTooLargeError, match="2000000 x 2000000 x 121"):
        build_grid(site, cfg)


def _least_clearance(footprint, grown) -> float:
    """The smallest distance from the grown outline to the footprint: exact (GEOS segment-to-segment
    distances over every ring), so no point between samples can come closer unseen."""
    rings = [grown.exterior, *grown.interiors] if grown.geom_type == "Polygon" else \
        [r for g in grown.geoms for r in (g.exterior, *g.interiors)]
    return float(min(shapely.distance(shapely.LineString(r.coords), footprint) for r in rings))


def test_dilation_keeps_the_clearance_at_every_corner_angle():
    from gcs.grid import _dilate

    d = 10.0
    for deg in np.arange(0.5, 180.0, 0.25):         # wedge apex angles: corner turns of 0.5° … 179.5°
        t = math.radians(deg) / 2
        wedge = Polygon([(0, 0), (100 * math.cos(t), 100 * math.sin(t)), (100 * math.cos(t), -100 * math.sin(t))])
        grown = _dilate(np.array([wedge], dtype=object), d)[0]
        assert _least_clearance(wedge, grown) >= d * (1 - 1e-9), f"apex {deg}°"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 2 * math.pi), st.floats(5, 60)), min_size=3, max_size=9),
       st.floats(0.5, 30.0))
def test_dilation_of_any_star_shaped_footprint_is_at_least_the_clearance_away(polar, clearance):
    from gcs.grid import _dilate

    polar = sorted(polar)
    ring = [(r * math.cos(a), r * math.sin(a)) for a, r in polar]
    footprint = shapely.make_valid(Polygon(ring))
    if footprint.is_empty or footprint.area < 1.0 or footprint.geom_type not in ("Polygon", "MultiPolygon"):
        return
    grown = _dilate(np.array([footprint], dtype=object), clearance)[0]
    assert _least_clearance(footprint, grown) >= clearance * (1 - 1e-9)
