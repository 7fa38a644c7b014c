"""The two compiled SciPy pieces a plan needs, imported without their packages' heavy ``__init__``.

A plan needs ``dijkstra`` (``scipy.sparse.csgraph._shortest_path``) and the HiGHS
solver behind ``scipy.optimize.milp`` (``scipy.optimize._highspy._core``).  The
packages' ``__init__`` files import far more: ``scipy.sparse.csgraph`` pulls in
``scipy.sparse.linalg`` and ``scipy.linalg`` (0.1–0.2 s), ``scipy.optimize``
``scipy.linalg``, ``scipy.fft``, ``scipy.special`` and its docstring parser
(0.15–0.3 s), which is most of ``gcs plan``'s start-up.  :func:`submodule` imports
just the compiled module: the same object SciPy's own functions are, so the
results are the same.  If SciPy's layout differs (another version), it imports
the package normally instead.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading

_lock = threading.Lock()


def submodule(name: str, skip: tuple[str, ...]):
    """Import module ``name`` without running the ``__init__`` of the packages ``skip`` (outermost first).

    A package in ``skip`` that is already imported is used as it is.  The stand-ins
    for the others are removed again afterwards, so a later ``import`` of such a
    package runs its ``__init__`` normally (and reuses the submodules loaded here).
    Returns None when that does not work."""
    with _lock:
        stand_ins = {}
        try:
            for pkg in skip:
                if pkg not in sys.modules:
                    spec = importlib.util.find_spec(pkg)
                    if spec is None or spec.submodule_search_locations is None:
                        return None
                    stand_ins[pkg] = sys.modules[pkg] = importlib.util.module_from_spec(spec)
            return importlib.import_module(name)
        except ImportError:
            return None
        finally:
            for pkg, mod in stand_ins.items():
                if sys.modules.get(pkg) is mod:
                    del sys.modules[pkg]


def dijkstra_function():
    """``scipy.sparse.csgraph.dijkstra``."""
    mod = submodule("scipy.sparse.csgraph._shortest_path", ("scipy.sparse.csgraph",))
    fn = getattr(mod, "dijkstra", None)
    if fn is None:
        from scipy.sparse.csgraph import dijkstra as fn
    return fn


def highs_core():
    """SciPy's HiGHS bindings (``scipy.optimize._highspy._core``), or None if SciPy has none there."""
    try:
        return submodule("scipy.optimize._highspy._core", ("scipy.optimize", "scipy.optimize._highspy"))
    except Exception:     # noqa: BLE001 - a foreign layout: the caller falls back to scipy.optimize.milp
        return None
