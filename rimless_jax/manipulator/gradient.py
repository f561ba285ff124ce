"""Gradient-based cross-check of the SOS optima (optax over the design, JAX metrics).

The scalarised objective of (3.9) is evaluated on a sampled workspace instead of by SOS::

    f(a) = γ (c1 a1 + c2 a2) + (1 - γ) (max_k λ_max(M(a; θ_k)) - min_k λ_min(M(a; θ_k)))

and minimised by projected gradient descent (``optax.sgd``) over the design polytope of :class:`DesignBounds` (Euclidean
projection by bisection on the multiplier of the sum constraint).  The max/min make f
nonsmooth, so the step size decays geometrically and the best iterate is kept.  Agreement with
the SOS design is the check: SOS gives the global optimum of the certified problem, this gives
a local optimum of the sampled one (f is convex here, so they must coincide).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from rimless_jax.errors import RimlessError
from rimless_jax.manipulator.design import DesignBounds
from rimless_jax.manipulator.kinematics import Masses, manipulability_numeric
from rimless_jax.manipulator.workspace import Workspace
from rimless_jax.model.types import DesignVector
from rimless_jax.numerics import bisect

__all__ = ["GradientResult", "gradient_design", "sampled_objective", "project_design"]


@dataclass(frozen=True)
class GradientResult:
    """The best iterate of :func:`gradient_design`."""

    gamma: float
    """The weight γ of (3.9)."""
    l1: float
    """First link length [m]."""
    l2: float
    """Second link length [m]."""
    objective: float
    """f(a) of the sampled scalarised objective at the design."""
    steps: int
    """SGD steps run."""


def project_design(v: DesignVector, bounds: DesignBounds, iters: int = 80) -> DesignVector:
    """Euclidean projection of ``a`` onto ``{lo <= a_i <= hi, smin <= a1 + a2 <= smax}``.

    KKT: ``a = clip(v - μ, lo, hi)`` with μ = 0 if the sum is in range, else the μ (found by
    bisection) that puts the sum on the violated bound.

    Arguments:
        v: a point a = (a1, a2) = (l1², l2²) [m²] (traceable).
        bounds: the design polytope (Table 3.2): lo = l_min², hi = l_max².
        iters: bisection halvings for μ.

    Returns:
        The projected design (a1, a2) [m²].
    """
    lo, hi = bounds.l_min**2, bounds.l_max**2

    def clipped_sum(mu: jnp.ndarray) -> jnp.ndarray:
        return jnp.sum(jnp.clip(v - mu, lo, hi))

    s0 = clipped_sum(0.0)
    target = jnp.clip(s0, bounds.sum_sq_min, bounds.sum_sq_max)
    span = jnp.max(jnp.abs(v)) + hi + 1.0
    # clipped_sum is nonincreasing in μ: the bracket's upper end keeps clipped_sum ≤ target
    a, b = bisect(lambda mu: clipped_sum(mu) <= target, -span, span, steps=iters)
    mu = jnp.where(s0 == target, 0.0, 0.5 * (a + b))
    return jnp.clip(v - mu, lo, hi)


def sampled_objective(
    gamma: float, masses: Masses = Masses(), workspace: Workspace = Workspace(), n: int = 41
):
    """``f(a)`` of the module docstring as a jittable function of ``a = (l1², l2²)``.

    Arguments:
        gamma: the weight γ ∈ [0, 1] of (3.9).
        masses: link masses and inertias (the trace coefficients c1, c2 of eq. 3.4).
        workspace: W, sampled on an ``n × n`` grid.
        n: grid points per axis.

    Returns:
        f: (a1, a2) [m²] ↦ γ (c1 a1 + c2 a2) + (1 − γ)(max λ_max(M) − min λ_min(M)), a scalar.
    """
    th1, th2 = (jnp.asarray(v) for v in workspace.sample(n))
    _, c1, c2 = masses.trace_coefficients()

    def f(a: jnp.ndarray) -> jnp.ndarray:
        m = manipulability_numeric(th1, th2, jnp.sqrt(a[0]), jnp.sqrt(a[1]))
        # closed-form 2×2 eigenvalues (smooth wherever they are distinct, as here)
        half_tr = 0.5 * (m[:, 0, 0] + m[:, 1, 1])
        rad = jnp.sqrt(0.25 * (m[:, 0, 0] - m[:, 1, 1]) ** 2 + m[:, 0, 1] ** 2)
        spread = jnp.max(half_tr + rad) - jnp.min(half_tr - rad)
        return gamma * (c1 * a[0] + c2 * a[1]) + (1.0 - gamma) * spread

    return f


def gradient_design(
    gamma: float,
    bounds: DesignBounds = DesignBounds(),
    masses: Masses = Masses(),
    workspace: Workspace = Workspace(),
    *,
    n: int = 41,
    steps: int = 3000,
    lr: float = 2e-2,
    final_lr: float = 1e-7,
    start: tuple[float, float] | None = None,
) -> GradientResult:
    """Projected-gradient minimiser of the sampled scalarised objective (3.9) at weight ``gamma``.

    Plain SGD, not Adam: Adam's per-coordinate normalisation moves both ``a_i`` by the same
    step, which the projection onto ``a1 + a2 = const`` then cancels.

    Arguments:
        gamma: the weight γ ∈ [0, 1].
        bounds: the design polytope (Table 3.2).
        masses: link masses and inertias.
        workspace: W.
        n: grid points per axis of the sampled workspace.
        steps: SGD steps.
        lr: first step size (decays geometrically to ``final_lr``).
        final_lr: last step size.
        start: (a1, a2) [m²] to start from; None: (l_max², l_min²).

    Returns:
        The :class:`GradientResult` of the best iterate.

    Raises:
        RimlessError: γ outside [0, 1], or an empty design set.
    """
    if not 0.0 <= gamma <= 1.0:
        raise RimlessError(f"gamma = {gamma}: must lie in [0, 1]")
    if not bounds.consistent():
        raise RimlessError(f"design bounds infeasible: no design has {bounds.describe()}")
    f = sampled_objective(gamma, masses, workspace, n)
    sched = optax.exponential_decay(lr, steps, final_lr / lr)
    opt = optax.sgd(sched)
    a0 = jnp.asarray(start if start is not None else (bounds.l_max**2, bounds.l_min**2), dtype=jnp.float64)
    a0 = project_design(a0, bounds)
    grad = jax.value_and_grad(f)

    def step(carry, _):
        a, state, best_a, best_f = carry
        val, g = grad(a)
        better = val < best_f
        best_a = jnp.where(better, a, best_a)
        best_f = jnp.where(better, val, best_f)
        upd, state = opt.update(g, state, a)
        a = project_design(optax.apply_updates(a, upd), bounds)
        return (a, state, best_a, best_f), None

    init = (a0, opt.init(a0), a0, jnp.inf)
    (a, _, best_a, best_f), _ = jax.jit(lambda c: jax.lax.scan(step, c, None, length=steps))(init)
    fa = f(a)
    if fa < best_f:
        best_a, best_f = a, fa
    best_a = np.asarray(best_a)
    return GradientResult(gamma, float(np.sqrt(best_a[0])), float(np.sqrt(best_a[1])), float(best_f), steps)
