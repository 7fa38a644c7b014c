"""The sortie split (gcs.sorties): exact optimum for small N against brute force, heuristic feasibility beyond."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.errors import SafetyError
from gcs.sorties import SortieModel, split_sorties


def _metric(n: int, seed: int, side_m: float = 3000.0) -> np.ndarray:
    pts = np.random.default_rng(seed).random((n + 1, 2)) * side_m
    return np.linalg.norm(pts[:, None] - pts[None], axis=2)


def _tour_m(cost: np.ndarray, group) -> float:
    """Shortest closed tour home → group → home, by trying every order (brute force)."""
    best = np.inf
    for perm in itertools.permutations(group):
        seq = (0, *perm, 0)
        best = min(best, sum(cost[a, b] for a, b in zip(seq, seq[1:])))
    return best


def _partitions(items):
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for k in range(len(rest) + 1):
        for others in itertools.combinations(rest, k):
            remaining = [x for x in rest if x not in others]
            for tail in _partitions(remaining):
                yield [(first, *others)] + tail


def _brute_force(cost: np.ndarray, model: SortieModel) -> float:
    n = cost.shape[0] - 1
    best = np.inf
    for part in _partitions(list(range(1, n + 1))):
        times = [model.time_s(_tour_m(cost, g), len(g)) for g in part]
        if max(times) <= model.budget_s:
            best = min(best, sum(times))
    return best


def _time(cost, model, group) -> float:
    seq = (0, *group, 0)
    return model.time_s(sum(cost[a, b] for a, b in zip(seq, seq[1:])), len(group))


@pytest.mark.parametrize("seed", range(6))
def test_exact_split_is_the_least_total_time_of_every_partition(seed):
    n = 6 + seed % 2
    cost = _metric(n, seed)
    free = SortieModel(speed_m_s=10.0, dwell_s=60.0, overhead_s=40.0, budget_s=np.inf)
    whole = free.time_s(_tour_m(cost, range(1, n + 1)), n)
    alone = max(_time(cost, free, (v,)) for v in range(1, n + 1))
    model = SortieModel(10.0, 60.0, 40.0, budget_s=max(0.55 * whole, 1.01 * alone))
    split = split_sorties(cost, model)
    assert split.method == "exact" and len(split.groups) > 1
    assert sorted(v for g in split.groups for v in g) == list(range(1, n + 1))
    times = [_time(cost, model, g) for g in split.groups]          # recomputed from the groups' orders
    assert np.allclose(times, split.times_s) and max(times) <= model.budget_s
    assert split.total_s == pytest.approx(_brute_force(cost, model), rel=1e-9)


def test_one_sortie_when_the_whole_tour_fits():
    cost = _metric(8, 1)
    model = SortieModel(10.0, 60.0, 40.0, budget_s=1e6)
    split = split_sorties(cost, model)
    assert split.method == "single" and len(split.groups) == 1 and sorted(split.groups[0]) == list(range(1, 9))
    assert split.total_s == pytest.approx(model.time_s(_tour_m(cost, range(1, 9)), 8))


@pytest.mark.parametrize("n", [16, 30, 60])
def test_route_first_cluster_second_beyond_the_exact_size_keeps_every_sortie_within_budget(n):
    cost = _metric(n, n, side_m=5000.0)
    model = SortieModel(10.0, 30.0, 40.0, budget_s=1500.0)
    split = split_sorties(cost, model)
    assert split.method == "route-first-cluster-second" and len(split.groups) > 1
    assert sorted(v for g in split.groups for v in g) == list(range(1, n + 1))
    assert all(_time(cost, model, g) <= model.budget_s for g in split.groups)


def test_heuristic_is_never_better_than_the_exact_optimum():
    cost = _metric(10, 7)
    model = SortieModel(10.0, 60.0, 40.0, budget_s=900.0)
    exact = split_sorties(cost, model)
    heur = split_sorties(cost, model, exact_max_hps=0)
    assert exact.method == "exact" and heur.method == "route-first-cluster-second"
    assert heur.total_s >= exact.total_s - 1e-9
    assert all(_time(cost, model, g) <= model.budget_s for g in heur.groups)


def test_an_hp_no_sortie_can_reach_is_refused_by_name():
    pts = np.random.default_rng(3).random((6, 2)) * 3000.0
    pts[4] = (20_000.0, 0.0)                    # HP 4 is 20 km out
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    model = SortieModel(10.0, 60.0, 40.0, budget_s=1500.0)
    with pytest.raises(SafetyError, match="HP 4 alone takes .* more than the usable endurance 25.0 min"):
        split_sorties(cost, model)
