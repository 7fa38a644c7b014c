"""Exact shortest paths on the free cubes of the grid — the references QLUTP is measured against.

The graph has one node per free cube (i, j, k) of the :class:`~gcs.grid.Grid`.

* **6-connected** (the MDP's action set, §III of the paper: ±x, ±y, ±z): unit step
  costs, so a distance is a number of grid steps.
* **26-connected**: moves to any of the 26 neighbours, with Euclidean step costs
  1, √2, √3 (in units of Δl; multiply by ``grid.cell_m`` for metres — the layers are
  spaced Δl, so the cubes are cubes).  **Corner-cutting rule**: a move from cube ``c``
  to ``c + d`` is allowed only if *every* cube of the axis-aligned box spanned by the
  two (``c + e`` for each ``e`` with ``e_a`` between 0 and ``d_a`` on every axis: 2
  cubes for a face move, 4 for an edge diagonal, 8 for a corner diagonal) is free.
  The straight segment between the two centres passes through the common edge or
  corner of those cubes, so this is exactly "the move does not touch a blocked cube,
  not even at an edge or corner" — the same closed-cell rule as
  :func:`gcs.trajectory.smooth.segment_is_clear`.

Distances come from Dijkstra (:func:`gcs.graph.dijkstra`, SciPy's) on a CSR graph built with
vectorised numpy (no Python loop over cells).  Paths are recovered by descending the
exact distance-to-goal field from the start with a documented, deterministic
tie-break (see :func:`shortest_path`).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .. import sparse
from ..errors import UnreachableError
from ..graph import dijkstra
from ..grid import Grid
from ..sparse import CSR

__all__ = ["CubeGraph", "cube_graph", "distances_from", "shortest_path", "pairwise_costs",
           "path_cost", "OFFSETS_6", "OFFSETS_26"]

#: the six axis moves in the tie-break order: +x (east), −x, +y (north), −y, +z (up), −z
OFFSETS_6 = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], dtype=np.int64)


def _offsets_26() -> np.ndarray:
    """The 26 moves: the 6 axis moves first (same order), then edge, then corner diagonals."""
    rest = [d for d in itertools.product((1, -1, 0), repeat=3) if sum(map(abs, d)) >= 2]
    rest.sort(key=lambda d: sum(map(abs, d)))           # stable: lexicographic within a class
    return np.concatenate([OFFSETS_6, np.array(rest, dtype=np.int64)])


#: the 26 moves in the tie-break order
OFFSETS_26 = _offsets_26()


@dataclass(frozen=True, eq=False)
class CubeGraph:
    """The free cubes as a sparse graph; build once with :func:`cube_graph` and reuse."""

    free: np.ndarray        # (nx, ny, nz) bool
    connectivity: int       # 6 or 26
    node_of: np.ndarray     # (nx, ny, nz) int64 node index, -1 where blocked
    cells: np.ndarray       # (n, 3) int64 cell (i, j, k) of each node
    csr: CSR                # (n, n) step costs in units of Δl (symmetric)

    @property
    def offsets(self) -> np.ndarray:
        return OFFSETS_6 if self.connectivity == 6 else OFFSETS_26


def _check_connectivity(connectivity) -> int:
    if connectivity not in (6, 26):
        raise ValueError(f"connectivity must be 6 or 26, got {connectivity!r}")
    return int(connectivity)


def cube_graph(free, connectivity: int = 6) -> CubeGraph:
    """Build the CSR graph of free cubes (6- or 26-connected, see the module docstring).

    ``free`` is a Grid or an (nx, ny, nz) bool mask (True = free).  Edge weights are the
    step lengths in units of Δl (1 for 6-connectivity; 1, √2, √3 for 26).
    """
    connectivity = _check_connectivity(connectivity)
    free = np.ascontiguousarray(free.free if isinstance(free, Grid) else free, dtype=bool)
    if free.ndim != 3:
        raise ValueError(f"free mask must be 3-D (nx, ny, nz), got shape {free.shape}")
    shape = np.array(free.shape)
    node_of = np.full(free.shape, -1, dtype=np.int64)
    node_of[free] = np.arange(int(free.sum()))
    cells = np.argwhere(free).astype(np.int64)           # C order = node order
    offsets = OFFSETS_6 if connectivity == 6 else OFFSETS_26
    srcs, dsts, wts = [], [], []
    for d in offsets:
        lo = np.maximum(0, -d)
        hi = shape - np.maximum(0, d)
        if np.any(hi <= lo):
            continue
        ok = np.ones(tuple(hi - lo), dtype=bool)
        # every cube of the box spanned by c and c + d must be free (corner-cutting rule)
        for e in itertools.product(*[(0, int(da)) if da else (0,) for da in d]):
            e = np.array(e)
            ok &= free[tuple(slice(l + ea, h + ea) for l, h, ea in zip(lo, hi, e))]
        src = node_of[tuple(slice(l, h) for l, h in zip(lo, hi))][ok]
        dst = node_of[tuple(slice(l + da, h + da) for l, h, da in zip(lo, hi, d))][ok]
        srcs.append(src)
        dsts.append(dst)
        wts.append(np.full(src.size, float(np.sqrt((d * d).sum()))))
    n = cells.shape[0]
    if srcs:
        src, dst, w = np.concatenate(srcs), np.concatenate(dsts), np.concatenate(wts)
    else:
        src = dst = np.zeros(0, dtype=np.int64)
        w = np.zeros(0)
    csr = sparse.from_coo(src, dst, w, (n, n))          # sorted by row, then column
    return CubeGraph(free=free, connectivity=connectivity, node_of=node_of, cells=cells, csr=csr)


def _graph(grid_or_free, connectivity) -> CubeGraph:
    if isinstance(grid_or_free, CubeGraph):
        if connectivity is not None and _check_connectivity(connectivity) != grid_or_free.connectivity:
            raise ValueError(f"graph is {grid_or_free.connectivity}-connected, asked for {connectivity}")
        return grid_or_free
    return cube_graph(grid_or_free, 6 if connectivity is None else connectivity)


def _node(g: CubeGraph, cell, label: str) -> int:
    """Node index of ``cell``; UnreachableError if it is outside the grid or blocked."""
    c = np.asarray(cell, dtype=np.int64).reshape(-1)
    if c.size != 3:
        raise ValueError(f"{label}: a cell is 3 integers (i, j, k), got {cell!r}")
    if np.any(c < 0) or np.any(c >= np.array(g.free.shape)):
        raise UnreachableError(f"{label} at cell {tuple(int(v) for v in c)} is outside the grid "
                               f"{g.free.shape}: move it inside the area and altitude band")
    node = int(g.node_of[tuple(c)])
    if node < 0:
        raise UnreachableError(f"{label} at cell {tuple(int(v) for v in c)} lies in a blocked cube "
                               "(obstacle + clearance or no-fly zone): move it to a free cube")
    return node


def _where(g: CubeGraph) -> str:
    return f"on the {g.connectivity}-connected grid of free cubes"


def distances_from(grid_or_free, source_cell, connectivity: int | None = None) -> np.ndarray:
    """Exact shortest-path lengths from ``source_cell`` to every cube, (nx, ny, nz) float64.

    Units of Δl: grid steps for 6-connectivity, Euclidean cube lengths (1, √2, √3 per
    step) for 26.  ``inf`` for blocked or unreachable cubes.  ``grid_or_free``: a Grid,
    a bool free mask or a prebuilt :class:`CubeGraph` (connectivity defaults to 6, or
    to the graph's own).  Dijkstra (:func:`gcs.graph.dijkstra`), one source.
    """
    g = _graph(grid_or_free, connectivity)
    node = _node(g, source_cell, "source")
    d = dijkstra(g.csr, node, directed=True)
    out = np.full(g.free.shape, np.inf)
    out[g.free] = d
    return out


def shortest_path(free, start, goal, connectivity: int | None = None, *,
                  labels: tuple[str, str] = ("start", "goal")) -> np.ndarray:
    """A shortest path of cells from ``start`` to ``goal`` (both included), (T, 3) int64.

    Optimal for the step costs of the connectivity (T − 1 = the 6-connected distance).
    Deterministic tie-break: one Dijkstra from the goal gives the exact distance field
    D; from the start, each step goes to a neighbour n with D[n] + w = D[current]; among
    those, to the one whose cube is nearest the straight line start → goal (so that the
    path hugs the line and smooths well), then the one continuing the previous step's
    direction, then the first in :data:`OFFSETS_6` / :data:`OFFSETS_26` order.  ``labels`` name the two ends in
    the :class:`~gcs.errors.UnreachableError` raised when no path exists.
    """
    g = _graph(free, connectivity)
    s = _node(g, start, labels[0])
    t = _node(g, goal, labels[1])
    dist = dijkstra(g.csr, t, directed=True)     # symmetric graph: distance to the goal
    if not np.isfinite(dist[s]):
        raise UnreachableError(
            f"{labels[1]} at cell {tuple(int(v) for v in g.cells[t])} is unreachable from {labels[0]} at "
            f"cell {tuple(int(v) for v in g.cells[s])} {_where(g)}: obstacles, no-fly zones or the "
            "altitude band wall it in; move it or widen the band")
    return g.cells[np.array(_walk(g, dist, s, t))].copy()


def _walk(g: CubeGraph, dist: np.ndarray, s: int, t: int) -> list[int]:
    """The nodes of :func:`shortest_path` from s to t down the distance field ``dist`` (to t), its
    tie-break step by step in plain Python floats (a few µs a step instead of numpy calls on
    arrays of six).  The distance to the straight line is the same sum as numpy's but for the
    last bits of a dot product, which the 1e-9 tolerance absorbs (``tests/test_search.py``
    checks the paths against the numpy walk)."""
    rank_of = {tuple(o): r for r, o in enumerate(g.offsets.tolist())}
    ip, ix, wd, cells = g.csr.indptr, g.csr.indices, g.csr.data, g.cells
    a = cells[s].astype(float)
    u = cells[t] - a
    ux, uy, uz = (u / max(np.linalg.norm(u), 1e-300)).tolist()
    ax, ay, az = a.tolist()
    path, cur, prev_rank = [s], s, -1
    cx, cy, cz = cells[s].tolist()
    while cur != t:
        lo, hi = int(ip[cur]), int(ip[cur + 1])
        nb = ix[lo:hi]
        dc = float(dist[cur])
        tol = 1e-9 * max(1.0, dc)
        cand = [v for v, w, d in zip(nb.tolist(), wd[lo:hi].tolist(), dist[nb].tolist()) if abs(d + w - dc) <= tol]
        cc = cells[cand].tolist()
        ranks, offs = [], []
        for x, y, z in cc:
            ranks.append(rank_of.get((x - cx, y - cy, z - cz), 99))
            rx, ry, rz = x - ax, y - ay, z - az
            dot = rx * ux + ry * uy + rz * uz
            ex, ey, ez = rx - dot * ux, ry - dot * uy, rz - dot * uz
            offs.append(math.sqrt(ex * ex + ey * ey + ez * ez))      # off the straight line
        near = min(offs) + 1e-9
        ranks = [r if o <= near else 99 for r, o in zip(ranks, offs)]
        pick = ranks.index(prev_rank) if prev_rank in ranks else ranks.index(min(ranks))
        cur, prev_rank = cand[pick], ranks[pick]
        cx, cy, cz = cc[pick]
        path.append(cur)
    return path
    return g.cells[np.array(path)].copy()


def path_cost(cells) -> float:
    """Length of a cell path in units of Δl (steps for a 6-connected path; Σ √(step²) in general)."""
    c = np.asarray(cells, dtype=float).reshape(-1, 3)
    return float(np.sqrt((np.diff(c, axis=0) ** 2).sum(axis=1)).sum())


def pairwise_costs(free, cells, connectivity: int | None = None, *,
                   labels: Sequence[str] | None = None) -> np.ndarray:
    """(n, n) matrix of exact shortest-path lengths between ``cells`` (units of Δl).

    Node 0 is home; the costs feed the HP-order solver (:mod:`gcs.trajectory.tour`).
    One Dijkstra per node (:func:`gcs.graph.dijkstra`), so memory stays O(cubes).  ``labels`` name the
    nodes in errors (default ``home, HP 1, HP 2, …``); an
    :class:`~gcs.errors.UnreachableError` names every node unreachable from node 0.
    """
    g = _graph(free, connectivity)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    n = cells.shape[0]
    if labels is None:
        labels = ["home"] + [f"HP {i}" for i in range(1, n)]
    if len(labels) != n:
        raise ValueError(f"{len(labels)} labels for {n} cells")
    nodes = np.array([_node(g, c, lab) for c, lab in zip(cells, labels)], dtype=np.int64)
    out = np.empty((n, n))
    for a in range(n):
        out[a] = dijkstra(g.csr, int(nodes[a]), directed=True)[nodes]
        if a == 0 and not np.all(np.isfinite(out[0])):
            bad = [f"{labels[b]} at cell {tuple(int(v) for v in cells[b])}"
                   for b in np.flatnonzero(~np.isfinite(out[0]))]
            raise UnreachableError(
                f"{', '.join(bad)} unreachable from {labels[0]} at cell "
                f"{tuple(int(v) for v in cells[0])} {_where(g)}: obstacles, no-fly zones or the "
                "altitude band wall them in; move them or widen the band")
    return out
