"""Model layer against independent truth: Lagrangian mechanics and momentum laws."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rimless_jax import RimlessError
from rimless_jax.model import (
    WheelParams,
    check_torso_angle,
    coriolis_matrix,
    coriolis_vector,
    full_dynamics,
    holding_torque,
    impact_map,
    reduced_dynamics,
    reduced_first_integral_potential,
    reduced_gravity,
    reduced_impact_map,
    reduced_mass,
    total_energy,
    with_fields,
)
from rimless_jax.model.reference import angular_momenta, euler_lagrange_accelerations
from rimless_jax.simulate import SolverConfig, ZeroTorque, full_system, integrate_swing

params_st = st.builds(
    lambda **kw: WheelParams(**kw),
    l1=st.floats(0.1, 1.0),
    l2=st.floats(0.0, 0.5),
    m1=st.floats(0.5, 5.0),
    m2=st.floats(0.0, 5.0),
    I1=st.floats(0.0, 0.2),
    I2=st.floats(0.0, 0.1),
    slope=st.floats(-0.2, 0.2),
    n_spokes=st.sampled_from([8, 10]),
)


def _with_torso_inertia(p):
    """The full model needs I2 + m2 l2² > 0 (a torso with no inertia has no dynamics)."""
    return with_fields(p, I2=jnp.asarray(0.01)) if float(p.I2 + p.m2 * p.l2**2) < 1e-6 else p


@settings(max_examples=15, deadline=None)
@given(p=params_st, x=st.lists(st.floats(-2.0, 2.0), min_size=4, max_size=4), u=st.floats(-5, 5))
def test_equations_of_motion_equal_euler_lagrange(p, x, u):
    p = _with_torso_inertia(p)
    x = jnp.array(x)
    u = jnp.asarray(u)  # arrays, not Python floats: filter_jit would make floats static
    qdd = eqx.filter_jit(euler_lagrange_accelerations)(x[:2], x[2:], u, p)
    np.testing.assert_allclose(eqx.filter_jit(full_dynamics)(x, u, p)[2:], qdd, rtol=1e-10, atol=1e-10)
    # full_dynamics forms C q̇ elementwise (coriolis_vector): the matrix of eq. (1) times q̇
    np.testing.assert_allclose(coriolis_vector(x[:2], x[2:], p), coriolis_matrix(x[:2], x[2:], p) @ x[2:],
                               rtol=1e-15, atol=0)


@settings(max_examples=15, deadline=None)
@given(p=params_st, th=st.floats(-0.3, 0.3), phi=st.floats(0.0, 1.5), thd=st.floats(-3, 3))
def test_reduced_model_is_full_model_with_torso_locked(p, th, phi, thd):
    """Eq. (2): with the holding torque, the full model keeps φ̈ = 0 and gives the same θ̈."""
    p = _with_torso_inertia(p)

    @eqx.filter_jit
    def both(x2, phi, p):
        u = holding_torque(x2, phi, p)
        return full_dynamics(jnp.array([x2[0], phi, x2[1], 0.0]), u, p), reduced_dynamics(x2, phi, p)

    xf, xr = both(jnp.array([th, thd]), jnp.asarray(phi), p)
    np.testing.assert_allclose(xf[3], 0.0, atol=1e-9)
    np.testing.assert_allclose(xf[2], xr[1], rtol=1e-10, atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(p=params_st, th=st.floats(-0.5, 0.5), phi=st.floats(0.0, 1.5))
def test_first_integral_potential_derivative(p, th, phi):
    """W'(θ) = m̃ g̃: the closed form of the reduced first integral."""
    dW, mg = eqx.filter_jit(
        lambda th, phi, p: (
            jax.grad(reduced_first_integral_potential)(th, phi, p),
            reduced_mass(th, phi, p) * reduced_gravity(th, phi, p),
        )
    )(jnp.asarray(th), jnp.asarray(phi), p)
    np.testing.assert_allclose(dW, mg, rtol=1e-10, atol=1e-10)


def test_unforced_full_model_conserves_energy(params):
    """Total energy of the unforced swing is conserved to ≤ 1e-9 relative."""
    sys = full_system(ZeroTorque(), params)
    x0 = jnp.array([0.2, 0.6, -1.5, 0.8])
    res = jax.jit(lambda x: integrate_swing(sys, x, jnp.zeros(()), False, SolverConfig()))(x0)
    assert int(res.status) == 0 and float(res.duration) > 0.05
    np.testing.assert_allclose(float(res.x_end[0]), -params.alpha, atol=1e-12)  # heel-strike located
    E0, E1 = total_energy(x0, params), total_energy(res.x_end, params)
    assert abs(float(E1 - E0)) <= 1e-9 * abs(float(E0))


@settings(max_examples=15, deadline=None)
@given(p=params_st, phi=st.floats(0.0, 1.5), thd=st.floats(-4, -0.1), phd=st.floats(-3, 3))
def test_full_impact_conserves_the_two_momenta(p, phi, thd, phd):
    """Eq. (3) against §2.2's laws: post-impact velocities solved from the momenta."""
    p = _with_torso_inertia(p)

    @eqx.filter_jit
    def check(x_minus, p):
        a = p.alpha
        h_minus = angular_momenta(x_minus, jnp.array([2 * p.l1 * jnp.sin(a), 0.0]), p)
        # momenta after impact, about the new stance foot (origin of the new terrain frame),
        # are affine in (θ̇⁺, φ̇⁺): solve for them.
        lin = lambda v: angular_momenta(jnp.array([a, x_minus[1], v[0], v[1]]), jnp.zeros(2), p)
        A = jax.jacfwd(lin)(jnp.zeros(2))
        v_plus = jnp.linalg.solve(A, h_minus - lin(jnp.zeros(2)))
        K = lambda x: total_energy(x, p) - total_energy(x.at[2:].set(0.0), p)
        x_plus = impact_map(x_minus, p)
        return x_plus, v_plus, K(x_minus), K(x_plus)

    x_plus, v_plus, K_minus, K_plus = check(jnp.array([-p.alpha, phi, thd, phd]), p)
    np.testing.assert_allclose(x_plus[2:], v_plus, rtol=1e-9, atol=1e-9)
    assert float(x_plus[0]) == pytest.approx(p.alpha) and float(x_plus[1]) == phi
    assert float(K_plus) <= float(K_minus) * (1 + 1e-12)


@settings(max_examples=15, deadline=None)
@given(p=params_st, phi=st.floats(0.0, 1.5), thd=st.floats(-4, -0.1))
def test_reduced_impact_conserves_momentum_about_new_foot(p, phi, thd):
    """Eq. (4b): with the torso locked (φ̇ = 0) only the total momentum law applies."""

    @eqx.filter_jit
    def check(phi, thd, p):
        a = p.alpha
        h_minus = angular_momenta(jnp.array([-a, phi, thd, 0.0]), jnp.array([2 * p.l1 * jnp.sin(a), 0.0]), p)[0]
        per_unit = angular_momenta(jnp.array([a, phi, 1.0, 0.0]), jnp.zeros(2), p)[0]
        return h_minus, per_unit, reduced_impact_map(jnp.array([-a, thd]), phi, p)

    h_minus, per_unit, (th_plus, thd_plus) = check(jnp.asarray(phi), jnp.asarray(thd), p)
    a = p.alpha
    np.testing.assert_allclose(thd_plus, h_minus / per_unit, rtol=1e-10)
    assert float(th_plus) == pytest.approx(a)
    # No energy bound here: holding φ̇ ≡ 0 through the impact takes an impulsive motor torque,
    # which can do work (|θ̇| may grow when l2 is comparable to l1). The free full-model
    # impact above is the one whose kinetic energy cannot increase.


@pytest.mark.parametrize(
    "field,value,needle",
    [
        ("m1", 0.0, "m1 must be > 0"),
        ("m2", -1.0, "m2 must be >= 0"),
        ("l1", -0.1, "l1 must be > 0"),
        ("l2", -0.1, "l2 must be >= 0"),
        ("I1", -1.0, "I1 must be >= 0"),
        ("I2", -1.0, "I2 must be >= 0"),
        ("g", 0.0, "g must be > 0"),
        ("slope", 0.4, "slope must satisfy |slope| < alpha"),
        ("n_spokes", 2, "n_spokes must be an integer >= 3"),
        ("n_spokes", 4.5, "n_spokes must be an integer >= 3"),
    ],
)
def test_invalid_parameters_name_the_field(field, value, needle):
    with pytest.raises(RimlessError, match=needle.replace("|", r"\|")):
        WheelParams(**{field: value})


def test_passive_wheel_allowed_and_torso_range_checked(params):
    WheelParams(m2=0.0)  # the classic rimless wheel is a valid model (reduced model)
    with pytest.raises(RimlessError, match="I2 \\+ m2 l2"):
        full_system(ZeroTorque(), WheelParams(m2=0.0, I2=0.0))
    with pytest.raises(RimlessError, match="outside"):
        check_torso_angle(math.pi / 2 + 0.1, params)
    check_torso_angle(math.pi / 2 + 0.1, params, allow_outside=True)
    with pytest.raises(RimlessError, match="unknown parameter"):
        with_fields(params, l3=1.0)


def test_params_are_a_differentiable_pytree(params):
    """Gradients flow through every continuous field (mechanism design needs this), and each
    equals the central difference in that field (one jitted call: the gradient and the 2 × 8
    shifted evaluations, batched)."""
    names = ("l1", "l2", "m1", "m2", "I1", "I2", "g", "slope")
    x = jnp.array([0.1, 0.4, -1.0, 0.2])
    f = lambda p: full_dynamics(x, jnp.asarray(0.3), p)[2]
    shifted = lambda d: f(eqx.tree_at(lambda p: [getattr(p, n) for n in names], params,
                                      [getattr(params, n) + d[i] for i, n in enumerate(names)]))
    h = 1e-6 * np.array([max(1.0, abs(float(getattr(params, n)))) for n in names])
    steps = jnp.asarray(np.concatenate([np.diag(h), -np.diag(h)]))
    g, fs = jax.jit(lambda s: (jax.grad(f)(params), jax.vmap(shifted)(s)))(steps)
    fd = (np.asarray(fs[:8]) - np.asarray(fs[8:])) / (2 * h)
    grad = np.array([float(getattr(g, n)) for n in names])
    np.testing.assert_allclose(grad, fd, rtol=1e-7, atol=1e-7 * max(1.0, float(np.max(np.abs(fd)))))
    assert float(g.l1) != 0.0 and float(g.m2) != 0.0
