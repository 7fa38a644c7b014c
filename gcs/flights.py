"""The swarm's flights from the launch row: spots, every UAV's whole path, and the checks that refuse them.

One launch row serves every sortie (:func:`fly_sorties`); each sortie's paths are then checked on the
true obstacles (every segment, :func:`verify_flights`), for pairwise separation, C3 (eq. 8) at take-off
and landing, the flight boundary, the geofence and the endurance, and turned into missions kept in time
(:mod:`gcs.mission.timing`).  A straight RTL home replaces the planned return when the template asks for
it and every line home is clear.  :mod:`gcs.plan` wires this into the pipeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from shapely.geometry import Point

from .boundary import check_inside, plan_limits
from .config import PlanConfig
from .errors import ConfigError, EnduranceError, SafetyError
from .fence import Fence, build_fence, check_fence, exclusion_rings, with_fence
from .grid import Grid
from .launch import launch_tolerance_m
from .mission.timing import synchronise
from .mission.items import Mission
from .mission.templates import MissionTemplate
from .route import Route
from .site import Site
from .terrain import grounded, spot_ground_m, uav_mission
from .swarm import (Formation, best_launch_bearing_deg, check_separation, hover_tracks, launch_spots,
                    swarm_paths)
from .trajectory.flown import ExactClearance
from .trajectory.smooth import segments_clear

@dataclass(frozen=True)
class Sortie:
    """One closed flight of the whole swarm from the launch row: its HPs, route, flights and missions."""

    hps: tuple[int, ...]         # deployment indices of its HPs, in visiting order
    route: Route
    paths_m: tuple[np.ndarray, ...]   # whole flight of every UAV (spot → … → spot), head first
    separation_m: float          # least distance between any two UAVs' paths in this sortie
    missions: tuple[Mission, ...]
    return_note: str = ""        # how the way home was chosen when the template asks for RTL
    tracks_m: tuple[np.ndarray, ...] = ()  # every UAV's cruise track with its hover moves (head first)
    loiter_index: tuple[int, ...] = ()     # index in tracks_m of the loiter at each of its HPs
    fences: tuple[Fence, ...] = ()   # every UAV's geofence and rally point (gcs/fence.py)
    launch_tolerance_m: float = math.nan   # how far a vehicle may stand off its spot (gcs/launch.py)


def _spot_ok(site: Site, world: Grid, formation: Formation, tracks, clearance_m: float,
             band: tuple[float, float] | None = None) -> Callable[[np.ndarray], str | None]:
    """Launch spots must stand clear of every obstacle (by the clearance) and outside no-fly zones,
    and each UAV's level transit between its spot and its slot must be clear too; returns why not."""
    named = [(o.footprint, f"obstacle feature {o.index}") for o in site.obstacles] + \
            [(z.footprint, f"no-fly feature {z.index}") for z in site.nofly]
    tree = shapely.STRtree([g for g, _ in named]) if named else None
    exact = ExactClearance(site, world, clearance_m, band)

    def accept(spots: np.ndarray) -> str | None:
        pts = shapely.points(np.asarray(spots, dtype=float))
        if tree is not None:
            hit_u, hit_g = tree.query(pts, predicate="dwithin", distance=clearance_m)
            if len(hit_u):
                return (f"the launch spot of {formation.name(int(hit_u[0]))} stands within {clearance_m:g} m "
                        f"of {named[int(hit_g[0])][1]}")
        legs = []                          # every UAV's level transit out to its slot and back
        for u, ((e, n), t) in enumerate(zip(np.asarray(spots, dtype=float), tracks)):
            legs += [(u, (e, n, t[0, 2]), t[0], "out to its slot"), (u, t[-1], (e, n, t[-1, 2]), "back")]
        grid_ok = segments_clear(world, [p for _, p, _, _ in legs], [q for _, _, q, _ in legs], band_m=band)
        for (u, p, q, what), ok in zip(legs, grid_ok):
            if not (ok or exact.segment_is_clear(p, q)):
                return f"the transit of {formation.name(u)} {what} {_blocker(site, p, q, clearance_m)}"
        return None
    return accept


def cruise_band(cfg: PlanConfig) -> tuple[float, float]:
    """The altitude band every cruise level keeps (m): the world grid's layer centres may not reach its top
    (Δl 40 m over 120–180 m gives layers at 120 and 160), while a stacked UAV may cruise up to alt_max."""
    return cfg.grid.alt_min_m, cfg.grid.alt_max_m


def verify_flights(site: Site, world: Grid, formation: Formation, paths, clearance_m: float,
                   band: tuple[float, float] | None = None) -> None:
    """Refuse paths that leave the band, cut an obstacle's clearance or a no-fly zone (every segment).

    A segment passes when it is clear on the world grid's cells or, exactly, on the prisms
    (:class:`gcs.trajectory.flown.ExactClearance`: the routes flown on the exact geometry)."""
    shapes = [(o.footprint, f"obstacle feature {o.index}") for o in site.obstacles] + \
             [(z.footprint, f"no-fly feature {z.index}") for z in site.nofly]
    footprints = np.array([shape for shape, _ in shapes], dtype=object)
    exact = ExactClearance(site, world, clearance_m, band)
    for u, path in enumerate(paths):
        path = np.asarray(path, dtype=float)
        column = np.all(np.isclose(path[:-1, :2], path[1:, :2]), axis=1)     # np.allclose, row by row
        grid_ok = segments_clear(world, path[:-1], path[1:], band_m=band)
        for p, q, vertical, ok in zip(path[:-1], path[1:], column, grid_ok):
            if vertical:                           # climb or descent: a vertical column
                near = shapely.distance(Point(float(p[0]), float(p[1])), footprints) < clearance_m - 1e-6
                if near.any():
                    what = shapes[int(np.argmax(near))][1]
                    raise SafetyError(f"{formation.name(u)}: the climb/descent column at east {p[0]:.1f}, "
                                      f"north {p[1]:.1f} m is within {clearance_m:g} m of {what}; "
                                      "give swarm.launch_spots_m or swarm.launch_bearing_deg")
            elif not (ok or exact.segment_is_clear(p, q)):
                raise SafetyError(f"{formation.name(u)}: segment ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) → "
                                  f"({q[0]:.1f}, {q[1]:.1f}, {q[2]:.1f}) m {_blocker(site, p, q, clearance_m)}")


def flight_time_s(path: np.ndarray, template: MissionTemplate, n_hps: int) -> float:
    """Flight time (s) of a whole path at the template's cruise speed plus its dwell at every HP."""
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    return length / template.cruise_speed_m_s + template.dwell_s * n_hps


def check_endurance(formation: Formation, paths, template: MissionTemplate, n_hps: int) -> None:
    """Refuse missions longer than the template's usable endurance (endurance less the reserve)."""
    usable = template.usable_endurance_s
    if usable is None:
        return
    times = [flight_time_s(p, template, n_hps) for p in paths]
    u = int(np.argmax(times))
    if times[u] > usable:
        raise EnduranceError(f"{formation.name(u)}: the flight takes {times[u] / 60:.1f} min, more than the usable "
                          f"endurance {usable / 60:.1f} min (template {template.name}: {template.endurance_s:g} s "
                          f"less {100 * template.reserve_fraction:g} % reserve): use fewer HPs (a larger --radius "
                          "or a lower --threshold), a finer --cell, a shorter dwell, or a template with the "
                          "airframe's real endurance", times[u] - usable)


def _blocker(site: Site, p, q, clearance_m: float) -> str:
    """What a refused segment runs into: the nearest no-fly zone or obstacle standing high enough."""
    line = shapely.LineString([p[:2], q[:2]])
    low = min(p[2], q[2])
    near = [(float(shapely.distance(line, z.footprint)), f"no-fly zone feature {z.index}") for z in site.nofly]
    near += [(float(shapely.distance(line, o.footprint)), f"obstacle feature {o.index} ({o.height_m:g} m)")
             for o in site.obstacles if o.height_m + clearance_m > low]
    near = [(d, w) for d, w in near if d < clearance_m]
    if not near:
        return "leaves the grid, the flight boundary or the altitude band"
    d, what = min(near)
    return f"comes {d:.1f} m from {what}, inside the {clearance_m:g} m clearance"


class LevelSafetyError(SafetyError):
    """Launch row, C3 at launch or separation refused; ``changes_level``: a head track changed level."""

    changes_level = False
    deployment = None        # the HPs it happened with (reused on one level when they all fit there)


def _keep_in_time(formation: Formation, missions, template: MissionTemplate, autopilot: str):
    """The missions with the formation kept in time (gcs/mission/timing.py), refused beyond the endurance."""
    missions, timing = synchronise(missions, template, autopilot)
    usable = template.usable_endurance_s
    if usable is not None and max(timing.flight_s) > usable:
        u = int(np.argmax(timing.flight_s))
        raise EnduranceError(f"{formation.name(u)}: the flight takes {timing.flight_s[u] / 60:.1f} min once the "
                             f"formation is kept in time (synchronised start, equal legs), more than the usable "
                             f"endurance {usable / 60:.1f} min (template {template.name}): use fewer HPs or a "
                             "shorter dwell", timing.flight_s[u] - usable)
    return missions


def fly_sorties(site, cfg, template, autopilot, formation, world, groups, routes, dep):
    """One launch row for every sortie, then each sortie's flights checked and turned into missions."""
    try:
        return fly_sorties_on(site, cfg, template, autopilot, formation, world, groups, routes, dep)
    except LevelSafetyError as exc:
        exc.changes_level = any(np.ptp(r.polyline_m[:, 2]) > 0 for r in routes)
        raise


def fly_sorties_on(site, cfg, template, autopilot, formation, world, groups, routes, dep, spots=None):
    """:func:`fly_sorties` from the launch row ``spots`` when given (the exact-geometry flight), checked all
    the same: its separation first (the commonest refusal there, and the cheapest), then the spots."""
    hps = [tuple(g[v - 1] - 1 for v in r.order[1:]) for g, r in zip(groups, routes)]
    flown = [hover_tracks(r.polyline_m, r.hp_vertex, formation, dep.offsets_m[list(h)]) for r, h in zip(routes, hps)]
    whole = np.vstack([routes[0].polyline_m] + [r.polyline_m[1:] for r in routes[1:]])   # every tour starts and
    tracks = [np.vstack([f[0][u] for f in flown]) for u in range(formation.size)]      # ends at the home cube
    where = [f"sortie {k + 1} of {len(routes)}: " if len(routes) > 1 else "" for k in range(len(routes))]
    level = [None] * len(routes)
    if spots is not None:
        level = [_level_paths(site, formation, spots, r.polyline_m, f[0], w) for r, f, w in zip(routes, flown, where)]
        why = _spot_ok(site, world, formation, tracks, cfg.grid.clearance_m, cruise_band(cfg))(spots)
        if why:
            raise SafetyError(f"launch spots: {why}")
    else:
        accept = _spot_ok(site, world, formation, tracks, cfg.grid.clearance_m, cruise_band(cfg))
        try:
            spots = _launch_row(cfg, formation, whole, accept, tracks)
        except SafetyError as exc:
            raise LevelSafetyError(str(exc)) from None
    fence = plan_limits(site, cfg, formation)[1]
    sorties = []
    exclusions = exclusion_rings(site)
    for k, (group, route, (tracks, loiter)) in enumerate(zip(groups, routes, flown)):
        paths, sep = level[k] or _level_paths(site, formation, spots, route.polyline_m, tracks, where[k])
        try:
            rtl, rtl_note = False, ""
            if template.return_mode == "rtl" and site.terrain is None:
                rtl, rtl_note, rtl_paths = _rtl_return(world, formation, template, tracks, loiter, spots,
                                                       cruise_band(cfg))
                if rtl:
                    paths, sep = rtl_paths, check_separation(rtl_paths, formation)
            verify_flights(site, world, formation, paths, cfg.grid.clearance_m, cruise_band(cfg))
            if cfg.site.alt_frame == "terrain":   # flown following the ground: rechecked as flown
                from .terrain_follow import check_terrain_flights   # only then (issue 10 start-up)

                sep = check_terrain_flights(site, cfg, formation, spots, tracks)
            check_inside(paths, fence, [formation.name(u) for u in range(formation.size)], cfg.site.boundary)
            check_endurance(formation, paths, template, len(group))
            fences = tuple(build_fence(p, spots[u], float(tracks[u][0, 2]), exclusions, cfg.fence, cfg.grid)
                           for u, p in enumerate(paths))
            for u, (p, geofence) in enumerate(zip(paths, fences)):
                check_fence(p, geofence, formation.name(u))
            timed = _keep_in_time(formation, tuple(
                uav_mission(site, cfg, spots[u], g, t, loiter, template, autopilot, formation.name(u), rtl,
                            rtl_from=max(loiter) + 1 if loiter else None)
                for u, (t, g) in enumerate(zip(tracks, spot_ground_m(site, spots)))), template, autopilot)
            missions = tuple(with_fence(mission, fences[u], site.frame) for u, mission in enumerate(timed))
            tolerance = launch_tolerance_m(site, formation, paths, cfg.grid.clearance_m, cfg.fence.margin_m)
        except EnduranceError as exc:
            err = EnduranceError(where[k] + str(exc), exc.excess_s)
            err.sortie = k
            raise err from None
        except SafetyError as exc:
            raise SafetyError(where[k] + str(exc)) from None
        sorties.append(Sortie(hps[k], route, tuple(paths), sep, missions, rtl_note, tuple(tracks), tuple(loiter),
                              fences, tolerance))
    return spots, tuple(sorties)


def _level_paths(site, formation, spots, track, tracks, where: str):
    """One sortie's whole flights from ``spots`` with C3 at launch and the separation checked: (paths, separation)."""
    try:
        _check_a2a_at_launch(formation, spots, track)
        paths = grounded(swarm_paths(track, formation, spots, tracks=tracks), spot_ground_m(site, spots))
        return paths, check_separation(paths, formation)
    except SafetyError as exc:
        raise LevelSafetyError(where + str(exc)) from None


def _rtl_return(world: Grid, formation: Formation, template: MissionTemplate, tracks,
                hp_vertex, spots: np.ndarray, band: tuple[float, float] | None = None) -> tuple[bool, str, list[np.ndarray]]:
    """Whether every UAV may end with RTL: a straight line home at its own level, clear of everything.

    ArduCopter's RTL returns at the current altitude when it is above RTL_ALT, so each UAV keeps
    its own cruise level on the way home provided RTL_ALT is at most the lowest level.
    """
    levels = tracks[0][:, 2].min() + formation.offsets_m[:, 2]
    if template.rtl_alt_m is not None and template.rtl_alt_m > levels.min() + 1e-6:
        raise SafetyError(f"template {template.name}: rtl_alt_m = {template.rtl_alt_m:g} m is above the lowest "
                          f"cruise level ({levels.min():g} m): RTL would climb the UAVs to one common altitude "
                          "and break their separation; lower rtl_alt_m or use return_mode = 'planned'")
    # after the last HP's loiter each UAV is back in its cruise slot (one vertex on)
    last = max(hp_vertex) + 1 if hp_vertex else len(tracks[0]) - 1
    paths = []
    spots = np.asarray(spots, dtype=float)
    home = [(e, n, t[last][2]) for t, (e, n) in zip(tracks, spots)]
    clear = segments_clear(world, [t[last] for t in tracks], home, band_m=band)
    for t, (e, n), ok in zip(tracks, spots, clear):
        end = t[last]
        if not ok:
            return False, (f"RTL not used: the straight line home of {formation.name(len(paths))} is blocked; "
                           "flying the planned return instead"), []
        pts = np.vstack([[e, n, 0.0], [e, n, t[0, 2]], t[:last + 1], [e, n, end[2]], [e, n, 0.0]])
        keep = np.r_[True, np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)]
        paths.append(pts[keep])
    return True, "RTL after the last HP: every straight line home is clear at the UAV's own level", paths


def _launch_row(cfg, formation, track, accept, tracks=None) -> np.ndarray:
    if cfg.swarm.launch_spots_m is None and cfg.swarm.launch_bearing_deg is None:
        bearing = best_launch_bearing_deg(formation, cfg.swarm, track, accept=accept, tracks=tracks)
    else:
        bearing = None
    spots = launch_spots(formation, cfg.swarm, bearing_deg=bearing, head_track=track)
    why = accept(spots)
    if why:
        raise SafetyError(f"launch spots: {why}; give other swarm.launch_spots_m or swarm.launch_bearing_deg")
    return spots


def _check_a2a_at_launch(formation: Formation, spots: np.ndarray, track: np.ndarray) -> None:
    """C3 (eq. 8) must hold at every nav point, take-off and landing included, not only in the slot."""
    limit = formation.a2a_range_m - formation.a2a_margin_m
    up = formation.offsets_m[:, 2]
    for end in (track[0, 2], track[-1, 2]):
        head = np.array([*spots[0], end])
        for u in range(1, formation.size):
            d = float(np.linalg.norm(np.array([*spots[u], end + up[u]]) - head))
            if d > limit + 1e-6:
                raise ConfigError(f"{formation.name(u)}: its launch spot is {d:.1f} m from the head's at the top "
                                  f"of the climb, beyond the A2A range r_ij = {formation.a2a_range_m:.1f} m minus "
                                  f"margin {formation.a2a_margin_m:g} m (C3): lower swarm.launch_spacing_m or give "
                                  "swarm.launch_spots_m")
