"""Benchmark: voxel-grid build time (best of 3) and peak memory, eq. (1)-(2).

Run from the repository root:  ``python bench/bench_grid.py``

1. the paper's site (2000 m x 2000 m, Δl = 20 m, band 120-180 m):
   ``examples/paper_site.geojson`` if present, else a seeded synthetic
   equivalent (60 rotated box buildings, 10-200 m tall, one no-fly zone);
2. Kawasaki real buildings: ``examples/kawasaki_site.geojson`` (pybdshadow
   ``bd_demo.json``, 1,374 footprints, BSD-3, see NOTICE; built by
   ``examples/make_kawasaki_site.py``): Δl = 10 m, band 30-100 m, area = the
   footprints' bounding box, 50 GUs, one 60 m no-fly disc.

Peak memory is Python-level (tracemalloc: numpy arrays and shapely objects'
Python side; GEOS's C heap is not traced) and the process's max RSS.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import shapely
from shapely.affinity import rotate
from shapely.geometry import Point, box

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.config import GridConfig                        # noqa: E402
from gcs.geo import LocalFrame                           # noqa: E402
from gcs.grid import build_grid, estimate_grid_bytes     # noqa: E402
from gcs.site import NoFlyZone, Obstacle, Site, load_site  # noqa: E402

PAPER_SITE = ROOT / "examples" / "paper_site.geojson"
KAWASAKI = ROOT / "examples" / "kawasaki_site.geojson"


def synthetic_paper_site(seed: int = 0) -> Site:
    """2000 m x 2000 m area with seeded random buildings and one no-fly zone (local metres)."""
    rng = np.random.default_rng(seed)
    obstacles = []
    for n in range(60):
        x, y = rng.uniform(0, 1900, 2)
        w, h = rng.uniform(15, 120, 2)
        fp = rotate(box(x, y, x + w, y + h), rng.uniform(0, 90), origin="centroid")
        obstacles.append(Obstacle(index=n, footprint=fp, height_m=float(rng.uniform(10, 200))))
    nofly = (NoFlyZone(index=60, footprint=Point(1500, 500).buffer(150)),)
    return Site(source="synthetic-paper-site", frame=LocalFrame(35.0, 139.0), home_lat=35.0, home_lon=139.0,
                area=box(0, 0, 2000, 2000), users=np.zeros((0, 2)), user_ids=(),
                obstacles=tuple(obstacles), nofly=nofly)


def measure(label: str, site: Site, cfg: GridConfig) -> None:
    """Print best-of-3 build time, shapes and peak memory of build_grid(site, cfg)."""
    times = []
    for _ in range(3):
        t = time.perf_counter()
        grid = build_grid(site, cfg)
        times.append(time.perf_counter() - t)
    tracemalloc.start()
    build_grid(site, cfg)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    nx, ny, nz = grid.shape
    print(f"{label}: {len(site.obstacles)} obstacles, {len(site.nofly)} no-fly, Δl {cfg.cell_m:g} m, "
          f"band {cfg.alt_min_m:g}-{cfg.alt_max_m:g} m, grid {nx} x {ny} x {nz} = {nx * ny * nz:,} cubes, "
          f"{grid.blocked.mean():.1%} blocked")
    print(f"  build best of 3: {min(times) * 1e3:.1f} ms (all: {', '.join(f'{t * 1e3:.1f}' for t in times)})")
    print(f"  peak traced memory during build: {peak / 2 ** 20:.2f} MiB; grid arrays {grid.nbytes() / 2 ** 20:.2f}"
          f" MiB; estimate incl. planner {estimate_grid_bytes(nx, ny, nz) / 2 ** 20:.2f} MiB")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> None:
    print(f"machine: {os.cpu_count()} CPUs ({len(os.sched_getaffinity(0))} usable), {cpu_model()}, "
          f"Python {platform.python_version()}, numpy {np.__version__}, shapely {shapely.__version__}")
    if PAPER_SITE.exists():
        site, label = load_site(PAPER_SITE, users=None if _has_users(PAPER_SITE) else 100), PAPER_SITE.name
    else:
        site, label = synthetic_paper_site(), "synthetic paper site (examples/paper_site.geojson absent)"
    measure(label, site, GridConfig())
    t = time.perf_counter()
    kawa = load_site(KAWASAKI)
    load_s = time.perf_counter() - t
    print(f"Kawasaki site read, parsed and projected in {load_s * 1e3:.0f} ms")
    measure(KAWASAKI.name, kawa,
            dataclasses.replace(GridConfig(), cell_m=10.0, alt_min_m=30.0, alt_max_m=100.0))
    print(f"process max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


def _has_users(path: Path) -> bool:
    feats = json.loads(path.read_text(encoding="utf-8")).get("features", [])
    return any((f.get("properties") or {}).get("role") == "user" for f in feats)


if __name__ == "__main__":
    main()
