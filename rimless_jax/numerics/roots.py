"""Bisection on a bracketed sign change, and the root it finds with implicit derivatives.

``bisect`` halves a bracket a fixed number of times (a ``lax.fori_loop``: jit, vmap and grad
cheap, the same work in every lane). ``bisection_root`` returns the root x*(θ) of an increasing
fn(x, θ) as the final upper end of the bracket, with the implicit-function derivative

    dx*/dθ = −(∂fn/∂x)⁻¹ ∂fn/∂θ    at x*,

(optimistix's ``implicit_jvp``, a ``lineax.Diagonal`` solve), never through the iterations.

Derivation: docs/derivations.md#bisection-roots
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx
from jaxtyping import PyTree

from rimless_jax.numerics.types import Mask, Real, Reals


def bisect(pred: Callable[[Reals], Mask], lower: Reals, upper: Reals, *, steps: int) -> tuple[Reals, Reals]:
    """``steps`` halvings of [lower, upper] towards the switch of ``pred`` (see module docstring).

    Arguments:
        pred: x ↦ bool array; false at ``lower``, true at ``upper``, switching once in between.
        lower, upper: the bracket's ends (scalars or arrays of one shape; traced values allowed).
        steps: number of halvings (static).

    Returns:
        (a, b): the final bracket, pred(a) false and pred(b) true wherever that held at the
        start; b − a = (upper − lower)/2^steps down to round-off. Where ``pred`` holds at no
        midpoint, b stays ``upper``; where at every one, a stays ``lower``. (60 halvings of an
        interval of length π/2 reach neighbouring doubles near 0.1: the root to round-off.)
    """

    def halve(_, ab):
        a, b = ab
        m = 0.5 * (a + b)
        up = pred(m)
        return jnp.where(up, a, m), jnp.where(up, m, b)

    return jax.lax.fori_loop(0, steps, halve, (lower, upper))


def bisection_root(fn: Callable[[Real, PyTree], Real], lower: Real, upper: Real, args: PyTree = None, *,
                   steps: int) -> Real:
    """The root of an increasing fn(·, args) in [lower, upper], with implicit derivatives in ``args``.

    Arguments:
        fn: (x, args) ↦ scalar, increasing in x with fn(lower) ≤ 0 < fn(upper). It may close
            over arrays; derivatives flow through those as through ``args``.
        lower, upper: the bracket (scalars). They carry no derivative: the root does not depend
            on where the search started.
        args: a pytree passed to ``fn``.
        steps: number of halvings (static), see :func:`bisect`.

    Returns:
        x*: the upper end of the final bracket (fn(x*) > 0), with derivative
        −(∂fn/∂x)⁻¹ ∂fn/∂args at x* in forward and reverse mode (0 where ∂fn/∂x = 0).
    """
    lower, upper = jnp.asarray(lower, float), jnp.asarray(upper, float)
    # closure conversion turns ``args`` and any closed-over arrays into inputs of a pytree
    # function, whose derivatives implicit_jvp then sees
    f = eqx.filter_closure_convert(lambda x: fn(x, args), lower)
    root, _ = optx.internal.implicit_jvp(
        _bracket_upper_end, _residual, (f, lower, upper, steps), frozenset({lx.diagonal_tag}), lx.Diagonal()
    )
    return root


def _bracket_upper_end(inputs):
    f, lower, upper, steps = inputs
    _, b = bisect(lambda x: f(x) > 0, lower, upper, steps=steps)
    return b, None


def _residual(root, _, inputs):
    return inputs[0](root)
