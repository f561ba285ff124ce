"""Validated (proven) region of attraction of the CT loop on the section θ = 0 (issue 12, item 3).

The CT loop's SOS estimates (``analysis.ct_certificate``, ``analysis.ct_tube``) certify a Taylor
model of V̇ on sections; none of them proves recovery of the hybrid system. This module proves a
statement about the true reduced closed loop (eq. 2, the law ``control.CTTorso`` runs, the
impact of eq. 4) by ball arithmetic (python-flint's ``arb``), in the manner of
``analysis.validated`` for the DT loop:

    every start y ∈ [a, b] on θ = 0 (y = θ̇ − θ̇*(0), b < −θ̇*(0): θ̇0 < 0) walks every step and
    converges to the closed-loop gait.

**The flow as a scalar ODE.** On a swing phase θ̇ ≠ 0, so θ can be the independent variable
(Hénon's trick, as the θ engine does) and E = θ̇² obeys

    dE/dθ = 2 θ̈ = F(θ, E) = −2 (m2 l1 l2 sin(θ − φ) E + g̃(θ, φ)) / m̃(θ, φ),
    φ = clip(φ0 + k(θ)(−√E − θ̇*(θ)), γ + ε, π/2 + γ − ε)

(``reduced_dynamics`` with θ̇ = −√E; k the design's degree-64 Chebyshev interpolant, evaluated
by the same Clenshaw recurrence; θ̇*(θ) the closed form of ``control.transverse``). F is
analytic where the clip is inactive or saturated and Lipschitz in E wherever E > 0.

1. *Validated integration* (:func:`arb_flow`). Moore's interval Taylor method: on a step
   [θ_j, θ_j + h] an a priori box B with E_j + [0, h]·F([θ_j, θ_j + h], B) ⊂ B encloses the
   solution (Picard–Lindelöf); B > 0 proves that no start in the ball stalls there. Where the
   clip's branch is the same on the whole box, E(θ_j + h) ∈ Σ_{i≤p} e_i h^i + e_{p+1}(box) h^{p+1}
   (Taylor coefficients by Picard iteration on ``arb_series``; the last over the box: the
   Lagrange remainder). Where the box meets the clip's kink, the step is the mean-value form
   E_j + h F(box) on a short step. The step halves until one of them proves.
2. *Monotone map.* Solutions of a scalar ODE that is Lipschitz in E cannot cross, so the flow
   maps an interval of E onto the interval between the flows of its ends, and an interval of
   starts walks if its two ends do (their E stays positive, so does every E between them). A
   cell [u, v] of y is thus enclosed by two *point* flows to θ = −α, the impact ball
   θ̇⁺ = ξ_r(φ⁻) θ̇⁻ evaluated on the whole pre-impact interval (φ⁻ the clipped law at −α), and the
   point flows of that ball's two ends from θ = α to 0.
3. *Contraction core* (:func:`arb_lipschitz`): for a ball of starts, E_a − E_b obeys a linear
   scalar ODE with coefficient in the hull of ∂F/∂E (Lebourg's mean value theorem; at the kink
   the hull of both branches), so the flow's Lipschitz factor lies in exp(Σ_j h_j ∂F/∂E(box_j)).
   With the impact's and the square roots' derivatives over their balls, that bounds |P'| on a
   core C = [−r, r]; P(C) ⊂ C and λ < 1 give Banach's unique fixed point and convergence.
4. *Cover outward from the core*: the induction of ``analysis.validated`` (a cell joins the
   proven set S when its image lies in S), the same ``_grow``.

**What is not proven.** Starts with θ̇0 ≥ 0 (y ≥ −θ̇*(0)): such a start first rolls back and turns
(E = 0: θ is not a coordinate there); the cover stops short of it. The lower end is finite (the
CT law has no affine tail like the DT loop's clipped tail), given by ``lower``. The floats of the
design (φ0, θ̇*(0), the Chebyshev coefficients of k, the wheel) are taken as exact reals, α = π/n
and the clip's π/2 use the exact π; the simulation's own discretisation error is not part of the
claim (it is about the true closed loop, which the θ engine approximates to ~1e-14).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from flint import arb, arb_poly, arb_series, ctx

from rimless_jax.analysis.validated import (
    PRECISION_BITS,
    ArbWheel,
    _check_box,
    _clip,
    _check_arguments,
    _Cover,
    _grow,
    _prove_core,
    _reduced_mass,
    _sq,
    _W,
    _xi,
)
from rimless_jax.errors import RimlessError

__all__ = ["ArbCT", "ArbCTStep", "ValidatedCT", "arb_ct_section_step", "arb_ct_step", "arb_flow", "arb_flow_pair",
           "arb_lipschitz", "certify_ct", "certify_ct_section"]

TAYLOR_ORDER = 12
"""Order p of the validated Taylor steps."""

MAX_STEP = 0.02
"""Longest θ step of the validated integration [rad] (α/8 for the paper's wheel)."""

MIN_STEP = 1e-9
"""Shortest θ step before a flow is reported unproven [rad]."""


@dataclass(frozen=True)
class ArbCT:
    """The wheel and the CT law as exact reals (build with :meth:`from_design`)."""

    wheel: ArbWheel
    """The wheel, φ0, θ̇*(0) (``theta_dot_star``) and the clip (its ``K`` is unused: 0)."""
    k_cheb: tuple
    """Chebyshev coefficients of k(θ/α) [s] (``CTDesign.k_cheb``)."""
    pi0_2: arb
    """(m̃(0, φ0) θ̇*(0))², the nominal orbit's first-integral level."""
    W0: arb
    """W(0) at φ0."""

    @property
    def theta_dot_star(self) -> arb:
        """θ̇*(0) [rad/s], the section's set point (the proof's y = θ̇0 − θ̇*(0))."""
        return self.wheel.theta_dot_star

    @classmethod
    def from_design(cls, design) -> "ArbCT":
        """The exact-real wheel and law of a ``control.CTDesign``.

        Arguments:
            design: a ``control.CTDesign`` (scalar parameters).

        Returns:
            The :class:`ArbCT`.

        Raises:
            RimlessError: a batched (array-valued) or non-finite parameter or design value.
        """
        k = np.asarray(design.k_cheb, dtype=np.float64)
        if k.ndim != 1 or not np.all(np.isfinite(k)):
            raise RimlessError("validated CT certificate: the design's gain k must be finite and unbatched")
        w = ArbWheel.from_values(design.params, K=0.0, phi0=design.phi0, theta_dot_star=design.theta_dot0,
                                 label="validated CT certificate")
        with ctx.workprec(PRECISION_BITS):
            zero = arb(0)
            pi0_2 = _sq(_reduced_mass(zero, w.phi0, w) * w.theta_dot_star)
            return cls(wheel=w, k_cheb=tuple(arb(float(c)) for c in k), pi0_2=pi0_2, W0=_W(zero, w.phi0, w))


# --- the closed loop's vector field in θ (arb or arb_series arguments) ----------------------------------


def _gain(th, c: ArbCT, shift=None):
    """k(θ) by the Clenshaw recurrence of ``control.ct.clenshaw`` on x = θ/α (θ in [−α, α]).

    On a point θ (or a series θ0 + s with a point θ0) the recurrence itself. On a wide ball it
    explodes (each of its 64 steps doubles the width), so a ball or a series on a ball uses
    ``shift`` = (θj, κ): the exact Taylor expansion k(θj + u) = Σ κ_i u^i of the polynomial k at
    a point θj (:func:`_gain_shift`), evaluated by Horner's rule at u = θ − θj.
    """
    if shift is None:
        x = th / c.wheel.alpha
        b1, b2 = 0 * x, 0 * x
        for ck in c.k_cheb[:0:-1]:
            b1, b2 = 2 * x * b1 - b2 + ck, b1
        return x * b1 - b2 + c.k_cheb[0]
    thj, kappa = shift
    u = th - thj
    acc = 0 * u + kappa[-1]
    for ki in kappa[-2::-1]:
        acc = acc * u + ki
    return acc


def _gain_shift(thj: arb, c: ArbCT):
    """(θj, κ): the coefficients of k(θj + u) in u, exactly (Clenshaw on ``arb_poly``)."""
    x = arb_poly([thj, arb(1)]) * (1 / c.wheel.alpha)
    b1, b2 = arb_poly([]), arb_poly([])
    for ck in c.k_cheb[:0:-1]:
        b1, b2 = 2 * x * b1 - b2 + ck, b1
    return thj, (x * b1 - b2 + c.k_cheb[0]).coeffs()


def _gravity(th, phi, w: ArbWheel):
    """g̃ = −m_t g l1 sin(θ − γ) + m2 g l2 sin(φ − γ) (``model.dynamics.reduced_gravity``)."""
    return -w.m_total * w.g * w.l1 * (th - w.gamma).sin() + w.m2 * w.g * w.l2 * (phi - w.gamma).sin()


def _level(th, c: ArbCT):
    """Q(θ) = π0² − 2 (W(θ) − W(0)) at φ0, Q' = −2 m̃ g̃ (so θ̇* = −√Q / m̃).

    W is a difference of large terms, so on a wide ball its interval value is useless (Q of a
    0.05 rad box would contain 0). A ball uses the mean-value form Q(mid) + (θ − mid) Q'(θ), and
    a series θ0 + s that constant term plus the integral of the series of Q'.
    """
    w = c.wheel
    dQ = lambda t: -2 * _reduced_mass(t, w.phi0, w) * _gravity(t, w.phi0, w)
    if isinstance(th, arb_series):
        co = th.coeffs()
        n = th.prec
        return arb_series([_level(co[0], c)] + dQ(th).integral().coeffs()[1:n], prec=n)
    if th.is_exact():
        return c.pi0_2 - 2 * (_W(th, w.phi0, w) - c.W0)
    m = arb(th.mid())
    return _level(m, c) + (th - m) * dQ(th)


def _nominal(th, c: ArbCT):
    """θ̇*(θ) = −√Q(θ)/m̃(θ, φ0) (``control.transverse.nominal_theta_dot``; Q: :func:`_level`)."""
    return -_level(th, c).sqrt() / _reduced_mass(th, c.wheel.phi0, c.wheel)


def _field(th, E, phi, w: ArbWheel):
    """F = 2θ̈ of eq. (2) at θ̇ = −√E: −2 (m2 l1 l2 sin(θ − φ) E + g̃(θ, φ)) / m̃(θ, φ)."""
    return -2 * (w.m2 * w.l1 * w.l2 * (th - phi).sin() * E + _gravity(th, phi, w)) / _reduced_mass(th, phi, w)


def _branch(u: arb, w: ArbWheel) -> str:
    """Which branch of the clip the unclipped law's ball u is on: 'free', 'lo', 'hi' or 'kink'."""
    if bool(u > w.clip_lo) and bool(u < w.clip_hi):
        return "free"
    if bool(u < w.clip_lo):
        return "lo"
    if bool(u > w.clip_hi):
        return "hi"
    return "kink"


def _law(th, E, gain, nominal, branch: str, w: ArbWheel):
    """φ on a branch: φ0 + k (−√E − θ̇*) where free, the clip bound where saturated."""
    if branch == "free":
        return w.phi0 + gain * (-E.sqrt() - nominal)
    return (w.clip_lo if branch == "lo" else w.clip_hi) + 0 * th


def _unclipped_ball(th: arb, E: arb, c: ArbCT, shift=None) -> arb:
    return c.wheel.phi0 + _gain(th, c, shift) * (-E.sqrt() - _nominal(th, c))


def _phi_ball(th: arb, E: arb, c: ArbCT, shift=None) -> arb:
    """φ = clip(φ0 + k(θ)(−√E − θ̇*(θ))) on a ball (every point's exact value inside)."""
    return _clip(_unclipped_ball(th, E, c, shift), c.wheel.clip_lo, c.wheel.clip_hi)


def _dfield_dE(th: arb, E: arb, c: ArbCT, shift=None) -> arb:
    """∂F/∂E over a box (forward-mode ``arb_series`` in E; at the clip's kink the hull of both branches)."""
    w = c.wheel
    u = _unclipped_ball(th, E, c, shift)
    br = _branch(u, w)
    Es = arb_series([E, arb(1)], prec=2)
    if br == "free":
        phi = w.phi0 + _gain(th, c, shift) * (-Es.sqrt() - _nominal(th, c))
    else:
        slope = arb(0) if br != "kink" else arb(0).union(-_gain(th, c, shift) / (2 * E.sqrt()))
        phi = arb_series([_clip(u, w.clip_lo, w.clip_hi), slope], prec=2)
    return _field(th, Es, phi, w)[1]


# --- validated integration --------------------------------------------------------------------------


@dataclass
class _Flow:
    """A validated flow of E from θ0 to θ1."""

    E: arb | None
    """E(θ1) (None: not proven)."""
    why: str
    """Why not proven ('' if proven)."""
    log_lipschitz: arb
    """Σ h_j ∂F/∂E(box_j): the flow's Lipschitz factor lies in exp(this) (see the module, 3)."""
    steps: int
    """Validated steps taken."""


def _series_solution(th0: arb, E0: arb, n: int, c: ArbCT, branch: str, shift=None) -> list:
    """Taylor coefficients e_0..e_n of E(θ0 + s) through (θ0, E0) on a branch (Picard iteration)."""
    w = c.wheel
    if ctx.cap < n + 1:  # series arithmetic truncates at ctx.cap, whatever a series' own prec
        raise RuntimeError("validated CT: ctx.cap is below the Taylor order (use arb_flow)")
    ths = arb_series([th0, arb(1)], prec=n + 1)
    gain = _gain(ths, c, shift) if branch == "free" else None
    nominal = _nominal(ths, c) if branch == "free" else None
    x = arb_series([E0], prec=n + 1)
    for m in range(1, n + 1):  # iteration m fixes coefficient m: a series of length m suffices for it
        cut = lambda z: arb_series(z.coeffs()[:m], prec=m)
        f = _field(cut(ths), cut(x), _law(cut(ths), cut(x), cut(gain) if gain is not None else None,
                                           cut(nominal) if nominal is not None else None, branch, w), w)
        x = arb_series([E0] + f.integral().coeffs()[1 : m + 1], prec=n + 1)
    co = x.coeffs()
    return co + [arb(0)] * (n + 1 - len(co))


def _a_priori(th0: arb, E0: arb, h: arb, c: ArbCT, shift):
    """(Θ, B, F(Θ, B)) with E0 + [0, h] F(Θ, B) ⊂ B, or None (a box with E > 0 was not found)."""
    th_box = th0.union(th0 + h)
    span = arb(0).union(arb(h))
    f0 = _field(th0, E0, _phi_ball(th0, E0, c), c.wheel)
    B = E0.union(E0 + h * f0)
    B = B + arb(0, 0.5 * float((h * f0).abs_upper()) + 1e-30 + float(E0.rad()))
    for _ in range(12):
        if not bool(B > 0):
            return None
        FB = _field(th_box, B, _phi_ball(th_box, B, c, shift), c.wheel)
        if not FB.is_finite():
            return None
        Bn = E0 + span * FB
        if bool(Bn.lower() > B.lower()) and bool(Bn.upper() < B.upper()):
            for _ in range(3):  # B encloses the solution, so does E0 + [0, h] F(Θ, B): tighten
                FB = _field(th_box, Bn, _phi_ball(th_box, Bn, c, shift), c.wheel)
                Bn = Bn.intersection(E0 + span * FB)
            return th_box, Bn, FB
        m = Bn.union(B)
        B = m + arb(0, 0.2 * float(m.rad()) + 1e-30)
    return None


def _try_step(th0: arb, E0: arb, h: arb, c: ArbCT):
    """One validated step of length h (a ball: the last step ends on the exact end angle).

    Returns (E(θ0 + h), Θ, B, branch, the gain's expansion at θ0) or None.
    """
    shift = _gain_shift(th0, c)
    ap = _a_priori(th0, E0, h, c, shift)
    if ap is None:
        return None
    th_box, B, FB = ap
    br = _branch(_unclipped_ball(th_box, B, c, shift), c.wheel)
    if br == "kink":
        E1 = E0 + h * FB  # mean-value form: E1 − E0 = ∫ F over the step, F in F(box)
    else:
        p = TAYLOR_ORDER
        e = _series_solution(th0, E0, p, c, br)
        rem = _series_solution(th_box, B, p + 1, c, br, shift)[p + 1]  # Lagrange remainder over the box
        E1 = rem * h ** (p + 1) + sum((ei * h**i for i, ei in enumerate(e)), arb(0))
        if not bool(E1.overlaps(B)):  # both enclose E(θ0 + h): disjoint means a bug, not a proof
            return None
        E1 = E1.intersection(B)
    if not (E1.is_finite() and bool(E1 > 0)):
        return None
    return E1, th_box, B, br, shift


WIDTH_PER_RAD = 1e-12
"""Accepted growth of an enclosure's radius per radian of θ beyond its share of the start ball's
(local error control of :func:`arb_flow`; a wider step is retried at half the length)."""


def _too_wide(E0: arb, E1: arb, h: float) -> bool:
    grow = float(E1.rad()) - float(E0.rad()) * (1 + 50 * h)
    return grow > WIDTH_PER_RAD * h * max(1.0, float(abs(E1.mid())))


def arb_flow(E0, theta0, theta1, c: ArbCT, *, lipschitz: bool = False) -> _Flow:
    """Validated solution of dE/dθ = F(θ, E) from θ0 to θ1 for every E0 in a ball (module, 1).

    Arguments:
        E0: the ball (or float) of E = θ̇² at θ0 [rad²/s²], > 0.
        theta0: the start angle [rad] (float or exact ``arb``, e.g. ±α).
        theta1: the end angle [rad].
        c: the law and wheel (:meth:`ArbCT.from_design`).
        lipschitz: also accumulate Σ h_j ∂F/∂E over the step boxes (module, 3).

    Returns:
        A ``_Flow``: ``E`` encloses E(θ1) of every start in the ball (None, with ``why``, where a
        step cannot be proven: a box that reaches E ≤ 0, a stall, or a step below ``MIN_STEP``).
    """
    cap = ctx.cap
    try:
        ctx.cap = TAYLOR_ORDER + 2
        return _flow((arb(E0),), arb(theta0), arb(theta1), c, lipschitz)
    finally:
        ctx.cap = cap


def _flow(starts: tuple, th, end, c: ArbCT, lipschitz: bool) -> _Flow:
    """Flows of every start on one sequence of steps (so their boxes can be joined, module 3)."""
    with ctx.workprec(PRECISION_BITS):
        sign = 1.0 if float((end - th).mid()) > 0 else -1.0
        h = MAX_STEP
        loglip, steps = arb(0), 0
        while True:
            left = abs(float((end - th).mid()))
            last = left <= h
            step = (end - th) if last else arb(sign * h)
            got = [_try_step(th, E, step, c) for E in starts]
            if all(g is not None for g in got) and min(h, left) / 2 >= MIN_STEP and any(
                    _too_wide(E, g[0], min(h, left)) for E, g in zip(starts, got)):
                got = [None]  # a proven but loose step: a shorter one is tighter (k's Taylor terms, module 1)
            if any(g is None for g in got):
                if min(h, left) / 2 < MIN_STEP:
                    where = ", ".join(E.str(6, radius=True) for E in starts)
                    return _Flow(None, f"no validated step at theta = {float(th.mid()):.6g} from E in {where} "
                                 "(a stall, or E is not proven positive)", loglip, steps)
                h = min(h, left) / 2
                continue
            starts = tuple(g[0] for g in got)
            steps += 1
            if lipschitz:  # every trajectory between the ends lies in the hull of their boxes (monotone flow)
                B = got[0][2]
                for g in got[1:]:
                    B = B.union(g[2])
                loglip = loglip + step * _dfield_dE(got[0][1], B, c, got[0][4])
            if last:
                return _Flow(starts if len(starts) > 1 else starts[0], "", loglip, steps)
            th = th + step
            h = min(MAX_STEP, 1.25 * h) if all(g[3] != "kink" for g in got) else h


def arb_flow_pair(E_a, E_b, theta0, theta1, c: ArbCT) -> _Flow:
    """The flows of two starts E_a, E_b on one step sequence, with the flow's Lipschitz factor on
    the whole interval between them (module, 3): ``E`` is the pair of end balls (or None) and
    ``log_lipschitz`` holds log((E_1(x) − E_1(z))/(x − z)) for all starts x ≠ z between E_a and E_b.
    """
    cap = ctx.cap
    try:
        ctx.cap = TAYLOR_ORDER + 2
        return _flow((arb(E_a), arb(E_b)), arb(theta0), arb(theta1), c, True)
    finally:
        ctx.cap = cap


# --- the closed-loop step from the section ------------------------------------------------------------


@dataclass(frozen=True)
class ArbCTStep:
    """Enclosures of one closed-loop CT step from the section over a box of y (all ``arb``)."""

    y: arb
    """The box of y = θ̇0 − θ̇*(0) [rad/s]."""
    theta_dot0: arb
    """θ̇0 [rad/s]."""
    theta_dot_pre: arb | None
    """θ̇ just before heel-strike at θ = −α [rad/s] (None: not proven to get there)."""
    phi_pre: arb | None
    """φ at heel-strike (the clipped law at −α) [rad]."""
    theta_dot_post: arb | None
    """θ̇⁺ = ξ_r(φ) θ̇⁻ at θ = +α [rad/s]."""
    y_next: arb | None
    """P(y) = θ̇1 − θ̇*(0) [rad/s] (None: not proven)."""
    why: str
    """The condition not proven ('' when the step walks on the whole box)."""

    @property
    def walks(self) -> bool:
        """Is the step proven to walk for every y of the box?"""
        return not self.why

    @property
    def contains_rest(self) -> bool:
        """Never: boxes with θ̇0 ≥ 0 are refused (module, "What is not proven")."""
        return False

    def unproven(self) -> list[str]:
        """The walking conditions not proven on the box (empty iff :attr:`walks`)."""
        return [self.why] if self.why else []


def _impact(thd_pre: arb, c: ArbCT):
    """(φ⁻, θ̇⁺) on a ball of θ̇⁻ at θ = −α: the clipped law there and eq. (4) with it."""
    w = c.wheel
    phi = _clip(w.phi0 + _gain(-w.alpha, c) * (thd_pre - _nominal(-w.alpha, c)), w.clip_lo, w.clip_hi)
    return phi, _xi(phi, w) * thd_pre


class _Flows:
    """Point flows of the two halves, memoised by their start (a cell shares its ends with its neighbours)."""

    def __init__(self, c: ArbCT):
        self.c, self.memo = c, {}

    def __call__(self, E: arb, half: str) -> _Flow:
        a = self.c.wheel.alpha
        return self.between(E, 0.0, -a) if half == "pre" else self.between(E, a, 0.0)

    def between(self, E: arb, theta0, theta1) -> _Flow:
        """The flow of the ball E from θ0 to θ1 (floats or exact ``arb``), memoised."""
        # the exact balls (106-bit midpoints, radii), not their floats: distinct starts never share a flow
        key = tuple((v.mid().str(40, radius=False), float(v.rad())) for v in (arb(E), arb(theta0), arb(theta1)))
        if key not in self.memo:
            self.memo[key] = arb_flow(E, theta0, theta1, self.c)
        return self.memo[key]


def arb_ct_step(y, c: ArbCT, flows: _Flows | None = None) -> ArbCTStep:
    """Enclose one closed-loop CT step from (θ, θ̇) = (0, θ̇*(0) + y) for every y in a box (module, 2).

    Arguments:
        y: the box of y [rad/s] (an ``arb`` ball or a float); θ̇0 < 0 on all of it.
        c: the law and wheel (:meth:`ArbCT.from_design`).
        flows: memoised point flows (one per certificate run; None: a fresh one).

    Returns:
        The :class:`ArbCTStep`.
    """
    with ctx.workprec(PRECISION_BITS):
        return _step_to_section(y, 0.0, c.theta_dot_star, c, flows or _Flows(c))


def arb_ct_section_step(y, theta: float, c: ArbCT, flows: _Flows | None = None) -> ArbCTStep:
    """Enclose the CT loop's flow from a start on another section to θ = 0, for every y in a box.

    The start (θ_i, θ̇*(θ_i) + y), θ_i ∈ (−α, α], θ_i ≠ 0: for θ_i < 0 the swing to −α, the impact and
    the swing from +α to 0; for θ_i > 0 the swing to 0. The flow of E is monotone (module, 2), so
    the two ends' point flows enclose every start of the box (and it walks if both ends do).

    Arguments:
        y: the box of y = θ̇0 − θ̇*(θ_i) [rad/s] (``arb`` or float); θ̇0 < 0 on all of it.
        theta: θ_i [rad] (a float, read as an exact real), not 0.
        c: the law and wheel.
        flows: memoised point flows.

    Returns:
        The :class:`ArbCTStep`; its ``y_next`` is θ̇ − θ̇*(0) on arrival at θ = 0.
    """
    _check_section(theta, c, "arb_ct_section_step")
    with ctx.workprec(PRECISION_BITS):
        return _step_to_section(y, float(theta), _nominal(arb(float(theta)), c), c, flows or _Flows(c))


def _check_section(theta, c: ArbCT, label: str) -> float:
    """θ_i as a float in (−α, α] without 0, or a RimlessError naming ``label``."""
    alpha = float(c.wheel.alpha.mid())
    ok = isinstance(theta, (int, float)) and not isinstance(theta, bool)
    th = float(theta) if ok else math.nan
    if not (math.isfinite(th) and th != 0.0 and -alpha < th <= alpha):
        raise RimlessError(f"{label}: theta must be a number in (-alpha, alpha] without 0 (alpha = {alpha:.6g} rad; "
                           "a start at -alpha is on the impact surface)")
    return th


def _step_to_section(y, theta: float, star: arb, c: ArbCT, flows: _Flows) -> ArbCTStep:
    """From (θ, star + y) to the next arrival at θ = 0: θ ≤ 0 through heel-strike, θ > 0 directly."""
    y = arb(y)
    thd0 = star + y
    none = dict(theta_dot_pre=None, phi_pre=None, theta_dot_post=None, y_next=None)
    if not bool(thd0 < 0):
        return ArbCTStep(y=y, theta_dot0=thd0, why="theta_dot0 < 0 (no roll-back start)", **none)
    Es = [_sq(star + arb(e)) for e in (y.lower(), y.upper())]
    thd_pre = phi = thd_post = None
    if theta <= 0:
        ends = [flows.between(E, theta, -c.wheel.alpha) for E in Es]
        if any(f.E is None for f in ends):
            bad = next(f for f in ends if f.E is None)
            return ArbCTStep(y=y, theta_dot0=thd0, why=f"reaches heel-strike: {bad.why}", **none)
        thd_pre = -ends[0].E.union(ends[1].E).sqrt()
        phi, thd_post = _impact(thd_pre, c)
        if not bool(thd_post < 0):  # the post-impact flow is written for θ̇ = −√E
            return ArbCTStep(y=y, theta_dot0=thd0, theta_dot_pre=thd_pre, phi_pre=phi, theta_dot_post=thd_post,
                             y_next=None, why="theta_dot_post < 0 (the impact may reverse the wheel)")
        Ep = _sq(thd_post)
        post = [flows(arb(e), "post") for e in (Ep.lower(), Ep.upper())]
    else:
        post = [flows.between(E, theta, 0.0) for E in Es]
    if any(f.E is None for f in post):
        bad = next(f for f in post if f.E is None)
        half = "completes the post-impact half" if theta <= 0 else "reaches the section theta = 0"
        return ArbCTStep(y=y, theta_dot0=thd0, theta_dot_pre=thd_pre, phi_pre=phi, theta_dot_post=thd_post,
                         y_next=None, why=f"{half}: {bad.why}")
    thd1 = -post[0].E.union(post[1].E).sqrt()
    return ArbCTStep(y=y, theta_dot0=thd0, theta_dot_pre=thd_pre, phi_pre=phi, theta_dot_post=thd_post,
                     y_next=thd1 - c.theta_dot_star, why="")


def arb_lipschitz(y, c: ArbCT) -> arb:
    """Enclose the difference quotients of P over a box of y (module, 3): a ball that holds
    (P(y_a) − P(y_b))/(y_a − y_b) for all y_a ≠ y_b in the box (NaN-wide where not proven).

    Arguments:
        y: the box of y [rad/s] (``arb``), θ̇0 < 0 on it.
        c: the law and wheel.

    Returns:
        The ball (its ``abs_upper`` bounds |P'| on the box).
    """
    nan = arb("nan")
    with ctx.workprec(PRECISION_BITS):
        y = arb(y)
        thd0 = c.theta_dot_star + y
        if not bool(thd0 < 0):
            return nan
        a = c.wheel.alpha
        pre = arb_flow_pair(_sq(c.theta_dot_star + arb(y.lower())), _sq(c.theta_dot_star + arb(y.upper())), 0.0, -a, c)
        if pre.E is None:
            return nan
        thd_pre = -pre.E[0].union(pre.E[1]).sqrt()
        phi, thd_post = _impact(thd_pre, c)
        if not bool(thd_post < 0):
            return nan
        Ep = _sq(thd_post)
        post = arb_flow_pair(arb(Ep.lower()), arb(Ep.upper()), a, 0.0, c)
        if post.E is None:
            return nan
        # dθ̇⁺/dθ̇⁻ = ξ + ξ'(φ) φ_θ̇ θ̇⁻, φ_θ̇ = k(−α) where the clip is inactive, 0 where it is
        # saturated, their hull on the kink (Lebourg)
        w = c.wheel
        u = w.phi0 + _gain(-a, c) * (thd_pre - _nominal(-a, c))
        br = _branch(u, w)
        k_a = _gain(-a, c)
        slope = k_a if br == "free" else (arb(0) if br != "kink" else arb(0).union(k_a))
        dxi = _xi(arb_series([phi, arb(1)], prec=2), w)[1]
        d_impact = _xi(phi, w) + dxi * slope * thd_pre
        thd1 = -post.E[0].union(post.E[1]).sqrt()
        return (2 * thd0) * pre.log_lipschitz.exp() / (2 * thd_pre) * d_impact * (2 * thd_post) \
            * post.log_lipschitz.exp() / (2 * thd1)


# --- the proof -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ValidatedCT:
    """A validated CT region of attraction on θ = 0 (see the module docstring for what is proven)."""

    interval: tuple[float, float]
    """[a, b] of y = θ̇ − θ̇*(θ) on its section θ [rad/s] proven inside the ROA ((nan, nan) when nothing is)."""
    proven: bool
    """Did the proof go through (a contraction core was proven; the sides as far as ``interval``)?"""
    failure: str
    """Why each side stopped ('' when both reached their targets)."""
    core: tuple[float, float]
    """The contraction core [−r, r] [rad/s]."""
    core_lipschitz: float
    """λ: proven bound on |P'| over the core."""
    fixed_point_bound: float
    """Proven bound on |y_f| of the closed-loop gait [rad/s]."""
    rollback_edge: float
    """−θ̇*(θ) [rad/s]: starts at or above it roll back first and are not covered."""
    boxes: int
    """Cells proven (core and cover)."""
    evaluations: int
    """Cell enclosures computed (proven or not)."""
    flows: int
    """Validated point flows integrated."""
    min_box: float
    """Narrowest cell of the cover [rad/s]."""
    seconds: float
    """Wall time [s]."""
    theta_dot_star: float
    """θ̇*(θ) of the design's nominal orbit on the section [rad/s]."""
    phi0: float
    """φ0 [rad]."""
    clip: tuple[float, float]
    """The torso clip [γ + ε, π/2 + γ − ε] [rad]."""
    theta: float = 0.0
    """The section θ [rad] (0: :func:`certify_ct`; else :func:`certify_ct_section`)."""

    def contains(self, y: float) -> bool:
        """Is y [rad/s] in the certified interval?"""
        lo, hi = self.interval
        return self.proven and lo <= y <= hi


CT_CORE_RADII = (0.25, 0.1, 0.05, 0.02, 0.01)
"""Core radii r tried in turn [rad/s] (capped at half the distance to the roll-back edge)."""


def certify_ct(design, *, lower: float = -3.0, upper: float | None = None, width: float = 0.05,
               min_width: float = 1e-6, core_boxes: int = 8) -> ValidatedCT:
    """The largest validated interval of the CT loop on θ = 0 that the cover reaches (module docstring).

    Arguments:
        design: a ``control.CTDesign`` (its φ0, θ̇*(0), gain k and wheel).
        lower: how far down the cover goes [rad/s] (< 0; the CT law has no proven tail).
        upper: how far up [rad/s] (> 0); None: to just below the roll-back edge −θ̇*(0)
            (θ̇0 = −1e-3 |θ̇*(0)|).
        width: the widest cell [rad/s].
        min_width: the narrowest cell before a side stops [rad/s].
        core_boxes: cells of the contraction core's cover.

    Returns:
        The :class:`ValidatedCT`; ``proven`` False (interval NaN) only when no contraction core
        was proven; otherwise ``failure`` says where and why each side stopped short.

    Raises:
        RimlessError: a bad argument (naming it), or a batched design.
    """
    t0 = time.perf_counter()
    _check_arguments(lower, upper, width, min_width, core_boxes, label="validated CT certificate")
    c = ArbCT.from_design(design)
    flows = _Flows(c)
    step = lambda box, w: arb_ct_step(box, w, flows)
    edge = -float(c.theta_dot_star.mid())
    top = edge * (1 - 1e-3) if upper is None else min(float(upper), edge * (1 - 1e-3))
    nan = math.nan
    why, lam, spent, r = "no core radius fits", nan, 0, nan
    for r in CT_CORE_RADII:
        if r > 0.5 * edge or r >= -lower or r >= top:
            continue
        cover = _Cover()
        why, lam = _prove_core(c, r, core_boxes, cover, step=step, derivative=arb_lipschitz)
        spent += cover.evaluations
        if not why:
            break
    cover = cover if not why else _Cover()
    cover.evaluations = spent

    def result(interval, proven, failure, yf):
        return ValidatedCT(
            interval=(float(interval[0]), float(interval[1])), proven=proven, failure=failure,
            core=(-float(r), float(r)) if proven else (nan, nan), core_lipschitz=float(lam), fixed_point_bound=yf,
            rollback_edge=edge, boxes=cover.boxes, evaluations=cover.evaluations, flows=len(flows.memo),
            min_box=float(cover.min_box) if math.isfinite(cover.min_box) else nan,
            seconds=time.perf_counter() - t0, theta_dot_star=-edge, phi0=float(c.wheel.phi0.mid()),
            clip=(float(c.wheel.clip_lo.mid()), float(c.wheel.clip_hi.mid())),
        )

    if why:
        return result((nan, nan), False, why, nan)
    cover.add(-r, r)
    p0 = step(arb(0), c).y_next
    yf = float(p0.abs_upper()) / (1 - lam)
    lo, why_lo = _grow(c, -r, float(lower), cover, width, min_width, step=step)
    hi, why_hi = _grow(c, r, top, cover, width, min_width, step=step)
    fail = "; ".join(s for s in (why_lo and f"lower side stopped {why_lo}", why_hi and f"upper side stopped {why_hi}")
                     if s)
    return result((lo, hi), True, fail, yf)


SECTION_START = 0.01
"""Half-width of the first cell [−r, r] of a section's cover [rad/s] (y = 0 is the nominal orbit,
which arrives at y = 0 on θ = 0: deep inside the proven interval)."""


def certify_ct_section(design, theta: float, base: ValidatedCT, *, lower: float = -3.0,
                       upper: float | None = None, width: float = 0.25, min_width: float = 1e-2) -> ValidatedCT:
    """A validated interval of the CT loop on the section θ_i: the starts whose flow to θ = 0 walks and
    lands inside ``base``'s proven interval (so they walk every step and converge: ``base``'s claim).

    The cover grows from a cell around y = 0 outward (``analysis.validated``'s induction with the
    θ = 0 interval as the target), each cell enclosed by :func:`arb_ct_section_step`; it stops where a
    cell's image leaves the target, the start may stall before θ = 0 (θ_i above the apex θ_a, the potential's top), or θ̇0
    reaches 0 (roll-back starts are not covered).

    Arguments:
        design: the ``control.CTDesign`` of ``base``.
        theta: θ_i ∈ (−α, α], θ_i ≠ 0 [rad] (θ = −α is the impact surface itself: not a swing start).
        base: the proven θ = 0 interval (:func:`certify_ct`, ``proven`` True).
        lower: how far down the cover goes [rad/s] (< 0).
        upper: how far up [rad/s] (> 0); None: to just below the section's roll-back edge −θ̇*(θ_i).
        width: the widest cell [rad/s] (wider than at θ = 0: a cell only has to land inside the
            proven interval, not in a growing cover).
        min_width: the narrowest cell before a side stops [rad/s] (coarser than at θ = 0: a side
            that ends at a stall edge bisects towards it with ever slower flows).

    Returns:
        A :class:`ValidatedCT` for the section (its core, Lipschitz bound and fixed-point bound
        are ``base``'s; ``rollback_edge`` is −θ̇*(θ_i)).

    Raises:
        RimlessError: θ_i = 0 or outside (−α, α], ``base`` not proven, or a bad argument.
    """
    t0 = time.perf_counter()
    _check_arguments(lower, upper, width, min_width, 1, label="validated CT section certificate")
    c = ArbCT.from_design(design)
    theta = _check_section(theta, c, "validated CT section certificate")
    if not base.proven:
        raise RimlessError("validated CT section certificate: the theta = 0 certificate `base` is not proven")
    mine = (float(c.theta_dot_star.mid()), float(c.wheel.phi0.mid()),
            (float(c.wheel.clip_lo.mid()), float(c.wheel.clip_hi.mid())))
    if base.theta != 0.0 or (base.theta_dot_star, base.phi0, tuple(base.clip)) != mine:
        raise RimlessError("validated CT section certificate: `base` is not this design's theta = 0 certificate "
                           f"(theta_dot*(0), phi0, clip = {mine}; base has {base.theta_dot_star, base.phi0, base.clip} "
                           f"at theta = {base.theta})")
    a0, b0 = base.interval
    target = lambda e: bool(e > arb(a0)) and bool(e < arb(b0))
    flows = _Flows(c)
    step = lambda box, w: arb_ct_section_step(box, theta, c, flows)
    with ctx.workprec(PRECISION_BITS):
        star = float(_nominal(arb(theta), c).mid())
    edge = -star
    cover = _Cover()
    nan = math.nan
    r = min(SECTION_START, 0.5 * edge)
    why = _check_box(-r, r, c, cover, target=target, step=step)

    def result(interval, proven, failure):
        return ValidatedCT(
            interval=(float(interval[0]), float(interval[1])), proven=proven, failure=failure, core=base.core,
            core_lipschitz=base.core_lipschitz, fixed_point_bound=base.fixed_point_bound, rollback_edge=edge,
            boxes=cover.boxes, evaluations=cover.evaluations, flows=len(flows.memo),
            min_box=float(cover.min_box) if math.isfinite(cover.min_box) else nan,
            seconds=time.perf_counter() - t0, theta_dot_star=star, phi0=base.phi0, clip=base.clip, theta=theta)

    if why:
        return result((nan, nan), False, f"the first cell [{-r:g}, {r:g}]: {why}")
    cover.add(-r, r)
    cover.boxes += 1
    cover.min_box = 2 * r
    lo, why_lo = _grow(c, -r, float(lower), cover, width, min_width, step=step, target=target, rest=edge)
    top = edge * (1 - 1e-3) if upper is None else min(float(upper), edge * (1 - 1e-3))
    hi, why_hi = _grow(c, r, top, cover, width, min_width, step=step, target=target, rest=edge)
    fail = "; ".join(s for s in (why_lo and f"lower side stopped {why_lo}", why_hi and f"upper side stopped {why_hi}")
                     if s)
    return result((lo, hi), True, fail)
