"""Small helpers shared by the controller designs."""

from __future__ import annotations

import math

import jax.numpy as jnp

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.poincare.exact import exact_limit_cycle

PHI_EPS = 1e-6
"""Clip margin [rad] keeping φ_ref strictly inside the papers' range (γ, π/2 + γ)."""


def resolve_phi0(params: WheelParams, phi0) -> float:
    """φ0 given → checked; None → the nominal gait's φ0 (eq. 13 optimum, ``gait.nominal_gait``)."""
    if phi0 is None:
        from rimless_jax.gait import nominal_gait  # layer below control

        return float(nominal_gait(params).phi0)
    check_torso_angle(float(phi0), params)
    return float(phi0)


def nominal_theta_dot0(params: WheelParams, phi0: float) -> float:
    """θ̇* at θ = 0 of the constant-φ0 reduced gait (closed form), or RimlessError if none."""
    cyc = exact_limit_cycle(jnp.asarray(phi0), params)
    if not float(cyc.margin) > 0:
        raise RimlessError(
            f"no nominal gait at phi0 = {phi0:.6f} rad ({math.degrees(phi0):.3f} deg) on slope "
            f"{float(params.slope):.6f} rad: the wheel stalls; choose a larger phi0 (--phi-deg)"
        )
    return float(cyc.theta_dot)


def clip_phi(phi, params: WheelParams):
    """Clip a torso reference to [γ + ε, π/2 + γ − ε] (the papers' range; the full model's
    PFL could track angles outside it, but the reduced model and the papers never go there)."""
    return jnp.clip(phi, params.slope + PHI_EPS, params.slope + jnp.pi / 2 - PHI_EPS)
