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
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import csr_matrix

from .._scipy_parts import dijkstra_function
from ..errors import UnreachableError

QUAD_SEGS = 4                  # arc chords per quarter circle of the zones (few vertices, small excess)
_CIRCUMSCRIBE = 1.0 / math.cos(3.0 * math.pi / (8 * QUAD_SEGS))   # see gcs.grid._dilate
_SHRINK_M = 1e-3               # a segment may run along a zone's edge: test against the zone shrunk by this

dijkstra = dijkstra_function()   # scipy.sparse.csgraph.dijkstra, without csgraph's linalg imports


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


@dataclass(frozen=True)
class VisibilityGraph:
    """Convex corners of the zones and the bitangent segments between them that enter no zone."""

    zones: tuple
    points: np.ndarray             # (V, 2)
    prev: np.ndarray
    next: np.ndarray
    graph: csr_matrix              # (V, V) segment lengths
    tree: shapely.STRtree          # over the shrunk zones

    def blocked(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For segment rows a[i] → b[i]: whether each enters a zone's interior."""
        if len(a) == 0 or len(self.zones) == 0:
            return np.zeros(len(a), dtype=bool)
        segs = shapely.linestrings(np.stack([a, b], axis=1))
        hit = self.tree.query(segs, predicate="intersects")[0]
        out = np.zeros(len(a), dtype=bool)
        out[hit] = True
        return out

    def inside(self, p) -> bool:
        """Whether point p lies inside a zone (not on its boundary)."""
        return bool(len(self.tree.query(shapely.points(np.asarray(p, dtype=float)), predicate="intersects")))


def visibility_graph(zones) -> VisibilityGraph:
    """Build the tangent visibility graph of ``zones`` (polygons)."""
    zones = tuple(zones)
    parts = [_convex_vertices(z) for z in zones]
    pts = np.vstack([p[0] for p in parts]) if parts else np.zeros((0, 2))
    prv = np.vstack([p[1] for p in parts]) if parts else np.zeros((0, 2))
    nxt = np.vstack([p[2] for p in parts]) if parts else np.zeros((0, 2))
    shrunk = [z.buffer(-_SHRINK_M) for z in zones]
    tree = shapely.STRtree([s for s in shrunk if not s.is_empty])
    n = len(pts)
    vg = VisibilityGraph(zones, pts, prv, nxt, csr_matrix((n, n)), tree)
    if n < 2:
        return vg
    i, j = np.triu_indices(n, 1)
    ok = _tangent_at(pts[i], prv[i], nxt[i], pts[j]) & _tangent_at(pts[j], prv[j], nxt[j], pts[i])
    i, j = i[ok], j[ok]
    free = ~vg.blocked(pts[i], pts[j])
    i, j = i[free], j[free]
    w = np.hypot(*(pts[i] - pts[j]).T)
    g = csr_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(n, n))
    return VisibilityGraph(zones, pts, prv, nxt, g, tree)


def shortest_paths(vg: VisibilityGraph, nodes) -> tuple[np.ndarray, dict]:
    """Exact shortest planar paths between every pair of ``nodes`` ((M, 2) points) around the zones.

    Returns (distance matrix (M, M), {(a, b): (K, 2) polyline from node a to node b}).
    Raises UnreachableError if a node is inside a zone or two nodes are not connected."""
    nodes = np.asarray(nodes, dtype=float).reshape(-1, 2)
    m, n = len(nodes), len(vg.points)
    for k, p in enumerate(nodes):
        if vg.inside(p):
            raise UnreachableError(f"exact route: point {k} ({p[0]:.1f}, {p[1]:.1f}) m lies inside a clearance zone")
    # node ↔ corner edges (tangent at the corner), node ↔ node edges
    ni, vi = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    ni, vi = ni.ravel(), vi.ravel()
    ok = _tangent_at(vg.points[vi], vg.prev[vi], vg.next[vi], nodes[ni]) if n else np.zeros(0, dtype=bool)
    ni, vi = ni[ok], vi[ok]
    free = ~vg.blocked(nodes[ni], vg.points[vi])
    ni, vi = ni[free], vi[free]
    a, b = np.triu_indices(m, 1)
    direct = ~vg.blocked(nodes[a], nodes[b])
    a, b = a[direct], b[direct]
    size = n + m
    g = vg.graph.tocoo()
    w_nv = np.hypot(*(nodes[ni] - vg.points[vi]).T)
    w_nn = np.hypot(*(nodes[a] - nodes[b]).T)
    rows = np.r_[g.row, n + ni, vi, n + a, n + b]
    cols = np.r_[g.col, vi, n + ni, n + b, n + a]
    data = np.r_[g.data, w_nv, w_nv, w_nn, w_nn]
    full = csr_matrix((data, (rows, cols)), shape=(size, size))
    dist, pred = dijkstra(full, directed=False, indices=np.arange(n, n + m), return_predecessors=True)
    allpts = np.vstack([vg.points, nodes])
    out = dist[:, n:]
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
                v = pred[s, v]
            seq.append(n + s)
            paths[(s, t)] = allpts[seq[::-1]]
    return out, paths
