"""gcs.sparse and gcs.graph give scipy.sparse's answers bit for bit (same arrays, same dtypes, same floats)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra as scipy_dijkstra

from gcs import _highs, graph, sparse
from gcs.sparse import CSR

SEEDS = st.integers(0, 2**32 - 1)


def _values(rng, n: int) -> np.ndarray:
    """Floats of mixed magnitudes and signs, so that a different summation order shows."""
    return rng.standard_normal(n) * 10.0 ** rng.integers(-8, 9, n)


def _random(rng, max_dim: int = 30, integers: bool = False):
    """(CSR, the scipy csr_matrix of the same COO triplets): random shape, density, duplicates."""
    shape = (int(rng.integers(0, max_dim)), int(rng.integers(0, max_dim)))
    n = int(rng.integers(0, 3 * shape[0] * shape[1] + 1)) if shape[0] * shape[1] else 0
    r, c = rng.integers(0, max(shape[0], 1), n), rng.integers(0, max(shape[1], 1), n)
    if not integers:          # SciPy sums duplicates in an unspecified order: keep one entry per place
        _, first = np.unique(r * (shape[1] + 1) + c, return_index=True)
        r, c = r[first], c[first]
    data = rng.integers(-5, 6, len(r)).astype(float) if integers else _values(rng, len(r))
    return sparse.from_coo(r, c, data, shape), sp.csr_matrix((data, (r, c)), shape=shape)


def _same(ours: CSR, ref) -> None:
    ref = ref.tocsr() if not isinstance(ref, sp.csr_matrix | sp.csr_array) else ref
    assert ours.shape == ref.shape
    for a, b in ((ours.indptr, ref.indptr), (ours.indices, ref.indices), (ours.data, ref.data)):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@settings(max_examples=150, deadline=None)
@given(SEEDS, st.booleans())
def test_triplets_give_scipys_canonical_csr(seed, integers):
    ours, ref = _random(np.random.default_rng(seed), integers=integers)
    _same(ours, ref)                   # sorted by row then column, duplicates summed, int32 indices


@settings(max_examples=100, deadline=None)
@given(SEEDS)
def test_a_dense_array_gives_scipys_csr(seed):
    rng = np.random.default_rng(seed)
    dense = rng.random((int(rng.integers(1, 25)), int(rng.integers(1, 25)))) < rng.random()
    _same(sparse.from_dense(dense, np.float64), sp.csr_matrix(dense, dtype=np.float64))
    _same(sparse.from_dense(dense.T, np.float64), sp.csr_matrix(dense.T.astype(np.float64)))
    _same(sparse.as_csr(dense), sp.csr_matrix(dense))
    assert np.array_equal(sparse.from_dense(dense).toarray(), dense)


@settings(max_examples=150, deadline=None)
@given(SEEDS)
def test_transpose_rows_and_negation_are_scipys(seed):
    rng = np.random.default_rng(seed)
    ours, ref = _random(rng)
    _same(ours.T, ref.T.tocsr())
    _same(-ours, -ref)
    which = rng.integers(0, max(ours.shape[0], 1), int(rng.integers(0, 12))) if ours.shape[0] else []
    _same(ours.rows(which), ref[list(which)] if len(which) else ref[[]])
    for i in range(ours.shape[0]):
        assert np.array_equal(ours.row(i), ref[i].indices)
    assert np.array_equal(ours.row_ids(), ref.tocoo().row)


@settings(max_examples=200, deadline=None)
@given(SEEDS)
def test_sums_and_products_add_in_scipys_order(seed):
    rng = np.random.default_rng(seed)
    ours, ref = _random(rng)
    assert _bits(ours.row_sums(), np.asarray(ref.sum(axis=1)).ravel())
    assert _bits(ours.col_sums(), np.asarray(ref.sum(axis=0)).ravel())
    x = _values(rng, ours.shape[1])
    assert _bits(ours @ x, ref @ x)
    xx = _values(rng, 2 * ours.shape[1]).reshape(-1, 2)
    assert _bits(ours @ xx, ref @ xx)


@settings(max_examples=100, deadline=None)
@given(SEEDS)
def test_stacking_is_scipys(seed):
    rng = np.random.default_rng(seed)
    a, ra = _random(rng)
    b, rb = _random(rng)
    rows = sparse.from_dense(rng.random((a.shape[0], int(rng.integers(1, 9)))) < 0.4, np.float64)
    _same(sparse.hstack([a, rows, sparse.identity(a.shape[0])]),
          sp.hstack([ra, rows.to_scipy(), sp.identity(a.shape[0], format="csr")], format="csr"))
    cols = sparse.from_dense(rng.random((int(rng.integers(1, 9)), a.shape[1])) < 0.4, np.float64)
    _same(sparse.vstack([a, cols]), sp.vstack([ra, cols.to_scipy()], format="csr"))
    _same(sparse.identity(b.shape[0]), sp.identity(b.shape[0], format="csr"))
    _same(sparse.empty(b.shape), sp.csr_matrix(b.shape))


@settings(max_examples=150, deadline=None)
@given(SEEDS)
def test_csc_arrays_are_what_scipy_gives_highs(seed):
    rng = np.random.default_rng(seed)
    ours, ref = _random(rng)
    csc = sp.csc_array(ref)
    for a, b in zip(ours.csc_arrays(), (csc.indptr, csc.indices, csc.data)):
        assert _bits(a, b)


def test_unsorted_scipy_input_is_made_canonical_as_sum_duplicates_does():
    rng = np.random.default_rng(4)
    for _ in range(30):
        _, ref = _random(rng, integers=True)
        shuffled = ref.copy()
        for i in range(ref.shape[0]):                   # reverse each row's entries: unsorted indices
            lo, hi = ref.indptr[i], ref.indptr[i + 1]
            shuffled.indices[lo:hi] = ref.indices[lo:hi][::-1]
            shuffled.data[lo:hi] = ref.data[lo:hi][::-1]
        shuffled.has_sorted_indices = False
        expect = shuffled.copy()
        expect.sum_duplicates()
        _same(sparse.as_csr(shuffled).canonical(), expect)
        _same(sparse.as_csr(ref).canonical(), ref)


def test_a_csr_is_read_only_and_round_trips_through_scipy():
    ours, ref = _random(np.random.default_rng(9))
    with pytest.raises(ValueError):
        ours.data[:] = 0.0
    _same(ours, ours.to_scipy())
    assert np.array_equal(ours.toarray(), ref.toarray())
    assert ours.to_scipy() is ours.to_scipy()


def _highs_constraints(rng, make):
    """A set-cover programme's constraints as deploy_methods / hp_search build them, by ``make``."""
    c_n, m = int(rng.integers(1, 30)), int(rng.integers(1, 40))
    sets = rng.random((c_n, m)) < 0.3
    if make == "scipy":
        cover = sp.hstack([-sp.csr_matrix(sets.T.astype(np.float64)), sp.identity(m, format="csr")], format="csr")
        row = sp.csr_matrix(np.vstack([np.r_[np.ones(c_n), np.zeros(m)], np.r_[np.zeros(c_n), np.ones(m)]]))
        budget = sp.csr_matrix(np.r_[np.ones(c_n), np.zeros(m)][None, :])
    else:
        cover = sparse.hstack([-sparse.from_dense(sets.T, np.float64), sparse.identity(m)])
        row = sparse.from_dense(np.vstack([np.r_[np.ones(c_n), np.zeros(m)], np.r_[np.zeros(c_n), np.ones(m)]]))
        budget = sparse.from_dense(np.r_[np.ones(c_n), np.zeros(m)][None, :])
    return [(cover, -np.inf, 0.0), (row, [-np.inf, 3], [5, np.inf])], [(cover, -np.inf, 0.0), (budget, -np.inf, 4)]


@pytest.mark.parametrize("seed", range(20))
def test_highs_receives_the_same_csc_arrays_as_from_scipy(seed):
    from tests.scipy_hp_search import highs_arrays
    ours = _highs_constraints(np.random.default_rng(seed), "gcs")
    ref = _highs_constraints(np.random.default_rng(seed), "scipy")
    for o, r in zip(ours, ref):
        got = _highs.constraint_arrays(o)
        for a, b in zip(got[:3], highs_arrays(r)):
            assert _bits(a, b)
        for a, b in zip(got, _highs.constraint_arrays(r)):       # scipy blocks still accepted
            assert _bits(a, b)


def _random_graph(rng, symmetric: bool):
    n = int(rng.integers(1, 40))
    k = int(rng.integers(0, 4 * n))
    i, j = rng.integers(0, n, k), rng.integers(0, n, k)
    keep = np.unique(i * n + j, return_index=True)[1]
    i, j = i[keep], j[keep]
    w = rng.choice([1.0, 2.0, np.sqrt(2.0), rng.random() + 0.5], len(i))     # ties: predecessors must agree
    if symmetric:
        up = i < j
        i, j, w = np.r_[i[up], j[up]], np.r_[j[up], i[up]], np.r_[w[up], w[up]]
    return sparse.from_coo(i, j, w, (n, n)), sp.csr_matrix((w, (i, j)), shape=(n, n))


@settings(max_examples=150, deadline=None)
@given(SEEDS, st.booleans(), st.booleans())
def test_dijkstra_is_scipys_on_the_same_graph(seed, directed, symmetric):
    rng = np.random.default_rng(seed)
    ours, ref = _random_graph(rng, symmetric)
    src = rng.integers(0, ours.shape[0], int(rng.integers(1, 5)))
    d, p = graph.dijkstra(ours, src, directed=directed, return_predecessors=True)
    rd, rp = scipy_dijkstra(ref, directed=directed, indices=src, return_predecessors=True)
    assert _bits(d, rd) and np.array_equal(p == -9999, rp == -9999)
    # ties everywhere: the predecessors may differ from SciPy's (tests/test_native_dijkstra.py), never
    # lie off a shortest path
    dense = ref.toarray()
    w = np.where(dense > 0, dense, np.inf)
    if not directed:
        w = np.minimum(w, w.T)
    for k in range(len(src)):
        v = np.flatnonzero(p[k] != -9999)
        assert np.array_equal(d[k, p[k, v]] + w[p[k, v], v], d[k, v])
    one = int(src[0])
    assert _bits(graph.dijkstra(ours, one, directed=directed), scipy_dijkstra(ref, directed=directed, indices=one))


def test_another_dijkstra_can_be_put_in():
    calls = []

    def fake(g, sources, directed, preds):
        calls.append((g.shape, sources.tolist(), directed, preds))
        return np.zeros((len(sources), g.shape[0])), None

    try:
        graph.use(fake)
        assert graph.dijkstra(sparse.identity(3), 1).tolist() == [0.0, 0.0, 0.0]
    finally:
        graph.use(None)
    assert calls == [((3, 3), [1], True, False)]
    assert graph.dijkstra(sparse.identity(3), 1).tolist() == [np.inf, 0.0, np.inf]      # the default again


def test_the_sparse_modules_and_the_search_load_without_scipy_sparse():
    code = ("import sys; import gcs.sparse, gcs.graph, gcs.hp_search, gcs.deploy, gcs._highs; "
            "import gcs.trajectory.anyangle, gcs.trajectory.search; "
            "print(sorted(m for m in sys.modules if m.startswith('scipy.sparse')))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
