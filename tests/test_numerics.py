"""Tests for rimless_jax.numerics: bisection and implicit roots, fixed-point IFT, quadrature,
safe square roots, projected gradient on a box."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.errors import RimlessError
from rimless_jax.numerics import (
    FixedPoint,
    bisect,
    bisection_root,
    fixed_point,
    gauss_legendre,
    projected_gradient_box,
    safe_sqrt,
)


def test_bisect_keeps_the_predicate_at_the_upper_end_to_round_off():
    a, b = bisect(lambda x: x * x > 2.0, jnp.asarray(0.0), jnp.asarray(2.0), steps=60)
    assert float(b) ** 2 > 2.0 >= float(a) ** 2
    assert float(b) == np.nextafter(float(a), 3.0) and abs(float(b) - math.sqrt(2)) <= 4.5e-16
    # vmap over brackets: every lane does the same 60 halvings
    c = jnp.array([1.0, 2.0, 3.0])
    _, bs = jax.vmap(lambda t: bisect(lambda x: x * x > t, jnp.asarray(0.0), jnp.asarray(2.0), steps=60))(c)
    np.testing.assert_allclose(np.asarray(bs), np.sqrt([1.0, 2.0, 3.0]), rtol=1e-15)


def test_bisection_root_has_implicit_derivatives_in_both_modes():
    root = lambda c: bisection_root(lambda x, a: x**3 - a, 0.0, 3.0, c, steps=60)
    c = 2.0
    exact = 1.0 / (3.0 * c ** (2.0 / 3.0))  # d c^(1/3)/dc
    assert float(root(c)) == pytest.approx(c ** (1 / 3), abs=1e-15)
    assert float(jax.grad(root)(c)) == pytest.approx(exact, rel=1e-12)
    assert float(jax.jvp(root, (c,), (1.0,))[1]) == pytest.approx(exact, rel=1e-12)
    # closed-over arrays are differentiated too; a flat fn gives a zero (not NaN) derivative
    closed = lambda k: bisection_root(lambda x, _: x - k, 0.0, 3.0, None, steps=60)
    assert float(jax.grad(closed)(1.5)) == pytest.approx(1.0, rel=1e-12)
    flat = jax.grad(lambda a: bisection_root(lambda x, b: 1.0 + 0.0 * x * b, 0.0, 3.0, a, steps=60))(1.0)
    assert float(flat) == 0.0
    np.testing.assert_allclose(np.asarray(jax.jit(jax.vmap(jax.grad(root)))(jnp.array([1.0, 8.0]))),
                               [1 / 3, 1 / 12], rtol=1e-12)


def _affine(theta, x):
    """P(x, θ) = A x + θ₀ b with a record S = θ₁ · Σx²."""
    A = jnp.array([[0.5, 0.1], [-0.2, 0.3]])
    return A @ x + theta[0] * jnp.array([1.0, 2.0]), theta[1] * jnp.sum(x**2)


def _affine_solve(theta, _):
    A = jnp.array([[0.5, 0.1], [-0.2, 0.3]])
    x = jnp.linalg.solve(jnp.eye(2) - A, theta[0] * jnp.array([1.0, 2.0]))
    return FixedPoint(value=x, record=_affine(theta, x)[1], jacobian=A, stats=jnp.asarray(0))


def test_fixed_point_vjp_covers_value_and_record():
    theta = (jnp.asarray(0.7), jnp.asarray(1.3))

    def loss(th, solver):
        fp = solver(th)
        return fp.value @ jnp.array([0.4, -1.1]) + 2.0 * fp.record

    via_ift = jax.grad(lambda th: loss(th, lambda t: fixed_point(_affine, _affine_solve, t, None)))(theta)
    direct = jax.grad(lambda th: loss(th, lambda t: _affine_solve(t, None)))(theta)  # differentiate the closed form
    for g, h in zip(via_ift, direct):
        assert float(g) == pytest.approx(float(h), rel=1e-12)
    # a raw Python float under an eager grad is differentiated too (not a silent 0)
    g0 = jax.grad(lambda t0: fixed_point(_affine, _affine_solve, (t0, 1.3), None).value[0])(0.7)
    assert float(g0) == pytest.approx(float(jnp.linalg.solve(jnp.eye(2) - jnp.array([[0.5, 0.1], [-0.2, 0.3]]),
                                                               jnp.array([1.0, 2.0]))[0]), rel=1e-12)


def test_gauss_legendre_and_safe_sqrt():
    assert float(gauss_legendre(jnp.cos, 0.0, 1.0, 16)) == pytest.approx(math.sin(1.0), rel=1e-15)
    assert float(jax.grad(lambda b: gauss_legendre(jnp.exp, 0.0, b, 16))(0.5)) == pytest.approx(math.exp(0.5), rel=1e-14)
    assert float(safe_sqrt(4.0)) == 2.0 and float(safe_sqrt(-1.0)) == 0.0
    assert float(jax.grad(safe_sqrt)(0.0)) == 0.0 and float(jax.grad(safe_sqrt)(-1.0)) == 0.0


def _quadratic(x, c):
    return jnp.sum((x - c) ** 2 * jnp.array([1.0, 10.0]))


def test_projected_gradient_box_on_a_known_problem():
    # minimiser of the unconstrained problem (0.5, 2) with the box [0,1]x[0,1]: (0.5, 1)
    r = projected_gradient_box(_quadratic, [0.9, 0.1], [0.0, 0.0], [1.0, 1.0], jnp.array([0.5, 2.0]))
    np.testing.assert_allclose(r.x, [0.5, 1.0], atol=1e-9)
    assert r.converged and r.projected_gradient <= 1e-10
    with pytest.raises(RimlessError, match="lower < upper"):
        projected_gradient_box(_quadratic, [0.5], [1.0], [0.0], jnp.array([0.0]))
    # fixed step 1/L (L = 20, the largest curvature): no line search, to round-off
    r = projected_gradient_box(_quadratic, [0.9, 0.1], [0.0, 0.0], [1.0, 1.0], jnp.array([0.5, 2.0]),
                               tol=0.0, max_iter=400, fixed_lr=1.0 / 20.0)
    np.testing.assert_allclose(r.x, [0.5, 1.0], rtol=0, atol=1e-15)


def test_constant_like_is_the_constant_batched_with_its_probe():
    """``constant_like``: the value (shape, dtype) whatever x is (NaN included), a zero derivative,
    and batched under vmap wherever x is (``out_axes=None`` refuses a batched output), which a
    plain constant is not: the loop carries it starts are batched from the first pass."""
    from rimless_jax.numerics import constant_like

    xs = jnp.asarray([0.3, jnp.nan, -jnp.inf, 1e300])
    out = jax.vmap(lambda x: constant_like(x, 2.5, (2, 3), jnp.float64))(xs)
    assert out.shape == (4, 2, 3) and out.dtype == jnp.float64 and np.all(np.asarray(out) == 2.5)
    ints = jax.vmap(lambda x: constant_like(x, -1, (3,), jnp.int32))(xs)
    assert ints.dtype == jnp.int32 and np.all(np.asarray(ints) == -1)
    assert float(jax.grad(lambda x: constant_like(x, 7.0) * x)(jnp.asarray(2.0))) == 7.0  # d/dx (7 x): no term from the probe
    assert float(jax.jacfwd(lambda x: constant_like(x, 1.0))(jnp.asarray(1.0))) == 0.0
    jax.vmap(lambda x: jnp.zeros(()), out_axes=None)(xs)  # a plain constant stays unbatched
    with pytest.raises(ValueError):
        jax.vmap(lambda x: constant_like(x, 0.0), out_axes=None)(xs)
    # with a tangent: the same value, a zero derivative (finite for non-finite x too)
    for x in (2.0, -3.0, jnp.nan, jnp.inf):
        v, t = jax.jvp(lambda u: constant_like(u, 1.5, (2,), jnp.float64, tangent=True), (jnp.asarray(x),),
                       (jnp.asarray(1.0),))
        assert np.all(np.asarray(v) == 1.5) and np.all(np.asarray(t) == 0.0)
        assert float(jax.grad(lambda u: jnp.sum(constant_like(u, 1.5, (2,), jnp.float64, tangent=True)))(jnp.asarray(x))) == 0.0
    # ... whatever flows in: a NaN or inf cotangent, an inf tangent, x = 1e300 (0·x would give NaN)
    f = lambda u: constant_like(u, 1.5, (2,), jnp.float64, tangent=True)
    for x in (1e300, 2.0, jnp.nan):
        _, pull = jax.vjp(f, jnp.asarray(x))
        for ct in (jnp.nan, jnp.inf):
            assert float(pull(jnp.full(2, ct))[0]) == 0.0
        assert np.all(np.asarray(jax.jvp(f, (jnp.asarray(x),), (jnp.asarray(jnp.inf),))[1]) == 0.0)
    # and it is a tangent, not the symbolic zero of a constant: the JVP's tangent output is computed
    # from the input tangent (an equation reads it), which it is not without ``tangent``
    def reads_tangent(fn):
        jaxpr = jax.make_jaxpr(lambda x, t: jax.jvp(fn, (x,), (t,))[1])(2.0, 1.0).jaxpr
        seen = {jaxpr.invars[1]}  # variables computed from the input tangent
        for eqn in jaxpr.eqns:
            if any(v in seen for v in eqn.invars if hasattr(v, "aval") and not hasattr(v, "val")):
                seen.update(eqn.outvars)
        return jaxpr.outvars[0] in seen

    assert reads_tangent(f) and not reads_tangent(lambda u: constant_like(u, 1.5, (2,), jnp.float64))
