"""Manipulator design (thesis ch. 3): Table 3.3, sampled verification, gradient cross-check."""

import argparse
import io
import json
from contextlib import redirect_stdout

import numpy as np
import pytest

import rimless_jax  # noqa: F401
from rimless_jax.errors import RimlessError
from rimless_jax.manipulator import (
    DesignBounds,
    DesignCertifier,
    Designer,
    DesignProgram,
    Masses,
    Workspace,
    gamma_schedule,
    gdi_mass_dependence,
    gradient_design,
    manipulability_poly,
    optimal_design,
    sampled_metrics,
    table_3_3,
    verify_certificate,
)
from rimless_jax.cli import manipulator as cli
from rimless_jax.manipulator.kinematics import manipulability_numeric


@pytest.fixture(scope="module")
def designer():
    return Designer()


@pytest.fixture(scope="module")
def table(designer):
    return table_3_3(designer)


def test_table_3_3_kinematic(table):
    k = table["kinematic"]
    assert k.l1 == pytest.approx(0.22361, abs=1e-5) and k.l2 == pytest.approx(0.22361, abs=1e-5)
    # equal links: λ = l²(1 ± |cos δ|), worst at |cos δ| = ε  ->  GII = √((1-ε)/(1+ε)) = 1/√3
    assert k.GII == pytest.approx(1 / np.sqrt(3), abs=1e-6)
    assert k.GII == pytest.approx(0.57735, abs=5e-6)
    assert k.GDI == pytest.approx(0.89354, abs=5e-6)


def test_table_3_3_dynamic(table):
    d = table["dynamic"]
    assert d.l1 == pytest.approx(0.1, abs=1e-6) and d.l2 == pytest.approx(0.3, abs=1e-6)
    assert d.GII == pytest.approx(0.28021, abs=5e-6)
    assert d.GDI == pytest.approx(0.95012, abs=5e-6)


def test_certificates_valid_and_tight_on_samples(table):
    for r in table.values():
        assert r.valid and r.tight and r.loose == ()
        assert abs(r.gap_GII) < 1e-3 and abs(r.gap_GDI) < 1e-3
        assert r.residual < 1e-6 and r.accurate
        # GDI bound chain (3.3): 1/(1 + tr H) <= GDI
        assert r.GDI_trace <= r.GDI + 1e-12


def test_random_workspace_samples_never_beat_certificate(table):
    # independent of the grid: uniform angles, filtered by the constraint polynomials of G
    ws = Workspace()
    rng = np.random.default_rng(3)
    th1, th2 = rng.uniform(-np.pi, np.pi, size=(2, 200_000))
    keep = ws.contains(th1, th2)
    assert keep.sum() > 10_000
    for r in table.values():
        m = np.linalg.eigvalsh(np.asarray(manipulability_numeric(th1[keep], th2[keep], r.l1, r.l2)))
        assert m[:, 1].max() <= r.s + 1e-8 and m[:, 0].min() >= r.t - 1e-8
        assert np.sqrt(m[:, 0] / m[:, 1]).min() >= r.GII - 1e-8


def test_loose_bound_is_reported_not_hidden():
    # degree-2 certificates cannot see |cos δ| <= ε: t = 0, so GII = 0 is loose
    cert = DesignCertifier(degree=2).certify(0.1, 0.3)
    ver = verify_certificate(cert, 0.1, 0.3)
    assert ver.valid and not ver.tight and "GII" in ver.loose and ver.gap_gii > 0.2


def test_elbow_out_rows_give_same_optima():
    for gamma, (l1, l2) in ((0.0, (0.22361, 0.22361)), (1.0, (0.1, 0.3))):
        r = optimal_design(gamma, elbow_out=True, n_samples=81)
        assert (r.l1, r.l2) == pytest.approx((l1, l2), abs=1e-5) and r.tight


def test_polynomial_manipulability_matches_trig():
    rng = np.random.default_rng(0)
    th = rng.uniform(-np.pi, np.pi, size=(30, 2))
    pts = np.stack([np.cos(th[:, 0]), np.sin(th[:, 0]), np.cos(th[:, 1]), np.sin(th[:, 1])], 1)
    mp = manipulability_poly(0.04, 0.09)
    m = np.asarray(manipulability_numeric(th[:, 0], th[:, 1], 0.2, 0.3))
    for i in range(2):
        for j in range(2):
            np.testing.assert_allclose(mp[i][j](pts), m[:, i, j], atol=1e-14)


@pytest.mark.parametrize("gamma", [0.0, 0.2, 1.0])
def test_gradient_cross_check_same_optimum(designer, gamma):
    sos = designer.design(gamma)
    grad = gradient_design(gamma, n=21, steps=2000)
    assert (grad.l1, grad.l2) == pytest.approx((sos.l1, sos.l2), abs=2e-4)


def test_pareto_front_is_monotone(designer):
    front = designer.pareto(9)
    p = front.points
    assert np.all(np.diff(p[:, 0]) <= 1e-7) and np.all(np.diff(p[:, 1]) >= -1e-7)
    assert all(d.tight and d.valid for d in front.designs)
    assert 0 < front.tradeoff_index() < 8


def test_gamma_schedule():
    g = gamma_schedule(101)
    assert len(g) == 101 and g[0] == 0.0 and g[-1] == 1.0 and np.all(np.diff(g) > 0)
    assert np.sum(g <= 0.5) == 81
    np.testing.assert_allclose(np.cbrt(2 * g[:81]), np.linspace(0, 1, 81), atol=1e-12)
    with pytest.raises(RimlessError, match="pareto points"):
        gamma_schedule(1)


def test_infeasible_bounds_give_status_and_error():
    bad = DesignBounds(l_max=0.3, sum_sq_min=0.5, sum_sq_max=0.6)  # 2·0.3² = 0.18 < 0.5
    assert not bad.consistent()
    assert DesignProgram(bad).solve(0.5).status == "infeasible"
    with pytest.raises(RimlessError, match="infeasible.*sum_sq_min"):
        optimal_design(0.5, bounds=bad)
    crossed = DesignBounds(sum_sq_min=0.2, sum_sq_max=0.1)
    assert DesignProgram(crossed).solve(0.0).status == "infeasible"


def test_bad_inputs_raise():
    with pytest.raises(RimlessError, match="eps"):
        Workspace(eps=1.5)
    with pytest.raises(RimlessError, match="m1"):
        Masses(m1=-1.0)
    with pytest.raises(RimlessError, match="l_min"):
        DesignBounds(l_min=0.0)
    with pytest.raises(RimlessError, match="gamma"):
        Designer().design(1.5)


def test_gdi_mass_dependence_matches_samples(table):
    d = table["dynamic"]
    dep = gdi_mass_dependence(d.l1, d.l2)
    assert dep.GDI == pytest.approx(d.GDI, abs=1e-7)
    # finite differences of the *sampled* GDI (independent of the closed form)
    for name in ("m1", "m2", "I1", "I2"):
        base = Masses()
        h = 1e-5
        up = Masses(**{**base.__dict__, name: getattr(base, name) + h})
        fd = (sampled_metrics(d.l1, d.l2, up, n=41).gdi - sampled_metrics(d.l1, d.l2, base, n=41).gdi) / h
        assert getattr(dep, f"dGDI_d{name}") == pytest.approx(fd, rel=1e-3, abs=1e-6)


def test_cli_json():
    ap = argparse.ArgumentParser()
    cli.register(ap.add_subparsers(dest="command"))
    args = ap.parse_args(["manipulator", "--pareto", "3", "--json"])
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert args.func(args) == 0
    out = json.loads(buf.getvalue())
    assert set(out) == {"kinematic", "dynamic", "pareto", "seconds", "loose_or_invalid", "inaccurate", "units"}
    assert out["units"]["GII"] == "1" and out["units"]["seconds"] == "s"
    assert len(out["pareto"]) == 3 and out["kinematic"]["GII"] == pytest.approx(0.57735, abs=5e-6)
    assert out["dynamic"]["l1"] == pytest.approx(0.1, abs=1e-6)
    bad = ap.parse_args(["manipulator", "--pareto", "1"])
    with pytest.raises(RimlessError):
        bad.func(bad)


def test_too_low_degree_is_named_not_blamed_on_the_bounds():
    import pytest

    from rimless_jax import RimlessError
    from rimless_jax.manipulator.api import Designer

    with pytest.raises(RimlessError, match="certificate degree 0 is too low"):
        Designer(degree=0).design(0.0)


def test_cli_json_reports_the_sampling_verdict(capsys):
    import json

    from rimless_jax.cli import main

    assert main(["manipulator", "--pareto", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["pareto"]) == 5 and out["loose_or_invalid"] == [] and out["inaccurate"] == []
    for key in ("kinematic", "dynamic"):
        assert out[key]["valid"] and out[key]["tight"] and out[key]["loose"] == [] and out[key]["accurate"] is True
    assert abs(out["kinematic"]["GII"] - 3 ** -0.5) < 1e-6


def test_inaccurate_solve_is_flagged_in_the_design_and_its_json(designer, inaccurate_solves):
    from rimless_jax.manipulator import program
    from rimless_jax.results import to_jsonable

    inaccurate_solves(program)
    cert = designer.certifier.certify(0.1, 0.3)
    assert cert.status == "optimal_inaccurate" and not cert.accurate and cert.gii is not None
    res = designer.design(0.0)  # an inaccurate optimum keeps its design, flagged
    assert res.accurate is False and res.report()["accurate"] is False
    assert to_jsonable(res)["accurate"] is False and res.to_dict()["accurate"] is False
    assert res.GII == pytest.approx(1 / np.sqrt(3), abs=1e-6)  # same numbers, only the flag differs
