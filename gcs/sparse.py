"""A small numpy-only sparse matrix: the compressed-sparse-row operations gcs needs, nothing more.

``import scipy.sparse`` costs ~0.14 s of a plan's start-up (issue 10) for a container of small
matrices.  :class:`CSR` holds the same four things as ``scipy.sparse.csr_array`` and every
operation here gives SciPy's answer bit for bit (``tests/test_sparse.py``):

* construction as SciPy builds a canonical CSR: from COO triplets (stable by row, then
  column; duplicates summed), from a dense array (its non-zeros in C order); index arrays
  int32 when they fit, int64 otherwise, as ``scipy.sparse`` chooses;
* ``a.T`` (SciPy's ``a.T.tocsr()``: stable by column), row selection, ``hstack``/``vstack``;
* sums in SciPy's order: ``row_sums`` with ``np.add.reduceat`` (as SciPy does),
  ``col_sums`` and ``a @ x`` accumulated entry by entry in storage order from 0.0
  (``np.bincount`` with weights, as SciPy's ``csr_matvec``);
* :meth:`CSR.csc_arrays` (what ``sp.csc_array(a)`` holds, for HiGHS) and :meth:`CSR.to_scipy`
  for the code that does need SciPy (it imports ``scipy.sparse`` only then).
"""

from __future__ import annotations

import numpy as np

_INT32_MAX = np.iinfo(np.int32).max


def _index_dtype(*sizes: int):
    """int32 when every size fits, as ``scipy.sparse.get_index_dtype``; int64 otherwise."""
    return np.int32 if max((0, *sizes)) <= _INT32_MAX else np.int64


def _frozen(a: np.ndarray) -> np.ndarray:
    v = np.asarray(a).view()
    v.setflags(write=False)
    return v


def _add_by(ids: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """out[k] = Σ values[ids == k] added one by one in order from 0.0 (float64, even when empty)."""
    return np.bincount(ids, weights=values, minlength=n).astype(np.float64, copy=False)


def _indptr(rows: np.ndarray, n_rows: int, dtype) -> np.ndarray:
    out = np.zeros(n_rows + 1, dtype=dtype)
    np.cumsum(np.bincount(rows, minlength=n_rows), out=out[1:])
    return out


class CSR:
    """An immutable CSR matrix (``indptr``, ``indices``, ``data``, ``shape``), scipy.sparse's layout.

    Build with :func:`from_coo`, :func:`from_dense`, :func:`identity`, :func:`as_csr`; the
    constructor takes the arrays as they are (read-only views, not checked)."""

    __slots__ = ("indptr", "indices", "data", "shape", "_scipy")

    def __init__(self, indptr, indices, data, shape):
        self.indptr, self.indices, self.data = _frozen(indptr), _frozen(indices), _frozen(data)
        self.shape = (int(shape[0]), int(shape[1]))
        self._scipy = None

    def __repr__(self) -> str:
        return f"CSR(shape={self.shape}, nnz={self.nnz}, dtype={self.data.dtype})"

    @property
    def nnz(self) -> int:
        return int(self.indptr[-1])

    @property
    def dtype(self):
        return self.data.dtype

    def row_ids(self) -> np.ndarray:
        """The row of each stored entry (SciPy's ``tocoo().row``), int64."""
        return np.repeat(np.arange(self.shape[0], dtype=np.int64), np.diff(self.indptr))

    def row(self, i: int) -> np.ndarray:
        """Column indices of row ``i`` (``a[i].indices``)."""
        return self.indices[self.indptr[i]:self.indptr[i + 1]]

    def with_data(self, data) -> CSR:
        """The same pattern with other values."""
        return CSR(self.indptr, self.indices, np.asarray(data), self.shape)

    def __neg__(self) -> CSR:
        return self.with_data(-self.data)

    @property
    def T(self) -> CSR:  # noqa: N802 - numpy's name
        """The transpose as a CSR (SciPy's ``a.T.tocsr()``): entries stable by column."""
        order = np.argsort(self.indices, kind="stable")
        idx = _index_dtype(*self.shape, self.nnz)
        return CSR(_indptr(self.indices, self.shape[1], idx), self.row_ids()[order].astype(idx),
                   self.data[order], self.shape[::-1])

    def rows(self, which) -> CSR:
        """The rows ``which`` (int indices, in that order, repeats allowed): SciPy's ``a[which]``."""
        which = np.asarray(which, dtype=np.int64).reshape(-1)
        start = self.indptr[which].astype(np.int64)
        size = (self.indptr[which + 1] - self.indptr[which]).astype(np.int64)
        idx = _index_dtype(len(which), self.shape[1], int(size.sum()))
        indptr = np.zeros(len(which) + 1, dtype=idx)
        np.cumsum(size, out=indptr[1:])
        pick = np.repeat(start - indptr[:-1], size) + np.arange(int(indptr[-1]))
        return CSR(indptr, self.indices[pick].astype(idx), self.data[pick], (len(which), self.shape[1]))

    def row_sums(self) -> np.ndarray:
        """Σ of each row (SciPy's ``a.sum(axis=1)``, same order: ``np.add.reduceat``)."""
        out = np.zeros(self.shape[0], dtype=np.result_type(self.data.dtype, np.float64))
        full = np.flatnonzero(np.diff(self.indptr))
        if full.size:
            out[full] = np.add.reduceat(self.data, self.indptr[full].astype(np.intp))
        return out

    def col_sums(self) -> np.ndarray:
        """Σ of each column (SciPy's ``a.sum(axis=0)``): added in storage order from 0.0, float64."""
        return _add_by(self.indices, self.data, self.shape[1])

    def __matmul__(self, x) -> np.ndarray:
        """``a @ x`` for a dense vector (N,) or matrix (N, K), float64, in ``csr_matvec``'s order."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape[0] != self.shape[1]:
            raise ValueError(f"CSR {self.shape} @ {x.shape}: dimension mismatch")
        r = self.row_ids()
        if x.ndim == 1:
            return _add_by(r, self.data * x[self.indices], self.shape[0])
        cols = [_add_by(r, self.data * x[self.indices, k], self.shape[0]) for k in range(x.shape[1])]
        return np.stack(cols, axis=1) if cols else np.zeros((self.shape[0], 0))

    def canonical(self) -> CSR:
        """Column indices sorted within each row, duplicates summed (SciPy's ``sum_duplicates``)."""
        n = self.nnz
        if n < 2:
            return self
        step = np.diff(self.indices.astype(np.int64))
        first = np.zeros(n, dtype=bool)
        first[self.indptr[:-1][self.indptr[:-1] < n]] = True
        if np.all(step[~first[1:]] > 0):
            return self
        return from_coo(self.row_ids(), self.indices, self.data, self.shape)

    def toarray(self) -> np.ndarray:
        """The dense matrix (duplicates added)."""
        out = np.zeros(self.shape, dtype=self.data.dtype)
        np.add.at(out, (self.row_ids(), self.indices), self.data)
        return out

    def csc_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(indptr, indices, data) of the same matrix in CSC form: what ``sp.csc_array(a)`` holds."""
        t = self.T
        return t.indptr, t.indices, t.data

    def to_scipy(self):
        """The same matrix as a ``scipy.sparse.csr_array`` (sharing the arrays; imports scipy.sparse)."""
        if self._scipy is None:
            from scipy.sparse import csr_array
            self._scipy = csr_array((self.data, self.indices, self.indptr), shape=self.shape)
        return self._scipy


def from_coo(rows, cols, data, shape) -> CSR:
    """The canonical CSR of COO triplets, as ``csr_array((data, (rows, cols)), shape)`` gives.

    Entries sorted by row, then column; duplicates summed in input order (SciPy sorts them with
    an unstable sort: the same sums when at most two entries share a place or the values are
    integers)."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1)
    cols = np.asarray(cols, dtype=np.int64).reshape(-1)
    data = np.asarray(data).reshape(-1)
    if int(shape[0]) * int(shape[1]) < 2**62:       # one int64 key: a faster sort, the same order
        key = rows * int(shape[1]) + cols
        order = np.argsort(key, kind="stable")
    else:
        order = np.lexsort((cols, rows))
    rows, cols, data = rows[order], cols[order], data[order]
    if rows.size > 1:
        new = np.r_[True, (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])]
        if not new.all():
            starts = np.flatnonzero(new)
            rows, cols, data = rows[starts], cols[starts], np.add.reduceat(data, starts)
    idx = _index_dtype(*shape, rows.size)
    return CSR(_indptr(rows, int(shape[0]), idx), cols.astype(idx), data, shape)


def from_dense(a, dtype=None) -> CSR:
    """The non-zeros of a 2-D array, row by row (``csr_array(a, dtype=dtype)``)."""
    a = np.asarray(a)
    if a.ndim != 2:
        raise ValueError(f"from_dense needs a 2-D array, got shape {a.shape}")
    r, c = np.nonzero(a)
    data = a[r, c] if dtype is None else a[r, c].astype(dtype)
    idx = _index_dtype(*a.shape, r.size)
    return CSR(_indptr(r, a.shape[0], idx), c.astype(idx), data, a.shape)


def identity(n: int) -> CSR:
    """The n × n identity, float64 (``sp.identity(n, format="csr")``)."""
    idx = _index_dtype(n)
    return CSR(np.arange(n + 1, dtype=idx), np.arange(n, dtype=idx), np.ones(n), (n, n))


def empty(shape) -> CSR:
    """A float64 matrix with no entries (``csr_array(shape)``)."""
    idx = _index_dtype(*shape)
    return CSR(np.zeros(int(shape[0]) + 1, dtype=idx), np.zeros(0, dtype=idx), np.zeros(0), shape)


def hstack(blocks) -> CSR:
    """Blocks side by side (``sp.hstack(blocks, format="csr")``): each row's entries block by block."""
    blocks = [as_csr(b) for b in blocks]
    n_rows = blocks[0].shape[0]
    if any(b.shape[0] != n_rows for b in blocks):
        raise ValueError("hstack: blocks differ in their number of rows")
    offsets = np.cumsum([0] + [b.shape[1] for b in blocks])
    rows = np.concatenate([b.row_ids() for b in blocks])
    cols = np.concatenate([b.indices.astype(np.int64) + o for b, o in zip(blocks, offsets)])
    data = np.concatenate([b.data for b in blocks])
    order = np.argsort(rows, kind="stable")
    idx = _index_dtype(n_rows, int(offsets[-1]), rows.size)
    return CSR(_indptr(rows, n_rows, idx), cols[order].astype(idx), data[order], (n_rows, int(offsets[-1])))


def vstack(blocks) -> CSR:
    """Blocks one above the other (``sp.vstack(blocks, format="csr")``)."""
    blocks = [as_csr(b) for b in blocks]
    n_cols = blocks[0].shape[1]
    if any(b.shape[1] != n_cols for b in blocks):
        raise ValueError("vstack: blocks differ in their number of columns")
    n_rows = sum(b.shape[0] for b in blocks)
    nnz = sum(b.nnz for b in blocks)
    idx = _index_dtype(n_rows, n_cols, nnz)
    starts = np.cumsum([0] + [b.nnz for b in blocks])
    indptr = np.concatenate([[0]] + [b.indptr[1:].astype(np.int64) + s for b, s in zip(blocks, starts)])
    return CSR(indptr.astype(idx), np.concatenate([b.indices for b in blocks]).astype(idx),
               np.concatenate([b.data for b in blocks]), (n_rows, n_cols))


def as_csr(a) -> CSR:
    """A :class:`CSR` of ``a``: a CSR as it is, a SciPy sparse matrix's arrays (as stored), a dense array's non-zeros."""
    if isinstance(a, CSR):
        return a
    if hasattr(a, "tocsr"):                       # a scipy.sparse matrix (never imported here)
        s = a.tocsr()
        return CSR(s.indptr, s.indices, s.data, s.shape)
    return from_dense(a)
