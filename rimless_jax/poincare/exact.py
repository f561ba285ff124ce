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
with a gait) is a bisection on the stall margin (``walking_boundary_traced``). This module is
the reference that the numerical integrator is tested against.

Square roots of π² use a double-``where`` (``safe_sqrt``): where there is no gait (π² ≤ 0)
values are 0 and gradients are 0, never NaN.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.model.dynamics import reduced_first_integral_potential as W
from rimless_jax.model.dynamics import reduced_mass
from rimless_jax.model.impact import xi_reduced
from rimless_jax.model.params import WheelParams
from rimless_jax.simulate.status import Status

GL_NODES, GL_WEIGHTS = np.polynomial.legendre.leggauss(96)
"""96-point Gauss–Legendre rule on [−1, 1] (shared with ``gait.energetics``)."""

_DELTA_FLOOR = 1e-30  # π²(θ_c) floor in the sinh scale δ: keeps δ, 1/δ and their gradients finite


def safe_sqrt(x):
    """√x for x > 0, else 0 — with a zero (not NaN) gradient where x ≤ 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def apex_angle(phi, p: WheelParams):
    """θ_a: the wheel angle at which g̃ = 0 (potential maximum of the locked robot)."""
    s = p.m2 * p.l2 * jnp.sin(phi - p.slope) / (p.m_total * p.l1)
    return p.slope + jnp.arcsin(jnp.clip(s, -1.0, 1.0))


def _max_W(lo, hi, phi, p):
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
    t = 0.5 * (tb - ta) * jnp.asarray(GL_NODES) + 0.5 * (tb + ta)
    th = th_c + delta * jnp.sinh(t)
    q = pi2(th)
    pos = q > 0
    dth_dt = delta * jnp.cosh(t)
    integrand = jnp.where(pos, reduced_mass(th, phi, p) * dth_dt / jnp.sqrt(jnp.where(pos, q, 1.0)), 0.0)
    return 0.5 * (tb - ta) * jnp.sum(jnp.asarray(GL_WEIGHTS) * integrand)


class ExactStep(eqx.Module):
    theta_dot_next: jax.Array
    theta_dot_pre: jax.Array
    theta_dot_post: jax.Array
    period: jax.Array
    status: jax.Array


def exact_poincare_map(theta_dot, phi, p: WheelParams) -> ExactStep:
    """The reduced Poincaré map θ̇0 ↦ θ̇1 at θ = 0 for constant φ, in closed form."""
    a = p.alpha
    m0, mm, mp = reduced_mass(0.0, phi, p), reduced_mass(-a, phi, p), reduced_mass(a, phi, p)
    W0 = W(0.0, phi, p)
    pi0_2 = (m0 * theta_dot) ** 2
    # pre-impact half: π² = π0² − 2 (W(θ) − W0) must stay > 0 on [−α, 0]
    ok_pre = (theta_dot < 0) & (pi0_2 - 2 * (_max_W(-a, 0.0, phi, p) - W0) > 0)
    pim_2 = pi0_2 - 2 * (W(-a, phi, p) - W0)
    thd_pre = -safe_sqrt(pim_2) / mm
    thd_post = xi_reduced(phi, p) * thd_pre
    pip_2 = (mp * thd_post) ** 2
    Wa = W(a, phi, p)
    ok_post = pip_2 - 2 * (_max_W(0.0, a, phi, p) - Wa) > 0
    pi1_2 = pip_2 - 2 * (W0 - Wa)
    thd1 = -safe_sqrt(pi1_2) / m0
    t_pre = swing_time(pi0_2, 0.0, -a, 0.0, phi, p)
    t_post = swing_time(pip_2, a, 0.0, a, phi, p)
    status = jnp.where(ok_pre & ok_post, Status.WALKING, Status.STALL).astype(jnp.int32)
    return ExactStep(thd1, thd_pre, thd_post, t_pre + t_post, status)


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
    margin = jnp.where(pi2 > 0, pi2 - 2 * (_max_W(-a, a, phi, p) - W0), pi2)
    thd = -safe_sqrt(pi2) / m0
    return ExactCycle(theta_dot=thd, multiplier=r**2, margin=margin)


BOUNDARY_HALVINGS = 60
"""Bisection steps for φ_min: (π/2)/2⁶⁰ ≈ 1.4e-18 rad, below double round-off at φ ~ 0.2."""


def walking_boundary_traced(p: WheelParams):
    """(φ_min, no_gait) on traced parameters: jit/vmap-able (``poincare.walking_boundary`` checks it).

    φ_min(γ) is the smallest φ in (γ, π/2 + γ) with a gait, by ``BOUNDARY_HALVINGS``
    halvings of the open interval (ends moved in by 1e-9) on the closed-form stall margin
    ``exact_limit_cycle(φ).margin``, which is increasing in φ (raising the torso forward
    feeds energy in). The returned φ_min is the walking end of the final bracket
    (margin > 0). Where the wheel walks at every φ (steep downhill) φ_min = γ; where it walks
    at none, ``no_gait`` is True and φ_min is meaningless.
    """
    lo0, hi0 = p.slope + 1e-9, p.slope + 0.5 * jnp.pi - 1e-9
    margin = lambda ph: exact_limit_cycle(ph, p).margin

    def body(_, ab):
        lo, hi = ab
        m = 0.5 * (lo + hi)
        up = margin(m) > 0
        return jnp.where(up, lo, m), jnp.where(up, m, hi)

    _, hi = jax.lax.fori_loop(0, BOUNDARY_HALVINGS, body, (lo0, hi0))
    phi_min = jnp.where(margin(lo0) > 0, p.slope, hi)
    return phi_min, ~(margin(hi0) > 0)
