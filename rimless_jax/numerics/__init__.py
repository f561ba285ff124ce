"""Numerics shared by every layer: bisection and roots with implicit derivatives, fixed points
with implicit-function-theorem VJPs, safe square roots, Gauss–Legendre quadrature, and
projected gradient descent on a box.

Built on optimistix (implicit derivatives), lineax (their linear solves) and optax (steps and
box projections). Imports nothing of rimless_jax but ``errors`` and ``runtime`` (JAX's settings),
so any layer may use it.

Modules::

    roots               bisect, bisection_root (IFT derivative)
    fixed_points        FixedPoint, fixed_point (IFT custom VJP, records included)
    safe                safe_sqrt
    hermite             cubic Hermite interpolant of a step: value, minimum, safeguarded roots, a dip's zeros
    carries             constant_like (loop carries batched from the start under vmap)
    quadrature          gauss_legendre_rule, gauss_legendre
    projected_gradient  BoxResult, projected_gradient_box, value_and_grad_at
    types               the jaxtyping aliases of the signatures (Real, Reals, Vector, ...)
"""

import rimless_jax.runtime  # noqa: F401  (JAX's settings before the first array)
from rimless_jax.numerics.carries import constant_like
from rimless_jax.numerics.fixed_points import FixedPoint, fixed_point
from rimless_jax.numerics.hermite import (
    hermite, hermite_dip, hermite_first_root, hermite_last_root, hermite_min, hermite_root,
)
from rimless_jax.numerics.projected_gradient import BoxResult, projected_gradient_box, value_and_grad_at
from rimless_jax.numerics.quadrature import gauss_legendre, gauss_legendre_rule
from rimless_jax.numerics.roots import bisect, bisection_root
from rimless_jax.numerics.safe import safe_sqrt

__all__ = [
    "BoxResult", "FixedPoint", "bisect", "bisection_root", "constant_like", "fixed_point", "gauss_legendre",
    "gauss_legendre_rule", "hermite", "hermite_dip", "hermite_first_root", "hermite_last_root", "hermite_min",
    "hermite_root", "projected_gradient_box", "safe_sqrt", "value_and_grad_at",
]
