"""The swarm: one head (H-UAV) and K tails (T-UAVs) in the paper's star topology.

Every tail talks only to the head, so each must stay within the A2A range
r_ij of the head (constraint C3, eq. (7)-(8)), here minus a safety margin.
Each vehicle flies its own mission: the head's cruise track shifted by the
vehicle's offset (east, north, up).  Real vehicles drift apart in time, so
the *paths* (not only simultaneous positions) of any two UAVs must stay at
least ``min_separation_m`` apart.  A shifted copy of a turning path crosses the
original, so the offsets are stacked: every UAV cruises on its own level,
levels at least the separation plus ``level_margin_m`` apart (head on top, tail
k at −k·step) inside the altitude band: a step of exactly the separation would
leave nothing for two real vehicles' altitude-hold errors.

Why the whole flight then keeps the separation (``check_separation`` proves it
exactly for a given route).  UAV i flies: a vertical column at its launch spot
L_i from the ground to its cruise level a_i, horizontal flight at a_i (transit
to its slot, the shifted cruise track, transit back), the column down.

* horizontal parts of i and j: |a_i − a_j| ≥ step ≥ s, whatever the timing;
* two columns: the launch spots are ≥ launch_spacing_m ≥ s apart;
* the column of j and the horizontal part of i: if a_j < a_i the column tops
  out ≥ s below a_i.  Only columns of *higher* UAVs reach level a_i.  The row
  therefore lists the UAVs by rising level: the lowest nearest home (at
  d0 ≥ formation radius + launch_spacing_m), the highest farthest.  A UAV's
  transit runs from its spot back towards its slot near home, so along the row
  it never goes beyond its own spot, which lies ≥ Δ ≥ s before the spot of
  every higher UAV.  What is left is that the cruise tracks keep clear of the
  row: :func:`best_launch_bearing_deg` points the row away from the route.
  The exact flight (:func:`gcs.route.exact_flight`) may lay the row from the head's
  spot instead (:func:`row_from_head`), lower UAVs farther, along the tour's
  departure and return: the same argument holds there with the transits running
  away from the higher spots, which its screen and checks verify.

Positions are local-frame metres (east, north, up) with home at the origin and
the ground at up = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .config import GridConfig, SwarmConfig
from .errors import ConfigError, SafetyError
from .separation import PathSeparation, as_path, closest_points, min_path_separation_m, segment_ends  # noqa: F401

_TOL_M = 1e-6


@dataclass(frozen=True)
class Formation:
    """Slots of the swarm relative to the head; row 0 is the head."""

    offsets_m: np.ndarray          # (K+1, 3) east, north, up from the head (m); row 0 = (0, 0, 0)
    sysids: tuple[int, ...]        # MAVLink system ids, head first
    roles: tuple[str, ...]         # "head", then "tail" × K
    shape: str                     # ring, line, vee or custom
    min_separation_m: float
    a2a_range_m: float             # r_ij of eq. (8)
    a2a_margin_m: float
    level_margin_m: float = 0.0    # cruise levels stand at least min_separation_m + this apart

    @property
    def size(self) -> int:
        """Number of UAVs, K + 1."""
        return len(self.sysids)

    def name(self, i: int) -> str:
        """``uav<sysid> (role)`` of UAV index i, for messages."""
        return f"uav{self.sysids[i]} ({self.roles[i]})"


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _horizontal_offsets(shape: str, k: int, spacing_m: float) -> np.ndarray:
    """(K, 2) east/north slot offsets of the tails for a named shape."""
    idx = np.arange(1, k + 1)
    if shape == "ring":          # evenly on a circle, tail 1 due north, clockwise
        ang = 2.0 * np.pi * (idx - 1) / max(k, 1)
        return np.column_stack([spacing_m * np.sin(ang), spacing_m * np.cos(ang)])
    rank = np.ceil(idx / 2.0)
    side = np.where(idx % 2 == 1, 1.0, -1.0)   # alternately east / west of the head
    if shape == "line":          # abreast on an east-west line through the head
        return np.column_stack([side * rank * spacing_m, np.zeros(k)])
    # vee: two arms at 45° behind (south of) the head, spacing_m between neighbours on an arm
    h = spacing_m * math.sqrt(0.5)
    return np.column_stack([side * rank * h, -rank * h])


def level_step_m(c: SwarmConfig) -> float:
    """Vertical step (m) between stacked cruise levels: ``level_step_m``, else min separation + level margin.

    A step of exactly the separation leaves nothing for the altitude-hold error of real vehicles,
    so an explicit ``level_step_m`` below ``min_separation_m + level_margin_m`` is refused.
    """
    need = c.min_separation_m + c.level_margin_m
    if c.level_step_m is None:
        return need
    if c.level_step_m < need - _TOL_M:
        raise ConfigError(f"swarm.level_step_m = {c.level_step_m:g} m is less than swarm.min_separation_m + "
                          f"level_margin_m = {c.min_separation_m:g} + {c.level_margin_m:g} m: raise it or lower "
                          "the margin")
    return float(c.level_step_m)


def build_formation(swarm_cfg: SwarmConfig, grid_cfg: GridConfig, a2a_range_m: float) -> Formation:
    """Slot offsets of the head and K tails, validated against C3 (eq. 7-8), separation and the band.

    Named shapes stack the levels (head at up 0, tail k at −k·step, step =
    :func:`level_step_m`); ``custom`` takes ``offsets_m``.
    Refuses with :class:`ConfigError` naming the numbers that break: a tail
    beyond r_ij − margin (3D distance), two slots closer than the separation,
    two cruise levels closer than the separation, or levels spanning more
    than the band [alt_min_m, alt_max_m].
    """
    c = swarm_cfg
    k = c.tails
    sep = c.min_separation_m
    if c.sysid_base + k > 255:
        raise ConfigError(f"swarm.sysid_base = {c.sysid_base} with {k} tails needs system ids up to "
                          f"{c.sysid_base + k}, above MAVLink's 255: lower swarm.sysid_base or swarm.tails")
    if c.shape == "custom":
        if c.offsets_m is None:
            raise ConfigError("swarm.shape = 'custom' needs swarm.offsets_m: one [east, north, up] per tail")
        if len(c.offsets_m) != k:
            raise ConfigError(f"swarm.offsets_m has {len(c.offsets_m)} entries but swarm.tails = {k}: "
                              "give one [east, north, up] per tail and set tails to match")
        tails = np.array(c.offsets_m, dtype=float).reshape(k, 3)
    else:
        if c.offsets_m is not None:
            raise ConfigError(f"swarm.offsets_m is only used with swarm.shape = 'custom' "
                              f"(shape is '{c.shape}'): remove it or set shape = 'custom'")
        step = level_step_m(c)
        ups = -step * np.arange(1, k + 1)
        tails = np.column_stack([_horizontal_offsets(c.shape, k, c.spacing_m), ups])
    offsets = np.vstack([np.zeros((1, 3)), tails])
    offsets = np.where(np.abs(offsets) < 1e-9, 0.0, offsets) + 0.0   # no -0.0 / 1e-15 noise in outputs
    sysids = tuple(range(c.sysid_base, c.sysid_base + k + 1))
    f = Formation(_frozen(offsets), sysids, ("head",) + ("tail",) * k, c.shape, sep,
                  float(a2a_range_m), c.a2a_margin_m, c.level_margin_m)
    _check_formation(f, grid_cfg)
    return f


def _check_formation(f: Formation, grid_cfg: GridConfig) -> None:
    """C3, slot separation, distinct levels and band fit; raises ConfigError with the numbers."""
    off, sep = f.offsets_m, f.min_separation_m
    limit = f.a2a_range_m - f.a2a_margin_m
    dist = np.linalg.norm(off, axis=1)
    for i in np.flatnonzero(dist > limit + _TOL_M):
        raise ConfigError(f"tail sysid {f.sysids[i]} is {dist[i]:.1f} m from the head, beyond the A2A range "
                          f"r_ij = {f.a2a_range_m:.1f} m minus margin {f.a2a_margin_m:g} m "
                          f"(constraint C3, eq. 8): reduce swarm.spacing_m, swarm.tails or swarm.a2a_margin_m")
    if f.size > 1:
        d = np.linalg.norm(off[:, None, :] - off[None, :, :], axis=2)
        d[np.tril_indices(f.size)] = np.inf
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < sep - _TOL_M:
            raise ConfigError(f"slots of sysid {f.sysids[i]} and {f.sysids[j]} are {d[i, j]:.1f} m apart, "
                              f"less than swarm.min_separation_m = {sep:g} m: spread the formation")
        up = off[:, 2]
        dz = np.abs(up[:, None] - up[None, :])
        dz[np.tril_indices(f.size)] = np.inf
        i, j = np.unravel_index(np.argmin(dz), dz.shape)
        if dz[i, j] < sep + f.level_margin_m - _TOL_M:
            raise ConfigError(f"sysid {f.sysids[i]} and {f.sysids[j]} cruise {dz[i, j]:.1f} m apart vertically "
                              f"(up {up[i]:g} m and {up[j]:g} m), less than swarm.min_separation_m + level_margin_m "
                              f"= {sep:g} + {f.level_margin_m:g} m: shifted copies of a turning route cross, so "
                              "every UAV needs its own level, with room for altitude-hold errors")
    span = float(off[:, 2].max() - off[:, 2].min())
    band = grid_cfg.alt_max_m - grid_cfg.alt_min_m
    if span > band + _TOL_M:
        raise ConfigError(f"{f.size} cruise levels of the swarm span {span:g} m, more than the band "
                          f"grid.alt_min_m..alt_max_m = {grid_cfg.alt_min_m:g}..{grid_cfg.alt_max_m:g} m "
                          f"({band:g} m): lower swarm.tails or swarm.min_separation_m, or widen the band")


def formation_radius_m(formation: Formation) -> float:
    """Largest horizontal slot offset from the head (m): the planner dilates obstacles by it."""
    return float(np.max(np.hypot(formation.offsets_m[:, 0], formation.offsets_m[:, 1])))


def head_alt_range_m(formation: Formation, grid_cfg: GridConfig) -> tuple[float, float]:
    """Head cruise altitudes (m) that keep every UAV's level inside [alt_min_m, alt_max_m]."""
    up = formation.offsets_m[:, 2]
    return grid_cfg.alt_min_m - float(up.min()), grid_cfg.alt_max_m - float(up.max())


def coverage_altitude_m(formation: Formation, base_alt_m: float) -> float:
    """Altitude (m) of the highest UAV when the head flies at ``base_alt_m``.

    The A2G range shrinks with altitude (eq. 9-13), so the highest UAV has the
    smallest coverage radius: coverage is computed there, conservatively.
    """
    return float(base_alt_m + formation.offsets_m[:, 2].max())


def tracks_for(head_track: np.ndarray, formation: Formation) -> list[np.ndarray]:
    """Cruise track (T, 3) of every UAV, head first: the head's track shifted by each slot offset."""
    head = as_path(head_track, "head track")
    return [_frozen(head + o) for o in formation.offsets_m]


def hover_tracks(head_track: np.ndarray, hp_vertex: Sequence[int], formation: Formation,
                 hover_offsets_m: np.ndarray) -> tuple[list[np.ndarray], tuple[int, ...]]:
    """Every UAV's track with its hover moves, and the index of each HP loiter in it (same for all).

    At HP h (head track vertex ``hp_vertex[h]``) UAV u flies its cruise slot, then its service
    station ``head + hover_offsets_m[h, u]`` (where it loiters), then its cruise slot again:
    level moves at its own cruise level (gcs/footprint.py).  The head's station is the HP.
    """
    head = as_path(head_track, "head track")
    off = np.asarray(hover_offsets_m, dtype=float).reshape(len(hp_vertex), formation.size, 3)
    order = np.argsort(np.asarray(hp_vertex), kind="stable")
    tracks = []
    for u, slot in enumerate(formation.offsets_m):
        base = head + slot
        pts, at = [], 0
        for h in order:
            v = int(hp_vertex[h])
            pts.append(base[at:v + 1])
            pts.append((head[v] + off[h, u])[None, :])
            pts.append(base[v:v + 1])
            at = v + 1
        pts.append(base[at:])
        tracks.append(_frozen(np.vstack(pts)))
    loiter = [0] * len(hp_vertex)
    for rank, h in enumerate(order):
        loiter[h] = int(hp_vertex[h]) + 1 + 2 * rank
    return tracks, tuple(loiter)


def _row(formation: Formation, swarm_cfg: SwarmConfig, bearing_deg: float) -> np.ndarray:
    """(K+1, 2) launch row along ``bearing_deg``: lowest level nearest home, highest farthest."""
    spacing = swarm_cfg.launch_spacing_m
    if spacing < formation.min_separation_m - _TOL_M:
        raise ConfigError(f"swarm.launch_spacing_m = {spacing:g} m is less than swarm.min_separation_m = "
                          f"{formation.min_separation_m:g} m: the climb columns would be too close")
    d0 = swarm_cfg.launch_distance_m
    if d0 is None:
        d0 = formation_radius_m(formation) + spacing
    rank = np.argsort(np.argsort(formation.offsets_m[:, 2], kind="stable"), kind="stable")
    b = math.radians(bearing_deg)
    u = np.array([math.sin(b), math.cos(b)])
    return (d0 + rank * spacing)[:, None] * u[None, :]


def row_from_head(formation: Formation, swarm_cfg: SwarmConfig, head_m, toward) -> np.ndarray:
    """(K+1, 2) launch row from the head's spot ``head_m`` along ``toward`` (east, north): the head there and
    every lower level one ``launch_spacing_m`` farther, the lowest farthest (the row of the exact flight,
    :func:`gcs.route.exact_flight`, laid along the tour's departure and return: a lower UAV's transit
    then runs away from every higher UAV's spot)."""
    w = np.asarray(toward, dtype=float)
    w = w / np.linalg.norm(w)
    rank = np.argsort(np.argsort(formation.offsets_m[:, 2], kind="stable"), kind="stable")
    far = (formation.size - 1 - rank) * swarm_cfg.launch_spacing_m
    return _frozen(np.asarray(head_m, dtype=float)[None, :] + far[:, None] * w[None, :])


def launch_spots(formation: Formation, swarm_cfg: SwarmConfig, *, bearing_deg: float | None = None,
                 head_track: np.ndarray | None = None) -> np.ndarray:
    """(K+1, 2) east/north launch spots (m from home), head first.

    ``swarm_cfg.launch_spots_m`` when given (checked ≥ min separation apart);
    otherwise a row at ``launch_spacing_m`` along ``bearing_deg``, else
    ``swarm_cfg.launch_bearing_deg``, else the bearing chosen away from
    ``head_track`` (:func:`best_launch_bearing_deg`), else due south (180°).
    The row is ordered by cruise level, lowest nearest home (module docstring).
    """
    if swarm_cfg.launch_spots_m is not None:
        spots = np.array(swarm_cfg.launch_spots_m, dtype=float).reshape(-1, 2)
        if len(spots) != formation.size:
            raise ConfigError(f"swarm.launch_spots_m has {len(spots)} entries for {formation.size} UAVs: "
                              "give one [east, north] per UAV, head first")
        d = np.linalg.norm(spots[:, None] - spots[None, :], axis=2)
        d[np.tril_indices(len(spots))] = np.inf
        i, j = np.unravel_index(np.argmin(d), d.shape) if len(spots) > 1 else (0, 0)
        if len(spots) > 1 and d[i, j] < formation.min_separation_m - _TOL_M:
            raise ConfigError(f"swarm.launch_spots_m: spots of sysid {formation.sysids[i]} and "
                              f"{formation.sysids[j]} are {d[i, j]:.1f} m apart, less than "
                              f"swarm.min_separation_m = {formation.min_separation_m:g} m")
        return _frozen(spots)
    if bearing_deg is None:
        bearing_deg = swarm_cfg.launch_bearing_deg
    if bearing_deg is None:
        bearing_deg = (180.0 if head_track is None
                       else best_launch_bearing_deg(formation, swarm_cfg, head_track))
    return _frozen(_row(formation, swarm_cfg, bearing_deg))


def best_launch_bearing_deg(formation: Formation, swarm_cfg: SwarmConfig, head_track: np.ndarray,
                            candidates_deg: Sequence[float] = tuple(range(180, 540, 15)),
                            accept: Callable[[np.ndarray], str | None] | None = None,
                            tracks: Sequence[np.ndarray] | None = None) -> float:
    """Row bearing (deg from north) whose climb columns keep farthest from the lower UAVs' tracks.

    Score of a bearing: the least 3D distance between the column of any UAV
    and the cruise track of any UAV on a lower level (the only pairs the row
    order does not settle by itself); the first best candidate wins.
    ``accept(spots)`` may veto rows (e.g. spots inside a building): it returns why, or None to accept;
    when every bearing is vetoed the error names the commonest reasons.
    ``tracks``: each UAV's own track (e.g. with its hover moves, :func:`hover_tracks`); default the
    shifted head track.
    """
    tracks = tracks_for(head_track, formation) if tracks is None else list(tracks)
    bearings = [float(b) % 360.0 for b in candidates_deg]
    rows = [_row(formation, swarm_cfg, b) for b in bearings]
    scores = _column_scores(formation, rows, tracks)
    best, best_score = None, -np.inf
    refusals: dict[str, list[float]] = {}
    for b, spots, score in zip(bearings, rows, scores):
        if not score > best_score + _TOL_M:     # cannot become the best, refused or not: accept is not asked
            continue
        why = accept(spots) if accept is not None else None
        if why:
            refusals.setdefault(why, []).append(b)
            continue
        best, best_score = b, score
    if best is None:
        common = sorted(refusals.items(), key=lambda kv: (-len(kv[1]), kv[1][0]))[:3]
        causes = "; ".join(f"{len(bs)} bearing{'s' if len(bs) > 1 else ''} (e.g. {bs[0]:g}°): {why}"
                           for why, bs in common)
        raise SafetyError(f"launch row: every candidate bearing was refused — {causes}: "
                          "give swarm.launch_spots_m or swarm.launch_bearing_deg")
    return best


def _column_scores(formation: Formation, rows: Sequence[np.ndarray], tracks: Sequence[np.ndarray]) -> np.ndarray:
    """Score of every launch row (:func:`best_launch_bearing_deg`): the least 3D distance between the
    climb column of any UAV and the track of any UAV on a lower level (inf without such pairs)."""
    up = formation.offsets_m[:, 2]
    pairs = [(i, j) for i in range(formation.size) for j in range(formation.size) if up[j] > up[i]]
    spots = np.asarray(rows, dtype=float).reshape(len(rows), formation.size, 2)
    parts = []
    for i, j in pairs:
        p, q = segment_ends(as_path(tracks[i], f"path {i}"))
        top = float(tracks[j][:, 2].max())
        n, b = len(p), len(rows)
        foot = np.column_stack([spots[:, j], np.zeros(b)])
        head = np.column_stack([spots[:, j], np.full(b, top)])
        parts.append((np.tile(p, (b, 1)), np.tile(q, (b, 1)), np.repeat(foot, n, axis=0), np.repeat(head, n, axis=0),
                      np.repeat(np.arange(b), n)))
    scores = np.full(len(rows), np.inf)
    if parts:
        p1, q1, p2, q2, row = (np.concatenate(x) for x in zip(*parts))
        np.minimum.at(scores, row, closest_points(p1, q1, p2, q2)[0])
    return scores


def swarm_paths(head_track: np.ndarray, formation: Formation, spots: np.ndarray,
                ground_alt_m: float = 0.0, tracks: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
    """Whole flight of every UAV as a (N_i, 3) polyline, head first.

    Launch spot on the ground → vertical climb to the first point's level →
    level transit to the slot → cruise track (head's shifted by the offset) →
    level transit back above the spot → vertical descent.  Repeated points are
    dropped.  ``tracks`` as in :func:`best_launch_bearing_deg`.
    """
    out = []
    tracks = tracks_for(head_track, formation) if tracks is None else tracks
    for track, (e, n) in zip(tracks, np.asarray(spots, dtype=float)):
        pts = np.vstack([[e, n, ground_alt_m], [e, n, track[0, 2]], track,
                         [e, n, track[-1, 2]], [e, n, ground_alt_m]])
        keep = np.r_[True, np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)]
        out.append(_frozen(pts[keep]))
    return out


def check_separation(paths: Sequence[np.ndarray], formation: Formation) -> float:
    """Least distance (m) between the whole-flight paths of any two UAVs; SafetyError if < min separation."""
    sep = min_path_separation_m(paths)
    if sep.distance_m < formation.min_separation_m - _TOL_M:
        (e1, n1, u1), (e2, n2, u2) = sep.where
        raise SafetyError(
            f"{formation.name(sep.i)} and {formation.name(sep.j)} paths come {sep.distance_m:.1f} m apart, "
            f"less than swarm.min_separation_m = {formation.min_separation_m:g} m, at "
            f"(east {e1:.1f}, north {n1:.1f}, up {u1:.1f}) / (east {e2:.1f}, north {n2:.1f}, up {u2:.1f}) m: "
            "point the launch row away from the route (swarm.launch_bearing_deg), keep the head's cruise "
            "level constant, or raise swarm.level_step_m")
    return sep.distance_m
