"""Heel-strike impact maps: full model eq. (3) and reduced model eq. (4).

At heel-strike θ⁻ = −α; the new stance spoke is at θ⁺ = +α = −θ⁻ and the torso angle is
unchanged. Velocities follow from two momentum laws (§2.2): the angular momentum of the
whole robot about the new contact point, and that of the torso about the hip, are
conserved through the impulsive ground reaction.
"""

from __future__ import annotations

import jax.numpy as jnp

from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import FullState, Matrix2, ReducedState, Scalar


def _xi_den(phi, p: WheelParams):
    """|Ξ_v⁺| of eq. (3)."""
    a = p.alpha
    return (
        p.I1 * p.I2
        + p.I1 * p.m2 * p.l2**2
        + p.I2 * p.m_total * p.l1**2
        + p.m2 * p.l1**2 * p.l2**2 * (p.m1 + p.m2 * jnp.sin(a - phi) ** 2)
    )


def xi1(phi: Scalar, p: WheelParams) -> Scalar:
    """ξ1(φ) of eq. (3): θ̇⁺ = ξ1 θ̇⁻ (full model)."""
    a = p.alpha
    num = (
        p.I1 * p.I2
        + p.I1 * p.m2 * p.l2**2
        + (p.I2 * p.m_total * p.l1**2 + p.m2 * p.l1**2 * p.l2**2 * (p.m1 + p.m2 / 2))
        * jnp.cos(2 * a)
        - 0.5 * p.m2**2 * p.l1**2 * p.l2**2 * jnp.cos(2 * phi)
    )
    return num / _xi_den(phi, p)


def xi2(phi: Scalar, p: WheelParams) -> Scalar:
    """ξ2(φ) of eq. (3): φ̇⁺ = φ̇⁻ + ξ2 θ̇⁻ (full model)."""
    a = p.alpha
    num = (
        p.m2
        * p.l1
        * p.l2
        * (
            p.I1 * (jnp.cos(a - phi) - jnp.cos(a + phi))
            + p.m_total * p.l1**2 * (jnp.cos(2 * a) * jnp.cos(a - phi) - jnp.cos(a + phi))
        )
    )
    return num / _xi_den(phi, p)


def velocity_impact_matrix(phi: Scalar, p: WheelParams) -> Matrix2:
    """Ξ_v(φ) = [[ξ1, 0], [ξ2, 1]] of eq. (3)."""
    return jnp.array([[xi1(phi, p), 0.0], [xi2(phi, p), 1.0]])


def impact_map(x: FullState, p: WheelParams) -> FullState:
    """Full-model impact Δ(x) = Ξ(q) x, eq. (3), x = (θ, φ, θ̇, φ̇) with θ = −α."""
    v = velocity_impact_matrix(x[1], p) @ x[2:]
    return jnp.array([-x[0], x[1], v[0], v[1]])


def xi_reduced(phi: Scalar, p: WheelParams) -> Scalar:
    """ξ_r(φ) of eq. (4b): θ̇⁺ = ξ_r θ̇⁻ with the torso locked (φ̇ ≡ 0).

    Conservation of angular momentum about the new foot alone. Keeping φ̇ = 0 through the
    impact needs an impulsive motor torque that can do work, so unlike the full map (3)
    this one is not energy-bounded in general (for Table 1, ξ_r ≈ 0.81 < 1).
    """
    a = p.alpha
    num = p.I1 + p.m_total * p.l1**2 * jnp.cos(2 * a) - p.m2 * p.l1 * p.l2 * jnp.cos(a + phi)
    den = p.I1 + p.m_total * p.l1**2 - p.m2 * p.l1 * p.l2 * jnp.cos(a - phi)
    return num / den


def reduced_impact_map(x: ReducedState, phi: Scalar, p: WheelParams) -> ReducedState:
    """Reduced impact (θ, θ̇) ↦ (−θ, ξ_r(φ) θ̇), eq. (4a)."""
    return jnp.array([-x[0], xi_reduced(phi, p) * x[1]])


def impact_objective(phi: Scalar, p: WheelParams) -> Scalar:
    """‖I − Ξ_v(φ)‖²_F = (1 − ξ1)² + ξ2², the energy-loss proxy of eq. (13)."""
    return (1.0 - xi1(phi, p)) ** 2 + xi2(phi, p) ** 2
