"""The planning pipeline: site → grids → deployment → route → swarm plan → missions.

Each stage is a pure function of immutable values; :func:`make_plan` wires
them.  Formation safety: the head plans on a *planning grid* where every
obstacle and no-fly zone is dilated horizontally by the formation radius and
every obstacle is raised by the depth of the altitude stack (the lowest tail
flies that far below the head), and the head's band is the one that keeps
every UAV's level inside [alt_min, alt_max].  A cube free on that grid is free
for every UAV of the swarm wherever it sits in the formation, so every UAV's
path — the head's shifted by its offset — keeps the clearance.  The whole
flights (take-off, join, cruise, return, landing) are then checked again on the
true obstacles and for pairwise separation (:mod:`gcs.flights`); a plan that fails is refused.

Hover formation (:mod:`gcs.footprint`): at each HP the tails leave their cruise
slots for their service stations (within r_ij − margin of the head, C3) and
come back before the swarm moves on; the station moves are checked on the true
obstacles like every other segment, and the HPs are chosen against the
footprint those stations really serve (a GU within d_jm, slant, of a tail).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely

from .boundary import boundary_notes, plan_limits
from .config import PlanConfig
from .deploy import Deployment, select_hps
from .errors import ConfigError, EnduranceError, PlanningError, SafetyError, UnreachableError
from .fence import Fence
from .flights import (LevelSafetyError, Sortie, check_endurance, cruise_band, flight_time_s, fly_sorties,
                      fly_sorties_on, verify_flights)
from .footprint import HoverFormation, hover_reach_m, station_fractions
from .grid import Grid, build_grid
from .mission.timing import RATES, START_MARGIN_S
from .mission.items import Mission
from .mission.templates import MissionTemplate
from .hover import coverage_model, hover_of
from .radio import a2a_range_m
from .route import Route, exact_flight, plan_route
from .sorties import SortieModel, SortieSplit, split_sorties
from .site import Site
from .swarm import Formation, build_formation, formation_radius_m, head_alt_range_m, launch_spots
from .trajectory.search import cube_graph, distances_from, pairwise_costs

__all__ = ["Sortie", "SwarmPlan", "check_endurance", "flight_time_s", "make_plan", "planning_site",
           "verify_flights"]

Progress = Callable[[str, int, int], None]
_SPLIT_ATTEMPTS = 4     # re-splits with a tighter budget when a flown sortie runs over its model
_SINGLE_TRY = 1.15      # the one-flight plan is tried when its modelled time is within this of the endurance


@dataclass(frozen=True)
class SwarmPlan:
    """Everything ``gcs plan`` decided, from the grids to the missions (head first).

    ``sorties`` holds one :class:`Sortie` when every HP fits one flight, else the
    split of :mod:`gcs.sorties` (``split`` says how it was found).  ``route``,
    ``paths_m``, ``missions`` and ``return_note`` are those of the only sortie.
    """

    site: Site
    config: PlanConfig
    template: MissionTemplate
    autopilot: str
    formation: Formation
    world: Grid                  # the true band and obstacles (clearance only)
    planning: Grid               # the head's grid: formation-dilated, stack-raised obstacles
    deployment: Deployment
    radius_m: float              # r_s: inscribed radius of the served footprint with the head at coverage_alt_m
    coverage_alt_m: float        # the head's nominal hover altitude, where r_s holds
    spots_m: np.ndarray          # (K+1, 2) launch spots, east/north m from home (one row for every sortie)
    sorties: tuple[Sortie, ...]
    split: SortieSplit | None = None   # the sortie split when more than one flight is needed
    boundary_m: object = None    # flight boundary (shapely, local m) or None (--boundary none)
    notes: tuple[str, ...] = ()  # warnings about the plan (e.g. share of the flight outside the area)
    hover: HoverFormation | None = None   # cruise slots and service stations (gcs/footprint.py)

    def _only(self, what: str) -> Sortie:
        if len(self.sorties) != 1:
            raise PlanningError(f"plan.{what}: the plan has {len(self.sorties)} sorties; use plan.sorties[k].{what}")
        return self.sorties[0]

    @property
    def route(self) -> Route:
        return self._only("route").route

    @property
    def paths_m(self) -> tuple[np.ndarray, ...]:
        return self._only("paths_m").paths_m

    @property
    def missions(self) -> tuple[Mission, ...]:
        return self._only("missions").missions

    @property
    def return_note(self) -> str:
        return self._only("return_note").return_note

    @property
    def fences(self) -> tuple[Fence, ...]:
        return self._only("fences").fences

    @property
    def launch_tolerance_m(self) -> float:
        """How far a vehicle may stand off its launch spot in every sortie (m, gcs/launch.py)."""
        return min(s.launch_tolerance_m for s in self.sorties)

    @property
    def separation_m(self) -> float:
        """Least distance between two UAVs' paths within any one sortie (m)."""
        return min(s.separation_m for s in self.sorties)

    @property
    def hp_order(self) -> tuple[int, ...]:
        """Deployment indices of the HPs in visiting order (sortie after sortie)."""
        return tuple(i for s in self.sorties for i in s.hps)


def planning_site(site: Site, formation: Formation, cell_m: float) -> Site:
    """The site as the head must see it (module docstring): footprints grown by the formation radius
    plus half a cube diagonal, heights raised by the stack depth.

    The half diagonal covers the grid's quantisation: a tail's point lies in a different cube from
    the head's, and any point of the tail's cube is within Δl·√2/2 of the tail's point.
    """
    r = formation_radius_m(formation)
    grow_m = r + (cell_m * math.sqrt(2.0) / 2.0 if r > 0 else 0.0)
    depth = -float(formation.offsets_m[:, 2].min())
    grow = (lambda g: g) if grow_m <= 0 else (lambda g: shapely.buffer(g, grow_m, quad_segs=16))
    obstacles = tuple(dataclasses.replace(o, footprint=grow(o.footprint), height_m=o.height_m + depth)
                      for o in site.obstacles)
    nofly = tuple(dataclasses.replace(z, footprint=grow(z.footprint)) for z in site.nofly)
    return dataclasses.replace(site, obstacles=obstacles, nofly=nofly, terrain_grow_m=max(grow_m, 0.0),
                               terrain_raise_m=depth)


def _planning_grid(site: Site, cfg: PlanConfig, formation: Formation, limits,
                   single_alt_m: float | None = None) -> Grid:
    lo, hi = head_alt_range_m(formation, cfg.grid)
    if single_alt_m is not None and site.terrain is None:
        lo = hi = single_alt_m
    gcfg = dataclasses.replace(cfg.grid, alt_min_m=lo, alt_max_m=hi)
    zone, fence = limits
    r = formation_radius_m(formation)
    # the head keeps the formation radius inside the boundary, so every tail stays inside it; plus half
    # a cube diagonal, as for the obstacles (planning_site): the tail's cells are not the head's
    shrink = r + (cfg.grid.cell_m * math.sqrt(2.0) / 2.0 if r > 0 else 0.0)
    inside = None if fence is None else (shapely.buffer(fence, -shrink, quad_segs=16) if r > 0 else fence)
    grid = build_grid(planning_site(site, formation, cfg.grid.cell_m), gcfg, extra_margin_m=r,
                      cover=zone, inside=inside)
    if single_alt_m is not None and site.terrain is not None:   # one level above home: close the others
        blocked = grid.blocked.copy()
        blocked[:, :, np.arange(grid.shape[2]) != grid.layer_of(single_alt_m)] = True
        blocked.setflags(write=False)
        grid = dataclasses.replace(grid, blocked=blocked)
    return grid





def _users_ground(site: Site):
    """Over terrain, the ground under GUs above home's (their slant distances start there)."""
    return None if site.terrain is None else site.terrain.ground_m


def _reachable(grid: Grid, home: tuple[int, int, int]) -> Grid:
    """``grid`` with every cube the head cannot reach from ``home`` marked blocked, so that no HP
    is chosen in a pocket walled in by obstacles or no-fly zones."""
    reach = np.isfinite(distances_from(grid, home))
    blocked = grid.blocked | ~reach
    blocked.setflags(write=False)
    return dataclasses.replace(grid, blocked=blocked)


def _home_cell(grid: Grid, k: int) -> tuple[int, int, int]:
    """The free cube of layer ``k`` nearest above home (0, 0): where the head's track starts and ends."""
    free = np.argwhere(grid.free[:, :, k])
    if len(free) == 0:
        raise UnreachableError(f"no free cube at {grid.z_m[k]:g} m for the swarm: obstacles or no-fly zones "
                               "cover the whole layer; widen the band or lower the clearance")
    e, n, _ = grid.centre(free[:, 0], free[:, 1], k)
    best = int(np.argmin(np.hypot(e, n)))
    return int(free[best, 0]), int(free[best, 1]), int(k)


def _overhead_s(formation: Formation, cfg: PlanConfig, planning: Grid, home, template: MissionTemplate,
                autopilot: str = "ardupilot") -> float:
    """Upper bound (s) of what a sortie flies besides the head's track: every UAV's climb to its level at
    the autopilot's climb rate and the synchronised start's margin (gcs/mission/timing.py), level transit
    from its launch spot to its slot and back, descent (the sortie model's overhead)."""
    spots = launch_spots(formation, cfg.swarm, bearing_deg=0.0)
    h0 = np.asarray(planning.centre(*home)[:2], dtype=float)
    levels = float(planning.z_m.max()) + formation.offsets_m[:, 2]
    far = np.linalg.norm(spots, axis=1) + float(np.hypot(*h0)) + np.hypot(*formation.offsets_m[:, :2].T)
    rates = RATES[autopilot]
    vertical = levels.max() / rates.up_m_s + START_MARGIN_S + 1.0 + levels.max() / rates.down_m_s
    return float(vertical + np.max(2.0 * far) / template.cruise_speed_m_s)


def _leg_estimates_m(steps: np.ndarray, nodes: np.ndarray, cell_m: float) -> np.ndarray:
    """Flown length (m) of every leg as the sortie model sees it: the straight line between the two
    cubes, stretched by the grid's detour around obstacles (exact 6-connected steps / Manhattan steps).

    The smoothed legs fly close to the straight line in the open (measured within 1-13 % on the
    6 km site), which the 6-connected cost itself overstates by up to √2 (issue 13)."""
    delta = np.abs(nodes[:, None, :] - nodes[None, :, :]).astype(float)
    manhattan = delta.sum(axis=2)
    straight = np.linalg.norm(delta, axis=2) * cell_m
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(manhattan > 0, straight * steps / manhattan, 0.0)


def _deploy_and_fly(site, cfg, template, autopilot, formation, world, planning, home, hover, hover_alt, progress,
                    dep=None):
    """HPs on ``planning`` against the served footprint (unless given), then one sortie, or the sortie
    split when one flight exceeds the endurance."""
    tick = (lambda d, t: progress("route", d, t)) if progress else None
    if dep is None:
        reach = _reachable(planning, home)
        model = coverage_model(cfg, hover, hover_alt, station_fractions(world, reach, hover, cruise_band(cfg)),
                               ground=_users_ground(site))
        dep = select_hps(site.users, reach, model, hover_alt, cfg.deploy, cfg.seed, progress=progress)
    nodes = np.vstack([np.asarray(home, dtype=np.int64).reshape(1, 3), dep.cells])
    labels = ("home",) + tuple(f"HP {i}" for i in range(1, dep.n_hps + 1))
    graph = cube_graph(planning, 6)
    steps = None

    planned: dict[tuple[int, ...], Route] = {}      # a re-split keeps the sorties it did not change

    def route_of(g):
        key = tuple(sorted(g))
        if key not in planned:
            sub = None if steps is None else steps[np.ix_([0, *key], [0, *key])]
            planned[key] = plan_route(planning, home, dep.cells[[v - 1 for v in key]], cfg.trajectory, cfg.seed,
                                      progress=tick, labels=("home",) + tuple(labels[v] for v in key), graph=graph,
                                      cost=sub)
        return key, planned[key]

    def fly(groups):
        groups, routes = zip(*(route_of(g) for g in groups))
        try:
            flights = fly_sorties(site, cfg, template, autopilot, formation, world, groups, routes, dep)
        except LevelSafetyError as exc:
            exc.deployment = dep
            raise
        if len(groups) == 1:    # issue 14: the route flown on the exact geometry, when it checks out
            better = exact_flight(site, cfg, formation, routes[0], dep.hps_m[[v - 1 for v in groups[0]]],
                                  lambda r, spots: _no_tighter(flights, fly_sorties_on(
                                      site, cfg, template, autopilot, formation, world, groups, [r], dep, spots=spots)))
            flights = better or flights
        return flights

    usable = template.usable_endurance_s
    if usable is None or dep.n_hps < 2:
        return dep, None, fly([tuple(range(1, dep.n_hps + 1))])
    steps = pairwise_costs(graph, nodes, labels=list(labels))
    cost_m = _leg_estimates_m(steps, nodes, planning.cell_m)
    # each HP also costs every tail its move out to the station and back (gcs/footprint.py)
    moves = 2.0 * float(np.max(np.linalg.norm(hover.station_m - hover.cruise_m, axis=1)))
    model = SortieModel(template.cruise_speed_m_s, template.dwell_s + moves / template.cruise_speed_m_s,
                        _overhead_s(formation, cfg, planning, home, template, autopilot), usable)
    whole = split_sorties(cost_m, dataclasses.replace(model, budget_s=np.inf), labels=list(labels))
    if whole.total_s <= _SINGLE_TRY * usable:      # one flight may fit: plan it before any split
        try:
            return dep, None, fly([tuple(range(1, dep.n_hps + 1))])
        except EnduranceError:
            pass
    for _attempt in range(_SPLIT_ATTEMPTS):
        split = split_sorties(cost_m, model, labels=list(labels))
        try:
            return dep, split, fly(split.groups)
        except EnduranceError as exc:
            last = exc
            # the flown sortie ran longer than modelled: scale the budget by how much, and retry
            k = exc.sortie if exc.sortie is not None else int(np.argmax(split.times_s))
            flown = usable + exc.excess_s
            budget = min(model.budget_s - 1.0, usable * split.times_s[k] / flown)
            model = dataclasses.replace(model, budget_s=budget)
    raise last


def _no_tighter(grid, exact):
    """The exact-geometry flights ``exact`` unless they leave a vehicle less room off its launch spot than
    the grid's flights ``grid`` (both (spots, sorties)): a SafetyError then, and the next candidate is tried."""
    was, now = (min(s.launch_tolerance_m for s in f[1]) for f in (grid, exact))
    if now < was - 1e-9:
        raise SafetyError(f"launch tolerance {now:g} m, less than the grid flight's {was:g} m")
    return exact


def _same_hps_one_level(site: Site, dep: Deployment, cfg, world, planning: Grid, home, k0: int, hover,
                        hover_alt) -> Deployment | None:
    """``dep`` moved onto the one-level grid when every HP hovers on layer ``k0``, stays reachable there
    and keeps the same service stations (so the same served GUs)."""
    cells = np.asarray(dep.cells)
    if not np.all(cells[:, 2] == k0):
        return None
    flat = cells.copy()
    flat[:, 2] = 0
    reach = _reachable(planning, home)
    if not np.all(reach.free[flat[:, 0], flat[:, 1], 0]):
        return None
    e, n, u = planning.centre(flat[:, 0], flat[:, 1], flat[:, 2])
    if not np.allclose(np.column_stack([e, n, u]), dep.hps_m, atol=1e-6):
        return None
    model = coverage_model(cfg, hover, hover_alt, station_fractions(world, reach, hover, cruise_band(cfg)),
                           ground=_users_ground(site))
    if dep.offsets_m is None or not np.allclose(model.offsets(dep.hps_m, flat), dep.offsets_m, equal_nan=True):
        return None
    flat.setflags(write=False)
    return dataclasses.replace(dep, cells=flat, model=model)


def make_plan(site: Site, cfg: PlanConfig, template: MissionTemplate, autopilot: str = "ardupilot",
              progress: Progress | None = None) -> SwarmPlan:
    """Plan the swarm's missions for ``site`` (the whole pipeline, pure)."""
    if cfg.site.alt_frame == "terrain" and site.terrain is None:
        raise ConfigError("site.alt_frame (--alt-frame) = 'terrain' needs a DEM (--dem FILE.tif): the altitudes "
                          "above the ground below each waypoint come from it")
    if cfg.site.alt_frame == "terrain" and autopilot == "px4":
        raise ConfigError("site.alt_frame (--alt-frame) = 'terrain' cannot be flown by PX4: its mission protocol "
                          "refuses MAV_FRAME_GLOBAL_TERRAIN_ALT items (MAV_MISSION_UNSUPPORTED_FRAME); use "
                          "--alt-frame relative, which keeps the band above the DEM as well")
    formation = build_formation(cfg.swarm, cfg.grid, a2a_range_m(cfg.radio))
    hover = hover_of(cfg, formation)
    limits = plan_limits(site, cfg, formation)
    # the head may fly anywhere on its grid (bbox + R), a tail its hover reach farther out
    world = build_grid(site, cfg.grid, extra_margin_m=formation_radius_m(formation) + hover_reach_m(hover)
                       + cfg.grid.cell_m, cover=limits[0], inside=limits[1])
    planning = _planning_grid(site, cfg, formation, limits)
    k0 = planning.layer_of(cfg.radio.altitude_m)
    hover_alt = float(planning.z_m[k0])
    coverage_model(cfg, hover, hover_alt)          # refuse a --radius beyond the link model first
    home = _home_cell(planning, k0)
    try:
        dep, split, (spots, sorties) = _deploy_and_fly(site, cfg, template, autopilot, formation, world, planning,
                                                       home, hover, hover_alt, progress)
    except LevelSafetyError as exc:
        if not exc.changes_level:
            raise SafetyError(str(exc)) from None
        # a head track that changes level can bring two stacked paths together: fly one level
        first = exc.deployment
        if site.terrain is None:
            planning = _planning_grid(site, cfg, formation, limits, single_alt_m=hover_alt)
            home = _home_cell(planning, 0)
            same = (_same_hps_one_level(site, first, cfg, world, planning, home, k0, hover, hover_alt)
                    if first is not None else None)
            dep, split, (spots, sorties) = _deploy_and_fly(site, cfg, template, autopilot, formation, world,
                                                           planning, home, hover, hover_alt, progress, dep=same)
        else:   # over terrain: the lowest level, from the hover layer up, over which the plan succeeds
            levels = [float(z) for z in planning.z_m if z >= hover_alt]
            lowest = unsafe = None     # the lowest level's reason, and the first level refused as unsafe
            for n, level in enumerate(levels):
                try:
                    planning = _planning_grid(site, cfg, formation, limits, single_alt_m=level)
                    home = _home_cell(planning, planning.layer_of(level))
                    dep, split, (spots, sorties) = _deploy_and_fly(site, cfg, template, autopilot, formation,
                                                                   world, planning, home, hover, level, progress)
                    hover_alt = level
                    break
                except (PlanningError, LevelSafetyError) as exc2:
                    why = f"at {level:g} m: {exc2}"
                    lowest = lowest or why
                    unsafe = unsafe or (why if isinstance(exc2, SafetyError) else None)
                    if n == len(levels) - 1:
                        kind = SafetyError if isinstance(exc2, SafetyError) or unsafe else type(exc2)
                        more = unsafe if unsafe not in (None, lowest) else (why if n else None)
                        raise kind(f"over the terrain no single cruise level from {levels[0]:g} to "
                                   f"{levels[-1]:g} m above home works; {lowest}"
                                   + (f"; {more}" if more else "")) from None
    notes = boundary_notes(site, [p for s in sorties for p in s.paths_m], limits[1])
    return SwarmPlan(site, cfg, template, autopilot, formation, world, planning, dep, dep.radius_m, hover_alt,
                     spots, sorties, split, limits[1], notes, hover)
