"""Voxel grid of the airspace, eq. (1)-(2).

Horizontal cube centres are ``x0 + (i + 0.5)·Δl`` (east) and ``y0 + (j + 0.5)·Δl``
(north) over the area's bounding box plus a margin, ``N = ceil(L / Δl)`` per
axis (eq. 1).  Vertically the grid holds only the usable layers: centres at
``alt_min + k·Δl`` for k = 0 … N_z−1, every centre inside [alt_min, alt_max]
(L_z = alt_max − alt_min + Δl, so N_z = ceil(L_z / Δl) as eq. (1) gives; the
paper's 120–180 m band at Δl = 20 m gives 4 layers: 120, 140, 160, 180 m).

Occupancy (the collision flag L_ob of eq. 2) is stored as a 2D *ceiling*
``top_m[i, j]``: the highest altitude, clearance included, of anything standing
over cell (i, j) (``+inf`` under a no-fly zone, ``-inf`` where nothing stands);
cube (i, j, k) is blocked iff ``top_m[i, j] > bottom of layer k``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """The discretised airspace; arrays are read-only."""

    x0: float                 # east of the grid's south-west corner (m, local frame)
    y0: float                 # north of the grid's south-west corner (m)
    cell_m: float             # Δl
    z_m: np.ndarray           # (nz,) layer centre altitudes (m above home), ascending
    top_m: np.ndarray         # (nx, ny) ceiling incl. clearance (m); -inf free, +inf no-fly
    blocked: np.ndarray       # (nx, ny, nz) bool, True = cube not to be entered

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
