"""Gauss–Legendre quadrature on an interval.

The n-point rule on [−1, 1] (nodes x_i, the roots of the Legendre polynomial P_n, and weights
w_i) is exact for polynomials of degree ≤ 2n − 1; mapped to [a, b],

    ∫_a^b f(x) dx ≈ (b − a)/2 · Σ_i w_i f((b − a)/2 · x_i + (a + b)/2),

which converges geometrically for the smooth integrands used here (energetics, impact
objectives, step periods after a smoothing substitution). The rule is a fixed set of nodes,
so the integral is an ordinary differentiable function of a, b and whatever f closes over.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.numerics.types import HostVector, Real


@functools.lru_cache(maxsize=None)
def gauss_legendre_rule(n: int) -> tuple[HostVector, HostVector]:
    """Nodes and weights of the n-point Gauss–Legendre rule on [−1, 1] (numpy, cached).

    Arguments:
        n: number of nodes (≥ 1).

    Returns:
        (nodes, weights), read-only float64 arrays of length n
        (``numpy.polynomial.legendre.leggauss``).
    """
    nodes, weights = np.polynomial.legendre.leggauss(n)
    nodes.flags.writeable = weights.flags.writeable = False  # shared by every caller
    return nodes, weights


def gauss_legendre(f: Callable[[Real], Real], lower: Real, upper: Real, n: int) -> Real:
    """∫_lower^upper f(x) dx by the n-point Gauss–Legendre rule (see module docstring).

    Arguments:
        f: a scalar function of a scalar (evaluated on all nodes at once with ``jax.vmap``).
        lower, upper: the interval's ends (scalars; traced values allowed).
        n: number of nodes (static).

    Returns:
        The quadrature value, a scalar; differentiable in ``lower``, ``upper`` and in what ``f``
        closes over.
    """
    x, w = gauss_legendre_rule(n)
    t = 0.5 * (upper - lower) * jnp.asarray(x) + 0.5 * (upper + lower)
    return 0.5 * (upper - lower) * jnp.sum(jnp.asarray(w) * jax.vmap(f)(t))
