"""The flown route on the exact geometry: the grid route's HPs, flown any-angle from the launch spot.

The grid planning (Algorithm 2) decides the HPs and learns every leg on cubes; its route is
conservative (20 m cubes, footprints grown by R + Δl√2/2, smoothing on cells).  The flown
route is then improved on the true geometry at the swarm's cruise level z:

* the footprints that stand within the clearance of the *lowest* UAV's level (z + the lowest
  slot's offset) and every no-fly zone, grown by R + clearance (R = formation radius) so that
  every UAV, wherever it sits in the formation, keeps the clearance
  (:func:`gcs.trajectory.anyangle.exact_clearance_zones`);
* exact shortest planar paths between the head's launch spot and the HPs around them
  (tangent visibility graph), and the HP order that minimises the closed tour on those
  distances (Held-Karp, :func:`gcs.trajectory.tour.order_hps`).

:class:`ExactClearance` is the exact clearance test of a segment against the prisms,
the check of every improved segment (with separation, by ``gcs.plan``).
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..errors import UnreachableError
from ..grid import Grid
from .anyangle import VisibilityGraph, exact_clearance_zones, paths_from, shortest_paths, visibility_graph
from .tour import order_hps


@dataclass(frozen=True)
class FlownTour:
    """A closed tour at one level: launch point → HPs (``order``: deployment indices) → launch point."""

    order: tuple[int, ...]
    track_m: np.ndarray          # (P, 3) from above the launch point back to it, at altitude z
    hp_vertex: tuple[int, ...]   # index in track_m of each HP, in visiting order
    length_m: float


def cruise_zones(site, z_low_m: float, grow_m: float, clearance_m: float) -> VisibilityGraph:
    """Visibility graph around every footprint within the clearance of level ``z_low_m`` and every
    no-fly zone, grown by ``grow_m`` + ``clearance_m``."""
    shapes = [o.footprint for o in site.obstacles if o.height_m + clearance_m > z_low_m] + \
        [z.footprint for z in site.nofly]
    return visibility_graph(exact_clearance_zones(shapes, grow_m + clearance_m))


def _tour_paths(vg: VisibilityGraph, nodes: np.ndarray) -> tuple[np.ndarray, dict]:
    """:func:`shortest_paths` of ``nodes`` (the launch point, then the HPs), with the HP-to-HP part
    computed once per visibility graph and HP set (the exact tour is tried from many launch spots) and
    the launch point's paths by one Dijkstra from it; a path back to the launch is its path out, reversed."""
    key = ("hp-paths", nodes[1:].tobytes())
    if key not in vg.memo:
        vg.memo[key] = shortest_paths(vg, nodes[1:])
    d_hh, p_hh = vg.memo[key]
    d_out, p_out = paths_from(vg, nodes[0], nodes[1:])
    m = len(nodes)
    dist = np.zeros((m, m))
    dist[1:, 1:], dist[0, 1:], dist[1:, 0] = d_hh, d_out, d_out
    paths = {(a + 1, b + 1): path for (a, b), path in p_hh.items()}
    for k, path in enumerate(p_out, start=1):
        paths[(0, k)], paths[(k, 0)] = path, path[::-1]
    return dist, paths


def flown_tour(vg: VisibilityGraph, launch_m, hps_m, z_m: float) -> FlownTour:
    """The shortest closed tour from ``launch_m`` (east, north) through ``hps_m`` ((N, 2)) around the zones."""
    hps = np.ascontiguousarray(np.asarray(hps_m, dtype=float)[:, :2])
    nodes = np.vstack([np.asarray(launch_m, dtype=float).reshape(1, 2), hps])
    dist, paths = _tour_paths(vg, nodes)
    tour = order_hps(dist, closed=True)
    order = [int(v) for v in tour.order]
    pts, hp_vertex = [nodes[:1]], []
    for a, b in zip(order, order[1:] + [0]):
        pts.append(paths[(a, b)][1:])
        if b != 0:
            hp_vertex.append(sum(len(p) for p in pts) - 1)
    xy = np.vstack(pts)
    track = np.column_stack([xy, np.full(len(xy), float(z_m))])
    track.flags.writeable = False
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())
    return FlownTour(tuple(v - 1 for v in order[1:]), track, tuple(hp_vertex), length)


class ExactClearance:
    """Exact clearance test of segments against the site's prisms (footprint × height) and no-fly zones."""

    def __init__(self, site, world: Grid, clearance_m: float, band_m: tuple[float, float] | None = None):
        self.terrain = getattr(site, "terrain", None)   # the ground: the band above it and its clearance
        self.band_m = band_m if band_m is not None else (float(clearance_m), np.inf)
        self.shapes = [o.footprint for o in site.obstacles] + [z.footprint for z in site.nofly]
        self.tops = np.array([o.height_m for o in site.obstacles] + [np.inf] * len(site.nofly), dtype=float)
        self.tree = shapely.STRtree(self.shapes) if self.shapes else None
        self.world, self.clearance_m = world, float(clearance_m)

    def segment_is_clear(self, p, q) -> bool:
        """Segment p → q stays in the world grid's band and box and keeps the clearance horizontally
        from every footprint standing within the clearance of its lowest point and every no-fly zone;
        over terrain, it also keeps ``band_m`` above the ground below it and the clearance from the
        ground around it (:meth:`gcs.terrain.Terrain.keeps_band`)."""
        w = self.world
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        if min(p[2], q[2]) < float(w.z_m[0]) - 1e-6 or max(p[2], q[2]) > float(w.z_m[-1]) + 1e-6:
            return False
        x1, y1 = w.x0 + w.shape[0] * w.cell_m, w.y0 + w.shape[1] * w.cell_m
        if not all(w.x0 <= e <= x1 and w.y0 <= n <= y1 for e, n in (p[:2], q[:2])):
            return False
        if self.terrain is not None and not self.terrain.keeps_band(p, q, *self.band_m, self.clearance_m):
            return False
        if self.tree is None:
            return True
        line = shapely.LineString([p[:2], q[:2]]) if not np.allclose(p[:2], q[:2]) else shapely.Point(p[:2])
        near = self.tree.query(line, predicate="dwithin", distance=self.clearance_m)
        low = min(p[2], q[2])
        near = [k for k in near if self.tops[k] + self.clearance_m > low]
        if not near:
            return True
        d = shapely.distance(line, np.array([self.shapes[k] for k in near], dtype=object))
        return bool(np.all(d >= self.clearance_m - 1e-6))


def cut_tour(tour: FlownTour, launch_m, start_m: float, end_m: float):
    """The cruise track of ``tour`` without its first ``start_m`` and last ``end_m`` metres (joined by
    the transits from and to the launch spot, which then run along the tour's first and last
    segments): (track, hp_vertex), or None when a cut would pass an HP or a segment's end."""
    return TourCuts(tour).cut(start_m, end_m)


def tour_cuts(tour: FlownTour, starts_m, ends_m) -> dict:
    """Every cut of :func:`cut_tour` for the starts × ends, sharing the tour's arc lengths:
    {(index in starts, index in ends): (track, hp_vertex)} for those that are not None."""
    cuts, out = TourCuts(tour), {}
    for i, start in enumerate(starts_m):
        for j, end in enumerate(ends_m):
            cut = cuts.cut(start, end)
            if cut is not None:
                out[i, j] = cut
    return out


class TourCuts:
    """The cuts of :func:`cut_tour` of one tour, sharing its arc lengths."""

    def __init__(self, tour: FlownTour):
        self.xy = np.asarray(tour.track_m[:, :2])
        self.z = float(tour.track_m[0, 2])
        seg = np.linalg.norm(np.diff(self.xy, axis=0), axis=1)
        self.s = np.r_[0.0, np.cumsum(seg)]
        self.short = np.r_[0, np.cumsum(seg <= 2e-6)]      # segments too short to be kept without a look
        self.hps = sorted(set(tour.hp_vertex))
        hp_s = self.s[list(tour.hp_vertex)]
        self.hp_range = (hp_s.min(), hp_s.max()) if len(hp_s) else None
        self.arc = self.s.tolist()

    def span(self, start_m: float, end_m: float) -> tuple[float, float] | None:
        """Where along the tour the cut starts and ends (m), or None when :func:`cut_tour` gives None."""
        s = self.s
        a, b = float(start_m), float(s[-1] - end_m)
        if self.hp_range is not None and (a > self.hp_range[0] - 1.0 or b < self.hp_range[1] + 1.0):
            return None
        if a > s[1] + 1e-9 or b < s[-2] - 1e-9:      # the transits run along the tour's first and last segments
            return None
        return a, b

    def spans(self, starts_m, ends_m) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`span` for every start × end at once: (start index, end index, start m, end m) of those
        that are not None, starts outer, ends inner (the same comparisons on the same floats)."""
        s = self.s
        a = np.asarray(starts_m, dtype=float)[:, None]
        b = (s[-1] - np.asarray(ends_m, dtype=float))[None, :]
        ok = ~((a > s[1] + 1e-9) | (b < s[-2] - 1e-9))
        if self.hp_range is not None:
            ok &= ~((a > self.hp_range[0] - 1.0) | (b < self.hp_range[1] + 1.0))
        ia, ib = np.nonzero(ok)
        return ia, ib, a[ia, 0], b[0, ib]

    def at(self, d: float) -> np.ndarray:
        """The point ``d`` metres along the tour."""
        s, xy = self.s, self.xy
        k = min(max(bisect.bisect_right(self.arc, d) - 1, 0), len(s) - 2)
        t = (d - s[k]) / max(s[k + 1] - s[k], 1e-12)
        return xy[k] + t * (xy[k + 1] - xy[k])

    def at_many(self, d) -> np.ndarray:
        """:meth:`at` for every distance of ``d`` ((K,) m): (K, 2) points."""
        s, xy = self.s, self.xy
        d = np.asarray(d, dtype=float)
        k = np.clip(np.searchsorted(s, d, side="right") - 1, 0, len(s) - 2)
        t = (d - s[k]) / np.maximum(s[k + 1] - s[k], 1e-12)
        return xy[k] + t[:, None] * (xy[k + 1] - xy[k])

    def cut(self, start_m: float, end_m: float):
        """:func:`cut_tour`: (track, hp_vertex) or None."""
        span = self.span(start_m, end_m)
        if span is None:
            return None
        a, b = span
        xy, short = self.xy, self.short
        lo, hi = bisect.bisect_right(self.arc, a), bisect.bisect_left(self.arc, b)   # the vertices with a < s < b
        first, last = self.at(a), self.at(b)
        ends = (xy[lo] - first, last - xy[hi - 1]) if hi > lo else (last - first,)
        if (hi == lo or short[hi - 1] == short[lo]) and all(math.hypot(*e) > 2e-6 for e in ends):
            pts = np.vstack([first[None, :], xy[lo:hi], last[None, :]])    # no point to drop: all kept
            return _level_track(pts, self.z), tuple(k - lo + 1 for k in self.hps if lo <= k < hi)
        return _cut_one_by_one(xy, self.z, first, last, range(lo, hi), set(self.hps))


def _cut_one_by_one(xy, z: float, first, last, inner, hps):
    """A cut dropping, one by one, every point within 1e-6 m of the one before it."""
    pts, hp_vertex = [first], []
    for k in inner:
        if np.linalg.norm(xy[k] - pts[-1]) > 1e-6:
            pts.append(xy[k])
        if k in hps:
            hp_vertex.append(len(pts) - 1)
    if np.linalg.norm(last - pts[-1]) > 1e-6:
        pts.append(last)
    return _level_track(np.asarray(pts), z), tuple(hp_vertex)


def _level_track(xy: np.ndarray, z: float) -> np.ndarray:
    track = np.column_stack([xy, np.full(len(xy), z)])
    track.flags.writeable = False
    return track


_LATERAL_M = (-400.0, -300.0, -240.0, -180.0, -130.0, -90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0, 130.0, 180.0,
              240.0, 300.0, 400.0)   # where across the row, from the head's spot, a join ends
_DEEPER_M = (0.0, 20.0, 45.0)                # and how much farther in than it must
_EXACT_ORDERS_MAX = 6                        # HP orders of the joined tour: every one up to this many HPs
_ORDERS_KEPT = 8


def inward_joins(vg: VisibilityGraph, tour: FlownTour, spots, offsets_m, keep: int = 3) -> list:
    """``tour``'s HPs (from the head's spot ``spots[0]``) with the first and last legs replaced by joins whose track ends lie on the row's inner side: every UAV's slot there (head + ``offsets_m``) stands
    no farther out along the row than its own spot, so no level transit passes over a higher UAV's spot
    (:mod:`gcs.swarm`).  The head flies straight from its spot to the track's start, then the exact paths
    through the HPs, in the order best for these joins (every order up to 6 HPs, else the tour's either
    way), and the same way back.  Returns [(head_m, order, track, hp_vertex)], best joins first."""
    spots = np.asarray(spots, dtype=float)
    off = np.asarray(offsets_m, dtype=float)
    s = spots[0]
    u = s - spots[int(np.argmin(off[:, 2]))]
    if np.linalg.norm(u) < 1e-6:
        return []
    u = u / np.linalg.norm(u)
    v = np.array([-u[1], u[0]])
    depth = float(np.min((spots - s) @ u - off[:, :2] @ u)) - 1.0
    qs = np.array([s + (depth - d) * u + y * v for d in _DEEPER_M for y in _LATERAL_M])
    qs = qs[[not vg.inside(q) for q in qs]]
    qs = qs[~vg.blocked(np.repeat(s[None], len(qs), axis=0), qs)] if len(qs) else qs
    if not len(qs):
        return []
    m = len(qs)
    try:
        dist, paths = shortest_paths(vg, np.vstack([qs, np.asarray(tour.track_m)[list(tour.hp_vertex), :2]]))
    except UnreachableError:
        return []
    z = float(tour.track_m[0, 2])
    n = len(tour.order)                  # the HPs are nodes m + r, r their rank in the tour's visiting order
    orders = (list(itertools.permutations(range(n))) if n <= _EXACT_ORDERS_MAX else
              [tuple(range(n)), tuple(range(n))[::-1]])
    hop = np.hypot(*(qs - s).T)
    start, end = hop[:, None] + dist[:m, m:], dist[m:, :m].T + hop[:, None]        # (Q, HP)
    total = [(float(start[:, p[0]].min() + sum(dist[m + a, m + b] for a, b in zip(p, p[1:])) +
                    end[:, p[-1]].min()), p) for p in orders]
    out = []
    for _t, p in sorted(total)[:_ORDERS_KEPT]:
        mid = [paths[(m + a, m + b)] for a, b in zip(p, p[1:])]
        mid_m = sum(float(dist[m + a, m + b]) for a, b in zip(p, p[1:]))
        for ks in np.argsort(start[:, p[0]], kind="stable")[:keep]:
            for ke in np.argsort(end[:, p[-1]], kind="stable")[:keep]:
                legs = [paths[(int(ks), m + p[0])]] + mid + [paths[(m + p[-1], int(ke))]]
                xy = np.vstack([legs[0]] + [leg[1:] for leg in legs[1:]])
                hv = tuple(int(v) for v in np.cumsum([len(leg) - 1 for leg in legs[:-1]]))
                track = np.column_stack([xy, np.full(len(xy), z)])
                track.flags.writeable = False
                out.append((float(start[ks, p[0]] + mid_m + end[ke, p[-1]]), tuple(tour.order[r] for r in p),
                            track, hv))
    return sorted(out, key=lambda c: c[0])


def reversed_tour(tour: FlownTour) -> FlownTour:
    """The same closed tour flown the other way round."""
    track = tour.track_m[::-1].copy()
    track.flags.writeable = False
    n = len(track) - 1
    return FlownTour(tour.order[::-1], track, tuple(n - v for v in tour.hp_vertex[::-1]), tour.length_m)
