"""HPs on the grid (part of :mod:`gcs.deploy`): Algorithm 1's K-means and the free cubes HPs may use.

* :func:`kmeans_centroids` — Algorithm 1 steps 1–12 (scikit-learn's K-means,
  imported only when K-means runs);
* :func:`grid_columns` — the candidate cubes of greedy/exact: one per free column
  of the band, on the swarm layer when it is free there, else the nearest free layer;
* :func:`place_on_grid` — a centroid inside a building, over a no-fly zone or
  outside the grid moves to the best free cube near it.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .config import DeployConfig
from .errors import ConfigError, UnreachableError
from .grid import Grid


def kmeans_centroids(users_xy: np.ndarray, n: int, cfg: DeployConfig, seed: int):
    """Algorithm 1 steps 1–12: K-means of the GUs into ``n`` clusters → (centroids (n, 2) m, labels (M,))."""
    from sklearn.cluster import KMeans
    from sklearn.exceptions import ConvergenceWarning
    from threadpoolctl import threadpool_limits

    users = np.asarray(users_xy, dtype=float)
    if n > users.shape[0]:
        raise ConfigError(f"deploy: --hps {n} is more than the {users.shape[0]} GUs: K-means needs N <= M")
    km = KMeans(n_clusters=n, n_init=cfg.n_init, max_iter=cfg.max_iter, random_state=seed)
    # one thread: GU sets are small, OpenMP start-up dominates and a shared machine makes it erratic;
    # it also makes the result independent of the core count
    with warnings.catch_warnings(), threadpool_limits(limits=1):
        warnings.simplefilter("ignore", ConvergenceWarning)   # duplicate GUs: fewer distinct points than N
        km.fit(users)
    return np.asarray(km.cluster_centers_, dtype=float), np.asarray(km.labels_, dtype=np.int64)


def grid_columns(grid: Grid, k0: int):
    """Free columns of the band: (i, j, k, off-layer flag); k = k0 if free there, else nearest free layer."""
    free = ~np.asarray(grid.blocked, dtype=bool)
    nz = free.shape[2]
    layer = np.full(free.shape[:2], -1, dtype=np.int64)
    for k in sorted(range(nz), key=lambda k: (abs(k - k0), -k), reverse=True):  # best rank written last
        layer[free[:, :, k]] = k
    i, j = np.nonzero(layer >= 0)
    k = layer[i, j]
    return i, j, k, (k != k0).astype(float)


def blocked_reason(grid: Grid, i: int, j: int, k0: int) -> str:
    nx, ny, _ = grid.shape
    if not (0 <= i < nx and 0 <= j < ny):
        return "outside the grid"
    top = float(grid.top_m[i, j])
    if math.isinf(top) and top > 0:
        return "over a no-fly zone"
    if math.isfinite(top):
        return f"inside an obstacle (ceiling {top:.1f} m incl. clearance, layer {grid.z_m[k0]:g} m)"
    return "in a blocked cube"


def place_on_grid(centroids, labels, users, grid: Grid, k0: int, model, search_m: float):
    """Put each centroid on a free cube: its own cube at layer k0 if free, else the best free cube nearby.

    A relocated HP goes to the free cube within ``search_m`` of its centroid —
    first of the swarm layer k0, then of any layer of the band — that covers the
    most GUs of its own cluster, ties broken by distance; no two HPs share a cube.
    Returns (cells (N, 3), moved tuple); raises UnreachableError naming the cluster.
    """
    nx, ny, nz = grid.shape
    free = ~np.asarray(grid.blocked, dtype=bool)
    cells = np.zeros((len(centroids), 3), dtype=np.int64)
    used = np.zeros(grid.shape, dtype=bool)
    moved = []
    for n, (cx, cy) in enumerate(centroids):
        ci, cj = (int(v) for v in grid.cell_of(cx, cy))
        if 0 <= ci < nx and 0 <= cj < ny and free[ci, cj, k0] and not used[ci, cj, k0] and \
                np.all(np.isfinite(model.offsets(np.zeros((1, 3)), np.array([[ci, cj, k0]])))):
            cells[n] = (ci, cj, k0)
            used[ci, cj, k0] = True
            continue
        if 0 <= ci < nx and 0 <= cj < ny and free[ci, cj, k0]:
            reason = "in a cube already used by another HP"
        else:
            reason = blocked_reason(grid, ci, cj, k0)
        lo_i = max(0, int(math.floor((cx - search_m - grid.x0) / grid.cell_m)))
        hi_i = min(nx - 1, int(math.floor((cx + search_m - grid.x0) / grid.cell_m)))
        lo_j = max(0, int(math.floor((cy - search_m - grid.y0) / grid.cell_m)))
        hi_j = min(ny - 1, int(math.floor((cy + search_m - grid.y0) / grid.cell_m)))
        pick = None
        if lo_i <= hi_i and lo_j <= hi_j:
            ii, jj = np.meshgrid(np.arange(lo_i, hi_i + 1), np.arange(lo_j, hi_j + 1), indexing="ij")
            ii, jj = ii.ravel(), jj.ravel()
            ex, nn = grid.x0 + (ii + 0.5) * grid.cell_m, grid.y0 + (jj + 0.5) * grid.cell_m
            dist = np.hypot(ex - cx, nn - cy)
            mine = users[labels == n]
            for layers in ([k0], sorted(range(nz), key=lambda k: (abs(k - k0), -k))):
                kk = np.full(ii.size, -1, dtype=np.int64)
                for k in reversed(layers):
                    ok = free[ii, jj, k] & ~used[ii, jj, k]
                    kk[ok] = k
                cube = np.column_stack([ii, jj, np.maximum(kk, 0)])
                score = model.covers(mine, centres(grid, cube), cube).sum(1)
                hover_ok = np.all(np.isfinite(model.offsets(np.zeros((len(cube), 3)), cube)), axis=(1, 2))
                cand = np.flatnonzero((kk >= 0) & (dist <= search_m) & hover_ok)
                if cand.size:
                    best = cand[np.lexsort((cand, dist[cand], -score[cand]))[0]]
                    pick = (int(ii[best]), int(jj[best]), int(kk[best]))
                    break
        if pick is None:
            raise UnreachableError(
                f"deploy: cluster {n} (HP {n}, centroid east {cx:.1f} m, north {cy:.1f} m) is {reason} and no "
                f"free cube of the {grid.z_m[0]:g}-{grid.z_m[-1]:g} m band lies within {search_m:g} m of it; "
                "shrink the obstacle/no-fly zone, widen the grid (grid.margin_m), raise deploy.search_radius_m "
                "or use --hp-method exact or greedy (they choose among free cubes only)")
        cells[n] = pick
        used[pick] = True
        to = tuple(float(v) for v in grid.centre(pick[0], pick[1], pick[2])[:2])
        moved.append((n, (float(cx), float(cy)), to, reason))
    return cells, tuple(moved)


def centres(grid: Grid, cells: np.ndarray) -> np.ndarray:
    e, n, u = grid.centre(cells[:, 0], cells[:, 1], cells[:, 2])
    return np.stack([np.asarray(e, float), np.asarray(n, float), np.asarray(u, float)], axis=1).reshape(-1, 3)
