"""Benchmark of the QLUTP learner (Algorithm 2): Q-updates per second and time to train a tour.

    python bench/bench_qlearning.py              # updates/s, paper scenario, 6 km site
    python bench/bench_qlearning.py --ablation   # what each QLUTP* choice does (20 seeds)
    python bench/bench_qlearning.py --episodes 1000 --seeds 5   # the paper's methods with a larger budget

Figures printed:
  * Q-updates per second of the compiled loop (paper's Q-learning, long episodes);
  * time to train all 7 legs (home → 6 HPs → home) of the paper scenario
    (2 km × 2 km, Δl = 20 m, 4 layers) with 40 episodes, per method, and what each reaches;
  * time and memory to train a 6 km × 6 km site at Δl = 20 m with 12 HPs (13 legs, qlutp*);
  * with --ablation: legs reached / optimal for QLUTP* with one choice changed at a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.config import TrajectoryConfig  # noqa: E402
from gcs.experiments.convergence import leg_seed, paper_legs, train_scenario  # noqa: E402
from gcs.trajectory.qlearning import METHODS, train_leg  # noqa: E402

ABLATION = (
    ("qlutp* (defaults)", {}),
    ("  gamma 0.6 (paper's)", {"star_gamma": 0.6}),
    ("  gamma 0.99", {"star_gamma": 0.99}),
    ("  potential manhattan", {"star_potential": "manhattan"}),
    ("  potential manhattan, 1000 episodes", {"star_potential": "manhattan", "episodes": 1000}),
    ("  no shaping", {"star_potential": "none"}),
    ("  no lookahead", {"star_lookahead": False}),
    ("  ties at random", {"star_ties": "random"}),
    ("  no masking", {"star_mask": False}),
    ("  alpha 0.6 (paper's)", {"star_alpha": 0.6}),
    ("  no replay", {"star_replay": 0}),
    ("  potential manhattan, no replay", {"star_potential": "manhattan", "star_replay": 0}),
    ("  no shaping, no replay", {"star_potential": "none", "star_replay": 0}),
    ("  epsilon* 0.1", {"star_epsilon": 0.1}),
    ("  1 episode", {"episodes": 1}),
)


def summarise(method: str, cfg: TrajectoryConfig, seeds: int) -> tuple[str, float]:
    """Legs reached / optimal, seeds with every leg optimal, mean excess steps of reached legs."""
    legs = reached = optimal = all_opt = 0
    excess: list[int] = []
    dt = 0.0
    for seed in range(seeds):
        scn = paper_legs(seed)
        t0 = time.perf_counter()
        res = train_scenario(scn, cfg, method, seed)
        dt += time.perf_counter() - t0
        legs += len(res)
        ok = True
        for r in res:
            reached += r.reached
            if r.reached:
                excess.append(r.excess_steps)
                optimal += r.excess_steps == 0
            ok &= r.reached and r.excess_steps == 0
        all_opt += ok
    mean_excess = f"{np.mean(excess):.2f}" if excess else "n/a"
    return (f"reached {reached:3d}/{legs}  optimal {optimal:3d}/{legs}  seeds all-optimal {all_opt:2d}/{seeds}  "
            f"mean excess steps {mean_excess}"), dt


def bench_updates() -> None:
    scn = paper_legs(0)
    a, b = max(scn.legs, key=lambda leg: abs(np.subtract(leg[0], leg[1])).sum())
    train_leg(scn.grid, a, b, TrajectoryConfig(episodes=1), "qlearning", 0)  # compile / load the cache
    print(f"leg {a} -> {b} of the paper scenario (seed 0):")
    for method, episodes in (("qlearning", 400), ("qlutp", 400), ("qlutp*", 40)):
        t0 = time.perf_counter()
        r = train_leg(scn.grid, a, b, TrajectoryConfig(episodes=episodes), method, 1)
        dt = time.perf_counter() - t0
        print(f"  Q-updates/s {method:9s}: {r.updates / dt / 1e6:5.1f} M/s  ({r.updates:,} updates, {episodes} episodes, "
              f"{dt * 1e3:.1f} ms for the whole train_leg call incl. tables, BFS and rollout)")


def bench_paper(seeds: int, episodes: int) -> None:
    cfg = TrajectoryConfig(episodes=episodes)
    shape = "x".join(map(str, paper_legs(0).grid.shape))
    print(f"\npaper scenario (2 km x 2 km, {shape} cubes, 7 legs), {cfg.episodes} episodes, {seeds} seeds:")
    for method in METHODS:
        text, dt = summarise(method, cfg, seeds)
        print(f"  {method:9s} {text}   training time per tour {dt / seeds:.3f} s", flush=True)


def bench_large() -> None:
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
    print(f"\n6 km x 6 km site, {scn.grid.shape} = {n_cubes:,} cubes, 12 HPs, {len(res)} legs, qlutp*: "
          f"{dt:.2f} s, {ok}/{len(res)} legs optimal, longest leg {max(r.optimal_steps for r in res)} steps; "
          f"peak numpy memory {peak / 2**20:.1f} MiB (tracemalloc; Q-table {n_cubes * 48 / 2**20:.1f} MiB)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ablation", action="store_true", help="print the QLUTP* ablation table")
    ap.add_argument("--seeds", type=int, default=20, help="scenario seeds (default 20)")
    ap.add_argument("--episodes", type=int, default=40, help="episode budget of the paper-scenario table (default 40)")
    args = ap.parse_args()
    if args.ablation:
        print(f"QLUTP* ablation on the paper scenario, 40 episodes unless stated, {args.seeds} seeds x 7 legs:")
        for name, change in ABLATION:
            text, dt = summarise("qlutp*", dataclasses.replace(TrajectoryConfig(), **change), args.seeds)
            print(f"  {name:38s} {text}  ({dt:.1f} s)", flush=True)
        return 0
    bench_updates()
    bench_paper(args.seeds, args.episodes)
    bench_large()
    return 0


if __name__ == "__main__":
    sys.exit(main())
