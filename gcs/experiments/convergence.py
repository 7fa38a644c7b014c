"""Fig. 4 of the paper: steps per episode of qlearning, qlutp and qlutp* on the paper's scenario.

``gcs experiment convergence --out DIR [--seeds S]`` writes
``DIR/convergence.csv`` (columns exactly ``method,seed,leg,episode,steps``: the
steps taken in each training episode, episodes counted from 1, and one row per
leg with method ``exact`` at episode 0 whose steps are the exact optimum, so the
curves can be checked against it) and ``DIR/convergence.png`` (median and
interquartile range over seeds and legs, per method, log scale), atomically.

Scenario seed s (:func:`paper_legs`) runs the project's own pipeline on the
paper's Section IV set-up: :func:`gcs.scenario.paper_scenario` (2000 m × 2000 m,
40 GUs from a PPP, random buildings below / inside / above the band, no-fly
zones; seed s) → grid at Δl = 20 m, band 120–180 m (100 × 100 × 4 cubes) →
6 HPs by K-means (Algorithm 1, r_s = 500 m, 150 m → the 140 m layer) → the exact
HP order (Held-Karp on 6-connected costs) → 7 legs home → HPs → home, home
being the free lowest-layer cube nearest the home point.
"""

from __future__ import annotations

import argparse
import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import DeployConfig, GridConfig, TrajectoryConfig
from ..errors import UnreachableError
from ..grid import Grid
from ..output import write_atomic
from ..progress import ProgressBar
from ._args import add_out_flags, check_seeds, reserve_out, trajectory_config
from ._parallel import add_parallel_args, run_tasks

from ..trajectory.qlearning import PAPER_FIGURE_METHODS as METHODS, LegResult, train_leg

CSV_COLUMNS = ("method", "seed", "leg", "episode", "steps")
RADIUS_M = 500.0       # the paper's coverage radius r_s
ALTITUDE_M = 150.0     # swarm altitude used for the HPs' layer
N_HPS = 6              # the paper's N (Section IV)


@dataclass(frozen=True)
class Scenario:
    """A grid and the visiting order of its cubes: legs are consecutive pairs of ``stops``."""

    grid: Grid
    stops: np.ndarray   # (N + 2, 3) int: home, HPs in visiting order, home

    @property
    def legs(self) -> list[tuple[tuple[int, int, int], tuple[int, int, int]]]:
        s = [tuple(int(v) for v in c) for c in self.stops]
        return list(zip(s[:-1], s[1:]))


def paper_legs(seed: int, *, users: int = 40, n_hps: int = N_HPS, side_m: float = 2000.0,
               buildings: int = 60, cell_m: float = 20.0) -> Scenario:
    """The paper's scenario for ``seed``: grid, home cube, ``n_hps`` K-means HPs in exact tour order.

    Site from :func:`gcs.scenario.paper_scenario`, grid from :func:`gcs.grid.build_grid`,
    HPs from :func:`gcs.deploy.select_hps` (kmeans, N fixed), order from
    :func:`gcs.trajectory.tour.order_hps` on exact 6-connected costs.
    """
    from ..deploy import select_hps
    from ..grid import build_grid
    from ..scenario import paper_scenario
    from ..site import parse_site
    from ..trajectory.search import cube_graph, pairwise_costs
    from ..trajectory.tour import order_hps

    collection = paper_scenario(users=users, seed=seed, buildings=buildings, side_m=side_m)
    site = parse_site(collection, source=f"paper scenario (seed {seed})")
    grid = build_grid(site, GridConfig(cell_m=cell_m))
    dep = select_hps(site.users, grid, RADIUS_M, ALTITUDE_M, DeployConfig(hps=n_hps, method="kmeans"), seed,
                     enforce_threshold=False)
    nodes = np.vstack([np.array([home_cell(grid)], dtype=np.int64), np.asarray(dep.cells, dtype=np.int64)])
    tour = order_hps(pairwise_costs(cube_graph(grid, 6), nodes), closed=True)
    order = [int(v) for v in tour.order] + [0]
    return Scenario(grid, nodes[order])


def home_cell(grid: Grid, east_m: float = 0.0, north_m: float = 0.0) -> tuple[int, int, int]:
    """Free cube of the lowest layer nearest (east, north) (home is the frame's origin)."""
    i0, j0 = (int(v) for v in grid.cell_of(east_m, north_m))
    free = ~grid.blocked[:, :, 0]
    ii, jj = np.nonzero(free)
    if len(ii) == 0:
        raise UnreachableError("paper scenario: the lowest layer has no free cube for home")
    n = int(np.argmin((ii - i0) ** 2 + (jj - j0) ** 2))
    return int(ii[n]), int(jj[n]), 0


def leg_seed(seed: int, leg: int) -> int:
    """Learner seed of leg ``leg`` for experiment seed ``seed`` (independent streams)."""
    return int(np.random.default_rng([int(seed), int(leg), 0x9E37]).integers(0, 2**31 - 1))


def train_scenario(scn: Scenario, cfg: TrajectoryConfig, method: str, seed: int,
                   on_leg: Callable[[int, int], None] | None = None) -> list[LegResult]:
    """Train every leg of ``scn`` with ``method``; ``on_leg(done, total)`` after each leg."""
    legs = scn.legs
    out = []
    for li, (a, b) in enumerate(legs):
        out.append(train_leg(scn.grid, a, b, cfg, method, leg_seed(seed, li)))
        if on_leg is not None:
            on_leg(li + 1, len(legs))
    return out


def seed_rows(seed: int, cfg: TrajectoryConfig, methods=METHODS) -> list[tuple]:
    """Rows of scenario ``seed``: one ``exact`` row per leg at episode 0 (steps = the optimum),
    then (method, seed, leg, episode, steps) for episodes 1..E of every method."""
    scn = paper_legs(seed)
    rows: list[tuple] = []
    exact: dict[int, int] = {}
    for method in methods:
        for li, res in enumerate(train_scenario(scn, cfg, method, seed)):
            exact[li] = res.optimal_steps
            rows.extend((method, seed, li, ep + 1, int(s)) for ep, s in enumerate(res.steps_per_episode))
    return [("exact", seed, li, 0, steps) for li, steps in sorted(exact.items())] + rows


def _seed_task(task: tuple) -> list[tuple]:
    seed, cfg, methods = task
    return seed_rows(seed, cfg, methods)


def convergence_rows(seeds: int, cfg: TrajectoryConfig, methods=METHODS, *, jobs: int = 1,
                     dask: str | None = None, bar: ProgressBar | None = None) -> list[tuple]:
    """Rows of Fig. 4 for scenario seeds 0..seeds−1 (see :func:`seed_rows`), one task per seed,
    serially or in parallel (:func:`gcs.experiments._parallel.run_tasks`; the same rows either way)."""
    tasks = [(seed, cfg, tuple(methods)) for seed in range(seeds)]
    return [row for rows in run_tasks(_seed_task, tasks, jobs=jobs, dask=dask, bar=bar) for row in rows]


def write_csv(path: Path, rows: list[tuple]) -> None:
    """Write the rows with header ``method,seed,leg,episode,steps`` atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    w.writerows(rows)
    _atomic_write(path, buf.getvalue().encode("utf-8"))


def plot(path: Path, rows: list[tuple], episodes: int) -> None:
    """Steps vs episode: median and IQR over seeds and legs per method, the exact optimum dotted (atomic PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    methods = [m for m in dict.fromkeys(r[0] for r in rows) if m != "exact"]
    ep_axis = np.arange(1, episodes + 1)
    for m in methods:
        per = {}
        for meth, seed, leg, ep, steps in rows:
            if meth == m:
                per.setdefault((seed, leg), np.zeros(episodes))[ep - 1] = steps
        data = np.array(list(per.values()))
        q1, med, q3 = np.percentile(data, [25, 50, 75], axis=0)
        line, = ax.plot(ep_axis, med, label=f"{m} (median)", linewidth=2 if m == "qlutp*" else 1.2)
        ax.fill_between(ep_axis, q1, q3, alpha=0.25, color=line.get_color(), linewidth=0)
    optimum = [r[4] for r in rows if r[0] == "exact"]
    if optimum:
        ax.axhline(float(np.median(optimum)), color="black", linestyle=":", linewidth=1.5,
                   zorder=4, label="exact optimum (BFS, median)")
    ax.set_yscale("log")
    ax.set_xlabel("episode")
    ax.set_ylabel("steps in the episode")
    ax.set_title("Convergence on the paper's scenario (median, IQR over seeds × legs)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="center left", bbox_to_anchor=(0.01, 0.4), fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    _atomic_write(path, buf.getvalue())


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, data)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``convergence`` under ``gcs experiment``."""
    p = subparsers.add_parser("convergence", help="Fig. 4: steps per episode of qlearning, qlutp, qlutp*",
                              description="Train every leg of the paper's scenario (7 legs per seed) with "
                              "qlearning, qlutp and qlutp* and write DIR/convergence.csv (method,seed,leg,episode,"
                              "steps) and DIR/convergence.png (steps per episode, median and IQR).")
    add_out_flags(p)
    p.add_argument("--seeds", type=int, default=10, metavar="S", help="scenario seeds 0..S-1 (default 10)")
    p.add_argument("--episodes", type=int, default=None, metavar="E", help="episode budget (default 40)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the convergence experiment and write DIR/convergence.csv and DIR/convergence.png."""
    check_seeds(args)
    cfg = trajectory_config(args)
    with reserve_out(args, "convergence", ("convergence.csv", "convergence.png")) as tmp:
        bar = ProgressBar("convergence", args.seeds, "seeds", quiet=getattr(args, "quiet", False), eta=True)
        rows = convergence_rows(args.seeds, cfg, jobs=args.jobs, dask=args.dask, bar=bar)
        bar.close()
        write_csv(tmp / "convergence.csv", rows)
        plot(tmp / "convergence.png", rows, cfg.episodes)
    out = Path(args.out)
    if not getattr(args, "quiet", False):
        print(f"wrote {out / 'convergence.csv'} ({len(rows)} rows) and {out / 'convergence.png'}")
    return 0
