"""Metastable walking on random slopes (issue 13): the absorbing-chain algebra, the closed-form
terrain step, the Markov chain against Monte Carlo, and the command.

Independent truths: the gambler's-ruin chain's expected duration, ruin probability, Perron root
2√(pq) cos(π/N) and quasi-stationary vector (p/q)^{i/2} sin(πi/N) in closed form; the
closed-form terrain step against the integrated ``terrain_rollout`` (diffrax-free θ engine and
the time engine: a different algorithm); the Markov chain's MFPT against direct simulation of
independent walkers (a different algorithm: linear algebra on a mesh vs sampling), and the
walkers' survival tail against the chain's λ₂.
"""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import equinox as eqx
import numpy as np
import pytest

from rimless_jax import cli
from rimless_jax.analysis import metastability as M
from rimless_jax.analysis.markov import absorption_solve, interpolation_weights, perron_mode, transient_matrix
from rimless_jax.control import design_dt
from rimless_jax.control.closed_loop import make_reference
from rimless_jax.control.dt import DTTorso
from rimless_jax.control.terrain import check_slopes, terrain_rollout
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper
from rimless_jax.results import dumps
from rimless_jax.poincare import exact_poincare_map, exact_terrain_step
from rimless_jax.simulate.systems import ReducedSystem
from rimless_jax.status import Status

P = WheelParams()
ALPHA = float(P.alpha)
SIGMA = math.radians(1.0)  # open loop: MFPT ≈ 21 steps


def _ruin_chain(N: int, p: float):
    """Gambler's ruin on 1..N−1 (up with p, down with q = 1 − p; 0 and N absorb), transient block Q."""
    i = np.arange(1, N)
    up, down = i < N - 1, i > 1
    rows = np.concatenate([i[up] - 1, i[down] - 1])
    cols = np.concatenate([i[up], i[down] - 2])
    return transient_matrix(rows, cols, np.concatenate([np.full(up.sum(), p), np.full(down.sum(), 1 - p)]), N - 1), i


@pytest.mark.parametrize("N, p", [(12, 0.5), (20, 0.4), (300, 0.5), (300, 0.49)])  # dense and ARPACK eigensolvers
def test_gamblers_ruin_duration_ruin_probability_and_slowest_mode(N, p):
    """E[T_i] = i(N − i) (p = q), i/(q − p) − N/(q − p) (1 − r^i)/(1 − r^N) with r = q/p; ruin probability
    (r^i − r^N)/(1 − r^N); λ = 2√(pq) cos(π/N), QSD ∝ (p/q)^{i/2} sin(πi/N); from the QSD E[T] = 1/(1 − λ)."""
    Q, i = _ruin_chain(N, p)
    q = 1 - p
    t = absorption_solve(Q, np.ones(N - 1))
    if p == 0.5:
        truth = i * (N - i)
    else:
        r = q / p
        truth = i / (q - p) - N / (q - p) * (1 - r**i) / (1 - r**N)
    np.testing.assert_allclose(t, truth, rtol=1e-8)
    r0 = np.zeros(N - 1)
    r0[0] = q  # one-step absorption at 0
    ruin = absorption_solve(Q, r0)
    rr = q / p
    np.testing.assert_allclose(ruin, 1 - i / N if p == 0.5 else (rr**i - rr**N) / (1 - rr**N), rtol=1e-8, atol=1e-12)
    lam, nu = perron_mode(Q)
    assert lam == pytest.approx(2 * math.sqrt(p * q) * math.cos(math.pi / N), rel=1e-10)
    shape = (p / q) ** (i / 2) * np.sin(np.pi * i / N)
    np.testing.assert_allclose(nu, shape / shape.sum(), rtol=1e-6, atol=1e-12)
    assert float(nu @ t) == pytest.approx(1 / (1 - lam), rel=1e-8)


def test_chain_input_errors_and_interpolation():
    with pytest.raises(RimlessError, match="never absorbed"):  # a closed class: 0 ↔ 1 forever
        absorption_solve(transient_matrix([0, 1], [1, 0], [1.0, 1.0], 2), np.ones(2))
    with pytest.raises(RimlessError, match="sums to more than 1"):
        transient_matrix([0, 0], [0, 1], [0.7, 0.6], 2)
    with pytest.raises(RimlessError, match=">= 0"):
        transient_matrix([0], [0], [-0.1], 1)
    nodes = np.array([-2.0, -1.0, 0.5, 3.0])
    v = np.array([-2.0, -1.5, 0.0, 3.0, 3.5, np.nan])
    k, f, inside = interpolation_weights(nodes, v)
    assert inside.tolist() == [True, True, True, True, False, False]
    mean = (1 - f) * nodes[k] + f * nodes[k + 1]  # the hat weights keep the point
    np.testing.assert_allclose(mean[inside], v[inside], rtol=0, atol=1e-15)


@pytest.fixture(scope="module")
def dt_design():
    return design_dt(P, paper.PHI0, n_samples=400, n_check=0)


def test_closed_form_terrain_step_is_the_integrated_terrain_rollout(dt_design):
    """Open loop and DT on random slopes (one sequence walks, one stalls at its second step for the
    open loop): the closed-form steps equal ``terrain_rollout`` (the integrated θ engine, itself checked
    against the time engine in test_theta_engine) step for step, statuses included; on a constant slope
    the step is ``exact_poincare_map``."""
    thd = float(M.build_engine(P, "none", paper.PHI0)[1][1]) + 0.05
    stalls = 0
    for seed in (0, 3):
        slopes = np.random.default_rng(seed).normal(0.0, math.radians(2.0), 9)
        check_slopes(slopes, ALPHA)
        for policy in (make_reference("none", paper.PHI0), DTTorso(dt_design)):
            eng = M.ClosedFormTerrain(P, policy)
            x, ours, codes = jnp.array([0.0, thd]), [], []
            for g0, g1 in zip(slopes[:-1], slopes[1:]):
                x, st = eng(x, g0, g1)
                codes.append(int(st))
                if int(st) != Status.WALKING:
                    break
                ours.append(float(x[1]))
            stalls += codes[-1] == Status.STALL
            r = terrain_rollout(ReducedSystem(P, policy), jnp.array([0.0, thd]), slopes)  # the θ engine
            assert np.asarray(r.steps.status[: len(codes)]).tolist() == codes
            np.testing.assert_allclose(ours, np.asarray(r.steps.x_end[: len(ours), 1]), rtol=0, atol=1e-12)
    assert stalls >= 1  # the failure branch was exercised
    e = exact_poincare_map(jnp.asarray(thd), paper.PHI0, P)
    same, st = exact_terrain_step(jnp.asarray(thd), paper.PHI0, P, P.slope)
    assert float(same) == pytest.approx(float(e.theta_dot_next), abs=1e-15) and int(st) == int(e.status)


def test_a_kink_that_leaves_the_model_ends_the_walk():
    eng, x0 = M.build_engine(P, "none", paper.PHI0)
    _, st = M.terrain_step(eng, x0, 0.1, 0.1 - ALPHA - 1e-3, ALPHA)
    assert int(st) == Status.OFF_TERRAIN
    _, st = M.terrain_step(eng, x0, 0.1, 0.1 - ALPHA + 0.05, ALPHA)
    assert int(st) != Status.OFF_TERRAIN
    with pytest.raises(RimlessError, match="change of slope"):
        check_slopes([0.1, 0.1 - ALPHA - 1e-3], ALPHA)


@pytest.fixture(scope="module")
def open_loop():
    return M.metastability(SIGMA, walkers=20_000, max_levels=4, progress=False)


@pytest.fixture(scope="module", params=["none", "dt"])
def chain_and_walkers(request):
    if request.param == "none":
        return request.getfixturevalue("open_loop")
    return M.metastability(SIGMA, controller=request.param, walkers=20_000, max_levels=4, progress=False)


def test_markov_chain_and_monte_carlo_agree(chain_and_walkers):
    """σ = 1°, open loop (MFPT ≈ 21) and DT (≈ 36): the chain's MFPT within 4 Monte Carlo standard
    errors plus its last mesh change (≤ 2 %, the refinement's stopping rule), and the walkers'
    survival tail P(T > n) decays at the chain's λ₂ per step."""
    run = chain_and_walkers
    m, c = run.markov, run.montecarlo
    assert m.converged and m.mesh_change < 0.02 and m.exit_probability < 1e-9
    assert c.censored == 0 and 10 < c.mfpt_steps < 40
    assert abs(c.mfpt_steps - m.mfpt_steps) < 4 * c.stderr + m.mesh_change * m.mfpt_steps
    assert m.mfpt_eigen_steps == pytest.approx(m.lambda2 / (1 - m.lambda2))
    n = np.arange(20, 81, 5)
    surv = np.array([(c.first_passage > k).mean() for k in n])
    slope = np.polyfit(n, np.log(surv), 1)[0]
    assert slope == pytest.approx(math.log(m.lambda2), rel=0.1)
    qsd = m.qsd_density * (m.qsd_theta_dot[1] - m.qsd_theta_dot[0])
    assert qsd.sum() == pytest.approx(1.0) and abs(m.qsd_theta_dot[np.argmax(qsd)] - run.theta_dot_star) < 0.2


def test_walkers_do_not_depend_on_the_lanes_and_censoring_is_honest():
    """Walker i's slopes are a function of (seed, i): any lane count gives the same walks; a walker
    censored at max_steps counts min(T, max_steps) steps."""
    eng, x0 = M.build_engine(P, "none", paper.PHI0)
    run = lambda **kw: M.monte_carlo_mfpt(eng, SIGMA, 0.0, x0, ALPHA, walkers=101, progress=False, **kw)
    a, b = run(lanes=7, max_steps=2000), run(lanes=64, max_steps=2000)
    np.testing.assert_array_equal(a.first_passage, b.first_passage)
    cut = run(lanes=16, max_steps=10)
    np.testing.assert_array_equal(cut.first_passage, np.minimum(a.first_passage, 10))
    assert cut.censored == int(np.sum(a.first_passage >= 10)) > 0
    assert dict(cut.failures)["walking"] == cut.censored


def test_integrated_walkers_walk_the_closed_form_walks():
    """The integrated engine (the CT and full-model path: ``hybrid_step`` across each kink) with the
    open loop walks the same walks as the closed form, walker for walker (same slopes)."""
    closed, x0 = M.build_engine(P, "none", paper.PHI0)
    integ, _ = M.build_engine(P, "none", paper.PHI0, integrated=True)
    assert isinstance(integ, M.IntegratedTerrain)
    run = lambda eng: M.monte_carlo_mfpt(eng, SIGMA, 0.0, x0, ALPHA, walkers=16, max_steps=200, progress=False)
    a, b = run(closed), run(integ)
    np.testing.assert_array_equal(a.first_passage, b.first_passage)
    assert a.failures == b.failures


def test_integrated_chain_transitions_in_halves_are_the_whole_steps_and_the_closed_form():
    """The integrated engine's chain integrates a step's first half once per (θ̇_i, γ_j) and the
    second half per next slope (``simulate.pre_impact_phase``/``post_impact_phase``): its
    transitions are the whole steps' (``hybrid_step`` onto the next slope's system: stalls before
    and after heel-strike and slopes off the model included) and the closed form's, and so is its
    MFPT (open loop: a step is exact). tests/test_theta_engine.py checks the halves under the CT law."""
    closed, x0 = M.build_engine(P, "none", paper.PHI0)
    integ, _ = M.build_engine(P, "none", paper.PHI0, integrated=True)
    rng = np.random.default_rng(5)
    # random steps; slow ones up a slope (stall before heel-strike); two kinks off the model
    thd = np.concatenate([rng.uniform(-2.5, -0.05, 60), [-0.06, -0.2, -1.0, -1.0]])
    g0 = np.concatenate([rng.normal(0.0, 0.04, 60), [-0.06, -0.15, ALPHA, 0.02]])
    g1 = np.concatenate([rng.normal(0.0, 0.04, 60), [0.0, 0.0, 0.0, 0.02 - 1.01 * ALPHA]])
    halves, whole, exact = (M._images(e, thd, g0, g1, ALPHA, {}) for e in (integ, _WholeSteps(integ), closed))
    for v, st in (whole, exact):
        np.testing.assert_array_equal(halves[1], st)
    first = M._first_halves(integ, thd, g0, {})[1]
    assert np.sum(first != Status.WALKING) >= 2 and np.sum((first == Status.WALKING) & (halves[1] == Status.STALL)) >= 1
    assert np.sum(halves[1] == Status.OFF_TERRAIN) == 2 and np.sum(halves[1] == Status.WALKING) >= 40
    walk = halves[1] == Status.WALKING
    np.testing.assert_allclose(halves[0][walk], whole[0][walk], rtol=0, atol=1e-12)
    np.testing.assert_allclose(halves[0][walk], exact[0][walk], rtol=0, atol=1e-9)
    chain = lambda e: M.markov_mfpt(e, SIGMA, 0.0, float(x0[1]), ALPHA, n_theta_dot=30, max_levels=3, progress=False)
    a, b = chain(closed), chain(integ)
    assert b.mfpt_steps == pytest.approx(a.mfpt_steps, rel=1e-6)
    assert b.lambda2 == pytest.approx(a.lambda2, rel=1e-8)


class _WholeSteps(eqx.Module):
    """An integrated engine without its halves: the chain's whole-step path."""

    engine: M.IntegratedTerrain

    def __call__(self, x, slope, next_slope):
        return self.engine(x, slope, next_slope)


def test_bad_requests_are_refused():
    for kw, needle in [(dict(sigma=0.0), "sigma"), (dict(sigma=-0.01), "sigma"), (dict(sigma=float("nan")), "sigma"),
                       (dict(sigma=ALPHA), "sigma"), (dict(sigma="x"), "sigma"),
                       (dict(sigma=SIGMA, controller="pid"), "unknown controller"),
                       (dict(sigma=SIGMA, method="exact"), "unknown method"),
                       (dict(sigma=SIGMA, model="full", method="both"), "Monte Carlo only"),
                       (dict(sigma=SIGMA, walkers=1), "walkers"), (dict(sigma=SIGMA, dz=0.3), "dz")]:
        sigma = kw.pop("sigma")
        with pytest.raises(RimlessError, match=needle):
            M.metastability(sigma, **kw)


def test_cli_json_is_the_api_and_bad_input_exits_2(open_loop, capsys, tmp_path):
    plot = tmp_path / "qsd.png"
    assert cli.main(["metastability", "--sigma-deg", "1", "--walkers", "20000", "--levels", "4", "--json",
                     "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert out["units"]["mfpt_steps"] == "steps" and out["units"]["sigma"] == "rad"
    assert {"mfpt_steps", "lambda2", "mesh_size", "walkers", "stderr", "sigma", "controller"} <= set(out)
    rep = json.loads(dumps(open_loop))
    for k in ("markov", "markov_eigen", "montecarlo"):
        assert out["mfpt_steps"][k] == pytest.approx(rep["mfpt_steps"][k], rel=1e-9)
    assert out["lambda2"] == pytest.approx(rep["lambda2"], rel=1e-12) and out["mesh_size"] == rep["mesh_size"]
    assert out["sigma"] == SIGMA and out["controller"] == "none" and out["walkers"] == 20_000
    assert plot.stat().st_size > 0
    for argv, needle in [(["--sigma-deg", "0"], "--sigma-deg"), (["--sigma-deg", "nan"], "--sigma-deg"),
                         (["--sigma-deg", "-1"], "--sigma-deg"), (["--sigma-deg", "1", "--controller", "pid"], "--controller"),
                         (["--sigma-deg", "25"], "sigma"), (["--sigma-deg", "1", "--model", "full"], "Monte Carlo only")]:
        assert cli.main(["metastability", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1


def test_full_model_engine_refuses_gains_too_fast_for_the_theta_engine():
    """The full model walks on the θ engine (fixed steps): a PFL torso error faster than its steps
    integrate stably is refused with the gains named, not walked into NONFINITE."""
    with pytest.raises(RimlessError, match="torso error's fastest rate"):
        M.build_engine(P, "none", paper.PHI0, model="full", kp=100.0, kd=1000.0)
    eng, x0 = M.build_engine(P, "none", paper.PHI0, model="full")  # the defaults (k_d = 20) pass
    assert eng.config == M.FULL_CONFIG and x0.shape == (4,)
