"""The full-model closed loop (issue 17, untested item 1), TIMEOUT (item 4) and batched IFT
gradients with a failed member (item 2).

Independent truths: the per-step contraction of a simulated closed-loop run must equal the
dominant Floquet multiplier of the closed-loop fixed point that Newton finds on the 3-D section
map; a saturated PFL torque never exceeds ``u_max`` (recomputed from the dense trajectory); a
phase longer than ``t_max`` is TIMEOUT in both engines; and a failed member of a vmapped IFT
gradient contributes an exact zero while the others equal the gradient of the closed-form
cycle's speed.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.control import design_dt
from rimless_jax.control.closed_loop import actual_cycle, full_closed_loop
from rimless_jax.control.dt import DTTorso
from rimless_jax.gait import cycle_speed
from rimless_jax.model import WheelParams
from rimless_jax.poincare import exact_limit_cycle, poincare_map, solve_limit_cycle
from rimless_jax.simulate import SolverConfig, reduced_system, rollout
from rimless_jax.status import Status

PHI0 = math.radians(18.26)


@pytest.fixture(scope="module")
def dt_loop():
    p = WheelParams()
    design = design_dt(p, PHI0, n_samples=400, n_check=0)
    return p, design, full_closed_loop(DTTorso(design), p)


def test_full_model_dt_closed_loop_contracts_at_its_floquet_rate(dt_loop):
    """DT + PFL on the full model: the rollout's error ratio tends to the Newton cycle's
    dominant multiplier, and the cycle sits near the DT design's θ̇*."""
    p, design, system = dt_loop
    thd = float(design.theta_dot_star)
    cyc = actual_cycle(system, [PHI0, thd, 0.0])
    assert int(cyc.status) == Status.WALKING and float(cyc.residual) < 1e-9
    y_star = np.asarray(cyc.section_state)
    assert abs(y_star[1] - thd) < 0.05  # PFL tracks φ_ref, so the full cycle is near the reduced one
    mult = np.asarray(cyc.multipliers)
    assert float(np.max(np.abs(mult))) < 1  # the closed loop is stable
    x0 = jnp.array([0.0, PHI0, thd + 0.05, 0.0])
    run = rollout(system, x0, 16)
    assert int(run.status) == Status.WALKING
    err = np.asarray(run.steps.x_end[:, 1:]) - y_star
    assert np.linalg.norm(err[-1]) < 1e-3 * np.linalg.norm(err[0])
    # the linear map e_{k+1} = J e_k fitted to the simulated errors (after the fast torso
    # transient) has the dominant (complex) multipliers Newton's Jacobian has
    J, *_ = np.linalg.lstsq(err[2:-1], err[3:], rcond=None)
    fitted = sorted(np.linalg.eigvals(J.T), key=lambda z: (-abs(z), z.imag))[:2]
    newton = sorted(mult, key=lambda z: (-abs(z), z.imag))[:2]
    np.testing.assert_allclose(np.asarray(fitted), np.asarray(newton), atol=2e-3)


def test_saturated_pfl_torque_respects_u_max(dt_loop):
    p, design, _ = dt_loop
    u_max = 0.3
    system = full_closed_loop(DTTorso(design), p, u_max=u_max)
    x0 = jnp.array([0.0, PHI0 + 0.1, float(design.theta_dot_star), 0.0])
    run = rollout(system, x0, 16)  # the same n_steps as above: one compiled rollout
    assert int(run.n_completed) >= 1
    xs = np.asarray(run.steps.x_start[: int(run.n_completed)])
    ctx = jax.vmap(system.policy.at_section)(jnp.asarray(xs))
    u = np.asarray(jax.vmap(system.policy)(jnp.asarray(xs), ctx))
    assert np.all(np.abs(u) <= u_max + 1e-12)
    unsat = np.asarray(jax.vmap(full_closed_loop(DTTorso(design), p).policy)(jnp.asarray(xs), ctx))
    assert np.any(np.abs(unsat) > u_max)  # the bound was active, so the clip was exercised


@pytest.mark.parametrize("engine", ["theta", "time"])
def test_a_phase_longer_than_t_max_is_timeout(engine):
    cfg = SolverConfig(engine=engine, t_max=0.05)
    y1, rec = jax.jit(lambda y: poincare_map(reduced_system(PHI0), y, cfg))(-1.0)
    assert int(rec.status) == Status.TIMEOUT
    assert np.isfinite(float(y1)) and np.isfinite(float(rec.t_end))
    ok = poincare_map(reduced_system(PHI0), -1.0, SolverConfig(engine=engine))[1]
    assert int(ok.status) == Status.WALKING and float(ok.t_impact) > 0.05  # so t_max really cut it


def test_batched_ift_gradient_with_a_failed_member():
    """vmap(grad(solve_limit_cycle)) over torso angles, one below the walking boundary: that member
    is a failed status with an exact zero gradient, the others equal the gradient of the
    closed-form cycle's speed (an independent truth)."""
    p = WheelParams()
    phis = jnp.array([0.28, PHI0, 0.40, 0.05])  # 0.05 rad < φ_min ≈ 0.24: no gait; 0.28: not near stall

    def speed(phi):
        guess = jax.lax.stop_gradient(jnp.where(exact_limit_cycle(phi, p).theta_dot < 0,
                                                exact_limit_cycle(phi, p).theta_dot, -1.0))
        cyc = solve_limit_cycle(reduced_system(phi, p), guess)
        ok = cyc.status == Status.WALKING
        return jnp.where(ok, cyc.speed, 0.0), cyc.status

    grads, status = jax.jit(jax.vmap(jax.grad(speed, has_aux=True)))(phis)
    grads, status = np.asarray(grads), np.asarray(status)
    assert status[-1] != Status.WALKING and np.all(status[:-1] == Status.WALKING)
    assert np.all(np.isfinite(grads)) and grads[-1] == 0.0
    # each walking member's gradient is that of the closed-form cycle's speed (d/T at the exact
    # fixed point: an independent truth, cheap to compile; IFT vs finite differences: test_poincare)
    exact = jax.jit(jax.vmap(jax.grad(lambda ph: cycle_speed(ph, p))))(phis[:3])
    # (rtol: the θ engine's 4-step period is ~5e-8 off at φ = 0.28, closer to the walking boundary)
    np.testing.assert_allclose(grads[:3], np.asarray(exact), rtol=2e-7)


@pytest.mark.parametrize("backward", ["forward", "reverse"])
def test_ift_gradient_through_the_time_engine_is_the_closed_forms(backward, monkeypatch):
    """``jax.grad`` of a cycle integrated by the time engine: the IFT backward pass takes JVPs of
    the map in forward mode (``SolverConfig.autodiff="forward"``, as Newton does, where it
    transposed diffrax's checkpointed solves before), or, for a system with more scalars than
    ``FORWARD_MAX_TANGENTS``, one VJP of the map in reverse mode; either way d speed / d(φ, l2)
    equals the gradient of the closed-form cycle's speed (an independent truth)."""
    import rimless_jax.numerics.fixed_points as fixed_points
    from rimless_jax.model.params import with_fields

    if backward == "reverse":
        monkeypatch.setattr(fixed_points, "FORWARD_MAX_TANGENTS", 0)

    p = WheelParams()

    def speed(phi, l2):
        q = with_fields(p, l2=l2)
        return solve_limit_cycle(reduced_system(phi, q), jnp.asarray(-1.07), SolverConfig(engine="time")).speed

    args = (jnp.asarray(PHI0), jnp.asarray(float(p.l2)))
    got = jax.jit(jax.grad(speed, argnums=(0, 1)))(*args)
    exact = jax.jit(jax.grad(lambda ph, l2: cycle_speed(ph, with_fields(p, l2=l2)), argnums=(0, 1)))(*args)
    np.testing.assert_allclose(np.asarray(got), np.asarray(exact), rtol=1e-7)
