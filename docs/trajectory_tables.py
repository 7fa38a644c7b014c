"""Render the README's measured tables from the files the benchmarks and experiments wrote.

    python docs/trajectory_tables.py           # rewrite every generated block of README.md
    python docs/trajectory_tables.py --check   # exit 1 if a block differs from its source (the test does this)

A block is the text between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``; NAME
picks a renderer below, which reads only its source file under ``bench/results/``:

  qlearning-methods                       ``python bench/bench_qlearning.py > bench/results/qlearning.txt`` (its printed output)
  fig4                                    ``gcs experiment convergence --out bench/results/fig4`` (convergence.csv)
  fig5                                    ``gcs experiment trajectory --out bench/results/fig5`` (trajectory.csv)
  route-bound                             ``python bench/bench_route_bound.py > bench/results/route_bound.txt`` (its printed output)
  sweep-speedup                           ``python bench/bench_experiments.py --json bench/results/sweep.json``
  scale                                   ``python bench/bench_scale.py --json bench/results/scale.json``
  plan-speed                              ``python bench/bench_plan.py --repeat 3 > bench/results/bench_plan.txt``
                                          (and ``bench_plan_before.txt``: the same script on the tree before)
  link-speed                              ``python bench/bench_link.py --speed --runs 5 > bench/results/link_speed.txt``
                                          (its printed output: the table and the load average)
  startup                                 ``python bench/bench_startup.py --repeat 5 --json bench/results/startup.json``
                                          and ``python bench/bench_plan.py --repeat 3 --json bench/results/plan.json``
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






_LINE = re.compile(r"^\s+(\S+)\s+legs optimal\s+(\d+)/(\d+)\s+tours optimal\s+(\d+)/(\d+)\s+updates\s+([\d.]+) M/s"
                   r"\s+first optimal episode: (.*)$")


def _bench_text(name: str) -> dict:
    """{instance set: {method: figures}} parsed from the printed output of bench/bench_qlearning.py."""
    out: dict = {}
    inst = None
    for line in (RESULTS / name).read_text().splitlines():
        m = re.match(r"^(\w+) instances, (\d+) episodes, (\d+) seeds:", line)
        if m:
            inst = m.group(1)
            out[inst] = {}
            continue
        m = _LINE.match(line)
        if m and inst:
            dist = dict(kv.split(":") for kv in m.group(7).split())
            out[inst][m.group(1)] = {"legs_optimal": int(m.group(2)), "legs": int(m.group(3)),
                                     "tours_optimal": int(m.group(4)), "tours": int(m.group(5)),
                                     "ups": float(m.group(6)), "first": dist}
    return out


def _first_of(d: dict) -> str:
    eps = [int(k) for k, v in d["first"].items() if k != "never" for _ in range(int(v))]
    if not eps:
        return "–"
    never = int(d["first"].get("never", 0))
    return f"{median(eps):g} / {max(eps)}" + (f" ({never} never)" if never else "")


def qlearning_methods() -> str:
    r = _bench_text("qlearning.txt")
    rows = ["| method | Fig. 4 legs · tours optimal | Fig. 5 legs · tours optimal | trap legs · tours optimal "
            "| first optimal episode, median / max (Fig. 4 · Fig. 5 · trap) | Q-updates/s (Fig. 4) |",
            "|---|---|---|---|---|---|"]
    for m, f4 in r["fig4"].items():
        sets = [r[i][m] for i in ("fig4", "fig5", "trap")]
        cells = [f"{d['legs_optimal']}/{d['legs']} · {d['tours_optimal']}/{d['tours']}" for d in sets]
        rows.append(f"| `{m}` | {' | '.join(cells)} | {' · '.join(_first_of(d) for d in sets)} | "
                    f"{f4['ups']:.2f} M |")
    f4 = r["fig4"]["qlutp*"]
    dist = ", ".join(f"{k}: {v}" for k, v in f4["first"].items())
    return "\n".join(rows) + f"\n\nQLUTP\\*'s first optimal episode on the {f4['legs']} Fig. 4 legs " \
        f"(episode: legs): {dist}."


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
    """From the printed output of bench/bench_route_bound.py: one line per planned site."""
    sites = []
    for line in (RESULTS / "route_bound.txt").read_text().splitlines():
        m = re.match(r"^\{'site': '([^']*)', 'planned': True, 'ratio': (?:np\.float64\()?([\d.]+)\)?, "
                     r"'flown': '(\w+)'", line)
        if m:
            sites.append((m.group(1), float(m.group(2)), m.group(3)))
    groups = {"examples (paper, Kawasaki)": [s for s in sites if not s[0].startswith("seed")],
              "random paper scenarios": [s for s in sites if s[0].startswith("seed")]}
    out = ["| sites | count | flown ÷ bound, worst | median | best | within 2 % | flown on the exact geometry |",
           "|---|---|---|---|---|---|---|"]
    for name, rs in groups.items():
        r = [x[1] for x in rs]
        out.append(f"| {name} | {len(r)} | {max(r):.4f} | {median(r):.4f} | {min(r):.4f} | "
                   f"{sum(x <= 1.02 for x in r)}/{len(r)} | {sum(x[2] == 'exact' for x in rs)}/{len(r)} |")
    ex = ", ".join(f"{n} {v:.4f}" for n, v, _ in groups["examples (paper, Kawasaki)"])
    return "\n".join(out) + f"\n\nExamples: {ex}."


def sweep_speedup() -> str:
    r = _json("sweep.json")
    out = ["| sweep | tasks | serial | `--jobs 2` | speed-up | identical CSV |", "|---|---|---|---|---|---|"]
    for name, d in r["sweeps"].items():
        out.append(f"| {name} | {d['tasks']} | {d['serial_s']:.1f} s | {d['jobs2_s']:.1f} s | "
                   f"×{d['serial_s'] / d['jobs2_s']:.2f} | {'yes' if d['identical'] else 'NO'} |")
    out += ["", f"`python bench/bench_experiments.py --json bench/results/sweep.json`: {r['cpus']} CPUs, "
            f"{_load(r)}; each run is a fresh `gcs experiment` process (worker start-up and imports included)."]
    return "\n".join(out)


def scale() -> str:
    r = _json("scale.json")
    lo = min(min(r["load_before"]), min(r["load_after"]))
    hi = max(max(r["load_before"]), max(r["load_after"]))
    out = [f"`gcs plan` with the defaults, fresh process, best of {r['repeat']} (load average {lo:.1f}–{hi:.1f} on "
           "the 2 cores while measured: prefer the CPU time):", "",
           "| site | plan wall | CPU | HPs | coverage | HP search | lower bound | gap | search | sorties |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for s in r["sites"]:
        flags = f" (`{' '.join(s['flags'])}`)" if s["flags"] else ""
        out.append(f"| {s['site']}{flags} | {s['wall_s']:.1f} s | {s['cpu_s']:.1f} s | {s['hps']} | "
                   f"{s['coverage_rate']:.3f} | {s['method']} | {s['lower_bound']} | {s['gap']:.2f} | "
                   f"{s['search_s']:.1f} s | {s['sorties']} |")
    return "\n".join(out)


def _bench_plan(name: str) -> dict:
    """The printed output of bench/bench_plan.py: tree, load averages and one row of figures per site."""
    out: dict = {"sites": {}}
    for line in (RESULTS / name).read_text().splitlines():
        if line.startswith("tree: "):
            out["tree"] = line[6:]
        elif line.startswith("load average "):
            when, value = line[len("load average "):].split(": ")
            out[when] = value.split()[0]
        else:
            f = line.split()
            if len(f) == 7 and re.fullmatch(r"[\d.]+", f[1]):
                out["sites"][f[0]] = dict(zip(("cold", "cold_cpu", "rss", "warm", "warm_cpu", "traced"), f[1:]))
    return out


def plan_speed() -> str:
    """bench/bench_plan.py on the tree before issue 11 and on this one, as printed: one row per tree and
    site, and this version's time as a multiple of the one before (issue 11 asks for at most 1.5 x)."""
    out = ["| tree | site | cold: wall / CPU s | peak RSS MiB | warm: wall / CPU s | load average (1 min) before → after |",
           "|---|---|---|---|---|---|"]
    runs = [(label, _bench_plan(name)) for name, label in (("bench_plan_before.txt", "before issue 11"),
                                                            ("bench_plan.txt", "this version"))]
    for label, r in runs:
        for site, f in r["sites"].items():
            out.append(f"| {label} ({r.get('tree', '?')}) | {site} | {f['cold']} / {f['cold_cpu']} | {f['rss']} | "
                       f"{f['warm']} / {f['warm_cpu']} | {r.get('before', '?')} → {r.get('after', '?')} |")
    (_, old), (_, new) = runs
    out.append("")
    for site in new["sites"]:
        if site in old["sites"]:
            a, b = old["sites"][site], new["sites"][site]
            ratio = {k: float(b[k]) / float(a[k]) for k in ("cold", "cold_cpu", "warm", "warm_cpu")}
            worst = max(ratio.values())
            out.append(f"{site}: this version ÷ before issue 11 = cold ×{ratio['cold']:.2f} (CPU ×{ratio['cold_cpu']:.2f}),"
                       f" warm ×{ratio['warm']:.2f} (CPU ×{ratio['warm_cpu']:.2f}): "
                       f"{'within' if worst <= 1.5 else '**beyond**'} issue 11's 1.5 ×.  ")
    return "\n".join(out).rstrip()


def _load(d: dict) -> str:
    return f"load average {d['load_average_before'][0]:.2f} → {d['load_average_after'][0]:.2f} (1 min)"


def startup() -> str:
    """Issue 10's start-up figures and the plan time, from bench_startup.py and bench_plan.py."""
    s, p = _json("startup.json"), _json("plan.json")
    out = ["| fresh process | best | median | target |", "|---|---|---|---|"]
    for d in s["cases"]:
        name, t = d["what"], d["target_s"]
        verdict = f"≤ {t:g} s: {'met' if d['best_s'] <= t else '**not met**'}" if t is not None else ""
        out.append(f"| {name} | {d['best_s']:.3f} s | {d['median_s']:.3f} s | {verdict} |")
    imports = ", ".join(f"{k} {v:.3f}" for k, v in s["imports_s"][:6])
    out += ["", f"`python bench/bench_startup.py --repeat {s['repeat']}` ({s['cpus']} CPUs, Python {s['python']}, "
            f"{_load(s)}). Import self time of that plan run by package: {imports} s; all imports "
            f"{s['imports_total_s']:.3f} s.", "",
            "| `gcs plan` | cold: fresh process, wall / CPU | peak RSS | warm: in-process, wall / CPU | traced peak |",
            "|---|---|---|---|---|"]
    for d in p["sites"]:
        out.append(f"| {d['site']} | {d['cold_s']:.2f} / {d['cold_cpu_s']:.2f} s | {d['peak_rss_mib']} MiB | "
                   f"{d['warm_s']:.2f} / {d['warm_cpu_s']:.2f} s | {d['traced_peak_mib']:.1f} MiB |")
    out += ["", f"`python bench/bench_plan.py --repeat {p['repeat']} --json bench/results/plan.json` on "
            f"{p.get('tree', '?')}, best of {p['repeat']} ({_load(p)})."]
    return "\n".join(out)


def link_speed() -> str:
    """bench/bench_link.py --speed as printed: its table, and the machine line."""
    lines = (RESULTS / "link_speed.txt").read_text().splitlines()
    table = [line for line in lines if line.startswith("|")]
    machine = [line for line in lines if line.startswith("machine:")]
    return "\n".join(table + ([""] + machine if machine else []))


RENDERERS = {"qlearning-methods": qlearning_methods, "fig4": fig4,
             "fig5": fig5, "route-bound": route_bound, "sweep-speedup": sweep_speedup, "scale": scale,
             "plan-speed": plan_speed, "startup": startup, "link-speed": link_speed}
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
