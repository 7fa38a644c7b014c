"""Any-angle shortest paths in the plane around polygonal obstacles (tangent visibility graph).

The flown route is improved on the exact geometry after the grid planning: between two
points, the shortest path that keeps out of a set of polygons bends only at their convex
vertices, along segments tangent to the polygons at both ends (bitangents).  The graph of
those segments that enter no polygon is built once (:class:`VisibilityGraph`); points are
joined to it by their own tangent segments and Dijkstra gives exact Euclidean shortest paths.

:func:`exact_clearance_zones` grows the footprints that block a level by a distance so that
GEOS's rounded buffer circumscribes the exact offset (the factor of ``grid._dilate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from .. import sparse
from ..errors import UnreachableError
from ..graph import dijkstra
from ..sparse import CSR

QUAD_SEGS = 4                  # arc chords per quarter circle of the zones (few vertices, small excess)
_CIRCUMSCRIBE = 1.0 / math.cos(3.0 * math.pi / (8 * QUAD_SEGS))   # see gcs.grid._dilate
_SHRINK_M = 1e-3               # a segment may run along a zone's edge: test against the zone shrunk by this


def exact_clearance_zones(footprints, grow_m: float, margin_m: float = 0.05) -> list:
    """The union of ``footprints`` grown by at least ``grow_m`` (+ ``margin_m``) everywhere, as polygons."""
    shapes = [f for f in footprints if f is not None and not f.is_empty]
    if not shapes:
        return []
    grown = shapely.buffer(np.array(shapes, dtype=object), grow_m * _CIRCUMSCRIBE + margin_m, quad_segs=QUAD_SEGS)
    union = shapely.union_all(grown)
    return [g for g in getattr(union, "geoms", [union]) if g.geom_type == "Polygon" and not g.is_empty]


def _convex_vertices(poly) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, previous, next) of every convex corner of the polygon's rings (free side outside)."""
    pts, prv, nxt = [], [], []
    rings = [shapely.geometry.polygon.orient(poly, 1.0).exterior] + \
        list(shapely.geometry.polygon.orient(poly, 1.0).interiors)
    for r, ring in enumerate(rings):
        c = np.asarray(ring.coords)[:-1]
        if len(c) < 3:
            continue
        p, q = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
        cross = (c[:, 0] - p[:, 0]) * (q[:, 1] - c[:, 1]) - (c[:, 1] - p[:, 1]) * (q[:, 0] - c[:, 0])
        # exterior counter-clockwise: a left turn is convex; holes run clockwise: a right turn is
        keep = cross > 1e-12 if r == 0 else cross < -1e-12
        pts.append(c[keep])
        prv.append(p[keep])
        nxt.append(q[keep])
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2))
    return np.vstack(pts), np.vstack(prv), np.vstack(nxt)


def _side(a, b, c) -> np.ndarray:
    """Sign of the turn a → b → c (broadcast over rows)."""
    return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))


def _tangent_at(v, prv, nxt, other) -> np.ndarray:
    """Whether the line v → other is tangent to the polygon at its convex vertex v
    (both neighbours of v on the same side of it, or on it)."""
    s1, s2 = _side(v, other, prv), _side(v, other, nxt)
    return s1 * s2 >= 0


def _tangent_matrix(v, prv, nxt) -> np.ndarray:
    """(V, V): whether the line v[i] → v[j] is tangent at corner i (:func:`_tangent_at` for every pair,
    the same products, by broadcasting instead of gathering the pairs)."""
    dx, dy = v[None, :, 0] - v[:, None, 0], v[None, :, 1] - v[:, None, 1]
    out = None
    for c in (prv, nxt):
        cx, cy = (c[:, 0] - v[:, 0])[:, None], (c[:, 1] - v[:, 1])[:, None]
        side = np.sign(dx * cy - dy * cx)
        out = side if out is None else out * side
    return out >= 0


@dataclass(frozen=True)
class VisibilityGraph:
    """Convex corners of the zones and the bitangent segments between them that enter no zone."""

    zones: tuple
    points: np.ndarray             # (V, 2)
    prev: np.ndarray
    next: np.ndarray
    graph: CSR                     # (V, V) segment lengths
    shrunk: object                 # the zones shrunk, one prepared (Multi)Polygon; None without zones
    memo: dict = field(default_factory=dict, compare=False, repr=False)   # a point's links, computed once

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For segment rows a[i] → b[i]: whether each enters a zone's interior."""
        if len(a) == 0 or self.shrunk is None:
            return np.zeros(len(a), dtype=bool)
        return shapely.intersects(self.shrunk, shapely.linestrings(np.stack([a, b], axis=1)))

    def inside(self, p) -> bool:
        """Whether point p lies inside a zone (not on its boundary)."""
        return self.shrunk is not None and bool(shapely.intersects(self.shrunk,
                                                                   shapely.points(np.asarray(p, dtype=float))))


def _prepared_union(shapes):
    """The polygons of ``shapes`` as one prepared MultiPolygon (None if there are none): a segment
    intersects it when it intersects one of them, tested against the prepared shape's indexed
    edges (3-4x faster than an STRtree query per segment for the long links of a launch spot)."""
    polys = [g for s in shapes if not s.is_empty for g in getattr(s, "geoms", [s]) if not g.is_empty]
    if not polys:
        return None
    union = shapely.MultiPolygon(polys)
    shapely.prepare(union)
    return union


def visibility_graph(zones) -> VisibilityGraph:
    """Build the tangent visibility graph of ``zones`` (polygons)."""
    zones = tuple(zones)
    parts = [_convex_vertices(z) for z in zones]
    pts = np.vstack([p[0] for p in parts]) if parts else np.zeros((0, 2))
    prv = np.vstack([p[1] for p in parts]) if parts else np.zeros((0, 2))
    nxt = np.vstack([p[2] for p in parts]) if parts else np.zeros((0, 2))
    shrunk = _prepared_union([z.buffer(-_SHRINK_M) for z in zones])
    n = len(pts)
    vg = VisibilityGraph(zones, pts, prv, nxt, sparse.empty((n, n)), shrunk)
    if n < 2:
        return vg
    tan = _tangent_matrix(pts, prv, nxt)
    i, j = np.nonzero(np.triu(tan & tan.T, 1))       # the pairs i < j tangent at both ends, row by row
    free = ~vg.blocked(pts[i], pts[j])
    i, j = i[free], j[free]
    w = np.hypot(*(pts[i] - pts[j]).T)
    g = sparse.from_coo(np.r_[i, j], np.r_[j, i], np.r_[w, w], (n, n))
    return VisibilityGraph(zones, pts, prv, nxt, g, shrunk)


def _links(vg: VisibilityGraph, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The corners point ``p`` joins (tangent at the corner, entering no zone) and their distances;
    UnreachableError-free: the caller checks that ``p`` is outside the zones.  Memoised on ``vg``."""
    key = ("links", float(p[0]), float(p[1]))
    if key not in vg.memo:
        n = len(vg.points)
        vi = np.arange(n)
        ok = _tangent_at(vg.points, vg.prev, vg.next, np.broadcast_to(p, (n, 2))) if n else np.zeros(0, dtype=bool)
        vi = vi[ok]
        at = np.broadcast_to(p, (len(vi), 2))
        vi = vi[~vg.blocked(at, vg.points[vi])]
        vg.memo[key] = vi, np.hypot(*(np.broadcast_to(p, (len(vi), 2)) - vg.points[vi]).T)
    return vg.memo[key]


def _sees(vg: VisibilityGraph, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """For segment rows p[i] → q[i]: whether each enters no zone (memoised on ``vg``)."""
    keys = [("sees", float(a[0]), float(a[1]), float(b[0]), float(b[1])) for a, b in zip(p, q)]
    new = [i for i, k in enumerate(keys) if k not in vg.memo]
    for i, hit in zip(new, vg.blocked(p[new], q[new])):
        vg.memo[keys[i]] = not bool(hit)
    return np.array([vg.memo[k] for k in keys], dtype=bool)


def _inside(vg: VisibilityGraph, p: np.ndarray) -> bool:
    key = ("inside", float(p[0]), float(p[1]))
    if key not in vg.memo:
        vg.memo[key] = vg.inside(p)
    return vg.memo[key]


def shortest_paths(vg: VisibilityGraph, nodes) -> tuple[np.ndarray, dict]:
    """Exact shortest planar paths between every pair of ``nodes`` ((M, 2) points) around the zones.

    Returns (distance matrix (M, M), {(a, b): (K, 2) polyline from node a to node b}).
    Raises UnreachableError if a node is inside a zone or two nodes are not connected.
    A node's links to the corners and to the other nodes are kept on ``vg`` for the next call."""
    nodes = np.asarray(nodes, dtype=float).reshape(-1, 2)
    m, n = len(nodes), len(vg.points)
    for k, p in enumerate(nodes):
        if _inside(vg, p):
            raise UnreachableError(f"exact route: point {k} ({p[0]:.1f}, {p[1]:.1f}) m lies inside a clearance zone")
    dist, back = _field(vg, np.ascontiguousarray(nodes))      # node ↔ corner and node ↔ node edges
    allpts = np.vstack([vg.points, nodes])
    out = dist[:, n:].copy()
    if not np.all(np.isfinite(out)):
        a, b = np.argwhere(~np.isfinite(out))[0]
        raise UnreachableError(f"exact route: point {b} cannot be reached from point {a} around the clearance zones")
    paths = {}
    for s in range(m):
        for t in range(m):
            if s == t:
                continue
            seq, v = [], n + t
            while v != n + s:
                seq.append(v)
                v = back[s][v]
            seq.append(n + s)
            paths[(s, t)] = allpts[seq[::-1]]
    return out, paths


def _field(vg: VisibilityGraph, targets: np.ndarray) -> tuple[np.ndarray, list]:
    """Dijkstra from each target over the corners and the targets (memoised on ``vg`` per target set):
    (distances (K, V + K), predecessors as lists)."""
    key = ("field", targets.tobytes())
    if key not in vg.memo:
        m, n = len(targets), len(vg.points)
        links = [_links(vg, q) for q in targets]
        ni = np.concatenate([np.full(len(v), k) for k, (v, _) in enumerate(links)]).astype(int)
        vi = np.concatenate([v for v, _ in links]).astype(int)
        w_nv = np.concatenate([w for _, w in links]).astype(float)
        a, b = np.triu_indices(m, 1)
        direct = _sees(vg, targets[a], targets[b])
        a, b = a[direct], b[direct]
        if "coo" not in vg.memo:
            vg.memo["coo"] = vg.graph.row_ids(), vg.graph.indices, vg.graph.data
        g_row, g_col, g_data = vg.memo["coo"]
        w_nn = np.hypot(*(targets[a] - targets[b]).T)
        full = sparse.from_coo(np.r_[g_row, n + ni, vi, n + a, n + b], np.r_[g_col, vi, n + ni, n + b, n + a],
                               np.r_[g_data, w_nv, w_nv, w_nn, w_nn], (n + m, n + m))
        dist, pred = dijkstra(full, np.arange(n, n + m), directed=False, return_predecessors=True)
        vg.memo[key] = dist, pred.tolist()
    return vg.memo[key]


def paths_from(vg: VisibilityGraph, p, targets) -> tuple[np.ndarray, list]:
    """Exact shortest planar paths from point ``p`` to each of ``targets`` ((K, 2) points) around the
    zones: (distances (K,), [(L, 2) polyline from p to target k]).  The targets' shortest-path fields
    over the corners are computed once (:func:`_field`); from ``p`` a path is its straight sight line
    to the target or its link to a corner and that corner's shortest path on to the target.
    Raises UnreachableError as :func:`shortest_paths` does (``p`` is point 0, target k point k + 1)."""
    p = np.asarray(p, dtype=float).reshape(2)
    targets = np.ascontiguousarray(np.asarray(targets, dtype=float).reshape(-1, 2))
    for k, q in enumerate(np.vstack([p[None], targets])):
        if _inside(vg, q):
            raise UnreachableError(f"exact route: point {k} ({q[0]:.1f}, {q[1]:.1f}) m lies inside a clearance zone")
    dist, pred = _field(vg, targets)
    n, m = len(vg.points), len(targets)
    vi, w = _links(vg, p)
    via = w[:, None] + dist[:, vi].T if len(vi) else np.full((0, m), np.inf)      # (link, target)
    best = np.argmin(via, axis=0) if len(vi) else np.zeros(m, dtype=int)
    d_via = via[best, np.arange(m)] if len(vi) else np.full(m, np.inf)
    sees = _sees(vg, np.broadcast_to(p, (m, 2)), targets)
    d_direct = np.where(sees, np.hypot(*(targets - p).T), np.inf)
    out = np.minimum(d_direct, d_via)
    if not np.all(np.isfinite(out)):
        k = int(np.argwhere(~np.isfinite(out))[0][0])
        raise UnreachableError(f"exact route: point {k + 1} cannot be reached from point 0 around the clearance zones")
    allpts, paths = np.vstack([vg.points, targets]), []
    for t in range(m):
        if d_direct[t] <= d_via[t]:
            paths.append(np.vstack([p, targets[t]]))
            continue
        seq, v = [], int(vi[best[t]])
        while v != n + t:
            seq.append(v)
            v = pred[t][v]
        seq.append(n + t)
        paths.append(np.vstack([p[None], allpts[seq]]))
    return out, paths
