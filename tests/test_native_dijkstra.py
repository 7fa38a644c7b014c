"""The C Dijkstra (gcs/trajectory/_dijkstra.c) answers as SciPy's: the same distances bit for bit, the
same predecessors on real-valued weights, and valid shortest-path predecessors on tie-heavy ones; the
C served matrix (_served.c) answers as numpy's expression."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra as scipy_dijkstra

from gcs import graph, sparse
from gcs.trajectory import _native

pytestmark = pytest.mark.skipif(_native.library() is None, reason="no C compiler: the native library cannot be built")


def _random_graph(rng, integer: bool):
    n = int(rng.integers(2, 60))
    m = int(rng.integers(1, 4 * n))
    i, j = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = np.unique(i * n + j, return_index=True)[1]          # one entry per (i, j): no duplicates summed
    i, j = i[keep], j[keep]
    m = len(i)
    w = rng.integers(1, 4, m).astype(float) if integer else rng.uniform(0.1, 10.0, m)
    return n, i, j, w


@pytest.mark.parametrize("directed", [True, False])
@pytest.mark.parametrize("integer", [False, True])
def test_native_distances_equal_scipys_bit_for_bit(directed, integer):
    rng = np.random.default_rng(7 + directed + 2 * integer)
    for _ in range(150):
        n, i, j, w = _random_graph(rng, integer)
        g = sparse.from_coo(i, j, w, (n, n))
        src = rng.integers(0, n, int(rng.integers(1, 4)))
        want, want_pred = scipy_dijkstra(csr_matrix((w, (i, j)), shape=(n, n)), directed=directed, indices=src,
                                         return_predecessors=True)
        dist, pred = _native.dijkstra(g, src, directed, True)
        assert np.array_equal(dist, want)
        if not integer:                       # no exact ties: the very same shortest-path tree
            assert np.array_equal(pred, want_pred)
        else:                                 # ties: a predecessor on a shortest path, none where SciPy has none
            assert np.array_equal(pred == -9999, want_pred == -9999)
            for k in range(len(src)):
                for v in np.flatnonzero(pred[k] != -9999):
                    u = pred[k, v]
                    edge = ((i == u) & (j == v)) | (((i == v) & (j == u)) if not directed else False)
                    assert edge.any() and dist[k, u] + w[edge].min() == dist[k, v]


def test_gcs_graph_dijkstra_runs_the_native_code_by_default(monkeypatch):
    monkeypatch.delenv("GCS_KERNELS", raising=False)
    graph.use(None)
    g = sparse.from_coo(np.array([0, 1]), np.array([1, 2]), np.array([1.5, 2.0]), (3, 3))
    assert np.array_equal(graph.dijkstra(g, 0), [0.0, 1.5, 3.5])
    assert graph.implementation() is _native.dijkstra


def test_gcs_kernels_numba_keeps_scipys_dijkstra(monkeypatch):
    monkeypatch.setenv("GCS_KERNELS", "numba")
    graph.use(None)
    try:
        g = sparse.from_coo(np.array([0, 1]), np.array([1, 2]), np.array([1.5, 2.0]), (3, 3))
        assert np.array_equal(graph.dijkstra(g, [0, 2], directed=False), [[0.0, 1.5, 3.5], [3.5, 2.0, 0.0]])
        assert graph.implementation() is not _native.dijkstra
    finally:
        graph.use(None)


def test_the_served_matrix_in_c_is_numpys_bit_for_bit(monkeypatch):
    from gcs.footprint import served_matrix
    rng = np.random.default_rng(11)
    for trial in range(60):
        p, s, m = (int(v) for v in rng.integers(1, 30, 3))
        st = rng.uniform(-50, 150, (p, s, 3))
        users = rng.uniform(-50, 150, (m, 2))
        if trial % 3 == 0:                              # on the grid: distances exactly d_jm happen
            st, users = np.round(st / 10) * 10, np.round(users / 10) * 10
        st[rng.random((p, s)) < 0.15] = np.nan          # stations that serve nobody
        up = rng.uniform(-3, 3, m) if trial % 2 else None
        d = float(rng.choice([30.0, 50.0, rng.uniform(5, 90)]))
        monkeypatch.delenv("GCS_KERNELS", raising=False)
        got = served_matrix(users, st, d, up)
        monkeypatch.setenv("GCS_KERNELS", "numba")      # the numpy expression
        want = served_matrix(users, st, d, up)
        assert got.dtype == want.dtype == np.bool_ and np.array_equal(got, want)
