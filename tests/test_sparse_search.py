"""gcs.hp_search and gcs.deploy_methods on gcs.sparse give the answers of their scipy.sparse version.

The reference is the code as it was (tests/scipy_hp_search.py), run on scipy-built inputs; the
ported code runs on gcs.sparse inputs (and on the scipy ones, which it still accepts).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs import _highs, sparse
from gcs import deploy_methods as dm
from gcs import hp_search as hs
from gcs.deploy_methods import disc_sets
from tests import scipy_hp_search as old

NEVER = 1e9        # a budget that does not expire: the searches are deterministic


def _problem(seed: int, big: bool = False):
    """GUs, candidate positions and their disc sets, (sets as CSR, as scipy csr_matrix)."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 400 if big else 60))
    c = int(rng.integers(1, 600 if big else 80))
    users = rng.uniform(0, 1000, (m, 2))
    pos = np.column_stack([rng.uniform(-100, 1100, (c, 2)), np.full(c, 120.0)])
    sets = disc_sets(users, pos, float(rng.uniform(50, 400)))
    return users, pos, sets, sparse.from_dense(sets, np.float64), sp.csr_matrix(sets, dtype=np.float64)


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_the_heuristics_pick_the_same_candidates(seed, big):
    users, pos, sets, ours, ref = _problem(seed, big)
    m = sets.shape[1]
    need = int(np.random.default_rng(seed).integers(1, m + 1))
    prefer = np.random.default_rng(seed + 1).integers(0, 2, sets.shape[0]).astype(float)
    assert _bits(hs.distinct_rows(ours, prefer, users, pos), old.distinct_rows(ref, prefer, users, pos))
    assert _bits(hs.distinct_rows(ours, None, users, pos), old.distinct_rows(ref, None, users, pos))
    a, ra = hs._csr(ours), old._csr(ref)
    assert hs.greedy_cover(a, need, 20) == old.greedy_cover(ra, need, 20)
    start = hs.greedy_cover(a, m, 5)
    assert hs.swap_refine(a, start, m, hs.Budget(NEVER)) == old.swap_refine(ra, start, m, hs.Budget(NEVER))
    assert (hs.heuristic_cover(a, need, 20, hs.Budget(NEVER))
            == old.heuristic_cover(ra, need, 20, hs.Budget(NEVER)))
    assert hs.greedy_prefixes(ours, 12) == old.greedy_prefixes(ref, 12)
    assert _bits(hs.max_cover(ours, 4, hs.Budget(NEVER)), old.max_cover(ref, 4, hs.Budget(NEVER)))
    assert _bits(hs.max_cover(sets, 4, hs.Budget(NEVER)), old.max_cover(sets, 4, hs.Budget(NEVER)))
    for chosen in (start, [], [0]):
        assert hs.served_count(ours, chosen) == old.served_count(ref, chosen) == hs.served_count(ref, chosen)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_the_lower_bound_is_the_same_float(seed, big):
    _, _, sets, ours, ref = _problem(seed, big)
    need = int(np.random.default_rng(seed).integers(1, sets.shape[1] + 1))
    a, ra = hs._csr(ours), old._csr(ref)
    for upper in (1.0, 3.0, 25.0):
        ours_b = hs.dual_bound(a, need, hs.Budget(NEVER), upper)
        assert _bits(ours_b, old.dual_bound(ra, need, hs.Budget(NEVER), upper))
        assert _bits(ours_b, hs.dual_bound(hs._csr(ref), need, hs.Budget(NEVER), upper))


def test_the_coverage_matrix_is_scipys():
    rng = np.random.default_rng(3)
    users = rng.uniform(0, 3000, (300, 2))
    pos = np.column_stack([rng.uniform(-200, 3200, (2000, 2)), np.full(2000, 150.0)])
    a = hs.coverage_matrix(users, pos, lambda u, p, c: disc_sets(u, p, 480.0), 480.0, tile_m=300.0)
    r, c = np.nonzero(disc_sets(users, pos, 480.0))
    perm = rng.permutation(len(r))                  # the tiles find the pairs in another order
    ref = old.coverage_matrix_coo(r[perm], c[perm], a.shape)
    for x, y in ((a.indptr, ref.indptr), (a.indices, ref.indices), (a.data, ref.data)):
        assert x.dtype == y.dtype and np.array_equal(x, y)


def _capture(monkeypatch, module):
    """Record the constraints ``module`` gives HiGHS (and solve them as before)."""
    seen = []

    def milp(c, constraints, *rest):
        seen.append((np.asarray(c), constraints))
        return _highs.milp(c, constraints, *rest)

    monkeypatch.setattr(module, "milp", milp)
    return seen


def _same_programme(ours, ref) -> None:
    (c1, cons1), (c2, cons2) = ours, ref
    assert _bits(c1, c2)
    got, want = _highs.constraint_arrays(cons1), _highs.constraint_arrays(cons2)
    for a, b in zip(got[:3], old.highs_arrays(cons2)):
        assert a.dtype == b.dtype and _bits(a, b)
    for a, b in zip(got[3:], want[3:]):
        assert _bits(a, b)


@pytest.mark.parametrize("seed", range(10))
def test_the_search_gives_highs_the_programme_it_gave_before(seed, monkeypatch):
    _, _, sets, ours, ref = _problem(seed)
    need = max(1, int(0.9 * sets.any(axis=0).sum()))
    seen = _capture(monkeypatch, hs)
    chosen, report = hs.fewest_cover(ours, need, 20, hs.Budget(30.0))
    again, report_ref = hs.fewest_cover(ref, need, 20, hs.Budget(30.0))       # scipy input: same route
    assert _bits(chosen, again) and report.lower_bound == report_ref.lower_bound
    assert len(seen) == 2                           # the exact stage ran (twice: gcs and scipy input)
    a = old._csr(ref)
    c_n, m = a.shape
    cost = np.concatenate([np.ones(c_n), -np.full(m, 1.0 / (m + 1))])
    bound = seen[0][1][1][2][0]                     # the MILP's bound on the number of HPs
    _same_programme(seen[0], (cost, old.milp_constraints(a, need, int(bound))))


def _old_dm_constraints(problem, rows):
    """deploy_methods._solve's constraints as they were built on scipy.sparse."""
    m = problem.sets.shape[1]
    incid = sp.csr_matrix(problem.sets.T.astype(np.float64))
    return [(sp.hstack([-incid, sp.identity(m, format="csr")], format="csr"), -np.inf, 0.0)] + rows


@pytest.mark.parametrize("seed", range(10))
def test_the_exact_programmes_are_the_same(seed, monkeypatch):
    users, pos, _, _, _ = _problem(seed)
    problem = dm.build_problem(users, pos[:, :2], 200.0, drop_dominated=True)
    c_n, m = problem.sets.shape
    if c_n == 0:
        return
    seen = _capture(monkeypatch, dm)
    dm.exact_max_cover(problem, 3, 30.0)
    budget = (sp.csr_matrix(np.concatenate([np.ones(c_n), np.zeros(m)])[None, :]), -np.inf, 3)
    _same_programme(seen[-1], (seen[-1][0], _old_dm_constraints(problem, [budget])))
    need = max(1, problem.coverable // 2)
    dm.exact_fewest(problem, need, 10, 30.0)
    row = sp.csr_matrix(np.vstack([np.concatenate([np.ones(c_n), np.zeros(m)]),
                                   np.concatenate([np.zeros(c_n), np.ones(m)])]))
    assert len(seen) == 2
    _same_programme(seen[-1], (seen[-1][0], _old_dm_constraints(problem, [(row, [-np.inf, need], [10, np.inf])])))
