"""Loop carries that start batched under ``vmap``.

``jax.lax.scan`` and ``while_loop`` batch their body by a fixed point over which carry entries are
batched (and differentiate it by one over which have a nonzero tangent): an entry that starts as
a constant but becomes batched (differentiable) in the body costs one more pass over the whole
body, and nested loops multiply the passes. The engines nest three (the two phases, the kink
segments, diffrax's steps); with their carries started by :func:`constant_like`, tracing the
vmapped full-model map takes 28 % fewer Python calls and its ``jacrev`` 19 % fewer
(``benchmarks/bench_trace.py``, benchmarks/README.md "Tracing", 2026-12-21).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rimless_jax.numerics.types import Reals


def constant_like(x: Reals, value, shape=(), dtype=None, tangent: bool = False) -> jax.Array:
    """``value`` (broadcast to ``shape``, of ``dtype``) that depends on ``x`` in value only through
    a predicate: under ``vmap`` it is batched wherever ``x`` is, and its derivative is zero.

    Arguments:
        x: any array the result should be batched with (a loop's batched input).
        value: the constant.
        shape: the result's shape.
        dtype: the result's dtype (default: ``value``'s).
        tangent: (floating dtypes) give the result a tangent too, identically zero but not the
            symbolic zero of a constant: forward and reverse mode then treat a carry that becomes
            differentiable in the loop (a time, a state) as such from their first pass as well.

    Returns:
        ``jnp.full(shape, value, dtype)``, computed as a select on ``x`` (no NaN from a NaN ``x``).
    """
    const = jnp.full(shape, value, dtype)
    x0 = jnp.reshape(jnp.asarray(x), (-1,))[0]
    out = jnp.where(jnp.isnan(x0), const, const)
    if tangent:
        # a select, not 0·x0: its tangent and cotangent are exact zeros whatever flows in (a NaN
        # or inf cotangent, an inf tangent, x0 = 1e300), yet not the symbolic zero of a constant
        out = out + jnp.where(jnp.ones((), bool), jnp.zeros((), out.dtype), x0.astype(out.dtype))
    return out


__all__ = ["constant_like"]
