"""Smoothing grid paths into straight segments that keep the clearance (gcs.trajectory.smooth)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gcs.errors import SafetyError
from gcs.grid import Grid
from gcs.trajectory.search import distances_from, shortest_path
from gcs.trajectory.smooth import cell_centres, polyline_length_m, segment_is_clear, smooth_path


def _grid(top, z=(120.0,), cell=20.0, x0=0.0, y0=0.0):
    top = np.asarray(top, dtype=float)
    z = np.asarray(z, dtype=float)
    blocked = top[:, :, None] > (z - cell / 2)[None, None, :]
    return Grid(x0=x0, y0=y0, cell_m=cell, z_m=z, top_m=top, blocked=blocked)


def _at(grid, i, j, alt):
    """A point at cell coordinates (i, j) (in cells, may be fractional) and altitude alt."""
    return np.array([grid.x0 + i * grid.cell_m, grid.y0 + j * grid.cell_m, alt])


def _dense_clear(grid, p, q, step_m=0.5):
    """Independent check: sample every step_m, look up each sample's cell, altitude > top_m."""
    n = max(2, int(np.ceil(np.linalg.norm(q - p) / step_m)) + 1)
    pts = p + np.linspace(0.0, 1.0, n)[:, None] * (q - p)
    i, j = grid.cell_of(pts[:, 0], pts[:, 1])
    nx, ny = grid.top_m.shape
    if i.min() < 0 or j.min() < 0 or i.max() >= nx or j.max() >= ny:
        return False
    return bool(np.all(pts[:, 2] > grid.top_m[i, j]))


def test_l_shaped_corridor_corner_shortcut_is_rejected():
    top = np.full((6, 6), -np.inf)
    top[0:4, 2:6] = 150.0                      # building + clearance fills the inside of the L
    g = _grid(top, x0=-60.0, y0=35.0)
    cells = [(i, 1, 0) for i in range(5)] + [(4, j, 0) for j in range(2, 6)]
    a, b = cell_centres(g, [cells[0], cells[-1]])
    assert not segment_is_clear(g, a, b)
    assert not segment_is_clear(g, a, cell_centres(g, [(4, 2, 0)])[0])   # touches the corner cell's edge
    poly = smooth_path(g, cells)
    np.testing.assert_allclose(poly, cell_centres(g, [(0, 1, 0), (4, 1, 0), (4, 5, 0)]))
    assert polyline_length_m(poly) == pytest.approx(8 * 20.0)


def test_diagonal_grazing_the_dilated_footprint_corner_is_rejected_and_a_clear_one_accepted():
    top = np.full((5, 5), -np.inf)
    top[2, 2] = 140.0                          # dilated footprint: cell (2, 2)
    g = _grid(top)
    graze = (_at(g, 0.5, 3.5, 120.0), _at(g, 3.5, 0.5, 120.0))         # through the corner (2, 2)
    assert not segment_is_clear(g, *graze)
    assert segment_is_clear(g, _at(g, 0.5, 2.5, 120.0), _at(g, 2.5, 0.5, 120.0))
    off = 0.01 / g.cell_m                      # 1 cm either side of the corner
    assert segment_is_clear(g, _at(g, 0.5 - off, 3.5 - off, 120.0), _at(g, 3.5 - off, 0.5 - off, 120.0))
    assert not segment_is_clear(g, _at(g, 0.5 + off, 3.5 + off, 120.0), _at(g, 3.5 + off, 0.5 + off, 120.0))
    # a segment along the footprint's edge line touches it too
    assert not segment_is_clear(g, _at(g, 0.5, 2.0, 120.0), _at(g, 4.5, 2.0, 120.0))


def test_path_around_a_single_building_never_touches_its_cell():
    top = np.full((5, 5), -np.inf)
    top[2, 2] = 140.0
    g = _grid(top)
    path = shortest_path(g, (0, 2, 0), (4, 2, 0))
    poly = smooth_path(g, path)
    assert len(poly) < len(path)
    for p, q in zip(poly[:-1], poly[1:]):
        assert segment_is_clear(g, p, q) and _dense_clear(g, p, q, step_m=0.05)


def test_altitude_over_a_cell_is_checked_at_its_lowest_point_strictly_above_the_ceiling():
    top = np.array([[-np.inf], [135.0], [-np.inf]])
    g = _grid(top, z=(120.0, 140.0, 160.0))
    y = 0.5
    assert segment_is_clear(g, _at(g, 0.5, y, 160.0), _at(g, 2.5, y, 160.0))
    # above the ceiling but inside a blocked cube (layer 140 spans 130-150): allowed by the rule
    assert g.blocked[1, 0, 1] and segment_is_clear(g, _at(g, 0.5, y, 140.0), _at(g, 2.5, y, 140.0))
    # descending 160 → 120: leaves the building's cell at 130 m < 135 m
    assert not segment_is_clear(g, _at(g, 0.5, y, 160.0), _at(g, 2.5, y, 120.0))
    # descending 160 → 140: lowest over the cell is 145 m
    assert segment_is_clear(g, _at(g, 0.5, y, 160.0), _at(g, 2.5, y, 140.0))
    assert not segment_is_clear(g, _at(g, 0.5, y, 140.0), _at(g, 2.5, y, 140.0), margin_m=10.0)
    g_eq = _grid(np.array([[-np.inf], [140.0], [-np.inf]]), z=(120.0, 140.0, 160.0))
    assert not segment_is_clear(g_eq, _at(g_eq, 0.5, y, 140.0), _at(g_eq, 2.5, y, 140.0))


def test_no_fly_band_and_grid_bounds_reject_segments():
    top = np.full((3, 3), -np.inf)
    top[1, 1] = np.inf                         # no-fly zone: closed at every altitude
    g = _grid(top, z=(120.0, 140.0))
    assert not segment_is_clear(g, _at(g, 0.5, 1.5, 140.0), _at(g, 2.5, 1.5, 140.0))
    assert segment_is_clear(g, _at(g, 0.5, 0.5, 140.0), _at(g, 2.5, 0.5, 120.0))
    assert not segment_is_clear(g, _at(g, 0.5, 0.5, 110.0), _at(g, 2.5, 0.5, 120.0))   # below band
    assert not segment_is_clear(g, _at(g, 0.5, 0.5, 140.0), _at(g, 2.5, 0.5, 150.0))   # above band
    assert not segment_is_clear(g, _at(g, 0.5, 0.5, 120.0), _at(g, 3.5, 0.5, 120.0))   # off grid


def test_open_grid_paths_collapse_to_one_straight_segment():
    g = _grid(np.full((10, 7), -np.inf), z=(120.0, 140.0, 160.0))
    path = shortest_path(g, (0, 0, 0), (9, 6, 2))
    poly = smooth_path(g, path)
    ends = cell_centres(g, [(0, 0, 0), (9, 6, 2)])
    np.testing.assert_allclose(poly, ends)
    assert polyline_length_m(poly) == pytest.approx(np.linalg.norm(ends[1] - ends[0]))
    assert smooth_path(g, [(3, 3, 1)]).shape == (1, 3)
    assert smooth_path(g, [(3, 3, 1), (3, 3, 1), (4, 3, 1)]).shape == (2, 3)


def test_a_path_through_a_blocked_cube_is_refused():
    top = np.full((3, 1), -np.inf)
    top[1, 0] = 150.0
    g = _grid(top)
    with pytest.raises(SafetyError, match=r"step 0 from cell \(0, 0, 0\) to \(1, 0, 0\)"):
        smooth_path(g, [(0, 0, 0), (1, 0, 0), (2, 0, 0)])
    with pytest.raises(SafetyError, match="outside the grid"):
        smooth_path(g, [(0, 0, 0), (0, 1, 0)])


_TOPS = st.one_of(st.just(-np.inf), st.just(np.inf), st.integers(100, 190).map(float))


@st.composite
def _scenes(draw):
    nx, ny, nz = draw(st.integers(3, 7)), draw(st.integers(3, 7)), draw(st.integers(1, 3))
    cell = draw(st.sampled_from([10.0, 20.0, 30.0]))
    free_share = draw(st.floats(0.3, 0.9))
    tops = np.array(draw(st.lists(_TOPS, min_size=nx * ny, max_size=nx * ny))).reshape(nx, ny)
    keep = np.array(draw(st.lists(st.floats(0, 1), min_size=nx * ny, max_size=nx * ny))).reshape(nx, ny)
    tops = np.where(keep < free_share, -np.inf, tops)
    g = _grid(tops, z=120.0 + cell * np.arange(nz), cell=cell, x0=draw(st.floats(-500, 500)),
              y0=draw(st.floats(-500, 500)))
    free_cells = np.argwhere(g.free)
    if len(free_cells) == 0:
        return None
    start = tuple(free_cells[draw(st.integers(0, len(free_cells) - 1))])
    conn = draw(st.sampled_from([6, 26]))
    d = distances_from(g, start, connectivity=conn)
    reach = np.argwhere(np.isfinite(d))
    goal = tuple(reach[draw(st.integers(0, len(reach) - 1))])
    return g, start, goal, conn


@settings(max_examples=60, deadline=None)
@given(scene=_scenes())
def test_every_smoothed_segment_passes_an_independent_dense_sampling_check(scene):
    if scene is None:
        return
    g, start, goal, conn = scene
    path = shortest_path(g, start, goal, connectivity=conn)
    poly = smooth_path(g, path)
    np.testing.assert_allclose(poly[[0, -1]], cell_centres(g, [start, goal]))
    for p, q in zip(poly[:-1], poly[1:]):
        assert _dense_clear(g, p, q)
    assert polyline_length_m(poly) <= polyline_length_m(cell_centres(g, path)) + 1e-9


def test_sorted_unique_is_np_unique_bit_for_bit():
    from gcs.trajectory.smooth import sorted_unique
    rng = np.random.default_rng(0)
    for t in range(500):
        n = int(rng.integers(0, 12))
        x = rng.choice([0.0, 0.5, 1.0, np.nan, 0.25, 1e-300, -0.0], n) if t % 2 else rng.random(n)
        a, b = sorted_unique(x), np.unique(x)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
        assert np.array_equal(np.signbit(a), np.signbit(b))
