"""Hybrid simulation: events, status codes, batching, rollouts."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.model import WheelParams
from rimless_jax.poincare import exact_poincare_map, poincare_map
from rimless_jax.simulate import (
    PDTorsoHold,
    SolverConfig,
    Status,
    full_system,
    hybrid_step,
    reduced_system,
    rollout,
    segment_rollout,
)

PHI = math.radians(18.26)


@pytest.fixture(scope="module")
def batched_map():
    sys = reduced_system(jnp.asarray(PHI))
    return jax.jit(jax.vmap(lambda y: poincare_map(sys, y)))


def test_heel_strike_is_located_precisely(batched_map):
    ys = jnp.array([-0.7, -1.0, -2.5])
    _, step = batched_map(ys)
    assert np.all(np.asarray(step.status) == Status.WALKING)
    np.testing.assert_allclose(step.x_pre[:, 0], -math.pi / 10, atol=1e-12)
    np.testing.assert_allclose(step.x_end[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(step.x_post[:, 0], math.pi / 10, atol=1e-15)


def test_failures_are_status_codes_and_do_not_poison_the_batch():
    """A batch mixing walking, stalling (too slow to climb over the foot) and reverse rolling."""
    sys = reduced_system(jnp.asarray(PHI))
    x0 = jnp.array([[0.0, -1.0], [0.25, -0.05], [0.0, -2.0], [0.0, 0.3], [0.0, -1.5]])
    step = jax.jit(jax.vmap(lambda x: hybrid_step(sys, x, SolverConfig(engine="theta", fallback=True))))(x0)
    status = np.asarray(step.status)
    assert list(status) == [Status.WALKING, Status.STALL, Status.WALKING, Status.BACKWARD, Status.WALKING]
    # without the fallback the θ engine reports the rolling-back start as outside its domain
    plain = jax.jit(jax.vmap(lambda x: hybrid_step(sys, x, SolverConfig(engine="theta"))))(x0)
    assert list(np.asarray(plain.status)) == [0, 1, 0, Status.ROLLBACK, 0]
    assert np.all(np.isfinite(np.asarray(step.x_end)))
    # walking members agree with the closed form, as if simulated alone
    ok = status == Status.WALKING
    exact = [float(exact_poincare_map(y, PHI, WheelParams()).theta_dot_next) for y in np.asarray(x0)[ok, 1]]
    np.testing.assert_allclose(np.asarray(step.x_end)[ok, 1], exact, atol=1e-9)
    # the stalled one stopped with θ̇ = 0 on the way up, the reversed one hit the rear spoke
    assert abs(float(step.x_pre[1, 1])) < 1e-9 and 0 < float(step.x_pre[1, 0]) < 0.25
    np.testing.assert_allclose(float(step.x_pre[3, 0]), math.pi / 10, atol=1e-12)


def test_grad_of_batch_is_finite_despite_failures():
    """Masking failed members by status gives finite gradients for the whole batch."""
    sys = reduced_system(jnp.asarray(PHI))

    def masked(x):
        step = hybrid_step(sys, x)
        return jnp.where(step.status == Status.WALKING, step.x_end[1], 0.0)

    x0 = jnp.array([[0.0, -1.0], [0.25, -0.05], [0.0, 0.3]])
    g = jax.jit(jax.grad(lambda xs: jnp.sum(jax.vmap(masked)(xs))))(x0)
    assert np.all(np.isfinite(np.asarray(g)))
    assert float(g[0, 1]) > 0 and np.all(np.asarray(g[1:]) == 0.0)


def test_vmap_over_parameters():
    """A batch of spoke lengths in one call: each equals its own closed-form map."""
    l1s = jnp.array([0.22, 0.26, 0.30])
    base = WheelParams()

    @jax.jit
    @jax.vmap
    def f(l1):
        p = eqx.tree_at(lambda p: p.l1, base, l1)
        return poincare_map(reduced_system(jnp.asarray(PHI), p), jnp.asarray(-1.2))[0]

    out = f(l1s)
    for l1, o in zip(np.asarray(l1s), np.asarray(out)):
        e = exact_poincare_map(-1.2, PHI, WheelParams(l1=float(l1))).theta_dot_next
        assert abs(float(o) - float(e)) < 1e-9


def test_full_model_rollout_from_paper_initial_state():
    """The paper's initial state (0, π/2 + γ, 1/2, 0): the wheel first rolls backwards; with a
    stiff torso hold it turns around and walks; times increase and steps are recorded."""
    p = WheelParams()
    x0 = jnp.array([0.0, math.pi / 2, 0.5, 0.0])
    run = eqx.filter_jit(rollout)
    hold = lambda ref: full_system(PDTorsoHold(phi_ref=jnp.asarray(ref), kp=jnp.asarray(400.0), kd=jnp.asarray(40.0)), p)
    # torso brought back to 0.4 rad: the wheel keeps rolling backwards onto its rear spoke
    weak = run(hold(0.4), x0, 6)
    assert int(weak.status) == Status.BACKWARD and int(weak.n_completed) == 0
    np.testing.assert_allclose(float(weak.steps.x_pre[0, 0]), p.alpha, atol=1e-11)
    r = run(hold(1.2), x0, 6)
    assert int(r.status) == Status.WALKING and int(r.n_completed) == 6
    t = np.asarray(r.steps.t_end)
    assert np.all(np.diff(t) > 0) and np.all(np.asarray(r.steps.t_impact) < t)
    np.testing.assert_allclose(r.steps.x_pre[:, 0], -p.alpha, atol=1e-11)
    np.testing.assert_allclose(r.steps.x_end[:, 0], 0.0, atol=1e-11)
    assert np.all(np.asarray(r.steps.x_end[:, 2]) < 0)  # walking forwards at every section
    assert np.all(np.asarray(r.steps.energy_lost) > 0)


def test_rollout_freezes_after_failure():
    """A trajectory that stalls keeps its status; later steps do not resurrect it."""
    sys = reduced_system(jnp.asarray(0.1))  # below the walking boundary on level ground
    r = eqx.filter_jit(rollout)(sys, jnp.array([0.0, -1.0]), 10)
    st = np.asarray(r.steps.status)
    k = int(np.argmax(st != Status.WALKING))  # first failed step
    assert int(r.status) == Status.STALL and k >= 1  # it coasts a step or more, then stalls
    assert np.all(st[:k] == Status.WALKING) and np.all(st[k:] == Status.STALL)
    assert int(r.n_completed) == k
    speeds = np.asarray(r.steps.x_end[:k, 1])
    assert np.all(np.diff(np.abs(speeds)) < 0)  # no gait: each step is slower
    # the failed step records when it failed; frozen steps after it repeat that record
    t = np.asarray(r.steps.t_end)
    assert t[k] > t[k - 1] and np.all(t[k:] == t[k])


def test_max_steps_is_reported():
    sys = reduced_system(jnp.asarray(PHI))
    step = jax.jit(lambda y: hybrid_step(sys, sys.from_section(y), SolverConfig(engine="time", max_steps=3)))(jnp.asarray(-1.0))
    assert int(step.status) == Status.MAX_STEPS


def test_systems_can_be_built_inside_jit():
    """Constructing a system under jit (e.g. from traced parameters) does not branch on tracers."""
    f = jax.jit(lambda y, ref: poincare_map(full_system(PDTorsoHold(phi_ref=ref), WheelParams()), y)[1].status)
    assert int(f(jnp.array([0.6, -1.5, 0.0]), jnp.asarray(0.6))) == Status.WALKING


def test_segment_rollout_over_equal_segments_is_rollout_and_rotates_at_a_slope_change():
    """Identical segments: the plain rollout, to round-off. A slope change Δγ at heel-strike:
    the post-impact phase runs on the new slope from θ⁺ = α + Δγ (world angle continuous),
    and the step equals hybrid_step with next_system."""
    p = WheelParams()
    sys = reduced_system(jnp.asarray(PHI), p)
    x0 = jnp.array([0.0, -1.07])
    segments = lambda slopes: eqx.filter_vmap(lambda g: eqx.tree_at(lambda s: s.params.slope, sys, g))(slopes)
    plain = rollout(sys, x0, 3)
    seg = segment_rollout(segments(jnp.zeros(4)), x0)
    np.testing.assert_allclose(np.asarray(seg.steps.x_end), np.asarray(plain.steps.x_end), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.asarray(seg.steps.t_end), np.asarray(plain.steps.t_end), rtol=1e-13)
    d = 0.02
    r = segment_rollout(segments(jnp.array([0.0, d])), x0)
    assert int(r.status) == Status.WALKING
    assert float(r.steps.x_post[0, 0]) == pytest.approx(p.alpha + d, abs=1e-15)
    one = hybrid_step(sys, x0, next_system=eqx.tree_at(lambda s: s.params.slope, sys, jnp.asarray(d)))
    np.testing.assert_allclose(np.asarray(r.steps.x_end[0]), np.asarray(one.x_end), atol=1e-15)
    assert float(r.steps.x_end[0, 1]) != pytest.approx(float(plain.steps.x_end[0, 1]), abs=1e-6)  # the slope matters
