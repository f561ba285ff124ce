"""The torso-angle range a controller's reference is kept in: (γ, π/2 + γ), strictly inside.

The papers let the torso move only between upright on the slope (φ = γ) and horizontal
(φ = π/2 + γ). Every reduced-model law here clips its reference φ_ref to
[γ + ε, π/2 + γ − ε] with ε = :data:`PHI_EPS`; the full model's PFL (eq. 11) could track angles
outside it, but the reduced model and the papers never go there.
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Scalar

__all__ = ["PHI_EPS", "clip_distance", "clip_margin", "clip_phi", "phi_bounds"]

PHI_EPS = 1e-6
"""Clip margin ε [rad] keeping φ_ref strictly inside the papers' range (γ, π/2 + γ)."""


def phi_bounds(params: WheelParams) -> tuple[Scalar, Scalar]:
    """The clip range [γ + ε, π/2 + γ − ε] [rad] of :func:`clip_phi` (``params.slope`` is γ)."""
    return params.slope + PHI_EPS, params.slope + jnp.pi / 2 - PHI_EPS


def clip_phi(phi: Scalar, params: WheelParams) -> Scalar:
    """Clip a torso reference into the range.

    Arguments:
        phi: torso angle(s) φ [rad] (traceable; an array is clipped elementwise).
        params: the wheel; ``params.slope`` is γ [rad].

    Returns:
        clip(φ, γ + ε, π/2 + γ − ε) [rad], the range of eq. (13) kept strictly inside.
    """
    return jnp.clip(phi, *phi_bounds(params))


def clip_margin(phi: Scalar, params: WheelParams) -> Scalar:
    """A switching function of :func:`clip_phi`: positive inside the range, negative outside.

    Arguments:
        phi: the unclipped torso reference φ [rad] (traceable).
        params: the wheel; ``params.slope`` is γ [rad].

    Returns:
        (φ − (γ + ε)) ((π/2 + γ − ε) − φ) [rad²]: it changes sign exactly where the clip's kink
        is (either bound), with a nonzero slope there, so the θ engine can locate the kink
        (``simulate.theta``).
    """
    lo, hi = phi_bounds(params)
    return (phi - lo) * (hi - phi)


def clip_distance(phi: float, slope: float) -> float:
    """Distance of an angle inside the range to the nearer clip bound (Python floats).

    Arguments:
        phi: torso angle φ [rad], e.g. a nominal gait's φ0.
        slope: γ [rad].

    Returns:
        d = min(φ − (γ + ε), (π/2 + γ − ε) − φ) [rad]: |φ_ref − φ| < d keeps :func:`clip_phi`
        inactive. Negative when φ is outside the range.
    """
    return min(phi - (slope + PHI_EPS), (slope + math.pi / 2 - PHI_EPS) - phi)
