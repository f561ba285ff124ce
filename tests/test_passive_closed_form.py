"""The passive rimless wheel (m2 = 0, point mass at the hip) against its textbook closed form.

Drake's default ``RimlessWheel`` (m = 1, l = 1, g = 9.81, n = 8, γ = 0.08). With k = g/l and
θ measured from the vertical (rolling θ̇ > 0), ½θ̇² + k cos θ is conserved on a stance,
θ̇⁺ = cos(2α) θ̇⁻ at impact, so the fixed point is θ̇*⁺ = cot(2α) √(4k sin α sin γ) and the
stance time is an incomplete elliptic integral of the first kind (see
benchmarks/bench_peers.py). tests/test_poincare.py already checks the fixed point through
Newton on Table-1-like parameters; this file adds the *times* (period, impact times) and the
N-step transient, which are independent of our quadrature and integrator.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import ellipkinc

from rimless_jax.model import WheelParams
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map
from rimless_jax.simulate import Status, reduced_system, rollout

G, L, GAM, N = 9.81, 1.0, 0.08, 8
A = math.pi / N
K = G / L


def stance_time(theta_a, omega_a, theta_b):
    """∫ dθ/θ̇ from θa to θb with θ̇² = ωa² + 2k(cos θa − cos θ), via F(φ | m)."""
    c = omega_a**2 - 2 * K * (1 - math.cos(theta_a))  # θ̇² at the apex θ = 0
    m = -4 * K / c
    return 2 / math.sqrt(c) * (ellipkinc(theta_b / 2, m) - ellipkinc(theta_a / 2, m))


@pytest.fixture(scope="module")
def params():
    return WheelParams(l1=L, l2=0.0, m1=1.0, m2=0.0, I1=0.0, I2=0.0, g=G, slope=GAM, n_spokes=N)


def test_steady_rolling_speed_and_period(params):
    w_post = math.sqrt(4 * K * math.sin(A) * math.sin(GAM)) / math.tan(2 * A)
    period = stance_time(GAM - A, w_post, GAM + A)
    # our section θ = 0 is Drake's θ = γ; speed there on the cycle, sign flipped (θ̇_ours < 0)
    w_sec = math.sqrt(w_post**2 + 2 * K * (math.cos(GAM - A) - math.cos(GAM)))
    cyc = exact_limit_cycle(0.3, params)
    assert abs(float(cyc.theta_dot) + w_sec) < 1e-12
    assert abs(float(cyc.multiplier) - math.cos(2 * A) ** 2) < 1e-14
    step = exact_poincare_map(cyc.theta_dot, 0.3, params)
    assert abs(float(step.theta_dot_post) + w_post) < 1e-12
    assert abs(float(step.period) - period) < 1e-10


def test_rollout_transient_matches_closed_form(params):
    w0s = np.array([0.6, 2.0, 3.0])
    n_steps = 3
    system = reduced_system(jnp.asarray(0.3), params)
    x0 = jnp.stack([jnp.zeros(3), -jnp.asarray(w0s)], -1)
    r = jax.jit(jax.vmap(lambda x: rollout(system, x, n_steps)))(x0)
    assert np.all(np.asarray(r.status) == Status.WALKING)
    for i, w0 in enumerate(w0s):
        w_pre = math.sqrt(w0**2 + 2 * K * (math.cos(GAM) - math.cos(GAM + A)))
        t = stance_time(GAM, w0, GAM + A)
        for k in range(n_steps):
            assert abs(-float(r.steps.x_pre[i, k, 1]) - w_pre) < 1e-9
            assert abs(float(r.steps.x_post[i, k, 1]) + math.cos(2 * A) * w_pre) < 1e-9
            # absolute times accumulate the per-phase error (~1e-10 each away from stall); a step
            # the θ engine flags near_stall (slow w0 = 0.6 over the top) is documented as less
            # accurate in time (simulate.theta): measured 6e-9 there with 4 steps per phase
            tol = 5e-8 if bool(r.steps.near_stall[i, k]) else 5e-9
            assert abs(float(r.steps.t_impact[i, k]) - t) < tol
            w_post = math.cos(2 * A) * w_pre
            w_pre = math.sqrt(w_post**2 + 4 * K * math.sin(A) * math.sin(GAM))
            t += stance_time(GAM - A, w_post, GAM + A)


def test_cli_cycle_of_the_passive_wheel_is_the_textbook_gait(capsys):
    """``rimless-jax cycle`` on Drake's passive wheel (the gait API's Newton on the θ engine):
    speed, period, multiplier cos²(2α), energy lost, step length and speed from the closed form."""
    import json

    from rimless_jax.cli import main

    sets = [f"{k}={v}" for k, v in dict(l1=L, l2=0, m1=1, m2=0, I1=0, I2=0, g=G, n_spokes=N, slope=GAM).items()]
    assert main(["cycle", *sum((["--set", s] for s in sets), []), "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    w_post = math.sqrt(4 * K * math.sin(A) * math.sin(GAM)) / math.tan(2 * A)
    w_pre = w_post / math.cos(2 * A)
    w_sec = math.sqrt(w_post**2 + 2 * K * (math.cos(GAM - A) - math.cos(GAM)))
    period = stance_time(GAM - A, w_post, GAM + A)
    assert abs(out["theta_dot"] + w_sec) < 1e-9
    assert abs(out["period"] - period) < 1e-8
    # Newton's Jacobian is the θ engine's (forward mode); this slow gait passes close to the apex
    # (near stall), where the derivative of its 4-step map is good to ~1e-8
    assert abs(out["multiplier"] - math.cos(2 * A) ** 2) < 1e-7
    assert abs(out["energy_lost_per_impact"] - 0.5 * (w_pre**2 - w_post**2)) < 1e-9  # m = 1, l = 1
    assert abs(out["step_length"] - 2 * L * math.sin(A)) < 1e-12
    assert abs(out["speed"] - 2 * L * math.sin(A) / period) < 1e-8
    assert out["phi_min"] == pytest.approx(GAM)  # no torso: every angle in the range walks
