"""Fig. 3 of the paper: coverage rate Υ versus the number of HPs N, per HP-selection method.

``gcs experiment coverage --out DIR [--seeds S] [--methods kmeans greedy exact]``
runs the paper's scenario — a 2000 m × 2000 m area, r_s = 500 m, M ∈ {30, 35,
40, 45, 50} GUs from a Poisson point process, N = 1 … 10 — for seeds 0 … S−1
and writes, atomically:

* ``DIR/coverage.csv``: exactly the columns ``method,users,hps,seed,rate``, one
  row per run (rate = Υ of eq. 3 with N HPs);
* ``DIR/coverage.png``: mean Υ against N, one line per M, one panel per method,
  the 90 % line drawn;
* ``DIR/summary.csv``: per method and M (and over all M), the mean Υ at N = 6,
  the mean number of HPs needed to reach Υ_Th = 90 % (fewest N ≤ deploy.max_hps),
  how many runs never reach it, and the exact minimum for comparison.

A PPP conditioned on M points is M independent uniform points; the GUs of run
(M, seed) come from ``numpy.random.default_rng([seed, M])`` and are shared by
every method.  "Υ at N" is, for kmeans, Algorithm 1 with N clusters; for greedy,
its N-step result after refinement; for exact, the maximum-coverage MILP with N
discs (grid-free, :func:`gcs.deploy.coverage_sweep`).

Two coverage models (``--coverage-model disc|flown|both``, default both):

* ``disc`` — the paper's abstraction: a GU is covered within r_s = 500 m
  (horizontally) of an HP; files ``coverage.csv``, ``summary.csv``, ``coverage.png``.
* ``flown`` — what a plan uses (gcs/footprint.py): the default swarm (head + 4
  tails) hovering with the head at the plan's nominal altitude and the tails at
  their service stations; a GU is served iff a tail is within d_jm (slant) of it.
  The same instances; files ``coverage_flown.csv``, ``summary_flown.csv``,
  ``coverage_flown.png``.  Greedy and exact choose among the translated service
  discs' centres and pairwise intersections (a sufficient candidate set).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
from pathlib import Path

import numpy as np

from ..output import write_atomic
from ..progress import ProgressBar
from ._args import add_out_flags, check_seeds, reserve_out
from ._parallel import add_parallel_args, run_tasks
from ..config import DeployConfig
from ..deploy import coverage_sweep, required_covered

CSV_COLUMNS = ("method", "users", "hps", "seed", "rate")
SUMMARY_COLUMNS = ("method", "users", "runs", "rate_at_6", "hps_to_90", "unreached", "exact_hps_to_90")
METHODS = ("kmeans", "greedy", "exact")
MODELS = ("disc", "flown")
FILES = ("coverage.csv", "coverage.png", "summary.csv", "coverage_flown.csv", "coverage_flown.png",
         "summary_flown.csv")
SIDE_M = 2000.0
RADIUS_M = 500.0
USERS = (30, 35, 40, 45, 50)
N_MAX = 10
THRESHOLD = 0.9


def paper_users(m: int, seed: int, side_m: float = SIDE_M) -> np.ndarray:
    """M GUs of the paper's PPP scenario: uniform on [0, side]² m, from default_rng([seed, M]) → (M, 2)."""
    return np.random.default_rng([seed, m]).uniform(0.0, side_m, size=(m, 2))


def flown_model():
    """The as-flown coverage model of the default plan, grid-free → (FlownCoverage, head altitude m)."""
    from ..config import PlanConfig
    from ..hover import coverage_model, hover_of, nominal_head_alt_m
    from ..radio import a2a_range_m
    from ..swarm import build_formation
    cfg = PlanConfig()
    formation = build_formation(cfg.swarm, cfg.grid, a2a_range_m(cfg.radio))
    head_alt = nominal_head_alt_m(cfg, formation)
    return coverage_model(cfg, hover_of(cfg, formation), head_alt), head_alt


def _run_task(task: tuple) -> tuple[list[tuple], dict]:
    """Every method's sweep N = 1..n_max for M GUs and one seed (the GUs shared by the methods)."""
    m, seed, methods, n_max, base, model = task
    cover, alt = (RADIUS_M, 0.0) if model == "disc" else flown_model()
    rows, fewest = [], {}
    need = required_covered(base.threshold, m)
    gus = paper_users(m, seed)
    for method in methods:
        cfg = dataclasses.replace(base, method=method)
        rates = coverage_sweep(gus, cover, n_max, cfg, seed, altitude_m=alt)
        rows.extend((method, m, n, seed, float(r)) for n, r in enumerate(rates, start=1))
        counts = np.rint(rates * m).astype(int)
        if not (counts >= need).any() and cfg.max_hps > n_max:
            rates = coverage_sweep(gus, cover, cfg.max_hps, cfg, seed, altitude_m=alt)
            counts = np.rint(rates * m).astype(int)
        hit = np.flatnonzero(counts >= need)
        fewest[(method, m, seed)] = int(hit[0]) + 1 if hit.size else None
    return rows, fewest


def coverage_runs(methods, users=USERS, seeds: int = 20, n_max: int = N_MAX,
                  base: DeployConfig | None = None, model: str = "disc", *, jobs: int = 1,
                  dask: str | None = None, bar: ProgressBar | None = None):
    """All runs of Fig. 3 → (rows [(method, M, N, seed, rate)], fewest {(method, M, seed): N or None}).

    ``fewest`` is the fewest N ≤ ``base.max_hps`` whose Υ reaches 90 % (None if none does).
    ``model``: ``disc`` (r_s = 500 m) or ``flown`` (:func:`flown_model`).  One task per (M, seed),
    serially or in parallel (:func:`gcs.experiments._parallel.run_tasks`, the same rows either way).
    """
    base = base or DeployConfig(threshold=THRESHOLD)
    tasks = [(m, seed, tuple(methods), n_max, base, model) for m in users for seed in range(seeds)]
    rows, fewest = [], {}
    for r, f in run_tasks(_run_task, tasks, jobs=jobs, dask=dask, bar=bar):
        rows.extend(r)
        fewest.update(f)
    return rows, fewest


def summarise(rows, fewest, methods, users=USERS, at_n: int = 6):
    """Per method and M (and ``all``): mean Υ at N = ``at_n``, mean HPs to reach 90 %, unreached runs."""
    out = []
    rate = {(r[0], r[1], r[2], r[3]): r[4] for r in rows}
    seeds = sorted({r[3] for r in rows})
    for method in methods:
        for m in list(users) + ["all"]:
            ms = list(users) if m == "all" else [m]
            at = [rate[(method, u, at_n, s)] for u in ms for s in seeds if (method, u, at_n, s) in rate]
            hps = [fewest[(method, u, s)] for u in ms for s in seeds]
            ok = [h for h in hps if h is not None]
            ex = [fewest.get(("exact", u, s)) for u in ms for s in seeds]
            ex = [h for h in ex if h is not None]
            out.append((method, m, len(hps), float(np.mean(at)) if at else float("nan"),
                        float(np.mean(ok)) if ok else float("nan"), len(hps) - len(ok),
                        float(np.mean(ex)) if ex else float("nan")))
    return out


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, data)


def _csv_bytes(header, rows, fmt) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([fmt(v) for v in r])
    return buf.getvalue().encode()


def _fmt(v) -> str:
    return repr(v) if isinstance(v, float) else str(v)   # shortest round-trip float


def write_csv(path: Path, rows) -> None:
    """DIR/coverage.csv with exactly the columns method,users,hps,seed,rate (atomic)."""
    _atomic_write(Path(path), _csv_bytes(CSV_COLUMNS, rows, _fmt))


def write_summary(path: Path, summary) -> None:
    """DIR/summary.csv (atomic)."""
    _atomic_write(Path(path), _csv_bytes(SUMMARY_COLUMNS, summary, lambda v: f"{v:.3f}" if isinstance(v, float)
                                         else str(v)))


def plot(path: Path, rows, methods, users=USERS, n_max: int = N_MAX, title: str = "") -> None:
    """DIR/coverage.png: mean Υ vs N, one line per M, one panel per method, the 90 % line (atomic)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = {}
    for method, m, n, _seed, r in rows:
        data.setdefault((method, m, n), []).append(r)
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.6), sharey=True, squeeze=False)
    ns = np.arange(1, n_max + 1)
    for ax, method in zip(axes[0], methods):
        for m in users:
            mean = [np.mean(data[(method, m, n)]) if (method, m, n) in data else np.nan for n in ns]
            ax.plot(ns, mean, marker="o", ms=3, label=f"M = {m}")
        ax.axhline(THRESHOLD, color="k", ls="--", lw=1, label="90 %")
        ax.set_title(f"{method}{title}")
        ax.set_xlabel("number of HPs N")
        ax.set_xticks(ns)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("mean coverage rate Υ")
    axes[0][0].set_ylim(0, 1.02)
    axes[0][-1].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, metadata={"Software": None})
    plt.close(fig)
    _atomic_write(Path(path), buf.getvalue())


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``coverage`` under ``gcs experiment``."""
    p = subparsers.add_parser("coverage", help="Fig. 3: coverage rate vs number of HPs, per method",
                              description="Fig. 3: run the paper's scenario (a 2000 m x 2000 m area, r_s = 500 m, "
                                          "M = 30, 35, 40, 45, 50 GUs from a Poisson point process, N = 1 to 10 "
                                          "HPs) for seeds 0 to S-1 and write DIR/coverage.csv (method, users, hps, "
                                          "seed, rate), DIR/coverage.png (mean coverage rate against N) and "
                                          "DIR/summary.csv (mean rate at N = 6, mean HPs to reach 90 %), atomically.")
    add_out_flags(p)
    p.add_argument("--seeds", type=int, default=20, metavar="S", help="seeds 0..S-1 per M (default 20)")
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS), metavar="METHOD",
                   help="HP methods among kmeans, greedy, exact (default: all three)")
    p.add_argument("--coverage-model", dest="coverage_model", choices=("disc", "flown", "both"), default="both",
                   help="disc: the paper's r_s = 500 m discs; flown: the tails' A2G discs at their hover stations, "
                        "as a plan counts coverage; both (default)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    add_parallel_args(p)
    p.set_defaults(func=run)
    return p


def _names(model: str) -> tuple[str, str, str]:
    suffix = "" if model == "disc" else "_flown"
    return f"coverage{suffix}.csv", f"summary{suffix}.csv", f"coverage{suffix}.png"


def run(args: argparse.Namespace) -> int:
    """Run Fig. 3 in each model and write its CSV, summary and PNG (module docstring)."""
    check_seeds(args)
    methods = list(dict.fromkeys(args.methods))
    quiet = getattr(args, "quiet", False)
    models = MODELS if getattr(args, "coverage_model", "both") == "both" else (args.coverage_model,)
    results = []
    with reserve_out(args, "coverage", FILES) as tmp:
        for model in models:
            bar = ProgressBar(f"coverage ({model})", len(USERS) * args.seeds, "runs", quiet=quiet, eta=True)
            rows, fewest = coverage_runs(methods, seeds=args.seeds, model=model, jobs=args.jobs, dask=args.dask,
                                         bar=bar)
            bar.close()
            summary = summarise(rows, fewest, methods)
            csv_name, summary_name, png_name = _names(model)
            write_csv(tmp / csv_name, rows)
            write_summary(tmp / summary_name, summary)
            plot(tmp / png_name, rows, methods, title="" if model == "disc" else " (as flown)")
            results.append((model, rows, summary))
    out = Path(args.out)
    if not quiet:
        for model, rows, summary in results:
            print(f"coverage model: {model}")
            print(f"{'method':<8} {'M':>4} {'Υ at N=6':>9} {'HPs to 90%':>11} {'unreached':>9} {'exact':>6}")
            for method, m, _runs, r6, h, un, ex in summary:
                print(f"{method:<8} {m!s:>4} {r6:>9.3f} {h:>11.2f} {un:>9d} {ex:>6.2f}")
            names = _names(model)
            print(f"wrote {out / names[0]} ({len(rows)} rows), {out / names[1]}, {out / names[2]}")
    return 0
