"""Fig. 5 of the paper: tour length of four planners for three HP sets on the paper's scenario.

``gcs experiment trajectory --out DIR [--seeds S]`` writes
``DIR/trajectory.csv`` (columns exactly ``method,hps,seed,steps,length_m,reached``,
one row per planned tour) and ``DIR/trajectory.png`` (mean tour steps and
length per method per N over the reached tours, the reached fraction written
over each bar), atomically.

Scenario seed s, N HPs (:func:`paper_tour`): :func:`gcs.scenario.paper_scenario`
(2000 m × 2000 m, 40 GUs, seed s) → grid at Δl = 20 m, band 120–180 m
(default :class:`~gcs.config.GridConfig`) → N HPs by K-means (Algorithm 1,
r_s = 500 m, the 160 m layer, Υ_Th not enforced) → home = the free cube of that
layer nearest the home point → the closed visiting order from exact 6-connected
costs (Held-Karp, as :func:`gcs.route.plan_route` does).  The same HPs and order
are flown by every method:

``qlearning``, ``qlutp``, ``qlutp*``  each leg learnt by :func:`train_leg` with
    that method and the paper's 40-episode budget, no fallback: a leg whose
    greedy rollout does not reach its HP makes the tour ``reached = false``, and
    its steps are those of the rollout (stopped at a collision or a loop);
``exact``  each leg the exact shortest path (:func:`shortest_path`).

``steps`` is the number of grid steps of the whole tour (the paper's step
count); ``length_m`` is the flown length after line-of-sight smoothing
(:func:`smooth_path`, as ``gcs plan`` flies it), in metres.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..config import DeployConfig, GridConfig, TrajectoryConfig
from ..errors import ConfigError, UnreachableError
from ..grid import Grid
from ..output import write_atomic
from ..progress import ProgressBar
from ._args import add_out_flags, check_seeds, reserve_out, trajectory_config
from ._parallel import add_parallel_args, run_tasks
from ..trajectory.qlearning import PAPER_FIGURE_METHODS as LEARNT, train_leg

CSV_COLUMNS = ("method", "hps", "seed", "steps", "length_m", "reached")
METHODS = LEARNT + ("exact",)
HPS_SETS = (4, 6, 8)
RADIUS_M = 500.0        # the paper's coverage radius r_s
HP_ALT_M = 160.0        # the HPs' layer (120, 140, 160, 180 m: 150 m would tie 140 and 160)
USERS = 40


@dataclass(frozen=True)
class TourProblem:
    """One scenario seed with N HPs: the grid, home + HP cubes and the closed visiting order."""

    seed: int
    grid: Grid
    nodes: np.ndarray            # (N + 1, 3) int: home cube, then the HP cubes in deployment order
    order: tuple[int, ...]       # visiting order of the nodes, starting with 0 (home)

    @property
    def n_hps(self) -> int:
        return int(len(self.nodes) - 1)

    @property
    def legs(self) -> list[tuple[int, int]]:
        """(from, to) node pairs of the closed tour, the return to home last."""
        return list(zip(self.order, self.order[1:] + (0,)))


@dataclass(frozen=True)
class TourResult:
    """One row of trajectory.csv."""

    method: str
    hps: int
    seed: int
    steps: int           # grid steps of the whole tour (of the greedy rollouts when not reached)
    length_m: float      # flown length after smoothing (m)
    reached: bool        # every leg reached its HP
    legs: int = 0        # legs of the tour (not in the CSV)
    legs_reached: int = 0

    def row(self) -> tuple:
        return (self.method, self.hps, self.seed, self.steps, f"{self.length_m:.3f}",
                "true" if self.reached else "false")


def layer_home_cell(grid: Grid, k: int) -> tuple[int, int, int]:
    """The free cube of layer ``k`` whose centre is nearest home (the local origin)."""
    free = np.argwhere(grid.free[:, :, k])
    if len(free) == 0:
        raise UnreachableError(f"paper scenario: no free cube at {grid.z_m[k]:g} m for home")
    e, n, _ = grid.centre(free[:, 0], free[:, 1], k)
    best = int(np.argmin(np.hypot(e, n)))
    return int(free[best, 0]), int(free[best, 1]), int(k)


def paper_tour(seed: int, n_hps: int, *, grid_cfg: GridConfig | None = None) -> TourProblem:
    """The paper's scenario for ``seed`` with ``n_hps`` K-means HPs in exact closed-tour order.

    Raises UnreachableError when an HP cannot be placed on, or reached over, the free cubes.
    """
    from ..deploy import select_hps
    from ..grid import build_grid
    from ..scenario import paper_scenario
    from ..site import parse_site
    from ..trajectory.search import cube_graph, pairwise_costs
    from ..trajectory.tour import order_hps

    site = parse_site(paper_scenario(users=USERS, seed=seed), source=f"paper scenario (seed {seed})")
    grid = build_grid(site, grid_cfg or GridConfig())
    dep = select_hps(site.users, grid, RADIUS_M, HP_ALT_M, DeployConfig(hps=n_hps, method="kmeans"), seed,
                     enforce_threshold=False)
    k = grid.layer_of(HP_ALT_M)
    nodes = np.vstack([np.array([layer_home_cell(grid, k)], dtype=np.int64),
                       np.asarray(dep.cells, dtype=np.int64).reshape(-1, 3)])
    tour = order_hps(pairwise_costs(cube_graph(grid, 6), nodes), closed=True)
    nodes.flags.writeable = False
    return TourProblem(int(seed), grid, nodes, tuple(int(v) for v in tour.order))


def leg_seed(seed: int, n_hps: int, leg: int) -> int:
    """Learner seed of leg ``leg`` of scenario (seed, N); the same for every method."""
    return int(np.random.SeedSequence([int(seed), int(n_hps), int(leg)]).generate_state(1)[0])


def plan_tour(problem: TourProblem, method: str, cfg: TrajectoryConfig) -> TourResult:
    """Fly the tour of ``problem`` with ``method`` (one of :data:`METHODS`), no fallback."""
    from ..trajectory.search import cube_graph, shortest_path
    from ..trajectory.smooth import polyline_length_m, smooth_path

    if method not in METHODS:
        raise ConfigError(f"experiment trajectory: method {method!r} is not one of {', '.join(METHODS)}")
    grid, nodes = problem.grid, problem.nodes
    graph = cube_graph(grid, 6) if method == "exact" else None
    steps, length, legs_ok = 0, 0.0, 0
    for n, (a, b) in enumerate(problem.legs):
        if method == "exact":
            cells, ok = shortest_path(graph, nodes[a], nodes[b]), True
        else:
            res = train_leg(grid, nodes[a], nodes[b], cfg, method, leg_seed(problem.seed, problem.n_hps, n))
            cells, ok = res.path, res.reached
        legs_ok += int(ok)
        steps += int(len(cells) - 1)
        length += polyline_length_m(smooth_path(grid, cells))
    n_legs = len(problem.legs)
    return TourResult(method, problem.n_hps, problem.seed, steps, float(length), legs_ok == n_legs, n_legs, legs_ok)


def _tour_task(task: tuple) -> tuple[list[TourResult], str | None]:
    """Every method's tour of scenario (seed, N), or a note when an HP cannot be placed or reached."""
    seed, n_hps, cfg, methods = task
    try:
        problem = paper_tour(seed, n_hps)
    except UnreachableError as exc:
        return [], f"seed {seed}, N = {n_hps}: {exc}"
    return [plan_tour(problem, method, cfg) for method in methods], None


def trajectory_rows(seeds: int, hps_sets: Sequence[int] = HPS_SETS, cfg: TrajectoryConfig | None = None,
                    methods: Sequence[str] = METHODS, *, jobs: int = 1, dask: str | None = None,
                    bar: ProgressBar | None = None) -> tuple[list[TourResult], list[str]]:
    """Tours of every method for scenario seeds 0..seeds−1 and every N in ``hps_sets``.

    One task per (seed, N), serially or in parallel (:func:`gcs.experiments._parallel.run_tasks`,
    the same results either way).  Returns the results (seed, N, method order) and a note per
    (seed, N) skipped because an HP could not be placed or reached.
    """
    cfg = cfg or TrajectoryConfig()
    tasks = [(seed, n_hps, cfg, tuple(methods)) for seed in range(seeds) for n_hps in hps_sets]
    out, skipped = [], []
    for results, note in run_tasks(_tour_task, tasks, jobs=jobs, dask=dask, bar=bar):
        out.extend(results)
        if note is not None:
            skipped.append(note)
    return out, skipped


def write_csv(path: Path, results: Sequence[TourResult]) -> None:
    """Write trajectory.csv (header ``method,hps,seed,steps,length_m,reached``) atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    w.writerows(r.row() for r in results)
    write_atomic(path, buf.getvalue().encode("utf-8"))


@dataclass(frozen=True)
class Summary:
    """Per method and N: tours, reached tours, mean steps / length over the reached ones."""

    method: str
    hps: int
    tours: int
    reached: int
    mean_steps: float        # NaN when no tour was reached
    mean_length_m: float
    std_length_m: float
    legs: int = 0
    legs_reached: int = 0

    @property
    def reached_fraction(self) -> float:
        return self.reached / self.tours if self.tours else float("nan")


def summarise(results: Sequence[TourResult]) -> list[Summary]:
    """One :class:`Summary` per (method, N), in method then N order."""
    out = []
    methods = [m for m in METHODS if any(r.method == m for r in results)]
    for m in methods:
        for n in sorted({r.hps for r in results}):
            rs = [r for r in results if r.method == m and r.hps == n]
            ok = [r for r in rs if r.reached]
            steps = np.array([r.steps for r in ok], dtype=float)
            length = np.array([r.length_m for r in ok], dtype=float)
            out.append(Summary(m, n, len(rs), len(ok), float(steps.mean()) if ok else float("nan"),
                               float(length.mean()) if ok else float("nan"),
                               float(length.std()) if ok else float("nan"),
                               sum(r.legs for r in rs), sum(r.legs_reached for r in rs)))
    return out


def format_summary(summary: Sequence[Summary]) -> str:
    """A plain-text table of :func:`summarise` (what ``run`` prints), with excess over ``exact``."""
    exact = {s.hps: s for s in summary if s.method == "exact"}
    lines = [f"{'method':<10} {'N':>2} {'tours':>7} {'legs':>9} {'mean steps':>10} {'mean length':>12} "
             f"{'steps vs exact':>14} {'length vs exact':>15}"]
    for s in summary:
        ref = exact.get(s.hps)
        both = ref is not None and s.reached and ref.reached
        d_steps = f"{100 * (s.mean_steps / ref.mean_steps - 1):+13.1f}%" if both else f"{'-':>14}"
        d_len = f"{100 * (s.mean_length_m / ref.mean_length_m - 1):+14.1f}%" if both else f"{'-':>15}"
        steps = f"{s.mean_steps:10.1f}" if s.reached else f"{'-':>10}"
        length = f"{s.mean_length_m:10.0f} m" if s.reached else f"{'-':>12}"
        tours, legs = f"{s.reached}/{s.tours}", f"{s.legs_reached}/{s.legs}"
        lines.append(f"{s.method:<10} {s.hps:>2} {tours:>7} {legs:>9} {steps} {length} {d_steps} {d_len}")
    return "\n".join(lines)


def plot(path: Path, results: Sequence[TourResult]) -> None:
    """Grouped bars of mean tour steps and length (± std) per method per N, reached fraction annotated."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise(results)
    methods = list(dict.fromkeys(s.method for s in summary))
    ns = sorted({s.hps for s in summary})
    by = {(s.method, s.hps): s for s in summary}
    std_steps = {}
    for m in methods:
        for n in ns:
            ok = [r.steps for r in results if r.method == m and r.hps == n and r.reached]
            std_steps[(m, n)] = float(np.std(ok)) if ok else 0.0
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), dpi=120)
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(ns), dtype=float)
    for ax, what in zip(axes, ("steps", "length")):
        top = 0.0
        for mi, m in enumerate(methods):
            s = [by[(m, n)] for n in ns]
            val = np.array([v.mean_steps if what == "steps" else v.mean_length_m for v in s])
            err = np.array([std_steps[(m, n)] if what == "steps" else by[(m, n)].std_length_m for n in ns])
            pos = x - 0.4 + width * (mi + 0.5)
            shown = np.where(np.isfinite(val), val, 0.0)
            ax.bar(pos, shown, width, yerr=np.where(np.isfinite(val), err, 0.0), capsize=2, label=m,
                   hatch="//" if m == "exact" else None, edgecolor="black", linewidth=0.5)
            top = max(top, float(np.nanmax(np.r_[shown + np.nan_to_num(err), 0.0])))
            for p, v, e, t in zip(pos, shown, np.nan_to_num(err), s):
                label = f"{t.reached}/{t.tours}" + (f" ({100 * t.legs_reached / t.legs:.0f}% legs)"
                                                      if t.legs and t.reached < t.tours else "")
                ax.annotate(label, (p, v + e), xytext=(0, 2), textcoords="offset points",
                            ha="center", va="bottom", fontsize=6.5, rotation=90)
        ax.set_ylim(0, top * 1.25 if top > 0 else 1.0)
        ax.set_xticks(x, [f"N = {n}" for n in ns])
        ax.set_ylabel("tour grid steps" if what == "steps" else "tour length after smoothing (m)")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper left")
    seeds = len({r.seed for r in results})
    fig.suptitle(f"Trajectory planning on the paper's scenario ({seeds} seeds): mean ± std over reached tours; "
                 "k/S = tours reached (% of legs learnt)", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def _hps_sets(text: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N values separated by commas (e.g. 4,6,8), got {text!r}") \
            from None
    if not vals or any(v < 1 for v in vals) or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"--hps-sets {text!r}: give distinct N >= 1, e.g. 4,6,8")
    return vals


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``trajectory`` under ``gcs experiment``."""
    p = subparsers.add_parser("trajectory", help="Fig. 5: tour length of qlearning, qlutp, qlutp*, exact",
                              description="Fig. 5: on the paper's scenario, for each seed and each HP count N, fly the "
                                          "same K-means HPs in the same exact order with qlearning, qlutp, qlutp* "
                                          "(40 episodes per leg, no fallback) and the exact planner, and write "
                                          "DIR/trajectory.csv (method, hps, seed, steps, length_m, reached) and "
                                          "DIR/trajectory.png (mean tour steps and length per method), atomically.")
    add_out_flags(p)
    p.add_argument("--seeds", type=int, default=10, metavar="S", help="scenario seeds 0..S-1 (default 10)")
    p.add_argument("--hps-sets", type=_hps_sets, default=HPS_SETS, metavar="N,N,..",
                   help="numbers of HPs to plan for (default 4,6,8)")
    p.add_argument("--episodes", type=int, default=None, metavar="E", help="episode budget per leg (default 40)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_parallel_args(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the trajectory experiment and write DIR/trajectory.csv and DIR/trajectory.png."""
    check_seeds(args)
    cfg = trajectory_config(args)
    quiet = getattr(args, "quiet", False)
    with reserve_out(args, "trajectory", ("trajectory.csv", "trajectory.png")) as tmp:
        bar = ProgressBar("trajectory", args.seeds * len(args.hps_sets), "scenarios", quiet=quiet, eta=True)
        results, skipped = trajectory_rows(args.seeds, args.hps_sets, cfg, jobs=args.jobs, dask=args.dask,
                                           bar=bar)
        bar.close()
        if not results:
            raise UnreachableError("experiment trajectory: no tour could be planned: " + "; ".join(skipped))
        write_csv(tmp / "trajectory.csv", results)
        plot(tmp / "trajectory.png", results)
    out = Path(args.out)
    if not quiet:
        for note in skipped:
            print(f"warning: skipped {note}", file=sys.stderr)
        print(format_summary(summarise(results)))
        print(f"wrote {out / 'trajectory.csv'} ({len(results)} rows) and {out / 'trajectory.png'}")
    return 0
