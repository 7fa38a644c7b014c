"""Exact shortest paths on the free cubes (gcs.trajectory.search)."""

import heapq
import itertools

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gcs.errors import UnreachableError
from gcs.grid import Grid
from gcs.trajectory.search import (OFFSETS_26, cube_graph, distances_from, pairwise_costs,
                                   path_cost, shortest_path)


def _reference_dijkstra(free, src, connectivity):
    """Independent heap Dijkstra; a 26-move needs every cube of its bounding box free."""
    moves = [d for d in itertools.product((-1, 0, 1), repeat=3)
             if any(d) and (connectivity == 26 or sum(map(abs, d)) == 1)]
    dist = np.full(free.shape, np.inf)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d0, c = heapq.heappop(heap)
        if d0 > dist[c]:
            continue
        for m in moves:
            n = tuple(a + b for a, b in zip(c, m))
            if not all(0 <= n[a] < free.shape[a] for a in range(3)):
                continue
            box = itertools.product(*[sorted({c[a], n[a]}) for a in range(3)])
            if not all(free[b] for b in box):
                continue
            nd = d0 + float(np.sqrt(sum(v * v for v in m)))
            if nd < dist[n] - 1e-12:
                dist[n] = nd
                heapq.heappush(heap, (nd, n))
    return dist


def _random_free(seed, shape=(6, 5, 3), p=0.3):
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > p
    free[0, 0, 0] = True
    return free


def test_6_connected_distance_on_open_grid_is_manhattan():
    free = np.ones((7, 5, 3), dtype=bool)
    d = distances_from(free, (2, 1, 0))
    i, j, k = np.indices(free.shape)
    assert np.array_equal(d, np.abs(i - 2) + np.abs(j - 1) + np.abs(k - 0))


def test_26_connected_distance_on_open_grid_is_the_3d_octile_metric():
    free = np.ones((6, 6, 4), dtype=bool)
    d = distances_from(free, (0, 0, 0), connectivity=26)
    a = np.sort(np.stack(np.indices(free.shape)), axis=0)        # ascending |Δ| per cell
    expect = a[0] * np.sqrt(3) + (a[1] - a[0]) * np.sqrt(2) + (a[2] - a[1])
    np.testing.assert_allclose(d, expect, rtol=0, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), connectivity=st.sampled_from([6, 26]))
def test_distances_match_an_independent_dijkstra(seed, connectivity):
    free = _random_free(seed)
    got = distances_from(free, (0, 0, 0), connectivity=connectivity)
    np.testing.assert_allclose(got, _reference_dijkstra(free, (0, 0, 0), connectivity), atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), connectivity=st.sampled_from([6, 26]))
def test_shortest_path_is_a_valid_optimal_walk_on_free_cubes(seed, connectivity):
    free = _random_free(seed)
    d = distances_from(free, (0, 0, 0), connectivity=connectivity)
    reach = np.argwhere(np.isfinite(d))
    goal = tuple(reach[seed % len(reach)])
    path = shortest_path(free, (0, 0, 0), goal, connectivity=connectivity)
    assert tuple(path[0]) == (0, 0, 0) and tuple(path[-1]) == goal
    assert free[tuple(path.T)].all()
    steps = np.abs(np.diff(path, axis=0))
    assert np.all(steps.max(axis=1) == 1)
    if connectivity == 6:
        assert np.all(steps.sum(axis=1) == 1)
        assert len(path) - 1 == d[goal]
    assert path_cost(path) == pytest.approx(d[goal], abs=1e-9)


def test_tie_break_hugs_the_straight_line_then_keeps_the_direction():
    free = np.ones((5, 5, 2), dtype=bool)
    path = shortest_path(free, (0, 0, 0), (3, 2, 1))
    assert path.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 0], [2, 1, 1], [2, 2, 1], [3, 2, 1]]
    assert np.array_equal(path, shortest_path(free, (0, 0, 0), (3, 2, 1)))
    # (1, 1) → (2, 1) and (1, 2) are equally near the diagonal: keep going +y
    diag = shortest_path(free, (0, 0, 0), (4, 4, 0))
    assert diag[:4].tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0]]
    u = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    off = np.linalg.norm(diag - (diag @ u)[:, None] * u, axis=1)
    assert off.max() <= np.sqrt(0.5) + 1e-9


def test_26_connected_diagonal_may_not_cut_a_blocked_corner():
    free = np.ones((2, 2, 1), dtype=bool)
    assert path_cost(shortest_path(free, (0, 0, 0), (1, 1, 0), connectivity=26)) == pytest.approx(np.sqrt(2))
    free[1, 0, 0] = False                                          # the corner cube
    path = shortest_path(free, (0, 0, 0), (1, 1, 0), connectivity=26)
    assert path.tolist() == [[0, 0, 0], [0, 1, 0], [1, 1, 0]]


def test_26_connected_corner_diagonal_needs_all_eight_cubes_free():
    free = np.ones((2, 2, 2), dtype=bool)
    g = cube_graph(free, 26)
    assert distances_from(g, (0, 0, 0))[1, 1, 1] == pytest.approx(np.sqrt(3))
    free[0, 1, 1] = False
    assert distances_from(free, (0, 0, 0), connectivity=26)[1, 1, 1] == pytest.approx(1 + np.sqrt(2))
    assert len(OFFSETS_26) == 26


def test_unreachable_goal_raises_naming_the_hp_and_its_cell():
    free = np.ones((5, 5, 1), dtype=bool)
    free[3, :, 0] = False                                          # a wall across the grid
    with pytest.raises(UnreachableError, match=r"HP 2 at cell \(4, 1, 0\).*home at cell \(0, 0, 0\)"):
        shortest_path(free, (0, 0, 0), (4, 1, 0), labels=("home", "HP 2"))
    with pytest.raises(UnreachableError, match=r"HP 2 at cell \(4, 4, 0\)") as err:
        pairwise_costs(free, [(0, 0, 0), (1, 1, 0), (4, 4, 0)])
    assert "HP 1" not in str(err.value)


def test_blocked_or_outside_endpoint_raises_unreachable():
    free = np.ones((3, 3, 1), dtype=bool)
    free[2, 2, 0] = False
    with pytest.raises(UnreachableError, match=r"goal at cell \(2, 2, 0\) lies in a blocked cube"):
        shortest_path(free, (0, 0, 0), (2, 2, 0))
    with pytest.raises(UnreachableError, match="outside the grid"):
        distances_from(free, (0, 5, 0))


def test_pairwise_costs_are_symmetric_and_match_distance_fields():
    free = _random_free(7, shape=(8, 8, 2), p=0.2)
    d0 = distances_from(free, (0, 0, 0))
    reach = np.argwhere(np.isfinite(d0))
    cells = reach[np.linspace(0, len(reach) - 1, 5).astype(int)]
    cells[0] = (0, 0, 0)
    for conn in (6, 26):
        g = cube_graph(free, conn)
        m = pairwise_costs(g, cells)
        np.testing.assert_allclose(m, m.T, atol=1e-9)
        assert np.all(np.diag(m) == 0)
        for a, c in enumerate(cells):
            np.testing.assert_allclose(m[a], distances_from(g, c)[tuple(cells.T)])


def test_grid_input_uses_its_free_cubes_and_graph_connectivity_is_checked():
    blocked = np.zeros((3, 1, 1), dtype=bool)
    blocked[1, 0, 0] = True
    grid = Grid(x0=0.0, y0=0.0, cell_m=20.0, z_m=np.array([120.0]),
                top_m=np.where(blocked[:, :, 0], 200.0, -np.inf), blocked=blocked)
    assert not np.isfinite(distances_from(grid, (0, 0, 0))[2, 0, 0])
    with pytest.raises(ValueError, match="26-connected"):
        distances_from(cube_graph(grid, 26), (0, 0, 0), connectivity=6)


def _numpy_walk(g, dist, s, t):
    """The walk of shortest_path as it was, in numpy (the reference of the plain-Python one)."""
    offsets = g.offsets
    rank_lut = np.full(27, 99, dtype=np.int64)
    rank_lut[(offsets + 1) @ np.array([9, 3, 1])] = np.arange(len(offsets))
    indptr, indices, data = g.csr.indptr, g.csr.indices, g.csr.data
    a = g.cells[s].astype(float)
    u = g.cells[t] - a
    u = u / max(np.linalg.norm(u), 1e-300)
    path, cur, prev_rank = [s], s, -1
    while cur != t:
        nb = indices[indptr[cur]:indptr[cur + 1]]
        w = data[indptr[cur]:indptr[cur + 1]]
        tol = 1e-9 * max(1.0, dist[cur])
        cand = nb[np.abs(dist[nb] + w - dist[cur]) <= tol]
        ranks = rank_lut[(g.cells[cand] - g.cells[cur] + 1) @ np.array([9, 3, 1])]
        rel = g.cells[cand] - a
        off = np.linalg.norm(rel - (rel @ u)[:, None] * u[None, :], axis=1)
        ranks = np.where(off <= off.min() + 1e-9, ranks, 99)
        pick = int(np.flatnonzero(ranks == prev_rank)[0]) if prev_rank in ranks else int(np.argmin(ranks))
        cur, prev_rank = int(cand[pick]), int(ranks[pick])
        path.append(cur)
    return path


@pytest.mark.parametrize("connectivity", [6, 26])
def test_the_plain_python_walk_takes_the_numpy_walks_steps(connectivity):
    from gcs.graph import dijkstra
    from gcs.trajectory.search import _walk
    rng = np.random.default_rng(connectivity)
    for trial in range(40):
        shape = tuple(int(v) for v in rng.integers(3, 14, 3))
        free = rng.random(shape) > rng.uniform(0.0, 0.35)
        g = cube_graph(free, connectivity)
        n = g.cells.shape[0]
        if n < 2:
            continue
        for _ in range(5):
            s, t = (int(v) for v in rng.integers(0, n, 2))
            dist = dijkstra(g.csr, t, directed=True)
            if np.isfinite(dist[s]):
                assert _walk(g, dist, s, t) == _numpy_walk(g, dist, s, t)
