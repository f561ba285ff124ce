"""Failures are data: one bad member never poisons a batch, its gradient or its records (issue 15).

Independent truth: the gradient of a status-masked batch mean with one bad member must equal the
gradient of the same sum over the good members only (the bad member contributes an exact zero),
and a walking member far outside the usual range (θ̇0 = −1e6 rad/s) has the same gradient under
the θ engine and the time-domain event engine.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rimless_jax.model import WheelParams
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import PDTorsoHold, SolverConfig, full_system, reduced_system
from rimless_jax.status import Status

PHI = math.radians(18.26)
N = 16
YS = jnp.linspace(-2.0, -1.0, N)
BAD = [math.nan, math.inf, -math.inf, 1e300, -1e300]
ENGINES = {"theta": SolverConfig(engine="theta"), "time": SolverConfig(engine="time")}


def _masked_mean(params, ys, keep, config):
    y1, rec = jax.vmap(lambda v: poincare_map(reduced_system(PHI, params), v, config))(ys)
    ok = (rec.status == Status.WALKING) & keep
    return jnp.sum(jnp.where(ok, y1, 0.0)) / N, rec.status


_GRADS = {name: jax.jit(jax.grad(lambda p, ys, keep, c=cfg: _masked_mean(p, ys, keep, c), has_aux=True))
          for name, cfg in ENGINES.items()}


@pytest.mark.parametrize("engine", list(ENGINES))
@settings(max_examples=8, deadline=None)
@given(bad=st.sampled_from(BAD), where=st.integers(0, N - 1))
def test_one_bad_member_contributes_an_exact_zero_gradient(engine, bad, where):
    grad = _GRADS[engine]
    ys = YS.at[where].set(bad)
    g_bad, status = grad(WheelParams(), ys, jnp.ones(N, bool))
    assert int(status[where]) == Status.NONFINITE
    # the same sum over the good members only (the bad slot holds a good state, masked out)
    g_ref, _ = grad(WheelParams(), YS, jnp.arange(N) != where)
    for name in ("l1", "l2", "m1", "m2", "I1", "I2", "g", "slope"):
        a, b = float(getattr(g_bad, name)), float(getattr(g_ref, name))
        assert math.isfinite(a), name
        assert a == pytest.approx(b, rel=1e-12, abs=1e-15), name


def test_a_very_fast_walking_member_has_the_same_gradient_in_both_engines():
    """θ̇0 = −1e6 rad/s walks; the time engine's initial-step heuristic used to give NaN here."""
    ys = YS.at[3].set(-1e6)
    keep = jnp.ones(N, bool)
    g_theta, s_theta = _GRADS["theta"](WheelParams(), ys, keep)
    g_time, s_time = _GRADS["time"](WheelParams(), ys, keep)
    assert int(s_theta[3]) == int(s_time[3]) == Status.WALKING
    for name in ("l1", "m2", "slope"):
        a, b = float(getattr(g_theta, name)), float(getattr(g_time, name))
        assert math.isfinite(a) and math.isfinite(b)
        assert a == pytest.approx(b, rel=1e-6), name


def _all_finite(tree) -> bool:
    return all(bool(np.all(np.isfinite(np.asarray(leaf)))) for leaf in jax.tree_util.tree_leaves(tree))


@pytest.mark.parametrize("engine", list(ENGINES))
def test_records_of_nonfinite_starts_are_finite_with_status_nonfinite(engine):
    vals = jnp.asarray(BAD)
    y1, rec = jax.jit(jax.vmap(lambda v: poincare_map(reduced_system(PHI), v, ENGINES[engine])))(vals)
    assert _all_finite((y1, rec))
    assert np.all(np.asarray(rec.status) == Status.NONFINITE)


def test_full_model_nonfinite_starts_and_dynamics_are_status_nonfinite():
    """NaN/inf states, and NaN kp, inf kd or NaN φ_ref (non-finite dynamics), are NONFINITE with
    finite records, in the full model's default (time) engine and in the θ engine."""
    good = dict(phi_ref=0.32, kp=200.0, kd=20.0)
    cases = [dict(good, kp=math.nan), dict(good, kd=math.inf), dict(good, phi_ref=math.nan)]
    y0 = jnp.array([0.32, -1.5, 0.0])
    for engine in ("time", "theta"):
        cfg = ENGINES[engine]
        f = jax.jit(lambda gains, v: poincare_map(
            full_system(PDTorsoHold(**{k: jnp.asarray(x) for k, x in gains.items()})), v, cfg))
        y1, rec = f(good, y0)
        assert int(rec.status) == Status.WALKING
        for gains in cases:
            y1, rec = f(gains, y0)
            assert int(rec.status) == Status.NONFINITE, (engine, gains)
            assert _all_finite((y1, rec)), (engine, gains)
        ys = jnp.stack([jnp.full(len(BAD), 0.32), jnp.asarray(BAD), jnp.zeros(len(BAD))], axis=1)
        y1, rec = jax.vmap(lambda v: f(good, v))(ys)
        assert np.all(np.asarray(rec.status) == Status.NONFINITE), engine
        assert _all_finite((y1, rec)), engine
