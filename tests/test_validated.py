"""The validated DT region of attraction (analysis.validated) against the truth.

The truth is the float64 JAX closed form (poincare.exact), iterated by the ClosedFormEngine the
empirical ROA uses: an algorithm independent of the ball-arithmetic restatement. The DT law is a
DLQR gain on the closed-form linearisation (a stand-in for design_dt, whose fit and integrated
derivatives take ~25 s and play no part in the proof: it reads K, φ0, θ̇* and the wheel).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flint import arb

from rimless_jax.analysis import validated as V
from rimless_jax.analysis.dt_certificate import dt_exact_map
from rimless_jax.analysis.empirical import ClosedFormEngine, empirical_roa, evaluate
from rimless_jax.control import DTTorso
from rimless_jax.control.dt import closed_form_linearisation, dlqr_scalar
from rimless_jax.control.torso_range import clip_phi
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.model.params import WheelParams
from rimless_jax.poincare.exact import exact_step_from_state
from rimless_jax.status import Status


class _Law(eqx.Module):
    """What DTTorso and the certificate read of a DTDesign."""

    params: WheelParams
    K: jax.Array
    phi0: jax.Array
    theta_dot_star: jax.Array


def _law(K=None, phi0=paper.PHI0, params=WheelParams()):
    thd, A, B = closed_form_linearisation(params, phi0)
    K = dlqr_scalar(A, B, 1.0, 1.0)[0] if K is None else K
    return _Law(params, jnp.asarray(K), jnp.asarray(phi0), jnp.asarray(thd))


@pytest.fixture(scope="module")
def law():
    return _law()


@pytest.fixture(scope="module")
def cert(law):
    return V.certify_dt(law)


def _engine(law, n_steps=200, tol=0.05):
    return ClosedFormEngine(law.params, DTTorso(law), law.theta_dot_star, jnp.asarray(tol), n_steps)


@pytest.fixture(scope="module")
def truth(law):
    """The exact ROA's upper end: bisection (48 halvings) on 200-step closed-form runs."""
    ts = float(law.theta_dot_star)
    return empirical_roa(_engine(law), np.zeros(1), lambda th: ts + 0 * th, np.linspace(-3, 3, 41), n_bisect=48)


def _first_step(law, y):
    """The engine's first step from (0, θ̇* + y): (θ̇1 − θ̇*, status), float64 JAX."""
    thd = law.theta_dot_star + y
    phi = clip_phi(law.phi0 + law.K * y, law.params)
    nxt, st = exact_step_from_state(jnp.zeros_like(thd), thd, phi, law.params)
    return nxt - law.theta_dot_star, st


def test_ball_map_is_the_closed_form(law):
    """Point balls: midpoints equal the JAX closed form to 1e-13 (forward and rolling-back starts,
    clipped and unclipped φ); a proven-walking step walks in JAX, and a JAX failure is never proven.
    Boxes: the enclosure holds the JAX map at every sampled point of the box. P': the ball holds
    JAX's autodiff derivative."""
    w = V.ArbWheel.from_design(law)
    ys = np.linspace(-3.0, 1.7, 189)
    nxt, st = jax.vmap(lambda y: _first_step(law, y))(jnp.asarray(ys))
    steps = [V.arb_step(float(y), w) for y in ys]
    mids = np.array([float(s.y_next.mid()) for s in steps])
    walk = np.asarray(st) == Status.WALKING
    assert walk.any() and (~walk).any() and (ys > -float(law.theta_dot_star)).any()
    np.testing.assert_allclose(mids[walk], np.asarray(nxt)[walk], rtol=0, atol=1e-13)
    proven = np.array([s.walks for s in steps])
    assert not (proven & ~walk).any() and proven[walk].mean() > 0.97  # the rest are on the boundary
    f = jax.jit(jax.vmap(lambda y: dt_exact_map(law, y)))
    for c, h in ((-2.0, 1e-2), (-1.0997, 1e-3), (0.3, 1e-4), (1.3, 1e-4)):  # -1.0997: the clip's kink
        box = V.arb_step(V._box(c - h, c + h), w).y_next
        inside = np.asarray(f(jnp.linspace(c - h, c + h, 101)))
        assert all(box.contains(arb(float(v))) for v in inside)
        assert float(box.rad()) < 1e3 * h  # and it is a useful enclosure
    g = jax.jit(jax.grad(lambda y: dt_exact_map(law, y)))
    for y in (-0.4, 0.0, 0.25, 0.9):
        d = V.arb_derivative(float(y), w)
        assert abs(float(d.mid()) - float(g(y))) < 1e-12


def test_certificate_lies_inside_the_exact_roa_and_reaches_its_upper_end(law, cert, truth):
    """Every start of a dense grid over the certified set (the unbounded tail sampled to y = −40)
    walks 200 steps and converges to 1e-9 on the exact closed-loop iteration; the upper end is
    within 1e-6 (relative) of the exact one and below its first failing start. The one excluded
    point, θ̇0 = 0, is a STALL of the closed form while both float neighbours walk."""
    lo, hi = cert.interval
    assert cert.proven and lo == -np.inf and cert.core[0] < 0 < cert.core[1] and cert.core_lipschitz < 1
    exact_hi, fail_hi = truth.interval[0, 1], truth.outer[0, 1]
    assert not truth.open_ends[0, 1] and hi < fail_hi
    assert hi / exact_hi > 1 - 1e-6
    rest = -float(law.theta_dot_star)
    assert cert.excluded == [rest]
    ys = np.concatenate([np.linspace(-40.0, -3.0, 100), np.linspace(-3.0, hi, 897)])
    ys = np.concatenate([ys[ys != rest], [np.nextafter(rest, -9), rest, np.nextafter(rest, 9)]])
    ts = float(law.theta_dot_star)
    out = evaluate(_engine(law, tol=1e-9), np.stack([np.zeros_like(ys), ts + ys], 1))
    assert out.recovered[:-2].all() and out.recovered[-1], ys[~out.recovered][:5]
    assert not out.recovered[-2] and int(out.status[-2]) == Status.STALL


def test_a_too_large_interval_is_refused(law, truth):
    """prove_interval refuses (proven False, the reason named) an interval past the exact end and
    proves one inside it; an unstable gain (the paper's K on the true map) gets no core at all."""
    exact_hi = truth.interval[0, 1]
    bad = V.prove_interval(law, -1.0, exact_hi + 1e-3)
    assert not bad.proven and "upper side" in bad.failure and np.isnan(bad.interval).all()
    assert not bad.contains(0.0)
    good = V.prove_interval(law, -1.0, 0.99 * exact_hi)
    assert good.proven and good.interval == (-1.0, 0.99 * exact_hi) and good.contains(0.5)
    tail = V.prove_interval(law, None, 1.0)
    assert tail.proven and tail.interval[0] == -np.inf and not tail.excluded  # the rest state is above 1.0
    unstable = _law(K=paper.DT_GAIN_K)
    thd, A, B = closed_form_linearisation(unstable.params, float(unstable.phi0))
    assert abs(A + B * paper.DT_GAIN_K) > 1  # the reason: the true closed-loop multiplier
    none = V.certify_dt(unstable)
    assert not none.proven and "core" in none.failure


def test_core_bounds_hold_on_the_float_map(law, cert):
    """λ bounds the central-difference slope of the JAX map over the core, and |y_f| bounds the JAX
    map's own fixed-point offset."""
    f = jax.jit(jax.vmap(lambda y: dt_exact_map(law, y)))
    r = cert.core[1]
    ys = np.linspace(-r, r, 2001)
    slope = np.diff(np.asarray(f(jnp.asarray(ys)))) / np.diff(ys)
    assert np.abs(slope).max() <= cert.core_lipschitz
    y = 0.0
    for _ in range(50):
        y = float(f(jnp.asarray([y]))[0])
    assert abs(y) <= cert.fixed_point_bound + 1e-15  # float64 round-off of the iteration itself


def test_bad_input_is_an_error(law):
    with pytest.raises(RimlessError, match="lower"):
        V.certify_dt(law, lower=0.5)
    with pytest.raises(RimlessError, match="width"):
        V.certify_dt(law, width=-1.0)
    with pytest.raises(RimlessError, match="min_width"):
        V.certify_dt(law, width=1e-3, min_width=1e-2)
    with pytest.raises(RimlessError, match="core_boxes"):
        V.certify_dt(law, core_boxes=0)
    with pytest.raises(RimlessError, match="upper"):
        V.prove_interval(law, -1.0, None)
    with pytest.raises(RimlessError, match="upper"):
        V.prove_interval(law, -1.0, -0.5)
    batched = _Law(WheelParams(slope=np.array([0.0, 0.01])), law.K, law.phi0, law.theta_dot_star)
    with pytest.raises(RimlessError, match="slope"):
        V.certify_dt(batched)
