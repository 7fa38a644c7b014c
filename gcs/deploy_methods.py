"""HP-selection methods aimed at coverage: candidate positions, greedy max-coverage, exact MILPs.

K-means (Algorithm 1) minimises the GUs' distance to their centroid, not the
number of GUs left uncovered, so it often needs more HPs than necessary.  The
methods here work on a *cover problem*: a finite set of candidate HP positions,
each with the set of GUs it covers (horizontal distance ≤ r_s).

Candidate sets
    * grid-free (:func:`circle_candidates`): every GU position plus the two
      intersection points of the r_s-circles of every GU pair closer than 2 r_s.
      For discs of equal radius this set is *sufficient*: the centres able to
      cover a given set of GUs form an intersection of r_s-discs, a convex
      region whose boundary vertices are such pairwise intersection points (or,
      when the GUs coincide, the GU itself), so an optimal cover can always be
      moved onto candidates.
    * on the grid (:mod:`gcs.deploy`): the centres of the free cubes, the only
      positions the swarm may hover at, so the optimum over them is the
      flyable optimum at the grid's resolution.

Candidates with the same GU set are merged (the representative is the one
preferred by the caller's key, then the one nearest the mean of its GUs), and
for the exact programmes candidates whose set is strictly inside another's are
dropped (they can never do better).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import sparse
from ._highs import milp
from .errors import PlanningError

#: distance tolerance (m) of "within r_s": absorbs rounding of circle-intersection candidates
TOL_M = 1e-6
#: largest exact programme attempted (non-zeros of the GU × candidate incidence matrix)
MAX_MILP_NONZEROS = 2_000_000
#: largest grid-free candidate list (2 per GU pair within 2 r_s, plus the GUs)
MAX_CANDIDATES = 400_000
_CHUNK = 1 << 22  # distance evaluations per chunk (bounds temporary memory to ~100 MB)
#: largest C²·M of the all-pairs dominance check (beyond it dominated sets are kept: still exact)
DOMINANCE_WORK = 2e10


@dataclass(frozen=True)
class CoverProblem:
    """Candidate HP positions and the GUs each covers (distinct, non-empty GU sets)."""

    xy: np.ndarray        # (C, 2) representative position of each candidate (m)
    sets: np.ndarray      # (C, M) bool: candidate c covers GU m (a gcs.sparse.CSR on gcs.deploy's sparse path)
    source: np.ndarray    # (C,) index of the representative in the caller's candidate list
    coverable: int        # GUs covered by at least one candidate

    @property
    def users(self) -> int:
        return self.sets.shape[1]


def cover_bits(users_xy: np.ndarray, points_xy: np.ndarray, radius_m: float | None, inside=None):
    """Which GUs each point covers, packed: (bits (P, ⌈M/8⌉) uint8, count (P,), spread_m (P,)).

    Covered is horizontal distance ≤ ``radius_m``, or the given (P, M) bool ``inside``
    (a coverage model's sets, :mod:`gcs.footprint`).  ``spread_m`` is the distance from
    the point to the mean of the GUs it covers (inf when it covers none), used to pick a
    central representative.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    m = users.shape[0]
    r2 = (radius_m + TOL_M) ** 2 if inside is None else 0.0
    bits = np.zeros((pts.shape[0], (m + 7) // 8), dtype=np.uint8)
    count = np.zeros(pts.shape[0], dtype=np.int64)
    spread = np.full(pts.shape[0], np.inf)
    step = max(1, _CHUNK // max(m, 1))
    for a in range(0, pts.shape[0], step):
        p = pts[a:a + step]
        if inside is None:
            d2 = (p[:, None, 0] - users[None, :, 0]) ** 2 + (p[:, None, 1] - users[None, :, 1]) ** 2
            chunk = d2 <= r2
        else:
            chunk = np.asarray(inside[a:a + step], dtype=bool)
        bits[a:a + step] = np.packbits(chunk, axis=1)
        c = chunk.sum(axis=1)
        count[a:a + step] = c
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = (chunk.astype(float) @ users) / c[:, None]
            spread[a:a + step] = np.where(c > 0, np.hypot(*(p - mean).T), np.inf)
    return bits, count, spread


def disc_sets(users_xy: np.ndarray, points_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """(P, M) bool: GU m within horizontal distance r_s of point p (eq. 3)."""
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=float)
    pts = pts.reshape(-1, pts.shape[-1])[:, :2]
    d2 = (pts[:, None, 0] - users[None, :, 0]) ** 2 + (pts[:, None, 1] - users[None, :, 1]) ** 2
    return d2 <= (radius_m + TOL_M) ** 2


def circle_candidates(users_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """GU positions plus the pairwise intersections of their r_s-circles (a sufficient set), (C, 2) m."""
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    m = users.shape[0]
    if m * (m - 1) + m > MAX_CANDIDATES:
        raise PlanningError(f"deploy: {m} GUs give up to {m * (m - 1) + m} circle-intersection candidates, "
                            f"more than {MAX_CANDIDATES}; place HPs on a grid (select_hps) or use --hp-method kmeans")
    a, b = np.triu_indices(m, k=1)
    delta = users[b] - users[a]
    d = np.hypot(delta[:, 0], delta[:, 1])
    near = (d > 0) & (d <= 2 * radius_m)
    a, b, delta, d = a[near], b[near], delta[near], d[near]
    mid = 0.5 * (users[a] + users[b])
    h = np.sqrt(np.maximum(radius_m ** 2 - (0.5 * d) ** 2, 0.0))
    perp = np.stack([-delta[:, 1], delta[:, 0]], axis=1) / d[:, None]
    return np.concatenate([users, mid + h[:, None] * perp, mid - h[:, None] * perp])


def build_problem(users_xy: np.ndarray, points_xy: np.ndarray, radius_m: float | None,
                  prefer: np.ndarray | None = None, drop_dominated: bool = False, inside=None) -> CoverProblem:
    """Merge candidates with equal GU sets, drop empty ones (and, optionally, dominated ones).

    The sets are the discs of ``radius_m``, or ``inside`` (P, M) bool when given.

    ``prefer`` (P,) ranks candidates (lower is better, e.g. 1 for a cube off the
    swarm layer); among equal sets the preferred, then most central, one is kept.
    The result is ordered by that preference, which is how greedy breaks ties.
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    m = users.shape[0]
    bits, count, spread = cover_bits(users, pts, radius_m, inside)
    prefer = np.zeros(pts.shape[0]) if prefer is None else np.asarray(prefer, dtype=float)
    order = np.lexsort((np.arange(pts.shape[0]), spread, prefer))
    order = order[count[order] > 0]
    if order.size == 0:
        return CoverProblem(np.zeros((0, 2)), np.zeros((0, m), bool), np.zeros(0, np.int64), 0)
    keys = np.ascontiguousarray(bits[order]).view(np.dtype((np.void, bits.shape[1]))).ravel()
    _, first = np.unique(keys, return_index=True)
    keep = order[np.sort(first)]
    sets = np.unpackbits(bits[keep], axis=1, count=m).astype(bool)
    if drop_dominated and float(sets.shape[0]) ** 2 * m <= DOMINANCE_WORK:
        mask = _undominated(sets)
        keep, sets = keep[mask], sets[mask]
    coverable = int(sets.any(axis=0).sum())
    return CoverProblem(pts[keep], sets, keep.astype(np.int64), coverable)


def _undominated(sets: np.ndarray) -> np.ndarray:
    """Mask of rows (distinct GU sets) not strictly contained in another row."""
    s = sets.astype(np.float32)
    size = s.sum(axis=1)
    keep = np.ones(sets.shape[0], dtype=bool)
    step = max(1, _CHUNK // max(sets.shape[0], 1))
    for a in range(0, sets.shape[0], step):
        inter = s[a:a + step] @ s.T
        sub = (inter == size[a:a + step, None]) & (size[None, :] > size[a:a + step, None])
        keep[a:a + step] = ~sub.any(axis=1)
    return keep


# --------------------------------------------------------------------------- greedy

def greedy_order(problem: CoverProblem, n_max: int) -> np.ndarray:
    """Greedy maximum coverage: up to ``n_max`` candidate indices, each covering the most new GUs.

    Ties go to the candidate covering the most GUs in total, then to the first
    in preference order; it stops early once no candidate adds a GU.
    """
    sets = problem.sets.astype(np.float32)
    m = problem.users
    total = sets.sum(axis=1)
    uncovered = np.ones(m, dtype=np.float32)
    chosen: list[int] = []
    for _ in range(min(n_max, sets.shape[0])):
        gain = sets @ uncovered
        score = gain * (m + 1) + total
        score[chosen] = -1.0
        c = int(np.argmax(score))
        if gain[c] <= 0:
            break
        chosen.append(c)
        uncovered[problem.sets[c]] = 0.0
    return np.asarray(chosen, dtype=np.int64)


def refine(problem: CoverProblem, chosen: np.ndarray, max_rounds: int = 50) -> np.ndarray:
    """Local refinement by 1-swaps: replace one HP by the candidate that most raises the union count.

    Repeats over all HPs until no swap strictly improves the coverage (or
    ``max_rounds`` passes); the coverage never decreases.
    """
    chosen = np.array(chosen, dtype=np.int64)
    if chosen.size == 0:
        return chosen
    sets_f = problem.sets.astype(np.float32)
    counts = problem.sets[chosen].sum(axis=0).astype(np.int64)
    for _ in range(max_rounds):
        improved = False
        for p in range(chosen.size):
            c = chosen[p]
            others = counts - problem.sets[c]
            alone = (others == 0).astype(np.float32)
            gain = sets_f @ alone
            gain[chosen] = -1.0
            best = int(np.argmax(gain))
            if gain[best] > alone @ sets_f[c]:
                chosen[p] = best
                counts = others + problem.sets[best]
                improved = True
        if not improved:
            break
    return chosen


def covered_count(problem: CoverProblem, chosen: np.ndarray) -> int:
    """Number of GUs covered by the union of the chosen candidates."""
    return int(problem.sets[np.asarray(chosen, dtype=np.int64)].any(axis=0).sum()) if len(chosen) else 0


def greedy_sweep(problem: CoverProblem, n_max: int) -> list[np.ndarray]:
    """Greedy + refinement for N = 1 … n_max: element N-1 is the selection with at most N HPs."""
    order = greedy_order(problem, n_max)
    if order.size == 0:
        return [order] * n_max
    out = []
    for n in range(1, n_max + 1):
        out.append(refine(problem, order[:n]) if n <= order.size else out[-1])
    return out


# --------------------------------------------------------------------------- exact

def _check_size(problem: CoverProblem, what: str) -> None:
    nnz = int(problem.sets.sum())
    if nnz > MAX_MILP_NONZEROS:
        raise PlanningError(f"deploy: --hp-method exact: the {what} programme has {problem.sets.shape[0]} "
                            f"candidates x {problem.users} GUs ({nnz} incidences, limit {MAX_MILP_NONZEROS}); "
                            "use --hp-method greedy, or a coarser --cell")


def _solve(problem: CoverProblem, cost: np.ndarray, rows, time_limit_s: float, what: str):
    c_n, m = problem.sets.shape
    incid = sparse.from_dense(problem.sets.T, np.float64)                # (M, C)
    cover = sparse.hstack([-incid, sparse.identity(m)])                  # y_m - Σ x_c ≤ 0
    cons = [(cover, -np.inf, 0.0)] + rows
    integrality = np.ones(c_n + m)   # y binary too: continuous y made HiGHS 1.8 print a debug line
    res = milp(cost, cons, integrality, 0.0, 1.0, time_limit_s)
    if res.status == 2:
        return None
    if res.status != 0 or res.x is None:
        raise PlanningError(f"deploy: --hp-method exact: HiGHS stopped on the {what} programme without a "
                            f"proven optimum ({res.message.strip()}; time limit {time_limit_s:g} s, "
                            f"{c_n} candidates x {m} GUs); raise deploy.time_limit_s or use --hp-method greedy")
    return np.flatnonzero(res.x[:c_n] > 0.5).astype(np.int64)


def exact_max_cover(problem: CoverProblem, n: int, time_limit_s: float) -> np.ndarray:
    """Maximum coverage with at most ``n`` HPs, as a MILP (HiGHS); among optima, the fewest HPs."""
    _check_size(problem, "maximum-coverage")
    c_n, m = problem.sets.shape
    if c_n == 0:
        return np.zeros(0, np.int64)
    eps = 1.0 / (n + 1)
    cost = np.concatenate([np.full(c_n, eps), -np.ones(m)])
    budget = (sparse.from_dense(np.concatenate([np.ones(c_n), np.zeros(m)])[None, :]), -np.inf, n)
    return _solve(problem, cost, [budget], time_limit_s, "maximum-coverage")


def exact_fewest(problem: CoverProblem, need: int, n_max: int, time_limit_s: float) -> np.ndarray | None:
    """Minimum (partial) set cover: fewest HPs (≤ n_max) covering ≥ ``need`` GUs; None if impossible.

    Among minimum-size covers the programme prefers the one covering most GUs.
    """
    _check_size(problem, "set-cover")
    c_n, m = problem.sets.shape
    if need <= 0:
        return np.zeros(0, np.int64)
    if problem.coverable < need or c_n == 0:
        return None
    cost = np.concatenate([np.ones(c_n), -np.full(m, 1.0 / (m + 1))])
    row = sparse.from_dense(np.vstack([np.concatenate([np.ones(c_n), np.zeros(m)]),
                                       np.concatenate([np.zeros(c_n), np.ones(m)])]))
    return _solve(problem, cost, [(row, [-np.inf, need], [n_max, np.inf])],
                  time_limit_s, "set-cover")
