"""Robustness sweep: plan and review many paper scenarios with several options; print every failure.

    python bench/sweep_plans.py [--seeds 12]

A plan that `gcs plan` refuses with a clear error is counted as a refusal; a plan that is written but
fails `gcs review` is a planner bug.
"""

import argparse
import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.cli import main  # noqa: E402

VARIANTS = ([], ["--formation", "line"], ["--formation", "vee", "--tails", "3"], ["--hp-method", "kmeans"],
            ["--template", "survey-fast"], ["--planner", "exact"], ["--autopilot", "px4"])


def run(seeds: int) -> int:
    refused, broken, ok = [], [], 0
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            site = f"{tmp}/s{seed}.geojson"
            main(["scenario", "paper", "--seed", str(seed), "--users", str(30 + 2 * seed), "--out", site, "--quiet"])
            for extra in VARIANTS:
                out, err, rep = f"{tmp}/p{seed}", io.StringIO(), io.StringIO()
                with contextlib.redirect_stderr(err):
                    rc = main(["plan", "--quiet", "--area", site, "--out", out, *extra])
                if rc != 0:
                    refused.append((seed, extra, err.getvalue().strip()))
                    continue
                with contextlib.redirect_stdout(rep):
                    rc = main(["review", out, "--no-html"])
                if rc != 0:
                    broken.append((seed, extra, [ln for ln in rep.getvalue().splitlines() if "FAIL" in ln]))
                else:
                    ok += 1
    total = seeds * len(VARIANTS)
    print(f"{total} plans ({seeds} seeds x {len(VARIANTS)} variants) in {time.perf_counter() - t0:.1f} s: "
          f"{ok} written and passing review, {len(refused)} refused, {len(broken)} written but failing review")
    for r in refused + broken:
        print("  ", r)
    return 1 if broken else 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    sys.exit(run(ap.parse_args().seeds))
