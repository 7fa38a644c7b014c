"""Deployment: GU clustering and hovering-point (HP) selection — Algorithm 1, eq. (3), constraint C5.

Pipeline stage ``(GUs, Grid, r_s, h, DeployConfig, seed) → Deployment``.

Methods (``DeployConfig.method``, ``--hp-method``):
    * ``kmeans`` — the paper's Algorithm 1: K-means of the GUs (scikit-learn,
      ``random_state`` = seed, ``n_init`` restarts, ``max_iter`` = MAX_eps), HPs
      at the centroids at the swarm altitude, then the coverage check (steps 13–15).
      A centroid inside a building, over a no-fly zone or outside the grid is
      moved to a free cube (:func:`gcs.deploy_grid.place_on_grid`).
    * ``greedy`` — greedy maximum coverage over candidate positions, then 1-swap
      local refinement (:mod:`gcs.deploy_methods`).
    * ``exact`` — minimum (partial) set cover / maximum coverage as an integer
      programme (HiGHS, :mod:`gcs._highs`) over the same candidates.

The default is ``exact``: on the Fig. 3 scenarios (100 instances, docs/fig3/) it
reaches Υ_Th = 0.9 as flown with 4.16 HPs on average against 4.33 for
greedy and 5.33 for K-means (4.04 in the paper's disc model) — figures
regenerated from the CSVs by docs/readme_tables.py.  The fewest-HP search
runs within one time budget (:mod:`gcs.hp_search`): greedy + local search, an LP lower
bound, and the exact programme where tractable; it reports its bound and gap.

Υ counts each GU once, over all HPs (the union).  Step 13 of Algorithm 1 counts
per cluster, which can only give less: a GU near a neighbouring centroid is
covered even when its own centroid is too far.

Where the swarm hovers: on the grid every HP is the centre of a free cube, and
the reported coverage is that of those cube centres — the positions actually
flown — never of the unsnapped centroids.  Greedy and exact choose directly
among free cube centres (the swarm layer's, or for a column blocked there the
nearest free layer of the band), so they need no snapping.  The grid-free
variant :func:`select_hps_free` (used by the Fig. 3 experiment) places HPs
anywhere in the plane.

What counts as covered is a *coverage model* (:mod:`gcs.footprint`): a plan
always uses :class:`~gcs.footprint.FlownCoverage` (a GU is served iff a tail's
service station at the HP is within the A2G slant range d_jm of it); a bare
number r_s selects the paper's disc abstraction :class:`~gcs.footprint.DiscCoverage`
(horizontal distance ≤ r_s, eq. 3-4), which Fig. 3's ``--coverage-model disc`` uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import deploy_methods as dm
from . import hp_search as hs
from .config import DeployConfig
from .deploy_grid import centres, grid_columns, kmeans_centroids, place_on_grid
from .errors import ConfigError, CoverageError, PlanningError, SiteError, UnreachableError
from .footprint import DiscCoverage, FlownCoverage, hover_reach_m
from .grid import Grid
from .sparse import CSR

TOL_M = dm.TOL_M
#: above this many candidate × GU pairs the coverage matrix is built sparse (gcs.hp_search)
DENSE_PAIRS = 4_000_000


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class CoverageReport:
    """Coverage rate Υ (eq. 3) of a set of HPs, each GU counted once."""

    rate: float              # Υ = covered_count / users (1.0 when there are no GUs)
    covered: np.ndarray      # (M,) bool: GU m is within r_s of at least one HP
    covers: np.ndarray       # (N, M) bool: HP n covers GU m (A_n = covers[n].sum())
    users: int               # M
    covered_count: int       # Σ covered, ≤ Σ_n A_n (a GU served by two HPs counts once)


@dataclass(frozen=True)
class Deployment:
    """The HPs the swarm will hover at and the coverage they actually give."""

    hps_m: np.ndarray        # (N, 3) east, north, up (m, local frame) actually flown (cube centres on a grid)
    cells: np.ndarray        # (N, 3) int cube index (i, j, k); -1 for the grid-free variant
    coverage: CoverageReport  # of hps_m, the positions flown
    method: str              # kmeans | greedy | exact
    radius_m: float          # r_s used
    threshold: float         # Υ_Th
    raw_xy: np.ndarray       # (N, 2) the method's positions before snapping (centroids for kmeans)
    moved: tuple = ()        # ((hp index, (e, n) from, (e, n) to, reason), ...) for relocated HPs
    offsets_m: np.ndarray | None = None   # (N, U, 3) hover offset of every UAV at each HP (flown model)
    model: object = None     # the coverage model (DiscCoverage or FlownCoverage)
    search: hs.SearchReport | None = None   # the fewest-HP search's bound, gap and time (greedy/exact)

    @property
    def n_hps(self) -> int:
        return int(self.hps_m.shape[0])


def coverage_rate(users_xy: np.ndarray, hps_xy: np.ndarray, radius_m: float) -> CoverageReport:
    """Coverage rate Υ, eq. (3): the fraction of GUs within horizontal distance r_s (m) of ≥ 1 HP.

    ``users_xy`` (M, 2) and ``hps_xy`` (N, 2 or 3; only east/north used) in metres.
    Each GU counts once however many HPs cover it.  "Within" allows a 1 µm
    rounding tolerance (:data:`TOL_M`).
    """
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    hps = np.asarray(hps_xy, dtype=float)
    hps = hps.reshape(-1, hps.shape[-1] if hps.ndim > 1 else 2)[:, :2]
    d2 = (hps[:, None, 0] - users[None, :, 0]) ** 2 + (hps[:, None, 1] - users[None, :, 1]) ** 2
    covers = d2 <= (float(radius_m) + TOL_M) ** 2
    covered = covers.any(axis=0)
    m = users.shape[0]
    count = int(covered.sum())
    return CoverageReport(rate=count / m if m else 1.0, covered=_frozen(covered), covers=_frozen(covers),
                          users=m, covered_count=count)


def coverage_of(users_xy: np.ndarray, hps_m: np.ndarray, model, cells=None) -> CoverageReport:
    """Coverage rate Υ, eq. (3), of HPs (N, 3) under a coverage model (each GU counted once)."""
    users = np.asarray(users_xy, dtype=float).reshape(-1, 2)
    hps = np.asarray(hps_m, dtype=float).reshape(-1, 3)
    covers = model.covers(users, hps, cells) if len(hps) else np.zeros((0, len(users)), dtype=bool)
    covered = covers.any(axis=0)
    m, count = users.shape[0], int(covered.sum())
    return CoverageReport(rate=count / m if m else 1.0, covered=_frozen(covered), covers=_frozen(covers),
                          users=m, covered_count=count)


def as_model(radius_or_model):
    """A coverage model: a number r_s is the paper's disc (DiscCoverage), a model passes through."""
    if isinstance(radius_or_model, (DiscCoverage, FlownCoverage)):
        return radius_or_model
    return DiscCoverage(float(radius_or_model))


def _how(model) -> str:
    if isinstance(model, FlownCoverage):
        return f"served as flown, r_s = {model.radius_m:.1f} m"
    return f"within r_s = {model.radius_m:.1f} m"


def required_covered(threshold: float, m: int) -> int:
    """Fewest covered GUs out of ``m`` with covered / M ≥ Υ_Th (constraint C5)."""
    return min(m, max(0, math.ceil(threshold * m - 1e-9)))


def _check_inputs(users_xy, model) -> np.ndarray:
    radius_m = model.radius_m
    users = np.asarray(users_xy, dtype=float)
    if users.ndim != 2 or users.shape[1] != 2 or users.shape[0] == 0:
        raise SiteError("deploy: no ground users (GUs) to cover: add 'user' points to the site or pass --users N")
    if not np.isfinite(users).all():
        raise SiteError("deploy: a ground user position is not finite; check the site's 'user' points")
    if not (math.isfinite(radius_m) and radius_m > 0):
        raise ConfigError(f"deploy: coverage radius r_s = {radius_m!r} m must be > 0 (--radius / radio.radius_m)")
    return users


# --------------------------------------------------------------------------- selection

@dataclass(frozen=True)
class _Where:
    """Where HPs may go: on a grid (cube centres) or anywhere in the plane at ``altitude_m``."""

    grid: Grid | None
    k0: int
    altitude_m: float
    search_m: float
    model: object


def _kmeans_hps(users, n, cfg, seed, where: _Where):
    """Algorithm 1 with N = n clusters, placed (and relocated) on the grid → (hps_m, cells, raw_xy, moved)."""
    cent, labels = kmeans_centroids(users, n, cfg, seed)
    if where.grid is None:
        hps = np.column_stack([cent, np.full(n, where.altitude_m)])
        return hps, np.full((n, 3), -1, np.int64), cent, ()
    cells, moved = place_on_grid(cent, labels, users, where.grid, where.k0, where.model, where.search_m)
    return centres(where.grid, cells), cells, cent, moved


def _problem(users, model, where: _Where, exact: bool, progress=None):
    """Candidate HP positions → (CoverProblem, (P, 3) positions, (P, 3) cells), sets from the model.

    Beyond :data:`DENSE_PAIRS` candidate × GU pairs the sets are a sparse matrix built
    tile by tile (:func:`gcs.hp_search.coverage_matrix`), equal sets merged, none dropped
    as dominated (the search's bound does not need it)."""
    if where.grid is None:
        pts = model.candidates(users, where.altitude_m)
        if len(pts) > dm.MAX_CANDIDATES:
            raise dm.PlanningError(f"deploy: {len(users)} GUs give {len(pts)} grid-free candidates, more than "
                                   f"{dm.MAX_CANDIDATES}; place HPs on a grid (select_hps)")
        pos = np.column_stack([pts, np.full(len(pts), where.altitude_m)])
        cells = None
        prefer = None
    else:
        i, j, k, prefer = grid_columns(where.grid, where.k0)
        cells = np.column_stack([i, j, k]).astype(np.int64)
        pos = centres(where.grid, cells)
        if len(pos) * len(users) > DENSE_PAIRS:
            a = hs.coverage_matrix(users, pos, model.covers, _reach_m(model), cells, progress=progress)
            keep = hs.distinct_rows(a, prefer, users, pos)
            sets = a.rows(keep)
            coverable = int(np.count_nonzero(np.bincount(sets.indices, minlength=sets.shape[1])))
            return dm.CoverProblem(pos[keep, :2], sets, keep.astype(np.int64), coverable), pos, cells
    inside = model.covers(users, pos, cells)
    problem = dm.build_problem(users, pos[:, :2], None, prefer=prefer, drop_dominated=exact, inside=inside)
    if cells is None:
        cells = np.full((len(pos), 3), -1, np.int64)
    return problem, pos, cells


def _reach_m(model) -> float:
    """Largest horizontal distance (m) from an HP at which the model can serve a GU."""
    if isinstance(model, FlownCoverage):
        reach = hover_reach_m(model.hover) + model.hover.d_jm     # a station's ground radius ≤ d_jm
        return reach if model.cap_m is None else min(reach, model.cap_m)
    return float(model.radius_m)


def _search_kmeans(users, model, n_fixed, cfg: DeployConfig, seed, where: _Where, need: int):
    """Algorithm 1 for a fixed N, or N = 1, 2, … until Υ_Th → (solution or None, best (count, N), note)."""
    if n_fixed is not None:
        return _kmeans_hps(users, n_fixed, cfg, seed, where), None, ""
    best, last_err = None, None
    for n in range(1, min(cfg.max_hps, users.shape[0]) + 1):
        try:
            cand = _kmeans_hps(users, n, cfg, seed, where)
        except UnreachableError as exc:
            last_err = exc
            continue
        count = coverage_of(users, cand[0], model, _cells_or_none(cand[1])).covered_count
        if count >= need:
            return cand, None, ""
        if best is None or count > best[0]:
            best = (count, n)
    return None, best, (f"; some N could not be placed: {last_err}" if last_err is not None else "")


def _cells_or_none(cells):
    cells = np.asarray(cells)
    return None if cells.size == 0 or (cells < 0).any() else cells


def _search_cover(users, model, n_fixed, cfg: DeployConfig, where: _Where, need: int, budget: hs.Budget,
                  progress=None):
    """Greedy or exact for a fixed N, or the fewest N reaching Υ_Th, all within ``budget``
    → (solution or None, best, note, SearchReport or None)."""
    m = users.shape[0]
    problem, pos, cells = _problem(users, model, where, exact=(cfg.method == "exact"), progress=progress)
    note = (f"; only {problem.coverable} of {m} GUs can be served from a free cube"
            if where.grid is not None and problem.coverable < m else "")
    sparse = isinstance(problem.sets, CSR)
    best, report = None, None
    if n_fixed is not None:
        if cfg.method == "greedy" or sparse:
            chosen = hs.max_cover(problem.sets, n_fixed, budget)
        else:
            try:
                chosen = dm.exact_max_cover(problem, n_fixed, max(budget.remaining(), 0.1))
            except PlanningError:         # the budget ran out: the heuristic's answer
                chosen = hs.max_cover(problem.sets, n_fixed, budget)
    elif cfg.method == "greedy":
        chosen = None
        for sel in (hs.greedy_prefixes(problem.sets, cfg.max_hps) if sparse else dm.greedy_sweep(problem, cfg.max_hps)):
            count = hs.served_count(problem.sets, sel)
            if count >= need:
                chosen = sel
                break
            if best is None or count > best[0]:
                best = (count, len(sel))
    else:
        chosen, report = hs.fewest_cover(problem.sets, need, cfg.max_hps, budget, progress)
        if chosen is None:
            sel = hs.max_cover(problem.sets, cfg.max_hps, budget)
            best = (hs.served_count(problem.sets, sel), len(sel))
            note += (f"; no N <= {cfg.max_hps} can (lower bound {report.lower_bound}, {report.bound})"
                     if report.lower_bound > cfg.max_hps else f"; {report.note or 'none found'}")
    if chosen is None:
        return None, best, note, report
    src = problem.source[chosen]
    return (pos[src], cells[src], pos[src, :2], ()), None, note, report


def _select(users, model, n_fixed, cfg: DeployConfig, seed, where: _Where, enforce: bool,
            progress=None) -> Deployment:
    m = users.shape[0]
    need = required_covered(cfg.threshold, m)
    method = cfg.method
    search = None
    if method == "kmeans":
        sol, best, note = _search_kmeans(users, model, n_fixed, cfg, seed, where, need)
    else:
        sol, best, note, search = _search_cover(users, model, n_fixed, cfg, where, need,
                                                hs.Budget(cfg.time_limit_s), progress)
    if sol is None:
        count, n = best if best is not None else (0, 0)
        raise CoverageError(
            f"deploy: no N <= {cfg.max_hps} HPs reaches Υ_Th = {cfg.threshold:g} with --hp-method {method}: "
            f"the best is Υ = {count / m:.3f} ({count}/{m} GUs {_how(model)}) "
            f"at N = {n}{note}; try a lower --threshold, a larger --max-hps (deploy.max_hps), more tails, "
            "a stronger radio or (disc model) a larger --radius")
    hps, cell_idx, raw, moved = sol
    cells = _cells_or_none(cell_idx)
    report = coverage_of(users, hps, model, cells)
    dep = Deployment(hps_m=_frozen(hps), cells=_frozen(cell_idx), coverage=report, method=method,
                     radius_m=float(model.radius_m), threshold=float(cfg.threshold), raw_xy=_frozen(raw),
                     moved=moved, offsets_m=_frozen(model.offsets(hps, cells)), model=model, search=search)
    if enforce and n_fixed is not None and report.covered_count < need:
        raise CoverageError(
            f"deploy: --hps {n_fixed} with --hp-method {method} gives Υ = {report.rate:.3f} "
            f"({report.covered_count}/{m} GUs) < Υ_Th = {cfg.threshold:g}{note}; use more HPs (or omit --hps "
            "to search the fewest) or a lower --threshold")
    return dep


def select_hps(users_xy: np.ndarray, grid: Grid, radius_m: float, altitude_m: float,
               deploy_cfg: DeployConfig, seed: int, *, enforce_threshold: bool = True, progress=None) -> Deployment:
    """Choose the HPs on the grid (Algorithm 1 or a coverage method) and their coverage Υ (eq. 3).

    GUs ``users_xy`` (M, 2) east/north m; coverage radius r_s ``radius_m``;
    swarm altitude ``altitude_m`` (the grid layer nearest it is the swarm layer).
    With ``deploy_cfg.hps`` = N uses N HPs (kmeans: exactly N clusters; greedy /
    exact: at most N, an HP adding no GU is not flown); otherwise the fewest
    N ≤ ``max_hps`` with Υ ≥ Υ_Th (C5).  Every HP is a free cube centre and the
    coverage is that of those centres.  Raises CoverageError when Υ_Th is not
    reached (for a fixed N only if ``enforce_threshold``), UnreachableError when a
    K-means HP cannot be put on a free cube.
    """
    model = as_model(radius_m)
    users = _check_inputs(users_xy, model)
    search = deploy_cfg.search_radius_m if deploy_cfg.search_radius_m is not None else float(model.radius_m)
    where = _Where(grid=grid, k0=grid.layer_of(altitude_m), altitude_m=float(altitude_m), search_m=search,
                   model=model)
    return _select(users, model, deploy_cfg.hps, deploy_cfg, seed, where, enforce_threshold, progress)


def select_hps_free(users_xy: np.ndarray, radius_m: float, n: int | None = None,
                    cfg: DeployConfig | None = None, seed: int = 0, *, altitude_m: float = 0.0,
                    enforce_threshold: bool = True) -> Deployment:
    """Grid-free HP selection (no obstacles, HPs anywhere in the plane at ``altitude_m``), as in Fig. 3.

    ``n`` fixes N (default ``cfg.hps``); None searches the fewest N reaching Υ_Th.
    Greedy and exact use the GU positions and pairwise r_s-circle intersections
    as candidates, a sufficient set for discs (see :mod:`gcs.deploy_methods`).
    """
    cfg = cfg or DeployConfig()
    model = as_model(radius_m)
    users = _check_inputs(users_xy, model)
    where = _Where(grid=None, k0=-1, altitude_m=float(altitude_m), search_m=0.0, model=model)
    return _select(users, model, cfg.hps if n is None else n, cfg, seed, where, enforce_threshold)


def coverage_sweep(users_xy: np.ndarray, radius_m, n_max: int, cfg: DeployConfig,
                   seed: int, altitude_m: float = 0.0) -> np.ndarray:
    """Grid-free best coverage Υ for N = 1 … n_max with ``cfg.method`` → (n_max,) rates (Fig. 3).

    kmeans: Algorithm 1 with N clusters; greedy: its N-step result after
    refinement; exact: the maximum-coverage MILP with N discs.  Each rate is
    :func:`coverage_rate` of the positions returned.
    """
    model = as_model(radius_m)
    users = _check_inputs(users_xy, model)
    m = users.shape[0]
    if cfg.method == "kmeans":
        def at(n):
            cent = kmeans_centroids(users, min(n, m), cfg, seed)[0]
            return coverage_of(users, np.column_stack([cent, np.full(len(cent), altitude_m)]), model).rate
        return np.array([at(n) for n in range(1, n_max + 1)])
    where = _Where(grid=None, k0=-1, altitude_m=float(altitude_m), search_m=0.0, model=model)
    problem, pos, _ = _problem(users, model, where, exact=(cfg.method == "exact"))
    if cfg.method == "greedy":
        sels = dm.greedy_sweep(problem, n_max)
    else:
        sels = []
        for n in range(1, n_max + 1):
            if sels and dm.covered_count(problem, sels[-1]) == problem.coverable:
                sels.append(sels[-1])      # everything coverable is covered: more discs cannot help
            else:
                sels.append(dm.exact_max_cover(problem, n, cfg.time_limit_s))
    return np.array([coverage_of(users, pos[problem.source[s]], model).rate for s in sels])
