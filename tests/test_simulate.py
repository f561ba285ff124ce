"""Hybrid simulation: events, status codes, batching, rollouts."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.model import WheelParams
from rimless_jax.model.reference import angular_momenta, kinematic_lagrangian
from rimless_jax.poincare import exact_poincare_map, exact_step_from_state, poincare_map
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
    """Masking failed members by status gives finite gradients for the whole batch; the walking
    member's gradient is the closed-form step's (∂θ̇1/∂θ0 from ``exact_step_from_state``,
    ∂θ̇1/∂θ̇0 = dP/dθ̇ of ``exact_poincare_map``) and does not depend on its batch-mates (the
    same compiled gradient on a batch of its copies)."""
    p = WheelParams()
    sys = reduced_system(jnp.asarray(PHI), p)

    def masked(x):
        step = hybrid_step(sys, x)
        return jnp.where(step.status == Status.WALKING, step.x_end[1], 0.0)

    grad_of_batch = jax.jit(jax.grad(lambda xs: jnp.sum(jax.vmap(masked)(xs))))
    x0 = jnp.array([[0.0, -1.0], [0.25, -0.05], [0.0, 0.3]])
    g = np.asarray(grad_of_batch(x0))
    assert np.all(np.isfinite(g)) and np.all(g[1:] == 0.0)
    alone = np.asarray(grad_of_batch(jnp.tile(x0[:1], (3, 1))))
    np.testing.assert_allclose(alone, np.tile(g[:1], (3, 1)), rtol=0, atol=1e-14)

    @jax.jit
    def exact_grads(x):
        from_state = jax.grad(lambda v: exact_step_from_state(v[0], v[1], PHI, p)[0])(x)
        return from_state, jax.grad(lambda y: exact_poincare_map(y, PHI, p).theta_dot_next)(x[1])

    from_state, dP = exact_grads(x0[0])
    assert abs(float(from_state[1]) - float(dP)) < 1e-12  # the two closed forms agree on the section
    np.testing.assert_allclose(g[0], np.asarray(from_state), rtol=0, atol=1e-7)
    assert float(g[0, 1]) > 0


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


PAPER_STATE = np.array([0.0, math.pi / 2, 0.5, 0.0])
"""The paper's initial state (0, π/2 + γ, 1/2, 0) on level ground."""


def _stiff_hold(ref):
    """The full system with a stiff PD torso hold to ``ref`` (Table 1 parameters)."""
    return full_system(PDTorsoHold(phi_ref=ref, kp=jnp.asarray(400.0), kd=jnp.asarray(40.0)), WheelParams())


@pytest.fixture(scope="module")
def paper_rollouts():
    """6 steps from the paper's state with the torso held at 0.4 rad and at 1.2 rad (systems
    built outside jit; one compile for both)."""
    run = eqx.filter_jit(rollout)
    return run(_stiff_hold(jnp.asarray(0.4)), PAPER_STATE, 6), run(_stiff_hold(jnp.asarray(1.2)), PAPER_STATE, 6)


def test_full_model_rollout_from_paper_initial_state(paper_rollouts):
    """From the paper's initial state the wheel first rolls backwards; with a stiff torso hold
    it turns around and walks; times increase and steps are recorded. Every impact loses
    K⁻ − K⁺ (kinetic energy from the point velocities, ``model.reference``) and conserves the
    two angular momenta of eq. (3): the robot's about the new foot, the torso's about the hip."""
    p = WheelParams()
    weak, r = paper_rollouts
    # torso brought back to 0.4 rad: the wheel keeps rolling backwards onto its rear spoke
    assert int(weak.status) == Status.BACKWARD and int(weak.n_completed) == 0
    np.testing.assert_allclose(float(weak.steps.x_pre[0, 0]), p.alpha, atol=1e-11)
    assert int(r.status) == Status.WALKING and int(r.n_completed) == 6
    t = np.asarray(r.steps.t_end)
    assert np.all(np.diff(t) > 0) and np.all(np.asarray(r.steps.t_impact) < t)
    np.testing.assert_allclose(r.steps.x_pre[:, 0], -p.alpha, atol=1e-11)
    np.testing.assert_allclose(r.steps.x_end[:, 0], 0.0, atol=1e-11)
    assert np.all(np.asarray(r.steps.x_end[:, 2]) < 0)  # walking forwards at every section

    @jax.jit
    @jax.vmap
    def impact_laws(x_pre, x_post):
        K = lambda x: kinematic_lagrangian(x[:2], x[2:], p) - kinematic_lagrangian(x[:2], jnp.zeros(2), p)
        new_foot = jnp.array([2 * p.l1 * jnp.sin(p.alpha), 0.0])  # in the pre-impact frame
        return K(x_pre) - K(x_post), angular_momenta(x_pre, new_foot, p), angular_momenta(x_post, jnp.zeros(2), p)

    lost, h_pre, h_post = impact_laws(r.steps.x_pre, r.steps.x_post)
    np.testing.assert_allclose(r.steps.energy_lost, lost, rtol=1e-10, atol=1e-12)
    assert np.all(np.asarray(lost) > 0)  # a plastic impact
    np.testing.assert_allclose(h_post, h_pre, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r.steps.x_post[:, 0], p.alpha, atol=1e-15)  # the new stance spoke
    np.testing.assert_allclose(r.steps.x_post[:, 1], r.steps.x_pre[:, 1], atol=1e-15)  # φ is continuous


def test_systems_can_be_built_inside_jit(paper_rollouts):
    """Constructing a system under jit (from a traced torso reference) does not branch on
    tracers, and its map is that of the system built outside jit: the first steps of the
    rollouts above (which start on the section), every field to 1e-12."""
    f = jax.jit(lambda y, ref: poincare_map(_stiff_hold(ref), y)[1])
    for ref, run in zip((0.4, 1.2), paper_rollouts):
        step = f(PAPER_STATE[1:], jnp.asarray(ref))
        first = jax.tree_util.tree_map(lambda v: v[0], run.steps)
        assert int(step.status) == int(first.status)
        for name in ("x_pre", "x_post", "x_end", "t_impact", "t_end", "energy_lost"):
            np.testing.assert_allclose(getattr(step, name), getattr(first, name), rtol=0, atol=1e-12, err_msg=name)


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
