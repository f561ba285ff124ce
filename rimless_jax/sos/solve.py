"""Solve a cvxpy problem with Clarabel and report a status instead of raising.

Statuses: ``optimal``, ``infeasible``, ``unbounded`` (cvxpy's ``*_inaccurate`` variants map to
the same word with ``accurate=False``) and ``solver_error`` (the solver failed or raised).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp

__all__ = ["SolveResult", "solve"]

_STATUS = {
    cp.OPTIMAL: ("optimal", True),
    cp.OPTIMAL_INACCURATE: ("optimal", False),
    cp.INFEASIBLE: ("infeasible", True),
    cp.INFEASIBLE_INACCURATE: ("infeasible", False),
    cp.UNBOUNDED: ("unbounded", True),
    cp.UNBOUNDED_INACCURATE: ("unbounded", False),
}


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve; ``value`` is the objective (None unless optimal)."""

    status: str
    value: float | None
    accurate: bool
    solver_status: str
    seconds: float
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "optimal"


def solve(problem: cp.Problem, **solver_options: object) -> SolveResult:
    """``problem.solve(solver=CLARABEL)``; never raises for solver failures.

    Re-solving the same ``problem`` after changing its ``cp.Parameter`` values reuses cvxpy's
    cached canonicalisation (DPP), which is the fast path for families of programs.
    """
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():  # "inaccurate" is reported in the result instead
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **solver_options)
    except cp.error.SolverError as err:
        return SolveResult("solver_error", None, False, "error", time.perf_counter() - t0, str(err))
    seconds = time.perf_counter() - t0
    raw = str(problem.status)
    status, accurate = _STATUS.get(raw, ("solver_error", False))
    value = float(problem.value) if status == "optimal" else None
    msg = "" if status == "optimal" else f"solver status {raw}"
    return SolveResult(status, value, accurate, raw, seconds, msg)
