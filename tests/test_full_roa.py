"""The full model's empirical 3-D ROA under PFL (analysis.full_roa) against independent truth.

Small and fast: the DT reference only (the CT reference shares every line but the policy), 8 θ-engine
steps per phase with the RK stages in a loop (the cheapest compile), few hybrid steps."""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.analysis.full_roa import (
    SLOW_START, full_loop, full_model_roa, full_model_roa_slices,
)
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper
from rimless_jax.simulate import SolverConfig, rollout
from rimless_jax.status import Status

CFG = SolverConfig(engine="theta", theta_steps=8, stage_loop=True)
N_STEPS, CONV_TOL = 8, 0.05


@pytest.fixture(scope="module")
def loop():
    return full_loop(WheelParams(), paper.PHI0, "dt", config=CFG)


@pytest.fixture(scope="module")
def roa(loop):
    return full_model_roa(WheelParams(), paper.PHI0, "dt", n_samples=256, n_steps=N_STEPS, conv_tol=CONV_TOL,
                          config=CFG, loop=loop, chunk_size=256, progress=False)


def test_samples_are_classified_as_independent_time_engine_runs(loop, roa):
    """A handful of samples (recovered and failed, slow starts and θ-engine starts) against rollouts on
    the time engine at 1e-12 (diffrax with events), one jit over the start: recovered ⇔ every step
    walks until the first one within conv_tol of y*. Rows whose time-engine error comes within a
    factor 2 of conv_tol without entering the ball are skipped (borderline convergence)."""
    # values only: one adaptive solve across the CT reference's kinks (theta_kinks=0) compiles faster
    run = eqx.filter_jit(lambda x: rollout(loop.system, x, N_STEPS + 1, SolverConfig(engine="time", theta_kinks=0)))
    ys = np.asarray(loop.y_star)
    rec, slow = roa.recovered, roa.slow_start
    picks = np.r_[np.flatnonzero(rec & ~slow)[:3], np.flatnonzero(~rec & ~slow)[:2],
                  np.flatnonzero(rec & slow)[:2], np.flatnonzero(~rec & slow)[:3]]
    assert (~rec).sum() >= 3 and slow.sum() >= 3 and len(picks) >= 8
    checked = 0
    for i in picks:
        r = run(jnp.concatenate([jnp.zeros(1), jnp.asarray(roa.samples[i])]))
        # slow starts take one step more (their time-engine first step), not tested for the ball
        ks = range(1, N_STEPS + 1) if slow[i] else range(N_STEPS)
        err = np.array([float(np.max(np.abs(np.asarray(r.steps.x_end[k, 1:]) - ys))) for k in ks])
        walks = np.asarray(r.steps.status)[list(ks)] == Status.WALKING
        if not np.asarray(r.steps.status)[0] == Status.WALKING:
            walks[:] = False
        hit = np.flatnonzero(~walks | (err <= CONV_TOL))
        truth = hit.size > 0 and walks[hit[0]]
        prefix = err[: hit[0] + 1] if hit.size else err
        closest = np.min(prefix[walks[: len(prefix)]], initial=np.inf)
        if 0.98 * CONV_TOL < closest < 1.02 * CONV_TOL:  # borderline either way (the engines differ by ~1e-6)
            continue
        assert truth == bool(rec[i]), (i, roa.samples[i], err, int(roa.status[i]))
        checked += 1
    assert checked >= 6


def test_rounds_classify_as_one_full_length_run(loop, roa, monkeypatch):
    """The rounds (ROUND_STEPS 3 and 5: 8 steps as 3 + 3 + 2 and 5 + 3) against every row run all
    N_STEPS steps in one program and classified by the first-hit rule here; conv_tol 1e-3, so some
    rows walk every step without reaching the ball (unconverged): status, recovered, steps agree."""
    import rimless_jax.analysis.full_roa as fr
    from rimless_jax.analysis.batch import batch_apply

    tol = 1e-3
    ys = np.array(roa.samples[~roa.slow_start][:64])
    ends, sts = batch_apply(fr._run_row, ys, (fr._Round(loop.system, N_STEPS, CFG),), chunk_size=64)
    sts = np.asarray(sts)
    walks = sts == Status.WALKING
    err = np.max(np.abs(np.asarray(ends) - np.asarray(loop.y_star)), axis=2)
    hit = ~walks | (err <= tol)
    rows = np.arange(len(ys))
    first = np.where(hit.any(1), hit.argmax(1), N_STEPS - 1)
    rec = hit.any(1) & walks[rows, first]
    steps = np.where(rec, first + 1, np.where(hit.any(1), first, N_STEPS))
    status = np.where(walks[rows, first], Status.WALKING, sts[rows, first])
    assert 0 < rec.sum() < len(rec)
    for r in (3, 5):
        monkeypatch.setattr(fr, "ROUND_STEPS", r)
        out, _ = fr._classify(loop, ys, n_steps=N_STEPS, conv_tol=tol, config=CFG, chunk_size=64, progress=False)
        np.testing.assert_array_equal(out.recovered, rec)
        np.testing.assert_array_equal(out.status, status)
        np.testing.assert_array_equal(out.steps, steps)


def test_result_does_not_depend_on_the_chunk_size(loop, roa):
    again = full_model_roa(WheelParams(), paper.PHI0, "dt", n_samples=256, n_steps=N_STEPS, conv_tol=CONV_TOL,
                           config=CFG, loop=loop, chunk_size=64, progress=False)
    np.testing.assert_array_equal(again.samples, roa.samples)
    np.testing.assert_array_equal(again.recovered, roa.recovered)
    np.testing.assert_array_equal(again.status, roa.status)


def test_volume_and_report_are_consistent(roa):
    rep = roa.report()
    box = np.asarray(rep["box"])
    assert np.all((roa.samples >= box[:, 0]) & (roa.samples <= box[:, 1]))
    assert rep["volume_fraction"] == pytest.approx(roa.recovered.mean())
    assert rep["empirical_volume"] == pytest.approx(np.prod(box[:, 1] - box[:, 0]) * roa.recovered.mean())
    assert rep["certified_volume"] is None and "not computed" in rep["certified_reason"]
    assert sum(f["count"] for f in rep["failed_by_status"]) == int((~roa.recovered).sum())
    assert np.array_equal(roa.slow_start, roa.samples[:, 1] >= SLOW_START)
    # the box reaches past theta_dot = 0: starts that roll back first are sampled (time-engine first step)
    assert box[1, 1] > 0 and (roa.samples[:, 1] > 0).any()


def test_cycle_and_its_neighbourhood_recover_and_a_resting_start_does_not(loop):
    """y* (a fixed point of the map: Newton's residual ~1e-15), starts 1e-3 away along each axis and a
    diagonal recover; θ̇0 = −1e-9 (at rest: the wheel cannot roll over) fails."""
    ys = np.asarray(loop.y_star)
    e = 1e-3
    starts = np.vstack([ys, ys + e * np.eye(3), ys - e * np.eye(3), ys + e, [ys[0], -1e-9, ys[2]]])
    from rimless_jax.analysis.full_roa import _classify

    # conv_tol 1e-4: the 1e-3 offsets must shrink tenfold in N_STEPS steps (|multipliers| <= 0.48)
    out, slow = _classify(loop, starts, n_steps=N_STEPS, conv_tol=1e-4, config=CFG, chunk_size=16, progress=False)
    assert out.recovered[:-1].all() and not out.recovered[-1] and slow[-1] and not slow[:-1].any()
    assert out.error[0] < 1e-10


def test_slices_through_the_cycle(loop):
    a, b = full_model_roa_slices(WheelParams(), paper.PHI0, "dt", n=5, n_steps=N_STEPS, conv_tol=CONV_TOL,
                                 config=CFG, loop=loop, progress=False)
    ys = np.asarray(loop.y_star)
    assert a.axes == ("phi", "theta_dot") and a.fixed == ("phi_dot", pytest.approx(ys[2]))
    assert b.axes == ("theta_dot", "phi_dot") and b.fixed == ("phi", pytest.approx(ys[0]))
    assert a.recovered.shape == (5, 5) and b.recovered.shape == (5, 5)
    # the fast edge theta_dot* - 2 recovers (the region is unbounded towards fast starts); the slow edge
    # theta_dot* + 1.5 > 0 (rolling back first) holds the roll-back failures
    assert a.recovered[:, 0].all() and b.recovered[0, :].all()
    assert (~a.recovered[:, -1]).sum() >= 3 and (~b.recovered[-1, :]).sum() >= 3


@pytest.mark.parametrize("kw, field", [
    (dict(n_samples=0), "n_samples"),
    (dict(box=[[0.1, 0.5], [np.nan, -0.5], [-1.0, 1.0]]), "box"),
    (dict(box=[[0.5, 0.1], [-2.0, -0.5], [-1.0, 1.0]]), "box"),
    (dict(n_steps=0), "n_steps"),
    (dict(conv_tol=-1.0), "conv_tol"),
    (dict(config=SolverConfig(engine="time")), "engine"),
])
def test_bad_input_names_the_field(kw, field):
    with pytest.raises(RimlessError, match=field):
        full_model_roa(WheelParams(), paper.PHI0, "dt", **kw)


def test_unknown_controller_and_cli_bad_input(capsys):
    with pytest.raises(RimlessError, match="controller"):
        full_loop(WheelParams(), paper.PHI0, "pd")
    from rimless_jax.cli import main

    assert main(["roa", "--controller", "dt", "--full", "--full-samples", "0", "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--full-samples" in err and len(err.splitlines()) == 1


@pytest.mark.filterwarnings("ignore:UNSOUND SOS estimate")
def test_cli_full_json(capsys, monkeypatch):
    """``roa --full --json`` keeps the study's keys and adds ``full`` (the run is shrunk to the test's
    settings through full_model_roa's defaults)."""
    import rimless_jax.analysis.full_roa as fr
    from rimless_jax.cli import main

    small = fr.full_model_roa
    monkeypatch.setattr(fr, "full_model_roa", lambda *a, **k: small(*a, **{**k, "n_steps": N_STEPS,
                                                                          "conv_tol": CONV_TOL, "config": CFG}))
    loop_small = fr.full_loop
    monkeypatch.setattr(fr, "full_loop", lambda *a, **k: loop_small(*a, **{**k, "config": CFG}))
    assert main(["roa", "--controller", "dt", "--samples", "9", "--steps", "6", "--full", "--full-samples", "32",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"dt", "epsilon_roa", "paper_epsilon_roa", "full"} <= set(out)
    f = out["full"]["dt"]
    assert f["n_samples"] == 32 and f["certified_volume"] is None and f["certified_reason"]
    assert 0.0 <= f["volume_fraction"] <= 1.0 and len(f["fixed_point"]) == 3 and len(f["box"]) == 3
    from json_units import assert_units_cover

    assert_units_cover(out)
