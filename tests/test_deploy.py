"""Deployment: coverage rate (eq. 3), Algorithm 1, flyable HPs, greedy and exact HP selection."""

from __future__ import annotations

import dataclasses
import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs import deploy_methods as dm
from gcs import hp_search as hs
from gcs.config import DeployConfig
from gcs.deploy import coverage_rate, coverage_sweep, select_hps, select_hps_free
from gcs.errors import ConfigError, CoverageError, PlanningError, SiteError, UnreachableError
from gcs.grid import Grid

METHODS = ("kmeans", "greedy", "exact")
Z = np.array([120.0, 140.0, 160.0, 180.0])


def make_grid(top: np.ndarray, cell_m: float = 20.0, x0: float = 0.0, y0: float = 0.0) -> Grid:
    """A grid from a hand-made ceiling (blocked iff ceiling above the cube's bottom face)."""
    top = np.asarray(top, dtype=float)
    blocked = top[:, :, None] > (Z - cell_m / 2)[None, None, :]
    return Grid(x0=x0, y0=y0, cell_m=cell_m, z_m=Z, top_m=top, blocked=blocked)


def clumps(centres, sizes, spread_m=20.0, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([np.asarray(c) + rng.uniform(-spread_m, spread_m, (s, 2)) for c, s in zip(centres, sizes)])


# ----------------------------------------------------------------- coverage rate, eq. (3)

def test_union_counts_a_gu_covered_by_two_hps_once():
    users = np.array([[0.0, 0.0], [100.0, 0.0], [1000.0, 0.0]])
    rep = coverage_rate(users, np.array([[0.0, 0.0], [50.0, 0.0]]), 200.0)
    assert rep.covers.sum() == 4                   # Σ A_n counts GUs 0 and 1 twice
    assert rep.covered_count == 2 and rep.rate == pytest.approx(2 / 3)
    assert rep.covered.tolist() == [True, True, False]
    assert rep.covers.shape == (2, 3) and rep.users == 3


def test_coverage_radius_is_inclusive_and_horizontal():
    users = np.array([[500.0, 0.0], [500.001, 0.0]])
    rep = coverage_rate(users, np.array([[0.0, 0.0, 150.0]]), 500.0)   # altitude ignored
    assert rep.covered.tolist() == [True, False]


def test_coverage_with_no_hps_is_zero():
    rep = coverage_rate(np.array([[0.0, 0.0]]), np.zeros((0, 2)), 100.0)
    assert rep.rate == 0.0 and rep.covers.shape == (0, 1)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 12), st.integers(0, 5), st.floats(10.0, 800.0))
def test_coverage_rate_matches_a_loop_and_never_drops_when_an_hp_is_added(seed, m, n, r):
    rng = np.random.default_rng(seed)
    users, hps = rng.uniform(0, 2000, (m, 2)), rng.uniform(0, 2000, (n + 1, 2))
    rep = coverage_rate(users, hps[:n], r)
    loop = sum(any(np.hypot(*(u - h)) <= r for h in hps[:n]) for u in users)
    assert rep.covered_count == loop and rep.rate == loop / m
    assert coverage_rate(users, hps, r).covered_count >= rep.covered_count


# ----------------------------------------------------------------- Algorithm 1 and the fewest-N search

FOUR = clumps([(0, 0), (3000, 0), (0, 3000), (3000, 3000)], [10, 10, 10, 5])   # 35 GUs


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("threshold, expected", [(0.85, 3), (0.9, 4), (0.2, 1)])
def test_fewest_n_search_returns_the_smallest_n_reaching_the_threshold(method, threshold, expected):
    sweep = coverage_sweep(FOUR, 300.0, 6, DeployConfig(method=method), seed=0)
    if method == "kmeans":
        # K-means minimises distance, not coverage: with fewer clusters than clumps a centroid
        # lands between clumps and covers neither, so it needs more HPs than the others
        expected = int(np.argmax(sweep >= threshold)) + 1
        assert expected == {0.85: 4, 0.9: 4, 0.2: 3}[threshold]
    dep = select_hps_free(FOUR, 300.0, None, DeployConfig(method=method, threshold=threshold), seed=0)
    assert dep.n_hps == expected
    assert dep.coverage.rate >= threshold
    assert (sweep[:expected - 1] < threshold).all()


def test_fixed_n_kmeans_uses_exactly_n_clusters():
    dep = select_hps_free(FOUR, 300.0, 6, DeployConfig(method="kmeans"), seed=1)
    assert dep.n_hps == 6 and dep.method == "kmeans" and dep.coverage.rate == 1.0
    assert dep.coverage.covers.shape == (6, 35)


@pytest.mark.parametrize("method", METHODS)
def test_unreachable_threshold_is_a_clear_coverage_error(method):
    cfg = DeployConfig(method=method, threshold=0.9, max_hps=2)
    with pytest.raises(CoverageError) as exc:
        select_hps_free(FOUR, 300.0, None, cfg, seed=0)
    msg = str(exc.value)
    assert "no N <= 2 HPs reaches" in msg
    assert re.search(r"the best is Υ = \d\.\d{3} \(\d+/35 GUs within r_s = 300\.0 m\) at N = [12]", msg)   # best rate and where
    if method != "kmeans":
        assert "Υ = 0.571 (20/35 GUs within r_s = 300.0 m) at N = 2" in msg
    for hint in ("--radius", "--threshold", "--max-hps"):
        assert hint in msg


@pytest.mark.parametrize("method", METHODS)
def test_fixed_n_below_threshold_raises_unless_not_enforced(method):
    cfg = DeployConfig(method=method, threshold=0.9)
    with pytest.raises(CoverageError, match="--hps 2"):
        select_hps_free(FOUR, 300.0, 2, cfg, seed=0)
    dep = select_hps_free(FOUR, 300.0, 2, cfg, seed=0, enforce_threshold=False)
    assert dep.n_hps == 2 and dep.coverage.covered_count == (20 if method != "kmeans" else 0)


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_gives_identical_deployments(method):
    users = np.random.default_rng(7).uniform(0, 2000, (40, 2))
    grid = make_grid(np.full((100, 100), -np.inf))
    cfg = DeployConfig(method=method)
    a, b = (select_hps(users, grid, 500.0, 150.0, cfg, seed=3) for _ in range(2))
    assert a.hps_m.tobytes() == b.hps_m.tobytes() and a.cells.tobytes() == b.cells.tobytes()
    c, d = (select_hps_free(users, 500.0, 5, cfg, seed=3, enforce_threshold=False) for _ in range(2))
    assert c.hps_m.tobytes() == d.hps_m.tobytes()


def test_inputs_are_checked():
    with pytest.raises(SiteError, match="no ground users"):
        select_hps_free(np.zeros((0, 2)), 500.0)
    with pytest.raises(ConfigError, match="radius"):
        select_hps_free(FOUR, 0.0)
    with pytest.raises(ConfigError, match="--hps 40"):
        select_hps_free(FOUR, 300.0, 40, DeployConfig(method="kmeans"))


# ----------------------------------------------------------------- flyable HPs on the grid

RING = np.array([[500 + 200 * np.cos(a), 500 + 200 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 12, False)]
                + [[640.0, 500.0], [660.0, 520.0]])          # centroid near (500+, 500), more GUs east


def _check_move_rule(dep, grid, users, centroid, search_m, r):
    """The chosen cube maximises cluster (all GUs here) coverage among free cubes within search_m."""
    i, j = np.meshgrid(np.arange(grid.shape[0]), np.arange(grid.shape[1]), indexing="ij")
    e, n, _ = grid.centre(i, j, 0)
    dist = np.hypot(e - centroid[0], n - centroid[1])
    k = dep.cells[0, 2]
    ok = ~grid.blocked[:, :, k] & (dist <= search_m)
    score = ((e[..., None] - users[:, 0]) ** 2 + (n[..., None] - users[:, 1]) ** 2 <= r ** 2).sum(-1)
    best = score[ok].max()
    ci, cj = dep.cells[0, :2]
    assert score[ci, cj] == best
    assert dist[ci, cj] == pytest.approx(dist[ok & (score == best)].min())


@pytest.mark.parametrize("kind", ["obstacle", "no-fly"])
def test_kmeans_hp_inside_an_obstacle_or_no_fly_zone_moves_to_a_free_cube(kind):
    top = np.full((50, 50), -np.inf)
    top[20:35, 20:30] = 200.0 if kind == "obstacle" else np.inf   # over the centroid (≈ 505 m, 501 m)
    grid = make_grid(top)
    cfg = DeployConfig(method="kmeans", hps=1, threshold=0.5, search_radius_m=300.0)
    dep = select_hps(RING, grid, 230.0, 150.0, cfg, seed=0)
    assert len(dep.moved) == 1
    idx, frm, to, reason = dep.moved[0]
    assert idx == 0 and ("obstacle" in reason if kind == "obstacle" else "no-fly" in reason)
    i, j, k = dep.cells[0]
    assert not grid.blocked[i, j, k] and k == grid.layer_of(150.0)
    assert tuple(dep.hps_m[0, :2]) == pytest.approx(to) and dep.hps_m[0, 2] == 140.0
    assert np.allclose(frm, dep.raw_xy[0])
    # the coverage reported is that of the cube actually flown, recomputed after the move
    again = coverage_rate(RING, dep.hps_m, 230.0)
    assert dep.coverage.covered_count == again.covered_count
    assert again.covered_count < coverage_rate(RING, dep.raw_xy, 230.0).covered_count
    _check_move_rule(dep, grid, RING, dep.raw_xy[0], 300.0, 230.0)


def test_free_centroid_is_snapped_to_its_cube_centre_and_coverage_is_of_the_centre():
    grid = make_grid(np.full((50, 50), -np.inf))
    dep = select_hps(RING, grid, 230.0, 150.0, DeployConfig(method="kmeans", hps=1, threshold=0.5), seed=0)
    assert dep.moved == ()
    i, j = grid.cell_of(*dep.raw_xy[0])
    assert tuple(dep.cells[0]) == (i, j, 1)
    assert dep.hps_m[0].tolist() == [float(v) for v in grid.centre(i, j, 1)]
    assert dep.coverage.covered_count == coverage_rate(RING, dep.hps_m, 230.0).covered_count


def test_hp_goes_to_another_layer_of_the_band_when_the_swarm_layer_is_blocked_everywhere():
    grid = make_grid(np.full((50, 50), 150.0))              # blocks 120 and 140 m layers, 160 m is free
    for method in METHODS:
        dep = select_hps(RING, grid, 230.0, 140.0, DeployConfig(method=method, threshold=0.5), seed=0)
        assert (dep.cells[:, 2] == 2).all() and (dep.hps_m[:, 2] == 160.0).all(), method


def test_centroid_outside_the_grid_is_moved_inside():
    grid = make_grid(np.full((20, 20), -np.inf))            # 400 m x 400 m, GUs centred at (500, 500)
    dep = select_hps(RING, grid, 230.0, 150.0, DeployConfig(method="kmeans", hps=1, threshold=0.1), seed=0)
    assert dep.moved[0][3] == "outside the grid"
    assert 0 <= dep.cells[0, 0] < 20 and 0 <= dep.cells[0, 1] < 20


def test_hp_that_cannot_be_placed_names_the_cluster_and_why():
    top = np.full((50, 50), -np.inf)
    top[5:45, 5:45] = np.inf
    grid = make_grid(top)
    cfg = DeployConfig(method="kmeans", hps=1, threshold=0.5, search_radius_m=100.0)
    with pytest.raises(UnreachableError, match=r"cluster 0 .*no-fly zone.*within 100 m"):
        select_hps(RING, grid, 230.0, 150.0, cfg, seed=0)


@pytest.mark.parametrize("method", ["greedy", "exact"])
def test_coverage_methods_choose_free_cube_centres_only(method):
    top = np.full((100, 100), -np.inf)
    top[10:90, 45:55] = np.inf                              # a no-fly strip through the middle
    top[20:40, 20:40] = 300.0
    grid = make_grid(top)
    users = np.random.default_rng(2).uniform(0, 2000, (40, 2))
    dep = select_hps(users, grid, 500.0, 150.0, DeployConfig(method=method), seed=0)
    i, j, k = dep.cells.T
    assert not grid.blocked[i, j, k].any() and dep.moved == ()
    e, n, u = grid.centre(i, j, k)
    assert np.allclose(dep.hps_m, np.column_stack([e, n, u]))
    assert dep.coverage.rate >= 0.9
    assert dep.coverage.covered_count == coverage_rate(users, dep.hps_m, 500.0).covered_count


# ----------------------------------------------------------------- greedy and exact

def test_candidate_set_is_sufficient_every_disc_is_dominated_by_a_candidate():
    rng = np.random.default_rng(5)
    users = rng.uniform(0, 1000, (12, 2))
    cand = dm.circle_candidates(users, 250.0)
    cand_sets = coverage_rate(users, cand, 250.0).covers
    for q in rng.uniform(-200, 1200, (400, 2)):
        s = coverage_rate(users, q[None], 250.0).covers[0]
        assert (cand_sets[:, s].all(axis=1)).any()


def _brute_force_min(users, r, need):
    p = dm.build_problem(users, dm.circle_candidates(users, r), r)
    for k in range(1, len(users) + 1):
        for combo in itertools.combinations(range(p.sets.shape[0]), k):
            if p.sets[list(combo)].any(axis=0).sum() >= need:
                return k
    return None


@pytest.mark.parametrize("seed", range(4))
def test_exact_matches_brute_force_and_greedy_is_never_better(seed):
    users = np.random.default_rng(seed).uniform(0, 1000, (9, 2))
    r = 220.0
    for threshold in (0.6, 1.0):
        cfg = DeployConfig(threshold=threshold, max_hps=9)
        need = int(np.ceil(threshold * 9 - 1e-9))
        exact = select_hps_free(users, r, None, dataclasses.replace(cfg, method="exact"), seed)
        greedy = select_hps_free(users, r, None, dataclasses.replace(cfg, method="greedy"), seed)
        assert exact.n_hps == _brute_force_min(users, r, need)
        assert exact.n_hps <= greedy.n_hps
    rates = {m: coverage_sweep(users, r, 5, DeployConfig(method=m), seed) for m in METHODS}
    assert (rates["exact"] >= rates["greedy"] - 1e-12).all()
    assert (rates["exact"] >= rates["kmeans"] - 1e-12).all()
    assert (np.diff(rates["exact"]) >= 0).all()


def test_greedy_refinement_never_lowers_coverage():
    users = np.random.default_rng(11).uniform(0, 2000, (50, 2))
    p = dm.build_problem(users, dm.circle_candidates(users, 500.0), 500.0)
    order = dm.greedy_order(p, 6)
    for n in range(1, 7):
        assert dm.covered_count(p, dm.refine(p, order[:n])) >= dm.covered_count(p, order[:n])


def test_greedy_and_exact_fly_no_useless_hp_for_a_fixed_n():
    for method in ("greedy", "exact"):
        dep = select_hps_free(FOUR, 300.0, 8, DeployConfig(method=method), seed=0)
        assert dep.n_hps == 4 and dep.coverage.rate == 1.0


def test_a_programme_too_large_for_the_milp_gets_the_heuristic_with_its_bound(monkeypatch):
    monkeypatch.setattr(hs, "MILP_NONZEROS", 10)
    dep = select_hps_free(FOUR, 300.0, None, DeployConfig(method="exact"))
    assert dep.coverage.rate >= 0.9 and dep.search.method.startswith("greedy + local search")
    assert dep.search.hps == dep.n_hps and 1 <= dep.search.lower_bound <= dep.n_hps


def test_an_expired_budget_keeps_the_heuristic_and_says_what_was_achieved():
    users = np.random.default_rng(5).uniform(0, 2000, (60, 2))
    dep = select_hps_free(users, 300.0, None, DeployConfig(method="exact", time_limit_s=1e-6))
    s = dep.search
    assert dep.coverage.rate >= 0.9 and s.hps == dep.n_hps and s.lower_bound < s.hps and not s.optimal
    assert s.gap == pytest.approx((s.hps - s.lower_bound) / s.hps)
    assert "1e-06 s budget ran out" in s.note and f"{s.hps} HPs serve" in s.note
    assert f"lower bound {s.lower_bound}" in s.note


def test_grid_without_free_cube_near_the_gus_says_so():
    grid = make_grid(np.full((50, 50), np.inf))
    for method in ("greedy", "exact"):
        with pytest.raises(CoverageError, match="only 0 of 14 GUs can be served from a free cube"):
            select_hps(RING, grid, 230.0, 150.0, DeployConfig(method=method), seed=0)
    with pytest.raises(CoverageError, match="could not be placed: .*cluster 0"):
        select_hps(RING, grid, 230.0, 150.0, DeployConfig(method="kmeans", max_hps=3), seed=0)
