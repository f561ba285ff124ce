"""Array types of the numerics layer (jaxtyping annotations; documentation, not runtime checks).

The numerics layer sits beside the stack and imports only the base, so it cannot use
``rimless_jax.model.types``; these are the generic shapes its functions take (no units: the
callers' quantities pass through). Batched calls (``jax.vmap``) add leading axes.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

Real = Float[ArrayLike, ""]
"""A real scalar: a Python float or a 0-d float64 array (traced or not)."""
Reals = Float[ArrayLike, "*shape"]
"""Real numbers of any one shape (scalars allowed), e.g. the ends of a batch of brackets."""
Mask = Bool[Array, "*shape"]
"""Booleans of the shape of the :data:`Reals` they test."""
Vector = Float[ArrayLike, "n"]
"""A real vector of n entries (the variables of a box problem)."""
HostVector = Float[np.ndarray, "n"]
"""A numpy float64 vector of n entries (quadrature nodes and weights, a box optimiser's iterate)."""
SquareMatrix = Float[Array, "n n"]
"""An n × n matrix over a flattened state (a fixed point's Jacobian ∂P/∂x)."""

__all__ = ["HostVector", "Mask", "Real", "Reals", "SquareMatrix", "Vector"]
