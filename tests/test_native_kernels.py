"""QLUTP*'s C kernels (gcs/trajectory/_native.py, _dyna.c) against numba's (_dyna.py): bit-identical
outputs on random grids, the same legs and plans either way, and a silent fallback to numba when the
C library cannot be built or loaded."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from gcs.config import TrajectoryConfig
from gcs.errors import ConfigError
from gcs.grid import Grid
from gcs.trajectory import _dyna as D
from gcs.trajectory import _native as N
from gcs.trajectory.qlearning import train_leg

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
needs_cc = pytest.mark.skipif(N._compiler() is None, reason="no C compiler (cc or $CC): the native kernels "
                              "cannot be built here, numba's are used")


@pytest.fixture
def fresh_native(monkeypatch, tmp_path):
    """_native with nothing loaded yet, an empty cache directory and a private temporary directory."""
    monkeypatch.setattr(N, "_lib", None)
    monkeypatch.setattr(N, "_tried", False)
    monkeypatch.setenv("GCS_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("GCS_KERNELS", raising=False)
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    return tmp_path


@pytest.fixture(scope="module")
def native():
    if N.library() is None:
        pytest.fail(f"the native kernels do not build although a compiler exists: {N._why}")
    return N


def same(a, b) -> None:
    """Bit-identical arrays (dtype, shape and every byte: stricter than np.array_equal)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a, b) and a.tobytes() == b.tobytes()


def random_case(seed: int):
    """A random small box with random blocked cubes, a free start and goal, and learner settings."""
    rng = np.random.default_rng(seed)
    shape = tuple(int(v) for v in rng.integers(2, 7, size=3))
    n = int(np.prod(shape))
    blocked = rng.random(n) < rng.uniform(0.0, 0.4)
    free = np.flatnonzero(~blocked)
    if len(free) < 2:
        blocked[:2] = False
        free = np.flatnonzero(~blocked)
    start, goal = (int(v) for v in rng.choice(free, size=2, replace=False))
    cell = float(rng.choice([5.0, 20.0, 37.5]))
    gamma = float(rng.choice([0.6, 0.9, 0.999, 1.0]))
    p = (np.int64(goal), *(np.int64(v) for v in shape), np.int64(rng.integers(0, 3)), gamma, -0.1 * cell, 100.0,
         -0.1 * cell - 100.0)
    episodes = int(rng.integers(1, 25))
    kind = rng.integers(0, 3)
    ep = np.arange(episodes, dtype=np.float64)
    eps = (np.zeros(episodes) if kind == 0 else 0.5 * 0.9 ** ep if kind == 1 else np.full(episodes, 1.0))
    seeds = rng.integers(0, 2**31 - 1, size=episodes, dtype=np.int64)
    setting = dict(alpha=float(rng.choice([1.0, 0.6])), ties=bool(rng.random() < 0.5),
                   budget=int(rng.choice([0, 1, 7, 2000])), max_steps=int(rng.integers(1, 4 * len(free) + 2)))
    cuts = np.unique(np.r_[0, rng.integers(0, episodes + 1, size=rng.integers(0, 4)), episodes])
    return blocked, shape, start, goal, p, eps, seeds, setting, [int(c) for c in cuts]


def learner_state(n: int, max_steps: int, episodes: int, garbage: int):
    """The arrays _Dyna hands the kernels; the np.empty ones filled with the same junk on both sides."""
    rng = np.random.default_rng(garbage)
    return dict(q=rng.normal(size=(n, 6)) * 1e3, qinit=np.zeros(n, np.bool_), known_blocked=np.zeros(n, np.bool_),
                seen=np.zeros(n, np.bool_), heap=rng.integers(-5, 5, n), hpos=np.full(n, -1, np.int64),
                hprio=rng.normal(size=n), hsize=np.zeros(1, np.int64),
                buf_s=rng.integers(-9, 9, max_steps).astype(np.int32), steps=rng.integers(-3, 3, episodes))


def train(kernels, st, blocked, p, start, eps, seeds, setting, ep0, ep1):
    return kernels.train_dyna(st["q"], st["qinit"], blocked, p, np.int64(start), setting["alpha"], eps, seeds, ep0,
                              ep1, setting["max_steps"], 1e-9, setting["ties"], setting["budget"], 1e-9,
                              st["known_blocked"], st["seen"], st["heap"], st["hpos"], st["hprio"], st["hsize"],
                              st["buf_s"], st["steps"])


@needs_cc
@pytest.mark.parametrize("case", range(120))
def test_native_training_and_rollout_are_bit_identical_to_numbas_on_random_grids(native, case):
    blocked, shape, start, goal, p, eps, seeds, setting, cuts = random_case(case)
    n, episodes = blocked.size, len(eps)
    blocked.flags.writeable = False                 # as train_leg passes it (a view of the grid's)
    a = learner_state(n, setting["max_steps"], episodes, case)
    b = learner_state(n, setting["max_steps"], episodes, case)
    numba_cuts = [0, episodes] if case % 2 else cuts        # the queue persists: the split changes nothing
    up_a = sum(train(native, a, blocked, p, start, eps, seeds, setting, ep0, ep1)
               for ep0, ep1 in zip(cuts[:-1], cuts[1:]))
    up_b = sum(train(D, b, blocked, p, start, eps, seeds, setting, ep0, ep1)
               for ep0, ep1 in zip(numba_cuts[:-1], numba_cuts[1:]))
    assert up_a == up_b
    assert type(train(native, a, blocked, p, start, eps, seeds, setting, episodes, episodes)) is int
    for key in a:
        same(a[key], b[key])
    cap = int((~blocked).sum())
    for tol in (1e-9, 0.0):
        pa, pb = np.full(cap + 1, -7, np.int64), np.full(cap + 1, -7, np.int64)
        ra = native.rollout_dyna(a["q"], a["qinit"], blocked, p, np.int64(start), tol, setting["ties"], cap, pa)
        rb = D.rollout_dyna(b["q"], b["qinit"], blocked, p, np.int64(start), tol, setting["ties"], cap, pb)
        assert ra == tuple(rb) and [type(v) for v in ra] == [int, bool, bool]
        same(pa, pb)
        same(a["q"], b["q"])                         # the rollout reads Q (and fills Q0 of the cubes it meets)
        same(a["qinit"], b["qinit"])


@needs_cc
@pytest.mark.parametrize("case", range(20))
def test_native_bfs_gives_numbas_distances_reachable_or_not(native, case):
    blocked, shape, *_ = random_case(1000 + case)
    rng = np.random.default_rng(case)
    for _ in range(15):
        s, t = (int(v) for v in rng.integers(0, blocked.size, size=2))
        got = native.bfs_steps(blocked, *shape, s, t)
        assert type(got) is int and got == D.bfs_steps(blocked, *shape, np.int64(s), np.int64(t))
    free = np.flatnonzero(~blocked)
    assert native.bfs_steps(blocked, *shape, int(free[0]), int(free[0])) == 0


def walled() -> Grid:
    """10 × 9 × 3: two walls with gaps at opposite ends and a low roof with one skylight."""
    b = np.zeros((10, 9, 3), dtype=bool)
    b[3, 1:, :2] = True
    b[6, :-1, :2] = True
    b[:, :, 2] = True
    b[4, 4, 2] = False
    z = 120.0 + 20.0 * np.arange(3)
    return Grid(0.0, 0.0, 20.0, z, np.where(b.any(axis=2), np.inf, -np.inf), b)


@needs_cc
@pytest.mark.parametrize("changes", [{}, {"star_ties": "random"}, {"star_planning": 0},
                                     {"star_epsilon": 0.4, "star_potential": "euclidean"},
                                     {"star_potential": "none", "star_planning": 50, "episodes": 30}])
@pytest.mark.parametrize("record", [False, True])
def test_train_leg_gives_the_same_leg_with_native_and_numba_kernels(native, monkeypatch, changes, record):
    cfg = dataclasses.replace(TrajectoryConfig(), **changes)
    legs = {}
    for mode in ("native", "numba"):
        monkeypatch.setenv("GCS_KERNELS", mode)
        assert (N.kernels() is None) == (mode == "numba")
        legs[mode] = train_leg(walled(), (0, 0, 0), (9, 8, 1), cfg, "qlutp*", seed=3, record_steps=record)
    a, b = legs["native"], legs["numba"]
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            same(x, y)
        else:
            assert x == y and type(x) is type(y), f.name


def test_without_a_compiler_the_kernels_fall_back_to_numba_and_learn_the_same_leg(fresh_native, monkeypatch):
    cfg = TrajectoryConfig()
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert N.kernels() is None and "no C compiler" in N._why
    fallback = train_leg(walled(), (0, 0, 0), (9, 8, 1), cfg, "qlutp*", seed=4)
    assert not (fresh_native / "cache").exists() or not any((fresh_native / "cache").iterdir())
    monkeypatch.setenv("GCS_KERNELS", "numba")
    numba = train_leg(walled(), (0, 0, 0), (9, 8, 1), cfg, "qlutp*", seed=4)
    same(fallback.path, numba.path)
    assert fallback.updates == numba.updates


def test_forcing_native_kernels_that_cannot_be_built_is_a_one_line_config_error(fresh_native, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setenv("GCS_KERNELS", "native")
    with pytest.raises(ConfigError, match="GCS_KERNELS=native") as err:
        train_leg(walled(), (0, 0, 0), (9, 8, 1), TrajectoryConfig(), "qlutp*", seed=1)
    assert "\n" not in str(err.value)


def test_an_unknown_gcs_kernels_value_is_a_config_error(monkeypatch):
    monkeypatch.setenv("GCS_KERNELS", "fortran")
    with pytest.raises(ConfigError, match="GCS_KERNELS"):
        N.kernels()


@needs_cc
def test_a_failing_compiler_falls_back_to_numba(fresh_native, monkeypatch):
    monkeypatch.setenv("CC", "false")               # exists, exits 1
    assert N.kernels() is None and "failed" in N._why


@needs_cc
def test_the_library_is_built_once_into_the_cache_directory_and_reloaded(fresh_native, monkeypatch):
    assert N.library() is not None
    built = list((fresh_native / "cache").iterdir())
    assert [p.name for p in built] == [N.library_name(N._compiler())]          # no temporary file left behind
    mtime = built[0].stat().st_mtime_ns
    monkeypatch.setattr(N, "_tried", False)
    assert N.library() is not None and built[0].stat().st_mtime_ns == mtime   # loaded, not rebuilt


@needs_cc
def test_a_corrupt_cached_library_is_rebuilt(fresh_native, monkeypatch):
    cache = fresh_native / "cache"
    cache.mkdir(mode=0o700)
    lib = cache / N.library_name(N._compiler())
    lib.write_bytes(b"\x7fELF not really a shared object")
    assert N.kernels() is N
    assert N.bfs_steps(np.zeros(8, np.bool_), 2, 2, 2, 0, 7) == 3
    assert lib.stat().st_size > 1000


@needs_cc
def test_an_unusable_cache_entry_or_directory_is_skipped_for_the_temporary_directory(fresh_native, monkeypatch):
    cache = fresh_native / "cache"
    (cache / N.library_name(N._compiler())).mkdir(parents=True)       # cannot be loaded nor removed as a file
    assert N.library() is not None
    assert any(p.name.startswith("_dyna-") for p in (fresh_native / "tmp").glob("gcs-*/*"))
    monkeypatch.setattr(N, "_tried", False)
    (fresh_native / "file").write_text("")
    monkeypatch.setenv("GCS_CACHE_DIR", str(fresh_native / "file" / "sub"))   # cannot be made
    assert N.library() is not None


def _plan(out: Path, env: dict) -> str:
    code = ("import sys\nfrom gcs.cli import main\n"
            f"rc = main(['plan', '--area', {str(PAPER)!r}, '--out', {str(out)!r}, '--quiet'])\n"
            "print(rc, 'numba' in sys.modules)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


@needs_cc
def test_a_default_plan_does_not_import_numba_and_plans_the_same_without_a_compiler(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("GCS_KERNELS", "CC")}
    native = _plan(tmp_path / "native", dict(env, GCS_CACHE_DIR=str(tmp_path / "c1")))
    fallback = _plan(tmp_path / "numba", dict(env, GCS_CACHE_DIR=str(tmp_path / "c2"), CC="/nonexistent"))
    assert (native, fallback) == ("0 False", "0 True")
    files = sorted(p.relative_to(tmp_path / "native") for p in (tmp_path / "native").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path / "numba") for p in (tmp_path / "numba").rglob("*") if p.is_file())
    for f in files:
        assert (tmp_path / "native" / f).read_bytes() == (tmp_path / "numba" / f).read_bytes(), f
