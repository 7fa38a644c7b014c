"""The exact sortie split's two numba loops (private; imported by :func:`gcs.sorties._exact` only, so that
a plan that flies one sortie does not import numba)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def subset_tours(c):
    """closed[S] = shortest closed tour from node 0 through the HP set S (bit i = node i+1), Held-Karp."""
    m = c.shape[0] - 1
    size = 1 << m
    g = np.full((size, m), np.inf)
    closed = np.full(size, np.inf)
    closed[0] = 0.0
    for j in range(m):
        g[1 << j, j] = c[0, j + 1]
    for s in range(1, size):
        best = np.inf
        for j in range(m):
            if not (s >> j) & 1:
                continue
            prev = s ^ (1 << j)
            if prev:
                v = np.inf
                for k in range(m):
                    if (prev >> k) & 1:
                        w = g[prev, k] + c[k + 1, j + 1]
                        if w < v:
                            v = w
                g[s, j] = v
            t = g[s, j] + c[j + 1, 0]
            if t < best:
                best = t
        closed[s] = best
    return closed


@njit(cache=True)
def partition(time, feasible):
    """f[U] = min Σ time over partitions of U into feasible sets; choice[U] = the set holding min(U)."""
    size = time.shape[0]
    f = np.full(size, np.inf)
    choice = np.zeros(size, dtype=np.int64)
    f[0] = 0.0
    for u in range(1, size):
        low = u & -u
        rest = u ^ low
        sub = rest
        while True:
            s = sub | low
            if feasible[s]:
                v = time[s] + f[u ^ s]
                if v < f[u]:
                    f[u] = v
                    choice[u] = s
            if sub == 0:
                break
            sub = (sub - 1) & rest
    return f, choice
