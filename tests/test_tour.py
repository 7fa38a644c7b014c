"""HP visiting order (gcs.trajectory.tour)."""

import itertools

import numpy as np
import pytest

from gcs.errors import PlanningError, UnreachableError
from gcs.trajectory.search import pairwise_costs
from gcs.trajectory.tour import (EXACT_MAX_HPS, held_karp, heuristic_tour, improve_tour, order_hps,
                                 tour_cost)


def _brute(cost, closed=True):
    n = len(cost)
    return min(tour_cost(cost, (0,) + p, closed=closed) for p in itertools.permutations(range(1, n)))


def _metric(rng, n):
    pts = rng.random((n, 2)) * 1000
    return np.linalg.norm(pts[:, None] - pts[None], axis=2)


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("kind", ["metric", "asymmetric"])
def test_held_karp_equals_brute_force_for_small_n(closed, kind):
    rng = np.random.default_rng(11)
    for n in range(1, 9):
        for _ in range(4):
            c = _metric(rng, n) if kind == "metric" else rng.integers(0, 50, (n, n)).astype(float)
            t = held_karp(c, closed=closed)
            assert t.order[0] == 0 and sorted(t.order) == list(range(n))
            assert t.cost == pytest.approx(_brute(c, closed), abs=1e-9)
            assert t.cost == pytest.approx(tour_cost(c, t.order, closed=closed))


def test_heuristic_is_never_below_the_optimum_and_close_on_metric_costs():
    rng = np.random.default_rng(5)
    ratios = []
    for _ in range(30):
        c = np.ceil(_metric(rng, 9) / 20)                          # grid-like integer step costs
        exact = held_karp(c).cost
        h = heuristic_tour(c)
        assert h.cost >= exact - 1e-9
        ratios.append(h.cost / exact)
    assert max(ratios) < 1.05
    assert np.mean(ratios) < 1.005


def test_heuristic_finds_the_hull_order_of_points_in_convex_position():
    n = 40
    ang = np.random.default_rng(3).permutation(n) * 2 * np.pi / n   # shuffled labels
    pts = np.column_stack([np.cos(ang), np.sin(ang)])
    c = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    t = heuristic_tour(c)
    assert t.cost == pytest.approx(2 * n * np.sin(np.pi / n))


def test_order_hps_is_exact_up_to_the_limit_and_heuristic_beyond():
    rng = np.random.default_rng(2)
    c12 = _metric(rng, 13)                                          # home + 12 HPs
    t = order_hps(c12)
    assert t.method == "held-karp" and EXACT_MAX_HPS >= 12
    assert t.cost <= heuristic_tour(c12).cost + 1e-9
    big = _metric(rng, EXACT_MAX_HPS + 2)
    assert order_hps(big).method == "heuristic"
    assert order_hps(big, exact_max_hps=EXACT_MAX_HPS + 1).method == "held-karp"
    with pytest.raises(PlanningError, match="at most 18 HPs"):
        held_karp(np.zeros((20, 20)))


def test_open_path_does_not_pay_the_return_leg():
    # home at 0 on a line with HPs at 1, 2, 3: open path 0→1→2→3 costs 3, closed 6
    x = np.array([0.0, 1.0, 2.0, 3.0])
    c = np.abs(x[:, None] - x[None])
    o = held_karp(c, closed=False)
    assert o.order.tolist() == [0, 1, 2, 3] and o.cost == 3.0 and not o.closed
    assert heuristic_tour(c, closed=False).cost == 3.0
    assert held_karp(c).cost == 6.0
    assert o.legs() == [(0, 1), (1, 2), (2, 3)]
    assert held_karp(c).legs()[-1] == (held_karp(c).order[-1], 0)


def test_orders_are_deterministic_with_lowest_index_ties():
    c = np.ones((6, 6)) - np.eye(6)
    assert held_karp(c).order.tolist() == [0, 1, 2, 3, 4, 5]
    assert heuristic_tour(c).order.tolist() == [0, 1, 2, 3, 4, 5]
    rng = np.random.default_rng(9)
    c = _metric(rng, 30)
    assert np.array_equal(heuristic_tour(c).order, heuristic_tour(c).order)


def test_improve_tour_rejects_a_bad_order_and_infinite_costs_raise_unreachable():
    c = np.ones((3, 3))
    with pytest.raises(ValueError, match="start at node 0"):
        improve_tour(c, [1, 0, 2])
    c[1, 2] = np.inf
    with pytest.raises(UnreachableError, match="node 1 to node 2"):
        held_karp(c)


def test_tour_over_grid_path_costs_visits_the_corridor_in_order():
    free = np.zeros((9, 3, 1), dtype=bool)
    free[:, 1, 0] = True                                            # a 1-cell corridor
    cells = [(0, 1, 0), (6, 1, 0), (2, 1, 0), (8, 1, 0), (4, 1, 0)]
    c = pairwise_costs(free, cells)
    assert order_hps(c).cost == 16.0                               # out to x = 8 and back
    t = order_hps(c, closed=False)
    assert t.order.tolist() == [0, 2, 4, 1, 3] and t.cost == 8.0


@pytest.mark.parametrize("m", range(2, 9))
def test_the_plain_python_dp_answers_as_the_vectorised_one_even_on_ties(m):
    from gcs.trajectory.tour import _held_karp_layers, _held_karp_small
    rng = np.random.default_rng(m)
    for trial in range(120):
        if trial % 3 == 0:
            c = rng.uniform(1, 100, (m + 1, m + 1))
        elif trial % 3 == 1:                                    # few distinct costs: ties everywhere
            c = rng.integers(1, 4, (m + 1, m + 1)).astype(float)
        else:                                                   # points on a small lattice, Manhattan
            p = rng.integers(0, 3, (m + 1, 2)).astype(float)
            c = np.abs(p[:, None] - p[None]).sum(-1)
        np.fill_diagonal(c, 0.0)
        assert _held_karp_small(c, m) == _held_karp_layers(c, m)
