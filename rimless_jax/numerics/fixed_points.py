"""Implicit-function-theorem derivatives of a fixed point x* = P(x*, θ) and of a record beside it.

A solver (Newton on an integrated Poincaré map, a closed form, ...) returns x* with
P(x*, θ) = x*. Differentiating that identity,

    dx*/dθ = (I − ∂P/∂x)⁻¹ ∂P/∂θ    at x*,

so reverse mode needs one transposed linear solve at x* (lineax, LU) and never the solver's
iterations. The map may return a record S(x, θ) beside P — a step's period or energy loss —
and the record at the fixed point is differentiated through x* as well:

    w = (I − ∂P/∂x)⁻ᵀ (x̄ + ∂S/∂xᵀ S̄),      θ̄ = ∂P/∂θᵀ w + ∂S/∂θᵀ S̄.

A custom VJP, so that ``jax.grad`` of a loss goes through (the caller differentiates in reverse
mode); its backward pass builds ∂P/∂θ either by one VJP of the map or, with ``forward``, by JVPs
of a forward-mode form of it (``fixed_point``). ∂P/∂x comes from the solver (Newton has it at its
last iterate; a closed form computes it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import lineax as lx
from jaxtyping import Array, PyTree

from rimless_jax.numerics.types import SquareMatrix


class FixedPoint(eqx.Module):
    """What a fixed-point solver hands to :func:`fixed_point`."""

    value: Array
    """x*, with P(x*, θ) = x*."""
    record: Any
    """S(x*, θ): the record the map returns at x* (a pytree, or None)."""
    jacobian: SquareMatrix
    """∂P/∂x at x*, as an (n, n) matrix over the flattened x (no derivative flows through it)."""
    stats: Any = None
    """Anything else the solver reports (iterations, ...); no derivative flows through it."""


FORWARD_MAX_TANGENTS = 64
"""``forward`` uses forward mode only when θ has at most this many scalars (else reverse)."""


def fixed_point(fn: Callable[[PyTree, Array], tuple[Array, Any]], solve: Callable[[PyTree, PyTree], FixedPoint],
                theta: PyTree, guess: PyTree, *, forward: bool | Callable = False) -> FixedPoint:
    """The solver's fixed point of ``fn``, differentiable in ``theta`` by the implicit function theorem.

    Arguments:
        fn: (theta, x) ↦ (P(x, θ), S(x, θ)), the map and a record beside it (None for none).
        solve: (theta, guess) ↦ :class:`FixedPoint` of ``fn(theta, ·)``: its ``record`` must be
            ``fn(theta, value)[1]`` and its ``jacobian`` ∂P/∂x at ``value``. Called once; never
            differentiated.
        theta: the differentiated inputs (a pytree: its inexact-array leaves get cotangents).
        guess: the solver's other inputs (initial guess, tolerances; a pytree, not differentiated).
            ``fn`` and ``solve`` must close over no traced arrays: pass those in ``theta`` or
            ``guess``.
        forward: ``True``: ``fn`` supports forward mode (e.g. the θ engine); or ``fn`` itself in a
            form that does (the same values: a time-engine map with ``autodiff="forward"``). The
            backward pass then builds ∂P/∂θ and ∂S/∂θ by JVPs, one tangent per scalar of θ (up
            to ``FORWARD_MAX_TANGENTS``; beyond that it transposes ``fn``), instead of
            transposing ``fn``. Same numbers; compiling a batched JVP of a fixed-step
            integrator (or of diffrax's forward mode) is several times cheaper than its transpose.

    Returns:
        ``solve(theta, guess)``, whose ``value`` and ``record`` carry the reverse-mode
        derivatives of the module docstring (``jacobian`` and ``stats`` carry none).
    """
    # jnp.asarray: under an eager jax.grad a raw Python-float input reaches filter_custom_vjp as a
    # tracer around a Python float, whose cotangent equinox 0.13.8 then drops (gradient 0)
    theta = jax.tree_util.tree_map(lambda v: jnp.asarray(v) if eqx.is_array(v) else v, theta)
    return _fixed_point(theta, fn, solve, guess, forward)


@eqx.filter_custom_vjp
def _fixed_point(theta, fn, solve, guess, forward):
    return solve(theta, guess)


@_fixed_point.def_fwd
def _fixed_point_fwd(perturbed, theta, fn, solve, guess, forward):
    out = solve(theta, guess)
    return out, (out.value, out.jacobian)


def _zeros_for_none(cotangent, primal):
    """Symbolic-zero (None) cotangents of inexact leaves as zeros; None for the other leaves."""
    return jax.tree_util.tree_map(
        lambda c, o: (jnp.zeros_like(o) if c is None else c) if eqx.is_inexact_array(o) else None,
        cotangent, primal, is_leaf=lambda x: x is None)


@_fixed_point.def_bwd
def _fixed_point_bwd(residuals, g, perturbed, theta, fn, solve, guess, forward):
    x, J = residuals
    dyn, static = eqx.partition(theta, eqx.is_inexact_array)
    flat, unravel = jax.flatten_util.ravel_pytree(dyn)
    if forward and flat.size <= FORWARD_MAX_TANGENTS:
        return _bwd_forward(x, J, g, forward if callable(forward) else fn, dyn, static, flat, unravel)
    (x1, record), vjp = eqx.filter_vjp(fn, theta, x)
    g_record = _zeros_for_none(g.record, record)
    g_x = jnp.zeros_like(x1) if g.value is None else jnp.reshape(g.value, jnp.shape(x1))
    _, x_extra = vjp((jnp.zeros_like(x1), g_record))  # (∂S/∂x)ᵀ S̄
    w = _adjoint_solve(J, g_x + x_extra)
    return vjp((jnp.reshape(w, jnp.shape(x1)), g_record))[0]


def _adjoint_solve(J, rhs):
    """w = (I − J)⁻ᵀ rhs (lineax LU), shaped like ``rhs``."""
    n = jnp.size(rhs)
    op = lx.MatrixLinearOperator((jnp.eye(n, dtype=J.dtype) - jnp.reshape(J, (n, n))).T)
    return jnp.reshape(lx.linear_solve(op, jnp.ravel(rhs), lx.LU()).value, jnp.shape(rhs))


def _pair(tangent, cotangent):
    """Σ over inexact leaves of <tangent, cotangent> (integer fields, None cotangents: no term)."""
    tl = jax.tree_util.tree_leaves(tangent)  # integer outputs have float0 tangents
    cl = jax.tree_util.tree_leaves(cotangent, is_leaf=lambda v: v is None)
    assert len(tl) == len(cl)
    terms = [jnp.sum(t * c) for t, c in zip(tl, cl)
             if c is not None and t.dtype != jax.dtypes.float0 and jnp.issubdtype(t.dtype, jnp.inexact)]
    return sum(terms, jnp.zeros(()))


def _bwd_forward(x, J, g, fn, dyn, static, flat, unravel):
    """The backward pass by JVPs: one tangent per scalar of x and of θ (see ``forward``)."""
    theta = eqx.combine(dyn, static)
    f_x = lambda v: fn(theta, v)
    f_th = lambda v: fn(eqx.combine(unravel(v), static), x)
    (x1, record) = f_x(x)
    g_record = _zeros_for_none(g.record, record)
    g_x = jnp.zeros_like(x1) if g.value is None else jnp.reshape(g.value, jnp.shape(x1))
    pair = lambda tan: _pair(tan[0], jnp.zeros_like(x1)) + _pair(tan[1], g_record)
    basis_x = jnp.eye(jnp.size(x), dtype=x.dtype).reshape((jnp.size(x),) + jnp.shape(x))
    x_extra = jax.vmap(lambda t: pair(jax.jvp(f_x, (x,), (t,))[1]))(basis_x)  # (∂S/∂x)ᵀ S̄
    w = _adjoint_solve(J, g_x + jnp.reshape(x_extra, jnp.shape(x1)))
    basis_th = jnp.eye(flat.size, dtype=flat.dtype)
    th_bar = jax.vmap(lambda t: (lambda tan: _pair(tan[0], w) + _pair(tan[1], g_record))(
        jax.jvp(f_th, (flat,), (t,))[1]))(basis_th)
    return unravel(th_bar)
