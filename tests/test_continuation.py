"""Continuation of limit cycles (issue 13): branches against direct Newton and the closed form,
located bifurcations against analytic values, the walking boundary (located, and a fold before
it), the Newton noise floor, period-2 branches against closed-form 2-cycles and the map itself,
the orbit diagram against the continued branches, bad input."""

import dataclasses
import json
import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax import cli
from rimless_jax.analysis.dt_certificate import dt_exact_map
from rimless_jax.cli import continuation as continuation_cli
from rimless_jax.continuation import (
    BifurcationType,
    branch_point_tangents,
    continue_branch_point,
    continue_branch,
    continue_gait,
    continue_period_doubling,
    dt_gain_crossings,
    gait_problem,
    orbit_diagram,
)
from rimless_jax.control.torso_range import PHI_EPS
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper, with_fields
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_gait, find_walking_boundary
from rimless_jax.status import Status

P0 = WheelParams()
LOGISTIC_PD2 = 1 + math.sqrt(6)
"""The logistic map's 2-cycle doubles (to period 4) at λ = 1 + √6."""


def _exact(phi, p=P0):
    c = exact_limit_cycle(jnp.asarray(phi, jnp.float64), p)
    return float(c.theta_dot), float(c.multiplier)


def logistic(y, lam):
    return lam * y * (1 - y)


def logistic_two_cycle(lam):
    """The logistic map's 2-cycle {y₁, y₂} = ((λ+1) ± √((λ+1)(λ−3))) / (2λ) (closed form, λ > 3)."""
    d = math.sqrt((lam + 1) * (lam - 3))
    return sorted([((lam + 1) - d) / (2 * lam), ((lam + 1) + d) / (2 * lam)])


@jax.jit
@jax.vmap
def _dt_closed_loop(y, K):
    phi0 = jnp.asarray(paper.PHI0)
    thd = exact_limit_cycle(phi0, P0).theta_dot
    design = SimpleNamespace(params=P0, phi0=phi0, theta_dot_star=thd, K=K)
    return dt_exact_map(design, y - thd) + thd


def dt_closed_loop(y, K, size=128):
    """One step of the DT closed loop at gain K by ``analysis.dt_exact_map`` (its own statement of
    the map: the DT torso policy on the closed-form step), θ̇ in, θ̇ out, elementwise (padded to
    ``size`` entries: one compiled program for every call)."""
    y, K = np.broadcast_arrays(np.asarray(y, float), np.asarray(K, float))
    pad = lambda a: np.resize(a, size)
    return np.asarray(_dt_closed_loop(pad(y), pad(K)))[: y.size]


@pytest.fixture(scope="module")
def dt():
    """The DT-controlled wheel in K from −0.5 to 1.5 s (the issue's example), its branch and period-2 branch."""
    problem = gait_problem("K", -0.5, 1.5, phi=paper.PHI0, controller="dt")
    branch = problem.branch()
    pd = [b for b in branch.bifurcations if b.type == BifurcationType.PERIOD_DOUBLING]
    (bp,) = [b for b in branch.bifurcations if b.type == BifurcationType.BRANCH_POINT]
    return SimpleNamespace(problem=problem, branch=branch, period2=problem.period_two(pd[0]),
                           crossing={side: problem.crossing(bp, side) for side in (1, -1)})


@pytest.fixture(scope="module")
def logistic_cascade():
    """The logistic map from λ = 2 to 3.5: the fixed point 1 − 1/λ doubles at 3, the 2-cycle at 1 + √6."""
    b1 = continue_branch(logistic, 0.5, 2.0, 3.5)
    (pd,) = b1.bifurcations
    return b1, continue_period_doubling(logistic, pd, (2.0, 3.5))


def test_branch_in_phi_is_the_closed_form_cycle_and_ends_at_the_walking_boundary():
    b = continue_gait("phi", 0.40, 0.20)
    assert b.end == "walking_boundary" and len(b.values) > 5
    for v, y, mu in zip(b.values, b.section_states, b.multipliers):
        thd, r2 = _exact(v)
        assert abs(y[0] - thd) < 1e-9
        assert abs(mu[0] - r2) < 1e-9  # the multiplier of the closed-form map is exactly r²
    assert b.stable.all()
    (wb,) = b.bifurcations
    assert wb.type == BifurcationType.WALKING_BOUNDARY
    assert abs(wb.value - find_walking_boundary(P0)) < 1e-8
    assert wb.value == b.values[-1]


def test_branch_in_the_slope_and_its_tangent_against_finite_differences():
    b = continue_gait("slope", 0.0, 0.04, phi=paper.PHI0)
    assert b.end == "range" and b.values[0] == 0.0 and b.values[-1] == 0.04
    for v, y, mu in zip(b.values[::3], b.section_states[::3], b.multipliers[::3]):
        thd, r2 = _exact(paper.PHI0, with_fields(P0, slope=float(v)))
        assert abs(y[0] - thd) < 1e-9 and abs(mu[0] - r2) < 1e-9
    k = len(b.values) // 2
    g, h = float(b.values[k]), 1e-5
    d = (_exact(paper.PHI0, with_fields(P0, slope=g + h))[0] - _exact(paper.PHI0, with_fields(P0, slope=g - h))[0]) / (2 * h)
    t = np.array([d, 1.0]) / math.hypot(d, 1.0)
    assert np.max(np.abs(b.tangents[k] - t)) < 1e-7  # the autodiff tangent, oriented towards the end


def test_dt_gain_crossings_are_those_of_the_linearised_loop(dt):
    phi0 = paper.PHI0
    thd = exact_limit_cycle(jnp.asarray(phi0), P0).theta_dot
    f = lambda v, ph: exact_poincare_map(v, ph, P0).theta_dot_next
    A, B = (float(g) for g in jax.grad(f, argnums=(0, 1))(thd, jnp.asarray(phi0)))  # closed form, autodiff
    k_plus, k_minus = (1 - A) / B, (-1 - A) / B
    assert -0.5 < k_plus < 0 < k_minus < 1.5  # the example
    b = dt.branch
    assert b.end == "range"
    assert [x.type for x in b.bifurcations] == [BifurcationType.BRANCH_POINT, BifurcationType.PERIOD_DOUBLING]
    assert abs(b.bifurcations[0].value - k_plus) < 1e-8 and abs(b.bifurcations[1].value - k_minus) < 1e-8
    assert np.max(np.abs(b.section_states[:, 0] - float(thd))) < 1e-12  # θ̇* is the cycle for every K
    assert np.max(np.abs(b.multipliers[:, 0] - (A + B * b.values))) < 1e-9
    np.testing.assert_array_equal(b.stable, (b.values > k_plus) & (b.values < k_minus))
    # the library's crossings against central differences of the closed form (no autodiff)
    c = dt_gain_crossings(phi0, P0)
    h, t = 1e-6, float(thd)
    A_fd = (float(f(jnp.asarray(t + h), phi0)) - float(f(jnp.asarray(t - h), phi0))) / (2 * h)
    B_fd = (float(f(thd, jnp.asarray(phi0 + h))) - float(f(thd, jnp.asarray(phi0 - h)))) / (2 * h)
    assert abs(c.A - A_fd) < 1e-8 and abs(c.B - B_fd) < 1e-8
    assert abs(c.K_plus - (1 - A_fd) / B_fd) < 1e-7 and abs(c.K_minus - (-1 - A_fd) / B_fd) < 1e-7


def test_the_dt_gain_map_is_the_dt_closed_loop_of_the_analysis_layer(dt):
    K = np.array([0.3, 1.0, 0.78])
    y = np.array([-1.2, -0.6, -1.48])  # the last: φ clipped at the torso range
    P = dt.problem.map
    assert np.max(np.abs(np.asarray(jax.vmap(lambda v, k: P(v, k)[0])(y, K)) - dt_closed_loop(y, K))) < 1e-14


def test_generic_fold_branch_point_period_doubling_and_neimark_sacker():
    # F = (λ − y²)/2: fold at λ = 0, y = 0; the branch turns and leaves the range at λ = 1
    fold = continue_branch(lambda y, lam: y + 0.5 * (lam - y**2), 1.0, 1.0, -1.0)
    assert fold.end == "range" and fold.values[-1] == 1.0 and fold.section_states[-1, 0] == pytest.approx(-1.0)
    assert [(x.type, round(x.value, 8) + 0.0) for x in fold.bifurcations] == [(BifurcationType.FOLD, 0.0)]
    assert abs(fold.bifurcations[0].section_state[0]) < 1e-4
    # logistic map: y* = 1 − 1/λ, μ = 2 − λ: period doubling at λ = 3, transcritical with y = 0 at λ = 1
    pd = continue_branch(logistic, 0.5, 2.0, 3.5)
    assert [x.type for x in pd.bifurcations] == [BifurcationType.PERIOD_DOUBLING]
    assert abs(pd.bifurcations[0].value - 3.0) < 1e-8
    bp = continue_branch(logistic, 0.5, 2.0, 0.5)
    assert [x.type for x in bp.bifurcations] == [BifurcationType.BRANCH_POINT]
    assert abs(bp.bifurcations[0].value - 1.0) < 1e-8
    assert not bp.stable[-1] and bp.stable[0]

    def rotation(y, lam):  # multipliers (1 + λ) e^{±0.7i} about a moving fixed point (λ, λ²)
        R = jnp.array([[jnp.cos(0.7), -jnp.sin(0.7)], [jnp.sin(0.7), jnp.cos(0.7)]])
        c = jnp.array([lam, lam**2])
        d = y - c
        return c + (1 + lam) * R @ d + 0.3 * jnp.array([d[0] ** 2, d[0] * d[1]])

    ns = continue_branch(rotation, jnp.array([-0.5, 0.25]), -0.5, 0.5)
    assert [x.type for x in ns.bifurcations] == [BifurcationType.NEIMARK_SACKER]
    assert abs(ns.bifurcations[0].value) < 1e-8
    np.testing.assert_allclose(np.abs(ns.bifurcations[0].multipliers), 1.0, atol=1e-8)
    # a loose location tolerance still names it (|μ| − 1 is then ~1e-3, not ≤ 1e-6: review finding)
    loose = continue_branch(rotation, jnp.array([-0.5, 0.25]), -0.5, 0.5, locate_tol=1e-3)
    assert [x.type for x in loose.bifurcations] == [BifurcationType.NEIMARK_SACKER]
    assert abs(loose.bifurcations[0].value) < 2e-3


def _stalling(stalled):
    """Fixed points y* = λ (multiplier 0.5) walking for y ≥ 0.3; below, the gait ends (STALL) and
    the step returns ``stalled(y, λ)``."""

    def P(y, lam):
        walk = y >= 0.3
        return jnp.where(walk, lam + 0.5 * (y - lam), stalled(y, lam)), jnp.where(walk, Status.WALKING, Status.STALL)

    return P


def test_the_walking_boundary_is_located_when_no_step_past_it_converges():
    """Past the stall an integrated map has no fixed point (Newton fails there): the boundary
    (here λ = 0.3) is still located to 1e-8 (bisection on the step length), not to ds_min, and a
    stalled trial that converges far outside the range (the time engine's did) is no range end."""
    for stalled in (lambda y, lam: y + 1.0, lambda y, lam: y + 1e-3 * (lam - 5.0)):
        b = continue_branch(_stalling(stalled), 1.0, 1.0, 0.0, ds_min=1e-4)
        assert b.end == "walking_boundary"
        (wb,) = b.bifurcations
        assert wb.type == BifurcationType.WALKING_BOUNDARY and abs(wb.value - 0.3) < 1e-8
        assert wb.value == b.values[-1] and np.all(np.diff(b.values) < 0)


def test_the_walking_boundary_of_a_curved_branch_whose_predictor_overshoots_into_the_stall():
    """y* = −√λ walks while y ≥ −0.5 (boundary λ = 0.25); the stalled step returns θ̇ = 0, a
    spurious fixed point that Newton from a stalled predictor converges to (as the time engine's
    stalled step does). The tangent predictor overshoots into the stall before the branch does,
    so one bisection on the step length stops short (by ~1e-3 here); repeated from each new point
    it reaches the boundary to 1e-8."""

    def P(y, lam):
        ys = -jnp.sqrt(jnp.abs(lam))
        walk = y >= -0.5
        return jnp.where(walk, ys + 0.5 * (y - ys), 0.0), jnp.where(walk, Status.WALKING, Status.STALL)

    for controls in ({}, {"ds": 0.2, "ds_max": 0.2}):
        b = continue_branch(P, -0.2, 0.04, 1.0, **controls)
        assert b.end == "walking_boundary" and [x.type for x in b.bifurcations] == [BifurcationType.WALKING_BOUNDARY]
        assert abs(b.bifurcations[0].value - 0.25) < 1e-8


def test_a_fold_just_before_the_walking_boundary_is_located_first():
    """A long step over a fold onto a stalled point: the turn is taken with shorter steps, so the
    fold (λ = 0) is located and the boundary (y = −0.2, λ = 0.04) is on the far side of it."""

    def P(y, lam):
        return y + 0.5 * (lam - y**2), jnp.where(y >= -0.2, Status.WALKING, Status.STALL)

    b = continue_branch(P, 0.3, 0.09, -1.0, ds=0.6, ds_max=0.6)
    assert [x.type for x in b.bifurcations] == [BifurcationType.FOLD, BifurcationType.WALKING_BOUNDARY]
    fold, wb = b.bifurcations
    assert abs(fold.value) < 1e-8 and abs(wb.value - 0.04) < 1e-8 and abs(wb.section_state[0] + 0.2) < 1e-8
    assert b.end == "walking_boundary"


def test_newton_stops_at_the_noise_floor_of_the_map():
    """A map with round-off-like noise (3e-10, no derivative) below ftol: Newton stops once the
    residual no longer falls (flagged), in a few iterations instead of max_iter, on the true branch."""

    def noisy(y, lam):
        return logistic(y, lam) + 3e-10 * jax.lax.stop_gradient(jnp.sin(1e13 * y))

    b = continue_branch(noisy, 0.5, 2.0, 2.8)
    assert b.end == "range" and len(b.values) > 5
    assert np.max(np.abs(b.section_states[:, 0] - (1 - 1 / b.values))) < 1e-9
    assert b.noise_floor[1:].mean() > 0.5 and np.max(b.newton_iterations[1:]) < 12
    quiet = continue_branch(logistic, 0.5, 2.0, 2.8)  # no noise: the step test stops Newton, no flag
    assert not quiet.noise_floor.any()


def test_period_two_branch_of_the_logistic_map_is_its_closed_form_two_cycle(logistic_cascade):
    b1, b2 = logistic_cascade
    assert b2.period == 2 and b2.end == "range" and b2.values[-1] == 3.5
    for v, orb in zip(b2.values, b2.orbits[:, :, 0]):
        np.testing.assert_allclose(sorted(orb), logistic_two_cycle(v), atol=1e-9)
    # its multiplier is μ = Π (λ (1 − 2 y_i)) over the cycle: stable up to 1 + √6, where it doubles again
    mu = b2.values**2 * np.prod(1 - 2 * b2.orbits[:, :, 0], axis=1)
    np.testing.assert_allclose(b2.multipliers[:, 0].real, mu, atol=1e-9)
    (pd4,) = b2.bifurcations
    assert pd4.type == BifurcationType.PERIOD_DOUBLING and pd4.period == 2
    assert abs(pd4.value - LOGISTIC_PD2) < 1e-8
    np.testing.assert_array_equal(b2.stable, b2.values < LOGISTIC_PD2)
    b4 = continue_period_doubling(logistic, pd4, (2.0, 3.5), max_points=6)  # the cascade: period 4
    assert b4.period == 4 and b4.orbits.shape[1] == 4
    y = b4.orbits[-1, 0, 0]
    for _ in range(4):
        y = logistic(y, b4.values[-1])
    assert abs(y - b4.orbits[-1, 0, 0]) < 1e-9 and np.ptp(b4.orbits[-1, :, 0]) > 1e-3


def test_period_two_branch_of_the_dt_wheel_is_a_true_two_cycle_of_the_closed_form_map(dt):
    b = dt.period2
    pd = dt.branch.bifurcations[1]
    assert b.period == 2 and len(b.values) > 5 and abs(b.values[0] - pd.value) < 1e-4
    y1, y2, K = b.orbits[:, 0, 0], b.orbits[:, 1, 0], b.values
    assert np.max(np.abs(dt_closed_loop(y1, K) - y2)) < 1e-9  # P(y₁) = y₂
    assert np.max(np.abs(dt_closed_loop(y2, K) - y1)) < 1e-9  # P(y₂) = y₁
    assert np.min(np.abs(y1 - y2)) > 1e-3  # not the fixed point
    # the 2-cycle's multiplier is the product of the two steps' derivatives (central differences;
    # not at the last point: the branch ends where the DT law's torso angle at y₂ reaches the clip
    # γ + ε of the torso range, a corner of the map (border collision) the smooth corrector cannot pass)
    h = 1e-6
    d = lambda y: (dt_closed_loop(y + h, K) - dt_closed_loop(y - h, K)) / (2 * h)
    assert np.max(np.abs(b.multipliers[:-1, 0].real - (d(y1) * d(y2))[:-1])) < 1e-7
    phi_at_end = paper.PHI0 + K[-1] * (y2[-1] - dt.problem.map.theta_dot_star)
    assert b.end == "step_too_small" and abs(phi_at_end - (float(P0.slope) + PHI_EPS)) < 1e-6


def test_orbit_diagram_collapses_onto_the_stable_branches(dt, logistic_cascade):
    # DT wheel: where |A + B K| < 0.9 every run collapses onto the continued θ̇*
    od = dt.problem.orbit_diagram(dt.branch, continuation_cli.ORBIT_VALUES, n_transient=continuation_cli.ORBIT_TRANSIENT,
                                  n_keep=continuation_cli.ORBIT_KEEP)  # the CLI's program (compiled once)
    c = dt.branch
    mu = np.interp(np.asarray(od.values), c.values, np.abs(c.multipliers[:, 0]))
    inside = mu < 0.9
    assert inside.sum() > 50 and np.asarray(od.walking)[inside].all()
    assert np.max(np.abs(np.asarray(od.iterates)[inside] - c.section_states[0, 0])) < 1e-10
    # logistic: on the stable 2-cycle the kept iterates alternate between the period-2 branch's points
    _, b2 = logistic_cascade
    k = b2.stable & (np.abs(b2.multipliers[:, 0]) < 0.9)
    lam = b2.values[k]
    y0 = np.broadcast_to(np.array([0.2, 0.7]), (lam.size, 2))
    od = orbit_diagram(logistic, lam, y0, n_transient=400, n_keep=6)
    assert k.sum() >= 3 and np.asarray(od.walking).all()
    for it, orb in zip(np.asarray(od.iterates), b2.orbits[k, :, 0]):
        assert np.max(np.abs(np.sort(it[:, -2:], axis=-1) - np.sort(orb))) < 1e-9


def test_integrated_branch_matches_the_closed_form_and_find_gait():
    b = continue_gait("phi", 0.30, 0.34, integrated=True, max_points=3)
    assert len(b.values) == 3 and b.end == "max_points"
    for v, y, mu in zip(b.values, b.section_states, b.multipliers):
        thd, r2 = _exact(v)
        assert abs(y[0] - thd) < 1e-9 and abs(mu[0] - r2) < 1e-9
    cyc = find_gait(float(b.values[-1]))
    assert abs(float(cyc.theta_dot) - b.section_states[-1, 0]) < 1e-10


def test_bad_input_is_a_clear_error(logistic_cascade):
    b1, _ = logistic_cascade
    pd = b1.bifurcations[0]
    cases = [
        (lambda: continue_gait("l3", 0.0, 1.0), "unknown parameter 'l3'"),
        (lambda: continue_gait("n_spokes", 8, 12), "unknown parameter 'n_spokes'"),
        (lambda: continue_gait("K", 0.0, 1.0, phi=paper.PHI0), "DT gain K is the parameter of controller 'dt'"),
        (lambda: continue_gait("slope", 0.0, 1.0, phi=paper.PHI0), "leaves its domain"),
        # the torso range moves with the slope: φ0 = 0.3 rad < γ = 0.31 at the end (review finding)
        (lambda: continue_gait("slope", 0.0, 0.31, phi=0.3), "leaves its domain at the torso angle"),
        (lambda: continue_gait("phi", 0.3, 2.0), "leaves its domain"),
        (lambda: continue_gait("phi", 0.3, 0.4, phi=0.3), "the range (--from/--to) is the torso angle"),
        (lambda: continue_gait("m2", 4.0, -1.0, phi=paper.PHI0), "leaves its domain"),
        (lambda: continue_gait("phi", 0.2, 0.4), "no gait at the start phi = 0.2"),
        (lambda: continue_gait("phi", 0.3, 0.3), "range is empty"),
        (lambda: continue_gait("phi", 0.3, 0.4, ds=1.0, ds_max=0.1), "ds_min <= ds <= ds_max"),
        (lambda: continue_branch(lambda y, lam: y + 1.0 + lam**2, 0.0, 0.0, 1.0), "no walking fixed point"),
        (lambda: continue_period_doubling(logistic, pd, (3.2, 3.5)), "lies outside the range"),
        (lambda: continue_period_doubling(logistic, b1.bifurcations[0].__class__(
            BifurcationType.FOLD, 3.0, pd.section_state, pd.multipliers), (2.0, 3.5)), "needs a period_doubling"),
        (lambda: orbit_diagram(logistic, [3.0, 3.1], np.zeros((3, 2))), "shape (L=2, M, ...)"),
    ]
    for call, needle in cases:
        with pytest.raises(RimlessError) as e:
            call()
        assert needle in str(e.value), (needle, str(e.value))


@pytest.fixture
def with_command(monkeypatch):
    if continuation_cli not in cli.COMMANDS:
        monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + (continuation_cli,))


def test_cli_json_table_plot_and_errors(with_command, dt, capsys, tmp_path):
    plot = tmp_path / "branch.png"
    assert cli.main(["continuation", "--param", "K", "--from", "-0.5", "--to", "1.5", "--controller", "dt",
                     "--json", "--orbit", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["param"] == "K" and out["period_steps"] == 1 and plot.stat().st_size > 0
    assert set(out["branch"][0]) == {"value", "theta_dot", "multipliers", "stable", "newton_iterations", "noise_floor"}
    assert len(out["branch"][0]["multipliers"][0]) == 2  # [re, im]
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert out["units"]["value"] == "s" and out["units"]["multipliers"] == "1"  # λ = K [s]
    c = dt.branch.bifurcations
    assert [(x["type"], x["value"]) for x in out["bifurcations"]] == [(x.type, x.value) for x in c]
    (p2,) = out["period2_branches"]
    assert p2["period_steps"] == 2 and not out["period2_failures"]
    assert [r["orbit_theta_dot"] for r in p2["branch"]] == dt.period2.orbits[:, :, 0].tolist()
    assert [c["side"] for c in out["crossing_branches"]] == [1, -1] and not out["crossing_failures"]
    for c in out["crossing_branches"]:
        api = dt.crossing[c["side"]]
        assert [r["value"] for r in c["branch"]] == api.values.tolist() and c["end"] == api.end
        assert [r["theta_dot"] for r in c["branch"]] == api.section_states[:, 0].tolist()
    assert cli.main(["continuation", "--param", "K", "--from", "-0.5", "--to", "1.5", "--controller", "dt",
                     "--json", "--no-switch", "--quiet"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["crossing_branches"] == off["period2_branches"] == [] and off["branch"] == out["branch"]
    od = out["orbit_diagram"]
    assert len(od["value"]) == continuation_cli.ORBIT_VALUES and len(od["theta_dot"][0][0]) == continuation_cli.ORBIT_KEEP
    assert {s for row in od["status"] for s in row} <= {"walking", "stall"}
    assert cli.main(["continuation", "--param", "phi", "--from", "0.3", "--to", "0.2"]) == 0
    table = capsys.readouterr().out
    assert "walking_boundary" in table and "theta_dot*" in table
    for argv, needle in [(["--param", "nope", "--from", "0", "--to", "1"], "unknown parameter"),
                         (["--param", "K", "--from", "0", "--to", "1", "--plot", str(tmp_path / "no" / "x.png")],
                          "--plot"),
                         (["--param", "phi", "--from", "0.3", "--to", "0.2", "--phi-deg", "nan"], "--phi-deg"),
                         (["--param", "phi", "--from", "0.3", "--to", "0.2", "--phi-deg", "18"], "--phi-deg"),
                         (["--param", "phi", "--from", "0.1", "--to", "0.3"], "no gait at the start")]:
        assert cli.main(["continuation", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1


def test_a_range_ending_just_above_the_walking_boundary_ends_at_the_range():
    """A step that jumps past the range onto a stalled point is first brought back to the range's
    end: the branch ends there ("range"), not at a walking boundary outside the range (review)."""
    pm = find_walking_boundary(P0)
    b = continue_gait("phi", 0.40, pm + 1e-4)
    assert b.end == "range" and b.values[-1] == pytest.approx(pm + 1e-4, abs=1e-12) and not b.bifurcations


def test_full_model_pfl_damping_branch_matches_newton_and_its_neimark_sacker_point_is_a_real_crossing():
    """The full model under PFL tracking φ0 (eq. 11), continued in k_d from 2 down to 0.001 1/s:
    at sampled points the branch is Newton's fixed point of the full map with its multipliers; the
    torso error's complex pair leaves the unit circle at a Neimark–Sacker point (the impacts pump
    the torso oscillation unless k_d damps it), confirmed on both sides by central-difference
    Jacobians of the map (no autodiff)."""
    import equinox as eqx

    from rimless_jax.continuation import continue_pfl_gain
    from rimless_jax.continuation.problems import PFL_CONFIG
    from rimless_jax.poincare import poincare_map, solve_limit_cycle
    from rimless_jax.simulate import SolverConfig

    br = continue_pfl_gain("kd", 2.0, 0.001, phi0=paper.PHI0, max_points=120)
    ns = [b for b in br.bifurcations if b.type == "neimark_sacker"]
    assert len(ns) == 1 and br.end == "range"
    kd_ns = float(ns[0].value)
    assert 0.001 < kd_ns < 0.2
    from rimless_jax.control.closed_loop import full_closed_loop, make_reference

    base = full_closed_loop(make_reference("none", paper.PHI0), WheelParams(), kp=100.0, kd=2.0)
    with_kd = lambda kd: eqx.tree_at(lambda s: s.policy.kd, base, jnp.asarray(kd, jnp.float64))
    newton = eqx.filter_jit(lambda s, y: solve_limit_cycle(s, y, PFL_CONFIG))
    by_size = lambda z: np.asarray(sorted(np.asarray(z), key=lambda v: (-abs(v), v.imag)))
    for k in (0, len(br.values) // 2, len(br.values) - 1):
        kd, y = float(br.values[k]), br.section_states[k]
        cyc = newton(with_kd(kd), jnp.asarray(y) + jnp.asarray([1e-3, 1e-3, 1e-3]))
        assert int(cyc.status) == Status.WALKING
        np.testing.assert_allclose(np.asarray(cyc.section_state), y, atol=1e-9)
        np.testing.assert_allclose(by_size(cyc.multipliers), by_size(br.multipliers[k]), atol=1e-8)
    # central differences of the TIME-engine map (adaptive steps in t with event location: an
    # integrator independent of the θ engine the branch used): the complex pair is outside the
    # unit circle below k_ns and inside above
    time_cfg = SolverConfig(engine="time")
    fd_map = eqx.filter_jit(lambda s, ys: jax.vmap(lambda v: poincare_map(s, v, time_cfg)[0])(ys))
    h = 1e-6
    steps = h * jnp.concatenate([jnp.eye(3), -jnp.eye(3)])
    for kd, outside in ((0.5 * kd_ns, True), (2.0 * kd_ns, False)):
        s = with_kd(kd)
        y = newton(s, jnp.asarray(br.section_states[-1] if outside else ns[0].section_state)).section_state
        Pv = fd_map(s, y + steps)
        J = np.asarray((Pv[:3] - Pv[3:]) / (2 * h)).T
        pair = by_size(np.linalg.eigvals(J))[:2]
        assert np.all(np.abs(pair.imag) > 1e-3)  # a complex pair, the torso error's oscillation
        assert (np.abs(pair[0]) > 1) == outside, (kd, np.abs(pair))


def test_cli_continues_the_full_model_in_a_pfl_gain(capsys):
    from rimless_jax.continuation import continue_pfl_gain

    assert cli.main(["continuation", "--param", "kd", "--from", "2", "--to", "0.001", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    api = continue_pfl_gain("kd", 2.0, 0.001, phi0=paper.PHI0)
    assert out["param"] == "kd" and out["units"]["value"] == "1/s"
    assert [b["type"] for b in out["bifurcations"]] == ["neimark_sacker"]
    assert out["bifurcations"][0]["value"] == pytest.approx(float(api.bifurcations[0].value), rel=1e-12)
    for argv in (["continuation", "--param", "kd", "--from", "2", "--to", "0.1", "--orbit"],
                 ["continuation", "--param", "kp", "--from", "-1", "--to", "5"],
                 ["continuation", "--param", "kp", "--from", "100", "--to", "10", "--controller", "ct"],
                 ["continuation", "--param", "kd", "--from", "20", "--to", "600"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("rimless-jax continuation: error:") and "\n" not in err, argv
    for kw, words in ((dict(controller="ct"), "reference"), (dict(param="bogus"), "unknown full-model parameter"),
                      (dict(start=float("nan")), "range"), (dict(stop=600.0), "theta_steps"),
                      (dict(param="phi", start=0.3, stop=0.2, controller="dt"), "constant reference"),
                      (dict(param="slope", start=0.0, stop=1.0), "leaves its domain"),
                      (dict(param="m2", start=2.0, stop=2.0), "empty"),
                      (dict(param="l2", start=0.05, stop=50.0), "full model's domain")):
        args = dict(param="kd", start=20.0, stop=1.0, phi0=paper.PHI0) | kw
        with pytest.raises(RimlessError, match=words):
            continue_pfl_gain(args.pop("param"), args.pop("start"), args.pop("stop"), **args)


def test_full_model_branch_in_a_wheel_field_and_in_phi0_is_newtons_cycle_of_a_freshly_built_loop(capsys):
    """The full model under PFL tracking φ0, continued in the slope (0 → 0.06 rad) and in φ0: at
    sampled points the branch is Newton's fixed point, with its multipliers, of a closed loop built
    from scratch at that λ (``with_fields`` + ``full_closed_loop``: not the map's own substitution);
    the CLI's ``--model full`` prints the API's branch."""
    import equinox as eqx

    from rimless_jax.continuation import continue_full_gait
    from rimless_jax.continuation.problems import PFL_CONFIG
    from rimless_jax.control.closed_loop import full_closed_loop, make_reference
    from rimless_jax.model.params import with_fields
    from rimless_jax.poincare import solve_limit_cycle

    newton = eqx.filter_jit(lambda s, y: solve_limit_cycle(s, y, PFL_CONFIG))
    by_size = lambda z: np.asarray(sorted(np.asarray(z), key=lambda v: (-abs(v), v.imag)))
    slope = continue_full_gait("slope", 0.0, 0.06, phi0=paper.PHI0, max_points=60)
    phi = continue_full_gait("phi", paper.PHI0, paper.PHI0 - 0.05, max_points=60)
    for br, build in ((slope, lambda v: full_closed_loop(make_reference("none", paper.PHI0),
                                                         with_fields(WheelParams(), slope=v))),
                      (phi, lambda v: full_closed_loop(make_reference("none", v), WheelParams()))):
        assert br.end == "range" and len(br.values) > 5
        assert br.values[-1] == pytest.approx(0.06 if br is slope else paper.PHI0 - 0.05, abs=1e-12)
        for k in (len(br.values) // 2, len(br.values) - 1):
            v, y = float(br.values[k]), br.section_states[k]
            cyc = newton(build(v), jnp.asarray(y) + 1e-3)
            assert int(cyc.status) == Status.WALKING
            np.testing.assert_allclose(np.asarray(cyc.section_state), y, atol=1e-9)
            np.testing.assert_allclose(by_size(cyc.multipliers), by_size(br.multipliers[k]), atol=1e-8)
    # downhill the gait speeds up (θ̇ < 0 grows in size) and stays stable
    assert np.all(np.diff(slope.section_states[:, 1]) < 0) and np.all(slope.stable)
    assert cli.main(["continuation", "--model", "full", "--param", "slope", "--from", "0", "--to", "0.06",
                     "--max-points", "60", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["param"] == "slope" and out["units"]["value"] == "rad"
    np.testing.assert_allclose([r["value"] for r in out["branch"]], slope.values, rtol=0, atol=1e-12)
    assert cli.main(["continuation", "--model", "full", "--param", "K", "--from", "0", "--to", "1",
                     "--controller", "dt"]) == 2
    assert "reduced-model parameter" in capsys.readouterr().err


def test_branch_point_switching_onto_the_crossing_branch_of_closed_form_maps():
    # logistic map: the branch 1 − 1/λ meets y = 0 at the transcritical point λ = 1 (μ = λ on y = 0)
    (bp,) = continue_branch(logistic, 0.5, 2.0, 0.5).bifurcations
    for side, end in ((1, 2.0), (-1, 0.5)):
        b = continue_branch_point(logistic, bp, (0.5, 2.0), side=side)
        assert b.end == "range" and b.values[-1] == pytest.approx(end) and abs(b.values[0] - 1.0) < 1e-2
        assert np.max(np.abs(b.section_states)) < 1e-12
        np.testing.assert_allclose(b.multipliers[:, 0].real, b.values, atol=1e-9)
        np.testing.assert_array_equal(b.stable, b.values < 1)
    # pitchfork y ↦ y + λ y − y³: from y = 0 onto λ = y² (a crossing branch with no λ part in its tangent)
    pitch = lambda y, lam: y + lam * y - y**3
    (bp,) = continue_branch(pitch, 0.0, -0.5, 0.5).bifurcations
    assert bp.type == BifurcationType.BRANCH_POINT and abs(bp.value) < 1e-8
    t1, t2 = branch_point_tangents(np.array([[bp.value, 0.0]]), lambda psi, a, b: float(psi[0] * (a[0] * b[1] + a[1] * b[0])))
    assert sorted(np.round(np.abs([t1, t2]), 12).tolist()) == [[0.0, 1.0], [1.0, 0.0]]
    for side in (1, -1):
        b = continue_branch_point(pitch, bp, (-0.5, 0.5), side=side)
        y = b.section_states[:, 0]
        assert b.end == "range" and b.values[-1] == pytest.approx(0.5) and np.all(side * y > 0)
        np.testing.assert_allclose(y**2, b.values, atol=1e-10)
        np.testing.assert_allclose(b.multipliers[:, 0].real, 1 - 2 * b.values, atol=1e-8)  # 1 + λ − 3y²


def test_branch_point_switching_in_two_dimensions_and_in_reverse_mode():
    """y₁ ↦ y₁ + λ y₁ − y₁² (transcritical at λ = 0 onto y₁ = λ) beside y₂ ↦ y₂/2 + λ/10 (y₂ = λ/5 on both
    branches): the null space mixes y and λ, so the SVD's rows and columns matter (n = 2); the same
    with reverse-over-reverse second derivatives (the time engine's mode)."""
    P = lambda y, lam: jnp.stack([y[0] + lam * y[0] - y[0] ** 2, 0.5 * y[1] + 0.1 * lam])
    for mode in ("forward", "reverse"):
        parent = continue_branch(P, jnp.array([0.0, -0.1]), -0.5, 0.5, jacobian=mode)
        (bp,) = parent.bifurcations
        assert bp.type == BifurcationType.BRANCH_POINT and abs(bp.value) < 1e-8
        for side in (1, -1):
            b = continue_branch_point(P, bp, (-0.5, 0.5), side=side, jacobian=mode)
            lam, y = b.values, b.section_states
            assert b.end == "range" and b.values[-1] == pytest.approx(0.5 if side > 0 else -0.5)
            np.testing.assert_allclose(y[:, 0], lam, atol=1e-10)
            np.testing.assert_allclose(y[:, 1], lam / 5, atol=1e-10)
            np.testing.assert_allclose(np.sort(b.multipliers.real, axis=1),
                                       np.sort(np.stack([1 - lam, np.full_like(lam, 0.5)], 1), axis=1), atol=1e-9)


def test_dt_gain_branch_point_switches_onto_the_constant_phi_cycles(dt):
    """At K₊ the DT loop's trivial branch y = θ̇* crosses the family of constant-φ cycles: each is a
    fixed point of the loop at K = (φ − φ0)/(θ̇*(φ) − θ̇*(φ0)), its multiplier A(φ) + B(φ) K."""
    (bp,) = [b for b in dt.branch.bifurcations if b.type == BifurcationType.BRANCH_POINT]
    m = dt.problem.map
    thd0 = float(m.theta_dot_star)
    open_loop = lambda v, ph: exact_poincare_map(v, ph, P0).theta_dot_next
    AB = jax.jit(jax.vmap(jax.grad(open_loop, argnums=(0, 1))))
    cycle = jax.jit(jax.vmap(lambda ph: exact_limit_cycle(ph, P0).theta_dot))
    halves = dt.crossing
    for side, b in halves.items():
        K, y = b.values, b.section_states[:, 0]
        phi = float(m.phi0) + K * (y - thd0)  # unclipped on these branches: checked against the closed form
        assert len(K) >= 10 and np.max(np.abs(y - thd0)) > 0.5
        assert np.all(np.abs(y[1:] - thd0) > 1e-4)  # off the parent branch θ̇ = θ̇*, which also passes the checks below
        np.testing.assert_allclose(y, np.asarray(cycle(jnp.asarray(phi))), atol=1e-11)
        A, B = (np.asarray(g) for g in AB(jnp.asarray(y), jnp.asarray(phi)))
        np.testing.assert_allclose(b.multipliers[:, 0].real, A + B * K, atol=1e-8)
        np.testing.assert_array_equal(b.stable, np.abs(A + B * K) < 1)
    # towards larger K the cycles slow down to the walking boundary φ_min; towards smaller K they
    # are the faster, stable cycles of larger φ (exchange of stability at the transcritical point)
    up, down = halves[1], halves[-1]
    assert up.end == "walking_boundary" and up.bifurcations[-1].type == BifurcationType.WALKING_BOUNDARY
    phi_end = float(m.phi0) + up.values[-1] * (up.section_states[-1, 0] - thd0)
    assert abs(phi_end - find_walking_boundary(P0)) < 1e-6
    assert not up.stable.any() and down.stable.all() and down.end == "range" and down.values[-1] == -0.5


def test_branch_point_switching_refuses_what_it_cannot_do(dt):
    (bp,) = [b for b in dt.branch.bifurcations if b.type == BifurcationType.BRANCH_POINT]
    (pd,) = [b for b in dt.branch.bifurcations if b.type == BifurcationType.PERIOD_DOUBLING]
    with pytest.raises(RimlessError, match="needs a branch_point"):
        dt.problem.crossing(pd)
    with pytest.raises(RimlessError, match="side must be"):
        dt.problem.crossing(bp, side=0)
    for bad in (float("nan"), float("inf"), -1e300, 0.0, "1e-3"):
        with pytest.raises(RimlessError, match="amplitude must be"):
            dt.problem.crossing(bp, amplitude=bad)
    with pytest.raises(RimlessError, match="rank_tol must be"):
        dt.problem.crossing(bp, rank_tol=float("nan"))
    with pytest.raises(RimlessError, match="no tangent"):
        dt.problem.crossing(dataclasses.replace(bp, tangent=None))
    with pytest.raises(RimlessError, match="outside the range"):
        continue_branch_point(dt.problem.map, bp, (0.0, 1.5))
    with pytest.raises(RimlessError, match="not a branch point"):  # a period doubling relabelled: F_u has full rank
        dt.problem.crossing(dataclasses.replace(pd, type=BifurcationType.BRANCH_POINT, tangent=bp.tangent))
    with pytest.raises(RimlessError, match="not a simple branch point"):  # y ↦ y + λ² + y²: an isolated point
        continue_branch_point(lambda y, lam: y + lam**2 + y**2, dataclasses.replace(bp, value=0.0,
                              section_state=np.zeros(1), tangent=np.array([0.0, 1.0])), (-1.0, 1.0))
