"""Array types of the public API (jaxtyping annotations; documentation, not runtime checks).

The state layouts are part of the types, so a signature says which model it takes:

* reduced model (eq. 2): x = (θ, θ̇), section state y = θ̇ at θ = 0;
* full model (eq. 1): x = (θ, φ, θ̇, φ̇), section state y = (φ, θ̇, φ̇) at θ = 0.

Angles are in rad, rates in rad/s. Batched calls (``jax.vmap``) add leading axes.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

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
Flag = Bool[Array, ""]
"""A boolean scalar array (traced or not), e.g. "this design has a gait"."""

# Above the model: batches, grids, gains and coefficient vectors of the control, gait, design
# and analysis layers.
SectionBatch = Float[ArrayLike, "n"]
"""A batch of reduced section states θ̇ at θ = 0 [rad/s] (or of offsets y = θ̇ − θ̇* [rad/s])."""
AngleGrid = Float[ArrayLike, "n"]
"""A 1-D array of angles [rad]: a grid of wheel angles θ (CT sections, Chebyshev nodes), torso
angles φ (a grid or samples), or a per-step slope sequence γ_k."""
Gain = Float[ArrayLike, ""]
"""A scalar feedback gain [s]: the DT gain K of φ_ref = φ0 + K (θ̇ − θ̇*) (eq. 7), or the CT gain
k(θ) of φ_ref = φ0 + k(θ) x⊥ at one θ (eq. 9–10)."""
PolyCoefficients = Float[np.ndarray, "k"]
"""Ascending coefficients (c_0, …, c_d) of a univariate polynomial Σ c_i yⁱ (numpy): a
polynomial section map y ↦ y_next or a decrease dV(y) certified by the SOS layer (eq. 12)."""
SeriesCoefficients = Float[Array, "k"]
"""Coefficients of a series in JAX: Chebyshev c_k of Σ c_k T_k(s), fit coefficients α_η of
eq. (6) (in ``control.fit.monomial_exponents`` order), Taylor coefficients f^(k)/k!."""
DesignVector = Float[ArrayLike, "n"]
"""Values of n design variables (``WheelParams`` fields by name, each in its SI unit)."""
SampleRows = Float[np.ndarray, "n k"]
"""n sample rows of k numbers (numpy), e.g. (θ, θ̇, δφ, δφ̇) starts of an empirical ROA batch."""
AngleBatch = Float[ArrayLike, "*batch"]
"""Angles [rad] of any batch shape (the manipulator's joint angles θ1, θ2 over a sample grid)."""
Matrix2Batch = Float[ArrayLike, "*batch 2 2"]
"""2×2 matrices over a batch of configurations (the manipulator's J, M = J Jᵀ, H)."""

__all__ = [
    "AngleBatch", "AngleGrid", "Configuration", "DesignVector", "Flag", "FullSection", "FullState", "Gain", "Matrix2",
    "Matrix2Batch", "Point", "PolyCoefficients", "ReducedSection", "ReducedState", "SampleRows", "Scalar",
    "SectionBatch", "SectionState", "SeriesCoefficients", "State", "StatusCode",
]
