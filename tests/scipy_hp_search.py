"""gcs.hp_search's numerical core as it was on scipy.sparse (commit 4f6be82): the reference of tests/test_sparse.py.

Those functions copied verbatim (docstrings cut), so that the port to :mod:`gcs.sparse` is checked
against the code it replaced, on the same inputs, for equal answers bit for bit.  One exception:
``dual_bound`` carries the later fix of its Lagrangian value (the ``need`` *smallest* GU weights, not
the largest, which could exceed the optimum), so that the port is still compared with it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from gcs.hp_search import BOUND_ITERATIONS, Budget


def coverage_matrix_coo(rows, cols, shape) -> sp.csr_matrix:
    """coverage_matrix's last step: the (r, c) pairs found tile by tile as a CSR of ones."""
    out = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=shape)
    out.sum_duplicates()
    out.data[:] = 1.0
    return out


def _csr(sets) -> sp.csr_matrix:
    a = sp.csr_matrix(sets, dtype=np.float64) if not sp.issparse(sets) else sets.tocsr().astype(np.float64)
    a.sum_duplicates()
    a.data[:] = 1.0
    return a


def distinct_rows(a: sp.csr_matrix, prefer: np.ndarray | None, users_xy, pos_m) -> np.ndarray:
    a = _csr(a)
    size = np.diff(a.indptr)
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (a @ users) / size[:, None]
    spread = np.where(size > 0, np.hypot(*(np.asarray(pos_m, float)[:, :2] - mean).T), np.inf)
    prefer = np.zeros(a.shape[0]) if prefer is None else np.asarray(prefer, dtype=float)
    order = np.lexsort((np.arange(a.shape[0]), spread, prefer))
    order = order[size[order] > 0]
    w = np.random.default_rng(0x5EED).integers(0, 2**63, size=a.shape[1], dtype=np.uint64)
    h = np.zeros(a.shape[0], dtype=np.uint64)
    nz = size > 0
    with np.errstate(over="ignore"):
        h[nz] = np.add.reduceat(w[a.indices], a.indptr[:-1][nz]) if a.nnz else 0
    keys = np.stack([h[order], size[order].astype(np.uint64)], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    return order[np.sort(first)]


def greedy_cover(a: sp.csr_matrix, need: int, n_max: int, at: sp.csr_matrix | None = None) -> list[int]:
    if a.shape[0] == 0:
        return []
    at = a.T.tocsr() if at is None else at
    uncovered = np.ones(a.shape[1])
    gain = np.asarray(a.sum(axis=1)).ravel()
    chosen: list[int] = []
    served = 0
    while served < need and len(chosen) < n_max:
        c = int(np.argmax(gain))
        if gain[c] <= 0:
            break
        chosen.append(c)
        new = a.indices[a.indptr[c]:a.indptr[c + 1]]
        new = new[uncovered[new] > 0]
        served += len(new)
        uncovered[new] = 0.0
        gain -= np.asarray(at[new].sum(axis=0)).ravel()      # those GUs no longer count for anyone
        gain[c] = -1.0
    return chosen


def _served(a: sp.csr_matrix, chosen) -> np.ndarray:
    return np.asarray(a[list(chosen)].sum(axis=0)).ravel() if len(chosen) else np.zeros(a.shape[1])


def swap_refine(a: sp.csr_matrix, chosen: list[int], target: int, budget: Budget, max_rounds: int = 30,
                at: sp.csr_matrix | None = None) -> list[int]:
    chosen = list(chosen)
    counts = _served(a, chosen)
    at = a.T.tocsr() if at is None else at
    for _ in range(max_rounds):
        improved = False
        for p in range(len(chosen)):
            if int((counts > 0).sum()) >= target or budget.expired():
                return chosen
            c = chosen[p]
            row = a[c]
            others = counts.copy()
            others[row.indices] -= 1.0
            free = np.flatnonzero(others == 0)           # GUs no other chosen HP serves
            gain = np.asarray(at[free].sum(axis=0)).ravel() if free.size else np.zeros(a.shape[0])
            gain[chosen] = -1.0
            best = int(np.argmax(gain))
            if gain[best] > float((others[row.indices] == 0).sum()) + 1e-9:
                chosen[p] = best
                counts = others
                counts[a[best].indices] += 1.0
                improved = True
        if not improved:
            break
    return chosen


def heuristic_cover(a: sp.csr_matrix, need: int, n_max: int, budget: Budget,
                    at: sp.csr_matrix | None = None) -> list[int] | None:
    at = a.T.tocsr() if at is None else at
    best = greedy_cover(a, need, n_max, at)
    if int((_served(a, best) > 0).sum()) < need:
        return None
    while len(best) > 1 and not budget.expired():
        trial = swap_refine(a, best[:-1], need, budget, at=at)
        if int((_served(a, trial) > 0).sum()) < need:
            break
        best = trial
    return best


def served_count(sets, chosen) -> int:
    chosen = [int(c) for c in chosen]
    if not chosen:
        return 0
    if sp.issparse(sets):
        return int((np.asarray(sets[chosen].sum(axis=0)).ravel() > 0).sum())
    return int(np.asarray(sets)[chosen].any(axis=0).sum())


def greedy_prefixes(sets, n_max: int) -> list[list[int]]:
    a = _csr(sets)
    order = greedy_cover(a, a.shape[1], n_max)
    return [order[:n] for n in range(1, len(order) + 1)] or [[]]


def max_cover(sets, n: int, budget: Budget) -> np.ndarray:
    a = _csr(sets)
    at = a.T.tocsr()
    chosen = swap_refine(a, greedy_cover(a, a.shape[1], n, at), a.shape[1], budget, at=at)
    return np.asarray(chosen, dtype=np.int64)


def dual_bound(a: sp.csr_matrix, need: int, budget: Budget, upper: float, iterations: int = BOUND_ITERATIONS,
               at: sp.csr_matrix | None = None) -> float:
    c_n, m = a.shape
    if need <= 0 or c_n == 0:
        return 0.0
    size = np.asarray(a.sum(axis=1)).ravel()
    at = a.T.tocsr() if at is None else at
    biggest = np.asarray(at.multiply(size[None, :]).max(axis=1).todense()).ravel()
    u = np.where(biggest > 0, 1.0 / np.maximum(biggest, 1.0), 0.0)   # 1 / largest set serving m: feasible
    best, lam, stall = -np.inf, 1.0, 0
    for _ in range(iterations):
        load = a @ u
        low = np.argpartition(u, need - 1)[:need] if need < m else np.arange(m)   # fixed: was the need largest
        value = float(u[low].sum() - np.maximum(load - 1.0, 0.0).sum())
        if value > best + 1e-9:
            best, stall = value, 0
        else:
            stall += 1
            if stall >= 10:
                lam, stall = lam / 2.0, 0
        if best >= upper - 1.0 + 1e-6 or lam < 1e-4 or budget.expired():
            break
        g = -np.asarray(at @ (load > 1.0).astype(float)).ravel()
        g[low] += 1.0
        g[(u <= 0) & (g < 0)] = 0.0
        norm = float(g @ g)
        if norm == 0:
            break
        u = np.maximum(0.0, u + lam * (upper - value) / norm * g)
    return max(best, 0.0)


def milp_constraints(a: sp.csr_matrix, need: int, n_max: int):
    """milp_fewest's constraints, as it gave them to gcs._highs.milp."""
    c_n, m = a.shape
    cover = sp.hstack([-a.T.tocsr(), sp.identity(m, format="csr")], format="csr")
    row = sp.csr_matrix(np.vstack([np.concatenate([np.ones(c_n), np.zeros(m)]),
                                   np.concatenate([np.zeros(c_n), np.ones(m)])]))
    return [(cover, -np.inf, 0.0), (row, [-np.inf, need], [n_max, np.inf])]


def highs_arrays(constraints):
    """The CSC arrays gcs._highs.milp gave HiGHS from these constraints."""
    blocks = [sp.csc_array(a) for a, _, _ in constraints]
    a = blocks[0] if len(blocks) == 1 else sp.vstack(blocks, format="csc")
    return a.indptr, a.indices, a.data.astype(np.float64)
