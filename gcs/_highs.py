"""The exact HP programmes' MILP solver: SciPy's own HiGHS, without importing ``scipy.optimize``.

``scipy.optimize.milp`` is a thin layer over the HiGHS build that SciPy ships
(``scipy/optimize/_highspy/_core``), but importing ``scipy.optimize`` costs a
quarter of a second of start-up (it pulls in ``scipy.linalg``, ``scipy.fft``,
``scipy.special`` and the docstring parser) for a solve that takes milliseconds.
:func:`milp` loads that same extension module alone (:mod:`gcs._scipy_parts`) and calls it exactly as
``milp`` does (same matrix in CSC form, same options, same HiGHS binary), so
the answers are the same; when the extension is not where SciPy 1.15–1.17 put it,
it falls back to ``scipy.optimize.milp`` itself.  ``tests/test_highs.py`` checks
that both routes give the same solutions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import sparse
from ._scipy_parts import highs_core

#: what this module uses of the extension; if one is missing, scipy.optimize.milp is used instead
_NEEDED = ("HighsLp", "_Highs", "HighsOptions", "HighsModelStatus", "HighsStatus", "HighsVarType",
           "MatrixFormat", "kHighsInf")
_core_cache: list = []


@dataclass(frozen=True)
class MilpResult:
    """The fields of ``scipy.optimize.milp``'s result that gcs reads (same meanings, same status codes)."""

    status: int                      # 0 optimal, 1 time/iteration limit, 2 infeasible, 3 unbounded, 4 other
    x: np.ndarray | None
    message: str
    mip_dual_bound: float | None = None


def _load_core():
    """SciPy's HiGHS extension module, loaded without ``scipy.optimize``; None if it is not there."""
    if not _core_cache:
        mod = highs_core()
        _core_cache.append(mod if mod is not None and all(hasattr(mod, n) for n in _NEEDED) else None)
    return _core_cache[0]


def _status(h, model_status) -> tuple[int, str]:
    """scipy.optimize.milp's status code and message prefix for a HiGHS model status."""
    s = h.HighsModelStatus
    table = {s.kNotset: (4, ""), s.kLoadError: (4, ""), s.kModelError: (2, ""), s.kPresolveError: (4, ""),
             s.kSolveError: (4, ""), s.kPostsolveError: (4, ""), s.kModelEmpty: (4, ""), s.kObjectiveBound: (4, ""),
             s.kObjectiveTarget: (4, ""), s.kOptimal: (0, "Optimization terminated successfully. "),
             s.kTimeLimit: (1, "Time limit reached. "), s.kIterationLimit: (1, "Iteration limit reached. "),
             s.kInfeasible: (2, "The problem is infeasible. "), s.kUnbounded: (3, "The problem is unbounded. "),
             s.kUnboundedOrInfeasible: (4, "The problem is unbounded or infeasible. ")}
    return table.get(model_status, (4, "The HiGHS status code was not recognized. "))


def _result(h, model_status, detail: str, x=None, dual=None) -> MilpResult:
    code, text = _status(h, model_status)
    return MilpResult(code, x, f"{text}(HiGHS Status {int(model_status)}: {detail})", dual)


def constraint_arrays(constraints):
    """The constraints stacked as ``milp`` gives them to HiGHS: (CSC start, index, value, row lower, row upper).

    Each ``A`` is a :class:`gcs.sparse.CSR`, a SciPy sparse matrix or a dense 2-D array; the
    arrays are those of ``sp.vstack([sp.csc_array(A), …], format="csc")`` (``tests/test_sparse.py``)."""
    blocks = [sparse.as_csr(a) for a, _, _ in constraints]
    a = blocks[0] if len(blocks) == 1 else sparse.vstack(blocks)
    start, index, value = a.csc_arrays()
    row_lo = np.concatenate([np.broadcast_to(np.atleast_1d(lo).astype(np.float64), (blk.shape[0],))
                             for blk, (_, lo, _) in zip(blocks, constraints)])
    row_hi = np.concatenate([np.broadcast_to(np.atleast_1d(hi).astype(np.float64), (blk.shape[0],))
                             for blk, (_, _, hi) in zip(blocks, constraints)])
    return start, index, value.astype(np.float64), row_lo, row_hi


def milp(c, constraints, integrality, lb: float, ub: float, time_limit_s: float) -> MilpResult:
    """min c·x s.t. lo ≤ A x ≤ hi for each ``(A, lo, hi)`` in ``constraints``, lb ≤ x ≤ ub, HiGHS presolve on.

    ``integrality`` as in ``scipy.optimize.milp`` (1 = integer).  Same programme,
    same solver and same answer as ``scipy.optimize.milp`` with these arguments."""
    h = _load_core()
    if h is None:
        return _scipy_milp(c, constraints, integrality, lb, ub, time_limit_s)
    c = np.atleast_1d(c).astype(np.float64)
    integ = np.broadcast_to(integrality, c.shape).astype(np.uint8)
    col_lo = np.broadcast_to(lb, c.shape).astype(np.float64)
    col_hi = np.broadcast_to(ub, c.shape).astype(np.float64)
    start, index, value, row_lo, row_hi = constraint_arrays(constraints)
    lp = h.HighsLp()
    lp.num_col_ = lp.a_matrix_.num_col_ = c.size
    lp.num_row_ = lp.a_matrix_.num_row_ = row_hi.size
    lp.a_matrix_.format_ = h.MatrixFormat.kColwise
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = c, col_lo, col_hi
    lp.row_lower_, lp.row_upper_ = row_lo, row_hi
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = start, index, value
    lp.integrality_ = [h.HighsVarType(i) for i in integ]
    highs = h._Highs()
    opts = h.HighsOptions()
    opts.log_to_console = False
    opts.time_limit = float(time_limit_s)
    opts.presolve = "on"
    fail, kind = h.HighsStatus.kError, h.HighsModelStatus
    if highs.passOptions(opts) == fail:
        return _result(h, highs.getModelStatus(), highs.modelStatusToString(highs.getModelStatus()))
    if highs.passModel(lp) == fail:
        return _result(h, kind.kModelError, highs.modelStatusToString(kind.kModelError))
    if highs.run() == fail:
        return _result(h, highs.getModelStatus(), highs.modelStatusToString(highs.getModelStatus()))
    ms, info = highs.getModelStatus(), highs.getInfo()
    limited = ms in (kind.kTimeLimit, kind.kIterationLimit, kind.kSolutionLimit)
    is_mip = bool(integ.sum() > 0)
    failed = (ms not in (kind.kOptimal, kind.kTimeLimit, kind.kIterationLimit, kind.kSolutionLimit)
              or (limited and info.objective_function_value == h.kHighsInf)) if is_mip else ms != kind.kOptimal
    if failed:
        return _result(h, ms, f"model_status is {highs.modelStatusToString(ms)}; primal_status is "
                              f"{highs.solutionStatusToString(info.primal_solution_status)}")
    return _result(h, ms, highs.modelStatusToString(ms), np.array(highs.getSolution().col_value),
                   info.mip_dual_bound if is_mip else None)


def _scipy_milp(c, constraints, integrality, lb, ub, time_limit_s) -> MilpResult:
    from scipy.optimize import Bounds, LinearConstraint
    from scipy.optimize import milp as scipy_milp
    res = scipy_milp(c, constraints=[LinearConstraint(a.to_scipy() if isinstance(a, sparse.CSR) else a, lo, hi)
                                     for a, lo, hi in constraints],
                     integrality=integrality, bounds=Bounds(lb, ub),
                     options={"time_limit": float(time_limit_s), "presolve": True})
    return MilpResult(int(res.status), res.x, str(res.message), getattr(res, "mip_dual_bound", None))
