"""True per-step energetics of a constant-torso-angle gait (reduced model, eq. 2 and 4).

Holding φ takes the holding torque u of eq. (1)'s second row, of power −u θ̇. Along the first
integral π² = (m̃θ̇)² = π0² − 2 (W(θ) − W(θ0)) the swing work W_sw = ∫_{−α}^{α} u dθ and its
positive part W_sw⁺ are Gauss–Legendre quadratures in θ (panels split at the sign changes of
u). The impact (eq. 4) takes the impulsive torque U = −m2 l1 l2 (cos(α − φ) θ̇⁺ − cos(α + φ) θ̇⁻), whose
work by Kelvin's midpoint rule is W_imp = −U (θ̇⁻ + θ̇⁺)/2 (a convention). The cost of
transport is (W_sw⁺ + max(W_imp, 0)) / (m_t g d), d = 2 l1 sin α; the energy balance
W_sw + W_grav = ΔK over a cycle is tested.

Derivation: docs/derivations.md#energetics
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from rimless_jax.model.dynamics import holding_torque, reduced_mass
from rimless_jax.model.dynamics import reduced_first_integral_potential as W
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Scalar
from rimless_jax.numerics import FixedPoint, bisect, fixed_point, gauss_legendre, safe_sqrt
from rimless_jax.poincare.exact import HALF_STEP_NODES, exact_limit_cycle, exact_poincare_map

_PANEL_NODES = 24
_PANELS = 8
_BISECT = 54


class StepEnergetics(eqx.Module):
    """Energetics of one step from the section θ = 0 (on a cycle: per step of the gait)."""

    theta_dot: jax.Array
    """θ̇ at the section θ = 0 at the step's start [rad/s]."""
    theta_dot_end: jax.Array
    """θ̇ at the next section [rad/s] (= theta_dot on a cycle)."""
    period: jax.Array
    """Step duration [s]."""
    step_length: jax.Array
    """Hip travel per step along the ground, d = 2 l1 sin α [m]."""
    speed: jax.Array
    """Average hip speed along the ground, d/period [m/s]."""
    energy_lost: jax.Array
    """Kinetic energy lost at impact, K⁻ − K⁺ [J]."""
    impulse: jax.Array
    """Impulsive motor torque U that holds φ̇ = 0 through impact [N m s]."""
    motor_work_impact: jax.Array
    """Work of U, Kelvin's midpoint rule −U(θ̇⁻ + θ̇⁺)/2 [J]."""
    ground_dissipation: jax.Array
    """Energy absorbed by the foot collision, energy_lost + motor_work_impact [J]."""
    motor_work_swing: jax.Array
    """Net motor work over the swing ∫ −uθ̇ dt [J]."""
    motor_positive_work_swing: jax.Array
    """Positive motor work over the swing ∫ max(−uθ̇, 0) dt [J]."""
    motor_positive_work: jax.Array
    """Positive motor work per step, swing + max(impact, 0) [J]."""
    gravity_work: jax.Array
    """Work of gravity per step, m_t g d sin γ [J]."""
    cost_of_transport: jax.Array
    """motor_positive_work / (m_t g d) (dimensionless). Conventions: W_imp by Kelvin's midpoint
    split (proportional-impulse assumption); max(W_imp, 0) kinks CoT where W_imp changes sign."""
    balance_residual: jax.Array
    """W_sw + W_grav − ΔK − (K_end − K_start): zero up to round-off [J]."""
    status: jax.Array
    """Status of the step (WALKING = 0) from the closed-form map."""


def _theta_dot_along(th, pi2_0, th0, phi, p):
    """θ̇(θ) < 0 on a half-step from the first integral (π² clipped at 0 at a stall)."""
    pi2 = pi2_0 - 2 * (W(th, phi, p) - W(th0, phi, p))
    return -safe_sqrt(pi2) / reduced_mass(th, phi, p)


def _torque(th, pi2_0, th0, phi, p):
    x = jnp.stack([th, _theta_dot_along(th, pi2_0, th0, phi, p)])
    return holding_torque(x, phi, p)


def _positive_part_integral(f, f_nograd, lo, hi):
    """∫_lo^hi max(f, 0) dθ, splitting panels at the sign change of f (docs/derivations.md#energetics).

    ``f_nograd`` is f with its closed-over parameters behind ``stop_gradient``: the zero is
    located on it, so no tangent ever enters the bisection loop (cheap to compile).
    """
    edges = jnp.linspace(0.0, 1.0, _PANELS + 1)
    a_s, b_s = lo + (hi - lo) * edges[:-1], lo + (hi - lo) * edges[1:]

    def panel(a, b):
        a, b = jax.lax.stop_gradient(a), jax.lax.stop_gradient(b)
        fa, fb = f_nograd(a), f_nograd(b)
        l, r = bisect(lambda t: jnp.sign(f_nograd(t)) != jnp.sign(fa), a, b, steps=_BISECT)
        root = 0.5 * (l + r)
        change = fa * fb < 0
        # integrate over the sub-interval where f > 0 (whole panel if no sign change)
        lo_ = jnp.where(change & (fa < 0), root, a)
        hi_ = jnp.where(change & (fa > 0), root, b)
        val = gauss_legendre(lambda t: jnp.maximum(f(t), 0.0), lo_, hi_, _PANEL_NODES)
        return jnp.where(change | ((fa > 0) | (fb > 0)), val, 0.0)

    return jnp.sum(jax.vmap(panel)(a_s, b_s))


@jax.jit
def step_energetics(theta_dot: Scalar, phi: Scalar, params: WheelParams) -> StepEnergetics:
    """Energetics of one constant-φ step from θ̇ = ``theta_dot`` < 0 at θ = 0 (closed form + GL).

    The reduced model (eq. 2) with the holding torque of eq. (1)'s second row, and the reduced
    impact (eq. 4) with its impulsive torque (docs/derivations.md#energetics). Differentiable
    in ``theta_dot``, ``phi`` and every parameter; pass θ̇* of a limit cycle
    (``exact_limit_cycle`` or ``solve_limit_cycle``, whose IFT gradients then flow through)
    for per-step-of-the-gait numbers.

    Arguments:
        theta_dot: θ̇ at the section θ = 0 [rad/s] (negative: walking).
        phi: the torso angle held over the step [rad].
        params: the wheel.

    Returns:
        The :class:`StepEnergetics` of the step (works [J], period [s], speed [m/s], cost of
        transport); a step that stalls has ``status`` STALL.
    """
    p = params
    a = p.alpha
    step = exact_poincare_map(theta_dot, phi, p)
    pi2_0 = (reduced_mass(0.0, phi, p) * theta_dot) ** 2
    thm, thp = step.theta_dot_pre, step.theta_dot_post
    pi2_p = (reduced_mass(a, phi, p) * thp) ** 2
    u_pre = lambda th: _torque(th, pi2_0, 0.0, phi, p)
    u_post = lambda th: _torque(th, pi2_p, a, phi, p)
    w_sw = gauss_legendre(u_pre, -a, 0.0, HALF_STEP_NODES) + gauss_legendre(u_post, 0.0, a, HALF_STEP_NODES)
    period = step.period
    sg = jax.lax.stop_gradient
    u_pre_ng = lambda th: _torque(th, sg(pi2_0), 0.0, sg(phi), jax.tree_util.tree_map(sg, p))
    u_post_ng = lambda th: _torque(th, sg(pi2_p), a, sg(phi), jax.tree_util.tree_map(sg, p))
    w_sw_pos = _positive_part_integral(u_pre, u_pre_ng, -a, 0.0) + _positive_part_integral(u_post, u_post_ng, 0.0, a)

    M11 = p.I1 + p.m_total * p.l1**2  # K = ½ M11 θ̇² with the torso locked (φ̇ = 0)
    e_lost = 0.5 * M11 * (thm**2 - thp**2)
    b = p.m2 * p.l1 * p.l2
    U = -b * (jnp.cos(a - phi) * thp - jnp.cos(a + phi) * thm)
    w_imp = -U * (thm + thp) / 2
    d = 2 * p.l1 * jnp.sin(a)
    w_grav = p.m_total * p.g * d * jnp.sin(p.slope)
    w_pos = w_sw_pos + jnp.maximum(w_imp, 0.0)
    dK = 0.5 * M11 * (step.theta_dot_next**2 - theta_dot**2)
    return StepEnergetics(
        theta_dot=jnp.asarray(theta_dot),
        theta_dot_end=step.theta_dot_next,
        period=period,
        step_length=d,
        speed=d / period,
        energy_lost=e_lost,
        impulse=U,
        motor_work_impact=w_imp,
        ground_dissipation=e_lost + w_imp,
        motor_work_swing=w_sw,
        motor_positive_work_swing=w_sw_pos,
        motor_positive_work=w_pos,
        gravity_work=w_grav,
        cost_of_transport=w_pos / (p.m_total * p.g * d),
        balance_residual=w_sw + w_grav - e_lost - dK,
        status=step.status,
    )


@jax.jit
def cycle_energetics(phi: Scalar, params: WheelParams) -> StepEnergetics:
    """Per-step energetics on the constant-φ limit cycle, all in closed form.

    θ̇* comes from ``exact_limit_cycle`` (the fixed point solved analytically), so
    ``jax.grad`` of any field is the exact derivative of the limit-cycle quantity — an
    independent path to the IFT gradient of ``solve_limit_cycle``.

    Arguments:
        phi: the constant torso angle φ [rad].
        params: the wheel.

    Returns:
        :func:`step_energetics` at θ̇*(φ); where no gait exists θ̇* is 0 and ``status`` is STALL.
    """
    return step_energetics(exact_limit_cycle(phi, params).theta_dot, phi, params)


def cycle_speed(phi: Scalar, params: WheelParams) -> Scalar:
    """Average hip speed of the constant-φ cycle (closed form; lean: no energetics).

    Arguments:
        phi: the constant torso angle φ [rad].
        params: the wheel.

    Returns:
        d/T [m/s], d = 2 l1 sin α the step length and T the cycle's period.
    """
    p = params
    T = exact_poincare_map(exact_limit_cycle(phi, p).theta_dot, phi, p).period
    return 2 * p.l1 * jnp.sin(p.alpha) / T


def exact_cycle_ift(phi: Scalar, params: WheelParams) -> Scalar:
    """θ̇* by the implicit function theorem on the closed-form map (for cross-checks).

    Arguments:
        phi: the constant torso angle φ [rad].
        params: the wheel.

    Returns:
        θ̇* at θ = 0 [rad/s] with the derivative dθ̇*/dz = ∂P/∂z / (1 − ∂P/∂θ̇) at the fixed
        point, z = (φ, params) (``numerics.fixed_point``): the IFT applied to the exact
        Poincaré map instead of the integrated one.
    """
    return fixed_point(_exact_map, _exact_fixed_point, (phi, params), None).value


def _exact_map(z, theta_dot):
    return exact_poincare_map(theta_dot, z[0], z[1]).theta_dot_next, None


def _exact_fixed_point(z, _):
    y = exact_limit_cycle(z[0], z[1]).theta_dot
    return FixedPoint(value=y, record=None, jacobian=jax.jacfwd(lambda v: _exact_map(z, v)[0])(y))


QUANTITIES = ("theta_dot", "period", "speed", "cost_of_transport")
"""Limit-cycle quantities that ``cycle_quantities`` returns, in order."""
CycleQuantities = Float[Array, "4"]
"""[θ̇* [rad/s], period [s], speed [m/s], cost of transport], in ``QUANTITIES`` order."""


def cycle_quantities(phi: Scalar, params: WheelParams) -> CycleQuantities:
    """The ``QUANTITIES`` of the constant-φ cycle, in closed form.

    The exact fixed point (``exact_limit_cycle``), so gradients are exact; see
    :func:`integrated_cycle_quantities` for the same numbers on the integrated map.

    Arguments:
        phi: the constant torso angle φ [rad].
        params: the wheel.

    Returns:
        [θ̇* [rad/s], period [s], speed [m/s], cost of transport].
    """
    e = cycle_energetics(phi, params)
    return jnp.stack([e.theta_dot, e.period, e.speed, e.cost_of_transport])


def integrated_cycle_quantities(phi: Scalar, params: WheelParams) -> CycleQuantities:
    """:func:`cycle_quantities` from Newton on the integrated Poincaré map (``solve_limit_cycle``,
    guess from the closed form): reverse-mode gradients by its implicit-function-theorem VJP at
    the fixed point, never through the Newton iterations. Agrees with the closed form to ~1e-8.

    Arguments:
        phi: the constant torso angle φ [rad].
        params: the wheel.

    Returns:
        [θ̇* [rad/s], period [s], speed [m/s], cost of transport].
    """
    from rimless_jax.poincare.cycles import solve_limit_cycle
    from rimless_jax.simulate.systems import reduced_system

    guess = jax.lax.stop_gradient(exact_limit_cycle(phi, params).theta_dot)
    cyc = solve_limit_cycle(reduced_system(phi, params), guess)
    e = step_energetics(cyc.theta_dot, phi, params)
    return jnp.stack([cyc.theta_dot, cyc.period, cyc.speed, e.cost_of_transport])


@eqx.filter_jit
def _grad_weighted(phi, params, w, quantities):
    return jax.grad(lambda ph, pa: w @ quantities(ph, pa), argnums=(0, 1))(phi, params)


def cycle_gradient(phi: Scalar, params: WheelParams, quantity: str,
                   quantities=cycle_quantities) -> tuple[Scalar, WheelParams]:
    """d(quantity)/dφ and d(quantity)/d(params) on the constant-φ cycle.

    One jit per ``quantities`` serves every quantity and parameter value (the quantity is
    picked by a weight vector).

    Arguments:
        phi: torso angle [rad].
        params: the wheel.
        quantity: one of ``QUANTITIES``.
        quantities: the function giving them, :func:`cycle_quantities` (closed form, default) or
            :func:`integrated_cycle_quantities`.

    Returns:
        (d/dφ [unit of the quantity per rad], a ``WheelParams`` of the partials with respect to
        each parameter).

    Raises:
        RimlessError: ``quantity`` is not one of ``QUANTITIES``.
    """
    if quantity not in QUANTITIES:
        from rimless_jax.errors import RimlessError

        raise RimlessError(f"quantity must be one of {', '.join(QUANTITIES)}, got {quantity!r}")

    w = jnp.zeros(len(QUANTITIES)).at[QUANTITIES.index(quantity)].set(1.0)
    return _grad_weighted(jnp.asarray(phi, jnp.float64), params, w, quantities)
