"""Coverage-as-flown sweep (issue 11): many paper scenarios, each planned, each checked from its files alone.

    python bench/sweep_coverage_as_flown.py [--seeds 20] [--method-seeds 5]

The check is tests/test_coverage_as_flown.py's (own geometry, files only). The test suite keeps a few
representative seeds; this runs the whole sweep and prints each plan's margin (served as flown / M minus
Υ_Th), tightest first, so the seeds the suite keeps can be chosen where the margin is smallest.
Exit code 1 if any plan serves fewer GUs than its threshold or its manifest claims more than its files serve.
"""

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from test_coverage_as_flown import plan, scenario, served_as_flown  # noqa: E402


def run(seeds: int, method_seeds: int) -> int:
    rows = []
    cases = [(s, None) for s in range(1, seeds + 1)]
    cases += [(s, m) for s in range(1, method_seeds + 1) for m in ("kmeans", "greedy")]
    for seed, method in cases:
        with tempfile.TemporaryDirectory() as tmp:
            t = Path(tmp)
            out = plan(t, scenario(t, seed), *(("--hp-method", method) if method else ()))
            served, m, man = served_as_flown(out)
            th, claimed = man["coverage"]["threshold"], man["coverage"]["covered"]
            rows.append((served / m - th, seed, method or "default", served, m, claimed))
    bad = [r for r in rows if r[0] < 0 or r[5] > r[3]]
    print(f"{len(rows)} plans: {len(rows) - len(bad)} serve their threshold as flown, {len(bad)} do not")
    print("margin  seed  method   served/M  claimed")
    for margin, seed, method, served, m, claimed in sorted(rows):
        print(f"{margin:+.3f}  {seed:4d}  {method:8s} {served:3d}/{m:<4d}  {claimed}")
    return 1 if bad else 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--method-seeds", type=int, default=5)
    a = ap.parse_args()
    sys.exit(run(a.seeds, a.method_seeds))
