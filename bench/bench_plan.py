"""Benchmark: end-to-end ``gcs plan`` time and peak memory on the two example sites.

Run from the repository root:  ``python bench/bench_plan.py [--repeat 3]``

1. the paper's site: ``examples/paper_site.geojson`` with the defaults (Δl = 20 m,
   band 120–180 m, head + 4 tails, QLUTP*, 40 episodes per leg);
2. Kawasaki real buildings: ``examples/kawasaki_site.geojson`` (1,374 footprints)
   with ``--alt-min 30 --alt-max 100 --cell 10``.

For each site it prints

* **cold**: wall time of ``python -m gcs plan …`` as a fresh process (interpreter start,
  imports, numba's cached kernels, planning, writing), best of ``--repeat``, and the
  process's peak resident memory (``ru_maxrss`` of that child, from ``os.wait4``);
* **warm**: ``gcs.cli.main(["plan", …])`` in this process after one warm-up run, best of
  ``--repeat`` (what a long-lived caller pays), and the Python-level peak allocation of one
  run (tracemalloc: numpy arrays and Python objects; GEOS's C heap is not traced).

The child processes run without ``PYTHONDONTWRITEBYTECODE`` (a warm bytecode cache, as an
installed gcs has; the first cold run writes it).  ``--json PATH`` also writes the figures there
(``bench/results/plan.json`` is what the README's table is rendered from).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _results import write_json  # noqa: E402
from gcs.cli import main  # noqa: E402

SITES = (
    ("paper", ROOT / "examples" / "paper_site.geojson", ()),
    ("kawasaki", ROOT / "examples" / "kawasaki_site.geojson", ("--alt-min", "30", "--alt-max", "100", "--cell", "10")),
)


def cold_run(site: Path, flags: tuple[str, ...], out: Path) -> tuple[float, float]:
    """(wall seconds, peak RSS MiB) of one ``python -m gcs plan`` child process."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    cmd = [sys.executable, "-m", "gcs", "plan", "--area", str(site), "--out", str(out), "--quiet", *flags]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _pid, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.stderr:
        proc.stderr.close()
    if proc.returncode != 0:
        raise SystemExit(f"gcs plan failed on {site.name} (exit {proc.returncode}): {err.strip()}")
    return wall, usage.ru_maxrss / 1024.0          # Linux: KiB


def warm_run(site: Path, flags: tuple[str, ...], out: Path) -> float:
    """Wall seconds of ``gcs.cli.main(["plan", …])`` in this process."""
    argv = ["plan", "--area", str(site), "--out", str(out), "--quiet", *flags]
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(io.StringIO()) as err:
        rc = main(argv)
    if rc != 0:
        raise SystemExit(f"gcs plan failed on {site.name} (exit {rc}): {err.getvalue().strip()}")
    return time.perf_counter() - t0


def traced_peak_mib(site: Path, flags: tuple[str, ...], out: Path) -> float:
    """Python-level peak allocation (MiB, tracemalloc) of one in-process plan."""
    tracemalloc.start()
    try:
        warm_run(site, flags, out)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def main_bench(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best is reported)")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    print(f"gcs plan end to end — Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs, best of {args.repeat}; load average {', '.join(f'{x:.2f}' for x in load0)}")
    result = {"python": platform.python_version(), "cpus": os.cpu_count(), "repeat": args.repeat,
              "load_average_before": [round(x, 2) for x in load0], "sites": []}
    print(f"{'site':<10} {'cold s':>7} {'peak RSS MiB':>13} {'warm s':>7} {'traced peak MiB':>16}")
    with tempfile.TemporaryDirectory(prefix="bench_plan.") as tmp:
        for name, site, flags in SITES:
            if not site.exists():
                print(f"{name:<10} skipped: {site} is missing")
                continue
            out = Path(tmp) / name
            cold = [cold_run(site, flags, out) for _ in range(args.repeat)]
            warm_run(site, flags, out)                            # warm-up (imports, numba kernels)
            warm = [warm_run(site, flags, out) for _ in range(args.repeat)]
            traced = traced_peak_mib(site, flags, out)
            print(f"{name:<10} {min(c[0] for c in cold):7.2f} {max(c[1] for c in cold):13.0f} "
                  f"{min(warm):7.2f} {traced:16.1f}")
            result["sites"].append({"site": name, "cold_s": round(min(c[0] for c in cold), 3),
                                    "peak_rss_mib": round(max(c[1] for c in cold)),
                                    "warm_s": round(min(warm), 3), "traced_peak_mib": round(traced, 1)})
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average now {', '.join(f'{x:.2f}' for x in result['load_average_after'])}")
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main_bench())
