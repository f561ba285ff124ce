"""Solve a cvxpy problem with Clarabel and report a status instead of raising.

Statuses: :class:`rimless_jax.status.SolveStatus` — ``optimal``, ``infeasible``, ``unbounded``
(cvxpy's ``*_inaccurate`` variants map to the same word with ``accurate=False``: the flag, not
the word, says the solve was inaccurate) and ``solver_error`` (the solver failed or raised).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp

from rimless_jax.status import SolveStatus

__all__ = ["SolveResult", "solve"]

_STATUS = {
    cp.OPTIMAL: (SolveStatus.OPTIMAL, True),
    cp.OPTIMAL_INACCURATE: (SolveStatus.OPTIMAL, False),
    cp.INFEASIBLE: (SolveStatus.INFEASIBLE, True),
    cp.INFEASIBLE_INACCURATE: (SolveStatus.INFEASIBLE, False),
    cp.UNBOUNDED: (SolveStatus.UNBOUNDED, True),
    cp.UNBOUNDED_INACCURATE: (SolveStatus.UNBOUNDED, False),
}


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve; ``value`` is the objective (None unless optimal)."""

    status: SolveStatus
    """optimal, infeasible, unbounded or solver_error."""
    value: float | None
    """The objective at the optimum (None unless optimal)."""
    accurate: bool
    """False for cvxpy's ``*_inaccurate`` statuses (and solver errors)."""
    solver_status: str
    """cvxpy's own status string."""
    seconds: float
    """Wall time of the solve [s]."""
    message: str = ""
    """Why it is not optimal (empty when it is)."""

    @property
    def ok(self) -> bool:
        """Is the status ``optimal``?"""
        return self.status == SolveStatus.OPTIMAL


def solve(problem: cp.Problem, **solver_options: object) -> SolveResult:
    """``problem.solve(solver=CLARABEL)``; never raises for solver failures.

    Re-solving the same ``problem`` after changing its ``cp.Parameter`` values reuses cvxpy's
    cached canonicalisation (DPP), which is the fast path for families of programs.

    Arguments:
        problem: the cvxpy problem (e.g. eq. 12's SDP).
        solver_options: passed to ``problem.solve``.

    Returns:
        The :class:`SolveResult` (a failure is a status, not an exception).
    """
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():  # "inaccurate" is reported in the result instead
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **solver_options)
    except cp.error.SolverError as err:
        return SolveResult(SolveStatus.SOLVER_ERROR, None, False, "error", time.perf_counter() - t0, str(err))
    seconds = time.perf_counter() - t0
    raw = str(problem.status)
    status, accurate = _STATUS.get(raw, (SolveStatus.SOLVER_ERROR, False))
    value = float(problem.value) if status == SolveStatus.OPTIMAL else None
    msg = "" if status == SolveStatus.OPTIMAL else f"solver status {raw}"
    return SolveResult(status, value, accurate, raw, seconds, msg)
