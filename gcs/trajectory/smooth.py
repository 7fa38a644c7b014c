"""Smoothing: a grid path of cubes → few straight segments that keep the clearance.

**The clearance rule** (what :func:`segment_is_clear` decides, exactly).  The grid's
``top_m[i, j]`` is the highest altitude, clearance included, of anything standing over
cell (i, j) (``+inf`` under a no-fly zone, ``-inf`` where nothing stands), so the
obstacle-plus-clearance zone over that cell is everything at or below ``top_m``.
A straight segment p → q (local metres: east, north, up) is clear iff

1. it stays inside the altitude band of layer centres ``[z_m[0], z_m[-1]]`` (checked at
   its ends: the altitude is linear along it), and
2. for every horizontal cell whose *closed* square meets the segment's ground track —
   including cells it only touches along an edge or at a corner (a closed supercover,
   the conservative form of the Amanatides–Woo traversal) — the segment's **lowest**
   altitude over that square is **strictly above** ``top_m`` of the cell, and the cell
   is inside the grid (``margin_m`` can demand more: altitude > top_m + margin_m);
3. over terrain (``roof_m``), the segment's **highest** altitude over each such square is at
   most ``roof_m`` of the cell (the band's top above its lowest ground).  Over terrain
   ``top_m`` holds the band's floor above the cell's highest ground itself, while a cube is
   free when its *centre* is that high, so no point of a segment dips below the band.

The lowest altitude over a cell is reached where the segment enters or leaves it, so
the check evaluates the segment only at its ends and at its crossings of the grid lines
(vectorised; a point on a line or corner is tested against every cell around it).  Every
point of a clear segment is therefore above the ceiling of each cell containing it: the
path never enters an obstacle's clearance zone nor a no-fly zone, *as rasterised into
top_m* (the grid must rasterise conservatively: every cell the clearance-dilated
footprint touches carries its height + clearance).  Note that the rule is weaker than
"stay inside free cubes": a free cube's centre is ≥ Δl/2 above top_m, and a smoothed
segment may pass lower than a free cube's bottom, but never at or below top_m.  Every
step of a 6-connected path between free cubes, and every 26-connected step allowed by
the corner-cutting rule of :mod:`gcs.trajectory.search`, satisfies it.

**Smoothing** (:func:`smooth_path`): line-of-sight shortcutting over the path's cube
centres in the spirit of Theta* / string pulling — from an anchor, extend the segment
to successive path vertices while it stays clear, then make the last clear vertex the
next anchor; then drop every vertex whose neighbours see each other, and merge collinear
segments.  The result keeps the first and last cube centres.
"""

from __future__ import annotations

import numpy as np

from ..errors import SafetyError
from ..grid import Grid

__all__ = ["segment_is_clear", "segments_clear", "segment_cells", "smooth_path", "polyline_length_m", "cell_centres"]

_EPS_CELL = 1e-9     # a ground-track point this close (in cells) to a grid line lies on it


def cell_centres(grid: Grid, cells) -> np.ndarray:
    """Cube centres (east, north, up) in local metres of (T, 3) integer cells, (T, 3) float."""
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    e, n, u = grid.centre(c[:, 0], c[:, 1], c[:, 2])
    return np.column_stack([e, n, u]).astype(float)


def polyline_length_m(points) -> float:
    """Flown length of a polyline of (K, 3) points in metres (sum of segment lengths)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _closed_cells(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (≤ 2) cell indices along one axis whose closed interval contains x (in cells)."""
    r = np.rint(x)
    on_line = np.abs(x - r) <= _EPS_CELL
    lo = np.where(on_line, r - 1, np.floor(x)).astype(np.int64)
    hi = np.where(on_line, r, np.floor(x)).astype(np.int64)
    return lo, hi


def sorted_unique(x: np.ndarray) -> np.ndarray:
    """``np.unique(x)`` of a 1-D float array (sorted, NaNs folded into one), without the ``numpy.ma``
    import that ``np.unique`` makes on its first call (10 ms of a fresh plan)."""
    s = np.sort(np.asarray(x).ravel())
    if s.size < 2:
        return s
    nan = np.isnan(s)
    return s[np.r_[True, (s[1:] != s[:-1]) & ~(nan[1:] & nan[:-1])]]


def segment_cells(grid: Grid, p, q, band_m: tuple[float, float] | None = None):
    """The cells the rule of :func:`segment_is_clear` tests for the segment p → q, and the altitude there.

    Returns ``(ii, jj, z)``: (T, 4) integer cell indices (possibly outside the grid) around each
    of the T evaluation points (ends and grid-line crossings) and their (T,) altitudes; ``None``
    when the segment leaves the band ``band_m`` (default the layer centres ``[z_m[0], z_m[-1]]``;
    a stacked UAV's level may lie between or above them).
    """
    p = np.asarray(p, dtype=float).reshape(3)
    q = np.asarray(q, dtype=float).reshape(3)
    lo, hi = band_m if band_m is not None else (float(grid.z_m[0]), float(grid.z_m[-1]))
    tol = 1e-9 * max(1.0, abs(hi))
    if min(p[2], q[2]) < lo - tol or max(p[2], q[2]) > hi + tol:
        return None
    origin = np.array([grid.x0, grid.y0])
    u0 = (p[:2] - origin) / grid.cell_m
    d = (q[:2] - origin) / grid.cell_m - u0
    ts = [np.array([0.0, 1.0])]
    for a in (0, 1):
        if d[a] != 0.0:
            lo, hi = sorted((u0[a], u0[a] + d[a]))
            lines = np.arange(np.ceil(lo), np.floor(hi) + 1.0)
            ts.append((lines - u0[a]) / d[a])
    t = sorted_unique(np.clip(np.concatenate(ts), 0.0, 1.0))
    xy = u0[None, :] + t[:, None] * d[None, :]
    z = p[2] + t * (q[2] - p[2])
    ilo, ihi = _closed_cells(xy[:, 0])
    jlo, jhi = _closed_cells(xy[:, 1])
    ii = np.stack([ilo, ilo, ihi, ihi], axis=1)
    jj = np.stack([jlo, jhi, jlo, jhi], axis=1)
    return ii, jj, z


def segment_is_clear(grid: Grid, p, q, *, margin_m: float = 0.0, band_m: tuple[float, float] | None = None) -> bool:
    """True iff the straight segment p → q (local metres) keeps the clearance (module rule).

    Exact against ``grid.top_m``: the segment's ground track is walked through every cell
    it meets (closed supercover) and its lowest altitude over each must exceed
    ``top_m + margin_m``; it must also stay within the band ``band_m`` (see :func:`segment_cells`).
    """
    cells = segment_cells(grid, p, q, band_m)
    if cells is None:
        return False
    ii, jj, z = cells
    nx, ny = grid.top_m.shape
    if ii.min() < 0 or jj.min() < 0 or ii.max() >= nx or jj.max() >= ny:
        return False
    if not np.all(z[:, None] > grid.top_m[ii, jj] + margin_m):
        return False
    return grid.roof_m is None or bool(np.all(z[:, None] <= grid.roof_m[ii, jj] + 1e-9))


def segments_clear(grid: Grid, p, q, *, margin_m: float = 0.0, band_m: tuple[float, float] | None = None
                   ) -> np.ndarray:
    """:func:`segment_is_clear` of every row pair p[k] → q[k] ((K, 3) each) in one pass, (K,) bool.

    The same rule computed the same way (ends and grid-line crossings of each segment, the cells
    around each, its altitude there), for many segments at once.
    """
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    q = np.asarray(q, dtype=float).reshape(-1, 3)
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=bool)
    lo, hi = band_m if band_m is not None else (float(grid.z_m[0]), float(grid.z_m[-1]))
    tol = 1e-9 * max(1.0, abs(hi))
    ok = ~((np.minimum(p[:, 2], q[:, 2]) < lo - tol) | (np.maximum(p[:, 2], q[:, 2]) > hi + tol))
    origin = np.array([grid.x0, grid.y0])
    u0 = (p[:, :2] - origin) / grid.cell_m
    d = (q[:, :2] - origin) / grid.cell_m - u0
    seg, ts = [np.repeat(np.arange(n), 2)], [np.tile([0.0, 1.0], n)]
    for a in (0, 1):
        moving = d[:, a] != 0.0
        first = np.ceil(np.minimum(u0[:, a], u0[:, a] + d[:, a]))
        count = np.where(moving, np.maximum(np.floor(np.maximum(u0[:, a], u0[:, a] + d[:, a])) + 1.0 - first, 0.0),
                         0.0).astype(np.int64)
        owner = np.repeat(np.arange(n), count)
        step = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
        seg.append(owner)
        ts.append(((first[owner] + step) - u0[owner, a]) / d[owner, a])
    seg, t = np.concatenate(seg), np.clip(np.concatenate(ts), 0.0, 1.0)
    order = np.lexsort((t, seg))
    seg, t = seg[order], t[order]
    fresh = np.r_[True, (seg[1:] != seg[:-1]) | (t[1:] != t[:-1])]        # np.unique within each segment
    seg, t = seg[fresh], t[fresh]
    x = u0[seg, 0] + t * d[seg, 0]
    y = u0[seg, 1] + t * d[seg, 1]
    z = p[seg, 2] + t * (q[seg, 2] - p[seg, 2])
    ilo, ihi = _closed_cells(x)
    jlo, jhi = _closed_cells(y)
    nx, ny = grid.top_m.shape
    outside = (ilo < 0) | (jlo < 0) | (ihi >= nx) | (jhi >= ny)
    ci, cj = np.clip(ilo, 0, nx - 1), np.clip(jlo, 0, ny - 1)
    di, dj = np.clip(ihi, 0, nx - 1), np.clip(jhi, 0, ny - 1)
    top = grid.top_m
    above = ((z > top[ci, cj] + margin_m) & (z > top[ci, dj] + margin_m) & (z > top[di, cj] + margin_m)
             & (z > top[di, dj] + margin_m))
    bad = np.bincount(seg, weights=(outside | ~above).astype(float), minlength=n) > 0
    return ok & ~bad


def _farthest_seen(grid: Grid, pts: np.ndarray, anchor: int, j: int, last: int, margin_m: float) -> int:
    """From vertex j, the last vertex up to ``last`` that ``pts[anchor]`` sees over clear segments to every
    one before it: j advances while anchor → j + 1 is clear (tested in growing batches)."""
    window = 4
    while j < last:
        targets = np.arange(j + 1, min(last, j + window) + 1)
        clear = segments_clear(grid, np.broadcast_to(pts[anchor], (len(targets), 3)), pts[targets],
                               margin_m=margin_m)
        if not clear.all():
            return j + int(np.argmin(clear))
        j, window = int(targets[-1]), 2 * window
    return j


def _collinear(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    """b lies on the segment a → c (same direction), up to rounding."""
    ab, bc = b - a, c - b
    scale = max(np.linalg.norm(ab) * np.linalg.norm(bc), 1e-300)
    return bool(np.linalg.norm(np.cross(ab, bc)) <= 1e-9 * scale and np.dot(ab, bc) > 0)


def smooth_path(grid: Grid, cells, *, margin_m: float = 0.0) -> np.ndarray:
    """Few straight segments flying the grid path ``cells``, (K, 3) float local metres.

    Line-of-sight shortcutting over the path's cube centres (string pulling in the spirit
    of Theta*), a vertex-removal pass and a collinear merge; every segment satisfies
    :func:`segment_is_clear`.  The first/last points are the centres of the first/last
    cells.  Raises :class:`~gcs.errors.SafetyError` if a step of the input path itself
    is not clear (a blocked cube, or a diagonal that cuts a corner).
    """
    c = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
    if c.shape[0] == 0:
        raise ValueError("smooth_path: empty path")
    shape = np.array(grid.shape)
    if np.any(c < 0) or np.any(c >= shape):
        bad = c[np.flatnonzero(np.any((c < 0) | (c >= shape), axis=1))[0]]
        raise SafetyError(f"path cell {tuple(map(int, bad))} is outside the grid {grid.shape}")
    keep = np.ones(len(c), dtype=bool)
    keep[1:] = np.any(c[1:] != c[:-1], axis=1)              # drop repeated cells
    c = c[keep]
    pts = cell_centres(grid, c)
    if len(pts) == 1:
        return pts
    steps = segments_clear(grid, pts[:-1], pts[1:], margin_m=margin_m)
    if not steps.all():
        s = int(np.argmin(steps))
        raise SafetyError(f"grid path step {s} from cell {tuple(map(int, c[s]))} to "
                          f"{tuple(map(int, c[s + 1]))} enters an obstacle's clearance zone, "
                          "a no-fly zone or leaves the band: plan it on the free cubes")
    out, anchor, last = [0], 0, len(pts) - 1
    while anchor < last:
        j = _farthest_seen(grid, pts, anchor, anchor + 1, last, margin_m)
        out.append(j)
        anchor = j
    poly = [pts[k] for k in out]
    changed = True
    while changed and len(poly) > 2:                        # drop vertices whose neighbours see each other
        changed = False
        k = 1
        while k < len(poly) - 1:
            if _collinear(poly[k - 1], poly[k], poly[k + 1]) or \
                    segment_is_clear(grid, poly[k - 1], poly[k + 1], margin_m=margin_m):
                del poly[k]
                changed = True
            else:
                k += 1
    return np.array(poly, dtype=float)
