"""The θ-parameterised swing engine (default) against independent truths.

Truths: the closed-form reduced map and walking boundary (``poincare.exact``), the time-domain
event engine (diffrax, the reference), central finite differences, and reverse-mode autodiff.
"""

import math
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.control import CTTorso, DTTorso, design_ct, design_dt
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams
from rimless_jax.model.dynamics import reduced_first_integral_potential as W
from rimless_jax.model.dynamics import reduced_dynamics, reduced_mass
from rimless_jax.model.impact import xi_reduced
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_gait, poincare_map
from rimless_jax.poincare.exact import max_potential
from rimless_jax.simulate import (
    ConstantTorso, PDTorsoHold, ReducedSystem, SolverConfig, Status, ZeroTorque, full_system, hybrid_step,
    integrate_swing, post_impact_phase, pre_impact_phase, reduced_system, rollout, section_step,
)
from rimless_jax.control.terrain import with_slope
from rimless_jax.status import first_failure
from rimless_jax.simulate.policies import TorsoAnglePolicy
from rimless_jax.simulate.theta import integrate_swing_theta

PHI0 = math.radians(18.26)
THETA = SolverConfig(engine="theta")
TIME = SolverConfig(engine="time")
THETA_STIFF = SolverConfig(engine="theta", theta_steps=64)  # PD torso hold: kd/I ≈ 400 1/s


@eqx.filter_jit
def _batched(system, ys, config):
    return jax.vmap(lambda y: poincare_map(system, y, config))(ys)


def _map_batch(system, config):
    """One compiled function per (system structure, config): parameters are traced arrays."""
    system = eqx.tree_at(lambda s: s.params, system, system.params)
    return lambda ys: _batched(system, ys, config)


def closed_form_boundary(phi, p):
    """Smallest |θ̇0| that completes a step, from the first integral (independent of any integrator)."""
    a = p.alpha
    m0, mm, mp = (reduced_mass(t, phi, p) for t in (0.0, -a, a))
    w0 = W(0.0, phi, p)
    pre = 2 * (max_potential(-a, 0.0, phi, p) - w0)
    post = 2 * (W(-a, phi, p) - w0) + mm**2 * 2 * (max_potential(0.0, a, phi, p) - W(a, phi, p)) / (mp * xi_reduced(phi, p)) ** 2
    return -math.sqrt(max(float(pre), float(post), 0.0)) / float(m0)


def test_xla_default_code_generation_gives_the_suites_maps(tmp_path):
    """The suite compiles with XLA's classic CPU emitters at optimisation level 0 (tests/conftest.py);
    users run XLA's defaults. A fresh process with the defaults: the reduced θ map equals the closed
    form, and both maps equal this process's to round-off."""
    import subprocess
    import sys
    import textwrap

    ys = np.random.default_rng(8).uniform(-3.0, -0.3, 64)
    y3 = np.stack([PHI0 + np.linspace(-0.03, 0.03, 8), np.linspace(-2.0, -1.0, 8), np.linspace(-0.2, 0.2, 8)], 1)
    code = textwrap.dedent(f"""
        import jax, jax.numpy as jnp, numpy as np, rimless_jax
        from rimless_jax.poincare import poincare_map
        from rimless_jax.simulate import PDTorsoHold, SolverConfig, full_system, reduced_system
        red = jax.vmap(lambda y: poincare_map(reduced_system(jnp.asarray({PHI0!r})), y)[0])
        full = jax.vmap(lambda y: poincare_map(full_system(PDTorsoHold(phi_ref={PHI0!r}, kp=20.0, kd=2.0)), y,
                                               SolverConfig(engine="theta", theta_steps=8))[0])
        np.savez(r"{tmp_path / 'default.npz'}", red=jax.jit(red)(jnp.asarray({ys.tolist()!r})),
                 full=jax.jit(full)(jnp.asarray({y3.tolist()!r})))
    """)
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    subprocess.run([sys.executable, "-c", code], check=True, env=dict(env, JAX_PLATFORMS="cpu"), timeout=900)
    out = np.load(tmp_path / "default.npz")
    exact = jax.vmap(lambda y: exact_poincare_map(y, PHI0, WheelParams()))(jnp.asarray(ys))
    ok = np.asarray(exact.status) == Status.WALKING
    assert ok.sum() > 20
    assert np.max(np.abs(out["red"] - np.asarray(exact.theta_dot_next))[ok]) <= 1e-10
    here = _map_batch(reduced_system(jnp.asarray(PHI0)), THETA)(jnp.asarray(ys))[0]
    np.testing.assert_allclose(out["red"], np.asarray(here), rtol=0, atol=1e-13)
    sysf = full_system(PDTorsoHold(phi_ref=PHI0, kp=20.0, kd=2.0))
    here = _map_batch(sysf, SolverConfig(engine="theta", theta_steps=8))(jnp.asarray(y3))[0]
    np.testing.assert_allclose(out["full"], np.asarray(here), rtol=0, atol=1e-12)


@pytest.mark.parametrize("phi_deg,slope", [(18.26, 0.0), (14.0, 0.0), (25.0, 0.03), (12.0, -0.02)])
def test_reduced_map_equals_closed_form_on_random_states(phi_deg, slope):
    p = WheelParams(slope=slope)
    phi = math.radians(phi_deg)
    ys = jnp.asarray(np.random.default_rng(1).uniform(-3.5, -0.02, 3000))
    y1, step = _map_batch(reduced_system(jnp.asarray(phi), p), THETA)(ys)
    ex = jax.vmap(lambda y: exact_poincare_map(y, phi, p))(ys)
    np.testing.assert_array_equal(np.asarray(step.status), np.asarray(ex.status))
    ok = np.asarray(ex.status) == Status.WALKING
    assert ok.sum() > 100
    assert np.max(np.abs(np.asarray(y1 - ex.theta_dot_next))[ok]) <= 1e-10
    # the step period where the flag says it is accurate (far from stall)
    far = ok & ~np.asarray(step.near_stall)
    assert far.sum() > 100
    rel = np.abs(np.asarray(step.t_end - ex.period)) / np.asarray(ex.period)
    assert np.max(rel[far]) <= 1e-8


@eqx.filter_jit
def _status(system, y):
    return poincare_map(system, y, THETA)[1].status


@pytest.mark.parametrize("phi_deg,slope", [(14.0, 0.0), (10.0, -0.01), (8.0, 0.01)])
def test_walking_boundary_from_status_matches_closed_form(phi_deg, slope):
    """Bisection on the θ engine's status gives the closed-form boundary to 1e-8 rad/s."""
    p = WheelParams(slope=slope)
    phi = math.radians(phi_deg)
    b = closed_form_boundary(phi, p)
    assert b < -1e-3  # a real boundary inside the walking direction
    sysr = reduced_system(jnp.asarray(phi), p)
    status = lambda y: _status(sysr, jnp.asarray(y))
    lo, hi = b - 0.1, b + 0.05  # walks at lo, stalls at hi
    assert int(status(lo)) == Status.WALKING and int(status(hi)) == Status.STALL
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if int(status(mid)) == Status.WALKING else (lo, mid)
    assert abs(0.5 * (lo + hi) - b) <= 1e-8
    for d in (1e-7, 1e-8):  # both sides right, just outside the 1e-8 band
        assert int(status(b - 2 * d)) == Status.WALKING and int(status(b + 2 * d)) == Status.STALL


def _engines_agree(system, ys, tol, theta=THETA):
    a = _map_batch(system, theta)(ys)
    b = _map_batch(system, TIME)(ys)
    np.testing.assert_array_equal(np.asarray(a[1].status), np.asarray(b[1].status))
    ok = np.asarray(b[1].status) == Status.WALKING
    assert ok.sum() >= 0.5 * len(ok)
    far = ok & ~np.asarray(a[1].near_stall)
    assert far.sum() >= 0.4 * len(ok)
    # reduced model: the map is exact near stall too; full model: φ, φ̇ only away from it (flagged)
    mapped = ok if system.theta_dot_index == 1 else far
    assert np.max(np.abs(np.asarray(a[0] - b[0]))[mapped]) <= tol
    assert np.max(np.abs(np.asarray(a[1].t_end - b[1].t_end))[far]) <= tol


def test_full_model_engines_agree_pd_and_free_torso():
    rng = np.random.default_rng(2)
    n = 64
    ys = jnp.asarray(np.stack([PHI0 + rng.uniform(-0.05, 0.05, n), rng.uniform(-2.5, -0.9, n),
                               rng.uniform(-0.5, 0.5, n)], 1))
    _engines_agree(full_system(PDTorsoHold(phi_ref=PHI0)), ys, 5e-9, THETA_STIFF)  # stiff: 64 steps give ~2e-9
    ys0 = ys.at[:, 2].set(0.0)
    _engines_agree(full_system(ZeroTorque()), ys0, 1e-9)


@pytest.fixture(scope="module")
def designs():
    p = WheelParams()
    thd = float(exact_limit_cycle(PHI0, p).theta_dot)
    dt = design_dt(p, PHI0, theta_dot_range=(thd - 0.05, thd + 0.05), phi_range=(PHI0 - 0.02, PHI0 + 0.02),
                   n_samples=400, n_check=0)
    return p, dt, design_ct(p, PHI0)


def test_engines_agree_with_controller_policies(designs):
    """Reduced model under the DT and CT laws, full model under PFL tracking both references."""
    p, dt, ct = designs
    rng = np.random.default_rng(3)
    yr = jnp.asarray(rng.uniform(-1.4, -0.8, 24))
    _engines_agree(ReducedSystem(p, DTTorso(dt)), yr, 1e-9)
    # CT over y = θ̇ − θ̇* ∈ [−3, 0.6]: the unclipped law crosses the φ clip mid-swing for most of
    # these starts, a kink the θ engine steps to (4e-4 off before it did: benchmarks/
    # check_ct_kink_accuracy.py), within the tolerance of the clip-free starts above
    ct_sys = ReducedSystem(p, CTTorso(ct))
    yc = jnp.asarray(float(ct.theta_dot0) + rng.uniform(-3.0, 0.6, 24))
    clipped = jax.vmap(lambda y: ct_sys.switching(jnp.stack([0.0 * y, y]), None) < 0)(yc)
    assert int(np.sum(np.asarray(clipped))) >= 6  # the sample starts clipped often enough to matter
    _engines_agree(ct_sys, yc, 1e-9)
    # the sample does cross the clip mid-swing: without the kinks located the same engine is far off
    unlocated = _map_batch(ct_sys, SolverConfig(engine="theta", theta_kinks=0))(yc)[0]
    assert np.max(np.abs(np.asarray(unlocated - _map_batch(ct_sys, THETA)(yc)[0]))) > 1e-6
    # through the kink the forward-mode derivative is the map's (central differences; 0.3 % off
    # while a Dopri8 stage on the kink itself took the other branch's Jacobian)
    f = lambda y: poincare_map(ct_sys, y, THETA)[0]
    y0, hh = jnp.asarray(float(ct.theta_dot0) - 1.2), 1e-5
    ends = _map_batch(ct_sys, THETA)(jnp.concatenate([jnp.stack([y0 + hh, y0 - hh]), yc[2:]]))[0]  # compiled above
    fd = (ends[0] - ends[1]) / (2 * hh)
    assert float(jax.jit(jax.jacfwd(f))(y0)) == pytest.approx(float(fd), rel=1e-6)
    yf = jnp.asarray(np.stack([PHI0 + rng.uniform(-0.05, 0.05, 24), float(ct.theta_dot0) + rng.uniform(-2.5, 0.5, 24),
                               rng.uniform(-0.3, 0.3, 24)], 1))
    # full model: PFL tracking the CT reference, whose rate jumps where it reaches the clip (the
    # θ engine was 1e-2 off there before it located the kinks); the DT reference is a constant
    # φ_ref per step, which the PD test covers; one time-engine compile keeps the suite short
    sys_pfl = full_system(PFLTorque(CTTorso(ct), p), p)
    _engines_agree(sys_pfl, yf, 1e-8)
    # a start whose phase reaches the clip, where PFL's field jumps (the reference's rate): the
    # Jacobian needs the kink's saltation term (50 % off without it), central differences are the truth
    g = lambda y: poincare_map(sys_pfl, y, THETA)[0]
    y3 = jnp.asarray([PHI0 - 0.0230, float(ct.theta_dot0) - 0.484, -0.127])
    rows = jnp.concatenate([y3 + 1e-5 * jnp.eye(3), y3 - 1e-5 * jnp.eye(3), yf[6:]])  # the batch compiled above
    ends = np.asarray(_map_batch(sys_pfl, THETA)(rows)[0])
    fd = ((ends[:3] - ends[3:6]) / 2e-5).T
    np.testing.assert_allclose(np.asarray(jax.jit(jax.jacfwd(g))(y3)), fd, rtol=0, atol=1e-6 * np.abs(fd).max())


@eqx.filter_jit
def _step_and_halves(system, xs, config, next_system):
    def one(x):
        r = hybrid_step(system, x, config, next_system)
        a = pre_impact_phase(system, x, config)
        x_post, b = post_impact_phase(system, x, a.x_end, a.status, config, next_system)
        return r, a, x_post, b
    return jax.vmap(one)(xs)


@pytest.mark.parametrize("case", ["ct, theta engine, onto another slope", "constant phi, time engine"])
def test_step_halves_are_the_hybrid_step(designs, case):
    """``pre_impact_phase`` then ``post_impact_phase`` (the metastability chain's halves) are
    ``hybrid_step``: pre- and post-impact states, end state, times and status, for starts that walk,
    stall after heel-strike, fail before it (rolling back first) and a NaN start; the CT law with its clip's kinks on the θ
    engine onto the next slope's system, and a constant φ on the time engine."""
    p, _, ct = designs
    if case.startswith("ct"):
        system, config = with_slope(ReducedSystem(p, CTTorso(ct)), -0.1), THETA  # uphill
        next_system = with_slope(system, -0.12)  # steeper still: starts slower than ~2 rad/s stall after the kink
        thd = np.linspace(-3.0, -0.02, 10)
    else:  # φ = 10°: starts slower than 0.693 rad/s stall after heel-strike (closed_form_boundary)
        system, config, next_system = reduced_system(math.radians(10.0), p), TIME, None
        thd = np.linspace(-2.5, -0.3, 10)
    xs = jnp.asarray(np.stack([np.zeros(12), np.concatenate([thd, [0.3, np.nan]])], 1))
    r, a, x_post, b = _step_and_halves(system, xs, config, next_system)
    first, status = np.asarray(a.status), np.asarray(first_failure(a.status, b.status))
    np.testing.assert_array_equal(status, np.asarray(r.status))
    assert status[-1] == Status.NONFINITE and first[-2] != Status.WALKING  # both fail before impact
    assert np.sum(status == Status.WALKING) >= 3 and np.sum((first == Status.WALKING) & (status != Status.WALKING)) >= 1
    walk = status == Status.WALKING
    # separately compiled programs: round-off, which can flip an adaptive step-size decision (time engine)
    tol = 1e-12 if config is THETA else 1e-10
    for half, whole in ((a.x_end, r.x_pre), (x_post, r.x_post), (b.x_end, r.x_end), (a.duration, r.t_impact),
                        (a.duration + b.duration, r.t_end)):
        np.testing.assert_allclose(np.asarray(half)[walk], np.asarray(whole)[walk], rtol=0, atol=tol)


def _batch_shaped_trig_in_loops_of_length(fn, ys, length):
    """sin/cos equations with a batch-sized result inside the bodies of the ``lax.scan``s of
    ``length`` iterations (the θ engine's grid: its steps per phase) in fn's vmapped jaxpr."""
    def subjaxprs(eqn):
        for v in eqn.params.values():
            for w in (v if isinstance(v, (tuple, list)) else (v,)):
                inner = getattr(w, "jaxpr", w)
                if hasattr(inner, "eqns"):
                    yield inner

    def count(jaxpr, inside):
        n = 0
        for eqn in jaxpr.eqns:
            shape = getattr(eqn.outvars[0].aval, "shape", ()) if eqn.outvars else ()
            n += inside and eqn.primitive.name in ("sin", "cos") and len(ys) in shape
            here = inside or (eqn.primitive.name == "scan" and eqn.params.get("length") == length)
            n += sum(count(sub, here) for sub in subjaxprs(eqn))
        return n

    return count(jax.make_jaxpr(jax.vmap(fn))(ys).jaxpr, False)


# (the CT law's kinked loop, where theta0 only keeps the grid's start: its poincare_map is checked
# against the time engine in test_engines_agree_with_controller_policies)
@pytest.mark.parametrize("case", ["constant phi onto another slope", "dt onto another slope", "full pd"])
def test_section_step_is_the_hybrid_step_from_the_section(designs, case):
    """``section_step`` (what ``poincare_map`` runs: the θ grid and its sin/cos shared by the batch)
    is ``hybrid_step`` from ``from_section(y)`` (per-lane grid): statuses and every field to
    round-off, for starts that walk, stall, roll back and a NaN and a 1e300 start, on the next
    slope's system too (post-impact angle +α plus the change of slope); for a constant φ also the end
    state's forward-mode derivative, and the grid loop evaluates no batch-shaped sin/cos (the grid's
    are shared); and the reduced field from the grid's sin/cos (difference formulas) is eq. (2)'s own."""
    p, dt, _ = designs
    next_system = None
    if case == "full pd":
        system = full_system(PDTorsoHold(phi_ref=PHI0), p)
        ys = np.stack([np.full(8, PHI0), np.linspace(-1.6, -0.05, 8), np.zeros(8)], 1)
        ys = np.concatenate([ys, [[PHI0, 0.4, 0.0], [np.nan, -1.0, 0.0], [PHI0, -1e300, 0.0]]])
        config = THETA_STIFF
    else:
        # φ = 10°: starts slower than 0.693 rad/s stall after heel-strike (closed_form_boundary)
        system = reduced_system(math.radians(10.0), p) if case.startswith("constant") else ReducedSystem(p, DTTorso(dt))
        next_system = with_slope(system, -0.02)
        ys = np.concatenate([np.linspace(-3.0, -0.05, 9), [0.4, np.nan, -1e300]])
        config = THETA
    ys = jnp.asarray(ys)
    by_section = lambda y: section_step(system, y, config, next_system)
    by_state = lambda y: hybrid_step(system, system.from_section(y), config, next_system)
    a, b = jax.vmap(by_section)(ys), jax.vmap(by_state)(ys)
    np.testing.assert_array_equal(np.asarray(a.status), np.asarray(b.status))
    status = np.asarray(a.status)
    assert {Status.WALKING, Status.NONFINITE} <= set(status.tolist()) and len(set(status.tolist())) >= 3
    walk = status == Status.WALKING
    for u, v in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        assert np.all(np.isfinite(np.asarray(u, float)))
        np.testing.assert_allclose(np.asarray(u, float)[walk], np.asarray(v, float)[walk], rtol=1e-13, atol=1e-13)
    # a failed step's first phase is the same too where it ran (not outside the θ-domain, whose
    # record is a benign substitute, nor the second phase after a failed first: no meaning)
    thd = np.asarray(ys)[:, 1] if ys.ndim == 2 else np.asarray(ys)
    ran = np.all(np.isfinite(np.asarray(ys).reshape(len(ys), -1)), 1) & (thd < 0) & (np.abs(thd) < 1e100)
    assert np.sum(ran & ~walk) >= (1 if case.startswith("constant") else 0)  # (the controllers catch slow starts)
    np.testing.assert_allclose(np.asarray(a.x_pre)[ran], np.asarray(b.x_pre)[ran], rtol=1e-13, atol=1e-13)
    if case.startswith("constant"):  # (one case: each derivative is two more programs to compile)
        jac = lambda step: jax.vmap(jax.jacfwd(lambda y: step(y).x_end))(ys[walk])
        np.testing.assert_allclose(np.asarray(jac(by_section)), np.asarray(jac(by_state)), rtol=1e-11, atol=1e-12)
        # the grid loop's sin/cos: once for the batch, not per lane
        n = config.steps_for(system)
        assert _batch_shaped_trig_in_loops_of_length(by_section, ys, n) == 0
        assert _batch_shaped_trig_in_loops_of_length(by_state, ys, n) >= 2 * 12
    th = jnp.linspace(-1.0, 1.0, 7)
    x = jnp.stack([th, jnp.linspace(-2.0, 0.5, 7)], 1)
    with_trig = jax.vmap(lambda xi: reduced_dynamics(xi, 0.4, p, (jnp.sin(xi[0]), jnp.cos(xi[0]))))(x)
    np.testing.assert_allclose(with_trig, jax.vmap(lambda xi: reduced_dynamics(xi, 0.4, p))(x), rtol=1e-14, atol=1e-15)


def test_next_system_must_differ_in_array_leaves_only():
    """A next system whose slope is a Python float (``tree_at`` runs no converter) was run on the
    first system's slope after heel-strike: now an error that says so; ``with_slope`` makes arrays."""
    system = reduced_system(PHI0, WheelParams())
    floated = eqx.tree_at(lambda s: s.params.slope, system, 0.05)
    with pytest.raises(RimlessError, match="array leaves only"):
        hybrid_step(system, jnp.array([0.0, -1.0]), THETA, floated)
    assert eqx.is_array(with_slope(system, 0.05).params.slope)


def test_time_engine_jacobian_through_the_pfl_jump_is_the_maps(designs):
    """The reference engine's Jacobian where PFL's field jumps (the CT reference's rate at its
    clip), in forward mode (``autodiff="forward"``: Newton's and the IFT's mode on this engine;
    reverse mode through a jump: the next test): the time engine ends a solve at the kink and
    restarts on the other branch, so diffrax's event tangents carry the jump (one adaptive solve
    across it was 48–69 % off)."""
    p, _, ct = designs
    sys_pfl = full_system(PFLTorque(CTTorso(ct), p), p)
    y3 = jnp.asarray([PHI0 - 0.0230, float(ct.theta_dot0) - 0.484, -0.127])
    assert float(sys_pfl.switching(sys_pfl.from_section(y3), None)) > 0  # starts unclipped
    h = 1e-5
    # central differences on the batched time engine of the engines-agree test (24 rows: one compile)
    rows = jnp.concatenate([y3 + h * jnp.eye(3), y3 - h * jnp.eye(3), jnp.tile(y3, (18, 1))])
    ends, st = _map_batch(sys_pfl, TIME)(rows)
    assert np.all(np.asarray(st.status) == Status.WALKING)
    # the post-impact phase starts on the clip and leaves it: a kink inside the phase
    assert float(sys_pfl.switching(st.x_post[6], None)) < 0 < float(sys_pfl.switching(st.x_end[6], None))
    fd = np.asarray((ends[:3] - ends[3:6]) / (2 * h)).T
    jac = np.asarray(jax.jit(jax.jacfwd(lambda y: poincare_map(sys_pfl, y, TIME.forward_mode())[0]))(y3))
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-5 * np.abs(fd).max())


class _JumpTorso(TorsoAnglePolicy):
    """φ jumps by 0.08 rad where θ crosses ``th1`` or ``th2`` (a discontinuous reduced field: the
    switching function is (θ − th1)(θ − th2); branch +1 is φ0 where it is > 0, −1 is φ0 + 0.08)."""

    th1: jax.Array
    th2: jax.Array = eqx.field(default_factory=lambda: jnp.asarray(10.0))
    side: jax.Array = eqx.field(default_factory=lambda: jnp.zeros(()))

    def switching(self, x, ctx):
        return (x[0] - self.th1) * (x[0] - self.th2)

    def sided(self, side):
        return eqx.tree_at(lambda q: q.side, self, jnp.asarray(side, jnp.float64))

    def __call__(self, x, ctx):
        above = jnp.where(self.side != 0, self.side > 0, self.switching(x, ctx) > 0)
        return jnp.where(above, jnp.asarray(PHI0), jnp.asarray(PHI0 + 0.08))


@eqx.filter_jit
def _time_phase(system, x):
    return integrate_swing(system, x, jnp.zeros(()), False, TIME)


@eqx.filter_jit
def _time_phase_jacrev(system, x):
    return jax.jacrev(lambda v: integrate_swing(system, v, jnp.zeros(()), False, TIME).x_end)(x)


@eqx.filter_jit
def _time_phase_jacfwd(system, x):
    return jax.jacfwd(lambda v: integrate_swing(system, v, jnp.zeros(()), False, TIME.forward_mode()).x_end)(x)


def test_time_engine_through_a_jump_at_the_start_and_past_the_goal():
    """A jump of the field (φ by 0.08 rad at θ = th1) on the time engine: mid-phase its map and
    reverse-mode Jacobian are the θ engine's (forward mode, kink located); a start exactly on the
    switching surface takes the side its flow enters, so its Jacobian has the jump's saltation term
    (central differences), in reverse and in forward mode (``autodiff="forward"``); a phase that
    starts on its goal is not ended as WALKING by a kink past it (a review found both edge cases
    wrong)."""
    p = WheelParams()

    def phase(th1, th2=10.0):
        # the jump's angles are traced arrays: every phase below is one compiled program (and one
        # reverse-mode Jacobian program), whatever th1, th2
        sysm = ReducedSystem(p, _JumpTorso(jnp.asarray(th1), jnp.asarray(th2)))
        return (lambda x: _time_phase(sysm, x), lambda x: _time_phase_jacrev(sysm, x),
                lambda x: _time_phase_jacfwd(sysm, x))

    x0 = jnp.asarray([0.0, -1.3])
    h = 1e-6
    f, f_jac, f_fwd = phase(-0.15)  # a kink mid-phase: the engines agree on the map and its Jacobian
    jump = ReducedSystem(p, _JumpTorso(jnp.asarray(-0.15)))
    th = jax.jit(lambda x: integrate_swing_theta(jump, x, jnp.zeros(()), -p.alpha, SolverConfig(theta_steps=16)))
    np.testing.assert_allclose(np.asarray(f(x0).x_end), np.asarray(th(x0).x_end), rtol=0, atol=1e-9)
    j_time = np.asarray(f_jac(x0))
    j_theta = np.asarray(jax.jit(jax.jacfwd(lambda x: th(x).x_end))(x0))
    np.testing.assert_allclose(j_time, j_theta, rtol=0, atol=1e-7)
    np.testing.assert_allclose(np.asarray(f_fwd(x0)), j_theta, rtol=0, atol=1e-7)
    on, on_jac, on_fwd = phase(0.0, -0.15)  # a start on the surface (the flow enters branch −1), a jump later
    j_on = np.asarray(on_jac(x0))[:, 1]
    fd = (np.asarray(on(x0 + h * jnp.eye(2)[1]).x_end) - np.asarray(on(x0 - h * jnp.eye(2)[1]).x_end)) / (2 * h)
    assert int(on(x0).status) == Status.WALKING
    np.testing.assert_allclose(j_on, fd, rtol=0, atol=1e-6)  # 2.3 % off when it took no side
    np.testing.assert_allclose(np.asarray(on_fwd(x0))[:, 1], fd, rtol=0, atol=1e-6)
    # a start on the goal (θ0 = −α), the kink past it: the goal never comes (as for a smooth policy)
    alpha = float(p.alpha)
    past = phase(-alpha - 0.05)[0](jnp.asarray([-alpha, -1.2]))
    smooth = jax.jit(lambda x: integrate_swing(ReducedSystem(p, ConstantTorso(PHI0)), x, None, False, TIME))
    assert int(past.status) == int(smooth(jnp.asarray([-alpha, -1.2])).status) != Status.WALKING


def test_forward_mode_equals_reverse_mode_and_finite_differences():
    p = WheelParams()
    f = jax.jit(lambda y, l2: poincare_map(reduced_system(jnp.asarray(PHI0), eqx_set(p, l2)), y, THETA)[0])
    y0, l20 = jnp.asarray(-1.2), jnp.asarray(0.05)
    fwd = jax.jit(jax.jacfwd(f, argnums=(0, 1)))(y0, l20)
    rev = jax.jit(jax.jacrev(f, argnums=(0, 1)))(y0, l20)
    h = 1e-6
    fd = ((f(y0 + h, l20) - f(y0 - h, l20)) / (2 * h), (f(y0, l20 + h) - f(y0, l20 - h)) / (2 * h))
    for a, b, c in zip(fwd, rev, fd):
        assert float(a) == pytest.approx(float(b), rel=1e-12)
        assert float(a) == pytest.approx(float(c), rel=1e-7)
    # the closed form's derivative in y is an independent truth
    ex = jax.grad(lambda y: exact_poincare_map(y, PHI0, WheelParams()).theta_dot_next)(y0)
    assert float(fwd[0]) == pytest.approx(float(ex), rel=1e-9)
    # full model, 3×3 Jacobian: forward and reverse mode of the same discrete map agree to
    # round-off at any step count (4 steps: a short compile)
    sysf = full_system(PDTorsoHold(phi_ref=PHI0, kp=20.0, kd=2.0))
    g = lambda y: poincare_map(sysf, y, SolverConfig(engine="theta", theta_steps=4))[0]
    y3 = jnp.asarray([PHI0 + 0.01, -1.1, 0.1])
    np.testing.assert_allclose(jax.jit(jax.jacfwd(g))(y3), jax.jit(jax.jacrev(g))(y3), rtol=1e-10, atol=1e-12)
    auto = SolverConfig(engine="auto")
    assert auto.engine_for(sysf) == "time" and auto.engine_for(reduced_system(0.3)) == "theta"


def eqx_set(p, l2):
    import equinox as eqx

    return eqx.tree_at(lambda q: q.l2, p, l2)


def test_bad_members_are_finite_data_and_do_not_poison_gradients():
    sysr = reduced_system(jnp.asarray(PHI0))
    ys = jnp.asarray([-1.1, jnp.nan, jnp.inf, -jnp.inf, -1e300, 1e300, -1.0, 0.5])
    y1, st = _map_batch(sysr, THETA)(ys)
    for leaf in jax.tree_util.tree_leaves(st):
        assert np.all(np.isfinite(np.asarray(leaf)))
    s = np.asarray(st.status)
    assert s[0] == s[6] == Status.WALKING
    assert list(s[1:4]) == [Status.NONFINITE] * 3 and s[7] == Status.ROLLBACK
    assert s[4] == s[5] == Status.NONFINITE  # |θ̇| ≥ 1e100 is refused as data (E = θ̇² would overflow)

    def masked_mean(l1):
        system = reduced_system(jnp.asarray(PHI0), eqx_set_l1(WheelParams(), l1))
        y, step = jax.vmap(lambda v: poincare_map(system, v, THETA))(ys)
        ok = step.status == Status.WALKING
        return jnp.sum(jnp.where(ok, y, 0.0)) / jnp.sum(ok)

    g = jax.jit(jax.grad(masked_mean))(jnp.asarray(0.26))
    # truth: the mean of the two walking members' closed-form map derivatives in l1
    exact = lambda l1: sum(exact_poincare_map(v, PHI0, eqx_set_l1(WheelParams(), l1)).theta_dot_next
                           for v in (-1.1, -1.0)) / 2
    assert np.isfinite(float(g)) and float(g) == pytest.approx(float(jax.grad(exact)(jnp.asarray(0.26))), rel=1e-9)


def test_bad_members_of_a_kinked_policy_batch_do_not_poison_it(designs):
    """The CT law (switching function, located kinks): NaN/inf/absurd members are finite data, and the
    gradient of a masked batch mean in y is the good members' own derivative, 0 for the bad ones."""
    p, _, ct = designs
    system = ReducedSystem(p, CTTorso(ct))
    s0 = float(ct.theta_dot0)
    ys = jnp.asarray([s0 - 1.2, jnp.nan, jnp.inf, -1e300, s0 - 0.2, 0.5])
    run = jax.jit(jax.vmap(lambda v: poincare_map(system, v, THETA)))
    y1, st = run(ys)
    for leaf in jax.tree_util.tree_leaves((y1, st)):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert list(np.asarray(st.status)) == [Status.WALKING] + [Status.NONFINITE] * 3 + [Status.WALKING, Status.ROLLBACK]

    def masked_sum(v):
        y, step = jax.vmap(lambda u: poincare_map(system, u, THETA))(v)
        return jnp.sum(jnp.where(step.status == Status.WALKING, y, 0.0))

    g = np.asarray(jax.jit(jax.grad(masked_sum))(ys))
    assert np.all(np.isfinite(g)) and np.all(g[[1, 2, 3, 5]] == 0.0)
    h = 1e-6  # the good members' derivatives: central differences of the same batch
    bump = jnp.asarray([h, 0.0, 0.0, 0.0, h, 0.0])
    fd = (np.asarray(run(ys + bump)[0]) - np.asarray(run(ys - bump)[0])) / (2 * h)
    np.testing.assert_allclose(g[[0, 4]], fd[[0, 4]], rtol=1e-6)


def eqx_set_l1(p, l1):
    import equinox as eqx

    return eqx.tree_at(lambda q: q.l1, p, l1)


def test_rollback_start_is_a_status_or_falls_back_to_the_time_engine():
    """The paper's initial state rolls backward first: outside the θ-domain."""
    p = WheelParams()
    sysf = full_system(PDTorsoHold(phi_ref=PHI0), p)
    x0 = jnp.asarray([0.0, PHI0, 0.03, 0.0])  # turns before the apex, then walks
    assert int(jax.jit(lambda x: hybrid_step(sysf, x, THETA_STIFF).status)(x0)) == Status.ROLLBACK
    ref = jax.jit(lambda x: hybrid_step(sysf, x, TIME))(x0)
    assert int(ref.status) == Status.WALKING
    fb_cfg = SolverConfig(engine="theta", theta_steps=64, fallback=True)
    fb = jax.jit(lambda x: hybrid_step(sysf, x, fb_cfg))(x0)
    assert int(fb.status) == int(ref.status)
    np.testing.assert_allclose(np.asarray(fb.x_end), np.asarray(ref.x_end), atol=1e-9)
    # a rollout with fallback walks on in the θ engine after the first step
    r = jax.jit(lambda x: rollout(sysf, x, 4, fb_cfg))(x0)
    r_ref = jax.jit(lambda x: rollout(sysf, x, 4, TIME))(x0)
    np.testing.assert_array_equal(np.asarray(r.steps.status), np.asarray(r_ref.steps.status))
    np.testing.assert_allclose(np.asarray(r.steps.x_end), np.asarray(r_ref.steps.x_end), atol=1e-8)


def test_near_stall_cycle_period_is_polished_by_the_time_engine():
    """Within a degree of the walking boundary the θ engine flags the step; find_limit_cycle then
    takes the period from one time-engine step at the θ engine's fixed point (constant φ is
    ``rate_free``: the map in E = θ̇² is regular at stall), so the period matches the closed form
    there too, and θ̇* and the multiplier stay the θ engine's (closed form to round-off)."""
    from rimless_jax.poincare.exact import walking_boundary

    p = WheelParams()
    phi_min = float(walking_boundary(p)[0])
    for phi, period_tol in ((math.radians(13.84), 1e-9), (phi_min + 1e-4, 1e-8), (math.radians(18.26), 1e-9)):
        cyc = find_gait(phi, p, config=THETA)
        ex = exact_limit_cycle(phi, p)
        assert float(cyc.theta_dot) == pytest.approx(float(ex.theta_dot), abs=1e-12)
        period = float(exact_poincare_map(ex.theta_dot, phi, p).period)
        assert float(cyc.period) == pytest.approx(period, rel=period_tol)
        assert float(cyc.speed) == pytest.approx(float(cyc.step_length) / period, rel=period_tol)
        assert abs(complex(cyc.multipliers[0]) - float(ex.multiplier)) <= 1e-11
        system = reduced_system(jnp.asarray(phi), p)
        near = bool(poincare_map(system, cyc.section_state, THETA)[1].near_stall)
        assert near == (phi < math.radians(15.0)), "the two starts near the boundary must be flagged (NEAR_STALL)"
        if near:  # the step record is the time engine's at y*
            step = poincare_map(system, cyc.section_state, TIME)[1]
            assert float(cyc.period) == pytest.approx(float(step.t_end), rel=1e-13)
            assert float(cyc.energy_lost) == pytest.approx(float(step.energy_lost), rel=1e-13)
            assert float(cyc.residual) <= 1e-9
    # a non-finite fixed point: a status, finite fields, and a residual that says "not a cycle" (not NaN)
    import rimless_jax.poincare.cycles as cycles

    bad = cycles._with_step_of_jit(system, eqx.tree_at(lambda c: c.section_state, cyc, jnp.asarray(jnp.nan)), TIME)
    assert int(bad.status) == Status.NONFINITE
    assert all(bool(jnp.all(jnp.isfinite(v))) for v in (bad.period, bad.speed, bad.energy_lost))
    assert float(bad.residual) == math.inf


class _RateTorso(TorsoAnglePolicy):
    """φ = φ0 + c (θ̇ + 1): a torso angle that depends on θ̇ within the step (not ``rate_free``)."""

    phi: jax.Array
    c: jax.Array

    def __call__(self, x, ctx):
        return self.phi + self.c * (x[1] + 1.0)


def test_near_stall_cycle_of_a_rate_dependent_policy_is_solved_again_by_the_time_engine(monkeypatch):
    """A policy whose φ depends on θ̇ (dE/dθ then holds √E: the θ engine's map itself loses accuracy
    near stall) gets a second Newton on the time engine, not the one-step polish."""
    import rimless_jax.poincare.cycles as cycles
    from rimless_jax.poincare import find_limit_cycle
    from rimless_jax.poincare.exact import walking_boundary

    p = WheelParams()
    phi = float(walking_boundary(p)[0]) + 1e-3
    system = ReducedSystem(p, _RateTorso(jnp.asarray(phi), jnp.asarray(1e-4)))
    engines = []
    real = cycles._solve_limit_cycle_jit

    def spy(system_, y, config, *args):
        engines.append(config.engine)
        cyc = real(system_, y, THETA, *args)  # the time engine's Newton itself is tested elsewhere
        return cyc
    monkeypatch.setattr(cycles, "_solve_limit_cycle_jit", spy)
    monkeypatch.setattr(cycles, "_with_step_of_jit", lambda *a: pytest.fail("one-step polish of a rate-dependent law"))
    cyc = find_limit_cycle(system, exact_limit_cycle(phi, p).theta_dot, config=THETA)
    assert bool(cyc.step.near_stall)
    assert engines == ["theta", "time"]
    from rimless_jax.control.closed_loop import BlendToOptimal

    blend = lambda ref: BlendToOptimal(ref, jnp.asarray(phi), jnp.asarray(0.0), float(p.alpha))
    assert ConstantTorso(phi).rate_free and DTTorso.rate_free and not CTTorso.rate_free
    assert blend(ConstantTorso(phi)).rate_free and not blend(system.policy).rate_free


def test_compilation_cache_location_and_opt_out(tmp_path, monkeypatch):
    from rimless_jax import compilation_cache as cc

    monkeypatch.delenv("RIMLESS_JAX_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cc.default_cache_dir() == tmp_path / "xdg" / "rimless_jax" / "xla"
    monkeypatch.setenv("RIMLESS_JAX_NO_CACHE", "1")
    assert cc.enable_compilation_cache() is None
    monkeypatch.setenv("RIMLESS_JAX_NO_CACHE", "0")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cc.enable_compilation_cache(blocker / "sub") is None  # unwritable: off, logged, no raise


def test_classic_cpu_emitters_are_requested_unless_xla_flags_chose(monkeypatch):
    from rimless_jax import compilation_cache as cc

    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
    assert cc.prefer_fast_cpu_compiles()
    assert os.environ["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=2", cc.CLASSIC_CPU_EMITTERS]
    assert not cc.prefer_fast_cpu_compiles()  # idempotent: the flag is not added twice
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert not cc.prefer_fast_cpu_compiles() and os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    monkeypatch.delenv("XLA_FLAGS")
    assert cc.prefer_fast_cpu_compiles() and os.environ["XLA_FLAGS"] == cc.CLASSIC_CPU_EMITTERS


def test_host_devices_are_requested_unless_xla_flags_chose(monkeypatch):
    from rimless_jax import compilation_cache as cc

    monkeypatch.setenv("XLA_FLAGS", cc.CLASSIC_CPU_EMITTERS)
    assert cc.prefer_host_devices(3)
    assert os.environ["XLA_FLAGS"].split() == [cc.CLASSIC_CPU_EMITTERS, f"{cc.HOST_DEVICES}=3"]
    assert not cc.prefer_host_devices(2)  # a count already named wins
    monkeypatch.delenv("XLA_FLAGS")
    assert not cc.prefer_host_devices(1) and "XLA_FLAGS" not in os.environ  # one device: nothing to split
    assert cc.prefer_host_devices() == (cc.usable_cores() >= 2)
    from rimless_jax.errors import RimlessError

    for bad in (2.5, "2", True, float("nan")):
        with pytest.raises(RimlessError, match="count"):
            cc.prefer_host_devices(bad)


def test_the_cli_splits_the_cpu_only_for_the_full_models_roa(monkeypatch, capsys):
    """``roa --full`` (a 1e5-sample study) asks for one host device per core before it runs; a plain
    ``roa`` (compile-bound: slower sharded) does not. Both stop at their bad size, exit 2."""
    from rimless_jax import compilation_cache as cc
    from rimless_jax.cli import main

    monkeypatch.setenv("XLA_FLAGS", "")
    assert main(["roa", "--full", "--full-samples", "0"]) == 2 and "--full-samples" in capsys.readouterr().err
    assert (f"{cc.HOST_DEVICES}={cc.usable_cores()}" in os.environ["XLA_FLAGS"]) == (cc.usable_cores() >= 2)
    monkeypatch.setenv("XLA_FLAGS", "")
    assert main(["roa", "--sections", "0"]) == 2
    assert cc.HOST_DEVICES not in os.environ["XLA_FLAGS"]


@pytest.mark.parametrize("bad", [dict(engine="bogus"), dict(engine=None), dict(theta_steps=0),
                                 dict(theta_steps=2.5), dict(theta_steps=True), dict(theta_steps=-3),
                                 dict(stage_loop="yes"), dict(stage_loop=1.0), dict(theta_kinks=-1),
                                 dict(theta_kinks=1.5), dict(autodiff="both"), dict(autodiff=None)])
def test_solver_config_rejects_bad_values_by_name(bad):
    from rimless_jax.errors import RimlessError

    name = next(iter(bad))
    with pytest.raises(RimlessError, match=f"SolverConfig.{name}"):
        SolverConfig(**bad)


def test_stage_loop_is_the_unrolled_step():
    """``SolverConfig.stage_loop``: the RK stages in a scan are the same method as unrolled (full
    model, where the loop is the default; map and forward-mode Jacobian)."""
    sysf = full_system(PDTorsoHold(phi_ref=PHI0, kp=20.0, kd=2.0))
    y = jnp.asarray([PHI0 + 0.01, -1.1, 0.1])
    out = {}
    for loop in (False, True):
        cfg = SolverConfig(engine="theta", theta_steps=6, stage_loop=loop)
        g = lambda v, c=cfg: poincare_map(sysf, v, c)[0]
        out[loop] = (jax.jit(g)(y), jax.jit(jax.jacfwd(g))(y))
    for a, b in zip(out[False], out[True]):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-15)
    assert SolverConfig().stage_loop_for(sysf) and not SolverConfig().stage_loop_for(reduced_system(PHI0))
    assert SolverConfig().stage_loop_for(reduced_system(PHI0), kinks=True)  # a CT clip: compile first
    # Newton's map loops over the stages unless told (poincare.cycles.newton_config): the reduced
    # cycle is the unrolled step's and the closed form's
    exact = float(exact_limit_cycle(PHI0, WheelParams()).theta_dot)
    cyc = {loop: find_gait(PHI0, config=SolverConfig(engine="theta", stage_loop=loop)) for loop in (None, False)}
    for c in cyc.values():
        assert abs(float(c.theta_dot) - exact) < 1e-12
    assert abs(float(cyc[None].theta_dot) - float(cyc[False].theta_dot)) <= 1e-14
    np.testing.assert_allclose(np.asarray(cyc[None].multipliers), np.asarray(cyc[False].multipliers), rtol=1e-12)
