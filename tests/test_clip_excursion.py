"""A torso reference that enters its clip and leaves it again within one integration step.

Found on 2026-12-21 (``benchmarks/check_full_roa_steps.py``'s largest one-step error): from the
section state y0 below, PFL tracking the CT reference (k_p = 100, k_d = 20) reaches the clip at
θ ≈ −0.1018 and leaves it at θ ≈ −0.1196 before heel-strike. The θ engine's kink location then
failed twice: its Hermite root stuck at the step's start (plain Newton from the secant stepped
away from a root of an interpolant that still climbs there), and a pair of zeros inside one
step kept the end signs and was not seen (the step ran on the wrong branch); the time engine's
kink event missed the zero too (its root find started past the excursion's turn). Truth: scipy's
DOP853 with the switching function as an event, on the library's own vector field.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rimless_jax.control import design_ct
from rimless_jax.control.closed_loop import full_closed_loop, make_reference
from rimless_jax.model import WheelParams
from rimless_jax.numerics.hermite import hermite, hermite_dip, hermite_first_root, hermite_last_root, hermite_root
from rimless_jax.simulate import SolverConfig, integrate_swing
from rimless_jax.simulate.theta import integrate_swing_theta

PHI0 = math.radians(18.26)
Y0 = (0.5352166300, -1.7100964600, 0.1951583300)  # (φ, θ̇, φ̇) at θ = 0


def _cubic(e0, e1, d0, d1):
    """numpy's power-basis coefficients (highest first) of the Hermite interpolant."""
    return [2 * e0 + d0 - 2 * e1 + d1, -3 * e0 - 2 * d0 + 3 * e1 - d1, d0, e0]


def _real_roots(coef, lo, hi):
    r = np.roots(coef)
    r = np.real(r[np.abs(np.imag(r)) < 1e-9])
    return np.sort(r[(r >= lo - 1e-12) & (r <= hi + 1e-12)])


def test_hermite_roots_against_numpy():
    rng = np.random.default_rng(3)
    for _ in range(300):
        e0, e1 = -abs(rng.normal()), abs(rng.normal())
        d0, d1 = rng.normal(size=2) * 3
        s = float(hermite_root(*(jnp.float64(v) for v in (e0, e1, d0, d1))))
        assert abs(float(hermite(s, e0, e1, d0, d1)[0])) < 1e-12
        assert np.min(np.abs(_real_roots(_cubic(e0, e1, d0, d1), 0, 1) - s)) < 1e-9
    # a dip: positive ends, two zeros inside; and three zeros (negative end), where the bracketed
    # root of the sign change need not be the first: the first one is found in both
    for e0, e1, d0, d1, n_roots in ((0.1, 0.05, -1.0, 0.8, 2), _three_roots(0.2, 0.5, 0.8) + (3,)):
        dip, at = hermite_dip(*(jnp.float64(v) for v in (e0, e1, d0, d1)))
        roots = _real_roots(_cubic(e0, e1, d0, d1), 0, 1)
        assert bool(dip) and len(roots) == n_roots and roots[0] < float(at) < roots[1]
        first = float(hermite_first_root(*(jnp.float64(v) for v in (e0, e1, d0, d1)), at))
        assert abs(first - roots[0]) < 1e-10
    # positive ends and no dip; a start below zero is no dip either
    assert not bool(hermite_dip(*(jnp.float64(v) for v in (0.1, 0.05, -0.1, 0.1)))[0])
    assert not bool(hermite_dip(*(jnp.float64(v) for v in (-0.1, 0.05, 1.0, 0.1)))[0])
    # from a zero (a located kink) up and back across: the root past the extremum; a step that
    # leaves the zero towards the end's sign has none
    e0, e1, d0, d1 = 0.0, -0.2, 1.0, -1.5
    last, found, at = hermite_last_root(*(jnp.float64(v) for v in (e0, e1, d0, d1)))
    roots = _real_roots(_cubic(e0, e1, d0, d1), 1e-6, 1)
    assert bool(found) and 0.0 < float(at) < roots[-1] and abs(float(last) - roots[-1]) < 1e-10
    assert not bool(hermite_last_root(*(jnp.float64(v) for v in (0.0, -0.2, -1.0, 0.5)))[1])
    # values only, but never NaN: non-finite inputs give a point of the bracket
    for bad in (np.nan, -np.inf):
        assert 0.0 <= float(hermite_root(jnp.float64(bad), jnp.float64(1.0), jnp.float64(0.0), jnp.float64(0.0))) <= 1.0
        assert np.isfinite(float(hermite_last_root(jnp.float64(0.0), jnp.float64(-1.0), jnp.float64(bad),
                                                   jnp.float64(0.0))[0]))
    for bad in (np.nan, np.inf, -np.inf):  # a non-finite end value is no dip, and the root stays in [0, 1]
        dip, at = hermite_dip(jnp.float64(0.1), jnp.float64(bad), jnp.float64(-1.0), jnp.float64(0.5))
        assert not bool(dip)
        assert 0.0 <= float(hermite_first_root(jnp.float64(0.1), jnp.float64(bad), jnp.float64(-1.0),
                                               jnp.float64(0.5), at)) <= 1.0


def _three_roots(r1, r2, r3):
    """(e0, e1, d0, d1) of −(σ − r1)(σ − r2)(σ − r3): positive at 0, negative at 1."""
    p = -np.poly([r1, r2, r3])  # highest first: a σ³ + b σ² + c σ + d
    value = lambda x: np.polyval(p, x)
    slope = lambda x: np.polyval(np.polyder(p), x)
    return value(0.0), value(1.0), slope(0.0), slope(1.0)


@pytest.fixture(scope="module")
def excursion():
    p = WheelParams()
    system = full_closed_loop(make_reference("ct", PHI0, ct=design_ct(p, PHI0)), p, kp=100.0, kd=20.0)
    x0 = jnp.array((0.0,) + Y0)
    ctx = system.policy.at_section(x0)
    f = jax.jit(lambda x: system.vector_field(x, ctx))
    s = jax.jit(lambda x: system.switching(x, ctx))
    heel = lambda t, x: x[0] + float(p.alpha)
    heel.terminal, heel.direction = True, -1
    switch = lambda t, x: float(s(jnp.asarray(x)))
    sol = solve_ivp(lambda t, x: np.asarray(f(jnp.asarray(x))), (0.0, 1.0), np.asarray(x0), method="DOP853",
                    rtol=1e-12, atol=1e-12, events=[heel, switch], max_step=1e-3)
    return p, system, x0, ctx, sol


def test_the_reference_enters_and_leaves_the_clip_before_heel_strike(excursion):
    p, *_, sol = excursion
    zeros = sol.t_events[1]
    assert len(sol.t_events[0]) == 1 and len(zeros) == 2 and zeros[1] - zeros[0] < 0.01  # s, within 10 ms
    # the cases below: with 10 steps both zeros lie inside one step (the dip path), with 12 a node
    # lies between them (a located kink, then the next zero bracketed past the extremum)
    cell = lambda n: np.floor(-sol.y_events[1][:, 0] / (float(p.alpha) / n)).astype(int)
    assert cell(10)[0] == cell(10)[1] and cell(12)[1] == cell(12)[0] + 1


@pytest.mark.parametrize("steps", [8, 10, 12, 16, 32])
def test_theta_engine_follows_the_clip_excursion(excursion, steps):
    # 10 steps: both zeros inside one step (a dip); 12: a node between them; 32: two nodes
    p, system, x0, ctx, sol = excursion
    r = integrate_swing_theta(system, x0, ctx, -p.alpha, SolverConfig(engine="theta", theta_steps=steps))
    assert int(r.status) == 0
    np.testing.assert_allclose(np.asarray(r.x_end), sol.y_events[0][0], atol=1e-8, rtol=0)
    assert abs(float(r.duration) - sol.t_events[0][0]) < 1e-9


def test_theta_engine_derivative_through_the_dip(excursion):
    """jacfwd of the phase map through the two kinks located in one step (10 steps) against central
    differences of the same map: the kinks' implicit-function tangents on the dip path."""
    p, system, x0, ctx, _ = excursion
    cfg = SolverConfig(engine="theta", theta_steps=10)
    phase = jax.jit(lambda x: integrate_swing_theta(system, x, ctx, -p.alpha, cfg).x_end)
    jac = np.asarray(jax.jit(jax.jacfwd(lambda x: integrate_swing_theta(system, x, ctx, -p.alpha, cfg).x_end))(x0))
    h = 1e-6
    fd = np.stack([(np.asarray(phase(x0.at[j].add(h))) - np.asarray(phase(x0.at[j].add(-h)))) / (2 * h)
                   for j in (1, 2, 3)], axis=1)
    np.testing.assert_allclose(jac[:, 1:], fd, atol=1e-6 * np.max(np.abs(fd)), rtol=0)


def test_time_engine_follows_the_clip_excursion(excursion):
    # Before its controller rejected such steps: the kink event's Newton root find, started at the
    # step's end past the excursion's turn, missed the zero in the step, and the phase ran on the
    # wrong branch (5e-4 at heel-strike, 2.7e-3 rad/s at the next section).
    p, system, x0, ctx, sol = excursion
    r = integrate_swing(system, x0, ctx, False, SolverConfig(engine="time"))
    assert int(r.status) == 0
    np.testing.assert_allclose(np.asarray(r.x_end), sol.y_events[0][0], atol=1e-8, rtol=0)
    assert abs(float(r.duration) - sol.t_events[0][0]) < 1e-9
