"""Dijkstra on a :class:`gcs.sparse.CSR` graph, the implementation loaded at the first call.

The implementation is SciPy's ``scipy.sparse.csgraph.dijkstra`` (through
:func:`gcs._scipy_parts.dijkstra_function`, without ``csgraph``'s linalg imports); it imports
``scipy.sparse`` when a plan first searches a path, not when gcs starts.  Another one (a
compiled kernel, say) can be put in with :func:`use`: it is given the graph, the sources as a
1-D int64 array, ``directed`` and ``return_predecessors``, and returns SciPy's (K, V) arrays.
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
    if not _impl:
        _impl.append(_scipy_dijkstra)
    dist, pred = _impl[0](graph, src, bool(directed), bool(return_predecessors))
    if single:
        dist, pred = dist[0], (None if pred is None else pred[0])
    return (dist, pred) if return_predecessors else dist


def use(implementation) -> None:
    """Run :func:`dijkstra` with ``implementation`` from now on (None: SciPy's again)."""
    _impl[:] = [implementation] if implementation is not None else []


_scipy_fn: list = []


def _scipy_dijkstra(graph: CSR, sources: np.ndarray, directed: bool, return_predecessors: bool):
    if not _scipy_fn:
        from ._scipy_parts import dijkstra_function
        _scipy_fn.append(dijkstra_function())
    out = _scipy_fn[0](graph.to_scipy(), directed=directed, indices=sources,
                       return_predecessors=return_predecessors)
    return out if return_predecessors else (out, None)
