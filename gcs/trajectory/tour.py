"""The HP visiting order: home → HPs → home with the least total path cost.

Input is a cost matrix ``cost[a, b]`` (the exact shortest-path lengths of
:func:`gcs.trajectory.search.pairwise_costs`, node 0 = home).  The order is

* **exact** by Held-Karp dynamic programming over subsets (Held & Karp 1962),
  vectorised with numpy one subset size at a time: O(2^m·m²) time, O(2^m·m) memory for
  m = n − 1 HPs; :func:`order_hps` uses it up to ``exact_max_hps`` HPs (default
  :data:`EXACT_MAX_HPS`; see bench/bench_search.py for the times);
* **heuristic** beyond: nearest-neighbour tours built from the first
  :data:`HEURISTIC_STARTS` nodes, each improved by best-improvement 2-opt and Or-opt
  (segments of 1–3 nodes moved, forward or reversed) until neither improves; the best
  is kept.  Fully deterministic (ties → lowest index / earliest start).

Of a closed tour and its reverse, when both cost the same, the lexicographically smaller
order is returned.

Both handle asymmetric costs.  The *open* variant (start at home, end at any HP, no
return leg) is the closed problem with a free return (``cost[:, 0] = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError, UnreachableError

__all__ = ["Tour", "EXACT_MAX_HPS", "tour_cost", "held_karp", "heuristic_tour", "improve_tour",
           "order_hps", "HEURISTIC_STARTS", "HELD_KARP_MAX_HPS"]

#: largest number of HPs (nodes besides home) solved exactly by default
EXACT_MAX_HPS = 15
#: hard limit of :func:`held_karp` (memory grows as 2^m·m)
HELD_KARP_MAX_HPS = 18
_SMALL_DP_HPS = 6          # up to this many HPs the DP runs in plain Python (faster than its numpy layers)
#: nearest-neighbour starts tried by the heuristic
HEURISTIC_STARTS = 8


@dataclass(frozen=True, eq=False)
class Tour:
    """A visiting order; ``order[0] == 0`` (home), each node exactly once, no final return."""

    order: np.ndarray   # (n,) int64 node indices in visiting order
    cost: float         # total cost (units of the matrix), return leg included when closed
    closed: bool        # True: the tour returns to home at the end
    method: str         # "held-karp" or "heuristic"

    def legs(self) -> list[tuple[int, int]]:
        """The (from, to) node pairs flown, in order (ending with (last, 0) when closed)."""
        seq = list(map(int, self.order)) + ([0] if self.closed and len(self.order) > 1 else [])
        return list(zip(seq[:-1], seq[1:]))


def _check(cost) -> np.ndarray:
    c = np.array(cost, dtype=float)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] < 1:
        raise ValueError(f"cost matrix must be square (n, n) with n >= 1, got shape {c.shape}")
    bad = np.argwhere(~np.isfinite(c))
    if bad.size:
        a, b = bad[0]
        raise UnreachableError(f"tour: no path from node {a} to node {b} (cost is {c[a, b]}); "
                               "every HP must be reachable from home")
    if np.any(c < 0):
        raise ValueError("cost matrix must be non-negative")
    return c


def _effective(c: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        return c
    c = c.copy()
    c[:, 0] = 0.0                      # open path = closed tour with a free return to home
    return c


def _canonical(c0: np.ndarray, order: np.ndarray, closed: bool) -> np.ndarray:
    """Of a closed tour and its reverse, when they cost the same, the lexicographically smaller."""
    if not closed or len(order) < 3:
        return order
    rev = np.concatenate([order[:1], order[1:][::-1]])
    a, b = tour_cost(c0, order), tour_cost(c0, rev)
    if abs(a - b) <= 1e-12 * max(1.0, a) and rev.tolist() < order.tolist():
        return rev
    return order


def tour_cost(cost, order, *, closed: bool = True) -> float:
    """Total cost of visiting ``order`` (starting at its first node), plus the return if closed."""
    c = np.asarray(cost, dtype=float)
    o = np.asarray(order, dtype=np.int64)
    seq = np.append(o, o[0]) if closed else o
    return float(c[seq[:-1], seq[1:]].sum())


def held_karp(cost, *, closed: bool = True) -> Tour:
    """Exact minimum-cost order from node 0 through all nodes (and back if ``closed``).

    Held-Karp DP: ``dp[S, j]`` = cheapest path from home visiting exactly the set S of
    HPs and ending at HP j; ``dp[S, j] = min_k dp[S∖{j}, k] + cost[k, j]``, computed for
    all S of one size at once.  Ties → lowest index.
    """
    c0 = _check(cost)
    c = _effective(c0, closed)
    n = c.shape[0]
    if n <= 2:
        order = np.arange(n, dtype=np.int64)
        return Tour(order, tour_cost(c0, order, closed=closed), closed, "held-karp")
    m = n - 1
    if m > HELD_KARP_MAX_HPS:
        raise PlanningError(f"tour: exact Held-Karp for {m} HPs would need ~{(1 << m) * m * 8 * 4 / 2**30:.1f} "
                            f"GB; at most {HELD_KARP_MAX_HPS} HPs are solved exactly — use the heuristic "
                            "(order_hps with a smaller exact_max_hps)")
    if m <= _SMALL_DP_HPS:
        rev = _held_karp_small(c, m)
    else:
        rev = _held_karp_layers(c, m)
    order = _canonical(c0, np.array([0] + rev[::-1], dtype=np.int64), closed)
    return Tour(order, tour_cost(c0, order, closed=closed), closed, "held-karp")


def _held_karp_small(c: np.ndarray, m: int) -> list[int]:
    """:func:`_held_karp_layers` in plain Python floats, faster for a few HPs (the exact tour is
    solved from dozens of launch spots): the same sums and the same first-lowest choices, so the same
    answer bit for bit (``tests/test_tour.py``).  Returns the HPs in reverse visiting order."""
    cl = c.tolist()
    inf = float("inf")
    size = 1 << m
    dp = [[inf] * m for _ in range(size)]
    parent = [[-1] * m for _ in range(size)]
    for j in range(m):
        dp[1 << j][j] = cl[0][j + 1]
    ks = range(m)
    for mask in sorted(range(1, size), key=int.bit_count):
        if mask & (mask - 1) == 0:
            continue
        row, prow = dp[mask], parent[mask]
        for j in ks:
            if not mask >> j & 1:
                continue
            prev = dp[mask ^ (1 << j)]
            best, kb = inf, 0
            first = True
            for k in ks:
                v = prev[k] + cl[k + 1][j + 1]
                if first or v < best:
                    best, kb, first = v, k, False
            row[j], prow[j] = best, kb
    full = size - 1
    last = [dp[full][j] + cl[j + 1][0] for j in ks]
    j = min(ks, key=last.__getitem__)
    rev, mask = [], full
    while j >= 0:
        rev.append(j + 1)
        j, mask = parent[mask][j], mask ^ (1 << j)
    return rev


def _held_karp_layers(c: np.ndarray, m: int) -> list[int]:
    """Held-Karp with each layer of sets (one size) vectorised; HPs in reverse visiting order."""
    size = 1 << m
    masks = np.arange(size, dtype=np.int64)
    bit = np.int64(1) << np.arange(m, dtype=np.int64)
    has = (masks[:, None] & bit[None, :]) != 0                      # (2^m, m)
    pop = has.sum(axis=1)
    dp = np.full((size, m), np.inf)
    parent = np.full((size, m), -1, dtype=np.int16)
    dp[bit, np.arange(m)] = c[0, 1:]
    step = c[1:, 1:].T                                              # step[j, k] = cost[k+1 → j+1]
    for s in range(2, m + 1):
        layer = masks[pop == s]                                     # (L,)
        prev = layer[:, None] ^ bit[None, :]                        # (L, m): S without j
        cand = dp[prev] + step[None, :, :]                          # (L, j, k)
        k_best = np.argmin(cand, axis=2)
        val = np.take_along_axis(cand, k_best[..., None], axis=2)[..., 0]
        inside = has[layer]
        dp[layer] = np.where(inside, val, np.inf)
        parent[layer] = np.where(inside, k_best, -1)
    full = size - 1
    j = int(np.argmin(dp[full] + c[1:, 0]))
    rev, mask = [], full
    while j >= 0:
        rev.append(j + 1)
        j, mask = int(parent[mask, j]), mask ^ (1 << j)
    return rev


def _nearest_neighbour(c: np.ndarray, start: int = 0) -> np.ndarray:
    """Nearest-neighbour cycle built from ``start``, rotated so that it begins at home (0)."""
    n = c.shape[0]
    order, seen = [start], np.zeros(n, dtype=bool)
    seen[start] = True
    for _ in range(n - 1):
        row = np.where(seen, np.inf, c[order[-1]])
        nxt = int(np.argmin(row))
        order.append(nxt)
        seen[nxt] = True
    order = np.array(order, dtype=np.int64)
    return np.roll(order, -int(np.flatnonzero(order == 0)[0]))


def _best_2opt(c: np.ndarray, t: np.ndarray):
    """Best reversal t[i..j] (1 <= i < j <= n-1) of the closed sequence t (t[0] = t[-1] = 0)."""
    n = len(t) - 1
    fwd = c[t[:-1], t[1:]]
    bwd = c[t[1:], t[:-1]]
    sf = np.concatenate([[0.0], np.cumsum(fwd)])
    sb = np.concatenate([[0.0], np.cumsum(bwd)])
    i = np.arange(1, n)[:, None]
    j = np.arange(1, n)[None, :]
    ok = j > i
    ii, jj = np.broadcast_arrays(i, j)
    jj1 = np.minimum(jj + 1, n)
    delta = (c[t[ii - 1], t[jj]] + c[t[ii], t[jj1]] - fwd[ii - 1] - fwd[np.minimum(jj, n - 1)]
             + (sb[jj] - sb[ii]) - (sf[jj] - sf[ii]))
    delta = np.where(ok, delta, np.inf)
    if delta.size == 0:
        return np.inf, None
    flat = int(np.argmin(delta))
    a, b = divmod(flat, delta.shape[1])
    return float(delta[a, b]), (a + 1, b + 1)


def _best_oropt(c: np.ndarray, t: np.ndarray):
    """Best move of a segment of 1-3 nodes (forward or reversed) to another edge."""
    n = len(t) - 1
    best, move = np.inf, None
    for seg in (1, 2, 3):
        for i in range(1, n - seg + 1):
            a, s, e, b = t[i - 1], t[i], t[i + seg - 1], t[i + seg]
            inner = t[i:i + seg]
            f_in = c[inner[:-1], inner[1:]].sum()
            r_in = c[inner[1:], inner[:-1]].sum()
            gain = c[a, s] + c[e, b] + f_in - c[a, b]
            rest = np.concatenate([t[:i], t[i + seg:]])            # closed, without the segment
            u, v = rest[:-1], rest[1:]
            fwd = c[u, s] + f_in + c[e, v] - c[u, v] - gain
            rev = c[u, e] + r_in + c[s, v] - c[u, v] - gain
            fwd[i - 1] = rev[i - 1] = np.inf                       # that is where it came from
            for reverse, d in ((False, fwd), (True, rev)):
                p = int(np.argmin(d))
                if d[p] < best:
                    best, move = float(d[p]), (seg, i, p, reverse)
    return best, move


def improve_tour(cost, order, *, closed: bool = True, max_rounds: int = 10_000) -> Tour:
    """2-opt + Or-opt local search from ``order`` (order[0] must be 0); best improvement first."""
    c0 = _check(cost)
    c = _effective(c0, closed)
    t = np.append(np.asarray(order, dtype=np.int64), 0)
    if t[0] != 0 or sorted(t[:-1]) != list(range(c.shape[0])):
        raise ValueError("order must start at node 0 and visit every node exactly once")
    eps = 1e-12 * max(1.0, float(c.max()))
    for _ in range(max_rounds):
        d2, mv2 = _best_2opt(c, t)
        if d2 < -eps:
            i, j = mv2
            t[i:j + 1] = t[i:j + 1][::-1]
            continue
        d3, mv3 = _best_oropt(c, t)
        if d3 < -eps:
            seg, i, p, reverse = mv3
            piece = t[i:i + seg][::-1] if reverse else t[i:i + seg]
            rest = np.concatenate([t[:i], t[i + seg:]])
            t = np.concatenate([rest[:p + 1], piece, rest[p + 1:]])
            continue
        break
    order = _canonical(c0, t[:-1].copy(), closed)
    return Tour(order, tour_cost(c0, order, closed=closed), closed, "heuristic")


def heuristic_tour(cost, *, closed: bool = True, starts: int = HEURISTIC_STARTS) -> Tour:
    """Best of ``starts`` nearest-neighbour tours (built from nodes 0, 1, …) each improved by
    2-opt and Or-opt; deterministic (ties → the earliest start)."""
    c = _effective(_check(cost), closed)
    best = None
    for s in range(min(max(1, starts), c.shape[0])):
        t = improve_tour(cost, _nearest_neighbour(c, s), closed=closed)
        if best is None or t.cost < best.cost - 1e-12 * max(1.0, best.cost):
            best = t
    return best


def order_hps(cost, *, closed: bool = True, exact_max_hps: int = EXACT_MAX_HPS) -> Tour:
    """The HP visiting order: exact Held-Karp up to ``exact_max_hps`` HPs, else the heuristic."""
    n = np.asarray(cost).shape[0]
    if n - 1 <= exact_max_hps:
        return held_karp(cost, closed=closed)
    return heuristic_tour(cost, closed=closed)
