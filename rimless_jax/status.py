"""Status enumerations: failures are data, never exceptions or NaNs.

One place for every status the package reports, grouped by what reports it; every member
carries its message (``member.message``, as diffrax's ``RESULTS`` do):

* :class:`Status` — a hybrid simulation (integer codes, traced in JAX). Every simulation output
  carries an int32 ``status`` per trajectory (per step in a rollout), so one failed member of a
  vmapped batch neither raises nor poisons the others.
* :class:`LevelStatus` — one SOS / region-of-attraction level set (``analysis.level_set``),
  a string member (``LevelStatus.OPTIMAL == "optimal"``), so JSON output holds the plain word.
* :class:`SolveStatus` — one convex program solved by Clarabel (``sos.solve``), string members
  too, cvxpy's own words: an inaccurate solve is its own member (``OPTIMAL_INACCURATE``, ...),
  never folded into the accurate one.

Simulation codes are integers because they travel in JAX arrays; the others are strings so that
JSON and comparisons with the plain words keep working. (One enumeration cannot be both.)
"""

from __future__ import annotations

import enum

import jax.numpy as jnp


def _member_with_message(cls, value, message: str):
    """``__new__`` of the enumerations here: a member is declared ``NAME = value, message``.

    The member is ``value`` (an int or a str, by the enumeration's data type) and keeps
    ``message`` as ``member.message``.
    """
    member = cls._member_type_.__new__(cls, value)
    member._value_ = value
    member.message = message
    return member


class Status(enum.IntEnum):
    """Outcome of a hybrid simulation phase, step or rollout (an int32 code in JAX arrays)."""

    __new__ = _member_with_message
    message: str

    WALKING = 0, "The phase/step/rollout finished as asked (reached heel-strike and the section)."
    STALL = 1, "θ̇ rose through 0 before heel-strike: the wheel stopped and falls back."
    BACKWARD = 2, "θ reached +α with θ̇ > 0: impact on the rear spoke (rolling backwards)."
    MAX_STEPS = 3, "The ODE solver used up its step budget (``SolverConfig.max_steps``, per solve: a kinked policy's phase has one solve per branch)."
    TIMEOUT = 4, "No event within ``SolverConfig.t_max`` seconds of a phase."
    NONFINITE = 5, "The state became non-finite (e.g. a controller's output blew up)."
    ROLLBACK = 6, (
        "The phase starts rolling back or at rest (θ̇ ≥ 0) or beyond its goal: outside the "
        "θ-parameterised engine's domain. Use ``SolverConfig(fallback=True)`` (per-phase fallback to "
        "the time-domain engine) or ``SolverConfig(engine=\"time\")``."
    )
    NOT_CONVERGED = 7, (
        "Newton's last point walks but is not a fixed point (residual above ``residual_tol``): no "
        "limit cycle near the guess, or too few iterations (``solve_limit_cycle``)."
    )
    OFF_TERRAIN = 8, (
        "The terrain left the walking model (``control.terrain.terrain_ok``): a slope |γ| ≥ α, or a kink "
        "γ_{k+1} − γ_k ≤ −α that puts the new stance leg at or past the section θ = 0 at heel-strike."
    )


def status_name(code: int) -> str:
    """Lower-case name of a status code (``0 -> 'walking'``)."""
    return Status(int(code)).name.lower()


def first_failure(*codes):
    """Combine status codes of consecutive phases: the first non-zero one wins."""
    out = jnp.asarray(codes[0], dtype=jnp.int32)
    for c in codes[1:]:
        out = jnp.where(out != Status.WALKING, out, jnp.asarray(c, dtype=jnp.int32))
    return out


class LevelStatus(enum.StrEnum):
    """Outcome of one SOS level-set program ``y²(V − ρ) + λ dV SOS`` (``analysis.level_set.roa_level``).

    The value is the lower-case name (``LevelStatus.UNVERIFIED == "unverified"``); a failed
    program is a status, never an exception, and ρ is never nan unless the data are invalid.
    """

    __new__ = _member_with_message
    message: str

    OPTIMAL = "optimal", "The SDP's ρ_SOS matches the real-root level ρ* and its F passes the a-posteriori check."
    OPTIMAL_INACCURATE = "optimal_inaccurate", (
        "Clarabel solved the SDP but reports the solution as inaccurate: ρ = min(ρ_SOS, ρ*) passed the "
        "checks but is not proven (``LevelSet.ok`` is False)."
    )
    UNBOUNDED = "unbounded", "dV has no nonzero real root: every level set is certified, ρ = inf."
    UNVERIFIED = "unverified", (
        "The SDP overshot ρ* (ρ_SOS > ρ*(1 + 1e-6)), its F failed the a-posteriori check, or it failed "
        "outright (solver error, infeasible or inaccurate from round-off): ρ is ρ* from the real roots "
        "(a proof in one variable), not confirmed by the SDP."
    )
    UNSTABLE = "unstable", "dV''(0)/2 ≥ 0: V does not decrease near y = 0, no ρ > 0 (ρ = 0)."
    INVALID = "invalid", "Non-finite data, p ≤ 0, or dV(0), dV'(0) ≠ 0 (not centred on the fixed point): ρ = nan."


class SolveStatus(enum.StrEnum):
    """Outcome of one convex program (``sos.solve.solve``): a status, never an exception.

    The values are cvxpy's status words. ``solved`` says whether the program returned a point
    (and an objective value), ``accurate`` whether the solver vouches for it: an inaccurate
    optimum is solved but not accurate, and a result built on it must say so.
    """

    __new__ = _member_with_message
    message: str

    OPTIMAL = "optimal", "Clarabel found an optimal point to its tolerances."
    OPTIMAL_INACCURATE = "optimal_inaccurate", (
        "Clarabel returned a point but reports it as inaccurate (it stopped short of its tolerances): "
        "the objective and certificate are approximate, not proven."
    )
    INFEASIBLE = "infeasible", "The program has no feasible point (a certificate of infeasibility)."
    INFEASIBLE_INACCURATE = "infeasible_inaccurate", (
        "Clarabel reports infeasibility, but its certificate of infeasibility is inaccurate."
    )
    UNBOUNDED = "unbounded", "The objective is unbounded on the feasible set."
    UNBOUNDED_INACCURATE = "unbounded_inaccurate", (
        "Clarabel reports the objective unbounded, but its certificate is inaccurate."
    )
    SOLVER_ERROR = "solver_error", (
        "Clarabel failed or raised, or ended with a status not listed here (e.g. a user limit); the "
        "message says which."
    )

    @property
    def solved(self) -> bool:
        """Did the program return a point (``OPTIMAL`` or ``OPTIMAL_INACCURATE``)?"""
        return self in (SolveStatus.OPTIMAL, SolveStatus.OPTIMAL_INACCURATE)

    @property
    def accurate(self) -> bool:
        """Does the solver vouch for the outcome (not a ``*_INACCURATE`` member, not ``SOLVER_ERROR``)?"""
        return self in (SolveStatus.OPTIMAL, SolveStatus.INFEASIBLE, SolveStatus.UNBOUNDED)
