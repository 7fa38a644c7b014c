"""The two compiled SciPy pieces a plan needs, imported without their packages' heavy ``__init__``.

A plan needs ``dijkstra`` (``scipy.sparse.csgraph._shortest_path``) and the HiGHS
solver behind ``scipy.optimize.milp`` (``scipy.optimize._highspy._core``).  The
packages' ``__init__`` files import far more: ``scipy.sparse.csgraph`` pulls in
``scipy.sparse.linalg`` and ``scipy.linalg`` (0.1–0.2 s), ``scipy.optimize``
``scipy.linalg``, ``scipy.fft``, ``scipy.special`` and its docstring parser
(0.15–0.3 s), which is most of ``gcs plan``'s start-up.  :func:`submodule` imports
just the compiled module: the same object SciPy's own functions are, so the
results are the same.  If SciPy's layout differs (another version), it imports
the package normally instead.  :mod:`gcs._proj` loads pyproj's transformer the same way
(``lazy=True``: pyproj stays importable as a whole, see :func:`submodule`).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import threading
import types

_lock = threading.Lock()
#: lazy stand-ins whose ``__init__`` has not run yet: name -> loader
_pending: dict = {}


class _LazyPackage(types.ModuleType):
    """A package whose ``__init__`` runs at its first use, after its parent's (as a normal import orders them)."""

    def __getattribute__(self, attr):
        name = types.ModuleType.__getattribute__(self, "__name__")
        parent = sys.modules.get(name.rpartition(".")[0])
        if isinstance(parent, _LazyPackage):
            getattr(parent, "__name__")         # its __init__ imports this package too (and so runs it)
        loader = _pending.pop(name, None)
        if loader is not None:
            self.__class__ = types.ModuleType
            try:
                loader.exec_module(self)
            except BaseException:               # still lazy: the next use tries again
                _pending[name] = loader
                self.__class__ = _LazyPackage
                raise
        return types.ModuleType.__getattribute__(self, attr)


def submodule(name: str, skip: tuple[str, ...], *, lazy: bool = False, also: tuple[str, ...] = ()):
    """Import module ``name`` without running the ``__init__`` of the packages ``skip`` (outermost first).

    A package in ``skip`` that is already imported is used as it is.  The stand-ins
    for the others are removed again afterwards, so a later ``import`` of such a
    package runs its ``__init__`` normally (and reuses the submodules loaded here).
    ``lazy=True`` keeps them instead, as lazy packages: the first use of one (``import`` it,
    any attribute) runs its ``__init__`` (its parent's first) in that same module, which then
    also holds the submodules loaded here as attributes, as after a normal import.  ``also``:
    more modules to import under the stand-ins.  Returns None when that does not work."""
    with _lock:
        stand_ins = {}
        done = False
        try:
            for pkg in skip:
                if pkg not in sys.modules:
                    spec = importlib.util.find_spec(pkg)
                    if spec is None or spec.submodule_search_locations is None:
                        return None
                    stand_ins[pkg] = sys.modules[pkg] = importlib.util.module_from_spec(spec)
                    parent, _, child = pkg.rpartition(".")
                    if lazy and parent in sys.modules:
                        setattr(sys.modules[parent], child, stand_ins[pkg])
            mod = importlib.import_module(name)
            for other in also:
                importlib.import_module(other)
            if lazy:
                for pkg, stand_in in stand_ins.items():
                    _pending[pkg] = stand_in.__spec__.loader
                    stand_in.__class__ = _LazyPackage
            done = True
            return mod
        except ImportError:
            return None
        finally:
            if not (lazy and done):
                for pkg, stand_in in stand_ins.items():
                    if sys.modules.get(pkg) is stand_in:
                        del sys.modules[pkg]
                        parent, _, child = pkg.rpartition(".")
                        if lazy and getattr(sys.modules.get(parent), child, None) is stand_in:
                            delattr(sys.modules[parent], child)


def dijkstra_function():
    """``scipy.sparse.csgraph.dijkstra``."""
    mod = submodule("scipy.sparse.csgraph._shortest_path", ("scipy.sparse.csgraph",))
    fn = getattr(mod, "dijkstra", None)
    if fn is None:
        from scipy.sparse.csgraph import dijkstra as fn
    return fn


def highs_core():
    """SciPy's HiGHS bindings (``scipy.optimize._highspy._core``), or None if SciPy has none there.

    Not even ``scipy/__init__`` runs (0.01 s: its version checks, ``scipy._lib._testutils`` with
    subprocess): the extension is a C++ module that needs nothing of SciPy's."""
    try:
        return submodule("scipy.optimize._highspy._core", ("scipy", "scipy.optimize", "scipy.optimize._highspy"))
    except Exception:     # noqa: BLE001 - a foreign layout: the caller falls back to scipy.optimize.milp
        return None
