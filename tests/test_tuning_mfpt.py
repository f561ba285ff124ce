"""Objective (b) of the controller tuning: the DT gain tuned for the mean first passage time.

Truths: walkers written here (hard torso clip, the closed-form terrain step, the first failing
step counted by hand) on the surrogate's own slopes and on fresh ones (Monte Carlo), central
differences, and the stabilising gain interval from the true linearisation A + B K.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.analysis.controller_tuning import dt_mfpt_problem, gradient_check, surrogate_gradient, tune
from rimless_jax.control.dt import design_dt
from rimless_jax.control.terrain import terrain_ok
from rimless_jax.control.torso_range import PHI_EPS
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare.exact import exact_terrain_step
from rimless_jax.status import Status

SIGMA = math.radians(2.0)  # rough: MFPT ~ 5 steps, so a small chain and few walkers suffice
SMALL = dict(sigma=SIGMA, n_walkers=200, n_steps=60, n_theta_dot=40, max_levels=3)


@pytest.fixture(scope="module")
def design():
    return design_dt(WheelParams(), paper.PHI0, n_check=0)  # the metastability command's design


@pytest.fixture(scope="module")
def problem(design):
    return dt_mfpt_problem(design=design, **SMALL)


@eqx.filter_jit
def _first_passage(slopes, K, s):
    """Steps completed before the first failing step, per walker (hard clip; capped at the
    number of steps): written here, not the library's engine."""
    p, ts = s.params, s.theta_dot_star
    lo, hi = p.slope + PHI_EPS, p.slope + jnp.pi / 2 - PHI_EPS

    def one(g):
        def body(c, pair):
            v, alive, n = c
            phi = jnp.clip(s.phi0 + K * (v - ts), lo, hi)
            here = eqx.tree_at(lambda w: w.slope, p, pair[0])
            v1, st = exact_terrain_step(v, phi, here, pair[1])
            ok = alive & (st == Status.WALKING) & terrain_ok(pair[0], pair[1], p.alpha)
            return (jnp.where(ok, v1, v), ok, n + ok), None

        (_, _, n), _ = jax.lax.scan(body, (ts + 0.0 * g[0], jnp.asarray(True), jnp.asarray(0)),
                                    jnp.stack([g[:-1], g[1:]], 1))
        return n

    return jax.vmap(one)(slopes)


def test_sharp_surrogate_is_the_mean_first_passage_of_its_walkers(problem):
    """τ → 0 and a hard clip: S(K) is the mean of min(T_i, N) over the surrogate's own slopes."""
    sharp = eqx.tree_at(lambda s: (s.tau, s.phi_width), problem.surrogate, (jnp.asarray(1e-9), jnp.asarray(1e-12)))
    for K in (0.0, float(problem.x0[0]), 0.6):
        n = np.asarray(_first_passage(problem.surrogate.slopes, K, problem.surrogate))
        assert 0 < n.mean() < SMALL["n_steps"] and n.min() < n.max()  # falls and survivors both occur
        assert float(sharp(jnp.asarray([K]))) == pytest.approx(float(n.mean()), abs=1e-6)


def test_surrogate_gradient_matches_central_differences(problem):
    for K in (float(problem.x0[0]), 0.0):
        chk = gradient_check(problem, np.array([K]))
        assert abs(float(chk["gradient"][0])) > 0.1 and chk["relative_error"] < 1e-5


def test_tuned_gain_stays_stabilising_and_walks_longer_by_the_chain_and_by_monte_carlo(problem):
    """σ = 2°: the MFPT grows as K falls towards the edge of stability (A + B K → +1), so the tuned
    gain sits on the box |A + B K| ≤ 0.95; chain and Monte Carlo (fresh slopes) agree on both gains."""
    res = tune(problem, iterations=8, learning_rate=0.08)
    d_lo, d_hi = problem.bounds
    K = float(res.parameters_after[0])
    assert d_lo[0] - 1e-12 <= K <= d_hi[0] + 1e-12 and abs(res.multiplier_after) <= 0.95 + 1e-9
    assert res.better and res.measure_after > res.measure_before
    s = problem.surrogate
    rng = np.random.default_rng(7)
    for gain, chain, resolution in ((float(problem.x0[0]), res.measure_before, res.measure_resolution),
                                    (K, res.measure_after, res.measure_resolution)):
        slopes = jnp.asarray(float(s.params.slope) + SIGMA * rng.standard_normal((20000, 201)))
        n = np.asarray(_first_passage(slopes, gain, s))
        assert n.max() < 200  # no walker censored
        se = n.std(ddof=1) / math.sqrt(n.size)
        assert abs(n.mean() - chain) <= 4 * se + resolution, (gain, n.mean(), se, chain)


def test_mfpt_problem_and_cli_refuse_bad_input(capsys):
    from rimless_jax.cli import main

    for kw, name in ((dict(sigma=0.0), "sigma"), (dict(sigma=float("nan")), "sigma"), (dict(n_walkers=0), "n_walkers"),
                     (dict(n_steps=1), "n_steps"), (dict(tau=-1.0), "tau"), (dict(max_multiplier=0.0), "max_multiplier")):
        with pytest.raises(RimlessError, match=name):
            dt_mfpt_problem(WheelParams(), paper.PHI0, **kw)
    for argv, words in ((["tune", "--controller", "ct", "--objective", "mfpt"], "DT gain only"),
                        (["tune", "--controller", "dt", "--sigma-deg", "1"], "--objective mfpt"),
                        (["tune", "--controller", "dt", "--unconstrained"], "--objective mfpt"),
                        (["tune", "--controller", "dt", "--objective", "mfpt", "--sigma-deg", "0"], "sigma-deg")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("rimless-jax tune: error:") and "\n" not in err and words in err, argv


def test_unconstrained_problem_has_no_box(problem, design):
    free = dt_mfpt_problem(design=design, max_multiplier=None, **SMALL)
    assert free.bounds is None and problem.bounds is not None
    v, _ = surrogate_gradient(free, problem.x0)
    assert v == pytest.approx(surrogate_gradient(problem, problem.x0)[0], rel=1e-14)
