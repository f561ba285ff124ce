"""Controllers tuned by gradient (``analysis.controller_tuning``): each claim against an independent truth.

* the DT and CT surrogates' forward-mode gradients against central differences of their values;
* the surrogate's τ → 0 limit against the exact engine's classification of the same starts;
* the exact DT measure against a bisection written here on a host loop of the closed-form steps;
* the tuning result against those numbers (its verdict is the numbers' verdict), and against the
  roll-back bound every DT gain obeys (checked on the closed-form step);
* the CT roll-back pass at k ≡ 0 (a constant torso) against the closed form's roll-back limit
  and energy conservation;
* the CLI's JSON against the API, and bad input.
"""

from __future__ import annotations

import dataclasses
import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax.analysis.controller_tuning import (
    CTSoftRecovery, ct_problem, dt_problem, dt_roll_back_bound, gradient_check, surrogate_gradient, tune,
)
from rimless_jax.control.torso_range import PHI_EPS
from rimless_jax.errors import RimlessError
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare.exact import exact_poincare_map, exact_step_from_state, exact_step_margins
from rimless_jax.status import Status

N_STEPS = 15


@pytest.fixture(scope="module")
def dtp():
    return dt_problem(WheelParams(), paper.PHI0, n_steps=N_STEPS)


@pytest.fixture(scope="module")
def tuned(dtp):
    return tune(dtp, iterations=5, learning_rate=0.02)


@eqx.filter_jit
def _recovers(ys, K, s):
    """The DT loop from (0, θ̇* + y) for each y: hard clip, closed-form steps, the recovery rule
    (every step walks, |θ̇_N − θ̇*| ≤ conv_tol) — written here, not the library's engine."""
    p, ts = s.params, s.theta_dot_star
    phi = lambda v: jnp.clip(s.phi0 + K * (v - ts), p.slope + PHI_EPS, p.slope + jnp.pi / 2 - PHI_EPS)

    def one(y):
        v, st = exact_step_from_state(0.0, ts + y, phi(ts + y), p)

        def body(c, _):
            v, ok = c
            e = exact_poincare_map(v, phi(v), p)
            return (jnp.where(ok, e.theta_dot_next, v), ok & (e.status == Status.WALKING)), None

        (v, ok), _ = jax.lax.scan(body, (v, st == Status.WALKING), None, length=s.n_steps - 1)
        return ok & (jnp.abs(v - ts) <= s.conv_tol)

    return jax.vmap(one)(ys)


def _recovered(ys, K, s) -> np.ndarray:
    """:func:`_recovers` on batches of 256 (padded): one compiled program for every call here."""
    ys = np.asarray(ys, float)
    pad = np.zeros(256)
    pad[: ys.size] = ys
    return np.asarray(_recovers(jnp.asarray(pad), jnp.asarray(K, jnp.float64), s))[: ys.size]


def _upper_end(K, s) -> float:
    """The first failure above y = 0 on a grid of 256 points over [0, 3], then three times on a grid
    of 256 points across the bracket it found (a bracket of 3/255⁴ ≈ 7e-10 rad/s)."""
    a, b = 0.0, 3.0
    for _ in range(4):
        grid = np.linspace(a, b, 256)
        ok = _recovered(grid, K, s)
        assert ok[0] and not ok.all()
        j = int(np.argmin(ok))
        a, b = grid[j - 1], grid[j]
    return float(a)


def test_dt_surrogate_gradient_matches_central_differences(dtp):
    h = 1e-5
    for K in (float(dtp.x0[0]), 0.6, 0.74):  # the DLQR gain, near the optimum, on the cliff beyond it
        _, g = surrogate_gradient(dtp, [K])
        fd = (surrogate_gradient(dtp, [K + h])[0] - surrogate_gradient(dtp, [K - h])[0]) / (2 * h)
        assert abs(float(g[0]) - fd) <= 1e-6 * max(abs(fd), 1e-3), (K, float(g[0]), fd)


def test_ct_surrogate_gradient_matches_central_differences():
    """The CT surrogate's forward-mode gradient (through the θ-domain roll-back and the θ engine's
    rollout) against central differences of its value, at the LQR design and off it."""
    ctp = ct_problem(WheelParams(), paper.PHI0, n_steps=6, n_starts=4, n_coefficients=2)
    for x in (np.zeros(2), np.array([0.05, -0.03])):
        r = gradient_check(ctp, x, step=1e-5)
        assert np.max(np.abs(r["gradient"])) > 1e-4  # the coefficients act on the surrogate here
        assert r["relative_error"] <= 1e-6, (x, r)


def test_sharp_surrogate_is_the_exact_recovered_fraction(dtp):
    """τ, τ_c, clip corner → 0: S → the fraction of the starts that the host loop recovers (a
    mismatch of one start would move S by 1/M)."""
    s = eqx.tree_at(lambda t: (t.tau, t.tau_conv, t.phi_width), dtp.surrogate,
                    (jnp.asarray(1e-6, jnp.float64), jnp.asarray(1e-6, jnp.float64), jnp.asarray(1e-9, jnp.float64)))
    sharp = dataclasses.replace(dtp, surrogate=s)  # the same program as dtp's: only array values differ
    for K in (float(dtp.x0[0]), 0.65):
        hard = _recovered(s.starts, K, s)
        assert 0 < hard.mean() < 1
        assert abs(surrogate_gradient(sharp, [K])[0] - hard.mean()) < 0.1 / hard.size


def test_exact_dt_measure_matches_a_bisection_on_the_closed_form_loop(dtp):
    for K in (float(dtp.x0[0]), 0.65):
        m = dtp.measure(np.array([K]))
        assert m.open_ends == (True, False)  # faster starts recover to the grid's edge
        assert abs(m.value - _upper_end(K, dtp.surrogate)) <= m.resolution + 1e-6


def test_tuned_dt_report_is_the_numbers_verdict(dtp, tuned):
    r = tuned
    assert r.iterations == 5 and len(r.surrogate_history) == 6
    assert r.surrogate_after == max(r.surrogate_history) >= r.surrogate_before
    assert r.parameters_before[0] == dtp.x0[0] and r.parameter_history[0, 0] == dtp.x0[0]
    for x, v in ((r.parameters_before, r.measure_before), (r.parameters_after, r.measure_after)):
        assert abs(v - _upper_end(float(x[0]), dtp.surrogate)) <= r.measure_resolution + 1e-6
    assert r.better == (r.measure_after - r.measure_before > r.measure_resolution)
    assert r.verdict == ("better" if r.better else "not better") == r.report()["verdict"]
    assert r.better  # five Adam steps from the DLQR gain already widen the interval here
    # every DT gain obeys the roll-back bound: at its φ the closed-form step from θ̇* + bound ± δ
    bound, phi = dt_roll_back_bound(dtp.surrogate.params, dtp.settings["theta_dot_star"])
    assert r.measure_after <= bound + r.measure_resolution
    ts, p = dtp.settings["theta_dot_star"], dtp.surrogate.params
    assert int(exact_step_from_state(0.0, ts + bound - 1e-6, phi, p)[1]) != Status.BACKWARD
    assert int(exact_step_from_state(0.0, ts + bound + 1e-6, phi, p)[1]) == Status.BACKWARD
    # the bound is the sup over φ: no other angle of the range rolls back later
    phis = jnp.linspace(float(p.slope) + PHI_EPS, float(p.slope) + math.pi / 2 - PHI_EPS, 41)
    back = jax.vmap(lambda ph: exact_step_margins(0.0, ts + bound + 1e-3, ph, p).back)(phis)
    assert np.all(np.asarray(back) < 0)


def test_ct_roll_back_at_constant_torso_is_the_closed_form():
    """k ≡ 0: φ = φ0 through the roll-back, so it turns before +α iff θ̇0 is below the closed form's
    limit, and comes back through θ = 0 at −θ̇0 (energy conservation)."""
    from rimless_jax.control.ct import CTDesign, CTTorso

    p = WheelParams()
    f = lambda v: jnp.asarray(v, jnp.float64)
    phi0 = f(paper.PHI0)
    z = jnp.zeros(2)  # only params, phi0, theta_dot0 and k_cheb enter the law
    d = CTDesign(params=p, phi0=phi0, theta_dot0=f(-1.0), theta=z, theta_dot_star=z, a=z, b=z, k=z, p=z + 1,
                 k_cheb=jnp.zeros(3), p_cheb=jnp.ones(1), jump=f(1.0), Q=1.0, R=1.0, periods=0)
    s = CTSoftRecovery(d, jnp.zeros(1), f(0.05), f(1.0), f(0.05), f(0.25), N_STEPS)
    lo, hi = 1e-3, 3.0  # the closed form's limit at φ0: the zero of its roll-back margin in θ̇0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(exact_step_margins(0.0, mid, phi0, p).back) > 0 else (lo, mid)
    lim = lo
    rb = eqx.filter_jit(lambda t, v: t._roll_back(CTTorso(t.design), v))
    m_in, v_in = rb(s, f(0.99 * lim))
    m_out, _ = rb(s, f(1.01 * lim))
    assert float(m_in) > 0 > float(m_out)
    m_half, v_half = rb(s, f(0.5 * lim))
    assert abs(float(v_half) + 0.5 * lim) < 1e-4 * lim and abs(float(v_in) + 0.99 * lim) < 1e-3 * lim


def test_cli_json_is_the_api_and_has_units(dtp, capsys):
    from json_units import assert_units_cover

    from rimless_jax.cli import main

    assert main(["tune", "--controller", "dt", "--steps", str(N_STEPS), "--iterations", "5", "--learning-rate", "0.02",
                 "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    api = tune(dtp, iterations=5, learning_rate=0.02)
    assert out["parameters_after"] == pytest.approx(api.parameters_after.tolist(), rel=1e-12)
    assert out["surrogate_history"] == pytest.approx(api.surrogate_history.tolist(), rel=1e-12)
    assert out["measure_after"] == pytest.approx(api.measure_after, rel=1e-12)
    assert out["verdict"] == api.verdict and out["units"]["measure_after"] == "rad/s"
    assert_units_cover(out)


def test_bad_input_is_a_clear_error(dtp, capsys):
    from rimless_jax.cli import main

    for kw, name in ((dict(iterations=0), "iterations"), (dict(iterations=2.5), "iterations"),
                     (dict(learning_rate=float("nan")), "learning_rate"), (dict(learning_rate=-1.0), "learning_rate")):
        with pytest.raises(RimlessError, match=name):
            tune(dtp, **kw)
    for kw, name in ((dict(window=(float("nan"), 1.0)), "window"), (dict(n_steps=1), "n_steps"),
                     (dict(tau=0.0), "tau"), (dict(conv_tol=float("inf")), "conv_tol"),
                     (dict(y_range=(0.5, 3.0)), "y_range"), (dict(n_starts=1), "n_starts")):
        with pytest.raises(RimlessError, match=name):
            dt_problem(WheelParams(), paper.PHI0, **kw)
    with pytest.raises(RimlessError, match="n_coefficients"):
        ct_problem(WheelParams(), paper.PHI0, n_coefficients=0)  # refused before the CT design
    for argv in (["tune", "--controller", "pid"], ["tune", "--controller", "dt", "--iterations", "0"],
                 ["tune", "--controller", "dt", "--learning-rate", "nan"], ["tune", "--controller", "dt", "--steps", "1"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("rimless-jax tune: error:") and "\n" not in err, argv
