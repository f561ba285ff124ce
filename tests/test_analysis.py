"""Regions of attraction: SOS level sets vs exact roots, batch sharding/chunking, empirical maps."""

import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import numpy.polynomial.polynomial as npoly
import pytest

import rimless_jax  # noqa: F401
from rimless_jax.analysis.empirical import (
    ClosedFormEngine,
    IntegratedEngine,
    empirical_roa,
    evaluate,
    soundness,
)
from rimless_jax.analysis.ct_certificate import OpenLoopCT, ct_roa
from rimless_jax.analysis.ct_tube import ct_tube
from rimless_jax.analysis.dt_certificate import dt_dv, dt_roa, recentre_map
from rimless_jax.analysis.level_set import certificate_holds, exact_level, roa_level
from rimless_jax.analysis.taylor import taylor_coefficients
from rimless_jax.sos import Poly
from json_units import assert_units_cover
from rimless_jax.analysis.study import study
from rimless_jax.model import WheelParams, paper
import equinox as eqx
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map
from rimless_jax.simulate import ConstantTorso, ReducedSystem, SolverConfig, Status, reduced_system, rollout

PHI = math.radians(18.26)


@pytest.fixture(scope="module")
def openloop():
    p = WheelParams()
    phi = jnp.asarray(PHI)
    ts = exact_limit_cycle(phi, p).theta_dot
    eng = ClosedFormEngine(p, ConstantTorso(phi), ts, jnp.asarray(0.05), n_steps=25)
    return p, phi, ts, eng, OpenLoopCT(p, phi, ts)


def _grid_level(p, dv, h=12.0, n=400001):
    """Independent ρ*: p·y² at the first sign change of q = dV/y² on a dense grid (both sides)."""
    y = np.linspace(-h, h, n)
    q = npoly.polyval(y, dv[2:])
    pos = np.abs(y[q >= 0])
    return p * pos.min() ** 2 if pos.size else np.inf


# ------------------------------------------------------------------------------------ SOS
def test_sos_level_equals_exact_roots_dt(openloop):
    p, phi, ts, _, _ = openloop
    f = lambda y: exact_poincare_map(ts + y, phi, p).theta_dot_next - ts
    c4 = taylor_coefficients(f, 4)
    # Taylor-mode coefficients agree with the closed-form multiplier r² (exact derivative)
    assert c4[1] == pytest.approx(float(exact_limit_cycle(phi, p).multiplier), rel=1e-10)
    for c in (c4[:3], c4, np.array([0.0, 0.3, -0.12])):
        pv = 1.7
        est = dt_roa(pv, c)
        rho_star, st = exact_level(pv, dt_dv(pv, est.map_coefficients))
        assert st == "optimal" and est.level.status == "optimal"
        assert est.level.rho_sos == pytest.approx(rho_star, rel=1e-6)  # the SDP itself is exact
        assert est.level.rho == min(est.level.rho_sos, rho_star)
        assert rho_star == pytest.approx(_grid_level(pv, dt_dv(pv, est.map_coefficients)), rel=1e-4)


def test_fit_is_recentred_on_its_fixed_point():
    c = np.array([-0.02, 0.08, -0.12])  # a least-squares fit need not pass through 0
    est = dt_roa(1.2, c)
    yf = est.fixed_point
    assert npoly.polyval(yf, c) == pytest.approx(yf, abs=1e-14)
    assert est.map_coefficients[0] == 0.0
    lo, hi = est.interval
    assert lo < yf < hi and est.level.status == "optimal"


@pytest.fixture(scope="module")
def ct_design():
    from rimless_jax.control import design_ct

    return design_ct(WheelParams(), PHI)


@pytest.fixture(scope="module")
def ct_fam(ct_design):
    a = float(ct_design.params.alpha) * (1 - 1e-9)
    return ct_roa(ct_design, np.array([-a, -0.2, 0.0, 0.1, a]), degree=6)


def test_sos_level_equals_exact_roots_ct_section(ct_fam, openloop):
    fam = ct_fam
    confirmed = 0
    for lv, coef in zip(fam.levels, fam.coefficients):
        if lv.status == "unbounded":  # no real root of the degree-6 model at that section
            assert math.isinf(lv.exact_rho) and math.isinf(_grid_level(lv.p, coef))
            continue
        _assert_level_invariants(lv, _grid_level(lv.p, coef))
        confirmed += lv.status == "optimal"
    # the scaled SDP confirms the roots' ρ* on (nearly) every section, not by luck on one
    assert confirmed >= 0.75 * sum(lv.status != "unbounded" for lv in fam.levels) >= 1
    # the Taylor coefficients are derivatives of the true V̇: the truncation error is reported
    assert np.all(np.isfinite(fam.truncation_error))
    # open loop: V̇ is exactly a cubic in y (θ̈ is quadratic in θ̇ at fixed φ) → zero truncation
    ol = ct_roa(openloop[4], np.array([-0.2]), degree=6)
    assert np.max(np.abs(ol.coefficients[0][4:])) < 1e-9 and ol.truncation_error[0] < 1e-9


def _assert_level_invariants(lv, rho_grid):
    """What every 1-D level set must satisfy, whatever the SDP solver did on this CPU."""
    assert math.isfinite(lv.rho) and lv.rho <= lv.exact_rho * (1 + 1e-6)
    assert lv.rho == pytest.approx(rho_grid, rel=1e-4)  # = the level found by sampling dV
    if lv.status == "optimal":  # the SDP confirmed ρ*
        assert lv.rho_sos == pytest.approx(lv.exact_rho, rel=1e-6)
    else:  # overshoot, failed check, or a failed SDP: the roots' ρ* is reported
        assert lv.status == "unverified" and lv.message
        assert lv.rho == pytest.approx(lv.exact_rho, rel=1e-12)
        assert math.isnan(lv.rho_sos) or lv.rho_sos > lv.exact_rho * (1 + 1e-6) or "a-posteriori" in lv.message


def test_long_multiplier_bases_keep_the_level_invariants(openloop):
    """Multiplier degrees 4..10 on a degree-12 dV: never nan, never above ρ* (issue 16)."""
    p, phi, ts, _, _ = openloop
    c = taylor_coefficients(lambda y: exact_poincare_map(ts + y, phi, p).theta_dot_next - ts, 6)
    dv = dt_dv(1.7, recentre_map(c)[0])  # degree 12
    rho_star = _grid_level(1.7, dv)  # independent of numpy's roots
    for m in (4, 6, 8, 10):
        _assert_level_invariants(roa_level(1.7, dv, multiplier_degree=m), rho_star)
    dflt = roa_level(1.7, dv)  # default degree 4 on the scaled variable: the SDP is exact
    assert dflt.status == "optimal" and dflt.rho_sos == pytest.approx(dflt.exact_rho, rel=1e-6)


def test_sdp_overshoot_and_failure_are_capped_by_the_roots(monkeypatch):
    """An SDP value above ρ*, or a failed SDP, still reports ρ* (injected solver results)."""
    import rimless_jax.analysis.level_set as sr
    from rimless_jax.sos.solve import result_of

    dv = npoly.polymul([0, 0, 1.0], [-1.0, 0.3, -0.2, 0.1, 0.05])  # y² q, real roots -3.82 and 1.80
    exact = sr.exact_level(2.0, dv)[0]
    grid = _grid_level(2.0, dv)
    ok = result_of("optimal", 0.0, 0.0)
    monkeypatch.setattr(sr, "_solve_scaled_program", lambda d, s, m: (ok, 1.01, None))  # ρ_z = 1.01: 2 % over
    over = roa_level(2.0, dv, multiplier_degree=4)
    assert over.status == "unverified" and over.rho_sos == pytest.approx(1.01 * exact, rel=1e-9)
    _assert_level_invariants(over, grid)
    for failed in ("solver_error", "infeasible"):
        bad = result_of(failed, None, 0.0, "injected")
        monkeypatch.setattr(sr, "_solve_scaled_program", lambda d, s, m, b=bad: (b, float("nan"), None))
        lv = roa_level(2.0, dv, multiplier_degree=4)
        assert "not confirmed by the SDP" in lv.message
        _assert_level_invariants(lv, grid)
        # the default degree retries lower multiplier degrees and still never reports nan
        _assert_level_invariants(roa_level(2.0, dv), grid)


def test_certificate_check_catches_odd_tails_and_dips():
    poly = lambda c: Poly(np.arange(len(c)).reshape(-1, 1), np.asarray(c, float))
    assert certificate_holds(poly([0, 0, 1.0, 0, 1.0]), 1.0)  # y² + y⁴ ≥ 0
    assert not certificate_holds(poly([0, 0, 1.0, 0, 1.0, -1e-6]), 1.0)  # odd degree: → −∞ as y → ∞
    assert not certificate_holds(poly([0, 0, 1.0, 0, -1.0]), 1.0)  # negative leading coefficient
    assert not certificate_holds(poly([1.0, 0, -2.001, 0, 1.0]), 1.0)  # (y² − 1)² − 0.001 y²: dips < 0
    # odd-degree dV: the default multiplier degree keeps deg F even, and the SDP stays exact
    dv = npoly.polymul([0, 0, 1.0], [-1.0, 0.3, -0.2, 0.1, -0.05, -0.02])  # y² q, deg 7
    lv = roa_level(1.0, dv)
    assert lv.status == "optimal" and lv.rho_sos == pytest.approx(lv.exact_rho, rel=1e-6)
    assert lv.exact_rho == pytest.approx(_grid_level(1.0, dv), rel=1e-4)


def test_ct_tube_is_one_level_with_impact_and_clip_checked(ct_design, ct_fam):
    from rimless_jax.control import CTTorso
    from rimless_jax.simulate.systems import ReducedSystem

    tube = ct_tube(ct_design, ct_fam)
    d = ct_design
    assert 0 < tube.rho <= min(lv.rho for lv in ct_fam.levels) and tube.impact_ok
    assert tube.rho == min(tube.caps.values())
    np.testing.assert_allclose(tube.p * tube.half_width**2, tube.rho, rtol=1e-12)  # one level of V
    # independent impact check through the hybrid system's own impact with the clipped policy
    sysm, a = ReducedSystem(d.params, CTTorso(d)), float(d.params.alpha)

    @jax.jit
    def impact_check(s, rho):  # pre-impact slice |y| < √(ρ/p(−α)) through the system's impact
        ys = s * jnp.sqrt(rho / d.p_at(-a))
        xp = jax.vmap(lambda y: sysm.impact(jnp.stack([-a + 0 * y, d.nominal_theta_dot(-a) + y]), None))(ys)
        return xp, d.p_at(a) * (xp[:, 1] - d.nominal_theta_dot(a)) ** 2

    xp, vp = impact_check(jnp.linspace(-1, 1, 201), tube.rho)
    np.testing.assert_allclose(xp[:, 0], a, rtol=1e-15)
    assert np.all(np.asarray(vp) < tube.rho)

    @jax.jit
    def laws(th, y):  # inside the tube the clip is inactive: the running law equals SOS's unclipped one
        x = jnp.stack([th, d.nominal_theta_dot(th) + y], 1)
        return jax.vmap(lambda v: CTTorso(d)(v, None))(x), jax.vmap(d.phi_ref)(x), x

    run, ref, x = laws(jnp.repeat(tube.theta, 2), jnp.asarray(tube.intervals.ravel()))
    np.testing.assert_allclose(run, ref, rtol=0, atol=1e-14)
    assert np.all(x[:, 1] < 0)


def test_failed_and_edge_programs_are_statuses():
    assert roa_level(1.0, [0, 0, 0.5, 1.0]).status == "unstable"  # dV > 0 near 0
    assert roa_level(1.0, [0, 0, -1.0, np.nan]).status == "invalid"
    assert roa_level(1.0, [0.1, 0, -1.0, 0.2]).status == "invalid"  # not centred
    assert roa_level(-1.0, [0, 0, -1.0, 0.2]).status == "invalid"  # p <= 0
    lv = roa_level(1.0, [0, 0, -1.0, 0.0, -1.0])  # q = −1 − y²: no real root
    assert lv.status == "unbounded" and math.isinf(lv.rho) and math.isinf(lv.exact_rho)
    lv = roa_level(1.0, [0, 0, -1.0, 0.5, -0.2])
    assert lv.ok and lv.within(-0.3, 5.0).half_width == pytest.approx(0.3)


# ------------------------------------------------------------------------------------ empirical
def test_closed_form_engine_matches_integrated_rollout(openloop):
    p, phi, ts, eng, _ = openloop
    rng = np.random.default_rng(1)
    a = p.alpha
    rows = np.stack([rng.uniform(-a, a, 16), rng.uniform(-3.5, 1.5, 16)], 1)
    rows[:3] = [[0.0, 0.9], [0.2, -0.3], [-0.1, 0.4]]  # backward starts and stalls
    cf = ClosedFormEngine(p, ConstantTorso(phi), ts, jnp.asarray(0.05), n_steps=4)
    ig = IntegratedEngine(reduced_system(phi, p), ts, jnp.asarray(0.05), phi, n_steps=4)
    x, y = evaluate(cf, rows), evaluate(ig, rows)
    np.testing.assert_array_equal(x.status, y.status)
    np.testing.assert_array_equal(x.steps, y.steps)
    ok = x.status == Status.WALKING
    np.testing.assert_allclose(x.error[ok], y.error[ok], atol=1e-7)
    assert len(set(x.status.tolist())) >= 2  # the batch exercises failures too


def _rows():
    rng = np.random.default_rng(0)
    return np.stack([rng.uniform(-0.3, 0.3, 101), rng.uniform(-4, 2, 101)], 1)


def test_chunking_invariance(openloop):
    eng = openloop[3]
    a, b = evaluate(eng, _rows(), chunk_size=7), evaluate(eng, _rows(), chunk_size=1000)
    for f in ("status", "steps", "recovered"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    np.testing.assert_allclose(a.error, b.error, rtol=0, atol=1e-13)


def _affine_row(x, a):
    return a * x[0] + jnp.sin(x[1])


def test_small_batches_share_one_compiled_program():
    """Batches of 1 to MIN_CHUNK rows run one padded program (no compile after the first), and
    each gets exactly its own rows' values."""
    import jax.monitoring as mon

    from rimless_jax.analysis.batch import MIN_CHUNK, batch_apply

    compiles = []

    def listen(event, duration, **kw):
        if event.endswith("backend_compile_duration"):
            compiles.append(duration)

    mon.register_event_duration_secs_listener(listen)
    try:
        rng = np.random.default_rng(4)
        for n in (1, 5, MIN_CHUNK, 3):
            xs = rng.normal(size=(n, 2))
            out = batch_apply(_affine_row, xs, (jnp.asarray(0.5),))
            np.testing.assert_allclose(out, 0.5 * xs[:, 0] + np.sin(xs[:, 1]), rtol=0, atol=1e-15)
            if n == 1:
                assert compiles  # the first call compiles (the listener hears it) ...
                compiles.clear()
        assert not compiles  # ... and no later one
        batch_apply(_affine_row, rng.normal(size=(MIN_CHUNK + 1, 2)), (jnp.asarray(0.5),))
        assert compiles  # a larger batch is a program of its own
    finally:
        mon.unregister_event_duration_listener(listen)


def test_sharded_two_devices_equals_unsharded(openloop, tmp_path):
    code = textwrap.dedent(f"""
        import math, jax, jax.numpy as jnp, numpy as np, rimless_jax
        from rimless_jax.analysis.empirical import ClosedFormEngine, evaluate
        from rimless_jax.model import WheelParams
        from rimless_jax.poincare import exact_limit_cycle
        from rimless_jax.simulate import ConstantTorso
        assert len(jax.devices()) == 2, jax.devices()
        p = WheelParams(); phi = jnp.asarray({PHI!r})
        ts = exact_limit_cycle(phi, p).theta_dot
        eng = ClosedFormEngine(p, ConstantTorso(phi), ts, jnp.asarray(0.05), n_steps=25)
        rng = np.random.default_rng(0)
        rows = np.stack([rng.uniform(-0.3, 0.3, 101), rng.uniform(-4, 2, 101)], 1)
        o = evaluate(eng, rows, chunk_size=30)
        # the integrated engine too (diffrax, events): 13 rows in chunks of 8, padded per device
        from rimless_jax.analysis.empirical import IntegratedEngine
        from rimless_jax.simulate import reduced_system
        ig = IntegratedEngine(reduced_system(phi, p), ts, jnp.asarray(0.05), phi, n_steps=4)
        g = evaluate(ig, np.asarray({_integrated_rows().tolist()!r}), chunk_size=8)
        np.savez(r"{tmp_path / 'sharded.npz'}", status=o.status, steps=o.steps, error=o.error,
                 ig_status=g.status, ig_steps=g.steps, ig_error=g.error)
    """)
    env = dict(os.environ, XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")  # the parent's XLA flags too (conftest): same code generation
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=900)
    sh = np.load(tmp_path / "sharded.npz")
    un = evaluate(openloop[3], _rows(), chunk_size=30)
    np.testing.assert_array_equal(sh["status"], un.status)
    np.testing.assert_array_equal(sh["steps"], un.steps)
    np.testing.assert_allclose(sh["error"], un.error, rtol=0, atol=1e-13)
    p, phi, ts = openloop[:3]
    ig = evaluate(IntegratedEngine(reduced_system(phi, p), ts, jnp.asarray(0.05), phi, n_steps=4), _integrated_rows(),
                  chunk_size=8)
    np.testing.assert_array_equal(sh["ig_status"], ig.status)
    np.testing.assert_array_equal(sh["ig_steps"], ig.steps)
    # the partitioned program rounds differently from the one-device one at XLA's optimisation level
    # 0 (tests/conftest.py; 1.7e-12 on one row, also with 4 rows per device on both sides), and the
    # adaptive step controller carries it: 1e-10 is a tenth of the engine's own tolerance
    # (empirical.BATCH_CONFIG, rtol = atol = 1e-9); statuses and step counts stay exact
    np.testing.assert_allclose(sh["ig_error"], ig.error, rtol=0, atol=1e-10)
    assert len(set(ig.status.tolist())) >= 2  # failures in the batch too


def _integrated_rows():
    rng = np.random.default_rng(5)
    return np.stack([rng.uniform(-0.2, 0.2, 13), rng.uniform(-3.0, 1.0, 13)], 1)


@pytest.fixture(scope="module")
def emp(openloop):
    _, _, _, eng, ref = openloop
    return empirical_roa(eng, np.array([0.0, 0.1]), ref.nominal_theta_dot, np.linspace(-1.5, 1.5, 31), n_bisect=16)


def test_bisection_interval_contains_zero_and_ends_are_classified(openloop, emp):
    eng = openloop[3]
    lo, hi = emp.interval.T
    assert np.all(lo < 0) and np.all(hi > 0)
    assert emp.open_ends[:, 0].all() and not emp.open_ends[:, 1].any()  # fast side: recovers to the grid edge
    # inner ends recovered, (finite) outer ends failed, brackets narrowed to 0.1 / 2^16 rad/s
    fin = np.isfinite(emp.outer)
    for ends, want in ((emp.interval, True), (emp.outer, False)):
        th = np.broadcast_to(emp.theta[:, None], ends.shape)[fin]
        rows = np.stack([th, (emp.theta_dot_star[:, None] + ends)[fin]], 1)
        assert np.all(evaluate(eng, rows).recovered == want)
    assert np.all(np.abs(emp.outer - emp.interval)[fin] <= 0.1 / 2**16 + 1e-15)
    assert np.all(emp.interval[:, 0] == -1.5)
    # a dense-grid scan agrees with the bisected upper end at θ = 0
    star = float(emp.theta_dot_star[0])
    y = np.linspace(0, 1.5, 3001)
    rows = np.stack([np.zeros_like(y), star + y], 1)
    rec = evaluate(eng, rows).recovered
    first_fail = y[np.argmin(rec)]
    assert abs(first_fail - emp.interval[0, 1]) <= 1.5 / 3000 + 1e-9


def test_soundness_flags_unsound_estimates(emp):
    with pytest.warns(RuntimeWarning, match="UNSOUND"):
        bad = soundness(emp, [[-1.0, 5.0], [-0.1, 0.1]])
    assert not bad.sound and bad.violations and all(t == 0.0 for t, _ in bad.violations)
    good = soundness(emp, 0.5 * emp.interval, warn=False)
    assert good.sound and not good.violations
    np.testing.assert_allclose(good.conservativeness, 0.5)


# ------------------------------------------------------------------------------------ CLI
def test_roa_cli_both_controllers_against_independent_rollouts(capsys):
    """``roa --controller both``: ε_ROA from the two empirical intervals (one definition), and the
    CT interval's upper end classified right by separate rollouts on the θ engine (the study
    uses the time engine; y > −θ̇* starts roll back first, a phase the θ engine hands to the time
    engine): a start 2e-3 inside recovers, 2e-3 outside does not."""
    from rimless_jax.cli import main
    from rimless_jax.control import CTTorso, design_ct

    assert main(["roa", "--controller", "both", "--sections", "1", "--samples", "9", "--steps", "6", "--json",
                 "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    dt, ct = out["dt"], out["ct"]
    assert ct["theta"] == [0.0] and dt["theta"] == [0.0]
    assert out["epsilon_roa_empirical"] == pytest.approx(ct["empirical"][0][1] - dt["empirical"][0][1], abs=1e-15)
    p = WheelParams()
    design = design_ct(p, out["phi0"])
    assert ct["theta_dot_star"][0] == pytest.approx(float(design.theta_dot0), abs=1e-12)
    hi, conv_tol = ct["empirical"][0][1], 0.05  # the study's default convergence tolerance
    assert not ct["empirical_open_ends"][0][1]  # a real boundary inside the grid

    def recovers(y):
        r = rollout(ReducedSystem(p, CTTorso(design)), jnp.asarray([0.0, float(design.theta_dot0) + y]), 6,
                    SolverConfig(engine="theta", fallback=True))
        err = abs(float(r.steps.x_end[-1, 1]) - float(design.theta_dot0))
        return int(r.status) == Status.WALKING and err <= conv_tol

    assert recovers(hi - 2e-3) and not recovers(hi + 2e-3)
    assert_units_cover(out)


def test_cli_json_keys_and_bad_input(capsys):
    from rimless_jax.cli import main

    assert main(["roa", "--controller", "dt", "--samples", "9", "--steps", "6", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"dt", "epsilon_roa", "paper_epsilon_roa"} <= set(out)
    # a part that did not run is absent, not null; ε_ROA needs both loops, so it is null
    assert not {"ct", "full_model"} & set(out) and out["epsilon_roa"] is None
    d = out["dt"]
    assert d["theta"] == [0.0] and len(d["sos"]) == 1 and len(d["empirical"]) == 1
    assert all(len(iv) == 2 for iv in d["sos"] + d["empirical"])
    # sdp_verified: the SDP solved accurately and matched the model's roots (an inaccurate or unverified solve does not)
    assert d["sos_sdp_verified"] == [d["sos_status"][0] in ("optimal", "unbounded")]
    lo, hi = d["empirical"][0]
    assert lo < 0 < hi
    from json_units import assert_units_cover

    assert_units_cover(out)
    assert main(["roa", "--sections", "0", "--json"]) == 2
    assert "--sections" in capsys.readouterr().err
    assert main(["roa", "--samples", "2"]) == 2


def test_taylor_coefficients_by_jet_and_by_the_nested_grad_fallback_are_the_series():
    """e^x sin x (jet: every primitive has a rule) and asin(x/2) (no jet rule for asin: the
    nested-grad fallback) against their textbook series."""
    c = taylor_coefficients(lambda x: jnp.exp(x) * jnp.sin(x), 6)
    np.testing.assert_allclose(c, [0.0, 1.0, 1.0, 1 / 3, 0.0, -1 / 30, -1 / 90], atol=1e-15)
    c = taylor_coefficients(lambda x: jnp.arcsin(x / 2), 5, at=0.0)
    np.testing.assert_allclose(c, [0.0, 0.5, 0.0, 1 / 48, 0.0, 3 / 1280], atol=1e-15)


@pytest.mark.filterwarnings("ignore:UNSOUND SOS estimate")  # the DT SOS diagnostics are unsound, as reported
def test_full_model_roa_ends_are_classified_alike_by_the_theta_engine():
    """The full model under PFL tracking the DT reference (``study(full_model=True)``, time engine):
    each end of the recovered interval at θ = 0, and the first start past it (its bisection
    bracket), are classified alike by separate rollouts on the θ engine (a different integrator:
    fixed steps in θ, fallback to the time engine only for roll-back starts)."""
    from rimless_jax.control import DTTorso
    from rimless_jax.control.pfl import PFLTorque
    from rimless_jax.simulate import FullSystem

    n_samples, n_steps, n_bisect, conv_tol = 7, 5, 5, 0.05
    raw = study(WheelParams(), paper.PHI0, controllers=("dt",), n_sections=1, n_samples=n_samples, n_steps=n_steps,
                n_bisect=n_bisect, full_model=True, progress=False)
    d = raw.designs["dt"]
    full = raw.summary.full_model.dt
    assert full.dphi == [0.0, 0.05] and len(full.empirical) == 2
    system = FullSystem(d.params, PFLTorque(DTTorso(d), d.params))
    cfg = SolverConfig(engine="theta", theta_steps=64, fallback=True)
    run = eqx.filter_jit(lambda x: rollout(system, x, n_steps, cfg))
    bracket = 6.0 / (n_samples - 1) / 2**n_bisect  # grid step over [-3, 3], halved n_bisect times

    def recovers(y, dphi):
        r = run(jnp.asarray([0.0, d.phi0 + dphi, float(d.theta_dot_star) + y, 0.0]))
        err = abs(float(r.steps.x_end[-1, 2]) - float(r.steps.x_end[-2, 2]))
        return int(r.status) == Status.WALKING and err <= conv_tol

    for dphi, (lo, hi) in zip(full.dphi, full.empirical):
        assert lo < 0 < hi  # the cycle itself recovers
        assert recovers(hi, dphi) and not recovers(hi + bracket, dphi), dphi
        if lo > -3.0:  # a real lower end inside the grid
            assert recovers(lo, dphi) and not recovers(lo - bracket, dphi), dphi
