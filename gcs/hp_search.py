"""The fewest-HP search at scale: set cover on a sparse coverage matrix, one time budget, a lower bound.

Problem (constraint C5): choose the fewest candidate HPs whose served GUs number at
least ``need`` (a partial set cover).  The coverage matrix A (candidates × GUs, bool)
comes from any coverage model (:func:`coverage_matrix`), so the search works with
whatever footprint the plan flies.

Within **one** time budget for the whole search (``deploy.time_limit_s``):

1. **greedy** (each step the candidate serving the most GUs not yet served), then
   **local search**: try one HP fewer by 1-swaps that raise the number served, until
   it reaches ``need`` or no swap helps (the incumbent, an upper bound);
2. a **lower bound** from the Lagrangian relaxation of the cover constraints (:func:`dual_bound`):
   for any GU weights u ≥ 0, ``Σ (need smallest u_m) − Σ_c max(0, Σ_{m∈c} u_m − 1)``
   bounds the LP optimum, hence the fewest HPs, from below; subgradient ascent (Held &
   Karp 1971 style, Polyak steps) raises it, starting from u_m = 1 / (largest candidate
   serving m);
3. **exact** where tractable (at most :data:`MILP_NONZEROS` incidences): the integer
   programme of :func:`gcs.deploy_methods.exact_fewest` (HiGHS) with the time left,
   which proves the optimum or returns its incumbent and dual bound; its bound on the
   number of HPs does not depend on ``deploy.max_hps`` (:data:`MILP_ROW_BOUND`), so the
   HPs chosen do not either (the cap only refuses a plan that needs more).

The result says what was achieved: proven optimal (bound = HPs), or the heuristic's
HPs with its gap (HPs − bound) / HPs against the bound; when the budget runs out
first, the note says so.  The search never fails for lack of time once greedy has
reached ``need``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import sparse
from ._highs import milp
from .sparse import CSR

#: largest integer programme attempted (incidences of the reduced coverage matrix)
MILP_NONZEROS = 400_000
#: the MILP's bound on the number of HPs is the larger of this and the heuristic's cover (which holds the
#: optimum), never ``--max-hps``: HiGHS breaks ties among equal optima differently under another bound, so
#: a bound from the user's cap made the chosen HPs depend on it (20 keeps the choices made before)
MILP_ROW_BOUND = 20
#: subgradient iterations at most for the bound
BOUND_ITERATIONS = 400

Progress = Callable[[str, int, int], None]


class Budget:
    """One wall-clock budget (s) for the whole HP search, started at construction."""

    def __init__(self, seconds: float, clock=time.monotonic):
        self.seconds, self.clock, self.t0 = float(seconds), clock, clock()

    def elapsed(self) -> float:
        return self.clock() - self.t0

    def remaining(self) -> float:
        return max(0.0, self.seconds - self.elapsed())

    def expired(self) -> bool:
        return self.remaining() <= 0.0


@dataclass(frozen=True)
class SearchReport:
    """What the HP search achieved: HPs found, the lower bound, the gap, how and how long."""

    method: str              # "exact (MILP)" or "greedy + local search"
    hps: int                 # HPs of the solution returned
    lower_bound: int         # no cover of ``need`` GUs has fewer HPs
    bound: str               # where the bound comes from
    optimal: bool            # hps == lower_bound (proven)
    seconds: float
    budget_s: float
    candidates: int          # candidate HPs after merging equal and dominated ones
    users: int
    note: str = ""           # the budget's expiry message, if it expired

    @property
    def gap(self) -> float:
        """(HPs − lower bound) / HPs: the largest share of the HPs that may be superfluous."""
        return 0.0 if self.hps == 0 else (self.hps - self.lower_bound) / self.hps

    def as_dict(self, timing: bool = False) -> dict:
        """The manifest's ``coverage.search`` (``seconds`` only with ``timing``: the files stay reproducible)."""
        out = {"method": self.method, "hps": self.hps, "lower_bound": self.lower_bound, "bound": self.bound,
               "gap": round(self.gap, 4), "optimal": self.optimal, "budget_s": self.budget_s,
               "candidates": self.candidates, "users": self.users, "note": self.note}
        return {**out, "seconds": round(self.seconds, 2)} if timing else out


def _csr(sets) -> CSR:
    """``sets`` (dense bool, CSR or SciPy sparse) as a canonical CSR with every stored entry 1.0."""
    a = sparse.as_csr(sets).canonical()
    return a.with_data(np.ones(a.nnz))


# --------------------------------------------------------------------------- the coverage matrix

def coverage_matrix(users_xy, pos_m, covers, reach_m: float, cells=None, *, tile_m: float | None = None,
                    progress: Progress | None = None) -> CSR:
    """(P, M) sparse bool: candidate p serves GU m, computed tile by tile.

    ``covers(users, pos, cells) -> (p, m) bool`` is the coverage model (dense on a
    tile); ``reach_m`` bounds the horizontal distance at which an HP can serve a GU,
    so each tile of candidates is checked against the GUs within ``reach_m`` of it only.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    pos = np.asarray(pos_m, dtype=float)
    cells = None if cells is None else np.asarray(cells)
    tile = float(tile_m or max(reach_m, 100.0))
    key = np.floor((pos[:, :2] - pos[:, :2].min(axis=0)) / tile).astype(np.int64)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key_sorted = key[order]
    starts = np.flatnonzero(np.r_[True, np.any(np.diff(key_sorted, axis=0) != 0, axis=1)])
    ends = np.r_[starts[1:], len(order)]
    ux = np.argsort(users[:, 0], kind="stable")
    xs = users[ux, 0]
    rows, cols = [], []
    for t, (a, b) in enumerate(zip(starts, ends)):
        idx = order[a:b]
        p = pos[idx]
        lo, hi = p[:, :2].min(axis=0) - reach_m, p[:, :2].max(axis=0) + reach_m
        near = ux[np.searchsorted(xs, lo[0], "left"):np.searchsorted(xs, hi[0], "right")]
        near = near[(users[near, 1] >= lo[1]) & (users[near, 1] <= hi[1])]
        if near.size:
            r, c = np.nonzero(covers(users[near], p, None if cells is None else cells[idx]))
            rows.append(idx[r])
            cols.append(near[c])
        if progress is not None:
            progress("HP search: coverage matrix", t + 1, len(starts))
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    out = sparse.from_coo(r, c, np.ones(len(r)), (len(pos), len(users)))
    return out.with_data(np.ones(out.nnz))


def distinct_rows(a: CSR, prefer: np.ndarray | None, users_xy, pos_m) -> np.ndarray:
    """Indices of the candidates kept: non-empty, one per distinct GU set, ordered by preference.

    Among equal sets the preferred (lowest ``prefer``), then the one nearest the mean of its
    GUs, then the lowest index is kept (as :func:`gcs.deploy_methods.build_problem` does).
    Equal sets are found by a 64-bit random hash of each row and its size."""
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


# --------------------------------------------------------------------------- upper bound

def greedy_cover(a: CSR, need: int, n_max: int, at: CSR | None = None) -> list[int]:
    """Greedy partial cover: candidates in pick order until ``need`` GUs are served (or ``n_max``).

    Ties go to the lowest index (the caller's preference order)."""
    if a.shape[0] == 0:
        return []
    at = a.T if at is None else at
    uncovered = np.ones(a.shape[1])
    gain = a.row_sums()
    chosen: list[int] = []
    served = 0
    while served < need and len(chosen) < n_max:
        c = int(np.argmax(gain))
        if gain[c] <= 0:
            break
        chosen.append(c)
        new = a.row(c)
        new = new[uncovered[new] > 0]
        served += len(new)
        uncovered[new] = 0.0
        gain -= at.rows(new).col_sums()      # those GUs no longer count for anyone
        gain[c] = -1.0
    return chosen


def _served(a: CSR, chosen) -> np.ndarray:
    return a.rows(list(chosen)).col_sums() if len(chosen) else np.zeros(a.shape[1])


def swap_refine(a: CSR, chosen: list[int], target: int, budget: Budget, max_rounds: int = 30,
                at: CSR | None = None) -> list[int]:
    """1-swaps that strictly raise the number of GUs served, until ``target`` is met or none helps."""
    chosen = list(chosen)
    counts = _served(a, chosen)
    at = a.T if at is None else at
    for _ in range(max_rounds):
        improved = False
        for p in range(len(chosen)):
            if int((counts > 0).sum()) >= target or budget.expired():
                return chosen
            c = chosen[p]
            row = a.row(c)
            others = counts.copy()
            others[row] -= 1.0
            free = np.flatnonzero(others == 0)           # GUs no other chosen HP serves
            gain = at.rows(free).col_sums() if free.size else np.zeros(a.shape[0])
            gain[chosen] = -1.0
            best = int(np.argmax(gain))
            if gain[best] > float((others[row] == 0).sum()) + 1e-9:
                chosen[p] = best
                counts = others
                counts[a.row(best)] += 1.0
                improved = True
        if not improved:
            break
    return chosen


def heuristic_cover(a: CSR, need: int, n_max: int, budget: Budget,
                    at: CSR | None = None) -> list[int] | None:
    """Greedy, then one HP fewer at a time by 1-swap local search while it still serves ``need``."""
    at = a.T if at is None else at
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
    """GUs served by the union of the chosen candidates (dense or sparse sets)."""
    chosen = [int(c) for c in chosen]
    if not chosen:
        return 0
    if isinstance(sets, CSR) or hasattr(sets, "tocsr"):
        return int((sparse.as_csr(sets).rows(chosen).col_sums() > 0).sum())
    return int(np.asarray(sets)[chosen].any(axis=0).sum())


def greedy_prefixes(sets, n_max: int) -> list[list[int]]:
    """The greedy order's prefixes of 1 … n_max HPs (stops early when no HP adds a GU)."""
    a = _csr(sets)
    order = greedy_cover(a, a.shape[1], n_max)
    return [order[:n] for n in range(1, len(order) + 1)] or [[]]


def max_cover(sets, n: int, budget: Budget) -> np.ndarray:
    """At most ``n`` candidates serving as many GUs as greedy then 1-swaps find (maximum coverage)."""
    a = _csr(sets)
    at = a.T
    chosen = swap_refine(a, greedy_cover(a, a.shape[1], n, at), a.shape[1], budget, at=at)
    return np.asarray(chosen, dtype=np.int64)


# --------------------------------------------------------------------------- lower bound

def dual_bound(a: CSR, need: int, budget: Budget, upper: float, iterations: int = BOUND_ITERATIONS,
               at: CSR | None = None) -> float:
    """A lower bound of the partial-cover LP by subgradient ascent on the GU weights u ≥ 0.

    The programme: min Σ_c x_c  s.t.  y_m ≤ Σ_{c∋m} x_c (GU m served only if a chosen
    candidate serves it),  Σ_m y_m ≥ need,  x, y ∈ [0, 1] (or {0, 1}).  Relaxing the cover
    constraints with multipliers u_m ≥ 0 (adding u_m (y_m − Σ_{c∋m} x_c) ≤ 0 to the objective):

        L(u) = min over x ∈ [0,1]^C, y ∈ [0,1]^M with Σ y ≥ need of  Σ_c x_c (1 − Σ_{m∈c} u_m) + Σ_m u_m y_m
             = Σ (need smallest u_m) − Σ_c max(0, Σ_{m∈c} u_m − 1)  ≤  LP optimum  ≤  fewest HPs:

    the x term is least with x_c = 1 exactly where c's GUs weigh more than 1; the y term, with
    u ≥ 0 and at least ``need`` units of y to place, with y = 1 on the ``need`` *smallest* u
    (the largest, as this once said, is the Lagrangian maximised over y: no bound, it could exceed
    the optimum).  max_u L(u) is the LP optimum (LP duality); a subgradient at u is
    1[m among those need] − #{c ∋ m : Σ_{m∈c} u_m > 1}.

    Deterministic: at most ``iterations`` steps, stopping early when the bound reaches the
    incumbent or the step vanishes; only an expired budget cuts it shorter.  ``a`` is a 0/1 matrix
    (:func:`_csr`)."""
    c_n, m = a.shape
    if need <= 0 or c_n == 0:
        return 0.0
    size = a.row_sums()
    at = a.T if at is None else at
    biggest = np.zeros(m)                                          # size of the largest set serving m
    np.maximum.at(biggest, at.row_ids(), size[at.indices])
    u = np.where(biggest > 0, 1.0 / np.maximum(biggest, 1.0), 0.0)   # 1 / largest set serving m: feasible
    rows, cols = a.row_ids(), a.indices                            # once: a @ u without rebuilding them
    best, lam, stall = -np.inf, 1.0, 0
    for _ in range(iterations):
        load = np.bincount(rows, weights=u[cols] * a.data, minlength=c_n)   # a @ u, bit for bit
        low = np.argpartition(u, need - 1)[:need] if need < m else np.arange(m)   # the need smallest u
        value = float(u[low].sum() - np.maximum(load - 1.0, 0.0).sum())
        if value > best + 1e-9:
            best, stall = value, 0
        else:
            stall += 1
            if stall >= 10:
                lam, stall = lam / 2.0, 0
        if best >= upper - 1.0 + 1e-6 or lam < 1e-4 or budget.expired():
            break
        over = np.flatnonzero(load > 1.0)        # −(candidates over 1 serving m): counts, exact in any order
        g = -(a.rows(over).col_sums() if 2 * len(over) < c_n else at @ (load > 1.0).astype(float))
        g[low] += 1.0
        g[(u <= 0) & (g < 0)] = 0.0
        norm = float(g @ g)
        if norm == 0:
            break
        u = np.maximum(0.0, u + lam * (upper - value) / norm * g)
    return max(best, 0.0)


def _ceil(x: float) -> int:
    return int(math.ceil(x - 1e-6))


# --------------------------------------------------------------------------- exact

def milp_fewest(a: CSR, need: int, n_max: int, seconds: float):
    """The integer programme of :func:`gcs.deploy_methods.exact_fewest` → (chosen or None, proven, dual bound)."""
    c_n, m = a.shape
    cost = np.concatenate([np.ones(c_n), -np.full(m, 1.0 / (m + 1))])
    cover = sparse.hstack([-a.T, sparse.identity(m)])
    row = sparse.from_dense(np.vstack([np.concatenate([np.ones(c_n), np.zeros(m)]),
                                       np.concatenate([np.zeros(c_n), np.ones(m)])]))
    cons = [(cover, -np.inf, 0.0), (row, [-np.inf, need], [n_max, np.inf])]
    res = milp(cost, cons, np.ones(c_n + m), 0.0, 1.0, max(float(seconds), 0.05))
    dual = res.mip_dual_bound
    # objective = HPs − served/(M+1) with served ≥ need: HPs ≥ dual bound + need/(M+1)
    dual = -np.inf if dual is None or not np.isfinite(dual) else float(dual) + need / (m + 1)
    if res.status == 2:                     # infeasible: no cover of need GUs with ≤ n_max HPs
        return None, False, float(n_max + 1)
    if res.x is None:
        return None, False, dual
    chosen = np.flatnonzero(res.x[:c_n] > 0.5).astype(np.int64)
    return chosen, res.status == 0, dual


# --------------------------------------------------------------------------- the search

def fewest_cover(sets, need: int, n_max: int, budget: Budget, progress: Progress | None = None):
    """Fewest candidates (≤ ``n_max``) serving ≥ ``need`` GUs → (indices or None, SearchReport).

    ``sets`` (C, M) bool, dense or sparse.  None when no cover of ≤ ``n_max`` HPs was
    found (the report's bound says whether one can exist)."""
    a = _csr(sets)
    c_n, m = a.shape
    at = a.T
    coverable = int((np.diff(at.indptr) > 0).sum())
    if coverable < need:
        return None, SearchReport("none", 0, n_max + 1, f"only {coverable} GUs can be served at all", False,
                                  budget.elapsed(), budget.seconds, c_n, m)
    say = progress or (lambda *_: None)
    say("HP search: greedy + local search", 0, 3)
    heur = heuristic_cover(a, need, n_max, budget, at) if need > 0 else []
    upper = len(heur) if heur is not None else n_max + 1
    say("HP search: lower bound (LP relaxation)", 1, 3)
    lower = max(_ceil(dual_bound(a, need, budget, upper, at=at)), 1 if need > 0 else 0)
    chosen, method, bound = heur, "greedy + local search", "LP relaxation (dual by subgradient ascent)"
    if a.nnz <= MILP_NONZEROS and not budget.expired():
        # tractable: the integer programme also serves the most GUs among the fewest HPs
        say(f"HP search: exact set cover (≤ {budget.remaining():.0f} s)", 2, 3)
        row = max(MILP_ROW_BOUND, upper) if heur is not None else n_max
        x, opt, dual = milp_fewest(a, need, row, budget.remaining())
        if x is not None and len(x) > n_max:         # an incumbent above --max-hps (the heuristic's is not)
            x, opt = None, False
        if x is not None and (chosen is None or len(x) <= len(chosen)):
            chosen, method = [int(v) for v in x], "exact (MILP)"
        if opt:
            lower, bound = len(x), "MILP optimum (HiGHS)"
        elif np.isfinite(dual) and _ceil(dual) > lower:
            lower, bound = _ceil(dual), "MILP dual bound (HiGHS)"
    say("HP search", 3, 3)
    hps = len(chosen) if chosen is not None else 0
    optimal = chosen is not None and lower >= hps
    note = ""
    if budget.expired() and not optimal:
        note = (f"HP search: the {budget.seconds:g} s budget ran out: "
                + (f"{hps} HPs serve {int((_served(a, chosen) > 0).sum())} GUs (≥ {need} needed), at most "
                   f"{hps - lower} more than the fewest possible (lower bound {lower}, {bound})"
                   if chosen is not None else f"no cover of {need} GUs with ≤ {n_max} HPs found (lower bound {lower})")
                + "; raise deploy.time_limit_s for a tighter result")
    report = SearchReport(method, hps, min(lower, hps) if chosen is not None else lower, bound, optimal,
                          budget.elapsed(), budget.seconds, c_n, m, note)
    return (np.asarray(chosen, dtype=np.int64) if chosen is not None else None), report
