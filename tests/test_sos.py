"""SOS layer: certificates against independent truth (known SOS / non-SOS, roots, eigenvalues)."""

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rimless_jax  # noqa: F401
from rimless_jax.errors import RimlessError
from rimless_jax.sos import (
    Poly,
    matrix_s_procedure,
    newton_half_basis,
    s_procedure,
    sign_symmetries,
    solve,
    sos_constraint,
    sos_matrix_constraint,
    variables,
)


def _feasible(cons) -> str:
    return solve(cp.Problem(cp.Minimize(0), cons)).status


def test_thesis_example_is_sos_and_gram_reconstructs():
    # §2.1 example (Parrilo): 2x⁴ + 2x³y − x²y² + 5y⁴ is SOS
    x, y = variables(2)
    p = 2 * x**4 + 2 * x**3 * y - x**2 * y**2 + 5 * y**4
    cert = sos_constraint(p)
    assert {tuple(r) for r in cert.basis} == {(2, 0), (1, 1), (0, 2)}
    assert _feasible(cert.constraints) == "optimal"
    min_eig, resid = cert.check()
    assert min_eig > -1e-9 and resid < 1e-8
    (b, q), = [(b, v) for (b, _), v in zip(cert.blocks, cert.gram_values())]
    pts = np.random.default_rng(0).normal(size=(50, 2))
    z = np.prod(pts[:, None, :] ** b[None], axis=2)
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", z, q, z), p(pts), rtol=1e-6, atol=1e-8)


def test_negative_polynomial_is_infeasible_status():
    x, y = variables(2)
    p = x * x - 2 * x * y  # p(1, 1) = -1
    assert p(np.array([1.0, 1.0])) < 0
    assert _feasible(sos_constraint(p).constraints) == "infeasible"


def test_motzkin_is_nonnegative_but_not_sos():
    x, y = variables(2)
    m = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
    pts = np.random.default_rng(1).normal(size=(2000, 2)) * 2
    assert m(pts).min() >= -1e-12  # AM-GM: nonnegative everywhere
    assert {tuple(r) for r in newton_half_basis(m.exps)} == {(0, 0), (1, 1), (1, 2), (2, 1)}
    assert _feasible(sos_constraint(m).constraints) == "infeasible"


@settings(max_examples=6, deadline=None)
@given(
    st.lists(st.floats(-2.0, 2.0), min_size=2, max_size=2),
    st.floats(0.0, 1.0),
    st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=2),
)
def test_univariate_nonnegative_is_sos_and_sos_min_matches_roots(r, c, extra):
    (x,) = variables(1)
    # nonnegative quartic: (x - r1)²(x - r2)² + c  ->  SOS (univariate: nonneg <=> SOS)
    p = (x - r[0]) ** 2 * (x - r[1]) ** 2 + c
    assert _feasible(sos_constraint(p).constraints) == "optimal"
    # min of a general quartic by SOS equals the min over the real critical points
    q = p + extra[0] * x + extra[1] * x**3
    g = cp.Variable()
    res = solve(cp.Problem(cp.Maximize(g), sos_constraint(q - g).constraints))
    coeffs = [q.to_dict().get((k,), 0.0) for k in range(4, -1, -1)]
    crit = np.roots(np.polyder(coeffs))
    crit = crit[np.abs(crit.imag) < 1e-7].real
    assert res.ok and abs(res.value - np.polyval(coeffs, crit).min()) < 1e-6


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_poly_arithmetic_matches_pointwise(seed):
    rng = np.random.default_rng(seed)
    x, y, z = variables(3)
    p = rng.normal() * x * y + rng.normal() * z**2 - 1.5
    q = rng.normal() * x + y * z + rng.normal()
    pts = rng.normal(size=(20, 3))
    np.testing.assert_allclose((p * q - 2 * p + q**2)(pts), p(pts) * q(pts) - 2 * p(pts) + q(pts) ** 2, rtol=1e-10, atol=1e-12)


def test_product_of_two_symbolic_polys_is_rejected():
    (x,) = variables(1)
    a, b = cp.Variable(), cp.Variable()
    with pytest.raises(RimlessError, match="not affine"):
        _ = (x * a) * (x * b)


def test_sos_matrix_constraint_feasible_and_infeasible():
    (x,) = variables(1)
    one = Poly.constant(1.0, 1)
    good = [[x * x + 1.0, x], [x, one]]  # det = 1: PSD for all x
    bad = [[x * x, x * 2.0], [x * 2.0, one]]  # det = -3x² < 0 for x != 0
    assert _feasible(sos_matrix_constraint(good).constraints) == "optimal"
    assert _feasible(sos_matrix_constraint(bad).constraints) == "infeasible"


@pytest.mark.parametrize("symmetry", [True, False])
def test_matrix_eigenvalue_bound_is_exact(symmetry):
    # P(x) = [[1+x², x], [x, 1+x²]] has eigenvalues 1 + x² ± x: min over x is 3/4 (x = ±1/2)
    (x,) = variables(1)
    t = cp.Variable()
    p = [[x * x + 1.0 - t, x], [x, x * x + 1.0 - t]]
    cert = matrix_s_procedure(p, symmetry=symmetry)
    res = solve(cp.Problem(cp.Maximize(t), cert.constraints))
    assert res.ok and abs(res.value - 0.75) < 1e-6


def test_s_procedure_on_circle_with_inequality():
    # min x on {x² + y² = 1, y >= 1/2} is -√3/2: needs the equality (free) and inequality (SOS)
    x, y = variables(2)
    t = cp.Variable()
    cert = s_procedure(x - t, [x * x + y * y - 1.0], [y - 0.5], degree=2)
    res = solve(cp.Problem(cp.Maximize(t), cert.constraints))
    assert res.ok and abs(res.value + np.sqrt(3) / 2) < 1e-6
    # dropping the inequality gives the circle minimum -1: the multiplier mattered
    res2 = solve(cp.Problem(cp.Maximize(t), s_procedure(x - t, [x * x + y * y - 1.0]).constraints))
    assert res2.ok and abs(res2.value + 1.0) < 1e-6


def test_sign_symmetries_detects_even_polynomials():
    x, y = variables(2)
    assert {tuple(s) for s in sign_symmetries((x * x + y**4).exps)} == {(1, 0), (0, 1), (1, 1)}
    assert {tuple(s) for s in sign_symmetries((x * y + 1.0).exps)} == {(1, 1)}
    assert len(sign_symmetries((x + y * y).exps)) == 1  # only y -> -y


def test_empty_gram_basis_gives_infeasible_status_not_a_crash():
    """An odd-degree numeric polynomial has no Gram basis: reported as infeasible."""
    import cvxpy as cp

    from rimless_jax.sos import solve, sos_constraint, variables

    (x,) = variables(1)
    for p in (x, x**3):
        cert = sos_constraint(p)
        assert solve(cp.Problem(cp.Minimize(0), cert.constraints)).status == "infeasible"


class _FakeProblem:
    """A stand-in for ``cp.Problem``: ``solve`` sets cvxpy's status word (or raises)."""

    def __init__(self, status: str, value: float | None = 1.5, raises: bool = False):
        self._set, self.value, self.raises, self.status = status, value, raises, None

    def solve(self, **options):
        if self.raises:
            raise cp.error.SolverError("Clarabel gave up")
        self.status = self._set


@pytest.mark.parametrize("word, solved, accurate", [
    ("optimal", True, True),
    ("optimal_inaccurate", True, False),
    ("infeasible", False, True),
    ("infeasible_inaccurate", False, False),
    ("unbounded", False, True),
    ("unbounded_inaccurate", False, False),
])
def test_each_cvxpy_status_is_its_own_word(word, solved, accurate, caplog):
    from rimless_jax.results import to_jsonable
    from rimless_jax.status import SolveStatus

    res = solve(_FakeProblem(word))
    assert res.status == SolveStatus(word) and to_jsonable(res)["status"] == word
    assert (res.solved, res.accurate, res.ok) == (solved, accurate, word == "optimal")
    assert res.value == (1.5 if solved else None)
    assert (res.message == "") == (word == "optimal")
    # an inaccurate outcome is logged with its reason, not only flagged
    assert any(word in r.getMessage() for r in caplog.records) == (not accurate)


def test_unlisted_status_and_raising_solver_are_solver_errors():
    from rimless_jax.status import SolveStatus

    limit = solve(_FakeProblem("user_limit"))
    assert limit.status == SolveStatus.SOLVER_ERROR and "user_limit" in limit.message and limit.value is None
    raised = solve(_FakeProblem("optimal", raises=True))
    assert raised.status == SolveStatus.SOLVER_ERROR and "Clarabel gave up" in raised.message
    assert not (raised.solved or raised.accurate)


def test_inaccurate_level_set_is_reported_and_not_sdp_verified(inaccurate_solves):
    """An inaccurate SDP keeps its level but is not SDP-verified: status, ``ok``, ``sdp_verified`` and JSON say so."""
    from rimless_jax.analysis import level_set
    from rimless_jax.analysis.dt_certificate import dt_roa
    from rimless_jax.results import to_jsonable
    from rimless_jax.status import LevelStatus

    dv = np.array([0.0, 0.0, -1.0, 0.0, 1.0])  # dV = y²(y² − 1): ρ* = 1 for V = y²
    amap = [0.0, 0.5, 0.3]  # y_next = 0.5 y + 0.3 y²
    exact = level_set.roa_level(1.0, dv)
    assert exact.status == LevelStatus.OPTIMAL and exact.ok and dt_roa(2.0, amap).sdp_verified
    inaccurate_solves(level_set)
    lv = level_set.roa_level(1.0, dv)
    assert lv.status == LevelStatus.OPTIMAL_INACCURATE and not lv.ok and "inaccurate" in lv.message
    assert lv.rho == pytest.approx(exact.rho, rel=1e-6)
    assert to_jsonable(lv)["status"] == "optimal_inaccurate"
    capped = lv.within(-0.5, 2.0)  # the domain cap applies to an inaccurate level too
    assert capped.status == LevelStatus.OPTIMAL_INACCURATE and capped.rho == pytest.approx(0.25)
    est = dt_roa(2.0, amap)
    assert est.level.status == LevelStatus.OPTIMAL_INACCURATE and not est.sdp_verified


def test_an_unstable_map_is_not_sdp_verified():
    """|μ| > 1: ρ = 0 is decided before any SDP, so nothing was verified (issue 15 review)."""
    from rimless_jax.analysis.dt_certificate import dt_roa
    from rimless_jax.status import LevelStatus

    est = dt_roa(1.0, [0.0, 1.2, 0.1])
    assert est.level.status == LevelStatus.UNSTABLE and est.level.ok and not est.sdp_verified
