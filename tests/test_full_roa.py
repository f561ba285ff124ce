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
def time_run(loop):
    """N_STEPS + 1 hybrid steps of the loop on the time engine at 1e-12 (diffrax with events): the truth
    (values only: one adaptive solve across the CT reference's kinks, theta_kinks=0, compiles faster)."""
    return eqx.filter_jit(lambda x: rollout(loop.system, x, N_STEPS + 1, SolverConfig(engine="time", theta_kinks=0)))


@pytest.fixture(scope="module")
def cert(loop):
    from rimless_jax.analysis.validated_full import certify_full

    return certify_full(loop, rho_start=1e-3, bisections=2)  # bracketed in ~5 levels (ρ ≈ 1e-2)


@pytest.fixture(scope="module")
def roa(loop):
    return full_model_roa(WheelParams(), paper.PHI0, "dt", n_samples=256, n_steps=N_STEPS, conv_tol=CONV_TOL,
                          config=CFG, loop=loop, chunk_size=256, progress=False)


def test_samples_are_classified_as_independent_time_engine_runs(loop, roa, time_run):
    """A handful of samples (recovered and failed, slow starts and θ-engine starts) against rollouts on
    the time engine at 1e-12 (diffrax with events), one jit over the start: recovered ⇔ every step
    walks until the first one within conv_tol of y*. Rows whose time-engine error comes within a
    factor 2 of conv_tol without entering the ball are skipped (borderline convergence)."""
    run = time_run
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
    """The rounds (ROUND_STEPS 1, the default, and 3: 8 steps one by one and as 3 + 3 + 2) against every row run all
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
    for r in (1, 3):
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
    from rimless_jax.experiments.roa import FULL_REPORT_KEYS

    rep = roa.report()
    assert set(FULL_REPORT_KEYS) <= set(rep)  # the reproduce stage's record (experiments.roa.full_record)
    box = np.asarray(rep["box"])
    assert np.all((roa.samples >= box[:, 0]) & (roa.samples <= box[:, 1]))
    assert rep["volume_fraction"] == pytest.approx(roa.recovered.mean())
    assert rep["empirical_volume"] == pytest.approx(np.prod(box[:, 1] - box[:, 0]) * roa.recovered.mean())
    assert rep["certified_volume"] is None and "not requested" in rep["certified_reason"]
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
    (dict(chunk_size=0), "chunk_size"),
    (dict(chunk_size=2.5), "chunk_size"),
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
def test_cli_full_json(capsys, monkeypatch, cert):
    """``roa --full --json`` keeps the study's keys and adds ``full`` (the run is shrunk to the test's
    settings through full_model_roa's defaults); its DT entry carries the certificate the API returns
    (its own tests are below), and the table prints it."""
    import rimless_jax.analysis.full_roa as fr
    from rimless_jax.cli import main

    small = fr.full_model_roa
    monkeypatch.setattr(fr, "full_model_roa", lambda *a, **k: small(*a, **{**k, "n_steps": N_STEPS,
                                                                          "conv_tol": CONV_TOL, "config": CFG}))
    monkeypatch.setattr(fr, "certify_full", lambda loop: cert)
    loop_small = fr.full_loop
    monkeypatch.setattr(fr, "full_loop", lambda *a, **k: loop_small(*a, **{**k, "config": CFG}))
    args = ["roa", "--controller", "dt", "--samples", "9", "--steps", "6", "--full", "--full-samples", "32"]
    assert main(args + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"dt", "epsilon_roa", "paper_epsilon_roa", "full"} <= set(out)
    f = out["full"]["dt"]
    assert f["n_samples"] == 32 and f["certified_volume"] == pytest.approx(cert.volume)
    assert f["certified_rho"] == cert.rho and f["certified_half_widths"] == cert.half_widths
    assert f["certified_reason"] == "" and (f["certified_sound"] is None) == (f["certified_samples_inside"] == 0)
    assert 0.0 <= f["volume_fraction"] <= 1.0 and len(f["fixed_point"]) == 3 and len(f["box"]) == 3
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "proven ellipsoid" in text and f"{cert.volume:.3e}" in text


# --- the proven ellipsoid (analysis.validated_full) against the time engine -------------------------


def _section_after_one_step(run, y):
    r = run(jnp.concatenate([jnp.zeros(1), jnp.asarray(y)]))
    return np.asarray(r.steps.x_end[:, 1:]), np.asarray(r.steps.status)


def test_validated_map_encloses_the_time_engine_map_and_its_jacobian(loop, time_run):
    """Ball-arithmetic map of the PFL + DT loop (the torso error in closed form, θ as the independent
    variable) against the time engine at 1e-12: at y* a point enclosure ≤ 1e-9 wide (16 θ steps per
    phase; it shrinks as h¹²: 1e-15 at 48) that holds the time engine's map; over a box, the
    maps of its corners and random interior points lie inside the value enclosure, and central
    differences of the time engine inside the Jacobian enclosure."""
    from flint import arb

    from rimless_jax.analysis.validated_full import ArbFullDT, arb_full_map

    w = ArbFullDT.from_loop(loop)
    ys = np.asarray(loop.y_star)
    inside = lambda v, enc, slack: abs(v - float(enc.mid())) <= float(enc.rad()) + slack
    point = arb_full_map([arb(float(v)) for v in ys], w)
    p1 = _section_after_one_step(time_run, ys)[0][0]
    assert max(float(v.rad()) for v in point.value) < 1e-9
    assert all(inside(a, b, 1e-10) for a, b in zip(p1, point.value))
    hw = np.array([2e-3, 3e-3, 3e-3])
    enc = arb_full_map([arb(float(v)) + arb(0, float(r)) for v, r in zip(ys, hw)], w)
    rng = np.random.default_rng(5)
    starts = np.vstack([ys + hw * np.array([sx, sy, sz]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
                       + [ys + hw * rng.uniform(-1, 1, (4, 3))])
    for y in starts:
        end, st = _section_after_one_step(time_run, y)
        assert st[0] == Status.WALKING and all(inside(a, b, 1e-9) for a, b in zip(end[0], enc.value))
    h = 1e-5
    fds = []
    for y in starts[:8]:  # the corners
        fd = np.stack([(_section_after_one_step(time_run, y + h * e)[0][0] - _section_after_one_step(time_run, y - h * e)[0][0])
                       / (2 * h) for e in np.eye(3)], 1)
        assert all(inside(fd[i, j], enc.jacobian[i][j], 1e-5) for i in range(3) for j in range(3))
        fds.append(fd)
    # and nearly tight (the Taylor forms at checkpoints): within 1.5× of the corners' own spread
    # (measured 5.6e-3 against 5.0e-3; a plain interval run was 30× wider)
    spread = (np.max(fds, 0) - np.min(fds, 0)) / 2
    assert max(float(v.rad()) for row in enc.jacobian for v in row) <= 1.5 * spread.max()


def test_proven_ellipsoid_contracts_on_the_time_engine(loop, cert, time_run):
    """Starts on the proven ellipsoid's boundary (the hardest) walk every step on the time engine and
    V = ‖L(y − y*)‖² obeys the proven bound √V(P(y)) ≤ ‖L δ‖ + q √V(y) step after step; the next level
    tried above ρ did not prove (ρ is bracketed, not just small)."""
    assert cert.rho is not None and 0 < cert.contraction < 1 and cert.volume > 0
    assert min(cert.half_widths) > 1e-2  # measured 0.021 .. 0.143 at full bisection (benchmarks/check_full_certificate.py)
    assert any(not ok and r > cert.rho for r, ok in cert.tried) and cert.failure
    S, ys = np.asarray(cert.shape), np.asarray(cert.y_star)
    V = lambda y: float((y - ys) @ S @ (y - ys))
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(6, 3))
    L = np.linalg.cholesky(S).T
    for d in dirs:
        u = d / np.linalg.norm(d)
        y0 = ys + np.linalg.solve(L, u) * np.sqrt(cert.rho) * (1 - 1e-9)
        assert V(y0) <= cert.rho and cert.contains(y0[None])[0]
        ends, st = _section_after_one_step(time_run, y0)
        assert np.all(st == Status.WALKING)
        prev = y0
        for k in range(N_STEPS):
            # ‖L δ‖ ≪ 1e-5 here (the 8-step θ engine's cycle, ‖L‖ ≈ 7), the time engine's own error ~1e-11
            assert np.sqrt(V(ends[k])) <= cert.contraction * np.sqrt(V(prev)) + 1e-5
            prev = ends[k]
        assert np.max(np.abs(ends[-1] - ys)) < 1e-3
    # a start well outside the ellipsoid is not claimed
    assert not cert.contains((ys + 10 * np.asarray(cert.half_widths))[None])[0]


def test_validated_map_refuses_what_it_cannot_prove(loop, time_run):
    """Roll-back starts, a clipped DT reference and a box reaching θ̇0 → 0⁻ (dt/dθ = −1/√E unbounded:
    no validated step, though these starts walk: from θ = 0 the wheel rolls downhill, and no start with
    θ̇0 < 0 near the cycle was seen to stall) are refused by name; other references and a saturating
    torque are refused at the boundary."""
    from flint import arb

    from rimless_jax.analysis.validated_full import ArbFullDT, Unproven, arb_full_map, certify_full
    from rimless_jax.simulate.policies import ConstantTorso

    w = ArbFullDT.from_loop(loop)
    ys = np.asarray(loop.y_star)
    box = lambda y, r=1e-4: [arb(float(v)) + arb(0, r) for v in y]
    with pytest.raises(Unproven, match="rolling back"):
        arb_full_map(box([ys[0], 0.0, ys[2]]), w)
    with pytest.raises(Unproven, match="clip"):
        arb_full_map(box([ys[0], ys[1] - 1.5, ys[2]]), w)
    with pytest.raises(Unproven, match="no validated step"):
        arb_full_map(box([ys[0], -0.005, ys[2]], 0.00499), w)
    other = eqx.tree_at(lambda l: l.system.policy.reference, loop, ConstantTorso(jnp.asarray(paper.PHI0)))
    with pytest.raises(RimlessError, match="DT reference"):
        certify_full(other)
    sat = eqx.tree_at(lambda l: l.system.policy.u_max, loop, jnp.asarray(5.0))
    with pytest.raises(RimlessError, match="u_max"):
        certify_full(sat)
    wrong = eqx.tree_at(lambda l: l.system.policy.params.m2, loop, jnp.asarray(2.0))  # PFL's model ≠ plant
    with pytest.raises(RimlessError, match="params must equal the plant"):
        certify_full(wrong)


def test_report_of_a_certified_run_counts_the_samples_inside(loop, cert, monkeypatch):
    """full_model_roa(certify=True) on a box 2× the ellipsoid's hull: its samples inside the ellipsoid all
    recovered, the volume is the ellipsoid's, the fraction is certified / empirical."""
    import rimless_jax.analysis.full_roa as fr

    monkeypatch.setattr(fr, "certify_full", lambda l: cert)
    ys, hw = np.asarray(loop.y_star), 2 * np.asarray(cert.half_widths)
    r = full_model_roa(WheelParams(), paper.PHI0, "dt", n_samples=256, n_steps=N_STEPS, conv_tol=CONV_TOL,
                       config=CFG, loop=loop, chunk_size=256, progress=False, certify=True,
                       box=np.stack([ys - hw, ys + hw], 1))
    rep = r.report()
    inside = cert.contains(r.samples)
    assert rep["certified_samples_inside"] == int(inside.sum()) >= 10  # the ellipsoid fills ~0.46/8 of this box: ~15 of 256
    assert rep["certified_sound"] is True and r.recovered[inside].all()
    S = np.asarray(cert.shape)
    assert rep["certified_volume"] == pytest.approx(4 / 3 * np.pi * cert.rho**1.5 / np.sqrt(np.linalg.det(S)))
    assert rep["certified_fraction_of_empirical"] == pytest.approx(rep["certified_volume"] / rep["empirical_volume"])
    assert rep["certified_reason"] == "" and rep["certified_rho"] == cert.rho
    from json_units import numeric_keys
    from rimless_jax.results import UNITS

    assert numeric_keys(rep) <= set(UNITS), sorted(numeric_keys(rep) - set(UNITS))


@pytest.mark.parametrize("n,chunk_size", [(1, 64), (200, 16384), (300, 16384), (2000, 16384), (8000, 16384),
                                          (100_000, 16384), (5000, 64), (40, 16)])
def test_round_chunks_are_one_shape_for_every_large_batch(n, chunk_size):
    """A batch of ROUND_MIN_ROWS rows or more (or of a whole chunk_size) runs in chunks of ROUND_CHUNK
    rows (or chunk_size, if smaller): the study and its slices share one compiled program; a smaller
    batch runs as one chunk of its own size."""
    import rimless_jax.analysis.full_roa as fr

    c = fr._round_chunk(n, chunk_size)
    assert c <= chunk_size
    if n >= min(fr.ROUND_MIN_ROWS, chunk_size):
        assert c == min(chunk_size, fr.ROUND_CHUNK)
    else:
        assert c == n
