"""Benchmark: `gcs plan` at scale — 1,000 GUs in the paper's area, 3,000 GUs and the 6 km site (issue 13).

Run from the repository root:  ``python bench/bench_scale.py [--repeat 1] [--json bench/results/scale.json]``
(the README's table is rendered from that file by ``python docs/trajectory_tables.py``).

Sites (``gcs.scenario.paper_scenario``, seed 1, written to a temporary folder):

* ``paper area, 1,000 GUs``: the paper's 2 km × 2 km scenario with 1,000 GUs, 60 buildings;
* ``6 km, 3,000 GUs``: a 6 km × 6 km area, 3,000 GUs, 400 buildings;
* ``6 km site, 300 GUs``: the issue's 6 km × 6 km site with 300 GUs (more than one battery: sorties).

Each is planned with the defaults (``python -m gcs plan --area SITE --out DIR --json``) in a
fresh process; the wall time (best of ``--repeat``) and the child's CPU time (user + system:
the work itself, whatever else shares the cores) are printed with what the plan reports:
HPs, coverage, the HP search's method, its lower bound and gap, its own time, and the sorties.
The machine's load average is printed too: the timings are taken on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.scenario import dumps_geojson, paper_scenario  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_json  # noqa: E402

SITES = (        # name, scenario, extra flags
    ("paper area, 1,000 GUs", dict(users=1000, seed=1), ()),
    ("6 km, 3,000 GUs", dict(users=3000, seed=1, side_m=6000.0, buildings=400), ()),
    ("6 km site, 300 GUs", dict(users=300, seed=1, side_m=6000.0, buildings=400), ()),
)


def plan_once(site: Path, out: Path, flags=()) -> tuple[float, float, dict]:
    """(wall s, CPU s of the child, --json summary) of one fresh ``python -m gcs plan``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [sys.executable, "-m", "gcs", "plan", "--area", str(site), "--out", str(out), "--json", *flags]
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as so, tempfile.TemporaryFile("w+") as se:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=so, stderr=se, text=True)
        _pid, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        so.seek(0)
        se.seek(0)
        out_text, err_text = so.read(), se.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"gcs plan failed on {site.name}: {err_text.strip()}")
    return wall, usage.ru_utime + usage.ru_stime, json.loads(out_text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = ap.parse_args()
    load_before = os.getloadavg()
    rows = []
    print(f"load average before: {' '.join(f'{x:.1f}' for x in load_before)} (2 cores)")
    print(f"{'site':<24} {'plan wall s':>11} {'CPU s':>6} {'HPs':>4} {'coverage':>8} {'search':<26} {'bound':>5} "
          f"{'gap':>5} {'search s':>8} {'sorties':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for name, kw, flags in SITES:
            site = Path(tmp) / f"{name.split(',')[0].replace(' ', '_')}_{kw['users']}.geojson"
            site.write_text(dumps_geojson(paper_scenario(**kw)))
            runs = [plan_once(site, Path(tmp) / f"out{i}", flags) for i in range(args.repeat)]
            wall, cpu, s = min(runs, key=lambda r: r[0])
            h = s.get("hp_search", {})
            sorties = s.get("sorties", {}).get("count", 1)
            print(f"{name:<24} {wall:>11.1f} {cpu:>6.1f} {s['hps']:>4} {s['coverage_rate']:>8.3f} {h.get('method', '-'):<26} "
                  f"{h.get('lower_bound', '-'):>5} {h.get('gap', 0):>5.2f} {h.get('seconds', 0):>8.1f} {sorties:>7}")
            rows.append({"site": name, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "hps": s["hps"],
                         "coverage_rate": s["coverage_rate"], "method": h.get("method"),
                         "lower_bound": h.get("lower_bound"), "gap": h.get("gap"),
                         "search_s": h.get("seconds"), "sorties": sorties, "flags": list(flags)})
    load_after = os.getloadavg()
    print(f"load average after:  {' '.join(f'{x:.1f}' for x in load_after)}")
    write_json(args.json, {"sites": rows, "repeat": args.repeat, "load_before": [round(x, 2) for x in load_before],
                           "load_after": [round(x, 2) for x in load_after]})


if __name__ == "__main__":
    main()
