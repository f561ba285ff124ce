"""Status codes of a hybrid simulation: failures are data, never exceptions or NaNs.

Every simulation output carries an int32 ``status`` per trajectory (per step in a rollout),
so one failed member of a vmapped batch neither raises nor poisons the others.
"""

from __future__ import annotations

import enum

import jax.numpy as jnp


class Status(enum.IntEnum):
    WALKING = 0
    """The phase/step/rollout finished as asked (reached heel-strike and the section)."""
    STALL = 1
    """θ̇ rose through 0 before heel-strike: the wheel stopped and falls back."""
    BACKWARD = 2
    """θ reached +α with θ̇ > 0: impact on the rear spoke (rolling backwards)."""
    MAX_STEPS = 3
    """The ODE solver used up its step budget (``SolverConfig.max_steps``)."""
    TIMEOUT = 4
    """No event within ``SolverConfig.t_max`` seconds of a phase."""
    NONFINITE = 5
    """The state became non-finite (e.g. a controller's output blew up)."""
    ROLLBACK = 6
    """The phase starts rolling back or at rest (θ̇ ≥ 0) or beyond its goal: outside the
    θ-parameterised engine's domain. Use ``SolverConfig(fallback=True)`` (per-phase fallback to
    the time-domain engine) or ``SolverConfig(engine="time")``."""


def status_name(code: int) -> str:
    """Lower-case name of a status code (``0 -> 'walking'``)."""
    return Status(int(code)).name.lower()


def first_failure(*codes):
    """Combine status codes of consecutive phases: the first non-zero one wins."""
    out = jnp.asarray(codes[0], dtype=jnp.int32)
    for c in codes[1:]:
        out = jnp.where(out != Status.WALKING, out, jnp.asarray(c, dtype=jnp.int32))
    return out
