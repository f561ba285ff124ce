"""The pieces of ``analysis.validated_full`` that need no closed loop: the torso error's closed form
in each of its three cases against scipy's integration of ë = −k_p e − k_d ė, and the proven
spectral-norm bound of an interval matrix against numpy. (The proof itself is tested against the
time engine in tests/test_full_roa.py.)"""

import numpy as np
import pytest
from flint import arb, arb_mat
from scipy.integrate import solve_ivp

from rimless_jax.analysis.validated_full import ArbFullDT, _norm2_upper, _positive_definite, _torso_error


def _gains(kp, kd):
    one = arb(1)
    return ArbFullDT(l1=one, l2=one, m1=one, m2=one, I1=one, I2=one, g=one, gamma=arb(0), alpha=one, K=one,
                     phi0=one, theta_dot_star=-one, clip_lo=arb(0), clip_hi=one, kp=arb(kp), kd=arb(kd))


@pytest.mark.parametrize("kp, kd", [(100.0, 20.0), (50.0, 20.0), (200.0, 20.0), (30.0, 4.0)])
def test_torso_error_closed_form_is_the_integrated_linear_ode(kp, kd):
    """δ = k_d²/4 − k_p = 0 (the default double pole), > 0 (overdamped), < 0 (two underdamped cases)."""
    w = _gains(kp, kd)
    e0, ed0 = 0.03, -0.4
    ts = np.array([0.0, 0.05, 0.2, 0.45])
    ref = solve_ivp(lambda t, x: [x[1], -kp * x[0] - kd * x[1]], (0, ts[-1]), [e0, ed0], method="DOP853",
                    rtol=1e-13, atol=1e-15, t_eval=ts).y
    for k, t in enumerate(ts):
        e, ed = _torso_error(arb(float(t)), arb(e0), arb(ed0), w)
        assert float(e.rad()) < 1e-14 and float(ed.rad()) < 1e-13
        assert float(e.mid()) == pytest.approx(ref[0, k], abs=1e-12)
        assert float(ed.mid()) == pytest.approx(ref[1, k], abs=1e-11)


def test_spectral_norm_bound_holds_for_every_member_and_is_tight():
    rng = np.random.default_rng(4)
    for _ in range(20):
        a = rng.normal(size=(3, 3)) * 0.3
        r = np.abs(rng.normal(size=(3, 3))) * 1e-3
        m = arb_mat([[arb(float(a[i, j]), float(r[i, j])) for j in range(3)] for i in range(3)])
        n2 = np.linalg.norm(a, 2)
        q = _norm2_upper(m)
        if n2 + np.linalg.norm(r) >= 0.99:
            continue
        assert q is not None
        members = [a + r * rng.uniform(-1, 1, (3, 3)) for _ in range(200)] + [a + r, a - r]
        assert q > max(np.linalg.norm(b, 2) for b in members)
        assert q <= 1.05 * (n2 + np.linalg.norm(r)) + 1e-12
    big = arb_mat([[arb(1.2), arb(0), arb(0)], [arb(0), arb(0.1), arb(0)], [arb(0), arb(0), arb(0.1)]])
    assert _norm2_upper(big) is None  # no bound below 1 exists


def test_sylvester_criterion_on_interval_matrices():
    pd = arb_mat([[arb(2), arb(0.1), arb(0)], [arb(0.1), arb(1), arb(0)], [arb(0), arb(0), arb(0.5, 0.1)]])
    assert _positive_definite(pd)
    assert not _positive_definite(arb_mat([[arb(2), arb(0), arb(0)], [arb(0), arb(1), arb(0)],
                                           [arb(0), arb(0), arb(-1e-3)]]))
    # a member of the interval is singular: not proven
    assert not _positive_definite(arb_mat([[arb(1), arb(0), arb(0)], [arb(0), arb(1), arb(0)],
                                           [arb(0), arb(0), arb(0.05, 0.1)]]))


@pytest.mark.parametrize("kw, name", [
    (dict(rho_start=float("nan")), "rho_start"), (dict(rho_start=-1.0), "rho_start"), (dict(rho_start="1"), "rho_start"),
    (dict(n_steps=0), "n_steps"), (dict(n_steps=2.5), "n_steps"), (dict(split=0), "split"),
    (dict(bisections=-1), "bisections"), (dict(shape_rate=1.0), "shape_rate"), (dict(shape_rate=float("inf")), "shape_rate"),
])
def test_certify_full_refuses_bad_arguments_by_name(kw, name):
    """Checked before any work (so no loop is needed to see the refusal)."""
    from rimless_jax.analysis.validated_full import certify_full
    from rimless_jax.errors import RimlessError

    with pytest.raises(RimlessError, match=name):
        certify_full(None, **kw)


@pytest.mark.parametrize("bad", [-1, 1.5, "4", True])
def test_study_refuses_a_bad_section_count(bad):
    from rimless_jax.analysis.study import study
    from rimless_jax.errors import RimlessError
    from rimless_jax.model import WheelParams

    with pytest.raises(RimlessError, match="ct_certificate_sections"):
        study(WheelParams(), None, ct_certificate_sections=bad)
