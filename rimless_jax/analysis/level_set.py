"""The largest SOS level set of a quadratic V on one section: one SDP, checked against the roots
(paper §3.4, eq. 12; thesis §2.3.3).

For V(y) = p y² and a polynomial decrease dV(y) = y² q(y) (DT map or CT Lie derivative) the
certificate is

    maximise ρ   s.t.   F(y) = y² (V(y) − ρ) + λ(y) dV(y)  is SOS,   λ free,

one SDP (eq. 12 as printed is infeasible at y = 0). In one variable its optimum is exactly
ρ* = p · min{r² : q(r) = 0, r real} (:func:`exact_level`), so the reported level is
min(ρ_SOS, ρ*). Failed programs are :class:`~rimless_jax.status.LevelStatus` members, never
exceptions.

Decision (inaccurate solves). An SDP that Clarabel solves but reports as inaccurate gives the
status ``OPTIMAL_INACCURATE``: ρ = min(ρ_SOS, ρ*) is still reported (after the same ρ* and
a-posteriori checks), but the level is not verified even for the polynomial model — ``LevelSet.ok`` is False, so
the flags built on it (``DTEstimate.sdp_verified``, ``CTFamily.sdp_verified``,
``CTTube.sections_sdp_verified``) are False, and :func:`roa_level` first tries lower multiplier
degrees for an accurate solve. An inaccurate infeasible/unbounded outcome is ``UNVERIFIED``
(ρ* from the roots). The sampled soundness checks (``analysis.empirical.soundness``) stay what
they are — a comparison with simulations, whatever the solver's accuracy.

Decision (words). "SOS level", "SOS interval" and "SOS estimate" mean: proven by the SDP for
the *polynomial model* (a fit or a truncated Taylor polynomial of the map or of V̇), not for
the true system — the model has no remainder bound here. Only a bound that holds for the true
map with a rigorous remainder is called certified in this project (issue 12).

Derivation: docs/derivations.md#level-set-certificate
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import numpy.polynomial.polynomial as npoly

from rimless_jax.model.types import PolyCoefficients
from rimless_jax.status import LevelStatus, SolveStatus
from rimless_jax.sos import Poly, free_poly, monomials, solve, sos_constraint

__all__ = ["LevelSet", "certificate_holds", "exact_level", "roa_level", "trim_trailing"]

_SETTLED = (LevelStatus.OPTIMAL, LevelStatus.UNBOUNDED, LevelStatus.UNSTABLE)
"""Statuses whose ρ needs no caveat (``LevelSet.ok``): not ``OPTIMAL_INACCURATE`` nor ``UNVERIFIED``."""
_SDP_VERIFIED = (LevelStatus.OPTIMAL, LevelStatus.UNBOUNDED)
"""Statuses where an SDP was solved accurately and agreed with the roots (``LevelSet.sdp_verified``);
``UNSTABLE`` (ρ = 0, decided before any solve) has no caveat but solved nothing."""


@dataclass(frozen=True)
class LevelSet:
    """Largest SOS level set {p y² < ρ} on one section."""

    rho: float
    """SOS level ρ = min(ρ_SOS, ρ*): ρ* alone when the SDP failed (status ``UNVERIFIED``), inf when
    unbounded, 0 when unstable, nan only for invalid data."""
    p: float
    """The weight of V = p y²."""
    status: LevelStatus
    """How the level was obtained (``LevelStatus``; never an exception)."""
    exact_rho: float
    """ρ* from the real roots of dV (:func:`exact_level`)."""
    message: str = ""
    """Why the status is what it is (solver message, cap, fallback)."""
    seconds: float = 0.0
    """Solver wall time [s]."""
    rho_sos: float = float("nan")
    """The SDP's own optimum ρ_SOS (may exceed ρ* through solver error; nan if not solved)."""

    @property
    def half_width(self) -> float:
        """√(ρ/p): the SOS interval is |y| < half_width."""
        if not (self.rho >= 0) or not (self.p > 0):
            return float("nan")
        return math.sqrt(self.rho / self.p) if math.isfinite(self.rho) else float("inf")

    @property
    def interval(self) -> tuple[float, float]:
        """(−half_width, half_width): the SOS interval of y."""
        h = self.half_width
        return (-h, h)

    @property
    def ok(self) -> bool:
        """Is the level proven: status ``OPTIMAL``, ``UNBOUNDED`` or ``UNSTABLE`` (no caveat)?

        False for ``OPTIMAL_INACCURATE`` (an inaccurate SDP proves nothing), ``UNVERIFIED`` and
        ``INVALID``.
        """
        return self.status in _SETTLED

    @property
    def sdp_verified(self) -> bool:
        """Did an SDP solve accurately and agree with the roots (``OPTIMAL`` or ``UNBOUNDED``)? A
        statement about the polynomial model only; False for ``UNSTABLE`` (nothing was solved)."""
        return self.status in _SDP_VERIFIED

    def within(self, lo: float, hi: float) -> LevelSet:
        """The largest sub-level set {p y² < ρ'} ⊂ (lo, hi), ρ' = min(ρ, p·min(lo², hi²)).

        The polynomial dV is a model valid on a domain only (the section map is defined
        where the step walks; the transverse coordinates of eq. 8 need θ̇ < 0). A sound
        estimate must also lie inside that domain.

        Arguments:
            lo: lower end of the model's domain in y (< 0 for a non-empty cap).
            hi: upper end (> 0).

        Returns:
            This level set if it already lies inside, else the capped one (message "capped to
            the model's domain", the status kept); unchanged for ``INVALID`` data (no level).
        """
        if self.status == LevelStatus.INVALID:
            return self
        cap = self.p * min(lo * lo, hi * hi) if lo < 0 < hi else 0.0
        if self.rho <= cap:
            return self
        return LevelSet(cap, self.p, self.status, self.exact_rho, "capped to the model's domain", self.seconds,
                        self.rho_sos)


def trim_trailing(c: PolyCoefficients, rel: float = 1e-13) -> PolyCoefficients:
    """Drop trailing polynomial coefficients negligible against the largest (they fake huge roots).

    Arguments:
        c: ascending coefficients.
        rel: a trailing coefficient is dropped while |c_k| ≤ rel · max |c|.

    Returns:
        The leading part c[:k] (float64, 1-D).
    """
    c = np.asarray(c, dtype=np.float64).reshape(-1)
    scale = np.max(np.abs(c)) if c.size else 0.0
    k = len(c)
    while k > 0 and abs(c[k - 1]) <= rel * scale:
        k -= 1
    return c[:k]


def _split_dv(dv: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray | None, str]:
    """dV = y² q(y): return q (ascending) or (None, reason)."""
    dv = np.asarray(dv, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(dv)):
        return None, "invalid: dV has non-finite coefficients"
    dv = trim_trailing(dv)
    if len(dv) < 3:
        return None, "invalid: dV must have degree >= 2 (dV = y^2 q(y))"
    scale = np.max(np.abs(dv))
    if abs(dv[0]) > tol * scale or abs(dv[1]) > tol * scale:
        return None, f"invalid: dV(0) = {dv[0]:.3e}, dV'(0) = {dv[1]:.3e} must vanish (recentre on the fixed point)"
    q = dv[2:]
    if not q[0] < 0:
        return None, f"unstable: dV''(0)/2 = {q[0]:.3e} >= 0, V does not decrease near y = 0"
    return q, ""


def exact_level(p: float, dv: PolyCoefficients) -> tuple[float, LevelStatus]:
    """The exact largest level ρ* from the real roots of dV (numpy roots).

    Arguments:
        p: the weight of V = p y².
        dv: ascending coefficients of dV(y) = y² q(y).

    Returns:
        (ρ*, status): ρ* = p · min r² over the real roots r of q and ``OPTIMAL``; (inf,
        ``UNBOUNDED``) without a real root; (0, ``UNSTABLE``) if q(0) ≥ 0; (nan, ``INVALID``) for
        bad data.
    """
    if not (np.isfinite(p) and p > 0):
        return float("nan"), LevelStatus.INVALID
    q, why = _split_dv(dv)
    if q is None:
        return (0.0, LevelStatus.UNSTABLE) if why.startswith("unstable") else (float("nan"), LevelStatus.INVALID)
    r = npoly.polyroots(q) if len(q) > 1 else np.zeros(0)
    real = r[np.abs(r.imag) <= 1e-7 * (1 + np.abs(r.real))].real
    if real.size == 0:
        return float("inf"), LevelStatus.UNBOUNDED
    return float(p * np.min(real**2)), LevelStatus.OPTIMAL


def roa_level(p: float, dv: PolyCoefficients, *, multiplier_degree: int | None = None) -> LevelSet:
    """Maximise ρ with y²(V − ρ) + λ dV SOS (eq. 12 in its sound form, module docstring); never raises.

    ``multiplier_degree`` defaults to min(deg dV − 2, 4), lowered by one if that makes deg F odd
    (an odd-degree F tends to −∞ on one side and cannot be SOS); when that solve fails (solver
    error, or a solution that does not pass the a-posteriori check) lower multiplier degrees are
    tried and the first verified one is returned. The data are normalised (V/p, dV/max|dV|)
    before the solve; ρ is reported for the original V.

    Arguments:
        p: the weight of V = p y².
        dv: ascending coefficients of dV(y).
        multiplier_degree: deg λ, or None for the default (with the fallback above).

    Returns:
        The :class:`LevelSet` (a failed program is a status, never an exception).
    """
    first = _roa_level(p, dv, multiplier_degree)
    if first.status in _SETTLED + (LevelStatus.INVALID,) or multiplier_degree is not None:
        return first
    m0 = _default_multiplier_degree(len(trim_trailing(dv)) - 1)
    for m in range(m0 - 1, -1, -1):
        again = _roa_level(p, dv, m)
        if again.status in (LevelStatus.OPTIMAL, LevelStatus.UNBOUNDED):
            return LevelSet(again.rho, again.p, again.status, again.exact_rho,
                            f"multiplier degree {m} (degree {m0}: {first.status})", again.seconds + first.seconds,
                            again.rho_sos)
    return first


def _default_multiplier_degree(deg_dv: int) -> int:
    """min(deg dV − 2, 4), made even-total: deg F = deg λ + deg dV must be even to be SOS."""
    m = min(deg_dv - 2, 4)
    return m - 1 if m > 0 and (m + deg_dv) % 2 else m


def _root_scale(p: float, dv: np.ndarray, exact: float) -> float:
    """A length s with the SOS interval near |y| ≤ s, used to condition the SDP.

    s = √(ρ*/p) (the smallest real root of q) when it is finite; otherwise the geometric
    balance (|q_0| / |q_d|)^(1/d) of q's end coefficients, a standard root-size estimate.
    """
    if math.isfinite(exact) and exact > 0:
        return math.sqrt(exact / p)
    q = trim_trailing(dv)[2:]
    if len(q) < 2 or q[-1] == 0:
        return 1.0
    s = (abs(q[0]) / abs(q[-1])) ** (1.0 / (len(q) - 1))
    return s if math.isfinite(s) and s > 0 else 1.0


def _solve_scaled_program(dv: np.ndarray, s: float, m: int):
    """The SDP of the module docstring in the scaled variable z = y / s.

    y = s z turns y²(y² − ρ_n) + λ(y) dV(y) into s⁴ [z²(z² − ρ_z) + λ̃(z) dṼ(z)] with
    ρ_z = ρ_n / s² and dṼ(z) = dV(s z) / max|coef|: the same certificate (SOS is invariant
    under scaling), but with the SOS interval near |z| ≤ 1 the monomials 1, z, …, z^k
    stay O(1) there and a long Gram basis is well-posed (issue 16: unscaled, deg λ = 8 made
    Clarabel fail on some CPUs). Returns (solve result, ρ_z or nan, solved F or None).
    """
    dz = dv * s ** np.arange(len(dv))
    dz = dz / np.max(np.abs(dz))
    z = Poly.variable(0, 1)
    rho = cp.Variable()
    lam = free_poly(monomials(1, max(m, 0)))
    F = (z**2) * (z**2 - rho) + lam * Poly(np.arange(len(dz)).reshape(-1, 1), dz)
    res = solve(cp.Problem(cp.Maximize(rho), sos_constraint(F).constraints))
    if not res.solved or rho.value is None:
        return res, float("nan"), None
    return res, float(rho.value), F.value()


def _roa_level(p: float, dv: np.ndarray, multiplier_degree: int | None) -> LevelSet:
    p = float(p)
    exact, exact_status = exact_level(p, dv)
    if exact_status in (LevelStatus.INVALID, LevelStatus.UNSTABLE):
        _, why = _split_dv(dv) if np.isfinite(p) and p > 0 else (None, "invalid: p must be finite and > 0")
        return LevelSet(0.0 if exact_status == LevelStatus.UNSTABLE else float("nan"), p, exact_status, exact, why)
    dv = trim_trailing(dv)
    # deg λ = deg dV − 2 is always enough in exact arithmetic, but a long basis is less well
    # conditioned even after scaling; 4 reproduces ρ* to 1e-9.
    m = multiplier_degree if multiplier_degree is not None else _default_multiplier_degree(len(dv) - 1)
    s = _root_scale(p, dv, exact)
    res, rho_z, F = _solve_scaled_program(dv, s, m)
    if res.solved:  # accurate or not: the status below says which
        rho_sos = rho_z * s * s * p
        status = LevelStatus.OPTIMAL if res.accurate else LevelStatus.OPTIMAL_INACCURATE
        msg = res.message if res.accurate else "Clarabel reports the solution as inaccurate"
        if rho_sos > exact * (1 + 1e-6):
            status, msg = LevelStatus.UNVERIFIED, f"rho_sos = {rho_sos:.9g} > exact rho* = {exact:.9g}; reporting rho*"
        elif not certificate_holds(F, rho_z):
            status, msg = LevelStatus.UNVERIFIED, "the solved F fails the a-posteriori nonnegativity check"
        return LevelSet(min(rho_sos, exact), p, status, exact, msg, res.seconds, rho_sos)
    if res.status == SolveStatus.UNBOUNDED:  # accurately unbounded only
        # the roots bound ρ: trust them
        status = LevelStatus.UNBOUNDED if math.isinf(exact) else LevelStatus.UNVERIFIED
        return LevelSet(exact, p, status, exact, res.message, res.seconds, float("inf"))
    # The SDP failed (solver error, or infeasible / inaccurately unbounded from round-off). In one variable
    # the real roots of q are themselves the proof (docs/derivations.md#level-set-certificate), so ρ* is still
    # reported; the status says the SDP did not confirm it.
    return LevelSet(exact, p, LevelStatus.UNVERIFIED, exact,
                    f"SDP {res.status} ({res.message or res.solver_status}); rho is the exact real-root "
                    "level rho*, a proof in one variable, not confirmed by the SDP", res.seconds)


def certificate_holds(F: Poly, rho_n: float) -> bool:
    """A-posteriori check that a solved F is ≥ 0 on ℝ (a diagnostic of the SDP solution).

    F (as solved, untrimmed) must have even degree and a positive leading coefficient (else
    F → −∞ on a side), then F ≥ −tol at every real critical point (the minima of an even,
    positive-leading polynomial are among them) and at ±R beyond all of them. tol = 1e-7 × the
    absolute-value sum of the terms at that point (round-off scale): interior-point solutions
    meet F = ZᵀQZ only to ~1e-8 and touch 0 at the optimum. The reported ρ never rests on this
    check alone: it is capped by ρ* from the roots (module docstring).

    Arguments:
        F: the solved univariate polynomial (numeric coefficients).
        rho_n: the solved level in F's variable (sets the round-off scale near 0).

    Returns:
        True if F passes.
    """
    c = np.asarray(F.align(np.arange(F.degree + 1).reshape(-1, 1)), dtype=np.float64)
    nz = np.flatnonzero(c != 0.0)
    if not nz.size:
        return True
    c = c[: nz[-1] + 1]
    if (len(c) - 1) % 2 or not c[-1] > 0:
        return False
    crit = npoly.polyroots(npoly.polyder(c)) if len(c) > 2 else np.zeros(0)
    crit = crit[np.abs(crit.imag) <= 1e-6 * (1 + np.abs(crit))].real
    big = 2.0 * (1.0 + (np.max(np.abs(crit)) if crit.size else 1.0))
    pts = np.concatenate([crit, [-big, big]])
    vals = npoly.polyval(pts, c)
    scale = npoly.polyval(np.abs(pts), np.abs(c)) + math.sqrt(max(rho_n, 1e-12)) ** 4
    return bool(np.all(vals >= -1e-7 * scale))
