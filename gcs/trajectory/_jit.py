"""``@kernel``: numba ``njit(cache=True)`` whose cached machine code loads without numba's full start-up.

Loading a kernel from numba's on-disk cache first "refreshes" numba's target
context: it imports and registers every lowering numba has (NumPy, linalg with
``scipy.linalg``, typed containers, …), 0.15–0.3 s once per process, so that it
could compile anything.  Loading machine code that is already compiled needs none
of it, only the runtime (NRT) that compiled code calls into.  A ``@kernel``
loads its cached code with just that; when there is nothing cached for the
arguments' types (first run, edited source, other numba), numba compiles as
usual, and its compiler does the full refresh itself.  Same machine code, same
results: only the start-up differs.
"""

from __future__ import annotations

from numba import njit
from numba.core.caching import FunctionCache
from numba.core.runtime import nrt


class _LoadCompiled(FunctionCache):
    """numba's per-function disk cache, loading without ``target_context.refresh()``."""

    def load_overload(self, sig, target_context):
        nrt.rtsys.initialize(target_context)        # what the loaded code needs (idempotent)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)


def kernel(fn):
    """``numba.njit(cache=True)(fn)``, its cache replaced by :class:`_LoadCompiled`."""
    dispatcher = njit(cache=True)(fn)
    if type(getattr(dispatcher, "_cache", None)) is FunctionCache:   # another numba: leave it as it is
        dispatcher._cache = _LoadCompiled(dispatcher.py_func)
    return dispatcher
