"""Solve a cvxpy problem with Clarabel and report a status instead of raising.

Statuses: :class:`rimless_jax.status.SolveStatus`, cvxpy's own words — ``optimal``,
``infeasible``, ``unbounded``, their ``*_inaccurate`` variants (each its own member: an
inaccurate optimum is ``solved`` but not ``accurate``, never reported as ``optimal``) and
``solver_error`` (the solver raised, or ended with a status not listed, e.g. a user limit).
Every status other than ``optimal``, ``infeasible`` and ``unbounded`` is also logged (logger
``rimless_jax.sos.solve``) with its reason.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass

import cvxpy as cp

from rimless_jax.status import SolveStatus

__all__ = ["SolveResult", "result_of", "solve"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve; ``value`` is the objective (None unless ``solved``)."""

    status: SolveStatus
    """The outcome (:class:`~rimless_jax.status.SolveStatus`; its ``message`` says what it means)."""
    value: float | None
    """The objective at the returned point (None unless ``solved``; approximate when not ``accurate``)."""
    solver_status: str
    """cvxpy's own status string ("error" when the solver raised)."""
    seconds: float
    """Wall time of the solve [s]."""
    message: str = ""
    """Why it is not ``optimal`` (empty when it is)."""

    @property
    def ok(self) -> bool:
        """Is the status ``optimal`` (an accurate optimum)?"""
        return self.status == SolveStatus.OPTIMAL

    @property
    def solved(self) -> bool:
        """Did the solve return a point, accurate or not (``optimal`` or ``optimal_inaccurate``)?"""
        return self.status.solved

    @property
    def accurate(self) -> bool:
        """Does the solver vouch for the outcome? False for ``*_inaccurate`` and ``solver_error``."""
        return self.status.accurate


def result_of(solver_status: str, value: float | None, seconds: float, message: str = "") -> SolveResult:
    """The :class:`SolveResult` of a finished solve, from cvxpy's status word.

    Arguments:
        solver_status: ``problem.status`` (a cvxpy status string).
        value: ``problem.value`` (kept only when the status is ``solved``).
        seconds: wall time of the solve [s].
        message: the solver's own error text, if it raised.

    Returns:
        The result; a word that is not a :class:`~rimless_jax.status.SolveStatus` (e.g.
        ``user_limit``) is ``solver_error``. Anything but an accurate outcome is logged.
    """
    try:
        status = SolveStatus(solver_status)
    except ValueError:  # cvxpy's other words (user_limit, infeasible_or_unbounded): no usable outcome
        status = SolveStatus.SOLVER_ERROR
    if status != SolveStatus.OPTIMAL:
        message = message or f"solver status {solver_status}: {status.message}"
    if not status.accurate:
        _log.warning("convex program: %s (%.3g s): %s", status.value, seconds, message)
    return SolveResult(status, float(value) if status.solved and value is not None else None, solver_status, seconds, message)


def solve(problem: cp.Problem, **solver_options: object) -> SolveResult:
    """``problem.solve(solver=CLARABEL)``; never raises for solver failures.

    Re-solving the same ``problem`` after changing its ``cp.Parameter`` values reuses cvxpy's
    cached canonicalisation (DPP), which is the fast path for families of programs.

    Arguments:
        problem: the cvxpy problem (e.g. eq. 12's SDP).
        solver_options: passed to ``problem.solve``.

    Returns:
        The :class:`SolveResult` (a failure or an inaccurate solve is a status, not an exception;
        see :func:`result_of`).
    """
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # cvxpy's "Solution may be inaccurate" warning: the status says it, and result_of logs
            # it (a warning would vanish inside callers that record warnings, e.g. analysis.study)
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            problem.solve(solver=cp.CLARABEL, **solver_options)
    except cp.error.SolverError as err:
        return result_of("error", None, time.perf_counter() - t0, f"the solver raised: {err}")
    return result_of(str(problem.status), problem.value, time.perf_counter() - t0)
