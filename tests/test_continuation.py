"""Continuation of limit cycles (issue 13, part 1): branches against direct Newton and the closed
form, located bifurcations against analytic values, the walking boundary, bad input."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax import cli
from rimless_jax.cli import continuation as continuation_cli
from rimless_jax.continuation import BifurcationType, continue_branch, continue_gait, dt_gain_crossings
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper, with_fields
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_gait, find_walking_boundary

P0 = WheelParams()


def _exact(phi, p=P0):
    c = exact_limit_cycle(jnp.asarray(phi, jnp.float64), p)
    return float(c.theta_dot), float(c.multiplier)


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


def test_dt_gain_crossings_are_those_of_the_linearised_loop():
    phi0 = paper.PHI0
    thd = exact_limit_cycle(jnp.asarray(phi0), P0).theta_dot
    f = lambda v, ph: exact_poincare_map(v, ph, P0).theta_dot_next
    A, B = (float(g) for g in jax.grad(f, argnums=(0, 1))(thd, jnp.asarray(phi0)))
    k_plus, k_minus = (1 - A) / B, (-1 - A) / B
    assert -0.5 < k_plus < 0 < k_minus < 1.5  # the example
    b = continue_gait("K", -0.5, 1.5, phi=phi0, controller="dt")
    assert b.end == "range"
    assert [x.type for x in b.bifurcations] == [BifurcationType.BRANCH_POINT, BifurcationType.PERIOD_DOUBLING]
    assert abs(b.bifurcations[0].value - k_plus) < 1e-6 and abs(b.bifurcations[1].value - k_minus) < 1e-6
    assert np.max(np.abs(b.section_states[:, 0] - float(thd))) < 1e-12  # θ̇* is the cycle for every K
    assert np.max(np.abs(b.multipliers[:, 0] - (A + B * b.values))) < 1e-9
    np.testing.assert_array_equal(b.stable, (b.values > k_plus) & (b.values < k_minus))
    c = dt_gain_crossings(phi0, P0)
    assert abs(c.K_plus - k_plus) < 1e-12 and abs(c.K_minus - k_minus) < 1e-12


def test_generic_fold_branch_point_period_doubling_and_neimark_sacker():
    # F = (λ − y²)/2: fold at λ = 0, y = 0; the branch turns and leaves the range at λ = 1
    fold = continue_branch(lambda y, lam: y + 0.5 * (lam - y**2), 1.0, 1.0, -1.0)
    assert fold.end == "range" and fold.values[-1] == 1.0 and fold.section_states[-1, 0] == pytest.approx(-1.0)
    assert [(x.type, round(x.value, 8) + 0.0) for x in fold.bifurcations] == [(BifurcationType.FOLD, 0.0)]
    assert abs(fold.bifurcations[0].section_state[0]) < 1e-4
    # logistic map: y* = 1 − 1/λ, μ = 2 − λ: period doubling at λ = 3, transcritical with y = 0 at λ = 1
    logistic = lambda y, lam: lam * y * (1 - y)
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


def test_integrated_branch_matches_the_closed_form_and_find_gait():
    b = continue_gait("phi", 0.30, 0.34, integrated=True, max_points=3)
    assert len(b.values) == 3 and b.end == "max_points"
    for v, y, mu in zip(b.values, b.section_states, b.multipliers):
        thd, r2 = _exact(v)
        assert abs(y[0] - thd) < 1e-9 and abs(mu[0] - r2) < 1e-9
    cyc = find_gait(float(b.values[-1]))
    assert abs(float(cyc.theta_dot) - b.section_states[-1, 0]) < 1e-10


def test_bad_input_is_a_clear_error():
    cases = [
        (lambda: continue_gait("l3", 0.0, 1.0), "unknown parameter 'l3'"),
        (lambda: continue_gait("n_spokes", 8, 12), "unknown parameter 'n_spokes'"),
        (lambda: continue_gait("K", 0.0, 1.0, phi=paper.PHI0), "DT gain K is the parameter of controller 'dt'"),
        (lambda: continue_gait("slope", 0.0, 1.0, phi=paper.PHI0), "leaves its domain"),
        (lambda: continue_gait("phi", 0.3, 2.0), "leaves its domain"),
        (lambda: continue_gait("m2", 4.0, -1.0, phi=paper.PHI0), "leaves its domain"),
        (lambda: continue_gait("phi", 0.2, 0.4), "no gait at the start phi = 0.2"),
        (lambda: continue_gait("phi", 0.3, 0.3), "range is empty"),
        (lambda: continue_gait("phi", 0.3, 0.4, ds=1.0, ds_max=0.1), "ds_min <= ds <= ds_max"),
        (lambda: continue_branch(lambda y, lam: y + 1.0 + lam**2, 0.0, 0.0, 1.0), "no walking fixed point"),
    ]
    for call, needle in cases:
        with pytest.raises(RimlessError) as e:
            call()
        assert needle in str(e.value), (needle, str(e.value))


@pytest.fixture
def with_command(monkeypatch):
    if continuation_cli not in cli.COMMANDS:
        monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + (continuation_cli,))


def test_cli_json_table_plot_and_errors(with_command, capsys, tmp_path):
    plot = tmp_path / "branch.png"
    assert cli.main(["continuation", "--param", "K", "--from", "-0.5", "--to", "1.5", "--controller", "dt",
                     "--json", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["param"] == "K" and plot.stat().st_size > 0
    assert set(out["branch"][0]) == {"value", "theta_dot", "multipliers", "stable"}
    assert len(out["branch"][0]["multipliers"][0]) == 2  # [re, im]
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert out["units"]["value"] == "s" and out["units"]["multipliers"] == "1"  # λ = K [s]
    c = dt_gain_crossings(paper.PHI0, P0)
    assert [(x["type"], round(x["value"], 6)) for x in out["bifurcations"]] == [
        ("branch_point", round(c.K_plus, 6)), ("period_doubling", round(c.K_minus, 6))]
    assert cli.main(["continuation", "--param", "phi", "--from", "0.3", "--to", "0.2"]) == 0
    table = capsys.readouterr().out
    assert "walking_boundary" in table and "theta_dot*" in table
    for argv, needle in [(["--param", "nope", "--from", "0", "--to", "1"], "unknown parameter"),
                         (["--param", "K", "--from", "0", "--to", "1", "--plot", str(tmp_path / "no" / "x.png")],
                          "--plot"),
                         (["--param", "phi", "--from", "0.3", "--to", "0.2", "--phi-deg", "nan"], "--phi-deg"),
                         (["--param", "phi", "--from", "0.1", "--to", "0.3"], "no gait at the start")]:
        assert cli.main(["continuation", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1


def test_a_range_ending_just_above_the_walking_boundary_ends_at_the_range():
    """A step that jumps past the range onto a stalled point is first brought back to the range's
    end: the branch ends there ("range"), not at a walking boundary outside the range (review)."""
    from rimless_jax.poincare import find_walking_boundary

    pm = find_walking_boundary(P0)
    b = continue_gait("phi", 0.40, pm + 1e-4, phi=0.3)
    assert b.end == "range" and b.values[-1] == pytest.approx(pm + 1e-4, abs=1e-12) and not b.bifurcations
