"""QLUTP*'s kernels in C (``_dyna.c``), loaded with ctypes: the numba kernels of :mod:`._dyna` without numba.

Importing numba and loading its cached machine code costs a fresh ``gcs plan`` about
0.25 s, for some 0.03 s of learning on the paper example.  ``_dyna.c`` is a line-by-line
port of those kernels with bit-identical results (same operation order, no fast-math, no
FMA contraction, numba's Mersenne Twister).  It is compiled on first use with the system
C compiler (``$CC``, else ``cc``) into a cache directory — ``$GCS_CACHE_DIR``, else
``$XDG_CACHE_HOME/gcs`` or ``~/.cache/gcs``, else a private temporary directory — under
a name hashed from the source, the flags and the platform, and loaded from there after.

:func:`kernels` returns this module's wrappers (``train_dyna``, ``rollout_dyna``,
``bfs_steps``, same arguments and results as numba's), or None when there is no compiler,
the build or the load fails (the reason is logged at debug level): the caller then uses
numba.  The environment variable ``GCS_KERNELS`` chooses:

* ``GCS_KERNELS=numba``: always numba's kernels;
* ``GCS_KERNELS=native``: always these; a ConfigError if they cannot be built or loaded;
* unset, empty or ``auto``: these when they build, else numba's.
"""

from __future__ import annotations

import ctypes
import os
import sys

import numpy as np

from ..errors import ConfigError
from .mdp import LINE_SCALE

_HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(_HERE, "_dyna.c")
#: every C file of the library: QLUTP*'s kernels, Dijkstra (:func:`dijkstra`, for :mod:`gcs.graph`) and
#: :func:`served_matrix` (for :mod:`gcs.footprint`)
SOURCES = (SOURCE, os.path.join(_HERE, "_dijkstra.c"), os.path.join(_HERE, "_served.c"))
FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-fno-fast-math", "-ffp-contract=off")
_ABI = 1                               # ABI_VERSION of _dyna.c
_lib: ctypes.CDLL | None = None
_tried = False
_why = ""                              # why the library is not available, for the forced mode's error

_P, _I, _D = ctypes.c_void_p, ctypes.c_int64, ctypes.c_double
_C = ctypes.c_int
#: every exported function: (result type, argument types)
_SIGNATURES = {
    "gcs_train_dyna": (_I, [_P, _I, _P, _P, _I, _I, _I, _I, _I, _D, _D, _D, _D, _I, _D, _P, _P, _I, _I, _I, _D, _I,
                            _I, _D, _P, _P, _P, _P, _P, _P, _P, _P]),
    "gcs_rollout_dyna": (_I, [_P, _I, _P, _P, _I, _I, _I, _I, _I, _I, _D, _D, _D, _D, _I, _D, _I, _I, _P]),
    "gcs_bfs_steps": (_I, [_P, _I, _I, _I, _I, _I, _I]),
    "gcs_dyna_abi": (_I, []),
    "gcs_dyna_line_scale": (_I, []),
    "gcs_dijkstra": (_C, [ctypes.c_int32, _P, _P, _P, _P, _P, _P, ctypes.c_int32, _P, _P, _P]),
    "gcs_served_matrix": (_C, [_I, _I, _I, _P, _P, _P, _P, _D, _P]),
    "gcs_transits_clear": (_C, [_I, _I, _P, _P, _P, _P, _P, _D, _P]),
}


def _debug(msg: str) -> None:
    global _why
    _why = msg
    import logging
    logging.getLogger(__name__).debug("native kernels unavailable, numba's are used: %s", msg)


def cache_dirs():
    """Where the compiled library may live, in order of preference (the temporary one is worked out,
    and ``tempfile`` imported, only when the first is not usable)."""
    if os.environ.get("GCS_CACHE_DIR"):
        yield os.environ["GCS_CACHE_DIR"]
    else:
        yield os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
                           "gcs")
    import tempfile
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    yield os.path.join(tempfile.gettempdir(), f"gcs-{uid}")


def _compiler() -> list[str]:
    """``$CC`` (split as a shell would), else ``cc`` (whether it exists is checked before compiling)."""
    if os.environ.get("CC"):
        import shlex
        return shlex.split(os.environ["CC"]) or ["cc"]
    return ["cc"]


def _have(cc: list[str]) -> bool:
    import shutil
    return shutil.which(cc[0]) is not None


def library_name(cc: list[str]) -> str:
    """File name of the library built from the current source with ``cc`` on this platform."""
    import hashlib
    if hasattr(os, "uname"):
        machine = os.uname().machine          # what platform.machine() gives, without importing platform
    else:
        import platform
        machine = platform.machine()
    h = hashlib.sha256()
    for src in SOURCES:
        with open(src, "rb") as f:
            h.update(f.read())
    h.update(repr((cc, FLAGS, sys.platform, machine, ctypes.sizeof(ctypes.c_void_p))).encode())
    return f"_dyna-{h.hexdigest()[:20]}.so"


def _usable_dir(d: str) -> bool:
    """d exists (made if not), is ours and writable, and, for the shared temporary one, private."""
    try:
        os.makedirs(d, mode=0o700, exist_ok=True)
        st = os.stat(d)
    except OSError:
        return False
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return False
    return os.access(d, os.W_OK | os.X_OK)


def _compile(cc: list[str], path: str) -> bool:
    """Build the library at ``path``: into a temporary file next to it, then an atomic rename."""
    import subprocess
    import tempfile
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".build-", suffix=".so")
    os.close(fd)
    try:
        p = subprocess.run([*cc, *FLAGS, "-o", tmp, *SOURCES, "-lm"], stdin=subprocess.DEVNULL,
                           capture_output=True, text=True, timeout=120)
        if p.returncode != 0:
            _debug(f"{' '.join(cc)} failed (exit {p.returncode}): {p.stderr.strip()[-500:]}")
            return False
        os.replace(tmp, path)
        return True
    except (OSError, subprocess.SubprocessError) as e:
        _debug(f"{' '.join(cc)}: {e}")
        return False
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load(path: str) -> ctypes.CDLL | None:
    """The library at path with its functions typed, or None if it is not a valid build of ours."""
    try:
        lib = ctypes.CDLL(path)
        for name, (result, args) in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, result
        if lib.gcs_dyna_abi() != _ABI or lib.gcs_dyna_line_scale() != LINE_SCALE:
            raise OSError("ABI or LINE_SCALE mismatch")
        return lib
    except (OSError, AttributeError) as e:
        _debug(f"cannot load {path}: {e}")
        return None


def _build_and_load() -> ctypes.CDLL | None:
    cc = _compiler()
    try:
        name = library_name(cc)
    except OSError as e:
        _debug(f"cannot read the C sources: {e}")
        return None
    for d in cache_dirs():
        if not _usable_dir(d):
            _debug(f"cache directory {d} is not usable")
            continue
        path = os.path.join(d, name)
        if os.path.exists(path):
            lib = _load(path)
            if lib is not None:
                return lib
            try:                                  # a corrupt or foreign file: rebuild it
                os.unlink(path)
            except OSError:
                continue
        if not _have(cc):
            _debug(f"no C compiler ({' '.join(cc)} not found)")
            return None
        try:
            built = _compile(cc, path)
        except OSError as e:                      # the directory refused the temporary file
            _debug(f"cannot write in {d}: {e}")
            continue
        if not built:
            return None                           # the compiler fails: it would in any directory
        lib = _load(path)
        if lib is not None:
            return lib
    return None


def library() -> ctypes.CDLL | None:
    """The compiled ``_dyna.c`` (built on first use), None if unavailable; tried once per process."""
    global _lib, _tried
    if not _tried:
        _tried = True
        _lib = _build_and_load()
    return _lib


def kernels():
    """This module if the native kernels are to be used (``GCS_KERNELS``, module doc), else None."""
    mode = os.environ.get("GCS_KERNELS", "").strip().lower()
    if mode == "numba":
        return None
    if mode not in ("", "auto", "native"):
        raise ConfigError(f"GCS_KERNELS={mode!r}: expected 'native', 'numba' or 'auto' (or unset)")
    if library() is not None:
        return sys.modules[__name__]
    if mode == "native":
        raise ConfigError(f"GCS_KERNELS=native but the C kernels cannot be built or loaded ({_why}); "
                          "install a C compiler (or set CC) or unset GCS_KERNELS to use numba's")
    return None


# ---- the kernels, with _dyna's signatures ----

_F8, _B1, _I8, _I4 = np.dtype(np.float64), np.dtype(np.bool_), np.dtype(np.int64), np.dtype(np.int32)


def _ptr(a, dtype, n: int, write: bool = True) -> int:
    """Address of the C-contiguous ``dtype`` array a of at least n items (writeable if ``write``)."""
    if (type(a) is not np.ndarray or a.dtype != dtype or not a.flags.c_contiguous or a.size < n
            or (write and not a.flags.writeable)):
        raise TypeError(f"native kernel: expected a C-contiguous{' writeable' if write else ''} {dtype} array "
                        f"of at least {n} items, got {type(a).__name__} "
                        f"{getattr(a, 'dtype', '')}{getattr(a, 'shape', '')}")
    return a.ctypes.data


def _grid(q, blocked, p) -> tuple[int, int, int, int, int, int, int]:
    goal, nx, ny, nz = int(p[0]), int(p[1]), int(p[2]), int(p[3])
    n = blocked.shape[0]
    if nx * ny * nz != n or q.ndim != 2 or q.shape[0] < n or not 0 <= goal < n:
        raise ValueError(f"native kernel: inconsistent grid {nx}x{ny}x{nz}, {n} cubes, Q {q.shape}, goal {goal}")
    return goal, nx, ny, nz, int(p[4]), n, q.shape[1]


def _state(s, n: int) -> int:
    s = int(s)
    if not 0 <= s < n:
        raise ValueError(f"native kernel: state {s} outside the grid's {n} cubes")
    return s


def train_dyna(q, qinit, blocked, p, start, alpha, eps, seeds, ep0, ep1, max_steps, tol, heuristic_ties,
               budget, theta, known_blocked, seen, heap, hpos, hprio, hsize, buf_s, steps_out):
    """:func:`._dyna.train_dyna` in C."""
    goal, nx, ny, nz, pot, n, na = _grid(q, blocked, p)
    ep0, ep1, max_steps = int(ep0), int(ep1), int(max_steps)
    if not 0 <= ep0 <= ep1 or max_steps < 0:
        raise ValueError(f"native kernel: episodes {ep0}..{ep1}, max_steps {max_steps}")
    updates = _lib.gcs_train_dyna(
        _ptr(q, _F8, n * na), na, _ptr(qinit, _B1, n), _ptr(blocked, _B1, n, False), goal, nx, ny, nz, pot,
        float(p[5]), float(p[6]), float(p[7]), float(p[8]), _state(start, n), float(alpha),
        _ptr(eps, _F8, ep1, False), _ptr(seeds, _I8, ep1, False), ep0, ep1, max_steps, float(tol),
        1 if heuristic_ties else 0, int(budget), float(theta), _ptr(known_blocked, _B1, n), _ptr(seen, _B1, n),
        _ptr(heap, _I8, n), _ptr(hpos, _I8, n), _ptr(hprio, _F8, n), _ptr(hsize, _I8, 1),
        _ptr(buf_s, _I4, max_steps), _ptr(steps_out, _I8, ep1))
    if updates < 0:
        raise MemoryError("native train_dyna: out of memory")
    return updates


def rollout_dyna(q, qinit, blocked, p, start, tol, heuristic_ties, cap, path_out):
    """:func:`._dyna.rollout_dyna` in C: (n_states_written, reached, collided)."""
    goal, nx, ny, nz, pot, n, na = _grid(q, blocked, p)
    cap = int(cap)
    r = _lib.gcs_rollout_dyna(
        _ptr(q, _F8, n * na), na, _ptr(qinit, _B1, n), _ptr(blocked, _B1, n, False), n, goal, nx, ny, nz, pot,
        float(p[5]), float(p[6]), float(p[7]), float(p[8]), _state(start, n), float(tol),
        1 if heuristic_ties else 0, cap, _ptr(path_out, _I8, max(cap, 0) + 1))
    if r < 0:
        raise MemoryError("native rollout_dyna: out of memory")
    return r >> 2, bool(r & 2), bool(r & 1)


def bfs_steps(blocked, nx, ny, nz, source, target):
    """:func:`._dyna.bfs_steps` in C."""
    n = blocked.shape[0]
    nx, ny, nz = int(nx), int(ny), int(nz)
    if nx * ny * nz != n:
        raise ValueError(f"native kernel: grid {nx}x{ny}x{nz} is not {n} cubes")
    d = _lib.gcs_bfs_steps(_ptr(blocked, _B1, n, False), n, nx, ny, nz, _state(source, n), _state(target, n))
    if d < -1:
        raise MemoryError("native bfs_steps: out of memory")
    return d


def dijkstra(graph, sources, directed: bool, return_predecessors: bool):
    """Shortest-path lengths (and predecessors) from each of ``sources`` over the
    :class:`gcs.sparse.CSR` ``graph``, SciPy's arrays (``_dijkstra.c``; a :func:`gcs.graph.use` implementation)."""
    n = int(graph.shape[0])
    a = [np.ascontiguousarray(graph.indptr, dtype=_I4), np.ascontiguousarray(graph.indices, dtype=_I4),
         np.ascontiguousarray(graph.data, dtype=_F8)]
    if directed:
        t = [None, None, None]
    else:
        gt = graph.T
        t = [np.ascontiguousarray(gt.indptr, dtype=_I4), np.ascontiguousarray(gt.indices, dtype=_I4),
             np.ascontiguousarray(gt.data, dtype=_F8)]
    src = np.ascontiguousarray(sources, dtype=_I4).reshape(-1)
    if src.size and (src.min() < 0 or src.max() >= n):
        raise ValueError(f"dijkstra: a source outside the graph's {n} nodes")
    dist = np.empty((len(src), n), dtype=_F8)
    pred = np.empty((len(src), n), dtype=_I4) if return_predecessors else None
    rc = _lib.gcs_dijkstra(n, *(x.ctypes.data for x in a), *(None if x is None else x.ctypes.data for x in t),
                           len(src), src.ctypes.data, dist.ctypes.data, None if pred is None else pred.ctypes.data)
    if rc != 0:
        raise MemoryError("native dijkstra: out of memory")
    return dist, pred


def served_matrix(stations: np.ndarray, users: np.ndarray, up: np.ndarray, d2max: float) -> np.ndarray:
    """(P, M) bool of :func:`gcs.footprint.served_matrix` in C (``_served.c``): ``stations`` (P, S, 3),
    ``users`` (M, 2), ``up`` (M,), float64."""
    st = np.ascontiguousarray(stations, dtype=_F8)
    ux, uy = np.ascontiguousarray(users[:, 0], dtype=_F8), np.ascontiguousarray(users[:, 1], dtype=_F8)
    upc = np.ascontiguousarray(up, dtype=_F8)
    p, s = st.shape[:2]
    out = np.zeros((p, len(ux)), dtype=np.uint8)
    _lib.gcs_served_matrix(p, s, len(ux), st.ctypes.data, ux.ctypes.data, uy.ctypes.data, upc.ctypes.data,
                           float(d2max), out.ctypes.data)
    return out.view(np.bool_)


def transits_clear(firsts, lasts, spots, slots, up, need_m: float) -> np.ndarray:
    """(m,) bool of :func:`gcs.route._transits_clear` in C (``_served.c``): firsts, lasts (m, 2), spots and
    slots (n, 2), up (n,)."""
    f, la = np.ascontiguousarray(firsts, dtype=_F8), np.ascontiguousarray(lasts, dtype=_F8)
    sp, sl, u = (np.ascontiguousarray(a, dtype=_F8) for a in (spots, slots, up))
    out = np.zeros(len(f), dtype=np.uint8)
    _lib.gcs_transits_clear(len(f), len(sp), f.ctypes.data, la.ctypes.data, sp.ctypes.data, sl.ctypes.data,
                            u.ctypes.data, float(need_m), out.ctypes.data)
    return out.view(np.bool_)
