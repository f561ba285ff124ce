"""Square roots that stay differentiable where their argument reaches zero.

√x has derivative 1/(2√x), infinite at x = 0; under ``jnp.where(x > 0, jnp.sqrt(x), 0)`` the
unselected branch still puts 0 · ∞ = NaN into the gradient. The double ``where`` evaluates
the root only on a safe argument, so both the value and the gradient are finite everywhere.
"""

from __future__ import annotations

import jax.numpy as jnp

from rimless_jax.numerics.types import Reals


def safe_sqrt(x: Reals) -> Reals:
    """√x where x > 0, else 0 — with a zero (not NaN) gradient where x ≤ 0.

    Arguments:
        x: an array (any shape).

    Returns:
        √max(x, 0), elementwise; its derivative is 1/(2√x) where x > 0 and 0 elsewhere.
    """
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)
