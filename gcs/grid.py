"""Voxel grid of the airspace, eq. (1)-(2).

Horizontal cube centres are ``x0 + (i + 0.5)·Δl`` (east) and ``y0 + (j + 0.5)·Δl``
(north) over the area's bounding box grown by ``margin_m + extra_margin_m`` on
every side, ``N = ceil(L / Δl)`` per axis (eq. 1; a quotient within 0.1 % of a
cell above a whole number is taken as that number, so the centimetre of
projection round-off at the corners of a 2 km area adds no column: the far
edge of the grid may then fall ≤ 0.1 % of a cell short of the bounding box).
Vertically the grid holds only the usable layers: centres at
``alt_min + k·Δl`` for k = 0 … N_z−1, every centre inside [alt_min, alt_max],
i.e. ``N_z = floor((alt_max − alt_min) / Δl) + 1`` — eq. (1)'s
``ceil(L_z / Δl)`` with ``L_z = alt_max − alt_min + Δl`` when the band is a whole
number of cells (the paper's 120–180 m band at Δl = 20 m gives 4 layers:
120, 140, 160, 180 m).

Occupancy (the collision flag L_ob of eq. 2) is stored as a 2D *ceiling*
``top_m[i, j]``: the highest ``height_m + clearance_m`` of the obstacles whose
footprint, dilated by ``clearance_m``, meets the cell's square footprint
(touching counts); ``+inf`` where a no-fly zone dilated by the clearance meets
it; ``-inf`` where nothing does.  Cube (i, j, k) is blocked iff
``top_m[i, j] > z_k − Δl/2`` (the ceiling is above the cube's bottom face).  So
every point of a free cube is at least ``clearance_m`` from every obstacle,
horizontally or vertically: conservative.  The dilation polygon circumscribes
the true rounded offset (buffer distance ``clearance / cos(π / 4q)`` for ``q``
segments per quarter circle), so polygonal arcs never cut inside it.

Memory (:func:`estimate_grid_bytes`): ``blocked`` is 1 byte per cube and
``top_m`` 8 bytes per column; a planner over the grid needs about
:data:`PLANNER_BYTES_PER_CUBE` more per cube, the peak measured while training
a QLUTP leg (``bench/bench_qlearning.py``): the six-action float64 Q-table
(eq. 17-19, 48 B), the int32 transition table (24 B), the potential and BFS
fields (16 B), and the temporaries of the exact search.  Grids estimated above
``grid.max_memory_mb`` are refused before anything is allocated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from .config import GridConfig
from .errors import ConfigError, GridTooLargeError, SiteError

PLANNER_BYTES_PER_CUBE = 130                  # measured peak of one QLUTP leg's training, per cube
_QUAD_SEGS = 8                                # buffer segments per quarter circle
_CHUNK = 1 << 17                              # candidate cells tested per vectorised batch
_EPS = 1e-9
_FLOOR_ROOM_M = 1e-6                          # a cube centre exactly alt_min above the ground passes


@dataclass(frozen=True)
class Grid:
    """The discretised airspace; arrays are read-only."""

    x0: float                 # east of the grid's south-west corner (m, local frame)
    y0: float                 # north of the grid's south-west corner (m)
    cell_m: float             # Δl
    z_m: np.ndarray           # (nz,) layer centre altitudes (m above home), ascending
    top_m: np.ndarray         # (nx, ny) ceiling incl. clearance (m); -inf free, +inf no-fly
    blocked: np.ndarray       # (nx, ny, nz) bool, True = cube not to be entered
    roof_m: np.ndarray | None = None   # (nx, ny) over terrain: the band's top above the cell's lowest ground

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.blocked.shape

    @property
    def free(self) -> np.ndarray:
        return ~self.blocked

    def centre(self, i, j, k):
        """Cube centre (east, north, up) in metres for integer indices (arrays allowed)."""
        i, j, k = np.asarray(i), np.asarray(j), np.asarray(k)
        return (self.x0 + (i + 0.5) * self.cell_m, self.y0 + (j + 0.5) * self.cell_m, self.z_m[k])

    def cell_of(self, east, north):
        """Horizontal indices (i, j) of the cells containing (east, north); may be out of range."""
        i = np.floor((np.asarray(east, dtype=float) - self.x0) / self.cell_m).astype(int)
        j = np.floor((np.asarray(north, dtype=float) - self.y0) / self.cell_m).astype(int)
        return i, j

    def layer_of(self, alt_m: float) -> int:
        """Index of the layer whose centre is nearest ``alt_m``."""
        return int(np.argmin(np.abs(self.z_m - alt_m)))

    @property
    def x_m(self) -> np.ndarray:
        """(nx,) east coordinates of the cube centres (m)."""
        return self.x0 + (np.arange(self.shape[0]) + 0.5) * self.cell_m

    @property
    def y_m(self) -> np.ndarray:
        """(ny,) north coordinates of the cube centres (m)."""
        return self.y0 + (np.arange(self.shape[1]) + 0.5) * self.cell_m

    def free_mask_layer(self, k: int) -> np.ndarray:
        """(nx, ny) bool: True where cube (i, j, k) of layer ``k`` may be entered."""
        return ~self.blocked[:, :, k]

    def in_bounds(self, i, j, k):
        """True where integer indices (arrays allowed) lie inside the grid."""
        i, j, k = np.asarray(i), np.asarray(j), np.asarray(k)
        nx, ny, nz = self.shape
        return (i >= 0) & (i < nx) & (j >= 0) & (j < ny) & (k >= 0) & (k < nz)

    def is_free(self, i, j, k):
        """True where (i, j, k) is inside the grid and not blocked (arrays allowed; L_ob = 0 of eq. 2)."""
        i, j, k = np.asarray(i), np.asarray(j), np.asarray(k)
        ok = self.in_bounds(i, j, k)
        nx, ny, nz = self.shape
        out = ~self.blocked[np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1), np.clip(k, 0, nz - 1)]
        return ok & out

    def nbytes(self) -> int:
        """Bytes held by the grid's arrays."""
        return int(self.blocked.nbytes + self.top_m.nbytes + self.z_m.nbytes)


# ---------------------------------------------------------------- layout, eq. (1)

_COUNT_TOL = 1e-3


def _count(length_m: float, cell_m: float) -> int:
    """ceil(L / Δl), at least 1, ignoring an excess below 0.1 % of a cell (projection round-off)."""
    return max(1, math.ceil(length_m / cell_m - _COUNT_TOL))


def _layers(grid_cfg: GridConfig, cell_m: float) -> np.ndarray:
    """Layer centre altitudes alt_min + k·Δl inside [alt_min, alt_max] (m)."""
    if grid_cfg.alt_min_m > grid_cfg.alt_max_m:
        raise ConfigError(f"grid.alt_min_m = {grid_cfg.alt_min_m:g} m is above grid.alt_max_m = "
                          f"{grid_cfg.alt_max_m:g} m: give a band with alt_min_m <= alt_max_m "
                          "(--alt-min / --alt-max)")
    nz = math.floor((grid_cfg.alt_max_m - grid_cfg.alt_min_m) / cell_m + _EPS) + 1
    return grid_cfg.alt_min_m + np.arange(nz) * cell_m


def _extent(site, grid_cfg: GridConfig, extra_margin_m: float,
            cover=None) -> tuple[float, float, float, float]:
    """(x0, y0, L_x, L_y): south-west corner and size (m) of the bbox of the area (and of ``cover``, the
    launch zone) plus the margins."""
    area = site.area
    if area is None or area.is_empty:
        raise SiteError(f"{site.source}: the area is empty; give one 'area' Polygon with a non-zero extent")
    if extra_margin_m < 0 or not math.isfinite(extra_margin_m):
        raise ConfigError(f"extra_margin_m = {extra_margin_m!r}: a grid margin must be a finite value >= 0 m")
    pad = grid_cfg.margin_m + extra_margin_m
    minx, miny, maxx, maxy = area.bounds
    if cover is not None and not cover.is_empty:
        cx0, cy0, cx1, cy1 = cover.bounds
        minx, miny, maxx, maxy = min(minx, cx0), min(miny, cy0), max(maxx, cx1), max(maxy, cy1)
    return minx - pad, miny - pad, maxx - minx + 2 * pad, maxy - miny + 2 * pad


def estimate_grid_bytes(nx: int, ny: int, nz: int) -> int:
    """Estimated bytes of an nx × ny × nz grid plus a planner over it (see the module docstring).

    ``blocked`` 1 B + planner :data:`PLANNER_BYTES_PER_CUBE` per cube, ``top_m`` 8 B per column.
    """
    nx, ny, nz = int(nx), int(ny), int(nz)
    return nx * ny * nz * (1 + PLANNER_BYTES_PER_CUBE) + nx * ny * 8


def grid_dimensions(site, grid_cfg: GridConfig, *, extra_margin_m: float = 0.0,
                    cover=None) -> tuple[int, int, int]:
    """(N_x, N_y, N_z) of the grid :func:`build_grid` would build, eq. (1); allocates no cubes (over
    terrain the layers span the band over the grid's ground: TerrainError when the DEM does not cover it)."""
    x0, y0, lx, ly = _extent(site, grid_cfg, extra_margin_m, cover)
    c = grid_cfg.cell_m
    nx, ny = _count(lx, c), _count(ly, c)
    if getattr(site, "terrain", None) is None:
        return nx, ny, len(_layers(grid_cfg, c))
    return nx, ny, len(_terrain_layers(grid_cfg, c, _ground(site, grid_cfg, x0, y0, nx, ny)))


def _nice_ceil(x: float) -> float:
    """Round up to 0.5 m below 10 m, 1 m below 100 m, 5 m above."""
    step = 0.5 if x < 10 else 1.0 if x < 100 else 5.0
    return math.ceil(x / step - _EPS) * step


def _suggest_cell_m(lx: float, ly: float, grid_cfg: GridConfig, limit_bytes: float) -> float | None:
    """Smallest 'nice' Δl ≥ the configured one whose grid fits in ``limit_bytes``; None if none ≤ 1000 m."""
    band = grid_cfg.alt_max_m - grid_cfg.alt_min_m

    def size(c: float) -> int:
        nz = math.floor(band / c + _EPS) + 1
        return estimate_grid_bytes(_count(lx, c), _count(ly, c), nz)

    c = grid_cfg.cell_m * (size(grid_cfg.cell_m) / limit_bytes) ** (1 / 3)
    c = _nice_ceil(max(c, grid_cfg.cell_m))
    while size(c) > limit_bytes:
        if c >= 1000.0:
            return None
        c = _nice_ceil(c * 1.05)
    return c


def _check_memory(shape, lx: float, ly: float, grid_cfg: GridConfig) -> None:
    """Raise GridTooLargeError if the estimate of ``shape`` exceeds grid.max_memory_mb."""
    need = estimate_grid_bytes(*shape)
    limit = grid_cfg.max_memory_mb * 2 ** 20
    if need <= limit:
        return
    nx, ny, nz = shape
    hint = _suggest_cell_m(lx, ly, grid_cfg, limit)
    fix = (f"use a coarser cube, e.g. --cell {hint:g} (grid.cell_m), or raise grid.max_memory_mb"
           if hint is not None else "narrow the area or raise grid.max_memory_mb")
    raise GridTooLargeError(
        f"grid of {nx} x {ny} x {nz} cubes at grid.cell_m = {grid_cfg.cell_m:g} m would need about "
        f"{need / 2 ** 20:,.1f} MiB (grid + planner) > grid.max_memory_mb = {grid_cfg.max_memory_mb:g} "
        f"MiB: {fix}")


# ---------------------------------------------------------------- occupancy, eq. (2)

def _dilate(footprints: np.ndarray, clearance_m: float) -> np.ndarray:
    """Footprints grown by ``clearance_m`` (m), circumscribing the exact rounded offset.

    GEOS draws a corner's arc with round(turn / quantum) chords, quantum = π/(2·quad_segs),
    so one chord may span up to 1.5 quanta and sag to cos(3π/(8·quad_segs)) of the radius
    (0.9892 at 8; a 16.75° turn).  Buffering by clearance / cos(3π/(8·quad_segs)) keeps every
    point of the grown outline at least the clearance away (property test in test_grid.py)."""
    if clearance_m <= 0:
        return footprints
    d = clearance_m / math.cos(3.0 * math.pi / (8 * _QUAD_SEGS))
    grown = shapely.buffer(footprints, d, quad_segs=_QUAD_SEGS)
    # GEOS may return an empty shape for a vanishing distance: keep the footprint then
    return np.where(shapely.is_empty(grown), footprints, grown)


def _volumes(site, clearance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Dilated footprints of obstacles and no-fly zones, and their ceilings (m; +inf for no-fly)."""
    obs = [o for o in site.obstacles if o.footprint is not None and not o.footprint.is_empty]
    nfz = [z for z in site.nofly if z.footprint is not None and not z.footprint.is_empty]
    shapes = np.array([o.footprint for o in obs] + [z.footprint for z in nfz], dtype=object)
    values = np.array([o.height_m + clearance_m for o in obs] + [np.inf] * len(nfz), dtype=float)
    if len(shapes):
        shapes = _dilate(shapes, clearance_m)
    return shapes, values


def _raise_ceiling(top: np.ndarray, shapes: np.ndarray, values: np.ndarray,
                   x0: float, y0: float, cell_m: float) -> None:
    """top[i, j] = max(top[i, j], value of every shape meeting cell (i, j)'s square), in place.

    Candidate cells are each shape's bounding box in index space (one cell of
    slack per side), tested in vectorised batches with prepared ``intersects``.
    """
    nx, ny = top.shape
    if len(shapes) == 0:
        return
    b = shapely.bounds(shapes)
    keep = np.isfinite(b).all(axis=1)
    shapes, values, b = shapes[keep], values[keep], b[keep]
    if len(shapes) == 0:
        return
    shapely.prepare(shapes)
    i_lo = np.maximum(np.floor((b[:, 0] - x0) / cell_m).astype(np.int64) - 1, 0)
    i_hi = np.minimum(np.floor((b[:, 2] - x0) / cell_m).astype(np.int64) + 1, nx - 1)
    j_lo = np.maximum(np.floor((b[:, 1] - y0) / cell_m).astype(np.int64) - 1, 0)
    j_hi = np.minimum(np.floor((b[:, 3] - y0) / cell_m).astype(np.int64) + 1, ny - 1)
    ni = np.maximum(i_hi - i_lo + 1, 0)
    nj = np.maximum(j_hi - j_lo + 1, 0)
    counts = ni * nj
    ends = np.cumsum(counts)
    starts = ends - counts
    total = int(ends[-1])
    for start in range(0, total, _CHUNK):
        t = np.arange(start, min(start + _CHUNK, total), dtype=np.int64)
        g = np.searchsorted(ends, t, side="right")
        local = t - starts[g]
        i = i_lo[g] + local // nj[g]
        j = j_lo[g] + local % nj[g]
        xa, ya = x0 + i * cell_m, y0 + j * cell_m
        boxes = shapely.box(xa, ya, xa + cell_m, ya + cell_m)
        hit = shapely.intersects(shapes[g], boxes)
        np.maximum.at(top, (i[hit], j[hit]), values[g[hit]])


def _close_outside(top: np.ndarray, inside, x0: float, y0: float, cell_m: float) -> None:
    """top[i, j] = +inf for every cell whose square does not lie wholly inside ``inside``, in place."""
    nx, ny = top.shape
    shapely.prepare(inside)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    for start in range(0, len(ii), _CHUNK):
        i, j = ii[start:start + _CHUNK], jj[start:start + _CHUNK]
        xa, ya = x0 + i * cell_m, y0 + j * cell_m
        out = ~shapely.covers(inside, shapely.box(xa, ya, xa + cell_m, ya + cell_m))
        top[i[out], j[out]] = np.inf


def _ground(site, grid_cfg: GridConfig, x0: float, y0: float, nx: int, ny: int):
    """Terrain bounds per cell (m above home's ground, gcs/terrain.py): (highest within the clearance,
    raised by the stack depth; highest under the cell; lowest under the cell)."""
    t, grow, depth = site.terrain, site.terrain_grow_m, site.terrain_raise_m
    c = grid_cfg.cell_m
    clear = t.cell_extreme(x0, y0, nx, ny, c, grow + grid_cfg.clearance_m) + depth
    floor = t.cell_extreme(x0, y0, nx, ny, c, grow)
    low = t.cell_extreme(x0, y0, nx, ny, c, grow, highest=False)
    return clear, floor, low


def _terrain_layers(grid_cfg: GridConfig, cell_m: float, ground) -> np.ndarray:
    """Layers alt_min + k·Δl from the band's floor over the lowest ground to its top over the highest."""
    _clear, floor, low = ground
    k0 = math.floor(float(floor.min()) / cell_m + _EPS)
    k1 = math.floor((grid_cfg.alt_max_m - grid_cfg.alt_min_m + float(low.max())) / cell_m + _EPS)
    return grid_cfg.alt_min_m + np.arange(k0, max(k0, k1) + 1) * cell_m


def build_grid(site, grid_cfg: GridConfig, *, extra_margin_m: float = 0.0, cover=None, inside=None) -> Grid:
    """Voxelise ``site`` into a :class:`Grid`, eq. (1)-(2) (layout and blocking rule: module docstring).

    ``cover`` (a shape, local metres) is spanned by the grid too (the launch zone);
    cells not wholly ``inside`` a given shape (the flight boundary) are closed like a no-fly zone.
    With ``site.terrain`` the ground is an obstacle too (ceiling: its highest point within the
    clearance, plus the clearance), the band [alt_min, alt_max] is above the ground (a cube is
    blocked below alt_min over the cell's highest ground and above alt_max over its lowest), and
    the layers span the band over all the ground of the grid.
    Raises :class:`GridTooLargeError` (before allocating) when the estimate
    exceeds ``grid_cfg.max_memory_mb``, naming a Δl that would fit.
    """
    cell = grid_cfg.cell_m
    x0, y0, lx, ly = _extent(site, grid_cfg, extra_margin_m, cover)
    z = _layers(grid_cfg, cell)
    nx, ny = _count(lx, cell), _count(ly, cell)
    ground = _ground(site, grid_cfg, x0, y0, nx, ny) if getattr(site, "terrain", None) is not None else None
    if ground is not None:
        z = _terrain_layers(grid_cfg, cell, ground)
    shape = (nx, ny, len(z))
    _check_memory(shape, lx, ly, grid_cfg)
    top = np.full(shape[:2], -np.inf)
    shapes, values = _volumes(site, grid_cfg.clearance_m)
    _raise_ceiling(top, shapes, values, x0, y0, cell)
    if inside is not None:
        _close_outside(top, inside, x0, y0, cell)
    roof = None
    if ground is not None:
        clear, floor, low = ground
        np.maximum(top, clear + grid_cfg.clearance_m, out=top)
        # a cube is free when its centre is alt_min above the cell's highest ground, but a segment over
        # the cell must be: its ceiling for segments is the band's floor itself (less a rounding room)
        band_floor = floor + grid_cfg.alt_min_m
        blocked = np.maximum(top, band_floor - cell / 2)[:, :, None] > (z - cell / 2)[None, None, :]
        np.maximum(top, band_floor - _FLOOR_ROOM_M, out=top)
        roof = low + grid_cfg.alt_max_m       # the band's top above the lowest ground of the cell
        blocked |= z[None, None, :] > roof[:, :, None] + _EPS
    else:
        blocked = top[:, :, None] > (z - cell / 2)[None, None, :]
    for a in (z, top, blocked) + (() if roof is None else (roof,)):
        a.setflags(write=False)
    return Grid(x0=float(x0), y0=float(y0), cell_m=float(cell), z_m=z, top_m=top, blocked=blocked, roof_m=roof)
