"""Benchmark of the QLUTP learners (Algorithm 2): how often each learns the optimum, how fast, how soon.

    python bench/bench_qlearning.py                 # every method on Fig. 4, Fig. 5 and the trap
    python bench/bench_qlearning.py --ablation      # what each QLUTP* choice does
    python bench/bench_qlearning.py --seeds 5 --json bench/results/qlearning.json

Figures printed, per method, with the paper's 40-episode budget:
  * on the Fig. 4 instances (paper scenario, 20 seeds × 7 legs, 6 K-means HPs), on the Fig. 5
    instances (20 seeds × N = 4, 6, 8 HPs at 160 m) and on the U-trap site
    (:mod:`gcs.experiments.trap`): legs whose greedy path is the exact optimum, seeds whose
    whole tour is, and the distribution of the first training episode that walked the optimum;
  * Q-updates per second of the compiled loops (whole ``train_leg`` calls, tables included);
  * time and memory to train a 6 km × 6 km site at Δl = 20 m with 12 HPs (13 legs, qlutp*).
With ``--json FILE`` the figures are also written there; ``docs/trajectory_tables.py`` renders the
README's tables from that file.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_json  # noqa: E402

from gcs.config import TrajectoryConfig  # noqa: E402
from gcs.errors import UnreachableError  # noqa: E402
from gcs.experiments import trajectory as tr5  # noqa: E402
from gcs.experiments.convergence import leg_seed, paper_legs  # noqa: E402
from gcs.experiments.trap import trap_scenario  # noqa: E402
from gcs.trajectory.qlearning import METHODS, train_leg  # noqa: E402

ABLATION = (
    ("qlutp* (defaults)", {}),
    ("Euclidean instead of Manhattan initial values", {"star_potential": "euclidean"}),
    ("Q0 = 0 (no potential; ties still by Manhattan)", {"star_potential": "none"}),
    ("no prioritised sweeping (one backup per real step)", {"star_planning": 0}),
    ("sweeping capped at 60 backups per step", {"star_planning": 60}),
    ("ties at random", {"star_ties": "random"}),
    ("epsilon*(0) = 0.1", {"star_epsilon": 0.1}),
    ("gamma 0.6 (paper's)", {"star_gamma": 0.6}),
    ("gamma 0.99", {"star_gamma": 0.99}),
    ("alpha 0.6 (paper's)", {"star_alpha": 0.6}),
)


@dataclasses.dataclass
class Tally:
    """Legs / tours optimal, first-optimal episodes, updates and time of one method on one instance set."""

    legs: int = 0
    legs_optimal: int = 0
    tours: int = 0
    tours_optimal: int = 0
    first: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    updates: int = 0
    seconds: float = 0.0

    def add_tour(self, results) -> None:
        ok = True
        for r in results:
            good = bool(r.reached and r.excess_steps == 0)
            self.legs += 1
            self.legs_optimal += good
            ok &= good
            self.first[r.first_optimal_episode if r.first_optimal_episode is not None else "never"] += 1
            self.updates += r.updates
        self.tours += 1
        self.tours_optimal += ok

    def as_dict(self) -> dict:
        eps = sorted(k for k in self.first if k != "never")
        dist = {str(k): self.first[k] for k in eps}
        if self.first.get("never"):
            dist["never"] = self.first["never"]
        reached = [k for k in eps for _ in range(self.first[k])]
        return {"legs": self.legs, "legs_optimal": self.legs_optimal, "tours": self.tours,
                "tours_optimal": self.tours_optimal, "first_optimal_episode": dist,
                "first_optimal_median": float(np.median(reached)) if reached else None,
                "first_optimal_max": max(eps) if eps else None,
                "updates_per_s": self.updates / self.seconds if self.seconds > 0 else None}


def _timed(tally: Tally, fn):
    t0 = time.perf_counter()
    res = fn()
    tally.seconds += time.perf_counter() - t0
    tally.add_tour(res)


_CACHE: dict = {}


def _instances(name: str, seeds: int) -> list:
    """The scenarios of one instance set, built once for every method and ablation row:
    a list of (grid, [(start, goal, learner seed), ...]) tours."""
    key = (name, seeds)
    if key not in _CACHE:
        tours = []
        if name == "fig4":
            for seed in range(seeds):
                scn = paper_legs(seed)
                tours.append((scn.grid, [(a, b, leg_seed(seed, i)) for i, (a, b) in enumerate(scn.legs)]))
        elif name == "fig5":
            for n in tr5.HPS_SETS:
                for seed in range(seeds):
                    try:
                        p = tr5.paper_tour(seed, n)
                    except UnreachableError:
                        continue
                    tours.append((p.grid, [(p.nodes[a], p.nodes[b], tr5.leg_seed(seed, n, i))
                                           for i, (a, b) in enumerate(p.legs)]))
        else:
            scn = trap_scenario()
            for seed in range(seeds):
                tours.append((scn.grid, [(a, b, leg_seed(seed, i)) for i, (a, b) in enumerate(scn.legs)]))
        _CACHE[key] = tours
    return _CACHE[key]


def run_set(name: str, method: str, cfg: TrajectoryConfig, seeds: int) -> Tally:
    """Train every tour of instance set ``name`` with ``method``."""
    t = Tally()
    for grid, legs in _instances(name, seeds):
        _timed(t, lambda: [train_leg(grid, a, b, cfg, method, s) for a, b, s in legs])
    return t


INSTANCES = ("fig4", "fig5", "trap")


def line(name: str, d: dict) -> str:
    dist = " ".join(f"{k}:{v}" for k, v in d["first_optimal_episode"].items())
    ups = f"{d['updates_per_s'] / 1e6:5.2f} M/s" if d["updates_per_s"] else "n/a"
    return (f"  {name:14s} legs optimal {d['legs_optimal']:4d}/{d['legs']:<4d} tours optimal "
            f"{d['tours_optimal']:3d}/{d['tours']:<3d} updates {ups}   first optimal episode: {dist}")


def bench_methods(seeds: int, cfg: TrajectoryConfig) -> dict:
    out: dict = {}
    for inst in INSTANCES:
        print(f"\n{inst} instances, {cfg.episodes} episodes, {seeds} seeds:", flush=True)
        out[inst] = {}
        for method in METHODS:
            d = run_set(inst, method, cfg, seeds).as_dict()
            out[inst][method] = d
            print(line(method, d), flush=True)
    return out


def bench_ablation(seeds: int) -> dict:
    out: dict = {}
    for name, change in ABLATION:
        cfg = dataclasses.replace(TrajectoryConfig(), **change)
        row = {inst: run_set(inst, "qlutp*", cfg, seeds).as_dict() for inst in INSTANCES}
        out[name] = row
        print(f"  {name:52s} " + "  ".join(
            f"{inst} legs {d['legs_optimal']}/{d['legs']} tours {d['tours_optimal']}/{d['tours']}"
            for inst, d in row.items()), flush=True)
    return out


def bench_large() -> dict:
    cfg = TrajectoryConfig()
    scn = paper_legs(0, users=150, n_hps=12, side_m=6000.0, buildings=400)
    n_cubes = int(np.prod(scn.grid.shape))
    tracemalloc.start()
    t0 = time.perf_counter()
    res = [train_leg(scn.grid, a, b, cfg, "qlutp*", leg_seed(0, i)) for i, (a, b) in enumerate(scn.legs)]
    dt = time.perf_counter() - t0
    _cur, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    ok = sum(r.reached and r.excess_steps == 0 for r in res)
    d = {"shape": list(scn.grid.shape), "legs": len(res), "legs_optimal": ok, "seconds": dt,
         "peak_mib": peak / 2**20, "longest_leg": max(r.optimal_steps for r in res)}
    print(f"\n6 km x 6 km site, {scn.grid.shape} = {n_cubes:,} cubes, 12 HPs, {len(res)} legs, qlutp*: "
          f"{dt:.2f} s, {ok}/{len(res)} legs optimal, longest leg {d['longest_leg']} steps; "
          f"peak numpy memory {d['peak_mib']:.1f} MiB (tracemalloc)")
    return d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ablation", action="store_true", help="also print the QLUTP* ablation table")
    ap.add_argument("--seeds", type=int, default=20, help="scenario seeds (default 20)")
    ap.add_argument("--episodes", type=int, default=40, help="episode budget (default 40, the paper's)")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args()
    train_leg(trap_scenario().grid, (4, 15, 0), (34, 15, 1), TrajectoryConfig(episodes=1), "qlutp*", 0)  # compile
    result = {"seeds": args.seeds, "episodes": args.episodes,
              "methods": bench_methods(args.seeds, TrajectoryConfig(episodes=args.episodes))}
    if args.ablation:
        print(f"\nQLUTP* ablation, {args.seeds} seeds, 40 episodes:")
        result["ablation"] = bench_ablation(args.seeds)
    result["large"] = bench_large()
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
