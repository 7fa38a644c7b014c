"""Benchmark of the experiments' parallel runner: wall time serial vs ``--jobs 2``, and identical output.

    python bench/bench_experiments.py [--seeds S] [--json bench/results/sweep.json]

Each sweep runs twice as a fresh ``gcs experiment`` process (worker start-up and imports
included): serially and with ``--jobs 2``.  Printed per sweep: tasks, both wall times, the
speed-up and whether the two CSV files are byte-identical.  On a 2-core machine ×2 is the
ceiling; other load on the machine lowers it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_json  # noqa: E402


def sweeps(seeds: int) -> dict:
    return {
        f"trajectory (Fig. 5), {seeds} seeds × N = 4, 6, 8": (
            ["trajectory", "--seeds", str(seeds)], "trajectory.csv", 3 * seeds),
        f"convergence (Fig. 4), {2 * seeds} seeds": (
            ["convergence", "--seeds", str(2 * seeds)], "convergence.csv", 2 * seeds),
        f"coverage (Fig. 3), {seeds} seeds × 5 M": (
            ["coverage", "--seeds", str(seeds)], "coverage.csv", 5 * seeds),
    }


def timed_run(args: list[str], out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "gcs", "experiment", *args, "--out", str(out), "--quiet"], check=True,
                   timeout=7200)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=4, help="scenario seeds per sweep (default 4)")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args()
    result: dict = {"seeds": args.seeds, "cpus": os.cpu_count(),
                    "load_average_before": [round(x, 2) for x in os.getloadavg()], "sweeps": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, (cmd, csv_name, tasks)) in enumerate(sweeps(args.seeds).items()):
            a, b = Path(tmp) / f"{k}-serial", Path(tmp) / f"{k}-jobs2"
            serial = timed_run(cmd, a)
            jobs2 = timed_run(cmd + ["--jobs", "2"], b)
            same = (a / csv_name).read_bytes() == (b / csv_name).read_bytes()
            result["sweeps"][name] = {"tasks": tasks, "serial_s": serial, "jobs2_s": jobs2, "identical": same}
            print(f"{name:45s} {tasks:3d} tasks  serial {serial:7.1f} s  --jobs 2 {jobs2:7.1f} s  "
                  f"speed-up x{serial / jobs2:.2f}  identical CSV: {same}", flush=True)
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average before {result['load_average_before'][0]:.2f}, after {result['load_average_after'][0]:.2f}")
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
