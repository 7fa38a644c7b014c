"""The start-up shortcuts into SciPy (gcs._highs, gcs._scipy_parts) give SciPy's own answers."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint
from scipy.optimize import milp as scipy_milp
from scipy.sparse.csgraph import dijkstra as scipy_dijkstra

from gcs import _highs
from gcs._scipy_parts import dijkstra_function


def _cover_programme(rng, c_n: int, m: int, need: int, n_max: int):
    """A random partial set cover programme shaped like gcs.deploy_methods.exact_fewest's."""
    sets = rng.random((c_n, m)) < 0.25
    sets[rng.integers(0, c_n, m), np.arange(m)] = True          # every GU coverable
    cost = np.concatenate([np.ones(c_n), -np.full(m, 1.0 / (m + 1))])
    cover = sp.hstack([-sp.csr_matrix(sets.T.astype(float)), sp.identity(m, format="csr")], format="csr")
    row = sp.csr_matrix(np.vstack([np.r_[np.ones(c_n), np.zeros(m)], np.r_[np.zeros(c_n), np.ones(m)]]))
    return cost, [(cover, -np.inf, 0.0), (row, [-np.inf, need], [n_max, np.inf])]


@pytest.mark.parametrize("seed", range(12))
def test_direct_highs_gives_scipy_milps_solution(seed):
    rng = np.random.default_rng(seed)
    c_n, m = int(rng.integers(3, 40)), int(rng.integers(2, 60))
    need = int(rng.integers(1, m + 1))
    n_max = int(rng.integers(1, 8))
    cost, cons = _cover_programme(rng, c_n, m, need, n_max)
    ours = _highs.milp(cost, cons, np.ones(c_n + m), 0.0, 1.0, 10.0)
    ref = scipy_milp(cost, constraints=[LinearConstraint(a, lo, hi) for a, lo, hi in cons],
                     integrality=np.ones(c_n + m), bounds=Bounds(0.0, 1.0),
                     options={"time_limit": 10.0, "presolve": True})
    assert _highs._load_core() is not None          # the direct route ran, not the fallback
    assert ours.status == ref.status
    assert ours.message == ref.message
    if ref.x is None:
        assert ours.x is None
    else:
        assert np.array_equal(ours.x, ref.x)
        assert ours.mip_dual_bound == ref.mip_dual_bound


def test_infeasible_programme_reports_scipys_status():
    rng = np.random.default_rng(0)
    cost, cons = _cover_programme(rng, 5, 10, 10, 0)          # 10 GUs with no HP: infeasible
    ours = _highs.milp(cost, cons, np.ones(15), 0.0, 1.0, 10.0)
    assert ours.status == 2 and ours.x is None


def test_fallback_route_is_scipy_optimize(monkeypatch):
    rng = np.random.default_rng(3)
    cost, cons = _cover_programme(rng, 12, 20, 15, 5)
    direct = _highs.milp(cost, cons, np.ones(32), 0.0, 1.0, 10.0)
    monkeypatch.setattr(_highs, "_core_cache", [None])
    fallback = _highs.milp(cost, cons, np.ones(32), 0.0, 1.0, 10.0)
    assert np.array_equal(direct.x, fallback.x) and direct.message == fallback.message


def test_dijkstra_is_scipys():
    assert dijkstra_function() is scipy_dijkstra
    g = sp.random(30, 30, density=0.2, random_state=1, format="csr")
    assert np.array_equal(dijkstra_function()(g, indices=[0, 3]), scipy_dijkstra(g, indices=[0, 3]))


def test_the_pieces_load_without_their_packages_and_the_packages_still_import():
    code = ("import sys; from gcs._scipy_parts import dijkstra_function, highs_core; d = dijkstra_function(); "
            "h = highs_core(); assert h is not None; "
            "assert 'scipy.sparse.csgraph' not in sys.modules and 'scipy.optimize' not in sys.modules; "
            "assert 'scipy.linalg' not in sys.modules; "
            "import scipy.sparse.csgraph as cg, scipy.optimize as so; "
            "assert cg.dijkstra is d and cg.laplacian is not None; "
            "assert sys.modules['scipy.optimize._highspy._core'] is h; "
            "r = so.milp([1.0, 1.0], constraints=so.LinearConstraint([[1.0, 1.0]], 1.0, 2.0), integrality=[1, 1]); "
            "assert r.status == 0 and r.x.sum() == 1.0")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
