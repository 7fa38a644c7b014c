"""Dijkstra on a :class:`gcs.sparse.CSR` graph, the implementation chosen at the first call.

By default the C one of :mod:`gcs.trajectory._native` (``_dijkstra.c``, compiled on first use
with QLUTP*'s kernels): SciPy's distances bit for bit and its predecessors unless two equally
short ways tie exactly (``tests/test_native_dijkstra.py``).  When that library cannot be built,
or ``GCS_KERNELS=numba`` asks for the fallbacks, SciPy's ``scipy.sparse.csgraph.dijkstra``
(through :func:`gcs._scipy_parts.dijkstra_function`, loaded then: ``scipy.sparse`` costs a
fresh process ~0.12 s).  Another implementation can be put in with :func:`use`: it is given the
graph, the sources as a 1-D int64 array, ``directed`` and ``return_predecessors``, and returns
SciPy's (K, V) arrays (predecessors None when not asked for).
"""

from __future__ import annotations

import numpy as np

from .sparse import CSR

_impl: list = []        # the implementation in use, chosen at the first call


def dijkstra(graph: CSR, sources, *, directed: bool = True, return_predecessors: bool = False):
    """Shortest-path lengths from ``sources`` (an int or a sequence), as SciPy's ``dijkstra`` gives them.

    (V,) for an int source, (K, V) for K sources; ``inf`` where unreachable.  With
    ``return_predecessors`` also the predecessors (int32, -9999 for none).  ``directed=False``
    lets every edge be walked both ways (an edge stored both ways counts at its smaller weight)."""
    single = np.ndim(sources) == 0
    src = np.atleast_1d(np.asarray(sources, dtype=np.int64)).reshape(-1)
    dist, pred = implementation()(graph, src, bool(directed), bool(return_predecessors))
    if single:
        dist, pred = dist[0], (None if pred is None else pred[0])
    return (dist, pred) if return_predecessors else dist


def implementation():
    """The implementation :func:`dijkstra` runs (chosen now if not yet: the module doc)."""
    if not _impl:
        from .trajectory._native import kernels
        native = kernels()
        _impl.append(native.dijkstra if native is not None else _scipy_dijkstra)
    return _impl[0]


def use(impl) -> None:
    """Run :func:`dijkstra` with ``impl`` from now on (None: chosen again at the next call)."""
    _impl[:] = [impl] if impl is not None else []


_scipy_fn: list = []


def _scipy_dijkstra(graph: CSR, sources: np.ndarray, directed: bool, return_predecessors: bool):
    if not _scipy_fn:
        from ._scipy_parts import dijkstra_function
        _scipy_fn.append(dijkstra_function())
    out = _scipy_fn[0](graph.to_scipy(), directed=directed, indices=sources,
                       return_predecessors=return_predecessors)
    return out if return_predecessors else (out, None)
