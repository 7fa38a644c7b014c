"""What a fresh ``gcs plan`` process loads: only what the run needs (issue 10's start-up target).

Times are bench/bench_startup.py's business; these tests pin the module set, which is what
the start-up time is made of, and which a stray import at module level would silently grow.
"""

from __future__ import annotations

import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"

#: loaded by none of the default plan's steps (SciPy's heavy packages and its own __init__, numpy.ma,
#: K-means, plotting, terrain following, pyproj's network code (tests/test_proj.py), pymavlink's
#: ardupilotmega dialect (gcs.mission.items writes common's constants, the same values)), numba and
#: scipy.sparse (QLUTP*'s kernels and Dijkstra are C: gcs/trajectory/_native.py)
NOT_FOR_A_PLAN = ("scipy.optimize", "scipy.linalg", "scipy.sparse.linalg", "scipy.special", "scipy.fft",
                  "scipy._lib", "numpy.ma", "sklearn", "matplotlib", "joblib", "rasterio", "mavsdk",
                  "gcs.terrain_follow", "pyproj.network", "urllib.request",
                  "pymavlink.dialects.v20.ardupilotmega", "numba", "llvmlite", "scipy.sparse")


def _not_for_a_plan() -> tuple[str, ...]:
    """NOT_FOR_A_PLAN, less numba and scipy.sparse where no C compiler builds the native library
    (their fallbacks then run, as documented)."""
    from gcs.trajectory import _native
    fallback = ("numba", "llvmlite", "numpy.ma", "scipy.sparse", "scipy._lib")
    return NOT_FOR_A_PLAN if _native.library() is not None else tuple(m for m in NOT_FOR_A_PLAN if m not in fallback)


def _run(code: str) -> str:
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def test_a_default_plan_loads_none_of_the_heavy_packages_it_does_not_use(tmp_path):
    out = _run("import sys\n"
               "from gcs.cli import main\n"
               f"rc = main(['plan', '--area', {str(PAPER)!r}, '--out', {str(tmp_path / 'plan')!r}, '--quiet'])\n"
               f"print(rc, sorted(m for m in {_not_for_a_plan()!r} if m in sys.modules))\n")
    assert out == "0 []"
    assert (tmp_path / "plan" / "manifest.json").is_file()


def test_a_plans_imports_load_no_scipy_sparse():
    # scipy.sparse (~0.14 s) comes with the first Dijkstra (gcs.graph), not with gcs's modules
    out = _run("import sys\n"
               "import gcs.cli, gcs.commands.plan, gcs.plan, gcs.site, gcs.writer, gcs.output, gcs.mission.templates\n"
               "print(sorted(m for m in sys.modules if m.startswith('scipy.sparse')))\n")
    assert out == "[]"


def _bfs(nxt: np.ndarray, source: int) -> list[int]:
    dist = [-1] * len(nxt)
    dist[source] = 0
    todo = deque([source])
    while todo:
        s = todo.popleft()
        for t in nxt[s]:
            if t >= 0 and dist[t] < 0:
                dist[t] = dist[s] + 1
                todo.append(t)
    return dist


def test_a_cached_kernel_loads_without_numbas_full_target_setup_and_gives_the_same_answer():
    rng = np.random.default_rng(5)
    nxt = np.where(rng.random((40, 6)) < 0.6, rng.integers(0, 40, (40, 6)), -1).astype(np.int64)
    code = ("import sys, numpy as np\n"
            "from gcs.trajectory import _kernels as K\n"
            f"nxt = np.array({nxt.tolist()!r}, dtype=np.int64)\n"
            "d = K.bfs_distance(nxt, 0)\n"
            "print(d.tolist(), 'numba.np.arraymath' in sys.modules, 'scipy.linalg' in sys.modules)\n")
    _run(code)                                      # compiles (and caches) if nothing is cached yet
    dist, full_setup, linalg = _run(code).rsplit(" ", 2)
    assert dist == str(_bfs(nxt, 0))
    assert (full_setup, linalg) == ("False", "False")
