"""A site built to trap a greedy heuristic: a U-shaped wall between home and an HP, open towards home.

Greedy descent of the Manhattan (or straight-line) distance runs into the U's pocket; the
shortest path goes round an arm.  The wall spans every layer of the band (a building above
it), so there is no way over it.  Used by the tests and ``bench/bench_qlearning.py``.
"""

from __future__ import annotations

import numpy as np

from ..grid import Grid
from .convergence import Scenario


def trap_grid(nx: int = 40, ny: int = 31, nz: int = 4, cell_m: float = 20.0) -> Grid:
    """``nx × ny × nz`` cubes of Δl = ``cell_m``: a U of walls, base at i = 26 (j = 6..24),
    arms along j = 6 and j = 24 from i = 12 to the base, open to the west (home's side)."""
    blocked = np.zeros((nx, ny, nz), dtype=bool)
    blocked[26, 6:25, :] = True
    blocked[12:27, 6, :] = True
    blocked[12:27, 24, :] = True
    top = np.where(blocked.any(axis=2), np.inf, -np.inf)
    z = 120.0 + cell_m * np.arange(nz)
    for a in (blocked, top, z):
        a.flags.writeable = False
    return Grid(0.0, 0.0, cell_m, z, top, blocked)


def trap_scenario() -> Scenario:
    """Home west of the U's mouth, one HP east of its base, one layer up: home → HP → home."""
    grid = trap_grid()
    stops = np.array([(4, 15, 0), (34, 15, 1), (4, 15, 0)], dtype=np.int64)
    return Scenario(grid, stops)
