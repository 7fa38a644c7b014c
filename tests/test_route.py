"""The route: exact tour order, learnt legs checked against the exact optimum, fallback only on request."""

import dataclasses
import itertools

import numpy as np
import pytest

from gcs.config import TrajectoryConfig
from gcs.errors import PlanningError, UnreachableError
from gcs.grid import Grid
from gcs.route import plan_route
from gcs.trajectory.search import pairwise_costs
from gcs.trajectory.smooth import segment_is_clear


def _grid(nx=30, ny=20, nz=2, walls=()):
    top = np.full((nx, ny), -np.inf)
    for (i0, i1, j0, j1) in walls:
        top[i0:i1, j0:j1] = np.inf
    z = 100.0 + 20.0 * np.arange(nz)
    blocked = top[:, :, None] > (z - 10.0)[None, None, :]
    return Grid(0.0, 0.0, 20.0, z, top, blocked)


WALL = [(10, 12, 0, 15)]   # a wall with a gap at the north end
HPS = np.array([[25, 3, 0], [25, 17, 0], [3, 17, 0]])


def test_qlutp_star_route_learns_the_exact_optimum_leg_by_leg():
    g = _grid(walls=WALL)
    r = plan_route(g, (2, 2, 0), HPS, TrajectoryConfig(), seed=0)
    assert r.order[0] == 0 and sorted(r.order) == [0, 1, 2, 3]
    assert len(r.legs) == 4 and r.legs[-1].goal == 0          # closed tour back home
    for leg in r.legs:
        assert leg.reached and not leg.fallback and leg.source == "learnt"
        assert leg.learned_steps == leg.exact_steps == leg.steps
        assert 1 <= leg.first_optimal_episode <= 40
    assert r.steps == r.exact_steps
    # the leg that must get round the wall is not optimal at once: it was learnt
    assert max(leg.first_optimal_episode for leg in r.legs) > 1


def test_every_leg_records_where_its_path_came_from():
    g = _grid(walls=WALL)
    exact = plan_route(g, (2, 2, 0), HPS, dataclasses.replace(TrajectoryConfig(), planner="exact"), seed=0)
    assert {leg.source for leg in exact.legs} == {"exact"}
    assert all(leg.learned_steps is None and leg.first_optimal_episode is None for leg in exact.legs)


def test_every_smoothed_segment_of_the_route_is_clear():
    g = _grid(walls=WALL)
    r = plan_route(g, (2, 2, 0), HPS, TrajectoryConfig(), seed=0)
    pts = r.polyline_m
    assert np.allclose(pts[0], pts[-1])                        # starts and ends above home
    assert all(segment_is_clear(g, p, q) for p, q in zip(pts[:-1], pts[1:]))
    # each HP is a vertex of the polyline, in visiting order
    hp_xyz = np.column_stack(g.centre(HPS[:, 0], HPS[:, 1], HPS[:, 2]))
    for rank, v in enumerate(r.hp_vertex):
        assert np.allclose(pts[v], hp_xyz[r.order[rank + 1] - 1])


def test_visiting_order_minimises_the_exact_tour_cost():
    g = _grid(walls=WALL)
    r = plan_route(g, (2, 2, 0), HPS, dataclasses.replace(TrajectoryConfig(), planner="exact"), seed=0)
    nodes = np.vstack([[2, 2, 0], HPS])
    c = pairwise_costs(g, nodes)
    best = min(sum(c[a, b] for a, b in zip((0,) + p, p + (0,))) for p in itertools.permutations([1, 2, 3]))
    assert r.exact_steps == best == r.steps


def test_a_leg_not_learnt_is_an_error_unless_the_exact_fallback_is_allowed():
    g = _grid(walls=WALL)
    weak = dataclasses.replace(TrajectoryConfig(), method="qlearning", episodes=2)
    with pytest.raises(PlanningError, match="did not learn the leg .* --fallback exact"):
        plan_route(g, (2, 2, 0), HPS, weak, seed=0)
    r = plan_route(g, (2, 2, 0), HPS, dataclasses.replace(weak, fallback="exact"), seed=0)
    assert any(leg.fallback for leg in r.legs)
    assert all((leg.source == "fallback") == leg.fallback for leg in r.legs)
    assert all(leg.learned_steps is None for leg in r.legs if leg.fallback)
    assert all(leg.steps == leg.exact_steps for leg in r.legs if leg.fallback)


def test_walled_in_hp_is_reported_by_name():
    g = _grid()
    top = np.array(g.top_m)
    top[23:28, 1:6] = np.inf          # a closed box of walls ...
    top[24:27, 2:5] = -np.inf         # ... around a free pocket holding HP 1 at (25, 3)
    blocked = top[:, :, None] > (g.z_m - 10.0)[None, None, :]
    g = Grid(g.x0, g.y0, g.cell_m, g.z_m, top, blocked)
    with pytest.raises(UnreachableError, match="HP 1"):
        plan_route(g, (2, 2, 0), HPS, TrajectoryConfig(), seed=0)


def test_same_seed_gives_the_same_route():
    g = _grid(walls=WALL)
    cfg = dataclasses.replace(TrajectoryConfig(), method="qlutp", episodes=200, fallback="exact")
    a = plan_route(g, (2, 2, 0), HPS, cfg, seed=5)
    b = plan_route(g, (2, 2, 0), HPS, cfg, seed=5)
    assert np.array_equal(a.polyline_m, b.polyline_m)
    assert [leg.learned_steps for leg in a.legs] == [leg.learned_steps for leg in b.legs]
