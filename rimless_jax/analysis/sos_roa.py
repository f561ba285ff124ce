"""Sum-of-squares estimates of the region of attraction (paper §3.4, eq. 12; thesis §2.3.3).

Setting. One transverse coordinate y = θ̇ − θ̇*(θ) on a section, a quadratic Lyapunov function
V(y) = p y² (p > 0 from a Riccati equation) and its decrease dV(y), a polynomial with
dV(0) = dV'(0) = 0:

* DT (one section θ = 0): dV(y) = V(P_cl(y)) − V(y), P_cl the closed-loop section map;
* CT (sections θ_i ∈ [−α, α]): dV(y) = d/dt V = p'(θ) θ̇ y² + 2 p(θ) y ẏ, the Lie derivative
  along the closed-loop reduced flow (eq. 2), Taylor-expanded in y to a stated degree.

Why eq. 12 as printed fails. "(V − ρ) − λ dV SOS" evaluated at y = 0 equals −ρ < 0, so it
is infeasible for every ρ > 0 (dV(0) = 0).

The certificate used here (Parrilo's / Tedrake's form, with d = 1):

    maximise ρ   s.t.   F(y) = y² (V(y) − ρ) + λ(y) dV(y)  is SOS,   λ free, deg λ = deg dV − 2.

It is linear in (ρ, λ), so ρ is maximised in one semidefinite program (no bisection).
Soundness: if dV(y₀) = 0 with y₀ ≠ 0 then F(y₀) = y₀² (V(y₀) − ρ) ≥ 0, so V(y₀) ≥ ρ: no
nonzero zero of dV lies in {V < ρ}. With dV = y² q(y), q(0) < 0, and {V < ρ} the interval
|y| < √(ρ/p), continuity gives dV < 0 on {V < ρ} − {0}.

Exactness in one variable. A nonnegative univariate polynomial is SOS, and for every
ρ < ρ* := p · min{r² : q(r) = 0, r real} the choice λ = c q (c large) makes
F/y² = V − ρ + c q² > 0, so the SDP optimum is exactly ρ*, the largest level set computable
directly from the real roots of dV (:func:`exact_level`, numpy). In 1-D that root computation
is itself the proof (q has no real root in |y| < √(ρ*/p) and q(0) < 0). The interior-point
solution is not: with a long monomial basis it can overshoot ρ* (measured 1.6 % at multiplier
degree 10). So the reported level is ``rho = min(rho_sos, ρ*)``; ``rho_sos`` (the SDP value)
is kept so tests can compare SOS against the roots.

What is proven, and for what. DT: {V < ρ} on θ = 0 is forward invariant for the polynomial
map y ↦ P_cl(y) and every start in it converges to y_f (V decreases from step to step) — for
the *model* map (the degree-2 fit, or a Taylor polynomial of the exact map), not the exact map.
CT: per section θ_i only, V̇ < 0 on |y| < √(ρ_i/p(θ_i)) for the degree-``degree`` Taylor
polynomial in y of the reduced flow's V̇ at that θ_i, with the *unclipped* law φ = φ0 + k(θ)y.
That is a **per-section slice estimate**: it is not an invariant tube over θ, it says nothing
between grid sections, nothing about the impact step V(x⁺) ≤ V(x⁻), and nothing about the
clipped law ``CTTorso`` runs. :func:`ct_tube` adds a single level ρ_tube over all sections
with an impact and a clip check (closer to thesis Thm 2.3.1's one compact D = {V ≤ ρ}); see
there for what it still does not prove.

Statuses (never exceptions for a failed program): ``optimal``; ``unbounded`` (dV has no nonzero
real root: every level set is certified, ρ = inf); ``unverified`` (the SDP returned ρ_SOS >
ρ*(1 + 1e-6), its F fails the a-posteriori check of :func:`_certificate_holds`, or the SDP
failed outright — solver error, infeasible or inaccurate from round-off; ``rho`` is then
min(ρ_SOS, ρ*) or ρ* alone, certified by the roots, never nan); ``optimal_inaccurate``;
``unstable`` (q(0) ≥ 0: dV is not locally negative, no ρ > 0); ``invalid`` (non-finite data,
p ≤ 0, dV(0) or dV'(0) ≠ 0).

Conditioning. The program is solved in z = y/s with s = √(ρ*/p), so the certified interval is
|z| ≤ 1 and the monomial Gram basis stays O(1) there (:func:`_solve_scaled_program`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cvxpy as cp
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import numpy.polynomial.polynomial as npoly

from rimless_jax.control.transverse import nominal_theta_dot as _orbit_theta_dot
from rimless_jax.model.dynamics import reduced_dynamics
from rimless_jax.model.params import WheelParams
from rimless_jax.poincare.exact import exact_poincare_map
from rimless_jax.sos import Poly, free_poly, monomials, solve, sos_constraint

__all__ = [
    "CTFamily", "CTTube", "DTEstimate", "LevelSet", "OpenLoopCT", "ct_lie_derivative", "ct_roa", "ct_tube",
    "dt_dv", "dt_exact_map", "dt_roa", "exact_level", "recentre_map", "roa_level", "taylor_coefficients",
]


# ----------------------------------------------------------------------------- 1-D level sets
@dataclass(frozen=True)
class LevelSet:
    """Largest certified level set {p y² < ρ} on one section."""

    rho: float
    """Certified ρ = min(ρ_SOS, ρ*): ρ* alone when the SDP failed (status ``unverified``), inf when
    unbounded, 0 when unstable, nan only for invalid data."""
    p: float
    status: str
    exact_rho: float
    """ρ* from the real roots of dV (:func:`exact_level`)."""
    message: str = ""
    seconds: float = 0.0
    rho_sos: float = float("nan")
    """The SDP's own optimum ρ_SOS (may exceed ρ* through solver error; nan if not solved)."""

    @property
    def half_width(self) -> float:
        """√(ρ/p): the certified interval is |y| < half_width."""
        if not (self.rho >= 0) or not (self.p > 0):
            return float("nan")
        return math.sqrt(self.rho / self.p) if math.isfinite(self.rho) else float("inf")

    @property
    def interval(self) -> tuple[float, float]:
        h = self.half_width
        return (-h, h)

    @property
    def ok(self) -> bool:
        return self.status in ("optimal", "unbounded", "unstable")

    def within(self, lo: float, hi: float) -> LevelSet:
        """The largest sub-level set {p y² < ρ'} ⊂ (lo, hi), ρ' = min(ρ, p·min(lo², hi²)).

        The polynomial dV is a model valid on a domain only (the section map is defined
        where the step walks; the transverse coordinates of eq. 8 need θ̇ < 0). A sound
        estimate must also lie inside that domain.
        """
        if not (self.ok or self.status == "unverified"):
            return self
        cap = self.p * min(lo * lo, hi * hi) if lo < 0 < hi else 0.0
        if self.rho <= cap:
            return self
        return LevelSet(cap, self.p, self.status, self.exact_rho, "capped to the model's domain", self.seconds,
                        self.rho_sos)


def _trim(c: np.ndarray, rel: float = 1e-13) -> np.ndarray:
    """Drop trailing coefficients negligible against the largest (they fake huge roots)."""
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
    dv = _trim(dv)
    if len(dv) < 3:
        return None, "invalid: dV must have degree >= 2 (dV = y^2 q(y))"
    scale = np.max(np.abs(dv))
    if abs(dv[0]) > tol * scale or abs(dv[1]) > tol * scale:
        return None, f"invalid: dV(0) = {dv[0]:.3e}, dV'(0) = {dv[1]:.3e} must vanish (recentre on the fixed point)"
    q = dv[2:]
    if not q[0] < 0:
        return None, f"unstable: dV''(0)/2 = {q[0]:.3e} >= 0, V does not decrease near y = 0"
    return q, ""


def exact_level(p: float, dv: np.ndarray) -> tuple[float, str]:
    """ρ* = p · min r² over the real roots r of q = dV / y² (numpy roots), and a status."""
    if not (np.isfinite(p) and p > 0):
        return float("nan"), "invalid"
    q, why = _split_dv(dv)
    if q is None:
        return (0.0, "unstable") if why.startswith("unstable") else (float("nan"), "invalid")
    r = npoly.polyroots(q) if len(q) > 1 else np.zeros(0)
    real = r[np.abs(r.imag) <= 1e-7 * (1 + np.abs(r.real))].real
    if real.size == 0:
        return float("inf"), "unbounded"
    return float(p * np.min(real**2)), "optimal"


def roa_level(p: float, dv: np.ndarray, *, multiplier_degree: int | None = None) -> LevelSet:
    """Maximise ρ with y²(V − ρ) + λ dV SOS (see the module docstring); never raises.

    ``dv``: ascending coefficients of dV(y). ``multiplier_degree`` defaults to
    min(deg dV − 2, 4), lowered by one if that makes deg F odd (an odd-degree F tends to −∞ on
    one side and cannot be SOS); when that solve fails (solver error, or a solution that does not pass
    the a-posteriori check) lower multiplier degrees are tried and the first verified one is
    returned. The data are normalised (V/p, dV/max|dV|) before the solve; ρ is reported for
    the original V.
    """
    first = _roa_level(p, dv, multiplier_degree)
    if first.status in ("optimal", "unbounded", "unstable", "invalid") or multiplier_degree is not None:
        return first
    m0 = _default_multiplier_degree(len(_trim(dv)) - 1)
    for m in range(m0 - 1, -1, -1):
        again = _roa_level(p, dv, m)
        if again.status in ("optimal", "unbounded"):
            return LevelSet(again.rho, again.p, again.status, again.exact_rho,
                            f"multiplier degree {m} (degree {m0}: {first.status})", again.seconds + first.seconds,
                            again.rho_sos)
    return first


def _default_multiplier_degree(deg_dv: int) -> int:
    """min(deg dV − 2, 4), made even-total: deg F = deg λ + deg dV must be even to be SOS."""
    m = min(deg_dv - 2, 4)
    return m - 1 if m > 0 and (m + deg_dv) % 2 else m


def _root_scale(p: float, dv: np.ndarray, exact: float) -> float:
    """A length s with the certified interval near |y| ≤ s, used to condition the SDP.

    s = √(ρ*/p) (the smallest real root of q) when it is finite; otherwise the geometric
    balance (|q_0| / |q_d|)^(1/d) of q's end coefficients, a standard root-size estimate.
    """
    if math.isfinite(exact) and exact > 0:
        return math.sqrt(exact / p)
    q = _trim(dv)[2:]
    if len(q) < 2 or q[-1] == 0:
        return 1.0
    s = (abs(q[0]) / abs(q[-1])) ** (1.0 / (len(q) - 1))
    return s if math.isfinite(s) and s > 0 else 1.0


def _solve_scaled_program(dv: np.ndarray, s: float, m: int):
    """The SDP of the module docstring in the scaled variable z = y / s.

    y = s z turns y²(y² − ρ_n) + λ(y) dV(y) into s⁴ [z²(z² − ρ_z) + λ̃(z) dṼ(z)] with
    ρ_z = ρ_n / s² and dṼ(z) = dV(s z) / max|coef|: the same certificate (SOS is invariant
    under scaling), but with the certified interval near |z| ≤ 1 the monomials 1, z, …, z^k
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
    if res.status != "optimal" or rho.value is None:
        return res, float("nan"), None
    return res, float(rho.value), F.value()


def _roa_level(p: float, dv: np.ndarray, multiplier_degree: int | None) -> LevelSet:
    p = float(p)
    exact, exact_status = exact_level(p, dv)
    if exact_status in ("invalid", "unstable"):
        _, why = _split_dv(dv) if np.isfinite(p) and p > 0 else (None, "invalid: p must be finite and > 0")
        return LevelSet(0.0 if exact_status == "unstable" else float("nan"), p, exact_status, exact, why)
    dv = _trim(dv)
    # deg λ = deg dV − 2 is always enough in exact arithmetic, but a long basis is less well
    # conditioned even after scaling; 4 reproduces ρ* to 1e-9.
    m = multiplier_degree if multiplier_degree is not None else _default_multiplier_degree(len(dv) - 1)
    s = _root_scale(p, dv, exact)
    res, rho_z, F = _solve_scaled_program(dv, s, m)
    if res.status == "optimal":
        rho_sos = rho_z * s * s * p
        status = "optimal" if res.accurate else "optimal_inaccurate"
        msg = res.message if res.accurate else "Clarabel reports the solution as inaccurate"
        if rho_sos > exact * (1 + 1e-6):
            status, msg = "unverified", f"rho_sos = {rho_sos:.9g} > exact rho* = {exact:.9g}; reporting rho*"
        elif not _certificate_holds(F, rho_z):
            status, msg = "unverified", "the solved F fails the a-posteriori nonnegativity check"
        return LevelSet(min(rho_sos, exact), p, status, exact, msg, res.seconds, rho_sos)
    if res.status == "unbounded":
        status = "unbounded" if math.isinf(exact) else "unverified"  # the roots bound ρ: trust them
        return LevelSet(exact, p, status, exact, res.message, res.seconds, float("inf"))
    # The SDP failed (solver error, or infeasible/inaccurate from round-off). In one variable
    # the real roots of q are themselves the proof (module docstring), so ρ* is still
    # reported; the status says the SDP did not confirm it.
    return LevelSet(exact, p, "unverified", exact,
                    f"SDP {res.status} ({res.message or res.solver_status}); rho is the exact real-root "
                    "level rho*, a proof in one variable, not confirmed by the SDP", res.seconds)


def _certificate_holds(F: Poly, rho_n: float) -> bool:
    """A-posteriori check that the solved F is ≥ 0 on ℝ (a diagnostic of the SDP solution).

    F (as solved, untrimmed) must have even degree and a positive leading coefficient (else
    F → −∞ on a side), then F ≥ −tol at every real critical point (the minima of an even,
    positive-leading polynomial are among them) and at ±R beyond all of them. tol = 1e-7 × the
    absolute-value sum of the terms at that point (round-off scale): interior-point solutions
    meet F = ZᵀQZ only to ~1e-8 and touch 0 at the optimum. The reported ρ never rests on this
    check alone: it is capped by ρ* from the roots (module docstring).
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


# ----------------------------------------------------------------------------- Taylor expansion
def taylor_coefficients(f, degree: int, at: float = 0.0) -> np.ndarray:
    """Ascending Taylor coefficients f^(k)(at)/k!, k ≤ degree, of a pure scalar JAX function.

    Taylor-mode AD (``jax.experimental.jet``): one pass, cost linear in the degree. Nested
    ``jax.grad`` gives the same numbers (tested) but its compile time grows exponentially
    (measured: 51 s at degree 4 for the CT Lie derivative, > 2 min at degree 6); it is the
    fallback for primitives jet has no rule for (``asin`` in the closed-form map's stall test). Neither goes through
    the integrated ``poincare_map``: its diffrax while loop is reverse-differentiable once
    (checkpointed adjoint), a second reverse pass raises "Reverse-mode differentiation does
    not work for lax.while_loop", and forward/Taylor mode fails at the events.
    """
    at = jnp.asarray(at, jnp.float64)
    try:
        return np.asarray(_taylor_jit(f, int(degree), at))
    except (KeyError, NotImplementedError):  # a primitive without a jet rule (e.g. asin)
        return np.asarray(_nested_grad_jit(f, int(degree), at))


def _nested_grad(f, degree: int, at):
    fs = [f]
    for _ in range(degree):
        fs.append(jax.grad(fs[-1]))
    fact = jnp.array([math.factorial(k) for k in range(degree + 1)], jnp.float64)
    return jnp.stack([g(at) for g in fs]) / fact


_nested_grad_jit = eqx.filter_jit(_nested_grad)


def _taylor(f, degree: int, at):
    from jax.experimental import jet

    if degree == 0:
        return jnp.atleast_1d(f(at))
    one = jnp.ones_like(at)
    series = ((one,) + (jnp.zeros_like(at),) * (degree - 1),)
    y0, ys = jet.jet(f, (at,), series)
    fact = jnp.array([math.factorial(k) for k in range(1, degree + 1)], jnp.float64)
    return jnp.concatenate([jnp.atleast_1d(y0), jnp.stack(ys) / fact])


_taylor_jit = eqx.filter_jit(_taylor)


# ----------------------------------------------------------------------------- DT
def recentre_map(c: np.ndarray) -> tuple[np.ndarray, float]:
    """Shift y_next = Σ c_i yⁱ to its own fixed point y_f nearest 0: returns (c̃, y_f).

    A least-squares fit need not pass exactly through (0, 0); V must be centred on the fixed
    point of the map it certifies, so we use z = y − y_f, z_next = P(y_f + z) − y_f.
    """
    c = np.asarray(c, dtype=np.float64)
    g = c.copy()
    g[1] -= 1.0
    r = npoly.polyroots(_trim(g)) if len(_trim(g)) > 1 else np.zeros(1)
    real = r[np.abs(r.imag) <= 1e-9].real
    yf = float(real[np.argmin(np.abs(real))]) if real.size else 0.0
    shifted = np.zeros(len(c))
    for i, ci in enumerate(c):  # Σ c_i (y_f + z)^i
        t = npoly.polypow([yf, 1.0], i)
        shifted[: len(t)] += ci * t
    shifted[0] -= yf
    shifted[0] = 0.0 if abs(shifted[0]) < 1e-12 * (1 + np.abs(c).max()) else shifted[0]
    return shifted, yf


def dt_dv(p: float, c: np.ndarray) -> np.ndarray:
    """Ascending coefficients of dV = p (P(y)² − y²) for y_next = P(y) = Σ c_i yⁱ."""
    sq = npoly.polymul(c, c)
    sq = np.pad(sq, (0, max(0, 3 - len(sq))))
    sq[2] -= 1.0
    return p * sq


@dataclass(frozen=True)
class DTEstimate:
    """DT estimate on θ = 0 from one polynomial section map."""

    level: LevelSet
    map_coefficients: np.ndarray
    """Ascending coefficients of the (re-centred) closed-loop map z ↦ z_next."""
    fixed_point: float
    """y_f, the map's own fixed point (the interval is y_f + level.interval)."""
    source: str

    @property
    def interval(self) -> tuple[float, float]:
        lo, hi = self.level.interval
        return (self.fixed_point + lo, self.fixed_point + hi)


def dt_roa(p: float, map_coefficients: np.ndarray, *, source: str = "") -> DTEstimate:
    """SOS ROA of the DT loop from a polynomial map (degree-2 fit, or a Taylor expansion)."""
    c, yf = recentre_map(map_coefficients)
    return DTEstimate(roa_level(p, dt_dv(p, c)), c, yf, source)


def dt_exact_map(design, y, params: WheelParams | None = None):
    """The true DT closed-loop reduced section map y ↦ y_next (closed form, JAX).

    The DT torso angle φ = φ0 + K y (clipped) is held for the whole step, so a closed-loop step
    *is* a constant-φ step and ``exact_poincare_map`` is the exact map (no fit, no integrator).
    """
    from rimless_jax.control.dt import DTTorso

    pol = DTTorso(design)
    thd = design.theta_dot_star + y
    phi = pol.at_section(jnp.stack([jnp.zeros_like(thd), thd]))
    return exact_poincare_map(thd, phi, params if params is not None else design.params).theta_dot_next - design.theta_dot_star


# ----------------------------------------------------------------------------- CT
class OpenLoopCT(eqx.Module):
    """The open-loop reduced model in the CT interface (``p_at ≡ 1``, ``k_at ≡ 0``).

    Same duck type as ``control.CTDesign``: ``nominal_theta_dot(θ)``, ``phi_ref(x)``,
    ``p_at(θ)``, ``k_at(θ)``, ``params``, ``phi0``.
    """

    params: WheelParams
    phi0: jax.Array
    theta_dot0: jax.Array

    def nominal_theta_dot(self, theta):
        return _orbit_theta_dot(theta, self.phi0, self.theta_dot0, self.params)

    def phi_ref(self, x):
        return self.phi0 + 0.0 * x[0]

    def p_at(self, theta):
        return jnp.ones_like(jnp.asarray(theta, jnp.float64))

    def k_at(self, theta):
        return jnp.zeros_like(jnp.asarray(theta, jnp.float64))


def ct_lie_derivative(design, theta, y):
    """d/dt [p(θ) y²] along the closed-loop reduced flow at (θ, θ̇ = θ̇*(θ) + y).

    ẏ = θ̈(θ, θ̇, φ_ref(θ, θ̇)) − θ̇*'(θ) θ̇ (eq. 8a with τ̇ = θ̇/θ̇*), θ̇ = θ̇*(θ) + y, so
    V̇ = p'(θ) θ̇ y² + 2 p(θ) y ẏ. θ-derivatives by ``jax.grad``.
    """
    thd_star, dthd = jax.value_and_grad(design.nominal_theta_dot)(theta)
    pv, dp = jax.value_and_grad(design.p_at)(theta)
    thd = thd_star + y
    x = jnp.stack([theta, thd])
    ydot = reduced_dynamics(x, design.phi_ref(x), design.params)[1] - dthd * thd
    return dp * thd * y**2 + 2 * pv * y * ydot


def _section_constants(design, theta):
    """(θ̇*, dθ̇*/dθ, p, dp/dθ, k) at one section: the y-independent parts of V̇."""
    s, ds = jax.value_and_grad(design.nominal_theta_dot)(theta)
    pv, dp = jax.value_and_grad(design.p_at)(theta)
    return s, ds, pv, dp, design.k_at(theta)


def _vdot_local(y, theta, consts, phi0, params):
    """V̇ at one section with the constants frozen: φ = φ0 + k y (the CT law, unclipped)."""
    s, ds, pv, dp, k = consts
    thd = s + y
    ydot = reduced_dynamics(jnp.stack([theta, thd]), phi0 + k * y, params)[1] - ds * thd
    return dp * thd * y**2 + 2 * pv * y * ydot


@eqx.filter_jit
def _ct_coefficients(design, thetas, degree: int):
    def one(th):
        c = _section_constants(design, th)
        return _taylor(lambda y: _vdot_local(y, th, c, design.phi0, design.params), degree, jnp.zeros(()))

    return jax.vmap(one)(thetas), jax.vmap(design.p_at)(thetas)


@eqx.filter_jit
def _ct_true_on_grid(design, thetas, ys):
    return jax.vmap(lambda th, yy: jax.vmap(lambda v: ct_lie_derivative(design, th, v))(yy))(thetas, ys)


@dataclass
class CTFamily:
    """The CT family of SOS programs, one per section θ_i: per-section slice estimates
    (see :func:`ct_roa` for exactly what each one proves)."""

    theta: np.ndarray
    levels: list[LevelSet]
    coefficients: np.ndarray
    """(N, degree + 1) Taylor coefficients of dV in y per section."""
    degree: int
    truncation_error: np.ndarray
    """max |dV_true − dV_Taylor| over the certified interval, per section (0 if empty)."""
    relative_truncation_error: np.ndarray
    """truncation_error / max |dV_true| on the same interval."""
    true_dv_negative: np.ndarray
    """Is the true (untruncated) dV < 0 on the certified open interval? A heuristic, not a
    proof: ``n_check`` grid points with 0 < |y| < half-width (the two ends are excluded: the set
    is open and the model dV vanishes there); nothing is checked between grid points."""
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def intervals(self) -> np.ndarray:
        return np.array([lv.interval for lv in self.levels])

    @property
    def statuses(self) -> list[str]:
        return [lv.status for lv in self.levels]


def ct_roa(design, thetas, *, degree: int = 6, n_check: int = 401) -> CTFamily:
    """Per-section slice estimates: SOS level p(θ_i) y² < ρ_i of V̇ on each section θ_i.

    What level ρ_i proves: V̇ < 0 on 0 < |y| < √(ρ_i/p(θ_i)) for dV = the degree-``degree``
    Taylor polynomial in y of V̇ = p'(θ)θ̇y² + 2p(θ)yẏ of the reduced flow at θ = θ_i, with the
    unclipped law φ = φ0 + k(θ)y. It is not an invariant tube over θ, it covers neither the
    points between sections, nor the impact step V(x⁺) ≤ V(x⁻), nor the clipped law ``CTTorso``
    runs, nor the Taylor remainder (measured, not bounded: ``truncation_error``). For one level
    over all sections with the impact and the clip checked, see :func:`ct_tube`.

    ``design`` has ``nominal_theta_dot, p_at, k_at, phi_ref, phi0, params`` (``CTDesign`` or
    :class:`OpenLoopCT`); the CT law is φ = φ0 + k(θ) y. The expansion is Taylor-mode AD in y
    at each section with θ̇*(θ), θ̇*'(θ), p, p', k frozen (first derivatives by ``jax.grad``).

    The truncation error of the Taylor polynomial is measured against the true V̇ on
    ``n_check`` points of each certified interval, where the true V̇ must also be negative
    (``true_dv_negative``, a grid heuristic).
    """
    import time

    t0 = time.perf_counter()
    thetas = np.atleast_1d(np.asarray(thetas, dtype=np.float64))
    coef, pv = _ct_coefficients(design, jnp.asarray(thetas), int(degree))
    coef, pv = np.asarray(coef), np.asarray(pv)
    levels = [roa_level(float(pv[i]), coef[i]) for i in range(len(thetas))]
    half = np.array([lv.half_width for lv in levels])
    # the true V̇ is only defined where θ̇ = θ̇*(θ) + y stays finite; cap an unbounded set at |θ̇*|
    cap = np.abs(np.asarray(jax.vmap(design.nominal_theta_dot)(jnp.asarray(thetas))))
    h = np.where(np.isfinite(half), half, cap)
    h = np.where(np.isfinite(h) & (h > 0), h, 0.0)
    s = np.linspace(-1.0, 1.0, n_check)
    ys = h[:, None] * s[None, :]
    true = np.asarray(_ct_true_on_grid(design, jnp.asarray(thetas), jnp.asarray(ys)))
    approx = np.stack([npoly.polyval(ys[i], coef[i]) for i in range(len(thetas))])
    err = np.max(np.abs(true - approx), axis=1)
    scale = np.maximum(np.max(np.abs(true), axis=1), 1e-300)
    nz = (s != 0.0) & (np.abs(s) < 1.0)  # open set: the ends (a root of the model dV) are not in it
    neg = np.all(true[:, nz] < 0, axis=1) | (h == 0)
    return CTFamily(thetas, levels, coef, int(degree), err, err / scale, neg, time.perf_counter() - t0)


# ----------------------------------------------------------------------------- CT tube
@dataclass
class CTTube:
    """One level ρ_tube of V(θ, y) = p(θ) y² over all sections: D = {V < ρ_tube} (see :func:`ct_tube`)."""

    rho: float
    """ρ_tube = min(rho_sections, rho_clip, rho_domain, rho_impact); nan if a section failed."""
    theta: np.ndarray
    p: np.ndarray
    """p(θ_i) per section."""
    caps: dict
    """The individual bounds on ρ (``sections``, ``clip``, ``domain``, ``impact``)."""
    impact_ok: bool
    """Does the impact check hold at ρ_tube (dense grid)?"""
    n_impact_grid: int

    @property
    def half_width(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(self.rho / self.p) if self.rho >= 0 else np.full(len(self.p), np.nan)

    @property
    def intervals(self) -> np.ndarray:
        """(S, 2): |y| < √(ρ_tube/p(θ_i)) on each section."""
        h = self.half_width
        return np.stack([-h, h], 1)


def _impact_image(design, y):
    """p(+α) x⊥⁺(y)² after the exact reduced impact from (−α, θ̇*(−α) + y), φ = CTTorso's (clipped) law."""
    from rimless_jax.control._common import clip_phi
    from rimless_jax.model.impact import xi_reduced

    a = design.params.alpha
    thd_m = design.nominal_theta_dot(-a) + y
    phi = clip_phi(design.phi0 + design.k_at(-a) * y, design.params)
    x_perp = xi_reduced(phi, design.params) * thd_m - design.nominal_theta_dot(a)
    return design.p_at(a) * x_perp**2


@eqx.filter_jit
def _tube_data(design, thetas):
    """|k(θ_i)|, θ̇*(θ_i) and p(−α) in one compiled call."""
    a = design.params.alpha
    return (jnp.abs(jax.vmap(design.k_at)(thetas)), jax.vmap(design.nominal_theta_dot)(thetas), design.p_at(-a))


@eqx.filter_jit
def _impact_on_grid(design, y):
    g = jax.vmap(lambda v: _impact_image(design, v))
    return jnp.maximum(g(y), g(-y))


def ct_tube(design, family: CTFamily, *, n_grid: int = 4001) -> CTTube:
    """A tube estimate D = {p(θ) y² < ρ_tube} with one ρ over all sections (cf. thesis Thm 2.3.1).

    ρ_tube is the minimum of

    * ``sections``: min_i ρ_i of the per-section slices (V̇ < 0 on every slice of D);
    * ``clip``: min_i p(θ_i) (d/|k(θ_i)|)², d = distance of φ0 to the nearer clip bound of
      ``CTTorso`` (γ + ε, π/2 + γ − ε): inside D the clipped and unclipped laws agree, so the
      slices' V̇ (computed with the unclipped law) is the running law's;
    * ``domain``: min_i p(θ_i) θ̇*(θ_i)² (θ̇ < 0, needed by the transverse coordinate, eq. 8);
    * ``impact``: the largest ρ ≤ the above with p(+α) x⊥⁺(y)² < ρ for all |y| < √(ρ/p(−α)),
      x⊥⁺ = ξ_r(φ) θ̇⁻ − θ̇*(+α) the exact reduced impact (eq. 4) at the closed-loop φ (impact
      maps D's pre-impact slice into its post-impact slice), checked on ``n_grid`` points.

    Still not a proof: the sections and the impact check are grids (nothing between sections
    or grid points), and each slice's V̇ is a Taylor model (see :func:`ct_roa`).
    """
    theta = np.asarray(family.theta, dtype=np.float64)
    pv = np.array([lv.p for lv in family.levels])
    rhos = np.array([lv.rho for lv in family.levels])
    k, star, pm = (np.asarray(v) for v in _tube_data(design, jnp.asarray(theta)))
    from rimless_jax.control._common import PHI_EPS

    g, phi0 = float(design.params.slope), float(design.phi0)
    d = min(phi0 - (g + PHI_EPS), (g + math.pi / 2 - PHI_EPS) - phi0)
    with np.errstate(divide="ignore"):
        caps = {"sections": float(np.min(rhos)) if not np.any(np.isnan(rhos)) else float("nan"),
                "clip": float(np.min(pv * (d / k) ** 2)),
                "domain": float(np.min(pv * star**2))}
    rho0 = min(caps.values()) if not math.isnan(caps["sections"]) else float("nan")
    if not (rho0 > 0 and math.isfinite(rho0)):
        caps["impact"] = rho0
        return CTTube(rho0, theta, pv, caps, bool(rho0 == 0), 0)
    # grid 0 ≤ y ≤ h (both signs): ρ_j = p(−α) y_j² is admissible iff max g over |y| ≤ y_j is < ρ_j
    h = math.sqrt(rho0 / float(pm))
    y = np.linspace(0.0, h, int(n_grid))
    gy = np.asarray(_impact_on_grid(design, jnp.asarray(y)))
    run_max = np.maximum.accumulate(gy)
    rho_j = float(pm) * y**2
    ok = (run_max < rho_j) & (rho_j > 0)
    rho_imp = rho0 if ok[-1] else (float(rho_j[np.flatnonzero(ok)[-1]]) if ok.any() else 0.0)
    caps["impact"] = rho_imp
    return CTTube(min(rho0, rho_imp), theta, pv, caps, bool(ok.any()), int(n_grid))
