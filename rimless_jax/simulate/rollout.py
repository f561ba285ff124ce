"""Hybrid steps and n-step rollouts (``lax.scan`` over steps).

One *step* runs from a state (normally on the Poincaré section θ = 0) through heel-strike
and the impact map to the next crossing of the section:

    x_k  --flow-->  x⁻ (θ = −α)  --Δ-->  x⁺ (θ = +α)  --flow-->  x_{k+1} (θ = 0).

The policy context is taken once at x_k (``policy.at_section``) and held for the step.
After a failure the trajectory is frozen: later steps report the same status and state.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.simulate.status import Status, first_failure
from rimless_jax.simulate.swing import SolverConfig, integrate_swing


class StepResult(eqx.Module):
    """One hybrid step (arrays gain a leading axis under vmap / in a rollout)."""

    x_start: jax.Array
    x_pre: jax.Array
    """State just before impact (θ = −α)."""
    x_post: jax.Array
    """State just after impact (θ = +α)."""
    x_end: jax.Array
    """State at the next section crossing θ = 0."""
    t_impact: jax.Array
    """Time from the step's start to heel-strike [s]."""
    t_end: jax.Array
    """Time from the step's start to the section [s] (the step period on a cycle)."""
    energy_lost: jax.Array
    """Kinetic energy lost in the impact, K(x⁻) − K(x⁺) [J]."""
    status: jax.Array


def hybrid_step(system, x0: jax.Array, config: SolverConfig = SolverConfig()) -> StepResult:
    """Run one hybrid step of ``system`` from ``x0`` (any state with θ in [−α, α])."""
    ctx = system.policy.at_section(x0)
    a = integrate_swing(system, x0, ctx, False, config)
    ok_a = a.status == Status.WALKING
    x_post = system.impact(a.x_end, ctx)
    x_post = jnp.where(ok_a, x_post, system.benign_post_impact(x0))
    b = integrate_swing(system, x_post, ctx, True, config)
    lost = system.kinetic_energy(a.x_end, ctx) - system.kinetic_energy(x_post, ctx)
    return StepResult(
        x_start=x0,
        x_pre=a.x_end,
        x_post=x_post,
        x_end=b.x_end,
        t_impact=a.duration,
        t_end=a.duration + b.duration,
        energy_lost=lost,
        status=first_failure(a.status, b.status),
    )


class Rollout(eqx.Module):
    """An n-step rollout. Per-step fields have a leading axis of length n_steps."""

    steps: StepResult
    """Per-step results; ``t_impact``/``t_end`` here are absolute times from the start. The
    first failed step records the state and time at which it failed (e.g. the stall);
    the steps after it repeat that record."""
    status: jax.Array
    """Final status of the trajectory (first failure, or WALKING)."""
    n_completed: jax.Array
    """Number of steps completed without failure."""


def rollout(system, x0: jax.Array, n_steps: int, config: SolverConfig = SolverConfig()) -> Rollout:
    """Simulate ``n_steps`` hybrid steps from ``x0`` with ``lax.scan``.

    ``jit``/``vmap``/``grad`` go through; ``n_steps`` is static.
    """

    def body(carry, _):
        x, t, status = carry
        s = hybrid_step(system, x, config)
        alive = status == Status.WALKING
        new_status = jnp.where(alive, s.status, status)
        ok = new_status == Status.WALKING
        x_next = jnp.where(ok, s.x_end, x)
        rec = eqx.tree_at(lambda r: (r.t_impact, r.t_end), s, (t + s.t_impact, t + s.t_end))
        rec = eqx.tree_at(lambda r: r.status, rec, new_status)
        return (x_next, jnp.where(ok, t + s.t_end, t), new_status), rec

    init = (x0, jnp.zeros((), x0.dtype), jnp.asarray(Status.WALKING, jnp.int32))
    (_, _, status), steps = jax.lax.scan(body, init, None, length=n_steps)
    n_ok = jnp.sum(steps.status == Status.WALKING).astype(jnp.int32)
    return Rollout(steps=steps, status=status, n_completed=n_ok)
