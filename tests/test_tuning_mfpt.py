"""Objective (b) of the controller tuning: the DT gain and the CT gain k(θ) tuned for the mean
first passage time.

Truths: walkers written here (hard torso clip, the closed-form terrain step, the first failing
step counted by hand) on the surrogate's own slopes and on fresh ones (Monte Carlo), central
differences, and the stabilising gain interval from the true linearisation A + B K. CT: the
surrogate's terrain step against the time-domain event solver (1e-12), and its hard limit
against walkers stepped by that solver.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.analysis.controller_tuning import (
    ct_mfpt_problem, dt_mfpt_problem, gradient_check, surrogate_gradient, tune,
)
from rimless_jax.control.dt import design_dt
from rimless_jax.control.terrain import terrain_ok
from rimless_jax.control.torso_range import PHI_EPS
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare.exact import exact_terrain_step
from rimless_jax.status import Status
from rimless_jax.analysis.metastability import IntegratedTerrain, terrain_step
from rimless_jax.control.ct import CTTorso
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import ReducedSystem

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
    for argv, words in ((["tune", "--controller", "ct", "--objective", "mfpt", "--unconstrained"], "stability box"),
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


# --- CT ------------------------------------------------------------------------------------------

CT_SIGMA = math.radians(3.0)  # the CT loop walks ~35 steps here
CT_SMALL = dict(sigma=CT_SIGMA, n_walkers=12, n_steps=40, measure_walkers=512, measure_max_steps=2000)
# a value truth: one adaptive solve across the clip's kinks (theta_kinks=0: same values, faster compile)
TIME = SolverConfig(engine="time", rtol=1e-12, atol=1e-12, event_tol=1e-13, theta_kinks=0)


@pytest.fixture(scope="module")
def ct_problem_small():
    return ct_mfpt_problem(WheelParams(), paper.PHI0, **CT_SMALL)


@pytest.fixture(scope="module")
def time_step(ct_problem_small):
    """The CT loop's terrain step by the time-domain event solver (independent of the surrogate's
    E-in-θ integration), batched."""
    d = ct_problem_small.surrogate.design
    eng = IntegratedTerrain(ReducedSystem(d.params, CTTorso(d)), TIME)
    return eqx.filter_jit(jax.vmap(lambda v, g0, g1: terrain_step(eng, jnp.stack([0.0 * v, v]), g0, g1, d.params.alpha)))


def test_ct_surrogate_step_is_the_time_domain_terrain_step(ct_problem_small, time_step):
    """Random starts and slope pairs (σ = 3°): the next section's θ̇ agrees with the event solver
    where both walk, and the margins' signs are its walk/fail status away from the boundary."""
    s = ct_problem_small.surrogate
    pol = CTTorso(s.design)
    rng = np.random.default_rng(3)
    v = -rng.uniform(0.4, 1.8, 300)
    g0, g1 = CT_SIGMA * rng.standard_normal((2, 300))
    v1, reach, complete = eqx.filter_jit(jax.vmap(lambda a, b, c: s.step(pol, a, b, c)))(v, g0, g1)
    x_ref, st = time_step(v, g0, g1)
    walks, ref_walks = (np.asarray(reach) > 0) & (np.asarray(complete) > 0), np.asarray(st) == Status.WALKING
    clear = np.minimum(np.abs(reach), np.abs(complete)) > 1e-3
    assert 0.05 < ref_walks.mean() < 0.995  # both outcomes occur
    assert np.array_equal(walks[clear], ref_walks[clear])
    both = walks & ref_walks
    # 8 Dopri5 steps across the torso clip's kinks: a few 1e-6 rad/s typically, 1e-3 at worst
    err = np.abs(np.asarray(v1)[both] - np.asarray(x_ref)[both, 1])
    assert np.median(err) < 1e-5 and err.max() < 3e-3, (np.median(err), err.max())


def test_hard_ct_surrogate_counts_the_steps_of_integrated_walkers(ct_problem_small, time_step):
    """τ → 0: S is the mean of min(T_i, N) of walkers stepped by the event solver on the
    surrogate's own slopes (a walker whose margin is within the integration error may differ)."""
    s = ct_problem_small.surrogate
    sharp = eqx.tree_at(lambda t: t.tau, s, jnp.asarray(1e-9))
    slopes = np.asarray(s.slopes)
    m, n_steps = slopes.shape[0], slopes.shape[1] - 1
    v = np.full(m, float(s.design.theta_dot0))
    alive, count = np.ones(m, bool), np.zeros(m)
    for k in range(n_steps):
        x1, st = time_step(v, slopes[:, k], slopes[:, k + 1])
        alive &= np.asarray(st) == Status.WALKING
        count += alive
        v = np.where(alive, np.asarray(x1)[:, 1], v)
    assert 0 < count.mean() < n_steps and count.min() < count.max()
    per = np.asarray(sharp.steps(jnp.zeros(3)))
    assert np.sum(np.abs(per - count) > 1e-6) <= 1, (per, count)


def test_ct_mfpt_gradient_matches_central_differences_and_tuning_walks_longer(ct_problem_small):
    """Forward-mode gradient against central differences at the LQR design; two Adam steps raise
    S, and the report's verdict is its Monte Carlo numbers' (fresh slopes, 2√2 standard errors)."""
    chk = gradient_check(ct_problem_small, np.zeros(3), step=1e-5)
    assert np.max(np.abs(chk["gradient"])) > 0.1 and chk["relative_error"] < 1e-6, chk
    res = tune(ct_problem_small, iterations=2, learning_rate=0.05)
    assert res.surrogate_after > res.surrogate_before
    assert res.measure_unit == "steps" and res.measure_converged and res.measure_resolution > 0
    assert res.better == (res.measure_after - res.measure_before > res.measure_resolution)
    assert 20 < res.measure_before < 60  # the metastability study's CT MFPT at 3° (34.8 +- 0.8)


def test_ct_mfpt_problem_refuses_bad_input():
    for kw, name in ((dict(sigma=0.0), "sigma"), (dict(sigma=float("inf")), "sigma"), (dict(n_walkers=0), "n_walkers"),
                     (dict(n_pass=0), "n_pass"), (dict(measure_walkers=1), "measure_walkers"),
                     (dict(n_coefficients=99), "n_coefficients"), (dict(tau=0.0), "tau")):
        with pytest.raises(RimlessError, match=name):
            ct_mfpt_problem(WheelParams(), paper.PHI0, **kw)
