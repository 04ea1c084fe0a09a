"""Small dense linear programmes solved by HiGHS through ``highspy``, one solver per process.

``scipy.optimize.linprog(method="highs")`` runs the same solver but spends several times the
solving time of the stiction programmes (tens of columns, a handful of rows) in Python,
checking options and converting inputs (docs/performance.md, "Measured choices").
Thousands of them are solved per pile, so the stiction and perception stages call HiGHS
directly.

Status codes follow ``linprog``: 0 optimal, 2 infeasible, 3 unbounded, 4 anything else
(HiGHS's "unbounded or infeasible" included).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

OPTIMAL, INFEASIBLE, UNBOUNDED, OTHER = 0, 2, 3, 4


class LpResult(NamedTuple):
    """``status`` (module docstring) and the primal solution ``x`` (None unless optimal)."""

    status: int
    x: np.ndarray | None


@lru_cache(maxsize=1)
def _solver():
    import highspy

    solver = highspy.Highs()
    solver.setOptionValue("output_flag", False)
    return solver


def minimise(cost: np.ndarray, a_eq: np.ndarray, b_eq: np.ndarray, a_ub: np.ndarray, b_ub: np.ndarray,
             lower: np.ndarray, upper: np.ndarray) -> LpResult:
    """Minimise ``cost @ x`` subject to ``a_eq @ x == b_eq``, ``a_ub @ x <= b_ub`` and
    ``lower <= x <= upper`` (``np.inf`` for no bound); the matrices are dense (rows, columns)."""
    import highspy

    n = len(cost)
    matrix = np.vstack([a_eq, a_ub]) if len(a_ub) else a_eq
    cols, rows = np.nonzero(matrix.T)  # column-major order, as HiGHS's column-wise format wants
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, matrix.shape[0]
    lp.col_cost_ = np.asarray(cost, np.float64)
    lp.col_lower_ = np.asarray(lower, np.float64)
    lp.col_upper_ = np.asarray(upper, np.float64)
    lp.row_lower_ = np.concatenate([b_eq, np.full(len(b_ub), -np.inf)])
    lp.row_upper_ = np.concatenate([b_eq, b_ub])
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.searchsorted(cols, np.arange(n + 1)).astype(np.int32)
    lp.a_matrix_.index_ = rows.astype(np.int32)
    lp.a_matrix_.value_ = matrix.T[cols, rows].astype(np.float64)
    solver = _solver()
    solver.passModel(lp)
    solver.run()
    status = solver.getModelStatus()
    if status == highspy.HighsModelStatus.kOptimal:
        return LpResult(OPTIMAL, np.array(solver.getSolution().col_value))
    code = {highspy.HighsModelStatus.kInfeasible: INFEASIBLE, highspy.HighsModelStatus.kUnbounded: UNBOUNDED}
    return LpResult(code.get(status, OTHER), None)
