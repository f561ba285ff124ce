"""Array types of the public API (jaxtyping annotations; documentation, not runtime checks).

The state layouts are part of the types, so a signature says which model it takes:

* reduced model (eq. 2): x = (θ, θ̇), section state y = θ̇ at θ = 0;
* full model (eq. 1): x = (θ, φ, θ̇, φ̇), section state y = (φ, θ̇, φ̇) at θ = 0.

Angles are in rad, rates in rad/s. Batched calls (``jax.vmap``) add leading axes.
"""

from __future__ import annotations

from jaxtyping import Array, ArrayLike, Float, Int

ReducedState = Float[Array, "2"]
"""x = (θ, θ̇) of the reduced model (eq. 2)."""
FullState = Float[Array, "4"]
"""x = (θ, φ, θ̇, φ̇) of the full model (eq. 1)."""
State = ReducedState | FullState
"""Either model's state; ``system.theta_dot_index`` says where θ̇ is (1 or 2)."""
ReducedSection = Float[Array, ""]
"""y = θ̇ at the section θ = 0 (reduced model)."""
FullSection = Float[Array, "3"]
"""y = (φ, θ̇, φ̇) at the section θ = 0 (full model)."""
SectionState = ReducedSection | FullSection
"""Either model's section coordinates."""
Configuration = Float[Array, "2"]
"""q = (θ, φ) (or its rates q̇ = (θ̇, φ̇))."""
Matrix2 = Float[Array, "2 2"]
"""A 2×2 matrix over q = (θ, φ) (mass, Coriolis, impact matrices)."""
Point = Float[Array, "2"]
"""A point (x, z) in the plane [m]."""
Scalar = Float[ArrayLike, ""]
"""A real scalar: a Python float or a 0-d float64 array (traced or not)."""
StatusCode = Int[Array, ""]
"""An int32 :class:`rimless_jax.status.Status` code."""

__all__ = [
    "Configuration", "FullSection", "FullState", "Matrix2", "Point", "ReducedSection", "ReducedState", "Scalar",
    "SectionState", "State", "StatusCode",
]
