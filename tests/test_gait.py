"""Tests for rimless_jax.gait: eq. (13) optimum, nominal gait, energetics, slope sweep."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.errors import RimlessError
from rimless_jax.gait import (
    OPEN_EDGE_RAD,
    STALL_MARGIN_RAD,
    count_local_minima,
    impact_optimal_torso_angle,
    nominal_gait,
    walking_lower_bound,
)
from rimless_jax.model import WheelParams, impact_objective, with_fields
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_walking_boundary, solve_limit_cycle
from rimless_jax.simulate import SolverConfig, reduced_system

UPHILL = math.radians(-0.41585)  # where θ̇*(18.26°) = −0.65, the paper's pair (checked on the integrated cycle below)


@pytest.fixture(scope="module")
def level():
    return nominal_gait(WheelParams())


@pytest.fixture(scope="module")
def uphill():
    return nominal_gait(with_fields(WheelParams(), slope=UPHILL))


def _dense_argmin(p, lo, hi, n=200_001):
    g = np.linspace(lo, hi, n)
    f = np.asarray(jax.vmap(lambda x: impact_objective(x, p))(jnp.asarray(g)))
    return g[np.argmin(f)], g[1] - g[0]


def test_phi_star_matches_dense_grid():
    p = WheelParams()
    ps = impact_optimal_torso_angle(p)
    # coarse grid over the whole interval, then a 2e-8-spaced grid around its best point
    g0, h0 = _dense_argmin(p, 1e-9, math.pi / 2 - 1e-9)
    g1, h1 = _dense_argmin(p, g0 - 2 * h0, g0 + 2 * h0, 1001)
    assert abs(ps - g1) <= 1e-6
    assert abs(math.degrees(ps) - 16.476) < 1e-3
    assert count_local_minima(p) == 1  # unimodal: the constrained optimum is max(φ*, φ_min)


def test_level_ground_nominal_is_interior(level):
    # φ_min(0) = 13.82° < φ* = 16.476°: the unconstrained optimum already walks
    assert level.phi_min < level.phi_star
    assert level.phi0 == level.phi_star and not level.on_boundary
    ex = exact_limit_cycle(level.phi0, WheelParams())
    assert abs(float(level.cycle.theta_dot) - float(ex.theta_dot)) < 1e-8
    assert float(level.cycle.residual) < 1e-9


def test_uphill_nominal_sits_on_walking_boundary(uphill):
    p = with_fields(WheelParams(), slope=UPHILL)
    assert uphill.phi_star < uphill.phi_min  # φ* stalls: the bound is active
    assert uphill.on_boundary
    assert uphill.phi0 == pytest.approx(uphill.phi_min + STALL_MARGIN_RAD, abs=1e-15)
    assert float(exact_limit_cycle(uphill.phi0, p).margin) > 0  # a gait exists at φ0 ...
    assert float(exact_limit_cycle(uphill.phi_min - 1e-6, p).margin) < 0  # ... and not below φ_min
    assert float(uphill.cycle.residual) < 1e-9
    # KKT at an active lower bound: f'(φ0) ≥ 0
    assert float(jax.grad(impact_objective)(uphill.phi0, p)) > 0


def test_user_phi_and_bad_phi():
    phi = math.radians(18.26)
    ng = nominal_gait(WheelParams(), phi=phi)
    assert ng.phi0 == phi  # the user's φ, not the optimum; its integrated cycle is the closed form's
    assert float(ng.cycle.theta_dot) == pytest.approx(float(exact_limit_cycle(phi, WheelParams()).theta_dot), abs=1e-9)
    with pytest.raises(RimlessError, match="no walking gait"):
        nominal_gait(WheelParams(), phi=math.radians(10.0))
    with pytest.raises(RimlessError, match="outside"):
        nominal_gait(WheelParams(), phi=2.0)


def test_steep_downhill_beyond_phi_star_uses_lower_edge():
    """γ in (φ*, α): f is increasing on (γ, π/2 + γ), so φ* is the open interval's lower edge
    γ + 1e-9; the wheel walks at every φ and the nominal gait exists there."""
    gam = math.radians(17.0)
    q = with_fields(WheelParams(), slope=gam)
    ps = impact_optimal_torso_angle(q)
    assert ps == gam + OPEN_EDGE_RAD
    assert float(jax.grad(impact_objective)(ps, q)) > 0  # KKT at the lower edge
    ng = nominal_gait(q)
    assert ng.phi_min == gam and ng.phi0 == ps and not ng.on_boundary
    assert float(ng.cycle.residual) < 1e-9


# --- energetics ----------------------------------------------------------------------------

from rimless_jax.gait import (  # noqa: E402
    cycle_energetics,
    cycle_gradient,
    exact_cycle_ift,
    paper_pair_analysis,
    slope_sweep,
    step_energetics,
)
from rimless_jax.model import holding_torque, mass_matrix  # noqa: E402
from rimless_jax.poincare import find_gait  # noqa: E402

PHI = math.radians(18.26)


def _pre_post(thd0, phi, p):
    """θ̇⁻ at heel-strike from the first integral, and θ̇⁺ = ξ_r θ̇⁻ (eq. 4)."""
    from rimless_jax.model import reduced_first_integral_potential as W, reduced_mass, xi_reduced

    a = p.alpha
    pi2 = (float(reduced_mass(0.0, phi, p)) * thd0) ** 2 - 2 * (float(W(-a, phi, p)) - float(W(0.0, phi, p)))
    thm = -math.sqrt(pi2) / float(reduced_mass(-a, phi, p))
    return thm, float(xi_reduced(phi, p)) * thm


@pytest.mark.parametrize("slope_deg, phi_deg", [(0.0, 18.26), (3.0, 16.476), (-1.0, 30.0)])
def test_energy_balance_over_a_cycle(slope_deg, phi_deg):
    """Net swing motor work + gravity work = kinetic energy lost at impact; and with the
    impulsive motor work, = energy absorbed by the foot (checked against the ground impulse)."""
    p = with_fields(WheelParams(), slope=math.radians(slope_deg))
    e = cycle_energetics(math.radians(phi_deg), p)
    assert int(e.status) == 0
    assert abs(float(e.theta_dot_end - e.theta_dot)) < 1e-12  # on the cycle
    assert abs(float(e.motor_work_swing + e.gravity_work - e.energy_lost)) < 1e-12
    # independent: ground impulse λ = m_t Δv_hip (φ̇ = 0: every mass moves with the hip), and
    # Kelvin's rule for the plastic foot, D = −λ·v_foot⁻/2, v_foot⁻ = (0, 2 l1 sin α θ̇⁻)
    a, phi = p.alpha, math.radians(phi_deg)
    thm, thp = _pre_post(float(e.theta_dot), phi, p)
    dv_y = p.l1 * (-thp * math.sin(a) - thm * math.sin(a))
    D = -0.5 * p.m_total * dv_y * 2 * p.l1 * math.sin(a) * thm
    assert float(e.ground_dissipation) == pytest.approx(D, rel=1e-10)
    # the impulsive torque is the jump of the torso's momentum p_φ = M21 θ̇ + M22 φ̇
    M_pre = mass_matrix(jnp.array([-a, phi]), p)
    M_post = mass_matrix(jnp.array([a, phi]), p)
    assert float(e.impulse) == pytest.approx(float(M_post[1, 0] * thp - M_pre[1, 0] * thm), rel=1e-10)


def test_positive_work_quadrature_against_dense_trapezoid():
    """W⁺ = ∫ max(u, 0)|dθ| with a sign change of u (a fast step with the torso hanging low)."""
    p = with_fields(WheelParams(), slope=math.radians(4.0))
    phi, thd0 = math.radians(5.0), -4.0
    e = step_energetics(thd0, phi, p)
    # dense trapezoid in θ from the integrated-free first integral, half by half
    from rimless_jax.model import reduced_first_integral_potential as W, reduced_mass

    def half(pi2_0, th0, lo, hi):
        th = np.linspace(lo, hi, 400_001)
        pi2 = pi2_0 - 2 * (np.asarray(W(th, phi, p)) - float(W(th0, phi, p)))
        thd = -np.sqrt(pi2) / np.asarray(reduced_mass(th, phi, p))
        u = np.asarray(jax.vmap(lambda x, y: holding_torque(jnp.stack([x, y]), phi, p))(th, thd))
        return u, th

    a = p.alpha
    u1, th1 = half((float(reduced_mass(0.0, phi, p)) * thd0) ** 2, 0.0, -a, 0.0)
    _, thp = _pre_post(thd0, phi, p)
    u2, th2 = half((float(reduced_mass(a, phi, p)) * thp) ** 2, a, 0.0, a)
    assert np.any(u1 < 0) or np.any(u2 < 0)  # the kink is exercised
    assert np.any(u1 > 0) or np.any(u2 > 0)
    pos = np.trapezoid(np.maximum(u1, 0), th1) + np.trapezoid(np.maximum(u2, 0), th2)
    net = np.trapezoid(u1, th1) + np.trapezoid(u2, th2)
    assert float(e.motor_positive_work_swing) == pytest.approx(pos, rel=1e-8)
    assert float(e.motor_work_swing) == pytest.approx(net, rel=1e-8)


def test_closed_form_energetics_match_integrated_cycle(level, uphill):
    for ng, slope in ((level, 0.0), (uphill, UPHILL)):
        p = with_fields(WheelParams(), slope=slope)
        e = cycle_energetics(ng.phi0, p)
        assert float(e.theta_dot) == pytest.approx(float(ng.cycle.theta_dot), abs=1e-9)
        assert float(e.energy_lost) == pytest.approx(float(ng.cycle.energy_lost), rel=1e-8)
        # the period quadrature stays accurate at the stall boundary (sinh map at the apex). The
        # uphill gait sits on that boundary (φ0 = φ_min), where the period is ill-conditioned in
        # θ̇* (log singularity: 1e-11 in θ̇* moves it by ~1e-6): compare at the same θ̇*, and the
        # two cycles' periods only to what their θ̇* agreement allows
        same = exact_poincare_map(ng.cycle.theta_dot, ng.phi0, p).period
        assert float(same) == pytest.approx(float(ng.cycle.period), rel=1e-6)
        assert float(e.period) == pytest.approx(float(ng.cycle.period), rel=5e-6)


def test_ift_gradients_against_finite_differences_of_converged_cycles(level):
    """d{θ̇*, period, speed, CoT}/d{φ, l1, m2} (closed-form path and IFT on the exact map)
    against central differences of Newton-converged integrated cycles."""
    base = WheelParams()

    def q_of(phi, p):
        c = find_gait(phi, p)
        cot = step_energetics(c.theta_dot, phi, p).cost_of_transport
        return np.array([float(c.theta_dot), float(c.period), float(c.speed), float(cot)])

    h = 1e-5
    fd_phi = (q_of(PHI + h, base) - q_of(PHI - h, base)) / (2 * h)
    fd_l1 = (q_of(PHI, with_fields(base, l1=base.l1 + h)) - q_of(PHI, with_fields(base, l1=base.l1 - h))) / (2 * h)
    hm = 1e-4
    fd_m2 = (q_of(PHI, with_fields(base, m2=base.m2 + hm)) - q_of(PHI, with_fields(base, m2=base.m2 - hm))) / (2 * hm)
    for i, name in enumerate(("theta_dot", "period", "speed", "cost_of_transport")):
        g_phi, g_p = cycle_gradient(PHI, base, name)
        np.testing.assert_allclose(float(g_phi), fd_phi[i], rtol=2e-5, atol=1e-7)
        np.testing.assert_allclose(float(g_p.l1), fd_l1[i], rtol=2e-5, atol=1e-7)
        np.testing.assert_allclose(float(g_p.m2), fd_m2[i], rtol=2e-5, atol=1e-7)
    # below φ_min there is no gait: gradients stay finite (θ̇* = 0, status STALL flags it)
    g0_phi, g0_p = cycle_gradient(0.1, base, "cost_of_transport")
    assert int(cycle_energetics(0.1, base).status) != 0
    assert np.isfinite(float(g0_phi)) and all(np.isfinite(float(v)) for v in jax.tree_util.tree_leaves(g0_p))
    g_ift_phi, g_ift_p = jax.grad(exact_cycle_ift, argnums=(0, 1))(PHI, base)
    np.testing.assert_allclose(float(g_ift_phi), fd_phi[0], rtol=2e-6)
    np.testing.assert_allclose(float(g_ift_p.l1), fd_l1[0], rtol=2e-6)


# --- slope sweep and the paper's pair --------------------------------------------------------


def test_slope_sweep_consistent_with_nominal_gait(level, uphill):
    slopes = np.array([UPHILL, 0.0, math.radians(-2.0), math.radians(5.0)])
    s = slope_sweep(slopes)
    assert s.phi0[1] == pytest.approx(level.phi0, abs=1e-9)
    assert s.phi0[0] == pytest.approx(uphill.phi0, abs=1e-9)
    assert s.theta_dot[1] == pytest.approx(float(level.cycle.theta_dot), abs=1e-9)
    assert s.phi_min[2] == pytest.approx(find_walking_boundary(with_fields(WheelParams(), slope=slopes[2])), abs=1e-10)
    assert s.phi_min[3] == slopes[3]  # steep downhill: the wheel walks at every φ
    assert np.all(s.phi0 >= s.phi_min) and np.all(s.status == 0)
    assert np.max(np.abs(s.balance_residual)) < 1e-12


def test_paper_pair_is_not_reproduced_by_any_slope():
    """The two slopes of ``paper_pair_analysis`` against integrated cycles (Newton on the
    integrated map): on γ_θ the gait at 18.26° walks at the paper's −0.65 rad/s; on γ_b, where
    18.26° is the walking boundary, the gait just above it is the reported one, far slower."""
    r = paper_pair_analysis()
    at_theta = find_gait(PHI, with_fields(WheelParams(), slope=r.slope_theta_dot))
    assert float(at_theta.theta_dot) == pytest.approx(-0.65, abs=1e-9)
    assert r.slope_theta_dot == pytest.approx(UPHILL, abs=2e-6)  # the uphill fixtures' slope
    q_b = with_fields(WheelParams(), slope=r.slope_boundary)
    assert find_walking_boundary(q_b) == pytest.approx(PHI, abs=1e-9)
    # Newton from a 3 % faster start (a slower one stalls); the θ engine's θ̇* stays accurate
    # near stall (only its step time does not), so no time-engine polish (find_gait's) is needed
    sys_b = reduced_system(jnp.asarray(walking_lower_bound(PHI, r.slope_boundary)), q_b)
    guess = jnp.asarray(1.03 * r.theta_dot_at_boundary, jnp.float64)  # float64, not weak: find_gait's compile
    at_boundary = eqx.filter_jit(solve_limit_cycle)(sys_b, guess, SolverConfig(), 1e-12, 20)
    assert int(at_boundary.status) == 0 and bool(at_boundary.step.near_stall)
    assert float(at_boundary.theta_dot) == pytest.approx(r.theta_dot_at_boundary, abs=1e-9)
    assert r.theta_dot_at_boundary > -0.3  # at the stall boundary the wheel is far slower than −0.65
    assert not r.pair_reproducible


# --- CLI -------------------------------------------------------------------------------------


def test_cli_optimal_torso_json(capsys, level):
    import json

    from rimless_jax.cli import main

    assert main(["optimal-torso", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("phi_star", "phi_min", "phi0", "theta_dot", "cost_of_transport"):
        assert k in out
    assert out["phi0"] == pytest.approx(level.phi0, abs=1e-12) and not out["on_boundary"]
    assert out["theta_dot"] == pytest.approx(float(level.cycle.theta_dot), abs=1e-12)
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert main(["optimal-torso", "--set", "l1=-1"]) == 2
    assert "l1" in capsys.readouterr().err
