"""The direct HiGHS programmes agree with scipy's linprog and report its status codes."""

import numpy as np
import pytest
from scipy.optimize import linprog

from stages.stiction.lp import INFEASIBLE, OPTIMAL, UNBOUNDED, minimise


def test_an_optimum_matches_linprog():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n, m_eq, m_ub = 8, 3, 2
        a_eq, a_ub = rng.normal(size=(m_eq, n)), np.abs(rng.normal(size=(m_ub, n)))
        x0 = np.abs(rng.normal(size=n))  # a feasible point
        b_eq, b_ub = a_eq @ x0, a_ub @ x0 + 1.0
        cost = rng.normal(size=n)
        upper = np.full(n, 5.0)
        ours = minimise(cost, a_eq, b_eq, a_ub, b_ub, np.zeros(n), upper)
        theirs = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=[(0, 5.0)] * n, method="highs")
        assert ours.status == OPTIMAL == theirs.status
        assert cost @ ours.x == pytest.approx(theirs.fun, rel=1e-7, abs=1e-9)


def test_infeasible_and_unbounded_programmes_are_told_apart():
    none = np.zeros((0, 2))
    # x0 + x1 = -1 with x >= 0: infeasible.
    assert minimise(np.array([1.0, 1.0]), np.array([[1.0, 1.0]]), np.array([-1.0]), none, np.zeros(0),
                    np.zeros(2), np.full(2, np.inf)).status == INFEASIBLE
    # maximise x0 subject to x0 - x1 = 0, x >= 0: unbounded.
    result = minimise(np.array([-1.0, 0.0]), np.array([[1.0, -1.0]]), np.array([0.0]), none, np.zeros(0),
                      np.zeros(2), np.full(2, np.inf))
    assert result.status == UNBOUNDED and result.x is None
