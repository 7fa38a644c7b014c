"""Route: the swarm's tour home → HPs → home, leg by leg (problem P0, Algorithm 2).

The visiting order minimises the total exact 6-connected path cost
(:mod:`gcs.trajectory.tour`, Held-Karp up to 15 HPs).  Each leg is then planned
by ``planner``: ``"qlutp"`` learns it with Q-learning (:func:`train_leg`, the
variant in ``TrajectoryConfig.method``) and checks the greedy rollout;
``"exact"`` takes the exact shortest path.  A leg that Q-learning does not
learn within the episode budget is an error unless ``fallback = "exact"``, in
which case the exact path is used and the leg is marked ``fallback``.  Every
leg is finally smoothed into a few straight, clearance-checked segments.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely

from .config import TrajectoryConfig
from .errors import PlanningError
from .grid import Grid
from .trajectory.qlearning import train_leg
from .trajectory.search import cube_graph, pairwise_costs, shortest_path
from .trajectory.smooth import polyline_length_m, smooth_path
from .trajectory.tour import order_hps

ProgressFn = Callable[[int, int], None]


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class RouteLeg:
    """One leg of the tour between two nodes (0 = home, n = HP n in deployment order)."""

    start: int
    goal: int
    cells: np.ndarray            # (T, 3) int grid path flown, both ends included
    exact_steps: int             # exact 6-connected optimum, grid steps
    learned_steps: int | None    # grid steps of the Q-learnt greedy path; None unless source == "learnt"
    reached: bool                # the learnt path reached the goal (always True for exact)
    fallback: bool               # the exact path replaced a leg Q-learning did not learn
    points_m: np.ndarray         # (K, 3) smoothed polyline, local east/north/up metres
    length_m: float              # flown length of the smoothed leg
    first_optimal_episode: int | None = None   # learnt legs: first training episode that walked the optimum

    @property
    def steps(self) -> int:
        return int(len(self.cells) - 1)

    @property
    def source(self) -> str:
        """Provenance of the flown grid path: ``learnt`` (the Q-learnt greedy path), ``exact``
        (``--planner exact``) or ``fallback`` (the exact path replacing a leg not learnt)."""
        return "fallback" if self.fallback else ("learnt" if self.learned_steps is not None else "exact")


@dataclass(frozen=True)
class Route:
    """The closed tour: ``order`` starts with 0 (home); legs return to home at the end."""

    order: tuple[int, ...]
    node_cells: np.ndarray       # (N+1, 3) int: home cell, then the HP cells in deployment order
    legs: tuple[RouteLeg, ...]
    polyline_m: np.ndarray       # (P, 3) the whole smoothed tour
    hp_vertex: tuple[int, ...]   # index in polyline_m of each HP, in visiting order
    planner: str
    method: str
    flown: str = "grid"          # "grid": polyline_m is the smoothed grid tour; "exact": the exact-geometry tour
    grid_order: tuple[int, ...] | None = None   # with flown == "exact": the grid tour's order (legs follow it)

    @property
    def length_m(self) -> float:
        """Length of the flown polyline (m)."""
        return float(np.linalg.norm(np.diff(self.polyline_m, axis=0), axis=1).sum())

    @property
    def grid_length_m(self) -> float:
        """Length of the smoothed grid tour (m), leg by leg."""
        return float(sum(leg.length_m for leg in self.legs))

    @property
    def steps(self) -> int:
        return int(sum(leg.steps for leg in self.legs))

    @property
    def exact_steps(self) -> int:
        return int(sum(leg.exact_steps for leg in self.legs))


def _leg_seed(seed: int, leg: int) -> int:
    return int(np.random.SeedSequence([seed, leg]).generate_state(1)[0])


def plan_route(grid: Grid, home_cell, hp_cells, cfg: TrajectoryConfig, seed: int,
               progress: ProgressFn | None = None, labels: tuple[str, ...] | None = None,
               graph=None, cost=None) -> Route:
    """Order the HPs and plan every leg of the closed tour on ``grid`` (free cubes).

    ``progress(done_legs, total_legs)`` is called after each leg.  Raises
    UnreachableError for an HP the free grid cannot reach, PlanningError for a
    leg Q-learning did not learn (unless ``cfg.fallback == "exact"``).  ``graph``: the
    :func:`cube_graph` of ``grid`` when the caller has built it already; ``cost`` the
    :func:`pairwise_costs` of home and the HPs when it has computed them.
    """
    nodes = np.vstack([np.asarray(home_cell, dtype=np.int64).reshape(1, 3),
                       np.asarray(hp_cells, dtype=np.int64).reshape(-1, 3)])
    labels = labels or ("home",) + tuple(f"HP {i}" for i in range(1, len(nodes)))
    graph = cube_graph(grid, 6) if graph is None else graph
    cost = pairwise_costs(graph, nodes, labels=list(labels)) if cost is None else np.asarray(cost)
    tour = order_hps(cost, closed=True)
    order = tuple(int(v) for v in tour.order)
    hops = list(zip(order, order[1:] + (0,)))
    legs: list[RouteLeg] = []
    for n, (a, b) in enumerate(hops):
        exact = shortest_path(graph, nodes[a], nodes[b], labels=(labels[a], labels[b]))
        learned_steps, reached, fallback, cells, first_opt = None, True, False, exact, None
        if cfg.planner == "qlutp":
            res = train_leg(grid, nodes[a], nodes[b], cfg, cfg.method, _leg_seed(seed, n))
            learned_steps, reached = (res.steps if res.reached else None), res.reached
            first_opt = res.first_optimal_episode if res.reached else None
            if res.reached:
                cells = res.path
            elif cfg.fallback == "exact":
                fallback = True
            else:
                raise PlanningError(
                    f"trajectory: {cfg.method} did not learn the leg {labels[a]} → {labels[b]} within "
                    f"{cfg.episodes} episodes (greedy rollout {'collided' if res.collided else 'did not arrive'}); "
                    "raise --episodes, use --planner exact, or allow --fallback exact")
        pts = smooth_path(grid, cells)
        legs.append(RouteLeg(a, b, _ro(cells), int(len(exact) - 1), learned_steps, bool(reached), fallback,
                             _ro(pts), polyline_length_m(pts), first_opt))
        if progress is not None:
            progress(n + 1, len(hops))
    poly = [legs[0].points_m[:1]] + [leg.points_m[1:] for leg in legs]
    ends = np.cumsum([len(leg.points_m) - 1 for leg in legs])
    return Route(order, _ro(nodes), tuple(legs), _ro(np.vstack(poly)),
                 tuple(int(e) for e in ends[:-1]), cfg.planner, cfg.method)


# ------------------------------------------------------------------ the flown route on the exact geometry (issue 14)

_CUTS_M = (0.0, 40.0, 80.0, 120.0, 160.0, 220.0, 300.0)   # where along the tour the formation's track starts / ends
_BEARING_STEP_DEG = 15.0
_MAX_TRIES = 40          # flights checked in full (``fly``) before keeping the grid's


def _row_spacing_m(spots, formation) -> float:
    """How far apart the launch spots stand (at least the separation), less a rounding margin."""
    spots = np.asarray(spots, dtype=float)
    apart = np.linalg.norm(spots[:, None] - spots[None], axis=2)[np.triu_indices(len(spots), 1)]
    return max(formation.min_separation_m, float(apart.min()) if len(apart) else 0.0) - 1e-9


def _columns_clear(track, spots, formation, need_m: float | None = None) -> bool:
    """Whether every UAV's level flight (transit out, shifted track, transit back) keeps horizontally from
    the climb column of every higher UAV (the pairs the levels do not separate; :mod:`gcs.swarm`) at least
    as far as the launch spots stand apart (≥ the separation), so that the launch tolerance
    (:mod:`gcs.launch`) stays what the row gives.  A cheap screen before the full check: the hover moves
    are left out."""
    spots = np.asarray(spots, dtype=float)
    need = _row_spacing_m(spots, formation) if need_m is None else need_m
    up = formation.offsets_m[:, 2]
    xy = np.asarray(track, dtype=float)[:, :2]
    for i in range(formation.size):
        higher = spots[up > up[i] + 1e-9]
        if not len(higher):
            continue
        poly = np.vstack([spots[i], xy + formation.offsets_m[i, :2], spots[i]])
        p, d = poly[:-1], np.diff(poly, axis=0)
        rel = higher[:, None, :] - p[None]
        t = np.clip(np.einsum("hkc,kc->hk", rel, d) / np.maximum(np.einsum("kc,kc->k", d, d), 1e-12), 0.0, 1.0)
        gap = np.hypot(*(rel - t[..., None] * d[None]).transpose(2, 0, 1))
        if gap.min() < need:
            return False
    return True


def _row_along_arms(formation, swarm_cfg, head_m, tour):
    """The launch row from the head's spot along the bisector of ``tour``'s departure and return (its first
    segment and its last one reversed), lower UAVs farther (:func:`gcs.swarm.row_from_head`): cut far
    enough along the tour, every lower UAV's transit runs away from the higher UAVs' spots.  None when
    the tour leaves and comes back head-on (no bisector) or its end segments are too short to tell."""
    from .swarm import row_from_head

    xy = np.asarray(tour.track_m)[:, :2]
    out, back = xy[1] - xy[0], xy[-2] - xy[-1]
    if min(np.hypot(*out), np.hypot(*back)) < 1e-6:
        return None
    w = out / np.hypot(*out) + back / np.hypot(*back)
    return row_from_head(formation, swarm_cfg, head_m, w) if np.hypot(*w) > 0.1 else None


def _arm_rows(formation, swarm_cfg, radial_row, tour_from, reach_m: tuple[float, float]) -> list:
    """[(spots, tour)]: for every spot of the radial row ``radial_row`` as the head's, the exact tour from
    it (``tour_from(head_m)``, None when there is none) and the row along its arms
    (:func:`_row_along_arms`), kept when every spot stands within ``reach_m`` = (nearest, farthest) from
    home, where the radial rows' spots stand (the launch zone, :func:`gcs.boundary.launch_reach_m`)."""
    lo, hi = reach_m[0] - 1e-6, reach_m[1] + 1e-6
    out = []
    for head_m in np.asarray(radial_row, dtype=float):
        tour = tour_from(head_m)
        row = None if tour is None else _row_along_arms(formation, swarm_cfg, head_m, tour)
        if row is not None and np.all((np.hypot(*row.T) >= lo) & (np.hypot(*row.T) <= hi)):
            out.append((row, tour))
    return out


def _shortest_first(tours, arm_rows):
    """(spots, way) of every tour in ``tours`` ([(row index, spots, tour)]) either way round, shortest first,
    and of the rows ``arm_rows(row index)`` adds ([(spots, tour)]): a row's are added, lazily, when its own
    tour comes up (its other head spots' tours then computed), those of a row without a tour last."""
    from .trajectory.flown import reversed_tour

    heap, seq, grown = [], itertools.count(), set()

    def push(r, spots, tour):
        for way in (tour, reversed_tour(tour)):
            heapq.heappush(heap, (tour.length_m, next(seq), r, spots, way))

    for r, spots, tour in tours:
        if tour is not None:
            push(r, spots, tour)
    late = [r for r, _s, tour in tours if tour is None]
    while heap or late:
        if not heap:
            r = late.pop(0)
        else:
            _m, _k, r, spots, way = heapq.heappop(heap)
            yield spots, way
        if r is not None and r not in grown:
            grown.add(r)
            for spots, tour in arm_rows(r):
                push(None, spots, tour)


def _transits_clear(firsts, lasts, spots, formation, need_m: float) -> np.ndarray:
    """The part of :func:`_columns_clear` a cut decides before it is built, for m cuts at once (their
    tracks' first and last points, (m, 2) each): whether every lower UAV's transits (its spot to the
    track's first point, the last point back) keep ``need_m`` from every higher UAV's spot, less 1e-5 m
    (a cut may drop a point within 1e-6 m of the one before it), so that a cut this refuses would also
    be refused by :func:`_columns_clear`.  Returns (m,) booleans."""
    spots = np.asarray(spots, dtype=float)
    slots = formation.offsets_m[:, :2]
    up = formation.offsets_m[:, 2]
    from .trajectory._native import kernels
    native = kernels()
    if native is not None:              # the same operations in C (gcs/trajectory/_served.c)
        return native.transits_clear(firsts, lasts, spots, slots, up, need_m)
    above = up[None, :] > up[:, None] + 1e-9                       # (UAV, UAV above it)
    higher = np.vstack([above, above])                              # transit k is UAV k mod n's
    f, la = np.asarray(firsts, dtype=float)[:, None, :], np.asarray(lasts, dtype=float)[:, None, :]
    p = np.concatenate([np.broadcast_to(spots, f.shape[:1] + spots.shape), la + slots], axis=1)  # (m, 2n, 2)
    d = np.concatenate([f + slots - spots, spots - la - slots], axis=1)
    rel = spots[None, None, :, :] - p[:, :, None, :]                # (cut, transit, spot, xy)
    t = np.clip(np.einsum("mkjc,mkc->mkj", rel, d)
                / np.maximum(np.einsum("mkc,mkc->mk", d, d), 1e-12)[..., None], 0.0, 1.0)
    gap = np.hypot(*np.moveaxis(rel - t[..., None] * d[:, :, None, :], -1, 0))
    return ~np.any((gap < need_m - 1e-5) & higher[None], axis=(1, 2))


def _screened_cuts(way, spots, formation, need_m: float | None = None):
    """(track, hp_vertex) of every cut of ``way`` (:func:`gcs.trajectory.flown.tour_cuts`'s, in its
    order) whose transits pass :func:`_transits_clear`; the others are never built."""
    from .trajectory.flown import TourCuts
    cuts = TourCuts(way)
    ia, ib, a, b = cuts.spans(_CUTS_M, _CUTS_M)
    if not len(ia):
        return
    need = _row_spacing_m(spots, formation) if need_m is None else need_m
    ok = _transits_clear(cuts.at_many(a), cuts.at_many(b), spots, formation, need)
    for i, j in zip(ia[ok].tolist(), ib[ok].tolist()):
        yield cuts.cut(_CUTS_M[i], _CUTS_M[j])


def exact_flight(site, cfg, formation, route: Route, hps_m: np.ndarray, fly: Callable):
    """Fly ``route``'s HPs on the exact geometry (:mod:`gcs.trajectory.flown`) when the flight checks out.

    For every launch-row bearing (or the configured spots), the exact shortest closed tour from the
    head's launch spot through the HPs at the HP level, either way round; unless the spots or the
    bearing are configured, also from every spot of those rows as the head's, with the row laid along
    the tour's departure and return inside the launch zone (:func:`_arm_rows`); the formation's track is
    that tour less its first and last few metres, the transits from and to the row running along it
    (:func:`gcs.trajectory.flown.cut_tour`), so the head flies that tour, its bound.  Candidates
    are tried shortest head flight first, then, as a last resort, the exact tour from the home cube
    (the grid flight's layout); those whose climb columns the lower UAVs' level flights pass too close
    to are screened out first (:func:`_columns_clear`).  ``fly(route, spots)`` checks a candidate
    like every flight (clearance on the true obstacles, separation, A2A at launch, boundary,
    endurance) and raises PlanningError to refuse it.  Returns ``fly``'s result for the first
    accepted one, or None (the grid's flight is kept).
    """
    from .errors import PlanningError
    from .swarm import formation_radius_m, launch_spots
    from .trajectory.flown import FlownTour, cruise_zones, flown_tour, inward_joins

    if not route.hp_vertex or np.ptp(route.polyline_m[list(route.hp_vertex), 2]) > 0:
        return None
    z = float(route.polyline_m[route.hp_vertex[0], 2])
    up = formation.offsets_m[:, 2]
    try:
        vg = cruise_zones(site, z + float(up.min()), formation_radius_m(formation), cfg.grid.clearance_m)
    except (ValueError, PlanningError):
        return None
    fixed = cfg.swarm.launch_spots_m is not None or cfg.swarm.launch_bearing_deg is not None
    radial = [launch_spots(formation, cfg.swarm, bearing_deg=None if b is None else float(b))
              for b in ([None] if fixed else np.arange(0.0, 360.0, _BEARING_STEP_DEG))]
    named = [o.footprint for o in site.obstacles] + [z.footprint for z in site.nofly]
    near = shapely.STRtree(named) if named else None        # rows with a spot by an obstacle cannot fly

    def clear(spots, room_m=0.0):       # every spot farther than the clearance (+ room_m) from them
        return near is None or not len(near.query(shapely.points(np.asarray(spots)), predicate="dwithin",
                                                  distance=cfg.grid.clearance_m + room_m)[0])

    known: dict[tuple[float, float], FlownTour | None] = {}

    def tour_from(head_m):      # None from a spot by an obstacle or a no-fly zone, or with no tour
        key = (round(float(head_m[0]), 6), round(float(head_m[1]), 6))
        if key not in known and not clear([head_m]):
            known[key] = None
        if key not in known:
            try:
                known[key] = flown_tour(vg, head_m, hps_m, z)
            except PlanningError:
                known[key] = None
        return known[key]

    rows = [(r, s, tour_from(s[0]) if clear(s) else None) for r, s in enumerate(radial)]
    tours = [(spots, tour) for _r, spots, tour in rows if tour is not None]
    reach = np.hypot(*np.vstack(radial).T)
    room = (_row_spacing_m(radial[0], formation) - formation.min_separation_m) / 2

    def arm_rows(r):    # a row along the arms also leaves its vehicles the room off their spots its spacing gives
        return [] if fixed else [(row, tour) for row, tour in _arm_rows(
            formation, cfg.swarm, radial[r], tour_from, (float(reach.min()), float(reach.max()))) if clear(row, room)]

    need: dict[int, tuple] = {}

    def spacing(spots):  # _row_spacing_m, once per row (kept with it: its id is not reused while cached)
        if id(spots) not in need:
            need[id(spots)] = (spots, _row_spacing_m(spots, formation))
        return need[id(spots)][1]

    def cuts():         # the tour from the head's spot, the transits along its first and last segments
        for spots, way in _shortest_first(rows, arm_rows):
            for cut in _screened_cuts(way, spots, formation, spacing(spots)):
                yield way.order, cut, spots

    def joins():        # its first and last legs replaced by joins to the row's inner side
        out = [(head_m / tour.length_m, k, (order, (track, hv)), spots) for k, (spots, tour, (head_m, order, track, hv))
               in enumerate((s, t, j) for s, t in tours for j in inward_joins(vg, t, s, formation.offsets_m))]
        for _r, _k, (order, cut), spots in sorted(out, key=lambda c: c[:2]):
            yield order, cut, spots

    def homes():        # last resort, the grid flight's layout: the track starts and ends above the home cube
        try:
            home = flown_tour(vg, route.polyline_m[0, :2], hps_m, z)
        except PlanningError:
            return
        out = [((home.length_m + 2 * float(np.hypot(*(spots[0] - home.track_m[0, :2])))) / tour.length_m, k, spots)
               for k, (spots, tour) in enumerate(tours)]
        for _r, _k, spots in sorted(out, key=lambda c: c[:2]):
            yield home.order, (home.track_m, home.hp_vertex), spots

    tries = 0
    for order, (track, hp_vertex), spots in itertools.chain(cuts(), joins(), homes()):
        if not _columns_clear(track, spots, formation, spacing(spots)):
            continue
        flown = dataclasses.replace(route, order=(0,) + tuple(int(v) + 1 for v in order), polyline_m=_ro(track),
                                    hp_vertex=tuple(hp_vertex), flown="exact", grid_order=route.order)
        try:
            return fly(flown, spots)
        except PlanningError:
            tries += 1
            if tries >= _MAX_TRIES:
                break
    return None
