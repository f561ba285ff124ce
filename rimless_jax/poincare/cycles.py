"""Limit cycles by Newton's method on the autodiff Jacobian, and the (checked) walking boundary.

A period-one gait is a fixed point y* = P(y*) of the Poincaré map. Newton iterates

    y ← y − (DP(y) − I)⁻¹ (P(y) − y),     DP by forward-mode autodiff (``jax.jacfwd``, either
                                           engine: ``SolverConfig.autodiff``),

inside ``lax.while_loop`` with a bounded iteration count. Its derivative with respect to
the system (parameters, torso angle, policy) is given by the implicit function theorem at
the fixed point, dy*/dθ = (I − DP)⁻¹ ∂P/∂θ, through a custom VJP (``numerics.fixed_point``,
which also differentiates the step record at y*: period, speed, energy loss) — we never
differentiate the Newton iterations themselves. The Floquet multipliers are the eigenvalues
of DP(y*).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.compilation_cache import ExportedJit
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.numerics import FixedPoint, fixed_point
from rimless_jax.numerics.carries import constant_like
from rimless_jax.poincare.exact import exact_limit_cycle, walking_boundary
from rimless_jax.poincare.maps import poincare_map
from rimless_jax.simulate.policies import ConstantTorso
from rimless_jax.simulate.rollout import StepResult
from rimless_jax.status import Status, status_name
from rimless_jax.simulate.swing import SolverConfig

RESIDUAL_TOL = 1e-9
"""Largest max |P(y) − y| [rad/s, rad] of a point called a limit cycle (``solve_limit_cycle``)."""
from rimless_jax.simulate.systems import ReducedSystem, reduced_system


def _map_residual_jacobian(system, y, config):
    """F(y) = P(y) − y, DP(y) and the step record at y, from one forward pass carrying n tangents
    (JVPs, i.e. ``jacfwd``), on either engine (``config`` in forward mode: :func:`newton_config`).
    """
    config = config.forward_mode()  # (newton_config's already; a direct caller's too)

    def f(v):
        y1, step = poincare_map(system, v, config)
        return jnp.atleast_1d(y1), step

    n = jnp.size(y)
    basis = jnp.eye(n, dtype=jnp.asarray(y).dtype).reshape((n,) + jnp.shape(y))
    if n == 1:  # one tangent: no vmap over the basis (less to trace and compile)
        fy, col, step = jax.jvp(f, (y,), (basis[0],), has_aux=True)
        J = col.reshape(1, 1)
    else:
        fy, cols, step = jax.vmap(lambda t: jax.jvp(f, (y,), (t,), has_aux=True),
                                  out_axes=(None, 0, None))(basis)
        J = cols.reshape(n, fy.size).T
    return fy - jnp.atleast_1d(y), J, step


def _newton(system, y0, config, xtol, max_iter) -> FixedPoint:
    """Newton on F(y) = P(y) − y: the last iterate y with DP(y), the step record from y, iterations.

    The returned y is the last point at which P and DP were evaluated, so DP and the step
    record belong to it exactly (no extra map evaluation after the loop: less to compile).
    Stops when the step |Δy| ≤ xtol (1 + |y|), after ``max_iter`` iterations, or when |F|
    stops halving below 1e-8: the integrated map is smooth only down to the integrator's
    noise floor, where no further progress is possible.
    """

    def cond(c):
        return ~c["done"] & (c["k"] < max_iter)

    def body(c):
        y = c["y_next"]
        F, J, step = _map_residual_jacobian(system, y, config)
        dy = jnp.linalg.solve(J - jnp.eye(F.size), F).reshape(jnp.shape(y))
        ok = jnp.all(jnp.isfinite(dy))
        f = jnp.max(jnp.abs(F))
        small = jnp.max(jnp.abs(dy)) <= xtol * (1 + jnp.max(jnp.abs(y)))
        stagnant = (c["k"] >= 1) & (f > 0.5 * c["f"]) & (f < 1e-8)
        return {"y_next": jnp.where(ok, y - dy, y), "y": y, "J": J, "step": step, "k": c["k"] + 1,
                "done": small | stagnant | ~ok, "f": f}

    n = jnp.size(y0)
    # every entry batched wherever y0 is (vmapped Newton: one batching pass, numerics.carries)
    step0 = jax.tree_util.tree_map(lambda s: constant_like(y0, 0, s.shape, s.dtype),
                                   jax.eval_shape(lambda v: poincare_map(system, v, config)[1], y0))
    init = {"y_next": y0, "y": y0, "J": constant_like(y0, 0.0, (n, n), jnp.asarray(y0).dtype), "step": step0,
            "k": constant_like(y0, 0, (), jnp.int32), "done": constant_like(y0, False, (), bool),
            "f": constant_like(y0, jnp.inf, (), jnp.asarray(y0).dtype)}
    c = jax.lax.while_loop(cond, body, init)
    return FixedPoint(value=c["y"], record=c["step"], jacobian=c["J"], stats=c["k"])


class LimitCycle(eqx.Module):
    """A period-one gait and the quantities a user asks of it."""

    section_state: jax.Array
    """y* on θ = 0: θ̇* (reduced) or (φ*, θ̇*, φ̇*) (full)."""
    theta_dot: jax.Array
    """θ̇* at θ = 0 [rad/s]."""
    multipliers: jax.Array
    """Floquet multipliers: eigenvalues of DP(y*) (complex dtype)."""
    period: jax.Array
    """Step period [s] (section to section)."""
    step_length: jax.Array
    """Hip displacement per step along the ground, 2 l1 sin α [m]."""
    speed: jax.Array
    """Average hip speed along the ground [m/s] (0 where the step failed: its period is 0)."""
    energy_lost: jax.Array
    """Kinetic energy lost per impact [J]."""
    residual: jax.Array
    """max |P(y*) − y*| at the returned point (+inf where that is NaN: a non-finite point)."""
    iterations: jax.Array
    """Newton iterations used: evaluations of P and DP (the returned point is the last one)."""
    status: jax.Array
    """WALKING for a converged gait; the step's failure status, or NOT_CONVERGED when Newton's
    last point walks but is not a fixed point (``residual`` above ``residual_tol``)."""
    step: StepResult
    """The full record of one step on the cycle."""

    @property
    def converged(self):
        """A walking fixed point (``status == WALKING``)."""
        return self.status == Status.WALKING


def newton_config(config: SolverConfig) -> SolverConfig:
    """The map's settings inside Newton: ``config`` in forward mode (``SolverConfig.autodiff``:
    Newton's Jacobian and the IFT backward pass are JVPs, on either engine) with the θ engine's RK
    stages in a loop unless ``config.stage_loop`` chooses.

    Newton compiles the map and its forward-mode Jacobian once and runs them on one state a few
    times, so the compile is the cost: a cold ``rimless-jax cycle --json`` 5.97 / 5.83 s → 5.18 /
    4.61 s (alternating with the unrolled default; benchmarks/README.md, "Rerun 2026-12-21, third
    session"), the same cycle (tests/test_theta_engine.py::test_stage_loop_is_the_unrolled_step:
    both forms and the closed form to 1e-12). A Newton vmapped over many systems runs its batched
    map up to 3× slower this way (the constant-φ map); pass ``stage_loop=False`` there.

    Arguments:
        config: the caller's solver settings.

    Returns:
        ``config`` with ``autodiff="forward"``, and ``stage_loop=True`` where it was None.
    """
    config = config.forward_mode()
    return dataclasses.replace(config, stage_loop=True) if config.stage_loop is None else config


def _residual(y_next, y):
    """max |P(y) − y| (no tangent), +inf where it is NaN (a non-finite y: not a fixed point, no silent NaN)."""
    r = jax.lax.stop_gradient(jnp.max(jnp.abs(jnp.atleast_1d(y_next - y))))
    return jnp.where(jnp.isnan(r), jnp.inf, r)


def _speed(length, period):
    """length / period, 0 where the step failed (period 0): a finite field (double where: finite gradients)."""
    ok = period > 0
    return jnp.where(ok, length / jnp.where(ok, period, 1.0), 0.0)


def solve_limit_cycle(
    system,
    y_guess: jax.Array,
    config: SolverConfig = SolverConfig(),
    xtol: float = 1e-12,
    max_iter: int = 20,
    residual_tol: float = RESIDUAL_TOL,
) -> LimitCycle:
    """Newton's method for the fixed point of P from ``y_guess``: pure, jit/vmap/grad-able.

    Reverse-mode derivatives of the result use the implicit function theorem. No checks
    and no exceptions: inspect ``status`` (``find_limit_cycle`` does).

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem``.
        y_guess: a section state near the cycle (θ̇ for the reduced model, (φ, θ̇, φ̇) for the full).
        config: solver settings of the map (the θ engine's stages in a loop unless
            ``stage_loop`` is set: :func:`newton_config`).
        xtol: Newton stops when its step is below this.
        max_iter: most Newton iterations.
        residual_tol: a point with max |P(y) − y| above this is not a cycle.

    Returns:
        A :class:`LimitCycle`; ``status`` is the step's status, or NOT_CONVERGED for a walking
        point that is not a fixed point (no gait near the guess, or too few iterations).
    """
    y_guess = jnp.asarray(y_guess, jnp.float64)
    config = newton_config(config)
    reverse = config.reverse_mode()  # the IFT backward pass of a system with > FORWARD_MAX_TANGENTS scalars
    fp = fixed_point(lambda s, y: poincare_map(s, y, reverse),
                     lambda s, guess: _newton(s, guess[0], config, guess[1], max_iter), system, (y_guess, xtol),
                     forward=lambda s, y: poincare_map(s, y, config))
    y_star, J, iters, step = fp.value, fp.jacobian, fp.stats, fp.record
    y_next = system.to_section(step.x_end)
    mult = jnp.linalg.eigvals(jax.lax.stop_gradient(J))
    p = system.params
    length = 2 * p.l1 * jnp.sin(p.alpha)
    residual = _residual(y_next, y_star)
    return LimitCycle(
        section_state=y_star,
        theta_dot=system.from_section(y_star)[system.theta_dot_index],
        multipliers=mult,
        period=step.t_end,
        step_length=length,
        speed=_speed(length, step.t_end),
        energy_lost=step.energy_lost,
        residual=residual,
        iterations=iters,
        status=jnp.where((step.status == Status.WALKING) & ~(residual <= residual_tol),
                         Status.NOT_CONVERGED, step.status).astype(jnp.int32),
        step=step,
    )


def with_step_of(system, cycle: LimitCycle, config: SolverConfig, residual_tol: float = RESIDUAL_TOL) -> LimitCycle:
    """``cycle`` with its step record, period and speed from one step of ``config``'s engine at y*.

    For a reduced system whose policy is ``rate_free`` (``simulate.policies``) the θ engine's
    fixed point and multipliers are as accurate near stall as elsewhere, and only its step time
    is not: one time-engine step at y* then gives the period without a second Newton (whose
    Jacobian through the event solver costs several seconds to compile).

    Arguments:
        system: the system ``cycle`` belongs to.
        cycle: a :class:`LimitCycle` of ``system``.
        config: the solver of the new step (e.g. ``engine="time"``).
        residual_tol: as for :func:`solve_limit_cycle`, now on this engine's map.

    Returns:
        The cycle with ``step``, ``period``, ``speed``, ``energy_lost``, ``residual`` (max |P(y*) − y*|
        on this engine's map) and ``status`` from the new step; y*, θ̇* and the multipliers kept.
    """
    y_next, step = poincare_map(system, cycle.section_state, config)
    residual = _residual(y_next, cycle.section_state)
    status = jnp.where((step.status == Status.WALKING) & ~(residual <= residual_tol), Status.NOT_CONVERGED,
                       step.status).astype(jnp.int32)
    return eqx.tree_at(lambda c: (c.step, c.period, c.speed, c.energy_lost, c.residual, c.status), cycle,
                       (step, step.t_end, _speed(cycle.step_length, step.t_end), step.energy_lost, residual, status))


_solve_limit_cycle_jit = ExportedJit(solve_limit_cycle)  # eqx.filter_jit; kept on disk by the CLI
_with_step_of_jit = ExportedJit(with_step_of)
# one compile instead of dozens of eager per-op dispatches (each compiled on first use)
_exact_limit_cycle_jit = ExportedJit(exact_limit_cycle)


def find_limit_cycle(
    system,
    y_guess=None,
    *,
    config: SolverConfig = SolverConfig(),
    xtol: float = 1e-12,
    max_iter: int = 20,
) -> LimitCycle:
    """Find a limit cycle of ``system`` near ``y_guess``, raising when there is none (checked).

    For the reduced model at constant φ the closed-form map first tells whether a gait exists
    and supplies the guess (``y_guess`` may be None); Newton then converges on the integrated
    map. Near stall the θ engine's step time is less accurate, so such a cycle is polished with
    the time-domain engine: Newton again, or, for a reduced system with a ``rate_free`` policy
    (whose θ-engine fixed point is accurate there), one time-engine step at it
    (:func:`with_step_of`; Newton again if that step's residual exceeds the bound).

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem`` (any policy).
        y_guess: a section state near the cycle; required unless the system is reduced at
            constant φ.
        config, xtol, max_iter: as for :func:`solve_limit_cycle`.

    Returns:
        The converged :class:`LimitCycle` (``status`` WALKING).

    Raises:
        RimlessError: no gait at this constant φ (with the walking boundary in the message), no
            guess, or Newton did not converge to a walking fixed point.
    """
    if isinstance(system, ReducedSystem) and isinstance(system.policy, ConstantTorso):
        exact = _exact_limit_cycle_jit(jnp.asarray(system.policy.phi, jnp.float64), system.params)
        if not float(exact.margin) > 0:
            raise RimlessError(_no_gait_message(float(system.policy.phi), system.params))
        if y_guess is None:
            y_guess = exact.theta_dot
    if y_guess is None:
        raise RimlessError("y_guess (a section state near the gait) is required for this system")
    cyc = _solve_limit_cycle_jit(system, jnp.asarray(y_guess, jnp.float64), config, xtol, max_iter)
    if config.engine_for(system) == "theta" and bool(cyc.step.near_stall) and int(cyc.status) == Status.WALKING:
        # Close to stalling the θ engine's step time is less accurate (simulate.theta): polish
        # the cycle with the time-domain event engine (compiled only when this happens).
        time_config = dataclasses.replace(config, engine="time")
        polished = None
        if isinstance(system, ReducedSystem) and getattr(system.policy, "rate_free", False):
            polished = _with_step_of_jit(system, cyc, time_config)
        # the time engine's own map error can exceed the residual bound right at stall (or with
        # loose tolerances): then Newton on that map, as for any other law
        ok = polished is not None and int(polished.status) == Status.WALKING
        cyc = polished if ok else _solve_limit_cycle_jit(system, cyc.section_state, time_config, xtol, max_iter)
    if int(cyc.status) != Status.WALKING:
        raise RimlessError(
            f"Newton did not find a gait: residual {float(cyc.residual):.3e} after "
            f"{int(cyc.iterations)} iterations, status '{status_name(cyc.status)}'; "
            "try another initial guess (y_guess) or a larger max_iter"
        )
    return cyc


def find_gait(
    phi: float,
    params: WheelParams = WheelParams(),
    *,
    allow_outside: bool = False,
    config: SolverConfig = SolverConfig(),
    xtol: float = 1e-12,
    max_iter: int = 20,
) -> LimitCycle:
    """The reduced-model gait at constant torso angle ``phi`` [rad] (checked).

    ``find_limit_cycle(reduced_system(phi, params))`` after checking that φ lies in the papers'
    range γ < φ < π/2 + γ (``allow_outside=True`` skips that check).

    Raises:
        RimlessError: φ outside the range, no gait at φ, or Newton did not converge.
    """
    check_torso_angle(phi, params, allow_outside=allow_outside)
    return find_limit_cycle(reduced_system(jnp.asarray(phi, jnp.float64), params), config=config, xtol=xtol,
                            max_iter=max_iter)


def _no_gait_message(phi: float, params: WheelParams) -> str:
    msg = (
        f"no walking gait at torso angle phi = {phi:.6f} rad ({math.degrees(phi):.3f} deg) on slope "
        f"{float(params.slope):.6f} rad: the wheel stalls before it passes over the stance foot"
    )
    try:
        pm = find_walking_boundary(params)
        msg += f"; gaits exist for phi >= phi_min = {pm:.6f} rad ({math.degrees(pm):.3f} deg)"
    except RimlessError as e:
        msg += f"; {e}"
    return msg


_walking_boundary_jit = ExportedJit(walking_boundary)


def find_walking_boundary(params: WheelParams = WheelParams()) -> float:
    """φ_min(γ) [rad]: the smallest torso angle in (γ, π/2 + γ) at which a reduced gait exists (checked).

    The jitted-once, checked front of :func:`rimless_jax.poincare.exact.walking_boundary`
    (bisection on the closed-form stall margin, to round-off). If a gait exists at every φ in
    the range (steep downhill slopes, where the passive wheel walks), the lower end γ is
    returned.

    Raises:
        RimlessError: no torso angle in the range gives a gait.
    """
    phi_min, no_gait = _walking_boundary_jit(params)
    if bool(no_gait):
        raise RimlessError(
            f"no torso angle in (slope, pi/2 + slope) gives a gait on slope {float(params.slope):.6f} rad "
            "with these parameters: try a smaller uphill slope, a longer/heavier torso (l2, m2)"
        )
    return float(phi_min)
