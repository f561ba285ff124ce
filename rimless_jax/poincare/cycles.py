"""Limit cycles by Newton's method on the autodiff Jacobian, and the (checked) walking boundary.

A period-one gait is a fixed point y* = P(y*) of the Poincaré map. Newton iterates

    y ← y − (DP(y) − I)⁻¹ (P(y) − y),     DP by forward-mode autodiff (``jax.jacfwd``; reverse
                                           mode for the time-domain engine),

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

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.numerics import FixedPoint, fixed_point
from rimless_jax.poincare.exact import exact_limit_cycle, walking_boundary_traced
from rimless_jax.poincare.maps import poincare_map
from rimless_jax.simulate.policies import ConstantTorso
from rimless_jax.simulate.rollout import StepResult
from rimless_jax.simulate.status import Status, status_name
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import ReducedSystem, reduced_system


def _map_residual_jacobian(system, y, config):
    """F(y) = P(y) − y, DP(y) and the step record at y, from one forward pass.

    θ engine: the pass carries n tangents (JVPs, i.e. ``jacfwd``). Time engine, or the θ engine
    with ``fallback`` (its ``lax.cond`` holds a diffrax solve, whose adjoint is reverse-only):
    one forward pass and n VJPs.
    """
    def f(v):
        y1, step = poincare_map(system, v, config)
        return jnp.atleast_1d(y1), step

    if config.engine_for(system) == "theta" and not config.fallback:
        n = jnp.size(y)
        basis = jnp.eye(n, dtype=jnp.asarray(y).dtype).reshape((n,) + jnp.shape(y))
        if n == 1:  # one tangent: no vmap over the basis (less to trace and compile)
            fy, col, step = jax.jvp(f, (y,), (basis[0],), has_aux=True)
            J = col.reshape(1, 1)
        else:
            fy, cols, step = jax.vmap(lambda t: jax.jvp(f, (y,), (t,), has_aux=True),
                                      out_axes=(None, 0, None))(basis)
            J = cols.reshape(n, fy.size).T
    else:
        fy, vjp, step = jax.vjp(f, y, has_aux=True)
        J = jax.vmap(vjp)(jnp.eye(fy.size))[0].reshape(fy.size, fy.size)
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
    step0 = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype),
                                   jax.eval_shape(lambda v: poincare_map(system, v, config)[1], y0))
    init = {"y_next": y0, "y": y0, "J": jnp.zeros((n, n)), "step": step0, "k": jnp.zeros((), jnp.int32),
            "done": jnp.asarray(False), "f": jnp.asarray(jnp.inf)}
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
    """Average hip speed along the ground [m/s]."""
    energy_lost: jax.Array
    """Kinetic energy lost per impact [J]."""
    residual: jax.Array
    """max |P(y*) − y*| at the returned point."""
    iterations: jax.Array
    """Newton iterations used: evaluations of P and DP (the returned point is the last one)."""
    status: jax.Array
    """Status of the step from y* (WALKING unless the cycle is not a gait)."""
    step: StepResult
    """The full record of one step on the cycle."""

    @property
    def converged(self):
        return (self.status == Status.WALKING) & jnp.isfinite(self.residual)


def solve_limit_cycle(
    system,
    y_guess: jax.Array,
    config: SolverConfig = SolverConfig(),
    xtol: float = 1e-12,
    max_iter: int = 20,
) -> LimitCycle:
    """Newton's method for the fixed point of P from ``y_guess``: pure, jit/vmap/grad-able.

    Reverse-mode derivatives of the result use the implicit function theorem. No checks
    and no exceptions: inspect ``residual`` and ``status`` (``find_limit_cycle`` does).
    """
    y_guess = jnp.asarray(y_guess, jnp.float64)
    fp = fixed_point(lambda s, y: poincare_map(s, y, config),
                     lambda s, guess: _newton(s, guess[0], config, guess[1], max_iter), system, (y_guess, xtol))
    y_star, J, iters, step = fp.value, fp.jacobian, fp.stats, fp.record
    y_next = system.to_section(step.x_end)
    mult = jnp.linalg.eigvals(jax.lax.stop_gradient(J))
    p = system.params
    length = 2 * p.l1 * jnp.sin(p.alpha)
    return LimitCycle(
        section_state=y_star,
        theta_dot=system.from_section(y_star)[system.theta_dot_index],
        multipliers=mult,
        period=step.t_end,
        step_length=length,
        speed=length / step.t_end,
        energy_lost=step.energy_lost,
        residual=jnp.max(jnp.abs(jnp.atleast_1d(y_next - y_star))),
        iterations=iters,
        status=step.status,
        step=step,
    )


_solve_limit_cycle_jit = eqx.filter_jit(solve_limit_cycle)
# one compile instead of dozens of eager per-op dispatches (each compiled on first use)
_exact_limit_cycle_jit = eqx.filter_jit(exact_limit_cycle)


def find_limit_cycle(
    phi=None,
    params: WheelParams = WheelParams(),
    *,
    system=None,
    y_guess=None,
    config: SolverConfig = SolverConfig(),
    xtol: float = 1e-12,
    max_iter: int = 20,
    allow_outside: bool = False,
) -> LimitCycle:
    """Find a gait, checking the request and raising :class:`RimlessError` when there is none.

    Either give ``phi`` (and optionally ``params``) for the reduced model at constant torso
    angle, or a ready ``system`` (reduced or full, any policy) with ``y_guess``. For the
    constant-φ reduced model the closed-form map tells whether a gait exists and supplies
    the initial guess; Newton then converges on the integrated map.
    """
    if system is None:
        if phi is None:
            raise RimlessError("give either phi (torso angle, rad) or system=")
        check_torso_angle(phi, params, allow_outside=allow_outside)
        system = reduced_system(jnp.asarray(phi, jnp.float64), params)
    if isinstance(system, ReducedSystem) and isinstance(system.policy, ConstantTorso):
        exact = _exact_limit_cycle_jit(jnp.asarray(system.policy.phi, jnp.float64), system.params)
        if not float(exact.margin) > 0:
            raise RimlessError(_no_gait_message(float(system.policy.phi), system.params))
        if y_guess is None:
            y_guess = exact.theta_dot
    if y_guess is None:
        raise RimlessError("y_guess (a section state near the gait) is required for this system")
    # Python floats would be static under filter_jit (a recompile per value): make them arrays.
    system = eqx.tree_at(lambda s: s.params, system, system.params)
    cyc = _solve_limit_cycle_jit(system, jnp.asarray(y_guess, jnp.float64), config, xtol, max_iter)
    if config.engine_for(system) == "theta" and bool(cyc.step.near_stall) and int(cyc.status) == Status.WALKING:
        # Close to stalling the θ engine's step time is less accurate (simulate.theta): polish
        # the cycle with the time-domain event engine (compiled only when this happens).
        time_config = dataclasses.replace(config, engine="time")
        cyc = _solve_limit_cycle_jit(system, cyc.section_state, time_config, xtol, max_iter)
    if int(cyc.status) != Status.WALKING or not float(cyc.residual) <= 1e-9:
        raise RimlessError(
            f"Newton did not find a gait: residual {float(cyc.residual):.3e} after "
            f"{int(cyc.iterations)} iterations, step status '{status_name(cyc.status)}'; "
            "try another initial guess (y_guess) or a larger max_iter"
        )
    return cyc


def _no_gait_message(phi: float, params: WheelParams) -> str:
    msg = (
        f"no walking gait at torso angle phi = {phi:.6f} rad ({math.degrees(phi):.3f} deg) on slope "
        f"{float(params.slope):.6f} rad: the wheel stalls before it passes over the stance foot"
    )
    try:
        pm = walking_boundary(params)
        msg += f"; gaits exist for phi >= phi_min = {pm:.6f} rad ({math.degrees(pm):.3f} deg)"
    except RimlessError as e:
        msg += f"; {e}"
    return msg


_walking_boundary_jit = eqx.filter_jit(walking_boundary_traced)


def walking_boundary(params: WheelParams = WheelParams(), *, tol: float = 1e-13) -> float:
    """φ_min(γ): the smallest torso angle in (γ, π/2 + γ) at which a reduced gait exists.

    The checked, jitted-once wrapper of ``poincare.exact.walking_boundary_traced`` (bisection
    on the closed-form stall margin, to round-off; ``tol`` is accepted for compatibility and
    is always met). If a gait exists at every φ in the range (steep downhill slopes, where
    the passive wheel walks), the lower end γ is returned; if at none, raises
    :class:`RimlessError`.
    """
    phi_min, no_gait = _walking_boundary_jit(params)
    if bool(no_gait):
        raise RimlessError(
            f"no torso angle in (slope, pi/2 + slope) gives a gait on slope {float(params.slope):.6f} rad "
            "with these parameters: try a smaller uphill slope, a longer/heavier torso (l2, m2)"
        )
    return float(phi_min)
