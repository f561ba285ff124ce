"""Poincaré maps and limit cycles against closed forms, finite differences and saltation."""

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax import RimlessError
from rimless_jax.model import WheelParams, xi_reduced
from rimless_jax.poincare import (
    exact_limit_cycle,
    exact_poincare_map,
    find_gait,
    find_limit_cycle,
    poincare_map,
    solve_limit_cycle,
    find_walking_boundary,
)
from rimless_jax.poincare import cycles
from rimless_jax.poincare.cycles import RESIDUAL_TOL
from rimless_jax.simulate import PDTorsoHold, SolverConfig, Status, full_system, reduced_system

PHI = math.radians(18.26)


@eqx.filter_jit
def _map(phi, p, y):
    y1, step = poincare_map(reduced_system(phi, p), y)
    return y1, step.t_end, step.status


@pytest.mark.parametrize("slope_deg", [-1.0, 0.0, 2.0])
def test_integrated_map_matches_closed_form(slope_deg):
    """The integrator against the exact quadrature map: ≤ 1e-9 in θ̇ and in the period."""
    p = WheelParams(slope=math.radians(slope_deg))
    for phi in (0.45, PHI + 0.2, 1.2):
        for y in (-0.9, -1.6, -2.8):
            y1, period, status = _map(jnp.asarray(phi), p, jnp.asarray(y))
            ex = exact_poincare_map(y, phi, p)
            assert int(status) == int(ex.status) == Status.WALKING
            assert abs(float(y1 - ex.theta_dot_next)) <= 1e-9
            assert abs(float(period - ex.period)) <= 1e-9


def test_exact_period_near_stall_boundary_matches_integrated_map():
    """Near φ_min the apex is almost a rest point and m̃/|π| nearly singular: the sinh-mapped
    quadrature of ``exact.swing_time`` still gives the integrator's period to 1e-6 relative
    (plain Gauss–Legendre was 6 % off at φ_min + 1e-6)."""
    p = WheelParams()
    pm = find_walking_boundary(WheelParams())
    for d in (1e-4, 1e-6):
        phi = pm + d
        thd = exact_limit_cycle(phi, p).theta_dot
        # the reference time engine: the θ engine flags this step near_stall (its time is approximate)
        _, step = poincare_map(reduced_system(jnp.asarray(phi), p), thd, SolverConfig(engine="time"))
        period, status = step.t_end, step.status
        assert bool(poincare_map(reduced_system(jnp.asarray(phi), p), thd, SolverConfig(engine="theta"))[1].near_stall)
        ex = exact_poincare_map(thd, phi, p)
        assert int(status) == int(ex.status) == Status.WALKING
        assert float(ex.period) == pytest.approx(float(period), rel=1e-6), d


FIELDS = ("l1", "l2", "m1", "m2", "I1", "I2", "g", "slope")


def test_no_gait_gradients_are_zero_not_nan():
    """Where no gait exists θ̇* = 0 (safe square root), so its gradient is 0, never NaN; the
    stall margin, which says how far the gait is, keeps its true gradient there: autodiff in φ
    and in each field equals central differences (one jitted call, the shifts batched)."""
    p, phi = WheelParams(), 0.1

    def cycle(ph, q):
        c = exact_limit_cycle(ph, q)
        return jnp.stack([c.theta_dot, c.margin])

    def shifted(d):  # d = (Δφ, Δfields)
        q = eqx.tree_at(lambda q: [getattr(q, n) for n in FIELDS], p, [getattr(p, n) + d[i + 1] for i, n in enumerate(FIELDS)])
        return cycle(phi + d[0], q)

    @jax.jit
    def derivatives(steps):
        J_phi, J_p = jax.jacfwd(cycle, argnums=(0, 1))(jnp.asarray(phi), p)
        stalled = lambda y: exact_poincare_map(y, phi, p)
        return (J_phi, J_p, jax.vmap(shifted)(steps), jax.grad(lambda y: stalled(y).period)(-0.05),
                stalled(-0.05).status)

    h = 1e-6
    steps = h * jnp.concatenate([jnp.eye(1 + len(FIELDS)), -jnp.eye(1 + len(FIELDS))])
    J_phi, J_p, values, g_period, status = derivatives(steps)
    fd = np.asarray(values[: 1 + len(FIELDS)] - values[1 + len(FIELDS):]).T / (2 * h)  # rows θ̇*, margin
    ad = np.stack([np.asarray(J_phi)] + [np.asarray(getattr(J_p, n)) for n in FIELDS], 1)
    assert np.all(np.asarray(values[:, 1]) < 0)  # no gait anywhere on the stencil around φ = 0.1
    assert np.all(ad[0] == 0.0) and np.all(fd[0] == 0.0)  # θ̇* ≡ 0 around the point
    np.testing.assert_allclose(ad[1], fd[1], rtol=1e-6, atol=1e-8 * np.max(np.abs(fd[1])))
    assert int(status) == Status.STALL and np.isfinite(float(g_period))  # a stalled step's period: finite


def test_passive_wheel_on_a_slope_matches_its_closed_form():
    """m2 = 0 on a downhill slope: energy balance over a step plus the impact ξ_r give
    θ̇⁻² = K/(1 − ξ²), K = 4 m g l sinα sinγ/(I1 + m l²), and the multiplier is ξ²."""
    gam = 0.08
    p = WheelParams(m2=0.0, slope=gam)
    m, l, I, g, a = p.m1, p.l1, p.I1, p.g, p.alpha
    J = I + m * l**2
    xi = (I + m * l**2 * math.cos(2 * a)) / J
    assert abs(float(xi_reduced(0.3, p)) - xi) < 1e-15
    w_minus2 = 4 * m * g * l * math.sin(a) * math.sin(gam) / J / (1 - xi**2)
    w0 = -math.sqrt(w_minus2 - 2 * m * g * l * (math.cos(gam) - math.cos(a + gam)) / J)
    cyc = find_gait(0.3, p)  # φ is irrelevant without a torso mass
    assert abs(float(cyc.theta_dot) - w0) < 1e-9
    assert abs(complex(cyc.multipliers[0]).real - xi**2) < 1e-7


def _fixed_time_flow(system, x0, duration):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, x, a: system.vector_field(x, jnp.zeros(()))),
        diffrax.Dopri8(), 0.0, duration, None, x0,
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13), max_steps=10000,
    )
    return sol.ys[-1]


def test_jacobian_matches_saltation_formula_and_central_differences():
    """DP by autodiff through the events equals the textbook composition
    DP = Π_section Φ_B S Φ_A with saltation S = DΔ + (f⁺ − DΔ f⁻) ∇hᵀ / (∇h · f⁻),
    built from fixed-time flow Jacobians, and equals central differences."""
    sys = reduced_system(jnp.asarray(PHI))
    y = -1.3
    f = jax.jit(lambda y: poincare_map(sys, y)[0])
    # everything jitted (an eager grad through the engines dispatches op by op); one flow
    # Jacobian program serves both phases (the duration is an argument)
    dP = float(jax.jit(jax.grad(lambda y: poincare_map(sys, y)[0]))(y))
    _, step = jax.jit(lambda y: poincare_map(sys, y))(jnp.asarray(y))
    t_a, t_b = step.t_impact, step.t_end - step.t_impact
    x0 = sys.from_section(jnp.asarray(y))
    flow_jacobian = jax.jit(jax.jacrev(lambda x, t: _fixed_time_flow(sys, x, t)))
    PhiA = flow_jacobian(x0, t_a)
    PhiB = flow_jacobian(step.x_post, t_b)
    f_minus = sys.vector_field(step.x_pre, 0.0)
    f_plus = sys.vector_field(step.x_post, 0.0)
    f_end = sys.vector_field(step.x_end, 0.0)
    DDelta = jax.jacfwd(lambda x: sys.impact(x, 0.0))(step.x_pre)
    grad_h = jnp.array([1.0, 0.0])  # h = θ + α (impact) and h = θ (section)
    S = DDelta + jnp.outer(f_plus - DDelta @ f_minus, grad_h) / (grad_h @ f_minus)
    proj = jnp.eye(2) - jnp.outer(f_end, grad_h) / (grad_h @ f_end)
    dP_saltation = float((proj @ PhiB @ S @ PhiA)[1, 1])
    assert abs(dP - dP_saltation) < 1e-8
    h = 1e-5
    fd = (float(f(y + h)) - float(f(y - h))) / (2 * h)
    assert abs(dP - fd) < 1e-5
    # the exact map's derivative is a third, independent value
    ex = float(jax.grad(lambda y: exact_poincare_map(y, PHI, WheelParams()).theta_dot_next)(y))
    assert abs(dP - ex) < 1e-7


def test_parameter_gradient_of_map_matches_central_differences():
    base = WheelParams()
    y = jnp.asarray(-1.3)

    def P(p):
        return poincare_map(reduced_system(jnp.asarray(PHI), p), y)[0]

    g = jax.jit(jax.grad(P))(base)
    Pj = jax.jit(P)
    for name, h in (("l1", 1e-5), ("l2", 1e-5), ("m2", 1e-4), ("I1", 1e-5), ("slope", 1e-5)):
        up = eqx.tree_at(lambda q: getattr(q, name), base, getattr(base, name) + h)
        dn = eqx.tree_at(lambda q: getattr(q, name), base, getattr(base, name) - h)
        fd = (float(Pj(up)) - float(Pj(dn))) / (2 * h)
        assert abs(float(getattr(g, name)) - fd) <= 1e-5 * max(1.0, abs(fd)), name


def test_newton_converges_quadratically(monkeypatch):
    """The limit-cycle Newton iteration (``cycles._newton``) on the closed-form map, whose
    fixed point is known exactly, from 20 % off: its errors obey e_{k+1} = c e_k² with
    c = P''/(2 (P' − 1)) at y* (autodiff), the quadratic rate. On the integrated map Newton
    from the same guess converges to what the integrator guarantees (≤ 1e-9 in θ̇*, the map's
    agreement with the closed form, and residual ≤ ``RESIDUAL_TOL``) before its iteration cap."""
    p = WheelParams()
    sys = reduced_system(jnp.asarray(PHI), p)
    exact = float(exact_limit_cycle(PHI, p).theta_dot)
    guess = 1.2 * exact
    closed_form = lambda s, y, config: (exact_poincare_map(y, s.policy.phi, s.params).theta_dot_next, None)
    monkeypatch.setattr(cycles, "poincare_map", closed_form)

    @jax.jit
    def iterates(ks):
        # max_iter = k evaluates P and DP k times: the returned point is after k − 1 Newton updates
        ys = jax.vmap(lambda k: cycles._newton(sys, jnp.asarray(guess), SolverConfig(), 0.0, k).value)(ks)
        dP = jax.grad(lambda y: exact_poincare_map(y, PHI, p).theta_dot_next)
        y_star = exact_limit_cycle(PHI, p).theta_dot
        return ys, jax.grad(dP)(y_star) / (2 * (dP(y_star) - 1))

    ys, c = iterates(jnp.arange(1, 7))
    monkeypatch.undo()
    e = np.asarray(ys) - exact
    assert abs(e[0] - 0.2 * exact) < 1e-15 and abs(e[-1]) < 1e-14
    rates = [(b / a**2, a) for a, b in zip(e, e[1:]) if abs(b) > 1e-11]  # above round-off
    assert len(rates) >= 3
    for rate, a in rates:  # e_{k+1}/e_k² = c + O(e_k)
        assert abs(rate - float(c)) <= 3 * abs(a) * abs(float(c)), (rate, float(c), a)
    cyc = find_limit_cycle(sys, guess)
    assert int(cyc.status) == Status.WALKING and int(cyc.iterations) < 20
    assert float(cyc.residual) <= RESIDUAL_TOL and abs(float(cyc.theta_dot) - exact) <= 1e-9


def test_cycle_quantities_and_multiplier_against_closed_form():
    p = WheelParams()
    cyc = find_gait(PHI, p)
    ex = exact_limit_cycle(PHI, p)
    assert abs(float(cyc.theta_dot - ex.theta_dot)) < 1e-9
    assert abs(complex(cyc.multipliers[0]).real - float(ex.multiplier)) < 1e-7
    period = float(exact_poincare_map(ex.theta_dot, PHI, p).period)
    assert abs(float(cyc.period) - period) < 1e-9
    assert abs(float(cyc.speed) - 2 * p.l1 * math.sin(p.alpha) / period) < 1e-9
    # energy lost at impact equals ½ (I1 + m_t l1²) (θ̇⁻² − θ̇⁺²) from the closed-form step
    st = exact_poincare_map(ex.theta_dot, PHI, p)
    lost = 0.5 * (p.I1 + p.m_total * p.l1**2) * float(st.theta_dot_pre**2 - st.theta_dot_post**2)
    assert abs(float(cyc.energy_lost) - lost) < 1e-8


def test_cycle_gradients_by_implicit_function_theorem():
    """dθ̇*/dφ and dθ̇*/dparams through Newton (IFT) against the closed-form cycle's autodiff and
    against finite differences of converged cycles; the period gradient likewise."""
    base = WheelParams()
    guess = jnp.asarray(-1.07)

    def cycle(phi, p):
        c = solve_limit_cycle(reduced_system(phi, p), guess)
        return jnp.stack([c.theta_dot, c.period])

    # one compiled reverse-mode Jacobian (two VJPs through the IFT) for both quantities
    J_phi, J_p = jax.jit(jax.jacrev(cycle, argnums=(0, 1)))(jnp.asarray(PHI), base)
    g_phi, g_T = J_phi[0], J_phi[1]
    g_p = jax.tree_util.tree_map(lambda a: a[0], J_p)  # row 0: dθ̇*/dparams
    ex_phi, ex_p = jax.grad(lambda phi, p: exact_limit_cycle(phi, p).theta_dot, argnums=(0, 1))(PHI, base)
    assert abs(float(g_phi - ex_phi)) < 1e-6 * abs(float(ex_phi))
    for name in ("l1", "l2", "m1", "m2", "I1", "slope"):
        assert abs(float(getattr(g_p, name) - getattr(ex_p, name))) < 1e-6 * max(1.0, abs(float(getattr(ex_p, name)))), name
    # period: central differences of converged closed-form cycles (an independent path)
    T = lambda phi: float(exact_poincare_map(exact_limit_cycle(phi, base).theta_dot, phi, base).period)
    h = 1e-5
    fd = (T(PHI + h) - T(PHI - h)) / (2 * h)
    assert abs(float(g_T) - fd) < 1e-5 * max(1.0, abs(fd))


def test_walking_boundary_and_no_gait_error():
    """φ_min against the integrator: started on the closed-form cycle, the integrated map stalls
    at φ_min − 1e-4 and walks at φ_min + 1e-4 (back onto that cycle). The bisection's premise,
    a monotone existence of gaits in φ, holds on a grid; below φ_min the error names φ_min."""
    p = WheelParams()
    pm = find_walking_boundary(p)
    for d, want in ((-1e-4, Status.STALL), (1e-4, Status.WALKING)):
        thd = exact_limit_cycle(pm + d, p).theta_dot
        assert float(thd) < 0  # π*² > 0 on both sides: below φ_min the cycle passes the apex too slowly
        y1, _, status = _map(jnp.asarray(pm + d), p, thd)
        assert int(status) == want, d
    assert abs(float(y1 - thd)) < 1e-9  # the walking one is on its cycle
    grid = jnp.linspace(1e-4, math.pi / 2 - 1e-4, 400)
    walks = np.asarray(jax.jit(jax.vmap(lambda x: exact_limit_cycle(x, p).margin))(grid)) > 0
    assert np.all(np.diff(walks.astype(int)) >= 0) and walks[0] == 0 and walks[-1] == 1  # one crossing
    with pytest.raises(RimlessError, match=f"no walking gait.*phi_min = {pm:.6f}"):
        find_gait(pm - 0.01, p)
    # on a steep enough downhill slope the passive-like wheel walks at every torso angle
    assert find_walking_boundary(WheelParams(slope=0.2)) == pytest.approx(0.2)
    with pytest.raises(RimlessError, match="no torso angle"):
        find_walking_boundary(WheelParams(slope=-0.2))


def test_full_model_limit_cycle_by_newton():
    """3-D Poincaré map of the full model with a PD torso hold: Newton finds the fixed point,
    which a long rollout approaches; its multipliers are those of central differences."""
    from rimless_jax.simulate import rollout

    sys = full_system(PDTorsoHold(phi_ref=jnp.asarray(0.6), kp=jnp.asarray(200.0), kd=jnp.asarray(20.0)), WheelParams())
    r = eqx.filter_jit(rollout)(sys, jnp.array([0.0, 0.6, -1.5, 0.0]), 12)
    assert int(r.status) == Status.WALKING
    y_guess = r.steps.x_end[-1, 1:]
    cyc = eqx.filter_jit(solve_limit_cycle)(sys, y_guess)
    assert int(cyc.status) == Status.WALKING and float(cyc.residual) < 1e-9
    assert np.all(np.abs(np.asarray(cyc.multipliers)) < 1)
    # the rollout converges to it at the rate of the leading multiplier
    lead = float(np.max(np.abs(np.asarray(cyc.multipliers))))
    assert float(jnp.max(jnp.abs(r.steps.x_end[-1, 1:] - cyc.section_state))) < 10 * lead**10
    # Newton's multipliers (eigenvalues of its autodiff DP) equal those of the central-difference
    # Jacobian of the map (one batched call: one compile, no eager reverse pass)
    h = 1e-6
    steps = h * jnp.concatenate([jnp.eye(3), -jnp.eye(3)])
    P = jax.jit(jax.vmap(lambda y: poincare_map(sys, y)[0]))(cyc.section_state + steps)
    J_fd = np.asarray((P[:3] - P[3:]) / (2 * h)).T
    by_size = lambda z: sorted(np.asarray(z), key=lambda v: (-abs(v), v.imag))
    np.testing.assert_allclose(by_size(np.linalg.eigvals(J_fd)), by_size(cyc.multipliers), atol=1e-5)
