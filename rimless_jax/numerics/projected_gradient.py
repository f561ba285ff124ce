"""Projected gradient descent on a box, with optax steps and projections.

Problem: minimise a smooth f(x) over the box lower ≤ x ≤ upper. In unit-box coordinates
z = (x − lower)/(upper − lower) every variable has the same scale, and one step is

    z⁺ = Π(z − η ∇f(z)),    Π = ``optax.projections.projection_box`` onto [0, 1]ⁿ,

the gradient step being an ``optax.sgd`` update. By default η is chosen by Armijo backtracking
along the projection arc, f(z⁺) ≤ f(z) + 10⁻⁴ ∇f(z)·(z⁺ − z), halving η until it holds and
doubling it after each accepted step. Near an interior minimum the decrease f(z) − f(z⁺)
falls below the round-off of f once |z − z*| ~ √ε, where the test stalls; when a bound L on
the curvature is known, a fixed η = 1/L (``fixed_lr``) needs no function values and converges
to round-off in the gradient instead. z is a first-order (KKT) point of the box problem iff
z = Π(z − ∇f(z)); the loop stops when the projected-gradient norm ‖z − Π(z − ∇f(z))‖∞ is
below a tolerance. An optimum on a bound is reached exactly (the projection lands on it).

The loop runs on the host: each trial is one call of a compiled value-and-gradient, compiled
once per objective (compile time dominates on small machines; the gradient is cheap).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import PyTree

from rimless_jax.errors import RimlessError
from rimless_jax.numerics.types import HostVector, Real, Vector


class BoxResult(eqx.Module):
    """Outcome of :func:`projected_gradient_box`."""

    x: HostVector
    """The last iterate (in the original coordinates)."""
    value: float
    """f(x)."""
    value_start: float
    """f at the (clipped) start."""
    iterations: int
    """Accepted steps."""
    projected_gradient: float
    """‖z − Π(z − ∇f(z))‖∞ in the unit-box coordinates (0 at a KKT point)."""
    converged: bool
    """projected_gradient ≤ max(tol, 1e-8)."""


@functools.lru_cache(maxsize=None)
def _compiled(fun: Callable):
    """Jitted value-and-gradient of ``fun`` in unit-box coordinates, and the projected trial
    step (cached per fun). The line search and callers' grids reuse the value-and-gradient:
    one compile per objective."""
    import optax  # here: the core layers import numerics and need not load optax

    def f(z, lo, span, args):
        return fun(lo + span * z, args)

    @eqx.filter_jit
    def trial(z, g, lr):
        opt = optax.sgd(lr)
        u, _ = opt.update(g, opt.init(z), z)
        return optax.projections.projection_box(optax.apply_updates(z, u), 0.0, 1.0)

    return eqx.filter_jit(jax.value_and_grad(f)), trial


def value_and_grad_at(fun: Callable[[Vector, PyTree], Real], x: Vector, args: PyTree) -> tuple[float, HostVector]:
    """(fun(x, args), ∇fun(x, args)) through the optimiser's compiled function (no new compile).

    Arguments:
        fun: the objective, as given to :func:`projected_gradient_box`.
        x: the point (a 1-D array, or a scalar).
        args: ``fun``'s second argument.

    Returns:
        (value as a float, gradient as a numpy array of x's length).
    """
    x = jnp.atleast_1d(jnp.asarray(x, jnp.float64))
    v, g = _compiled(fun)[0](x, jnp.zeros_like(x), jnp.ones_like(x), args)
    return float(v), np.asarray(g)


def projected_gradient_box(
    fun: Callable[[Vector, PyTree], Real], x0: Vector, lower: Vector, upper: Vector, args: PyTree = None, *,
    tol: float = 1e-10, max_iter: int = 2000, lr0: float = 1.0, fixed_lr: float | None = None,
) -> BoxResult:
    """Minimise a smooth ``fun(x, args)`` over the box [lower, upper] by projected gradient.

    Arguments:
        fun: (x, args) ↦ scalar, x a 1-D array. A module-level function: its compiled form is
            cached per function object.
        x0: the start (clipped into the box).
        lower, upper: the box (finite, lower < upper elementwise).
        args: a pytree of arrays passed to ``fun``.
        tol: stop when the projected-gradient norm (unit-box coordinates) is ≤ tol.
        max_iter: at most this many accepted steps.
        lr0: the first trial step η of the line search.
        fixed_lr: a fixed step η (unit-box coordinates) instead of the line search, e.g. 1/L
            for a curvature bound L of f in those coordinates.

    Returns:
        A :class:`BoxResult` (see module docstring for the method).

    Raises:
        RimlessError: bounds that are not finite with lower < upper.
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    if lo.shape != hi.shape or not np.all(np.isfinite(lo) & np.isfinite(hi) & (hi > lo)):
        raise RimlessError(f"box bounds must be finite with lower < upper elementwise, got {lo.tolist()} and {hi.tolist()}")
    vg, trial = _compiled(fun)
    jlo, span = jnp.asarray(lo), jnp.asarray(hi - lo)
    z = jnp.clip(jnp.asarray((np.asarray(x0, float) - lo) / (hi - lo)), 0.0, 1.0)
    v, g = vg(z, jlo, span, args)
    v_start, lr, k = float(v), lr0 if fixed_lr is None else fixed_lr, 0
    pgn = lambda z, g: float(jnp.max(jnp.abs(z - jnp.clip(z - g, 0.0, 1.0))))
    for k in range(max_iter):
        if pgn(z, g) <= tol:
            break
        while True:
            zn = trial(z, g, jnp.asarray(lr))
            vn, gn = vg(zn, jlo, span, args)
            if fixed_lr is not None or float(vn) <= float(v) + 1e-4 * float(g @ (zn - z)) or lr < 1e-14:
                break
            lr *= 0.5
        if lr < 1e-14:
            break
        z, v, g, lr = zn, vn, gn, lr if fixed_lr is not None else lr * 2.0
    pg = pgn(z, g)
    return BoxResult(x=np.asarray(lo + (hi - lo) * np.asarray(z)), value=float(v), value_start=v_start,
                     iterations=k, projected_gradient=pg, converged=pg <= max(tol, 1e-8))
