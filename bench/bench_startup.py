"""Benchmark: how fast ``gcs`` starts, in fresh processes.

Run from the repository root:  ``python bench/bench_startup.py [--repeat 5]``

Prints, best and median of ``--repeat`` fresh ``python -m gcs`` processes (wall time, from spawn to exit):

* ``python -c pass``: the interpreter alone, the floor under every figure;
* ``gcs --version`` and ``gcs --help``: no pipeline module is imported (target <= 0.3 s);
* ``gcs plan`` on ``examples/paper_site.geojson`` with the defaults, after one warm-up run so that
  QLUTP*'s C kernels are built and cached (``gcs/trajectory/_native.py``; numba's on-disk cache
  instead when they cannot be built) (target <= 0.6 s);

then what it is made of, each in fresh processes too:

* ``floor: numpy shapely pymavlink, PROJ's and HiGHS's compiled parts``: importing just the
  third-party code a plan cannot do without, the way the plan imports it: numpy; shapely for the
  geometry; pymavlink's common dialect for the MAVLink enums; pyproj's compiled transformer
  without ``pyproj/__init__`` (``gcs/_proj.py``) and SciPy's HiGHS without ``scipy/__init__``
  (``gcs/_scipy_parts.py``); ctypes for the C kernels (QLUTP* and Dijkstra are C, so a default
  plan imports neither numba nor ``scipy.sparse``) — the floor under any ``gcs plan`` built on them;
* ``all of a plan's imports``: every module ``gcs plan`` imports, before it plans anything;

and the top-level packages by import time (``python -X importtime``) and the machine's load
average, since other work on the machine slows every figure.

Python's bytecode cache is warm too: the warm-up run is made without ``PYTHONDONTWRITEBYTECODE``
(which some shells and CI set), so that gcs's own modules are not recompiled from source in every
run, as they are not for an installed gcs.  ``--json PATH`` also writes the figures there
(``bench/results/startup.json`` is what the README's table is rendered from).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import write_json

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
ENV.pop("PYTHONDONTWRITEBYTECODE", None)        # a warm bytecode cache, as an installed gcs has
#: the third-party imports no gcs plan can do without (see the module doc)
FLOOR = ("import numpy, shapely, ctypes; from pymavlink.dialects.v20 import common; "
         "from gcs._proj import from_pipeline; from gcs._scipy_parts import highs_core; "
         "from_pipeline('+proj=noop'); highs_core()")
#: every module a default gcs plan imports before it plans (gcs.commands.plan imports the rest lazily)
PLAN_IMPORTS = ("import gcs.cli, gcs.commands.plan, gcs.plan, gcs.site, gcs.writer, gcs.output, "
                "gcs.mission.templates")


def wall(cmd: list[str]) -> float:
    """Seconds from spawn to exit of ``cmd`` (its output discarded); SystemExit if it fails."""
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed (exit {p.returncode}): {p.stderr.strip()}")
    return dt


def import_times(cmd: list[str]) -> list[tuple[str, float]]:
    """Top-level packages by self import time (s) in one run of ``cmd`` under ``-X importtime``."""
    p = subprocess.run([sys.executable, "-X", "importtime", *cmd], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    per: dict[str, float] = {}
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m:
            top = m[2].split(".")[0]
            per[top] = per.get(top, 0.0) + int(m[1]) / 1e6
    return sorted(per.items(), key=lambda kv: -kv[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="fresh processes per figure (default 5)")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args()
    load0 = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, Python "
          f"{platform.python_version()}; load average {', '.join(f'{x:.2f}' for x in load0)}")
    result = {"python": platform.python_version(), "cpus": os.cpu_count(), "repeat": args.repeat,
              "load_average_before": [round(x, 2) for x in load0], "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "plan"
        gcs = [sys.executable, "-m", "gcs"]
        plan = [*gcs, "plan", "--area", str(PAPER), "--out", str(out), "--quiet"]
        wall(plan)                                          # build the C kernels (and warm the OS file cache)
        cases = [("python -c pass", [sys.executable, "-c", "pass"], None),
                 ("gcs --version", [*gcs, "--version"], None),
                 ("gcs --help", [*gcs, "--help"], 0.3),
                 ("floor: numpy shapely pymavlink, PROJ's and HiGHS's compiled parts", [sys.executable, "-c", FLOOR], None),
                 ("all of a plan's imports", [sys.executable, "-c", PLAN_IMPORTS], None),
                 ("gcs plan, paper example, warm JIT cache", plan, 0.6)]
        print(f"{'what':<58} {'best':>7} {'median':>7}  target")
        for name, cmd, target in cases:
            times = [wall(cmd) for _ in range(args.repeat)]
            best, med = min(times), statistics.median(times)
            verdict = "" if target is None else f"<= {target:g} s: {'met' if best <= target else 'NOT met'}"
            print(f"{name:<58} {best:>6.3f}s {med:>6.3f}s  {verdict}")
            result["cases"].append({"what": name, "best_s": round(best, 4), "median_s": round(med, 4),
                                    "target_s": target})
        print("import time of that plan run, by top-level package (self time, s):")
        tops = import_times(plan[1:])
        print("  " + ", ".join(f"{k} {v:.3f}" for k, v in tops[:10]) + f"; all imports {sum(v for _, v in tops):.3f}")
    result["imports_s"] = [[k, round(v, 4)] for k, v in tops[:10]]
    result["imports_total_s"] = round(sum(v for _, v in tops), 4)
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average now {', '.join(f'{x:.2f}' for x in result['load_average_after'])}")
    write_json(args.json, result)


if __name__ == "__main__":
    main()
