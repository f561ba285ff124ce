"""Taylor coefficients of scalar JAX functions, the polynomial models the SOS programs reason about (eq. 12).

Taylor-mode AD (``jax.experimental.jet``): one pass, cost linear in the degree. Nested
``jax.grad`` gives the same numbers (tested) but its compile time grows exponentially with the
degree (64 s at degree 6 for the closed-form DT map, against 3.6 s for jet: benchmarks/bench_taylor.py); it is the fallback
for primitives jet has no rule for (e.g. ``asin``, which ``poincare.exact.apex_angle`` therefore
writes as ``atan2``).
Neither goes through the integrated ``poincare_map`` of the time engine: its diffrax while loop
is reverse-differentiable once (checkpointed adjoint), a second reverse pass raises
"Reverse-mode differentiation does not work for lax.while_loop", forward mode needs
``SolverConfig(autodiff="forward")`` (diffrax's ForwardMode, then no reverse mode), and Taylor
mode (``jax.experimental.jet``) fails at the events.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.model.types import PolyCoefficients, Scalar, SeriesCoefficients

__all__ = ["taylor_coefficients", "taylor_jet"]

_log = logging.getLogger(__name__)


def taylor_coefficients(f: Callable[[Scalar], Scalar], degree: int, at: float = 0.0) -> PolyCoefficients:
    """Ascending Taylor coefficients f^(k)(at)/k!, k ≤ degree, of a pure scalar JAX function.

    Compiled :func:`taylor_jet`; nested ``jax.grad`` where a primitive has no jet rule
    (module docstring).

    Arguments:
        f: a pure scalar function of one scalar (traceable).
        degree: the highest order k.
        at: the expansion point.

    Returns:
        (degree + 1,) float64 numpy array.
    """
    at = jnp.asarray(at, jnp.float64)
    try:
        return np.asarray(_taylor_jit(f, int(degree), at))
    except (KeyError, NotImplementedError) as err:  # a primitive without a jet rule (e.g. asin)
        _log.debug("taylor_coefficients: no Taylor-mode rule (%s: %s); nested jax.grad instead",
                   type(err).__name__, err)
        return np.asarray(_nested_grad_jit(f, int(degree), at))


def _nested_grad(f, degree: int, at):
    fs = [f]
    for _ in range(degree):
        fs.append(jax.grad(fs[-1]))
    fact = jnp.array([math.factorial(k) for k in range(degree + 1)], jnp.float64)
    return jnp.stack([g(at) for g in fs]) / fact


_nested_grad_jit = eqx.filter_jit(_nested_grad)


def taylor_jet(f: Callable[[Scalar], Scalar], degree: int, at: Scalar) -> SeriesCoefficients:
    """Ascending Taylor coefficients f^(k)(at)/k!, k ≤ degree, by one ``jet`` pass (traceable).

    For use inside ``jit``/``vmap`` (the CT sections); :func:`taylor_coefficients` is the
    compiled, numpy-returning form with the nested-grad fallback.

    Arguments:
        f: a pure scalar function of one scalar.
        degree: the highest order k (static).
        at: the expansion point (a scalar array).

    Returns:
        (degree + 1,) array.
    """
    from jax.experimental import jet

    if degree == 0:
        return jnp.atleast_1d(f(at))
    one = jnp.ones_like(at)
    series = ((one,) + (jnp.zeros_like(at),) * (degree - 1),)
    y0, ys = jet.jet(f, (at,), series)
    fact = jnp.array([math.factorial(k) for k in range(1, degree + 1)], jnp.float64)
    return jnp.concatenate([jnp.atleast_1d(y0), jnp.stack(ys) / fact])


_taylor_jit = eqx.filter_jit(taylor_jet)
