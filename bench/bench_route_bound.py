"""Benchmark: the head's flown route against the physical bound, on the examples and random scenarios.

    python bench/bench_route_bound.py [--seeds 20] [--json FILE] > bench/results/route_bound.txt

Each site is planned with ``gcs plan`` (defaults; Kawasaki with examples/kawasaki.toml); the bound is
recomputed from the written files by the test's own code (tests/test_route_bound.py: json, pyproj,
shapely, scipy — none of the planner's): the shortest closed planar tour from the head's launch spot
through the HPs around every blocking footprint and no-fly zone grown by R + clearance, best HP order.
Printed: flown ÷ bound per site, and worst / median / best per group, and whether the manifest says
the route was flown on the exact geometry (``route.flown``) or kept from the grid.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import write_json  # noqa: E402
from test_route_bound import _ratio  # noqa: E402

from gcs.cli import main as gcs  # noqa: E402


def plan_ratio(tmp: Path, name: str, args: list[str]) -> dict:
    out = tmp / name
    t0 = time.perf_counter()
    rc = gcs(["plan", *args, "--out", str(out), "--quiet"])
    dt = time.perf_counter() - t0
    if rc != 0:
        return {"site": name, "planned": False}
    man = json.loads((out / "manifest.json").read_text())
    return {"site": name, "planned": True, "ratio": float(_ratio(out, man)), "flown": man["route"].get("flown", "grid"),
            "plan_s": dt}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="random paper scenarios (default 20)")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args()
    rows: dict[str, list[dict]] = {"examples": [], "random paper scenarios": []}
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        for name, a in (("paper_site", ["--area", str(ROOT / "examples/paper_site.geojson")]),
                        ("kawasaki_site", ["--area", str(ROOT / "examples/kawasaki_site.geojson"),
                                           "--config", str(ROOT / "examples/kawasaki.toml")])):
            rows["examples"].append(plan_ratio(tmp, name, a))
            print(rows["examples"][-1], flush=True)
        for seed in range(args.seeds):
            site = tmp / f"scenario{seed}.geojson"
            gcs(["scenario", "paper", "--users", "40", "--seed", str(seed), "--out", str(site), "--quiet"])
            rows["random paper scenarios"].append(plan_ratio(tmp, f"seed {seed}", ["--area", str(site)]))
            print(rows["random paper scenarios"][-1], flush=True)
    groups = {}
    for name, rs in rows.items():
        ok = [r["ratio"] for r in rs if r["planned"]]
        groups[name] = {"count": len(ok), "worst": max(ok), "median": statistics.median(ok), "best": min(ok),
                        "within_2pct": int(sum(r <= 1.02 for r in ok)),
                        "flown_exact": sum(r["flown"] == "exact" for r in rs if r["planned"]),
                        "not_planned": sum(not r["planned"] for r in rs)}
        g = groups[name]
        print(f"{name:24s} {g['count']:3d} sites  route/bound worst {g['worst']:.4f}  median {g['median']:.4f}  "
              f"best {g['best']:.4f}  within 2 %: {g['within_2pct']}/{g['count']}  flown on the exact geometry: "
              f"{g['flown_exact']}/{g['count']}", flush=True)
    write_json(args.json, {"groups": groups, "sites": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
