"""Render the README's measured tables from the files the benchmarks and experiments wrote.

    python docs/trajectory_tables.py           # rewrite every generated block of README.md
    python docs/trajectory_tables.py --check   # exit 1 if a block differs from its source (the test does this)

A block is the text between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; NAME
picks a renderer below, which reads only its source file under ``bench/results/``:

  qlearning-methods, qlearning-ablation   ``python bench/bench_qlearning.py --ablation --json bench/results/qlearning.json``
  fig4                                    ``gcs experiment convergence --out bench/results/fig4`` (convergence.csv)
  fig5                                    ``gcs experiment trajectory --out bench/results/fig5`` (trajectory.csv)
  route-bound                             ``python bench/bench_route_bound.py --json bench/results/route_bound.json``
  sweep-speedup                           ``python bench/bench_experiments.py --json bench/results/sweep.json``
"""

from __future__ import annotations

import csv
import json
import re
import sys
from collections import defaultdict
from pathlib import Path
from statistics import median

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
README = ROOT / "README.md"


def _json(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def _csv(name: str) -> list[dict]:
    with open(RESULTS / name, newline="") as f:
        return list(csv.DictReader(f))


def _frac(d: dict, what: str) -> str:
    return f"{d[what + '_optimal']}/{d[what]}"


def _first(d: dict) -> str:
    if d["first_optimal_median"] is None:
        return "–"
    never = d["first_optimal_episode"].get("never", 0)
    return f"{d['first_optimal_median']:g} / {d['first_optimal_max']}" + (f" ({never} never)" if never else "")


def qlearning_methods() -> str:
    r = _json("qlearning.json")
    rows = ["| method | Fig. 4 legs optimal | Fig. 4 tours optimal | Fig. 5 legs optimal | Fig. 5 tours optimal "
            "| trap legs / tours optimal | first optimal episode, median / max (Fig. 4) | Q-updates/s (Fig. 4) |",
            "|---|---|---|---|---|---|---|---|"]
    for m, f4 in r["methods"]["fig4"].items():
        f5, tr = r["methods"]["fig5"][m], r["methods"]["trap"][m]
        ups = f"{f4['updates_per_s'] / 1e6:.2f} M" if f4["updates_per_s"] else "–"
        rows.append(f"| `{m}` | {_frac(f4, 'legs')} | {_frac(f4, 'tours')} | {_frac(f5, 'legs')} | "
                    f"{_frac(f5, 'tours')} | {_frac(tr, 'legs')} · {_frac(tr, 'tours')} | {_first(f4)} | {ups} |")
    f4 = r["methods"]["fig4"]["qlutp*"]["first_optimal_episode"]
    dist = ", ".join(f"{k}: {v}" for k, v in f4.items())
    big = r["large"]
    return "\n".join(rows) + f"\n\nQLUTP\\*'s first optimal episode on the {r['methods']['fig4']['qlutp*']['legs']} " \
        f"Fig. 4 legs (episode: legs): {dist}. On a 6 km × 6 km site at Δl = 20 m " \
        f"({' × '.join(map(str, big['shape']))} cubes, 12 HPs) QLUTP\\* trains all {big['legs']} legs in " \
        f"{big['seconds']:.2f} s, {big['legs_optimal']}/{big['legs']} optimal (longest {big['longest_leg']} steps), " \
        f"{big['peak_mib']:.1f} MiB peak traced."


def qlearning_ablation() -> str:
    r = _json("qlearning.json")["ablation"]
    rows = ["| QLUTP\\* with … | Fig. 4 legs · tours optimal | Fig. 5 legs · tours optimal | trap legs · tours |",
            "|---|---|---|---|"]
    for name, d in r.items():
        rows.append(f"| {name} | " + " | ".join(f"{_frac(d[i], 'legs')} · {_frac(d[i], 'tours')}"
                                               for i in ("fig4", "fig5", "trap")) + " |")
    return "\n".join(rows)


def fig4() -> str:
    rows = _csv("fig4/convergence.csv")
    exact = {(r["seed"], r["leg"]): int(r["steps"]) for r in rows if r["method"] == "exact"}
    per = defaultdict(dict)
    for r in rows:
        if r["method"] != "exact":
            per[r["method"]].setdefault((r["seed"], r["leg"]), {})[int(r["episode"])] = int(r["steps"])
    last = max(int(r["episode"]) for r in rows)
    eps = sorted({e for e in (1, 5, last) if e <= last})
    out = [f"| method | median steps in episode {' / '.join(map(str, eps))} | legs whose episode {last} is optimal | "
           "first optimal episode, median / max |", "|---|---|---|---|"]
    for m, legs in per.items():
        med = " / ".join(f"{median(v[e] for v in legs.values()):g}" for e in eps)
        opt = sum(v[last] == exact[k] for k, v in legs.items())
        firsts = [min((e for e, s in v.items() if s == exact[k]), default=None) for k, v in legs.items()]
        hit = [f for f in firsts if f is not None]
        first = f"{median(hit):g} / {max(hit)}" if hit else "–"
        if hit and len(hit) < len(firsts):
            first += f" ({len(firsts) - len(hit)} never)"
        out.append(f"| `{m}` | {med} | {opt}/{len(legs)} | {first} |")
    out.append(f"| `exact` (the optimum, episode 0) | {median(exact.values()):g} | – | – |")
    return "\n".join(out)


def fig5() -> str:
    rows = _csv("fig5/trajectory.csv")
    ns = sorted({int(r["hps"]) for r in rows})
    methods = list(dict.fromkeys(r["method"] for r in rows))
    out = ["| method | tours reached (" + " / ".join(f"N = {n}" for n in ns) + ") | mean grid steps | "
           "mean flown length |", "|---|---|---|---|"]
    for m in methods:
        reached, steps, length = [], [], []
        for n in ns:
            rs = [r for r in rows if r["method"] == m and int(r["hps"]) == n]
            ok = [r for r in rs if r["reached"] == "true"]
            reached.append(f"{len(ok)}/{len(rs)}")
            steps.append(f"{sum(int(r['steps']) for r in ok) / len(ok):.1f}" if ok else "–")
            length.append(f"{sum(float(r['length_m']) for r in ok) / len(ok):.0f}" if ok else "–")
        out.append(f"| `{m}` | {' · '.join(reached)} | {' / '.join(steps)} | {' / '.join(length)} m |")
    return "\n".join(out)


def route_bound() -> str:
    r = _json("route_bound.json")
    out = ["| sites | count | flown ÷ bound, worst | median | best | within 2 % | flown on the exact geometry |",
           "|---|---|---|---|---|---|---|"]
    for name, d in r["groups"].items():
        out.append(f"| {name} | {d['count']} | {d['worst']:.4f} | {d['median']:.4f} | {d['best']:.4f} | "
                   f"{d['within_2pct']}/{d['count']} | {d['flown_exact']}/{d['count']} |")
    return "\n".join(out)


def sweep_speedup() -> str:
    r = _json("sweep.json")
    out = ["| sweep | tasks | serial | `--jobs 2` | speed-up | identical CSV |", "|---|---|---|---|---|---|"]
    for name, d in r["sweeps"].items():
        out.append(f"| {name} | {d['tasks']} | {d['serial_s']:.1f} s | {d['jobs2_s']:.1f} s | "
                   f"×{d['serial_s'] / d['jobs2_s']:.2f} | {'yes' if d['identical'] else 'NO'} |")
    return "\n".join(out)


RENDERERS = {"qlearning-methods": qlearning_methods, "qlearning-ablation": qlearning_ablation, "fig4": fig4,
             "fig5": fig5, "route-bound": route_bound, "sweep-speedup": sweep_speedup}
_BLOCK = re.compile(r"(<!-- generated:([\w-]+) -->\n)(.*?)(<!-- /generated:\2 -->)", re.S)


def render(text: str) -> str:
    """``text`` with every generated block re-rendered from its source."""
    return _BLOCK.sub(lambda m: m.group(1) + RENDERERS[m.group(2)]() + "\n" + m.group(4), text)


def blocks(text: str) -> list[str]:
    """Names of the generated blocks in ``text``."""
    return [m.group(2) for m in _BLOCK.finditer(text)]


def main(argv: list[str]) -> int:
    text = README.read_text()
    new = render(text)
    if "--check" in argv:
        if new != text:
            print("README.md: generated tables differ from bench/results/: run python docs/trajectory_tables.py",
                  file=sys.stderr)
            return 1
        return 0
    README.write_text(new)
    print(f"README.md: {len(blocks(text))} generated blocks rendered")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
