"""The fewest-HP search at scale (gcs.hp_search): its bound never exceeds the optimum, its answer is a cover."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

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
