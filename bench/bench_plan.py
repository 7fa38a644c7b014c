"""Benchmark: end-to-end ``gcs plan`` time and peak memory on the two example sites.

Run from the repository root:  ``python bench/bench_plan.py [--repeat 3]``

1. the paper's site: ``examples/paper_site.geojson`` with the defaults (Δl = 20 m,
   band 120–180 m, head + 4 tails, QLUTP*, 40 episodes per leg);
2. Kawasaki real buildings: ``examples/kawasaki_site.geojson`` (1,374 footprints)
   with ``--alt-min 30 --alt-max 100 --cell 10``.

For each site it prints

* **cold**: wall time of ``python -m gcs plan …`` as a fresh process (interpreter start,
  imports, numba's cached kernels, planning, writing), best of ``--repeat``, its CPU time
  (user + system of that child, best of ``--repeat``) and the process's peak resident memory
  (``ru_maxrss`` of that child, from ``os.wait4``);
* **warm**: ``gcs.cli.main(["plan", …])`` in this process after one warm-up run, best of
  ``--repeat`` wall and CPU (what a long-lived caller pays), and the Python-level peak allocation
  of one run (tracemalloc: numpy arrays and Python objects; GEOS's C heap is not traced).

The machine's load average is printed before and after: on a shared machine the CPU times are
the figures to compare.  ``python bench/bench_plan.py --repeat 3 > bench/results/bench_plan.txt``
keeps the printed output; ``--json PATH`` also writes the figures there (``bench/results/plan.json``
is what ``docs/trajectory_tables.py`` renders into the README).  The child processes run without
``PYTHONDONTWRITEBYTECODE`` (a warm bytecode cache, as an installed gcs has; the first cold run
writes it).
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


def cold_run(site: Path, flags: tuple[str, ...], out: Path) -> tuple[float, float, float]:
    """(wall seconds, peak RSS MiB, CPU seconds) of one ``python -m gcs plan`` child process."""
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
    return wall, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime      # Linux: KiB


def warm_run(site: Path, flags: tuple[str, ...], out: Path) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of ``gcs.cli.main(["plan", …])`` in this process."""
    argv = ["plan", "--area", str(site), "--out", str(out), "--quiet", *flags]
    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.redirect_stderr(io.StringIO()) as err:
        rc = main(argv)
    if rc != 0:
        raise SystemExit(f"gcs plan failed on {site.name} (exit {rc}): {err.getvalue().strip()}")
    return time.perf_counter() - t0, time.process_time() - c0


def traced_peak_mib(site: Path, flags: tuple[str, ...], out: Path) -> float:
    """Python-level peak allocation (MiB, tracemalloc) of one in-process plan."""
    tracemalloc.start()
    try:
        warm_run(site, flags, out)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def _tree() -> str:
    """The commit measured (``git describe``), or '?' outside a git checkout."""
    try:
        return subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"], capture_output=True,
                              text=True, timeout=10).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        return "?"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main_bench(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best is reported)")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    result = {"python": platform.python_version(), "cpus": os.cpu_count(), "repeat": args.repeat,
              "tree": _tree(), "load_average_before": [round(x, 2) for x in load0], "sites": []}
    print(f"gcs plan end to end — Python {platform.python_version()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs, best of {args.repeat}")
    print(f"tree: {_tree()}")
    print(f"load average before: {_load()}")
    print(f"{'site':<10} {'cold s':>7} {'cold CPU s':>11} {'peak RSS MiB':>13} {'warm s':>7} {'warm CPU s':>11} "
          f"{'traced peak MiB':>16}")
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
            print(f"{name:<10} {min(c[0] for c in cold):7.2f} {min(c[2] for c in cold):11.2f} "
                  f"{max(c[1] for c in cold):13.0f} {min(w[0] for w in warm):7.2f} {min(w[1] for w in warm):11.2f} "
                  f"{traced:16.1f}")
            result["sites"].append({"site": name, "cold_s": round(min(c[0] for c in cold), 3),
                                    "cold_cpu_s": round(min(c[2] for c in cold), 3),
                                    "peak_rss_mib": round(max(c[1] for c in cold)),
                                    "warm_s": round(min(w[0] for w in warm), 3),
                                    "warm_cpu_s": round(min(w[1] for w in warm), 3),
                                    "traced_peak_mib": round(traced, 1)})
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average after: {_load()}")
    write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main_bench())
