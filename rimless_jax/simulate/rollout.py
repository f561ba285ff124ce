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
from rimless_jax.simulate.swing import PhaseResult, SolverConfig, integrate_swing
from rimless_jax.simulate.theta import integrate_swing_theta
from rimless_jax.model.types import State, StatusCode


class StepResult(eqx.Module):
    """One hybrid step (arrays gain a leading axis under vmap / in a rollout)."""

    x_start: State
    x_pre: State
    """State just before impact (θ = −α)."""
    x_post: State
    """State just after impact (θ = +α)."""
    x_end: State
    """State at the next section crossing θ = 0."""
    t_impact: jax.Array
    """Time from the step's start to heel-strike [s]."""
    t_end: jax.Array
    """Time from the step's start to the section [s] (the step period on a cycle)."""
    energy_lost: jax.Array
    """Kinetic energy lost in the impact, K(x⁻) − K(x⁺) [J]."""
    status: StatusCode
    """Int32 :class:`Status` of the step (the first failing phase's)."""
    near_stall: jax.Array
    """θ engine: a phase came close to stalling, so the times (and the full model's φ, φ̇) are
    less accurate than usual (``simulate.theta``); False for the time engine."""


def integrate_phase(system, x0: State, ctx, to_section: bool, config: SolverConfig) -> PhaseResult:
    """One swing phase with the engine ``config.engine`` selects (see :class:`SolverConfig`).

    The θ engine (default) reports a phase outside its domain as ROLLBACK and flags a
    near-stall phase; with ``config.fallback`` such a phase is integrated by the time-domain
    event engine instead (``lax.cond``: a real branch unbatched, both engines under ``vmap``).
    """
    if config.engine_for(system) == "time":
        return integrate_swing(system, x0, ctx, to_section, config)
    goal = 0.0 if to_section else -system.params.alpha
    return _with_fallback(integrate_swing_theta(system, x0, ctx, goal, config),
                          lambda: integrate_swing(system, x0, ctx, to_section, config), config)


def _with_fallback(res: PhaseResult, time_phase, config: SolverConfig) -> PhaseResult:
    if not config.fallback:
        return res
    # STALL too, so that a stalled phase reports where it stalled (the θ engine reports its start).
    hand_over = (res.status == Status.ROLLBACK) | (res.status == Status.STALL) | res.near_stall
    return jax.lax.cond(hand_over, time_phase, lambda: res)


def _finite(v):
    return jnp.where(jnp.isfinite(v), v, jnp.zeros_like(v))


def _theta_phases(system, x0, ctx, config):
    """Both swing phases of a step with the θ engine, as a ``lax.scan`` over the two phases.

    One phase body in the graph instead of two halves compile time; phase 1 starts from the
    impact of phase 0's end (or a benign state if phase 0 failed).
    """
    alpha = system.params.alpha

    def body(x_prev, p):
        first = p == 0
        x_post = jnp.where(x_prev[1] == Status.WALKING, system.impact(x_prev[0], ctx),
                           system.benign_post_impact(x0))
        start = jnp.where(first, x0, x_post)
        res = integrate_swing_theta(system, start, ctx, jnp.where(first, -alpha, 0.0), config)
        if config.fallback:
            res = jax.lax.cond(first, lambda: _with_fallback(res, lambda: integrate_swing(system, start, ctx, False, config), config),
                               lambda: _with_fallback(res, lambda: integrate_swing(system, start, ctx, True, config), config))
        return (res.x_end, res.status), (res, start)

    # the carry's first state feeds only the (discarded) impact of phase 0: keep it finite, so a
    # NaN start cannot put 0 · NaN into a parameter gradient
    init = (jnp.zeros_like(x0), jnp.asarray(Status.WALKING, jnp.int32))
    _, (res, starts) = jax.lax.scan(body, init, jnp.arange(2))
    a = jax.tree_util.tree_map(lambda v: v[0], res)
    b = jax.tree_util.tree_map(lambda v: v[1], res)
    return a, starts[1], b


def hybrid_step(system, x0: State, config: SolverConfig = SolverConfig()) -> StepResult:
    """Run one hybrid step of ``system`` from ``x0`` (any state with θ in [−α, α]).

    Every field of the record is finite, also for a failed or non-finite start.
    """
    ctx = system.policy.at_section(x0)
    if config.engine_for(system) == "theta":
        a, x_post, b = _theta_phases(system, x0, ctx, config)
    else:
        a = integrate_swing(system, x0, ctx, False, config)
        x_post = jnp.where(a.status == Status.WALKING, system.impact(a.x_end, ctx), system.benign_post_impact(x0))
        b = integrate_swing(system, x_post, ctx, True, config)
    lost = system.kinetic_energy(a.x_end, ctx) - system.kinetic_energy(x_post, ctx)
    return StepResult(
        x_start=_finite(x0),
        x_pre=_finite(a.x_end),
        x_post=_finite(x_post),
        x_end=_finite(b.x_end),
        t_impact=_finite(a.duration),
        t_end=_finite(a.duration + b.duration),
        energy_lost=_finite(lost),
        status=first_failure(a.status, b.status),
        near_stall=jnp.asarray(a.near_stall | b.near_stall),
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


def rollout(system, x0: State, n_steps: int, config: SolverConfig = SolverConfig()) -> Rollout:
    """Simulate ``n_steps`` hybrid steps from ``x0`` with ``lax.scan``.

    Compiled once per system structure and ``n_steps`` (``eqx.filter_jit``; ``n_steps`` is
    static); ``jit``/``vmap``/``grad`` go through.

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem``.
        x0: the initial state, (θ, θ̇) or (θ, φ, θ̇, φ̇).
        n_steps: number of hybrid steps (static).
        config: solver settings.

    Returns:
        A :class:`Rollout` whose records stop changing at the first failure.
    """
    return _rollout(system, jnp.asarray(x0, jnp.float64), n_steps, config)


@eqx.filter_jit
def _rollout(system, x0: jax.Array, n_steps: int, config: SolverConfig) -> Rollout:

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
