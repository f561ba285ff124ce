"""The nominal gait a controller design stabilises: its torso angle φ0 and speed θ̇*(0).

Algorithm 1 (line 1) starts from the open-loop constant-φ0 gait of the reduced model; both
designs (DT, CT) take φ0 from the caller or, by default, from the nominal gait (eq. 13
optimum), and need that gait's θ̇* at the section θ = 0.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.model.types import Scalar
from rimless_jax.poincare.exact import exact_limit_cycle

__all__ = ["nominal_theta_dot0", "resolve_phi0"]


def resolve_phi0(params: WheelParams, phi0: Scalar | None) -> float:
    """The design's torso angle φ0 (Algorithm 1, line 1).

    Arguments:
        params: the wheel.
        phi0: φ0 [rad], or None for the nominal gait's φ0 (eq. 13 optimum, ``gait.nominal_gait``).

    Returns:
        φ0 as a Python float.

    Raises:
        RimlessError: φ0 outside the torso range (``model.check_torso_angle``).
    """
    if phi0 is None:
        from rimless_jax.gait import nominal_gait  # layer below control

        return float(nominal_gait(params).phi0)
    check_torso_angle(float(phi0), params)
    return float(phi0)


def nominal_theta_dot0(params: WheelParams, phi0: Scalar) -> float:
    """θ̇* at θ = 0 of the constant-φ0 reduced gait (closed form, ``poincare.exact_limit_cycle``).

    The fixed point of the reduced section map: the first integral of eq. (2) over a stance and
    the reduced impact θ̇⁺ = ξ_r(φ0) θ̇⁻ of eq. (4).

    Arguments:
        params: the wheel.
        phi0: the constant torso angle φ0 [rad].

    Returns:
        θ̇*(0) [rad/s] (negative: walking).

    Raises:
        RimlessError: there is no gait at φ0 (the wheel stalls).
    """
    cyc = exact_limit_cycle(jnp.asarray(phi0), params)
    if not float(cyc.margin) > 0:
        raise RimlessError(
            f"no nominal gait at phi0 = {phi0:.6f} rad ({math.degrees(phi0):.3f} deg) on slope "
            f"{float(params.slope):.6f} rad: the wheel stalls; choose a larger phi0 (--phi-deg)"
        )
    return float(cyc.theta_dot)
