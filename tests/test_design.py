"""Tests for rimless_jax.design: CoT-optimal torso angle and mechanism design."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rimless_jax  # noqa: F401
from rimless_jax.design import cot_optimal_torso_angle, design_for_cot, design_for_impact
from rimless_jax.design import mechanism as M
from rimless_jax.design.gait_opt import _cot_objective, _speed, cot_speed_grid
from rimless_jax.errors import RimlessError
from rimless_jax.gait import cycle_energetics
from rimless_jax.gait import STALL_MARGIN_RAD, impact_optimal_torso_angle
from rimless_jax.model import WheelParams
from rimless_jax.numerics import value_and_grad_at
from rimless_jax.poincare import find_walking_boundary

BOX = dict(lower=(0.22, 0.04), upper=(0.30, 0.07))  # small box: cheap grid, l1 & l2 both free


_grad_x = value_and_grad_at  # the optimiser's own compiled value-and-gradient


def test_cot_optimal_phi_level_ground_is_the_stall_boundary():
    """CoT is increasing in φ: the optimum is the slowest gait, KKT at the active bound."""
    p = WheelParams()
    r = cot_optimal_torso_angle(p)
    assert r.phi == pytest.approx(find_walking_boundary(p) + STALL_MARGIN_RAD, abs=1e-9)
    assert r.active == "stall boundary" and r.projected_gradient == 0.0
    _, g = _grad_x(_cot_objective, r.phi, p)
    assert g[0] > 0  # multiplier of the active lower bound is positive
    cot = np.asarray(cot_speed_grid(jnp.linspace(r.lower, r.upper, 257), p)[0])  # the optimiser's grid shape
    assert np.all(cot >= r.cost_of_transport - 1e-14) and np.all(np.diff(cot) > 0)
    assert r.cost_of_transport < r.cost_of_transport_at_phi_star  # eq. (13)'s φ* is not CoT-optimal


def test_cot_optimal_phi_at_required_speed():
    p = WheelParams()
    pa = p
    r = cot_optimal_torso_angle(p, speed=0.35)
    assert r.active == "speed"
    assert float(_speed(jnp.asarray(r.phi), pa)) == pytest.approx(0.35, abs=1e-10)
    for d in (1e-4, 1e-3):  # every feasible perturbation is worse; infeasible ones are slower
        assert _grad_x(_cot_objective, r.phi + d, pa)[0] > r.cost_of_transport
        assert float(_speed(jnp.asarray(r.phi - d), pa)) < 0.35
    with pytest.raises(RimlessError, match="not reachable"):
        cot_optimal_torso_angle(p, speed=5.0)


def test_impact_design_optimum_verified_against_grid():
    r = design_for_impact()
    assert r.verified and r.projected_gradient <= 1e-6
    assert r.value < r.value_start
    a, b = r.extra["phi_range"]
    ps = impact_optimal_torso_angle(WheelParams())  # default range is φ* ± 5°, computed
    assert (a, b) == pytest.approx((ps - math.radians(5), ps + math.radians(5)), abs=1e-12)
    args = (WheelParams(), ("l1", "l2"), jnp.asarray(a), jnp.asarray(b))
    g1, g2 = np.meshgrid(np.linspace(0.15, 0.40, 41), np.linspace(0.01, 0.15, 41))
    vals = jax.jit(jax.vmap(lambda x: M.mean_impact_objective(x, args)))(jnp.asarray(np.stack([g1.ravel(), g2.ravel()], 1)))
    assert r.value <= float(jnp.min(vals)) + 1e-14
    assert r.extra["phi_min"] < b  # the design walks in the range


def test_cot_design_gradient_and_optimum():
    p = WheelParams()
    args = (p, ("l1", "l2"), jnp.asarray(0.3))
    r = design_for_cot(speed=0.3, **BOX)
    x = jnp.array([0.26, 0.05])
    _, g = _grad_x(M.cot_at_speed, x, args)  # IFT through the speed-pinned torso angle
    for i in range(2):
        h = 1e-6
        e = jnp.zeros(2).at[i].set(h)
        fd = (float(M.compiled_value(M.cot_at_speed)(x + e, args)) - float(M.compiled_value(M.cot_at_speed)(x - e, args))) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=1e-5)
    assert r.verified and r.value < r.value_start
    assert r.extra["speed"] == pytest.approx(0.3, abs=1e-9)


def test_cot_design_gradient_with_inactive_speed_constraint():
    """At v = 0.01 m/s the slowest gait (φ_min + δ) is fast enough: the gradient must carry
    dφ_min/dp (IFT on the stall margin), checked against central differences."""
    args = (WheelParams(), ("l1", "l2"), jnp.asarray(0.01))
    x = jnp.array([0.26, 0.05])
    val, g = _grad_x(M.cot_at_speed, x, args)
    slowest = cycle_energetics(find_walking_boundary(WheelParams()) + STALL_MARGIN_RAD, WheelParams())
    assert val == pytest.approx(float(slowest.cost_of_transport), rel=1e-12)  # φ = φ_min + δ
    for i in range(2):
        h = 1e-6
        e = jnp.zeros(2).at[i].set(h)
        fd = (_grad_x(M.cot_at_speed, x + e, args)[0] - _grad_x(M.cot_at_speed, x - e, args)[0]) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=1e-5)
    # an infeasible design: +inf with a finite (zero) gradient, no NaN
    v, g_bad = _grad_x(M.cot_at_speed, jnp.array([0.26, 0.05]), (args[0], args[1], jnp.asarray(5.0)))
    assert v == float("inf") and np.all(np.isfinite(g_bad))


def test_design_errors():
    with pytest.raises(RimlessError, match="lower < upper"):
        design_for_impact(lower=(0.3, 0.05), upper=(0.2, 0.1))
    with pytest.raises(RimlessError, match="not one of"):
        design_for_impact(names=("slope",), lower=(0.0,), upper=(0.1,))
    with pytest.raises(RimlessError, match="no walking gait"):  # tiny torso: the wheel cannot walk on level ground
        design_for_impact(lower=(0.3, 0.0005), upper=(0.4, 0.001))
    with pytest.raises(RimlessError, match="required speed"):
        design_for_cot(speed=5.0, **BOX)


def test_cli_design_json_and_bad_input(capsys):
    from rimless_jax.cli import main

    assert main(["design", "--objective", "impact", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("optimum", "value_before", "value_after", "iterations", "verified", "projected_gradient"):
        assert k in out
    assert out["verified"]
    assert main(["design", "--names", "l1,zz"]) == 2
    assert "zz" in capsys.readouterr().err


def test_cli_design_box_and_torso_range_are_the_apis(capsys):
    """``--lower/--upper/--phi-range-deg`` reach ``design_for_impact``: the CLI's optimum is the
    API's for that box and range, lies in the box, and the range is echoed in radians."""
    from rimless_jax.cli import main

    assert main(["design", "--objective", "impact", "--lower", "0.2,0.02", "--upper", "0.3,0.05",
                 "--phi-range-deg", "15,25", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    api = design_for_impact(lower=(0.2, 0.02), upper=(0.3, 0.05), phi_range=(math.radians(15), math.radians(25)))
    np.testing.assert_allclose(out["phi_range"], [math.radians(15), math.radians(25)], rtol=0, atol=1e-15)
    for i, name in enumerate(("l1", "l2")):
        assert out["optimum"][name] == pytest.approx(float(api.x[i]), abs=1e-12)
        assert (0.2, 0.02)[i] <= out["optimum"][name] <= (0.3, 0.05)[i]
    assert out["value_after"] == pytest.approx(api.value, abs=1e-14)
    assert out["value_after"] <= out["value_before"] and out["verified"]
