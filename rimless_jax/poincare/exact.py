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

The step period needs ∫ m̃/|π| dθ, computed by Gauss–Legendre quadrature (the integrand is
smooth unless the gait is at its stall boundary). This module is the reference that the
numerical integrator is tested against.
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

_GL_X, _GL_W = np.polynomial.legendre.leggauss(96)


def apex_angle(phi, p: WheelParams):
    """θ_a: the wheel angle at which g̃ = 0 (potential maximum of the locked robot)."""
    s = p.m2 * p.l2 * jnp.sin(phi - p.slope) / (p.m_total * p.l1)
    return p.slope + jnp.arcsin(jnp.clip(s, -1.0, 1.0))


def _max_W(lo, hi, phi, p):
    th = jnp.clip(apex_angle(phi, p), lo, hi)
    return jnp.maximum(jnp.maximum(W(lo, phi, p), W(hi, phi, p)), W(th, phi, p))


def _swing_time(pi2_at, lo, hi, phi, p):
    """∫_lo^hi m̃/|π| dθ with π²(θ) given by ``pi2_at``."""
    th = 0.5 * (hi - lo) * jnp.asarray(_GL_X) + 0.5 * (hi + lo)
    integrand = reduced_mass(th, phi, p) / jnp.sqrt(jnp.maximum(pi2_at(th), 1e-300))
    return 0.5 * (hi - lo) * jnp.sum(jnp.asarray(_GL_W) * integrand)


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
    thd_pre = -jnp.sqrt(jnp.maximum(pim_2, 0.0)) / mm
    thd_post = xi_reduced(phi, p) * thd_pre
    pip_2 = (mp * thd_post) ** 2
    Wa = W(a, phi, p)
    ok_post = pip_2 - 2 * (_max_W(0.0, a, phi, p) - Wa) > 0
    pi1_2 = pip_2 - 2 * (W0 - Wa)
    thd1 = -jnp.sqrt(jnp.maximum(pi1_2, 0.0)) / m0
    t_pre = _swing_time(lambda th: pi0_2 - 2 * (W(th, phi, p) - W0), -a, 0.0, phi, p)
    t_post = _swing_time(lambda th: pip_2 - 2 * (W(th, phi, p) - Wa), 0.0, a, phi, p)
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
    thd = -jnp.sqrt(jnp.maximum(pi2, 0.0)) / m0
    return ExactCycle(theta_dot=thd, multiplier=r**2, margin=margin)
