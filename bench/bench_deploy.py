"""Benchmark: HP selection (Algorithm 1 and the coverage methods) — HPs needed and time per instance.

Run from the repository root:  ``python bench/bench_deploy.py [--seeds S]``

1. Fig. 3 scenarios, grid-free (:func:`gcs.deploy.select_hps_free`, fewest N
   reaching Υ_Th = 0.9): 2000 m x 2000 m, r_s = 500 m, M ∈ {30 … 50}, seeds
   0 … S−1 (default 20).  Prints, per method, the mean and max N and the mean
   and max wall time of one search.  This is the measurement behind the
   default ``deploy.method``.
2. The same scenarios on the paper's grid (:func:`gcs.deploy.select_hps`):
   100 x 100 x 4 cubes of 20 m, band 120–180 m, 40 seeded box buildings
   (30–200 m) and a 300 m no-fly square; HPs on free cube centres.
3. Scaling: the 207 real Los Angeles traffic sensors (DCRNN,
   ``graph_sensor_locations.csv``, MIT) as GUs over their 33 km x 20 km
   bounding box on a 50 m grid (262,000 columns), r_s = 500 m, up to 200 HPs.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.config import DeployConfig  # noqa: E402
from gcs.deploy import select_hps, select_hps_free  # noqa: E402
from gcs.errors import GcsError  # noqa: E402
from gcs.experiments.coverage import USERS, paper_users  # noqa: E402
from gcs.grid import Grid  # noqa: E402

METHODS = ("kmeans", "greedy", "exact")
LA_SENSORS = Path(__file__).resolve().parents[2] / "shared" / "data" / "ground_users" / "graph_sensor_locations.csv"


def paper_grid(seed: int = 0) -> Grid:
    """A 2000 m x 2000 m, Δl = 20 m grid with random box buildings and one no-fly square."""
    rng = np.random.default_rng(seed)
    nx = ny = 100
    z = np.array([120.0, 140.0, 160.0, 180.0])
    top = np.full((nx, ny), -np.inf)
    for _ in range(40):
        i, j = rng.integers(0, nx - 6, 2)
        w, d = rng.integers(2, 7, 2)
        top[i:i + w, j:j + d] = np.maximum(top[i:i + w, j:j + d], rng.uniform(30, 200) + 10.0)
    top[60:75, 20:35] = np.inf
    blocked = top[:, :, None] > (z - 10.0)[None, None, :]
    return Grid(x0=0.0, y0=0.0, cell_m=20.0, z_m=z, top_m=top, blocked=blocked)


def run_case(label, fn, methods, instances):
    print(f"\n{label}")
    print(f"{'method':<8} {'runs':>5} {'mean N':>7} {'max N':>6} {'mean s':>8} {'max s':>8} {'failed':>6}")
    for method in methods:
        ns, ts, failed = [], [], 0
        for inst in instances:
            t = time.perf_counter()
            try:
                dep = fn(method, *inst)
            except GcsError:
                failed += 1
                continue
            ts.append(time.perf_counter() - t)
            ns.append(dep.n_hps)
        if ns:
            print(f"{method:<8} {len(ns):>5} {np.mean(ns):>7.2f} {max(ns):>6d} {np.mean(ts):>8.4f} "
                  f"{max(ts):>8.4f} {failed:>6d}")
        else:
            print(f"{method:<8} {0:>5} {'-':>7} {'-':>6} {'-':>8} {'-':>8} {failed:>6d}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    args = ap.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, numpy {np.__version__}")
    select_hps_free(paper_users(30, 0), 500.0, None, DeployConfig(method="kmeans"), 0)  # warm-up imports
    inst = [(paper_users(m, s), s) for m in USERS for s in range(args.seeds)]
    run_case("1. Fig. 3 scenarios, grid-free, fewest N with Υ >= 0.9",
             lambda method, u, s: select_hps_free(u, 500.0, None, DeployConfig(method=method), s),
             METHODS, inst)
    grid = paper_grid()
    run_case("2. Fig. 3 scenarios on a 100 x 100 x 4 grid with buildings and a no-fly zone (HPs at 150 m)",
             lambda method, u, s: select_hps(u, grid, 500.0, 150.0, DeployConfig(method=method), s),
             METHODS, inst)
    if LA_SENSORS.exists():
        from gcs.geo import LocalFrame
        a = np.loadtxt(LA_SENSORS, delimiter=",", skiprows=1, usecols=(2, 3))
        frame = LocalFrame(float(a[:, 0].mean()), float(a[:, 1].mean()))
        e, n = frame.to_local(a[:, 1], a[:, 0])
        users = np.column_stack([e, n])
        x0, y0 = users.min(axis=0) - 500.0
        nx, ny = (np.ceil((users.max(axis=0) + 500.0 - (x0, y0)) / 50.0)).astype(int)
        z = np.array([120.0, 170.0])
        top = np.full((nx, ny), -np.inf)
        big = Grid(x0=float(x0), y0=float(y0), cell_m=50.0, z_m=z, top_m=top,
                   blocked=np.zeros((nx, ny, 2), bool))
        cfg = dict(max_hps=200)
        run_case(f"3. {len(users)} LA sensors on a {nx} x {ny} x 2 grid of 50 m, r_s = 500 m",
                 lambda method, u, s: select_hps(u, big, 500.0, 120.0, DeployConfig(method=method, **cfg), s),
                 METHODS, [(users, 0)])


if __name__ == "__main__":
    main()
