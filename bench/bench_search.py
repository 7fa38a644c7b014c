"""Benchmark: exact shortest paths, HP order and smoothing (gcs.trajectory.search/tour/smooth).

Prints, for a 100 × 100 × 4 grid (2 km × 2 km at Δl = 20 m) and a 300 × 300 × 4 grid
(6 km × 6 km, the issue's large site), with seeded random buildings:
graph build time and size, Dijkstra time per source (6- and 26-connected), one
shortest path, the 13 × 13 cost matrix for home + 12 HPs, smoothing of the longest leg;
then Held-Karp and heuristic times for 10, 12, 15 HPs, and peak memory.

Run from the repository root:  python bench/bench_search.py
"""

from __future__ import annotations

import os
import resource
import sys
import time
import tracemalloc

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from gcs.grid import Grid  # noqa: E402
from gcs.trajectory.search import cube_graph, distances_from, pairwise_costs, shortest_path  # noqa: E402
from gcs.trajectory.smooth import cell_centres, polyline_length_m, smooth_path  # noqa: E402
from gcs.trajectory.tour import held_karp, heuristic_tour  # noqa: E402

CELL_M = 20.0
Z_M = np.array([120.0, 140.0, 160.0, 180.0])


def city(n: int, seed: int = 0, share: float = 0.08) -> Grid:
    """n × n × 4 grid with seeded rectangular buildings (heights 10–200 m, +10 m clearance)."""
    rng = np.random.default_rng(seed)
    top = np.full((n, n), -np.inf)
    for _ in range(int(share * n * n / 4)):
        i, j = rng.integers(0, n, 2)
        w, h = rng.integers(1, 4, 2)
        top[i:i + w, j:j + h] = np.maximum(top[i:i + w, j:j + h], rng.uniform(10, 200) + 10.0)
    top[:2, :2] = -np.inf                                     # home corner free
    blocked = top[:, :, None] > (Z_M - CELL_M / 2)[None, None, :]
    return Grid(x0=0.0, y0=0.0, cell_m=CELL_M, z_m=Z_M, top_m=top, blocked=blocked)


def timed(fn, repeat=1):
    """Median wall time (s) of ``repeat`` calls and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def peak_mb(fn):
    """Peak numpy/Python allocation (MB, tracemalloc) while running fn."""
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def bench_grid(n: int) -> None:
    grid = city(n)
    free = grid.free
    print(f"\n== {n} x {n} x 4 grid ({n * CELL_M / 1000:.0f} km x {n * CELL_M / 1000:.0f} km at "
          f"{CELL_M:.0f} m), {free.sum():,} free cubes")
    rng = np.random.default_rng(1)
    fc = np.argwhere(free)
    sources = fc[rng.choice(len(fc), 10, replace=False)]
    for conn in (6, 26):
        t_build, g = timed(lambda: cube_graph(free, conn))
        csr_mb = (g.csr.data.nbytes + g.csr.indices.nbytes + g.csr.indptr.nbytes) / 2**20
        print(f"  {conn:2d}-connected: graph build {t_build * 1e3:7.1f} ms, {g.csr.nnz:,} directed edges, "
              f"CSR {csr_mb:.1f} MB")
        per = [timed(lambda s=s: distances_from(g, s))[0] for s in sources]
        print(f"      Dijkstra per source (median of 10): {np.median(per) * 1e3:7.1f} ms")
        a, b = (0, 0, 3), tuple(fc[-1])
        t_path, path = timed(lambda: shortest_path(g, a, b), repeat=3)
        print(f"      shortest_path corner to corner: {t_path * 1e3:7.1f} ms, {len(path) - 1} steps")
        hps = fc[rng.choice(len(fc), 12, replace=False)]
        cells = np.vstack([[0, 0, 0], hps])
        t_pc, _ = timed(lambda: pairwise_costs(g, cells))
        print(f"      pairwise_costs home + 12 HPs (13 Dijkstras): {t_pc * 1e3:7.1f} ms")
        t_sm, poly = timed(lambda: smooth_path(grid, path))
        print(f"      smooth_path of that path: {t_sm * 1e3:7.1f} ms, {len(path)} cells -> {len(poly)} points, "
              f"{polyline_length_m(cell_centres(grid, path)):.0f} m -> {polyline_length_m(poly):.0f} m")
    mb = peak_mb(lambda: pairwise_costs(cube_graph(free, 6), np.vstack([[0, 0, 0], fc[:12]])))
    print(f"  peak allocation, 6-connected graph build + 13 Dijkstras: {mb:.1f} MB")


def bench_tour() -> None:
    print("\n== HP order (random points, Euclidean costs)")
    rng = np.random.default_rng(2)
    for m in (10, 12, 15):
        pts = rng.random((m + 1, 2)) * 6000
        c = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        t_hk, hk = timed(lambda: held_karp(c), repeat=5)
        t_h, h = timed(lambda: heuristic_tour(c), repeat=5)
        mb = peak_mb(lambda: held_karp(c))
        print(f"  {m:3d} HPs: Held-Karp {t_hk * 1e3:8.2f} ms (peak {mb:5.1f} MB), heuristic "
              f"{t_h * 1e3:7.2f} ms, heuristic/exact = {h.cost / hk.cost:.4f}")
    for m in (30, 60):
        pts = rng.random((m + 1, 2)) * 6000
        c = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        t_h, _ = timed(lambda: heuristic_tour(c))
        print(f"  {m:3d} HPs: heuristic {t_h * 1e3:8.1f} ms")


def main() -> None:
    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs")
    bench_grid(100)
    bench_grid(300)
    bench_tour()
    print(f"\nprocess peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
