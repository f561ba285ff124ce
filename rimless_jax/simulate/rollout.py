"""Hybrid steps and n-step rollouts (``lax.scan`` over steps).

One *step* runs from a state (normally on the Poincaré section θ = 0) through heel-strike
and the impact map to the next crossing of the section:

    x_k  --flow-->  x⁻ (θ = −α)  --Δ-->  x⁺ (θ = +α)  --flow-->  x_{k+1} (θ = 0).

(``hybrid_step``; its halves, ``pre_impact_phase`` and ``post_impact_phase``, for a caller that
reuses one pre-impact half.)

The policy context is taken once at x_k (``policy.at_section``) and held for the step.
After a failure the trajectory is frozen: later steps report the same status and state.

Piecewise-planar terrain (``segment_rollout``): step k flows on segment k's system until
heel-strike and on segment k+1's after it. The swing foot lands at the kink, on the old
plane, so the impact map is segment k's; the post-impact state is then rotated into segment
k+1's frame (``systems.rotate_frame``), keeping the world angles continuous.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.compilation_cache import ExportedJit
from rimless_jax.errors import RimlessError
from rimless_jax.numerics.carries import constant_like
from rimless_jax.status import Status, first_failure
from rimless_jax.simulate.swing import PhaseResult, SolverConfig, integrate_swing
from rimless_jax.simulate.systems import rotate_frame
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


def _with_fallback(res: PhaseResult, time_phase, config: SolverConfig) -> PhaseResult:
    if not config.fallback:
        return res
    # STALL too, so that a stalled phase reports where it stalled (the θ engine reports its start).
    hand_over = (res.status == Status.ROLLBACK) | (res.status == Status.STALL) | res.near_stall
    return jax.lax.cond(hand_over, time_phase, lambda: res)


def _finite(v):
    return jnp.where(jnp.isfinite(v), v, jnp.zeros_like(v))


def _select(first, system, next_system):
    """``system`` where ``first`` else ``next_system`` (same structure; array leaves selected)."""
    a, static = eqx.partition(system, eqx.is_array)
    b, static_b = eqx.partition(next_system, eqx.is_array)
    if not eqx.tree_equal(static, static_b):
        # a non-array leaf (a Python float slope) would silently be the first system's
        raise RimlessError("next_system must differ from system in array leaves only: its static fields or "
                           "non-array leaves differ (give a slope as an array: control.terrain.with_slope)")
    return eqx.combine(jax.tree_util.tree_map(lambda u, v: jnp.where(first, u, v), a, b), static)


def _run_phase(s, start, first, ctx, config, theta, theta0=None):
    """One swing phase of ``s`` from ``start``: to heel-strike θ = −α where ``first`` (may be
    traced), else to the section θ = 0. θ engine (with the time engine as its per-lane
    ``fallback``) where ``theta``, else the time engine, whose goal event ``first`` selects.
    ``theta0``: None, or start's θ as a value shared by a batch (``integrate_swing_theta``)."""
    in_time = lambda: integrate_swing(s, start, ctx, jnp.logical_not(first), config)
    if not theta:
        return in_time()
    res = integrate_swing_theta(s, start, ctx, jnp.where(first, -s.params.alpha, 0.0), config, theta0)
    return _with_fallback(res, in_time, config)


def _post_impact_state(system, next_system, ctx, x0, x_pre, pre_status):
    """The second phase's start: the impact of ``x_pre`` (rotated into ``next_system``'s frame
    when one is given), or a benign state where the first phase failed (keeps batches cheap)."""
    x = system.impact(x_pre, ctx)
    if next_system is not None:
        x = rotate_frame(system, x, next_system.params.slope - system.params.slope)
    return jnp.where(pre_status == Status.WALKING, x, system.benign_post_impact(x0))


def _phases(system, next_system, x0, ctx, config, theta0=None):
    """Both swing phases of a step, as a ``lax.scan`` of one phase body over the two phases.

    One phase body in the graph instead of two halves the compile time (either engine). Phase
    1 starts from the impact of phase 0's end (or a benign state if phase 0 failed) and runs on
    ``next_system`` when one is given: what :func:`pre_impact_phase` and then
    :func:`post_impact_phase` compute, in one scan. ``theta0``: None, or x0's θ as a value shared
    by every lane of a batch (the section: :func:`section_step`); the post-impact phase's start
    angle is then one value too, +α (θ⁺ = −θ⁻ at heel-strike θ⁻ = −α) in ``next_system``'s frame.
    """
    theta = config.engine_for(system) == "theta"
    if theta0 is not None:
        turn = 0.0 if next_system is None else next_system.params.slope - system.params.slope
        theta_post = system.params.alpha + turn  # what rotate_frame gives the impact's +α

    def body(x_prev, p):
        first = p == 0
        x_post = _post_impact_state(system, next_system, ctx, x0, *x_prev)
        start = jnp.where(first, x0, x_post)
        s = system if next_system is None else _select(first, system, next_system)
        th_start = None if theta0 is None else jnp.where(first, jnp.asarray(theta0, x0.dtype), theta_post)
        res = _run_phase(s, start, first, ctx, config, theta, th_start)
        return (res.x_end, res.status), (res, start)

    # the carry's first state feeds only the (discarded) impact of phase 0: keep it finite, so a
    # NaN start cannot put 0 · NaN into a parameter gradient
    # (and batched wherever x0 is: one batching pass over the body, not two: numerics.carries)
    init = (constant_like(x0, 0.0, x0.shape, x0.dtype, tangent=True), constant_like(x0, Status.WALKING, (), jnp.int32))
    _, (res, starts) = jax.lax.scan(body, init, jnp.arange(2))
    a = jax.tree_util.tree_map(lambda v: v[0], res)
    b = jax.tree_util.tree_map(lambda v: v[1], res)
    return a, starts[1], b


def pre_impact_phase(system, x0: State, config: SolverConfig = SolverConfig()) -> PhaseResult:
    """The first half of :func:`hybrid_step`: the swing from ``x0`` to heel-strike (θ = −α).

    With :func:`post_impact_phase` it is the step, phase by phase (the same computation as
    ``hybrid_step``, which scans one phase body over both: tested equal); apart, a caller that
    steps one pre-impact state onto many next systems (a Markov chain over the next slope:
    ``analysis.metastability``) integrates this half once.

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem``.
        x0: the start state (the policy context is taken there: ``policy.at_section``).
        config: solver settings.

    Returns:
        The phase: the pre-impact state ``x_end``, its duration and status, as the integrator
        returns them (``hybrid_step`` also zeroes non-finite values in its record).
    """
    ctx = system.policy.at_section(x0)
    return _run_phase(system, x0, True, ctx, config, config.engine_for(system) == "theta")


def post_impact_phase(system, x0: State, x_pre: State, pre_status: StatusCode,
                      config: SolverConfig = SolverConfig(), next_system=None) -> tuple[State, PhaseResult]:
    """The second half of :func:`hybrid_step`: the impact of ``x_pre`` and the swing to the section.

    Arguments:
        system: the system of the first half (its impact map and policy context).
        x0: the step's start state, as given to :func:`pre_impact_phase` (the policy context).
        x_pre: the first half's end state (``pre_impact_phase(...).x_end``).
        pre_status: the first half's status; where it is not WALKING the phase runs from a
            benign state and means nothing (the step's status is the first failure's).
        config: solver settings.
        next_system: the system after heel-strike (default ``system``), as in ``hybrid_step``.

    Returns:
        (the post-impact state — the benign substitute where ``pre_status`` is not WALKING — and
        the phase from it to θ = 0, as the integrator returns them). The step's status is
        ``status.first_failure(pre_status, phase.status)``, its period the sum of both durations.
    """
    ctx = system.policy.at_section(x0)
    x_post = _post_impact_state(system, next_system, ctx, x0, x_pre, pre_status)
    s = system if next_system is None else next_system
    return x_post, _run_phase(s, x_post, False, ctx, config, config.engine_for(system) == "theta")


def hybrid_step(system, x0: State, config: SolverConfig = SolverConfig(), next_system=None) -> StepResult:
    """Run one hybrid step of ``system`` from ``x0`` (any state with θ in [−α, α]).

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem``.
        x0: the start state.
        config: solver settings.
        next_system: the system after heel-strike (default ``system``): stepping onto the next
            terrain segment, the same model and policy with other array leaves (its slope).
            The post-impact phase runs on it, from the post-impact state rotated into its frame
            by the change of slope (``rotate_frame``; see module docstring).

    Returns:
        The step record; every field is finite, also for a failed or non-finite start.
    """
    return _step(system, x0, config, next_system, None)


def section_step(system, y, config: SolverConfig = SolverConfig(), next_system=None) -> StepResult:
    """One hybrid step from the Poincaré-section state ``y`` (x0 = ``system.from_section(y)``, θ = 0).

    The same step as ``hybrid_step(system, system.from_section(y), ...)`` (tested equal on every
    lane that ran; a start outside the θ-domain records another benign substitute), but the start
    angle is known to be the section's for every lane of a batch, and the post-impact one +α (plus
    the change of slope onto ``next_system``), so for a policy without kinks the θ engine computes
    its grid (and, for the reduced model, the grid's sin/cos) once per batch instead of per lane
    (with unbatched parameters; a kinked policy's loop keeps per-lane angles).
    ``poincare.poincare_map`` runs on it.
    """
    return _step(system, system.from_section(y), config, next_system, 0.0)


def _step(system, x0, config, next_system, theta0) -> StepResult:
    ctx = system.policy.at_section(x0)
    a, x_post, b = _phases(system, next_system, x0, ctx, config, theta0)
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


def _rollout_fn(system, x0: jax.Array, n_steps: int, config: SolverConfig) -> Rollout:
    return _walk(lambda x, _: hybrid_step(system, x, config), x0, None, n_steps)


_rollout = ExportedJit(_rollout_fn)  # eqx.filter_jit; kept on disk by the CLI (host-level calls only)


def segment_rollout(systems, x0: jax.Array, config: SolverConfig = SolverConfig()) -> Rollout:
    """Walk over a sequence of terrain segments: step k on ``systems[k]``, then ``systems[k + 1]``.

    Step k flows on segment k's system until heel-strike and on segment k+1's after it (see
    module docstring), so n + 1 segments give n steps (``lax.scan``; failures freeze).
    Compiled once per system structure and number of segments.

    Arguments:
        systems: a batched system: one ``ReducedSystem`` or ``FullSystem`` whose array leaves
            all have a leading axis of length n + 1, one entry per segment (e.g.
            ``eqx.filter_vmap`` over the slopes of a function that sets a system's slope).
        x0: the initial state, in segment 0's frame.
        config: solver settings.

    Returns:
        A :class:`Rollout` of n steps; step k's ``x_start``/``x_pre`` are in segment k's frame,
        its ``x_post``/``x_end`` in segment k+1's.
    """
    return _segment_rollout(systems, jnp.asarray(x0, jnp.float64), config)


@eqx.filter_jit
def _segment_rollout(systems, x0: jax.Array, config: SolverConfig) -> Rollout:
    arrays, static = eqx.partition(systems, eqx.is_array)
    pre = jax.tree_util.tree_map(lambda v: v[:-1], arrays)
    post = jax.tree_util.tree_map(lambda v: v[1:], arrays)

    def step(x, segments):
        a, b = segments
        return hybrid_step(eqx.combine(a, static), x, config, eqx.combine(b, static))

    return _walk(step, x0, (pre, post), None)


def _walk(step, x0, xs, n_steps) -> Rollout:
    """``lax.scan`` of step(x, xs_k) over the steps, freezing state and time at the first failure."""

    def body(carry, xs_k):
        x, t, status = carry
        s = step(x, xs_k)
        alive = status == Status.WALKING
        new_status = jnp.where(alive, s.status, status)
        ok = new_status == Status.WALKING
        x_next = jnp.where(ok, s.x_end, x)
        rec = eqx.tree_at(lambda r: (r.t_impact, r.t_end), s, (t + s.t_impact, t + s.t_end))
        rec = eqx.tree_at(lambda r: r.status, rec, new_status)
        return (x_next, jnp.where(ok, t + s.t_end, t), new_status), rec

    init = (x0, constant_like(x0, 0.0, (), x0.dtype, tangent=True), constant_like(x0, Status.WALKING, (), jnp.int32))  # numerics.carries
    (_, _, status), steps = jax.lax.scan(body, init, xs, length=n_steps)
    n_ok = jnp.sum(steps.status == Status.WALKING).astype(jnp.int32)
    return Rollout(steps=steps, status=status, n_completed=n_ok)
