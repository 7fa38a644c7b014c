"""The fewest-HP search at scale (gcs.hp_search): its bound never exceeds the optimum, its answer is a cover."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from gcs import deploy as deploy_mod
from gcs import hp_search as hs
from gcs.config import DeployConfig
from gcs.deploy import select_hps
from gcs.deploy_methods import disc_sets


def _brute_fewest(sets: np.ndarray, need: int) -> int:
    c = sets.shape[0]
    for n in range(0, c + 1):
        for combo in itertools.combinations(range(c), n):
            if sets[list(combo)].any(axis=0).sum() >= need:
                return n
    return c + 1


@st.composite
def instances(draw):
    c = draw(st.integers(2, 9))
    m = draw(st.integers(3, 14))
    sets = np.array(draw(st.lists(st.lists(st.booleans(), min_size=m, max_size=m), min_size=c, max_size=c)))
    sets[draw(st.integers(0, c - 1))] |= ~sets.any(axis=0)          # every GU coverable
    need = draw(st.integers(1, m))
    return sets, need


@settings(max_examples=60, deadline=None)
@given(instances(), st.booleans())
def test_the_bound_never_exceeds_the_optimum_and_the_answer_serves_enough(inst, milp):
    sets, need = inst
    best = _brute_fewest(sets, need)
    old = hs.MILP_NONZEROS
    hs.MILP_NONZEROS = old if milp else -1
    try:
        chosen, rep = hs.fewest_cover(sets, need, sets.shape[0], hs.Budget(30.0))
    finally:
        hs.MILP_NONZEROS = old
    assert rep.lower_bound <= best <= rep.hps == len(chosen)
    assert sets[chosen].any(axis=0).sum() >= need
    assert rep.optimal == (rep.lower_bound == rep.hps)
    if milp:
        assert rep.optimal and rep.hps == best


def _lp_fewest(sets: np.ndarray, need: int) -> float:
    """The LP relaxation's optimum, by scipy's linprog: min Σ x  s.t.  y_m ≤ Σ_{c∋m} x_c, Σ y ≥ need,
    x ≥ 0, 0 ≤ y ≤ 1 (independent of gcs.hp_search)."""
    c, m = sets.shape
    cover = np.hstack([-sets.T.astype(float), np.eye(m)])                     # y_m − Σ_{c∋m} x_c ≤ 0
    count = np.concatenate([np.zeros(c), -np.ones(m)])[None, :]               # −Σ y ≤ −need
    res = linprog(np.concatenate([np.ones(c), np.zeros(m)]), A_ub=np.vstack([cover, count]),
                  b_ub=np.concatenate([np.zeros(m), [-need]]), bounds=[(0, None)] * c + [(0, 1)] * m,
                  method="highs")
    assert res.status == 0, res.message
    return float(res.fun)


def _without_milp(run):
    old = hs.MILP_NONZEROS
    hs.MILP_NONZEROS = -1
    try:
        return run()
    finally:
        hs.MILP_NONZEROS = old


#: a partial cover (8 GUs, 7 needed) where the bound with the need *largest* weights came out 2.33–3.0 (3):
#: "3 HPs, proven optimal", though candidates 3 and 4 serve 7 GUs and the LP optimum is 2
TWO_HP_SETS = [[], [1, 7], [0, 2, 3, 4], [1, 2, 3, 7], [4, 5, 6]]


def _dense(sets, m: int) -> np.ndarray:
    out = np.zeros((len(sets), m), dtype=bool)
    for c, gus in enumerate(sets):
        out[c, gus] = True
    return out


def test_the_bound_stays_at_or_below_the_lp_optimum_where_the_heuristic_misses_the_two_hp_cover():
    sets = _dense(TWO_HP_SETS, 8)
    assert _lp_fewest(sets, 7) == pytest.approx(2.0) and _brute_fewest(sets, 7) == 2
    for upper in (2.0, 3.0, 4.0, 5.0, 8.0):
        assert hs.dual_bound(hs._csr(sets), 7, hs.Budget(1e9), upper) <= 2.0 + 1e-9, upper
    chosen, rep = _without_milp(lambda: hs.fewest_cover(sets, 7, 5, hs.Budget(30.0)))
    assert rep.lower_bound <= 2 and sets[chosen].any(axis=0).sum() >= 7
    assert rep.optimal == (rep.hps == 2)          # "optimal" only if the heuristic found the 2-HP cover
    chosen, rep = hs.fewest_cover(sets, 7, 5, hs.Budget(30.0))
    assert rep.optimal and rep.hps == len(chosen) == 2 and rep.lower_bound == 2


def _random_instance(rng):
    """A small random partial cover: 1–8 candidates, 1–12 GUs, density 0.1–0.7, every GU coverable."""
    c, m = int(rng.integers(1, 9)), int(rng.integers(1, 13))
    sets = rng.random((c, m)) < rng.uniform(0.1, 0.7)
    sets[rng.integers(0, c)] |= ~sets.any(axis=0)
    return sets, int(rng.integers(1, m + 1))


def test_the_bound_never_exceeds_the_lp_optimum_on_random_small_instances():
    rng = np.random.default_rng(20240607)
    tight = 0
    for _ in range(300):
        sets, need = _random_instance(rng)
        lp = _lp_fewest(sets, need)
        a = hs._csr(sets)
        heur = hs.heuristic_cover(a, need, sets.shape[0], hs.Budget(1e9))
        for upper in (len(heur), len(heur) + 1.0, float(sets.shape[0] + 1)):
            bound = hs.dual_bound(a, need, hs.Budget(1e9), upper)
            assert bound <= lp + 1e-9, (sets.astype(int).tolist(), need, upper, bound, lp)
            tight += upper == len(heur) and math.ceil(bound - 1e-6) == math.ceil(lp - 1e-6)
    assert tight >= 290, tight          # and, rounded up, it is mostly as good as the LP itself


@settings(max_examples=100, deadline=None)
@given(instances())
def test_the_bound_never_exceeds_the_lp_optimum(inst):
    sets, need = inst
    lp = _lp_fewest(sets, need)
    a = hs._csr(sets)
    for upper in (1.0, 2.0, 3.0, float(sets.shape[0] + 1)):
        assert hs.dual_bound(a, need, hs.Budget(1e9), upper) <= lp + 1e-9


def _demanding_instance(rng):
    """Sparser sets (4–9 candidates, 6–12 GUs, density 0.15–0.5) and at least half the GUs needed: the
    heuristic misses the fewest HPs about once in 100, and the old bound then often claimed it optimal."""
    c, m = int(rng.integers(4, 10)), int(rng.integers(6, 13))
    sets = rng.random((c, m)) < rng.uniform(0.15, 0.5)
    sets[rng.integers(0, c)] |= ~sets.any(axis=0)
    return sets, int(rng.integers((m + 1) // 2, m + 1))


def test_a_cover_claimed_optimal_is_the_fewest_by_brute_force():
    rng = np.random.default_rng(7)
    claimed = missed = 0
    for k in range(1000):
        sets, need = _demanding_instance(rng)
        best = _brute_fewest(sets, need)
        for milp in (False, True) if k % 10 == 0 else (False,):
            run = lambda: hs.fewest_cover(sets, need, sets.shape[0], hs.Budget(30.0))  # noqa: E731
            chosen, rep = run() if milp else _without_milp(run)
            assert rep.lower_bound <= best <= rep.hps == len(chosen)
            assert sets[chosen].any(axis=0).sum() >= need
            assert rep.optimal == (rep.lower_bound == rep.hps)
            if rep.optimal:
                assert rep.hps == best, (sets.astype(int).tolist(), need, rep)
            claimed += rep.optimal and not milp
            missed += rep.hps > best
    assert missed > 0, "the heuristic found every optimum: the test shows nothing"
    assert claimed >= 900, claimed      # the bound alone proves most of them


def test_the_sparse_coverage_matrix_is_the_dense_one():
    rng = np.random.default_rng(3)
    users = rng.uniform(0, 3000, (300, 2))
    pos = np.column_stack([rng.uniform(-200, 3200, (2000, 2)), np.full(2000, 150.0)])
    a = hs.coverage_matrix(users, pos, lambda u, p, c: disc_sets(u, p, 480.0), 480.0, tile_m=300.0)
    assert (a.toarray() > 0).tolist() == disc_sets(users, pos, 480.0).tolist()


def test_a_thousand_gus_search_proves_its_answer_within_the_budget():
    rng = np.random.default_rng(1)
    users = rng.uniform(0, 2000, (1000, 2))
    pos = np.stack(np.meshgrid(np.arange(10, 2000, 20.0), np.arange(10, 2000, 20.0)), -1).reshape(-1, 2)
    a = sp.csr_matrix(disc_sets(users, pos, 488.0))
    chosen, rep = hs.fewest_cover(a, 900, 20, hs.Budget(60.0))
    assert int((np.asarray(a[chosen].sum(axis=0)) > 0).sum()) >= 900
    assert rep.lower_bound <= rep.hps == len(chosen) and rep.gap <= 0.25


def test_the_grid_search_takes_the_sparse_path_with_the_same_answer(monkeypatch):
    from tests.test_deploy import RING, make_grid
    grid = make_grid(np.zeros((50, 50)))
    dense = select_hps(RING, grid, 230.0, 150.0, DeployConfig(), seed=0)
    monkeypatch.setattr(deploy_mod, "DENSE_PAIRS", 0)
    sparse = select_hps(RING, grid, 230.0, 150.0, DeployConfig(), seed=0)
    assert sparse.n_hps == dense.n_hps and sparse.search.optimal and dense.search.optimal
    assert sparse.coverage.covered_count == dense.coverage.covered_count


def test_the_search_shows_its_progress_stage_by_stage(monkeypatch):
    from tests.test_deploy import RING, make_grid
    monkeypatch.setattr(deploy_mod, "DENSE_PAIRS", 0)
    seen = []
    select_hps(RING, make_grid(np.zeros((50, 50))), 230.0, 150.0, DeployConfig(), seed=0,
               progress=lambda what, done, total: seen.append((what, done, total)))
    stages = [w for w, _, _ in seen]
    assert stages[0] == "HP search: coverage matrix" and seen[0][2] >= 1
    for stage in ("HP search: greedy + local search", "HP search: lower bound (LP relaxation)"):
        assert stage in stages
    assert seen[-1] == ("HP search", 3, 3)


def _tied_instance(seed: int):
    """Discs of 3 to 6 GUs of 40 on a line, many candidates alike: several covers of the fewest HPs."""
    rng = np.random.default_rng(seed)
    m, c = 40, 120
    start = rng.integers(0, m - 3, size=c)
    width = rng.integers(3, 7, size=c)
    sets = np.zeros((c, m), dtype=bool)
    for k, (a, w) in enumerate(zip(start, width)):
        sets[k, a:a + w] = True
    return sp.csr_matrix(sets, dtype=np.float64), int(np.ceil(0.9 * m))


def test_the_hps_chosen_do_not_depend_on_the_cap():
    moved = 0
    for seed in range(8):
        sets, need = _tied_instance(seed)
        # HiGHS alone picks another optimum under another bound on the number of HPs …
        raw = {cap: tuple(hs.milp_fewest(sets, need, cap, 10.0)[0]) for cap in (12, 20, 100, 1000)}
        moved += len(set(raw.values())) > 1
        # … the search does not: the same HPs whatever --max-hps, as long as they fit under it
        runs = {cap: hs.fewest_cover(sets, need, cap, hs.Budget(30.0)) for cap in (12, 20, 100, 1000)}
        chosen = {cap: tuple(c) for cap, (c, _r) in runs.items()}
        assert len(set(chosen.values())) == 1, (seed, chosen)
        assert all(r.optimal for _c, r in runs.values())
        fewest = len(chosen[20])
        too_few, report = hs.fewest_cover(sets, need, fewest - 1, hs.Budget(30.0))
        assert too_few is None and report.lower_bound >= fewest
    assert moved > 0, "no instance where HiGHS's choice depends on the bound: the test shows nothing"
