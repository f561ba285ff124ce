"""Closed-form Poincaré map of the reduced model at constant torso angle.

With π = m̃(θ) θ̇ the reduced swing (eq. 2) has the first integral
E_r = ½ π² + W(θ), W' = m̃ g̃ (``model.reduced_first_integral_potential``). From the section
θ = 0 with θ̇0 < 0 (π0 = m̃(0) θ̇0):

    π⁻² = π0² + 2 (W(0) − W(−α))                 (flow to heel-strike)
    θ̇⁺ = ξ_r(φ) θ̇⁻,  π⁺ = m̃(α) θ̇⁺             (impact, eq. 4)
    π1² = π⁺² − 2 (W(0) − W(α))                  (flow back to the section)

so π1² = r² (π0² + ΔW⁻) − ΔW⁺ with r = ξ_r m̃(α)/m̃(−α): the map is affine in π², its
fixed point is π*² = (r² ΔW⁻ − ΔW⁺)/(1 − r²) and its Floquet multiplier is exactly r².
The swing completes iff π² stays positive on the way; W peaks at the apex θ_a, where the
centre of mass is above the foot: sin(θ_a − γ) = m2 l2 sin(φ − γ)/(m_t l1).

The step period needs ∫ m̃/|π| dθ per half-step (``swing_time``): Gauss–Legendre after the
substitution θ = θ_c + δ sinh t around the apex θ_c, which keeps it accurate at the stall
boundary, where the integrand is nearly singular. The walking boundary φ_min (smallest φ
with a gait) is a bisection on the stall margin (``walking_boundary``). This module is
the reference that the numerical integrator is tested against.

Across a terrain kink (``exact_terrain_step``, slope γ_k before heel-strike and γ_{k+1} after it)
the post-impact half starts from θ⁺ = α + γ_{k+1} − γ_k with the new slope's W; the map is
still a pair of first integrals.

Square roots of π² are ``numerics.safe_sqrt``: where there is no gait (π² ≤ 0) values are 0
and gradients are 0, never NaN.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.model.dynamics import reduced_first_integral_potential as W
from rimless_jax.model.dynamics import reduced_mass
from rimless_jax.model.impact import xi_reduced
from rimless_jax.model.params import WheelParams
from rimless_jax.numerics import bisection_root, gauss_legendre, safe_sqrt
from rimless_jax.status import Status

HALF_STEP_NODES = 96
"""Gauss–Legendre nodes per half-step of the closed-form quadratures: the step time here
(``swing_time``), the motor work in ``gait.energetics``."""

_DELTA_FLOOR = 1e-30  # π²(θ_c) floor in the sinh scale δ: keeps δ, 1/δ and their gradients finite


def apex_angle(phi, p: WheelParams):
    """θ_a: the wheel angle at which g̃ = 0 (potential maximum of the locked robot)."""
    s = p.m2 * p.l2 * jnp.sin(phi - p.slope) / (p.m_total * p.l1)
    # arcsin as atan2(s, √(1 − s²)) (equal on [−1, 1]): jax.experimental.jet has a rule for atan2
    # and none for asin, so Taylor-mode series of the closed-form map go through (analysis.taylor)
    s = jnp.clip(s, -1.0, 1.0)
    return p.slope + jnp.arctan2(s, jnp.sqrt((1.0 - s) * (1.0 + s)))  # (1 − s)(1 + s): accurate near |s| = 1


def max_potential(lo, hi, phi, p: WheelParams):
    """max of W(θ) over θ ∈ [lo, hi]: W is unimodal with its peak at the apex ``apex_angle``.

    A half-swing from θ0 with π0² completes iff π0² − 2 (max W − W(θ0)) > 0 on its interval.
    """
    th = jnp.clip(apex_angle(phi, p), lo, hi)
    return jnp.maximum(jnp.maximum(W(lo, phi, p), W(hi, phi, p)), W(th, phi, p))


def swing_time(pi2_0, th0, lo, hi, phi, p: WheelParams):
    """∫_lo^hi m̃/|π| dθ along π²(θ) = π0² − 2 (W(θ) − W(θ0)) (the half-step's duration).

    Uses θ = θ_c + δ sinh t around the apex θ_c (clipped to [lo, hi]), where W peaks and π²
    is smallest: π² ≈ π²(θ_c) + κ (θ − θ_c)² with κ = +½ (π²)''(θ_c) = −W''(θ_c) > 0. Near
    the stall boundary π²(θ_c) → 0 and m̃/|π| has a near-log singularity that plain
    Gauss–Legendre resolves badly (6 % error in the period at φ_min + 1e-6). With
    δ = √(π²(θ_c)/κ), π² ≈ π²(θ_c) cosh² t, so dθ/|π| ≈ dt/√κ is smooth and GL in t is
    accurate again; far from the boundary δ is large and the map is nearly linear. Where
    π² ≤ 0 (no gait) the integrand is set to 0: the value is then meaningless but finite,
    with finite gradients.
    """
    pi2 = lambda th: pi2_0 - 2 * (W(th, phi, p) - W(th0, phi, p))
    th_c = jnp.clip(apex_angle(phi, p), lo, hi)
    pi2_c = pi2(th_c)
    kappa = jnp.maximum(-jax.grad(jax.grad(lambda t: W(t, phi, p)))(th_c), 1e-12 * (1 + jnp.abs(pi2_c)))
    delta = jnp.sqrt(jnp.where(pi2_c > _DELTA_FLOOR, pi2_c, _DELTA_FLOOR) / kappa)
    ta, tb = jnp.arcsinh((lo - th_c) / delta), jnp.arcsinh((hi - th_c) / delta)

    def integrand(t):  # m̃/|π| dθ/dt
        th = th_c + delta * jnp.sinh(t)
        q = pi2(th)
        pos = q > 0
        return jnp.where(pos, reduced_mass(th, phi, p) * delta * jnp.cosh(t) / jnp.sqrt(jnp.where(pos, q, 1.0)), 0.0)

    return gauss_legendre(integrand, ta, tb, HALF_STEP_NODES)


class ExactStep(eqx.Module):
    theta_dot_next: jax.Array
    theta_dot_pre: jax.Array
    theta_dot_post: jax.Array
    period: jax.Array
    status: jax.Array


def _to_next_section(pi0_2, w0, theta0, phi, p: WheelParams, q: WheelParams | None = None, d=0.0):
    """Forward from θ0 (π0², W(θ0) = w0) to heel-strike at −α, impact (eq. 4), on to θ = 0.

    The post-impact half runs on the plant ``q`` (default ``p``) from θ⁺ = α + d: a terrain kink
    (``exact_terrain_step``) rotates the frame by d = γ_{k+1} − γ_k and changes the slope.

    Returns (θ̇⁻, θ̇⁺, π⁺², θ̇1, reach margin, complete margin): each half completes iff π² stays
    > 0 on it, i.e. iff its margin (the least π² on it, from the peak of W) is > 0; the
    velocities are those of the first integral with π² clipped at 0 (``safe_sqrt``) where a
    half stalls.
    """
    a = p.alpha
    q = p if q is None else q
    reach = pi0_2 - 2 * (max_potential(-a, theta0, phi, p) - w0)
    pim_2 = pi0_2 - 2 * (W(-a, phi, p) - w0)
    thd_pre = -safe_sqrt(pim_2) / reduced_mass(-a, phi, p)
    thd_post = xi_reduced(phi, p) * thd_pre
    th_post = a + d
    pip_2 = (reduced_mass(th_post, phi, q) * thd_post) ** 2
    Wa = W(th_post, phi, q)
    complete = pip_2 - 2 * (max_potential(0.0, th_post, phi, q) - Wa)
    pi1_2 = pip_2 - 2 * (W(0.0, phi, q) - Wa)
    thd1 = -safe_sqrt(pi1_2) / reduced_mass(0.0, phi, q)
    return thd_pre, thd_post, pip_2, thd1, reach, complete


def exact_poincare_map(theta_dot, phi, p: WheelParams) -> ExactStep:
    """The reduced Poincaré map θ̇0 ↦ θ̇1 at θ = 0 for constant φ, in closed form."""
    a = p.alpha
    pi0_2 = (reduced_mass(0.0, phi, p) * theta_dot) ** 2
    thd_pre, thd_post, pip_2, thd1, reach, complete = _to_next_section(pi0_2, W(0.0, phi, p), 0.0, phi, p)
    t_pre = swing_time(pi0_2, 0.0, -a, 0.0, phi, p)
    t_post = swing_time(pip_2, a, 0.0, a, phi, p)
    status = jnp.where((theta_dot < 0) & (reach > 0) & (complete > 0), Status.WALKING, Status.STALL).astype(jnp.int32)
    return ExactStep(thd1, thd_pre, thd_post, t_pre + t_post, status)


class StepMargins(eqx.Module):
    """The closed-form step from (θ0, θ̇0) at constant φ with the margins that decide its status.

    Each margin is a difference of π² = (m̃ θ̇)² values (the units of 2 W); the step walks iff
    ``back > 0``, ``reach > 0`` and ``complete > 0`` (a zero margin is the boundary itself).
    """

    theta_dot_next: jax.Array
    """θ̇ at the next θ = 0 crossing [rad/s] (``safe_sqrt`` values where a half stalls)."""
    back: jax.Array
    """θ̇0 > 0: 2 (max W on [θ0, α] − W(θ0)) − π0² (> 0: the roll-back turns before +α);
    +inf for θ̇0 ≤ 0 (no roll-back)."""
    reach: jax.Array
    """π0² − 2 (max W on [−α, θ0] − W(θ0)) (> 0: the forward swing clears the apex to heel-strike)."""
    complete: jax.Array
    """π⁺² − 2 (max W on [0, α] − W(α)) (> 0: the post-impact swing reaches θ = 0)."""
    status: jax.Array
    """BACKWARD (back < 0), else WALKING (reach > 0 and complete > 0) or STALL."""


def exact_step_margins(theta, theta_dot, phi, p: WheelParams) -> StepMargins:
    """Closed-form step from any (θ0, θ̇0), θ0 ∈ [−α, α], at constant φ, with its margins.

    θ̇0 > 0: the wheel rolls back; with E = ½π0² + W(θ0) it reaches +α (BACKWARD) iff
    max W on [θ0, α] < E, otherwise it turns and comes forward through θ0 with π = −|π0|.
    Forward it must clear max W on [−α, θ0] (else STALL), then impact (eq. 4) and the
    post-impact half exactly as in ``exact_poincare_map``. The margins are the slack of each of
    these inequalities (:class:`StepMargins`): smooth in (θ0, θ̇0, φ, p) away from the apex
    clip, so a soft survival σ(margin/τ) is differentiable (``analysis.controller_tuning``).
    """
    pi0_2 = (reduced_mass(theta, phi, p) * theta_dot) ** 2
    w0 = W(theta, phi, p)
    back = jnp.where(theta_dot > 0, 2 * (max_potential(theta, p.alpha, phi, p) - w0) - pi0_2, jnp.inf)
    _, _, _, thd1, reach, complete = _to_next_section(pi0_2, w0, theta, phi, p)
    status = jnp.where(back < 0, Status.BACKWARD, jnp.where((reach > 0) & (complete > 0), Status.WALKING, Status.STALL))
    return StepMargins(thd1, back, reach, complete, status.astype(jnp.int32))


def exact_step_from_state(theta, theta_dot, phi, p: WheelParams):
    """Closed-form step from any (θ0, θ̇0), θ0 ∈ [−α, α], at constant φ: (θ̇ at the next θ = 0, status).

    The step and status of :func:`exact_step_margins` (which see).
    """
    m = exact_step_margins(theta, theta_dot, phi, p)
    return m.theta_dot_next, m.status


def exact_terrain_margins(theta_dot, phi, p: WheelParams, next_slope):
    """:func:`exact_terrain_step` with the margins that decide its status.

    Arguments:
        theta_dot: θ̇0 at θ = 0 on the old segment [rad/s].
        phi: the torso angle held over the step [rad].
        p: the wheel on the old segment (slope γ_k).
        next_slope: γ_{k+1} [rad].

    Returns:
        (θ̇ at the next section [rad/s], reach, complete): the margins as in
        :class:`StepMargins` (units of π², > 0: that half clears its potential maximum), the
        post-impact one on the new segment's plant from θ⁺ = α + γ_{k+1} − γ_k.
    """
    q = eqx.tree_at(lambda w: w.slope, p, jnp.asarray(next_slope, jnp.float64))
    pi0_2 = (reduced_mass(0.0, phi, p) * theta_dot) ** 2
    *_, thd1, reach, complete = _to_next_section(pi0_2, W(0.0, phi, p), 0.0, phi, p, q, next_slope - p.slope)
    return thd1, reach, complete


def exact_terrain_step(theta_dot, phi, p: WheelParams, next_slope):
    """Closed-form constant-φ step across a terrain kink: section on slope γ_k = ``p.slope`` to the
    section on slope γ_{k+1} = ``next_slope`` (``control.terrain``'s step, reduced model).

    The pre-impact half and the impact (eq. 4, θ̇⁺ = ξ_r(φ) θ̇⁻) are those of the old segment; the
    post-impact state is rotated into the new frame, θ⁺ = α + (γ_{k+1} − γ_k) (``simulate.rotate_frame``),
    and flows on the new slope to θ = 0, both halves by the first integral ½π² + W of their own
    plant. φ is measured from the current terrain normal (as the reduced model's policies do).
    With ``next_slope = p.slope`` this is :func:`exact_poincare_map`'s step. Valid while the new
    stance leg starts behind the section, α + γ_{k+1} − γ_k > 0 (the caller's check).

    Arguments:
        theta_dot: θ̇0 at θ = 0 on the old segment [rad/s] (< 0 walks).
        phi: the torso angle held over the step [rad].
        p: the wheel on the old segment (slope γ_k).
        next_slope: γ_{k+1} [rad].

    Returns:
        (θ̇ at the next section [rad/s], status): WALKING iff θ̇0 < 0 and both halves clear their
        potential maximum, STALL otherwise.
    """
    thd1, reach, complete = exact_terrain_margins(theta_dot, phi, p, next_slope)
    status = jnp.where((theta_dot < 0) & (reach > 0) & (complete > 0), Status.WALKING, Status.STALL)
    return thd1, status.astype(jnp.int32)


class ExactCycle(eqx.Module):
    theta_dot: jax.Array
    """θ̇* at θ = 0 on the cycle (rad/s)."""
    multiplier: jax.Array
    """Floquet multiplier r² = (ξ_r m̃(α)/m̃(−α))²."""
    margin: jax.Array
    """min over the step of π² = (m̃ θ̇)²; a gait exists iff margin > 0."""


def exact_limit_cycle(phi, p: WheelParams) -> ExactCycle:
    """Closed-form fixed point of the reduced map at constant φ (see module docstring).

    ``theta_dot`` is NaN-free: where no gait exists it is 0 and ``margin`` ≤ 0.
    """
    a = p.alpha
    m0, mm, mp = reduced_mass(0.0, phi, p), reduced_mass(-a, phi, p), reduced_mass(a, phi, p)
    r = xi_reduced(phi, p) * mp / mm
    W0 = W(0.0, phi, p)
    dW_pre = 2 * (W0 - W(-a, phi, p))
    dW_post = 2 * (W0 - W(a, phi, p))
    pi2 = (r**2 * dW_pre - dW_post) / (1 - r**2)
    margin = jnp.where(pi2 > 0, pi2 - 2 * (max_potential(-a, a, phi, p) - W0), pi2)
    thd = -safe_sqrt(pi2) / m0
    return ExactCycle(theta_dot=thd, multiplier=r**2, margin=margin)


BOUNDARY_HALVINGS = 60
"""Bisection steps for φ_min: (π/2)/2⁶⁰ ≈ 1.4e-18 rad, below double round-off at φ ~ 0.2."""


def walking_boundary(p: WheelParams):
    """(φ_min, no_gait) on traced parameters: jit/vmap/grad-able (``poincare.find_walking_boundary`` checks it).

    φ_min(γ) is the smallest φ in (γ, π/2 + γ) with a gait, by ``BOUNDARY_HALVINGS``
    halvings of the open interval (ends moved in by 1e-9) on the closed-form stall margin
    ``exact_limit_cycle(φ).margin``, which is increasing in φ (raising the torso forward
    feeds energy in) (``numerics.bisection_root``). The returned φ_min is the walking end of
    the final bracket (margin > 0), and its derivative is the implicit function theorem's on
    margin(φ_min, p) = 0, dφ_min/dp = −m_p/m_φ. Where the wheel walks at every φ (steep
    downhill) φ_min = γ (derivative dγ); where it walks at none, ``no_gait`` is True and φ_min
    is meaningless.
    """
    lo0, hi0 = p.slope + 1e-9, p.slope + 0.5 * jnp.pi - 1e-9
    margin = lambda ph, q: exact_limit_cycle(ph, q).margin
    phi_min = bisection_root(margin, lo0, hi0, p, steps=BOUNDARY_HALVINGS)
    return jnp.where(margin(lo0, p) > 0, p.slope, phi_min), ~(margin(hi0, p) > 0)
