"""Sorties: split the HPs into closed tours from the launch row that each fit the usable endurance.

When one flight cannot visit every HP within the template's usable endurance
(endurance less the reserve), the HPs are partitioned into sorties.  Each sortie
is a closed tour home → its HPs → home, flown by the whole swarm from the same
launch row; between sorties the vehicles land and are recharged.

Time model of a sortie S (seconds):

    t(S) = overhead_s + c(S) / v + dwell_s · |S|

with c(S) the length of the shortest closed tour home → S → home over the
caller's leg lengths (:func:`gcs.plan.make_plan` gives the straight line between
the cubes stretched by the grid's detour, see ``_leg_estimates_m``), v the cruise
speed and ``overhead_s`` the per-sortie climb, transit to the formation slot
and back, and descent.  The split minimises Σ t(S) subject to t(S) ≤ budget_s
for every sortie (a capacitated vehicle-routing problem with a duration limit):

* **exact** up to :data:`EXACT_MAX_HPS` HPs: Held-Karp over every subset of HPs
  gives c(S) for all S at once (O(2^n·n²)); a set-partitioning DP over subsets
  f(U) = min over feasible S ∋ min(U) of t(S) + f(U∖S) (O(3^n)) gives the optimum;
* **route-first, cluster-second** beyond (Beasley 1983): a giant tour through
  every HP (:func:`gcs.trajectory.tour.order_hps`), cut optimally into
  consecutive sorties by a shortest-path DP over its positions (both
  directions), then every sortie re-ordered (exact Held-Karp within a sortie).
  A heuristic: the result is optimal for the giant tour's order, not in general.

The caller checks the planned, smoothed flights against the endurance (the
model is an estimate) and re-splits with a budget tightened by the overrun
when a sortie runs over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SafetyError
from .trajectory.tour import order_hps, tour_cost

#: largest number of HPs split exactly (3^15 ≈ 14 M subset pairs, well under a second compiled)
EXACT_MAX_HPS = 15
_INF = np.inf


@dataclass(frozen=True)
class SortieModel:
    """What one sortie costs: cruise speed (m/s), dwell per HP (s), per-sortie overhead (s), budget (s)."""

    speed_m_s: float
    dwell_s: float
    overhead_s: float
    budget_s: float

    def time_s(self, tour_m: float, n_hps: int) -> float:
        """t(S) = overhead + tour length / speed + dwell · |S| (s)."""
        return self.overhead_s + tour_m / self.speed_m_s + self.dwell_s * n_hps


@dataclass(frozen=True)
class SortieSplit:
    """HPs per sortie (1-based nodes of the cost matrix, in visiting order) and the modelled times."""

    groups: tuple[tuple[int, ...], ...]
    times_s: tuple[float, ...]          # modelled t(S) per sortie
    method: str                         # "single", "exact" or "route-first-cluster-second"
    budget_s: float

    @property
    def total_s(self) -> float:
        """Σ t(S): the objective minimised."""
        return float(sum(self.times_s))


def _metric_closure(cost: np.ndarray) -> np.ndarray:
    """Shortest paths over the given legs (Floyd-Warshall): a leg never costs more than a detour through
    another HP, so the triangle inequality holds (estimated leg lengths need not satisfy it)."""
    c = cost.copy()
    for k in range(c.shape[0]):
        np.minimum(c, c[:, k:k + 1] + c[k:k + 1, :], out=c)
    return c


def _ordered(cost: np.ndarray, nodes) -> tuple[tuple[int, ...], float]:
    """Nodes of one sortie in their best visiting order, and that closed tour's cost."""
    idx = np.array([0, *nodes], dtype=np.int64)
    tour = order_hps(cost[np.ix_(idx, idx)], closed=True)
    return tuple(int(idx[v]) for v in tour.order[1:]), float(tour.cost)


def _refuse_single(cost: np.ndarray, model: SortieModel, labels) -> None:
    """No sortie can hold an HP whose own out-and-back flight exceeds the budget."""
    for v in range(1, cost.shape[0]):
        t = model.time_s(float(cost[0, v] + cost[v, 0]), 1)
        if t > model.budget_s:
            raise SafetyError(
                f"sorties: {labels[v]} alone takes {t / 60:.1f} min out and back (incl. {model.dwell_s:g} s dwell "
                f"and {model.overhead_s:.0f} s of climb, transit and descent), more than the usable endurance "
                f"{model.budget_s / 60:.1f} min: no sortie can serve it; use --endurance-s with the airframe's "
                "real endurance, a shorter --dwell-s, a higher --speed, or move home closer")


def _exact(cost: np.ndarray, model: SortieModel) -> list[tuple[int, ...]]:
    from ._sorties_jit import partition, subset_tours     # numba: only a split into several sorties needs it
    m = cost.shape[0] - 1
    closed = subset_tours(np.ascontiguousarray(cost, dtype=np.float64))
    pop = np.array([bin(s).count("1") for s in range(1 << m)], dtype=np.float64)
    time = model.overhead_s + closed / model.speed_m_s + model.dwell_s * pop
    time[0] = 0.0
    feasible = time <= model.budget_s
    feasible[0] = False
    f, choice = partition(time, feasible)
    groups, u = [], (1 << m) - 1
    while u:
        s = int(choice[u])
        groups.append(tuple(j + 1 for j in range(m) if (s >> j) & 1))
        u ^= s
    return groups


def _split_sequence(cost: np.ndarray, seq: np.ndarray, model: SortieModel) -> tuple[float, list[tuple[int, ...]]]:
    """Optimal cut of the HP sequence ``seq`` into consecutive feasible sorties (Beasley's split DP)."""
    n = len(seq)
    best = np.full(n + 1, np.inf)
    cut = np.zeros(n + 1, dtype=np.int64)
    best[0] = 0.0
    for i in range(n):
        if not np.isfinite(best[i]):
            continue
        run = 0.0
        for j in range(i + 1, n + 1):
            a = seq[j - 1]
            run += cost[0, a] if j == i + 1 else cost[seq[j - 2], a]
            t = model.time_s(run + cost[a, 0], j - i)
            if t > model.budget_s:
                break          # metric costs (the closure): t grows with j
            if best[i] + t < best[j] - 1e-9:
                best[j], cut[j] = best[i] + t, i
    groups, j = [], n
    while j > 0:
        groups.append(tuple(int(v) for v in seq[cut[j]:j]))
        j = int(cut[j])
    return float(best[n]), groups[::-1]


def _route_first(cost: np.ndarray, model: SortieModel) -> list[tuple[int, ...]]:
    giant = order_hps(cost, closed=True).order[1:]
    results = [_split_sequence(cost, seq, model) for seq in (giant, giant[::-1])]
    return min(results, key=lambda r: r[0])[1]


def split_sorties(cost_m, model: SortieModel, *, labels=None, exact_max_hps: int = EXACT_MAX_HPS) -> SortieSplit:
    """Partition the HPs (nodes 1..n of the metric ``cost_m``, node 0 = home, metres) into sorties.

    Minimises Σ t(S) with t(S) ≤ ``model.budget_s`` for every sortie (module
    docstring): exact up to ``exact_max_hps`` HPs, route-first-cluster-second
    beyond.  One sortie when the whole tour fits.  Raises SafetyError naming an
    HP that no sortie can serve.  Sorties are listed by their lowest HP.
    """
    cost = _metric_closure(np.asarray(cost_m, dtype=float))
    n = cost.shape[0] - 1
    labels = labels or ["home"] + [f"HP {i}" for i in range(1, n + 1)]
    whole, whole_m = _ordered(cost, range(1, n + 1))
    if n == 0 or model.time_s(whole_m, n) <= model.budget_s:
        return SortieSplit((whole,), (model.time_s(whole_m, n),), "single", model.budget_s)
    _refuse_single(cost, model, labels)
    if n <= exact_max_hps:
        groups, method = _exact(cost, model), "exact"
    else:
        groups, method = _route_first(cost, model), "route-first-cluster-second"
    ordered = sorted((_ordered(cost, g) for g in groups), key=lambda og: min(og[0]))
    times = tuple(model.time_s(c, len(g)) for g, c in ordered)
    return SortieSplit(tuple(g for g, _ in ordered), times, method, model.budget_s)


def sortie_tour_m(cost_m, group) -> float:
    """Length of one sortie's closed tour in its given order (metres of the cost matrix)."""
    return tour_cost(np.asarray(cost_m, dtype=float), [0, *group], closed=True)
