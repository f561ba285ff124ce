"""Controllers (paper §3.1–3.3): fit vs autodiff, DARE, transverse linearisation vs finite
differences, periodic Riccati + jump condition, PFL exactness, closed loops, CLI."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.control import (
    CTTorso, DTTorso, design_ct, design_dt, nominal_theta_dot, nominal_theta_dot0, transverse_ab,
)
from rimless_jax.control.closed_loop import (
    full_closed_loop, make_reference, paper_initial_state, summarize,
)
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.control.ct import linear_multiplier
from rimless_jax.control.riccati import riccati_period
from rimless_jax.model import WheelParams, full_dynamics, reduced_dynamics
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, poincare_map
from rimless_jax.simulate import ConstantTorso, ReducedSystem, reduced_system, rollout

PHI0 = math.radians(18.26)


@pytest.fixture(scope="module")
def p():
    return WheelParams()


@pytest.fixture(scope="module")
def dt_small(p):
    """A local fit: θ̇* ± 0.05 rad/s, φ0 ± 0.02 rad (the linear model should be the tangent)."""
    thd = float(exact_limit_cycle(PHI0, p).theta_dot)
    return design_dt(p, PHI0, theta_dot_range=(thd - 0.05, thd + 0.05), phi_range=(PHI0 - 0.02, PHI0 + 0.02),
                     n_samples=400, n_check=0)


@pytest.fixture(scope="module")
def ct(p):
    return design_ct(p, PHI0)  # default grid: the CLI test reuses its compiled functions


def test_local_fit_recovers_autodiff_linearisation(dt_small, p):
    d = dt_small
    # A_true is the Floquet multiplier, known in closed form (r²)
    assert abs(float(d.A_true) - float(exact_limit_cycle(PHI0, p).multiplier)) < 1e-8
    # curvature bias of a linear fit over a ±0.05 / ±0.02 box is O(1e-3): tolerance 1e-2 relative
    assert abs(float(d.A) - float(d.A_true)) < 1e-2 * abs(float(d.A_true))
    assert abs(float(d.B) - float(d.B_true)) < 1e-2 * abs(float(d.B_true))
    assert d.fit1.n_used == d.fit1.n_total  # all samples walk in this small box


def test_dlqr_gain_satisfies_dare(dt_small):
    A, B, K, P, Q, R = (float(v) for v in (dt_small.A, dt_small.B, dt_small.K, dt_small.p, dt_small.Q, dt_small.R))
    assert abs(Q + A * A * P - (A * B * P) ** 2 / (R + B * B * P) - P) < 1e-10
    assert abs(K + A * B * P / (R + B * B * P)) < 1e-12
    # K minimises the one-step Bellman cost Q + R K² + P (A + B K)²
    cost = lambda k: R * k * k + P * (A + B * k) ** 2
    assert cost(K) < min(cost(K + 1e-3), cost(K - 1e-3))
    assert K > 0 and abs(A + B * K) < abs(A)  # slower than nominal → lean further forward


def test_closed_loop_polynomial_matches_fit(dt_small):
    d = dt_small
    c = d.closed_loop_polynomial(d.fit2)
    y = 0.03
    direct = float(d.fit2(d.theta_dot_star + y, d.phi0 + d.K * y) - d.theta_dot_star)
    assert abs(np.polynomial.polynomial.polyval(y, c) - direct) < 1e-13


def test_transverse_ab_vs_finite_differences(p):
    thd0 = float(exact_limit_cycle(PHI0, p).theta_dot)
    h = 1e-6
    for th in (-0.25, 0.0, 0.2):
        a, b = transverse_ab(th, PHI0, thd0, p)
        s = float(nominal_theta_dot(th, PHI0, thd0, p))
        f2 = lambda t, v, ph: float(reduced_dynamics(jnp.array([t, v]), ph, p)[1])
        ds = (float(nominal_theta_dot(th + h, PHI0, thd0, p)) - float(nominal_theta_dot(th - h, PHI0, thd0, p))) / (2 * h)
        a_fd = (f2(th, s + h, PHI0) - f2(th, s - h, PHI0)) / (2 * h) - ds
        b_fd = (f2(th, s, PHI0 + h) - f2(th, s, PHI0 - h)) / (2 * h)
        assert abs(float(a) - a_fd) < 1e-7 and abs(float(b) - b_fd) < 1e-7
        # the orbit obeys eq. (2): d/dt θ̇* = θ̇*' θ̇* = f2 on the cycle
        assert abs(ds * s - f2(th, s, PHI0)) < 1e-7


def test_nominal_orbit_is_the_integrated_step_at_plus_minus_alpha(p):
    """θ̇*(θ) of the nominal orbit (first integral and ξ_r) at heel-strike (−α) and after the
    impact (+α) equals the integrated constant-φ0 step from θ̇*(0): its pre- and post-impact θ̇."""
    thd0 = exact_limit_cycle(PHI0, p).theta_dot
    step = jax.jit(lambda y: poincare_map(reduced_system(jnp.asarray(PHI0), p), y)[1])(thd0)
    assert int(step.status) == 0
    np.testing.assert_allclose(float(step.x_pre[0]), -p.alpha, atol=1e-12)
    pre, post = (nominal_theta_dot(s * p.alpha, PHI0, thd0, p) for s in (-1.0, 1.0))
    np.testing.assert_allclose(float(step.x_pre[1]), float(pre), rtol=1e-9)
    np.testing.assert_allclose(float(step.x_post[1]), float(post), rtol=1e-9)
    np.testing.assert_allclose(float(step.x_end[1]), float(thd0), rtol=1e-9)  # and closes the orbit


def test_riccati_periodic_with_jump_condition(ct, p):
    F2 = float(ct.jump) ** 2
    assert abs(float(ct.p[0]) - F2 * float(ct.p[-1])) < 1e-10 * float(ct.p[0])
    field = ct.riccati_field()
    again, ok = riccati_period(field, ct.p[0], ct.theta)
    assert bool(ok) and np.max(np.abs(np.asarray(again) - np.asarray(ct.p))) < 1e-9
    # the interpolant solves the Riccati ODE between nodes: dp/dθ (autodiff) = field, also at
    # the phase ends ±α (a clip there would halve the derivative and corrupt map Jacobians)
    th = jnp.array([-p.alpha, -0.2, 0.05, 0.27, p.alpha])
    dp, rhs = jax.jit(jax.vmap(lambda t: (jax.grad(ct.p_at)(t), field(t, ct.p_at(t)))))(th)
    assert np.max(np.abs(np.asarray(dp - rhs))) < 1e-6 * (1 + np.max(np.abs(np.asarray(dp))))
    # linear transverse monodromy, open loop = the closed-form Floquet multiplier r²
    open_loop, closed = float(linear_multiplier(ct, False)), float(linear_multiplier(ct, True))
    assert abs(open_loop - float(exact_limit_cycle(PHI0, p).multiplier)) < 1e-10
    assert abs(closed) < abs(open_loop)


def test_pfl_tracks_exactly(p):
    pol = PFLTorque(ConstantTorso(0.3), p, 100.0, 20.0)
    for x in (jnp.array([0.1, 0.5, -1.0, 0.3]), jnp.array([-0.3, 1.2, 0.4, -2.0])):
        u = pol(x, pol.at_section(x))
        assert abs(float(full_dynamics(x, u, p)[3]) - float(pol.command(x, None))) < 1e-10
        assert abs(float(pol.command(x, None)) - (-100 * (x[1] - 0.3) - 20 * x[3])) < 1e-12


def test_reduced_closed_loops_converge(dt_small, ct, p):
    """DT: φ is constant within a step, so the closed-form map is the exact reduced closed
    loop; its observed contraction e_{k+1}/e_k is the designed multiplier A_true + B_true K
    (autodiff of the integrated map, DLQR gain; the open loop's A_true ≈ 0.68 would not pass).
    CT: the integrated reduced model with φ = φ_ref(θ, θ̇) converges."""
    thd = float(dt_small.theta_dot_star)
    policy = DTTorso(dt_small)

    @jax.jit
    def dt_loop(y0):
        def step(y, _):
            s = exact_poincare_map(y, policy.at_section(jnp.stack([0.0, y])), ct.params)
            return s.theta_dot_next, (s.theta_dot_next, s.status)

        return jax.lax.scan(step, y0, None, length=12)[1]

    ys, status = dt_loop(jnp.asarray(thd + 0.3))
    assert np.all(np.asarray(status) == 0)
    e = np.concatenate([[0.3], np.asarray(ys) - thd])
    lam = float(dt_small.closed_loop_multiplier_true)
    measured = [(b / a, a) for a, b in zip(e, e[1:]) if 1e-7 < abs(a) < 1e-3]
    assert len(measured) >= 3
    for ratio, a in measured:  # e_{k+1}/e_k = λ + O(e_k), above round-off
        assert abs(ratio - lam) <= abs(a), (ratio, lam, a)
    assert abs(lam) < 0.5 * abs(float(dt_small.A_true))
    # CT: integrated reduced model with φ = φ_ref(θ, θ̇)
    run = jax.jit(lambda s, x: rollout(s, x, 12))(ReducedSystem(ct.params, CTTorso(ct)), jnp.array([0.0, thd + 0.3]))
    assert int(run.status) == 0
    assert abs(float(run.steps.x_end[-1, 1]) - thd) < 1e-6


def test_full_model_ct_from_paper_state_walks(ct, p):
    sysf = full_closed_loop(make_reference("ct", PHI0, ct=ct), p)
    out = summarize(rollout(sysf, paper_initial_state(p), 20), sysf, float(ct.theta_dot0))
    assert out.status == "walking" and out.converged
    # the actual cycle is close to (not on) the nominal one: the full impact differs from eq. (4)
    assert abs(out.final_theta_dot - float(ct.theta_dot0)) < 0.01
    assert out.motor_work_per_step > 0


def test_cli_simulate_json_and_bad_input(capsys):
    from rimless_jax.cli import main

    assert main(["simulate", "--controller", "ct", "--steps", "20", "--phi-deg", "18.26", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("status", "converged", "final_theta_dot", "nominal_theta_dot", "steps", "motor_work_per_step"):
        assert key in out
    assert out["status"] == "walking" and out["steps"] == 20
    # the values are the API's: the same closed loop built and run by hand
    p, phi0 = WheelParams(), math.radians(18.26)
    ct = design_ct(p, phi0)
    system = full_closed_loop(make_reference("ct", phi0, ct=ct), p)
    x0 = paper_initial_state(p)  # simulate's default start
    api = summarize(rollout(system, x0, 20), system, float(nominal_theta_dot0(p, phi0)))
    np.testing.assert_allclose(out["final_section_state"], api.final_section_state, rtol=0, atol=1e-12)
    assert out["motor_work_per_step"] == pytest.approx(api.motor_work_per_step, abs=1e-12)
    assert out["gain"] == pytest.approx(float(ct.k_at(0.0)), abs=1e-12)
    assert main(["simulate", "--controller", "dt", "--phi-deg", "5", "--json"]) == 2
    assert "no nominal gait" in capsys.readouterr().err


def test_cli_simulate_start_saturation_plot_and_table(capsys, tmp_path):
    """``--controller none --x0 --u-max --plot``: the API's run from that start with that
    saturation (and it binds: the unsaturated run differs), a PNG, and the table's numbers."""
    from rimless_jax.cli import main

    x0, u_max = [0.05, 0.4, -1.2, 0.3], 0.5
    plot = tmp_path / "portrait.png"
    argv = ["simulate", "--controller", "none", "--steps", "3", "--x0", ",".join(map(str, x0)), "--u-max", str(u_max)]
    assert main([*argv, "--plot", str(plot), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p, phi0 = WheelParams(), math.radians(18.26)
    ref = make_reference("none", phi0)
    runs = {u: rollout(full_closed_loop(ref, p, u_max=u), jnp.asarray(x0), 3) for u in (u_max, float("inf"))}
    sat = summarize(runs[u_max], full_closed_loop(ref, p, u_max=u_max), float(nominal_theta_dot0(p, phi0)))
    assert out["status"] == sat.status and out["steps"] == sat.steps
    np.testing.assert_allclose(out["final_section_state"], sat.final_section_state, rtol=0, atol=1e-12)
    free = np.asarray(runs[float("inf")].steps.x_end[-1])
    assert np.max(np.abs(np.asarray(runs[u_max].steps.x_end[-1]) - free)) > 1e-3  # the saturation binds
    assert out["gain"] == 0.0 and out["controller"] == "none"
    # the table prints the same run
    assert main(argv) == 0
    table = capsys.readouterr().out
    line = next(r for r in table.splitlines() if r.strip().startswith("final theta_dot at theta = 0"))
    assert float(line.split()[-2]) == pytest.approx(out["final_theta_dot"], abs=1e-6)
    assert "steps completed" in table and out["status"] in table


def test_ct_interpolants_extend_linearly_beyond_alpha(ct, p):
    """Beyond ±α (terrain: θ⁺ = α + Δγ) k, p continue along the tangent of the Riccati solution,
    not the exploding degree-64 polynomial; at exactly ±α the gradient is the polynomial's."""
    a, field = p.alpha, ct.riccati_field()
    b_of = lambda t: transverse_ab(t, ct.phi0, ct.theta_dot0, ct.params)[1]
    for end in (1.0, -1.0):
        th = end * a
        # independent tangent: dp/dθ from the Riccati ODE, dk/dθ = −(b' p + b p')/R
        p_end = float(ct.p_at(th))
        dp = float(field(th, p_end))
        dk = -(float(jax.grad(b_of)(th)) * p_end + float(b_of(th)) * dp) / ct.R
        for d in (0.05, 0.15, 0.3):
            t = (1 + d) * th
            k_lin, p_lin = float(ct.k_at(th)) + dk * (t - th), p_end + dp * (t - th)
            k, pp = float(ct.k_at(t)), float(ct.p_at(t))
            assert np.isfinite(k) and np.isfinite(pp)
            assert abs(k - k_lin) < 1e-3 * abs(k_lin) and abs(pp - p_lin) < 1e-3 * abs(p_lin)
        # gradient at exactly ±α = one-sided polynomial derivative (numpy's chebder), no clip
        dpoly = np.polynomial.chebyshev.chebval(end, np.polynomial.chebyshev.chebder(np.asarray(ct.k_cheb))) / a
        assert abs(float(jax.grad(ct.k_at)(th)) - dpoly) < 1e-9 * abs(dpoly)
        assert abs(float(jax.grad(ct.k_at)(1.2 * th)) - dpoly) < 1e-9 * abs(dpoly)  # C¹ across ±α
    ks = jax.jit(jax.vmap(ct.k_at))(jnp.linspace(-1.4 * a, 1.4 * a, 9))  # jit/vmap-safe
    assert np.all(np.isfinite(np.asarray(ks)))


def test_clenshaw_equals_numpy_chebval_and_chebder():
    """Σ c_k T_k by ``control.ct.clenshaw`` against numpy's ``chebval``, value and derivative
    (autodiff vs ``chebder``), up to degree 64 on [−1, 1], ends included."""
    from rimless_jax.control.ct import clenshaw

    rng = np.random.default_rng(7)
    cheb = np.polynomial.chebyshev
    x = np.concatenate([[-1.0, 1.0], rng.uniform(-1, 1, 200)])
    for n in (1, 2, 3, 17, 65):
        c = rng.standard_normal(n)
        scale = np.sum(np.abs(c))
        val = np.asarray(jax.vmap(lambda t: clenshaw(c, t))(x))
        np.testing.assert_allclose(val, cheb.chebval(x, c), rtol=0, atol=1e-13 * scale)
        der = np.asarray(jax.vmap(jax.grad(lambda t: clenshaw(c, t)))(x))
        np.testing.assert_allclose(der, cheb.chebval(x, cheb.chebder(c)) if n > 1 else 0 * x,
                                   rtol=0, atol=1e-12 * scale * n * n)


def test_closed_loop_stability_checks(ct, dt_small, monkeypatch):
    import equinox as eqx

    from rimless_jax.control import ct as ct_mod
    from rimless_jax.control.dt import check_true_closed_loop, dlqr_scalar
    from rimless_jax.errors import RimlessError

    # default designs: true closed-loop multipliers inside the unit circle
    assert abs(ct_mod.check_closed_loop(ct)) < 1
    assert abs(float(dt_small.closed_loop_multiplier_true)) < 1
    # CT: a jump large enough to make the true monodromy ≥ 1 is refused ...
    with pytest.raises(RimlessError, match="closed-loop transverse monodromy"):
        ct_mod.check_closed_loop(eqx.tree_at(lambda d: d.jump, ct, jnp.asarray(10.0)))
    # ... and design_ct applies the check
    monkeypatch.setattr(ct_mod, "linear_multiplier", lambda d, closed_loop=True: jnp.asarray(1.5))
    with pytest.raises(RimlessError, match="does not stabilise"):
        ct_mod.design_ct(ct.params, PHI0, R=0.1)
    # DT: fit stable but true map not → refused, naming both multipliers
    with pytest.raises(RimlessError, match=r"A \+ B K = 0.5.*A_true \+ B_true K = 1.1"):
        check_true_closed_loop(0.7, 1.0, 1.3, 1.0, -0.2)
    # DLQR: scipy failures / non-finite inputs become RimlessError naming A, B, Q, R
    with pytest.raises(RimlessError, match=r"A = nan, B = 1.0, Q = 1.0, R = 1.0"):
        dlqr_scalar(float("nan"), 1.0, 1.0, 1.0)

    def fail(*a, **k):
        raise np.linalg.LinAlgError("no stabilising solution")
    monkeypatch.setattr("scipy.linalg.solve_discrete_are", fail)
    with pytest.raises(RimlessError, match="DARE"):
        dlqr_scalar(0.7, 1.0, 1.0, 1.0)


def test_terrain_slope_reaches_pfl_and_frame_rotation(ct, p):
    from rimless_jax.control.terrain import with_slope
    from rimless_jax.simulate import rotate_frame
    from rimless_jax.errors import RimlessError

    sysf = full_closed_loop(make_reference("ct", PHI0, ct=ct), p)
    s2 = with_slope(sysf, jnp.asarray(0.03))
    assert float(s2.params.slope) == 0.03 and float(s2.policy.params.slope) == 0.03
    assert float(s2.policy.reference.design.params.slope) == 0.0  # the design stays level-ground
    for x in (jnp.array([0.1, 0.4, -1.0, 0.3]), jnp.array([-0.25, 0.2, -0.7, -1.1])):
        ctx = s2.policy.at_section(x)
        u = s2.policy(x, ctx)
        assert abs(float(full_dynamics(x, u, s2.params)[3] - s2.policy.command(x, ctx))) < 1e-9
    # frame rotation: θ (and φ for the full model) only
    d = 0.02
    xf = rotate_frame(sysf, jnp.array([0.3, 0.4, -1.0, 0.5]), d)
    assert np.allclose(np.asarray(xf), [0.32, 0.42, -1.0, 0.5], atol=1e-15)
    xr = rotate_frame(ReducedSystem(p, ConstantTorso(PHI0)), jnp.array([0.3, -1.0]), d)
    assert np.allclose(np.asarray(xr), [0.32, -1.0], atol=1e-15)
    with pytest.raises(RimlessError, match="ReducedSystem and FullSystem"):
        rotate_frame(object(), jnp.zeros(4), d)


def test_safe_sqrt_and_monomial_derivatives(dt_small, p):
    thd0 = float(exact_limit_cycle(PHI0, p).theta_dot)
    # θ̇*(θ) where the orbit cannot reach (z ≤ 0): value 0, finite gradient (was NaN)
    far = 0.05  # ΔW(0.05) ≈ 5e-3 > π0²/2 for θ̇(0) = 0.05 θ̇*
    assert float(nominal_theta_dot(far, PHI0, 0.05 * thd0, p)) == 0.0
    assert np.isfinite(float(jax.grad(nominal_theta_dot)(far, PHI0, 0.05 * thd0, p)))
    # fit: second derivatives at y = u = 0 are 2 α_20, α_11 (y**e with an int array gave NaN)
    fit = dt_small.fit2
    H = jax.hessian(fit.centred, argnums=(0, 1))(0.0, 0.0)
    assert abs(float(H[0][0]) - 2 * fit.coefficient(2, 0)) < 1e-12
    assert abs(float(H[0][1]) - fit.coefficient(1, 1)) < 1e-12
