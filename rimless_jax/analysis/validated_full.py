"""A proven (ball-arithmetic) ellipsoid inside the full model's region of attraction under PFL + DT (issue 12, item 4).

The full model (eq. 1) with the PFL torque of eq. (11) tracking the DT reference: at the section
θ = 0 the DT law sets φ_ref = φ0 + K(θ̇ − θ̇*) for the step (eq. 7) and PFL makes the torso error
e = φ − φ_ref obey ë = −k_p e − k_d ė *exactly* (φ̇_ref = 0: the reference is constant on a step).
This module proves, by ball arithmetic (python-flint ``arb``, :data:`PRECISION_BITS` bits), on the
true closed loop:

    every section state y = (φ, θ̇, φ̇) with (y − y*)ᵀ S (y − y*) ≤ ρ walks every step and converges
    to the loop's cycle, which lies in that ellipsoid.

**The flow.** e(t) has a closed form (σ = −k_d/2, δ = σ² − k_p, C = cosh(√δ t), S = sinh(√δ t)/√δ,
continued to cos/sin for δ < 0 and to C = 1, S = t at δ = 0, the default gains' double pole):

    e(t) = e^{σt} [e0 C + (ė0 − σ e0) S],     ė(t) = σ e + e^{σt} [e0 δ S + (ė0 − σ e0) C],

and the sum of the two rows of eq. (1) (the torque cancels) gives the wheel

    θ̈ = −((m12 + m22) ë + n1 + n2) / (m11 + m12),   n1 = −s φ̇² − m_t g l1 sin(θ − γ),
    n2 = s θ̇² + m2 g l2 sin(φ − γ),   s = m2 l1 l2 sin(θ − φ),   m12 = −m2 l1 l2 cos(θ − φ),

with φ = φ_ref + e(t), φ̇ = ė(t). While θ̇ < 0 the wheel angle is the independent variable
(Hénon's trick, as ``simulate.theta``): z = (t, E = θ̇²) obeys dt/dθ = −1/√E, dE/dθ = 2θ̈, a 2-D
ODE whose torso enters only through the closed form (the torso's fast, damped error would make a
4-D interval enclosure wrap: its |Jacobian| grows ~exp(24 per rad) where the flow contracts).
A step is section → heel-strike θ = −α (E > 0 throughout) → the impact of eq. (3) (θ̇⁺ = ξ1 θ̇⁻,
φ̇⁺ = φ̇⁻ + ξ2 θ̇⁻, φ continuous, θ̇⁺ < 0) → θ = +α back to the section, φ_ref held.

**Validated integration** (Moore's interval Taylor method, as ``analysis.validated_ct``): on each
θ step an a priori box B with z_j + [0, h]·F(Θ, B) ⊂ B (Picard–Lindelöf; its E > 0 proves no start
stalls), Taylor coefficients of order :data:`TAYLOR_ORDER` by Picard iteration on ``arb_series``,
and the Lagrange remainder from the next coefficient over the box. Every quantity is a
second-order jet in y (value, ∂/∂y_i, ∂²/∂y_i∂y_j over ``arb``/``arb_series``: the first and second
variational equations ride along, their a priori box and remainder included), so one integration
over a box Y of starts encloses P(Y), DP(Y) and D²P(Y).

**Against wrapping: Taylor forms at checkpoints.** A plain interval integration of a box of starts
overestimates: its DP(Y) enclosure was 30× wider than DP's true spread over Y (the intervals lose
the correlation of the state's coordinates at every operation). So the map is run twice, from the
box's centre y_c (thin) and over the box, and at every checkpoint (each θ node, the impact, the
torso's closed form) a quantity q of the box run is intersected with its Taylor forms about the
centre, sound by Taylor's theorem with the Lagrange remainder on the convex Y:

    q(Y) ⊂ q(y_c) + ∇q(y_c)·(Y − y_c) + ½ (Y − y_c)ᵀ D²q(Y) (Y − y_c),
    ∂q/∂y_i(Y) ⊂ ∂q/∂y_i(y_c) + Σ_j ∂²q/∂y_i∂y_j(Y) (Y_j − y_c,j)

(:class:`_MeanValue`). DP(Y)'s enclosure is then within 1.12× of the spread of DP over Y's corners
(measured; the test asserts 1.5×), and the proven volume 144× the plain enclosure's (27× in ρ;
``benchmarks/check_full_certificate.py``; 213× and 36× with the earlier shape, r a quarter of the way).

**The certificate.** S solves the discrete Lyapunov equation Aᵀ S A − S = −I for A = J₀/r, J₀ the
(float) Jacobian DP(y*) and r 2 % of the way from its spectral radius to 1 (:data:`SHAPE_FRACTION`; so ‖L J₀ L⁻¹‖₂ < r;
S = LᵀL with L read as an exact real matrix). For a level ρ, with Y the box hull of the ellipsoid
𝓔_ρ = {V = ‖L(y − y*)‖² ≤ ρ}: if every start in Y walks (above), the DT reference is unclipped on Y,
and, with q > ‖L J L⁻¹‖₂ for every J in the Jacobian enclosure of Y (proven by q²I − MᵀM positive
definite, Sylvester's criterion on the interval matrix M = L[J]L⁻¹) and δ = P(y*) − y* (a point
enclosure),

    ‖L δ‖ + q √ρ < √ρ,

then by the mean value inequality on the convex 𝓔_ρ, P(𝓔_ρ) ⊂ 𝓔_ρ and P is a q-contraction in
‖L ·‖ there: Banach gives one fixed point in 𝓔_ρ and geometric convergence of every start.
ρ is maximised by bracketing and bisection on log ρ (:func:`certify_full`).

**What is not proven / decided here.** Only the DT reference: under CT the reference has the clip's
kink and its rate enters PFL's damping (not done; ``certified_volume`` stays null for CT with its
reason). The torque saturation must be off (u_max = ∞: PFL is then exact). The wheel's and the
design's floats are exact reals, α = π/n uses the exact π; the solver's own t_max is not part of
the claim (it is about the true loop; an upper bound on every phase's duration over the proven
set is reported, ``duration_upper``).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import equinox as eqx
import numpy as np
from flint import arb, arb_mat, arb_series, ctx

from rimless_jax.analysis.validated import PRECISION_BITS
from rimless_jax.errors import RimlessError

__all__ = ["ArbFullDT", "ValidatedFull", "arb_full_map", "certify_full"]

TAYLOR_ORDER = 12
"""Order p of the validated Taylor steps."""

STEPS_PER_PHASE = 16
"""Equal θ steps per swing phase (a step that does not prove is halved, :data:`MAX_HALVINGS` times)."""

MAX_HALVINGS = 8
"""How often a failing step is split in two before the phase is reported unproven."""

BISECTIONS = 5
"""Bisection steps on log ρ after the first bracket (:func:`certify_full`)."""

SHAPE_FRACTION = 0.02
"""Where r of the Lyapunov shape lies between DP(y*)'s spectral radius and 1 (:func:`certify_full`).

The proven volume at the paper's DT loop (spectral radius 0.477) against the fraction, measured
2026-12-22 (``certify_full(loop, shape_rate=...)``, benchmarks/README.md, "The full-model
certificate's Lyapunov shape"): 0 (r = the radius · (1 + 1e-6): S degenerates) 7.0e-10, 0.005 3.32e-4, 0.01 3.85e-4, **0.02
3.69e-4**, 0.03 3.36e-4, 0.05 2.94e-4, 0.1 2.21e-4, 0.25 1.50e-4 (the earlier default), 0.5 1.13e-4,
0.75 8.4e-5 rad·(rad/s)². Close to the radius the shape follows the linearisation's contraction
(long along the fast-decaying torso rate φ̇), which the true map keeps over a larger set; 0.02
keeps a margin from the collapse at 0 (the optimum lies between 0.005 and 0.02)."""


class Unproven(Exception):
    """A map enclosure that could not be proven (the reason: which condition failed, where)."""


# --- dual numbers over arb / arb_series: the map's value and its Jacobian in one pass ---------------


_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
"""The (i, j), i ≤ j, of the second derivatives a :class:`_Dual` carries (3 section coordinates)."""

_STRIDE = 10
"""Numbers per dual number in a flat list: the value, 3 first and 6 second derivatives."""


class _Dual:
    """A second-order jet in the section coordinates y: the value v, ∂v/∂y_i (``d``) and ∂²v/∂y_i∂y_j
    (``h``, over :data:`_PAIRS`), each an ``arb`` or an ``arb_series``."""

    __slots__ = ("v", "d", "h")

    def __init__(self, v, d, h):
        self.v, self.d, self.h = v, tuple(d), tuple(h)

    def __add__(self, o):
        if isinstance(o, _Dual):
            return _Dual(self.v + o.v, [a + b for a, b in zip(self.d, o.d)], [a + b for a, b in zip(self.h, o.h)])
        return _Dual(self.v + o, self.d, self.h)

    __radd__ = __add__

    def __neg__(self):
        return _Dual(-self.v, [-a for a in self.d], [-a for a in self.h])

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, _Dual):
            a, b = self, o
            h = [a.h[k] * b.v + a.d[i] * b.d[j] + a.d[j] * b.d[i] + a.v * b.h[k] for k, (i, j) in enumerate(_PAIRS)]
            return _Dual(a.v * b.v, [x * b.v + a.v * y for x, y in zip(a.d, b.d)], h)
        return _Dual(self.v * o, [a * o for a in self.d], [a * o for a in self.h])

    __rmul__ = __mul__

    def _chain(self, f0, f1, f2):
        """f(self) from f, f', f'' at the value (chain rule to second order)."""
        d = self.d
        return _Dual(f0, [f1 * a for a in d], [f2 * d[i] * d[j] + f1 * self.h[k] for k, (i, j) in enumerate(_PAIRS)])

    def inv(self):
        f0 = 1 / self.v
        f1 = -f0 * f0
        return self._chain(f0, f1, -2 * f1 * f0)

    def __truediv__(self, o):
        if isinstance(o, _Dual):
            return self * o.inv()
        return self * (1 / o)

    def __rtruediv__(self, o):
        return self.inv() * o

    def sin(self):
        s, c = self.v.sin(), self.v.cos()
        return self._chain(s, c, -s)

    def cos(self):
        s, c = self.v.sin(), self.v.cos()
        return self._chain(c, -s, -c)

    def exp(self):
        e = self.v.exp()
        return self._chain(e, e, e)

    def sqrt(self):
        r = self.v.sqrt()
        f1 = 1 / (2 * r)
        return self._chain(r, f1, -f1 / (2 * self.v))

    def flat(self) -> list:
        return [self.v, *self.d, *self.h]


def _unflat(xs) -> tuple[_Dual, ...]:
    return tuple(_Dual(xs[k], xs[k + 1 : k + 4], xs[k + 4 : k + _STRIDE]) for k in range(0, len(xs), _STRIDE))


def _const(c) -> _Dual:
    return _Dual(c, [0 * c] * 3, [0 * c] * 6)


def _seed(c, i: int) -> _Dual:
    """The section coordinate y_i at the value c (∂/∂y_i = 1)."""
    return _Dual(c, [arb(1) if j == i else arb(0) for j in range(3)], [arb(0)] * 6)


def _fn(x, name: str):
    """sin/cos/exp/sqrt of an arb, an arb_series or a dual number."""
    return getattr(x, name)()


# --- the wheel and the law as exact reals -------------------------------------------------------------


@dataclass(frozen=True)
class ArbFullDT:
    """The wheel, the DT law and the PFL gains as exact reals (build with :meth:`from_loop`)."""

    l1: arb
    l2: arb
    m1: arb
    m2: arb
    I1: arb
    I2: arb
    g: arb
    gamma: arb
    alpha: arb
    K: arb
    """DT gain [s]."""
    phi0: arb
    theta_dot_star: arb
    """The DT design's θ̇* at θ = 0 [rad/s] (the law's set point)."""
    clip_lo: arb
    clip_hi: arb
    kp: arb
    kd: arb

    @property
    def m_total(self):
        return self.m1 + self.m2

    @property
    def sigma(self):
        return -self.kd / 2

    @property
    def delta(self):
        return self.sigma * self.sigma - self.kp

    @classmethod
    def from_loop(cls, loop) -> "ArbFullDT":
        """The exact-real closed loop of an ``analysis.full_roa.FullLoop`` with the DT reference.

        Raises:
            RimlessError: the torque is not PFL on the plant's own parameters, its reference is not
                the DT law, the torque saturates (u_max finite), or a parameter is batched or not
                finite.
        """
        from rimless_jax.control.dt import DTTorso
        from rimless_jax.control.pfl import PFLTorque
        from rimless_jax.control.torso_range import PHI_EPS

        pol = loop.system.policy
        if not isinstance(pol, PFLTorque):
            raise RimlessError("validated full-model certificate: the torque must be the PFL law of eq. (11) "
                               f"(got {type(pol).__name__})")
        ref = pol.reference
        if not isinstance(ref, DTTorso):
            raise RimlessError("validated full-model certificate: only the DT reference is supported "
                               f"(got {type(ref).__name__}); the CT reference's clip kink is not handled")
        if np.isfinite(float(np.asarray(pol.u_max))):
            raise RimlessError("validated full-model certificate: needs PFLTorque.u_max = inf (a saturating "
                               "torque makes PFL inexact)")
        plant, model = loop.system.params, pol.params
        if not bool(eqx.tree_equal(plant, model)):
            raise RimlessError("validated full-model certificate: PFLTorque.params must equal the plant's "
                               "(PFL is exact only then)")

        def real(name, v):
            a = np.asarray(v, dtype=np.float64)
            if a.ndim != 0 or not np.isfinite(a):
                raise RimlessError(f"validated full-model certificate: {name} must be a finite scalar, got {v!r}")
            return arb(float(a))

        p, d = plant, ref.design
        with ctx.workprec(PRECISION_BITS):
            gamma = real("slope", p.slope)
            # the DT law clips with its design's slope (control.dt.dt_torso_angle), which a terrain
            # loop (control.terrain.with_slope) may leave different from the plant's
            gd = real("design slope", d.params.slope)
            return cls(l1=real("l1", p.l1), l2=real("l2", p.l2), m1=real("m1", p.m1), m2=real("m2", p.m2),
                       I1=real("I1", p.I1), I2=real("I2", p.I2), g=real("g", p.g), gamma=gamma,
                       alpha=arb.pi() / p.n_spokes, K=real("K", d.K), phi0=real("phi0", d.phi0),
                       theta_dot_star=real("theta_dot_star", d.theta_dot_star),
                       clip_lo=gd + arb(PHI_EPS), clip_hi=gd + arb.pi() / 2 - arb(PHI_EPS),
                       kp=real("kp", pol.kp), kd=real("kd", pol.kd))


# --- the closed loop's field in θ ---------------------------------------------------------------------


def _torso_error(t, e0, ed0, w: ArbFullDT):
    """(e(t), ė(t)) of ë = −k_p e − k_d ė from (e0, ė0) (module docstring; t may be a series or dual).

    Written e^{σt}[e0 C + (ė0 − σ e0) S] as in the module docstring: the form linear in (e0, ė0) with
    coefficient functions of t (each start coordinate once) gave 1.3× wider Jacobian enclosures
    and 300× wider point enclosures (tried, 2026-12-21).
    """
    sig, dl = w.sigma, w.delta
    ex = _fn(sig * t, "exp")
    if dl.is_zero():
        C, S, dC = 1, t, 0
    elif bool(dl > 0):
        r = dl.sqrt()
        ep, em = _fn(r * t, "exp"), _fn(-r * t, "exp")
        C, S = (ep + em) * 0.5, (ep - em) * (0.5 / r)
        dC = dl * S
    else:
        r = (-dl).sqrt()
        C, S = _fn(r * t, "cos"), _fn(r * t, "sin") * (1 / r)
        dC = dl * S
    b = ed0 - sig * e0
    e = ex * (e0 * C + b * S)
    ed = sig * e + ex * (e0 * dC + b * C)
    return e, ed


def _field(th, t, E, par, w: ArbFullDT):
    """(dt/dθ, dE/dθ) = (−1/√E, 2θ̈) of the closed loop (module docstring). ``par`` = (e0, ė0, φ_ref)."""
    e0, ed0, phi_ref = par
    e, ed = _torso_error(t, e0, ed0, w)
    phi = phi_ref + e
    acc = -w.kp * e - w.kd * ed  # ë = φ̈ under PFL
    b = w.m2 * w.l1 * w.l2
    q = th - phi
    s, c = b * _fn(q, "sin"), b * _fn(q, "cos")
    n1 = -s * ed * ed - w.m_total * w.g * w.l1 * _fn(th - w.gamma, "sin")
    n2 = s * E + w.m2 * w.g * w.l2 * _fn(phi - w.gamma, "sin")
    m11, m22 = w.I1 + w.m_total * w.l1**2, w.I2 + w.m2 * w.l2**2
    thdd = -((m22 - c) * acc + n1 + n2) / (m11 - c)
    return -1 / _fn(E, "sqrt"), 2 * thdd


def _flat_field(th, flat, par, w):
    t, E = _unflat(flat)
    ft, fE = _field(th, t, E, par, w)
    return ft.flat() + fE.flat()


def _series_solution(th0, flat0, n: int, par, w) -> list[list]:
    """Taylor coefficients 0..n in s of every component through (θ0, flat0) (Picard iteration)."""
    ths = arb_series([th0, arb(1)], prec=n + 1)
    x = [arb_series([c], prec=n + 1) for c in flat0]
    for m in range(1, n + 1):  # iteration m fixes coefficient m
        cut = lambda z: arb_series(z.coeffs()[:m], prec=m)
        f = _flat_field(cut(ths), [cut(z) for z in x], par, w)
        x = [arb_series([c0] + fi.integral().coeffs()[1 : m + 1], prec=n + 1) for c0, fi in zip(flat0, f)]
    out = []
    for z in x:
        co = z.coeffs()
        out.append(co + [arb(0)] * (n + 1 - len(co)))
    return out


def _inside(a: arb, b: arb) -> bool:
    return bool(a.lower() > b.lower()) and bool(a.upper() < b.upper())


def _a_priori(th0, flat0, h, par, w):
    """(Θ, B) with z0 + [0, h] F(Θ, B) ⊂ B componentwise and E > 0 on B, or None."""
    th_box = th0.union(th0 + h)
    span = arb(0).union(h)
    f0 = _flat_field(th0, flat0, par, w)
    B = [z.union(z + h * f) for z, f in zip(flat0, f0)]
    B = [b + arb(0, 0.5 * float(b.rad()) + 1e-25) for b in B]
    for _ in range(20):
        if not bool(B[_STRIDE] > 0):  # E (the value of the second jet)
            return None
        FB = _flat_field(th_box, B, par, w)
        if not all(f.is_finite() for f in FB):
            return None
        Bn = [z + span * f for z, f in zip(flat0, FB)]
        if all(_inside(bn, b) for bn, b in zip(Bn, B)):
            for _ in range(2):  # tighten: B encloses the solution, so does z0 + [0, h] F(Θ, B)
                FB = _flat_field(th_box, Bn, par, w)
                Bn = [bn.intersection(z + span * f) for bn, z, f in zip(Bn, flat0, FB)]
            return th_box, Bn
        # widen only the components that escaped (widening all drags the others out with them)
        B = [b if _inside(bn, b) else bn.union(b) + arb(0, 0.25 * float(bn.union(b).rad()) + 1e-25)
             for bn, b in zip(Bn, B)]
    return None


def _step(th0, flat0, h, par, w):
    """One validated step from θ0 by h: the enclosure of z(θ0 + h) (with its derivatives), or None."""
    ap = _a_priori(th0, flat0, h, par, w)
    if ap is None:
        return None
    th_box, B = ap
    p = TAYLOR_ORDER
    co = _series_solution(th0, flat0, p, par, w)
    rem = _series_solution(th_box, B, p + 1, par, w)
    hp = h ** (p + 1)
    out = []
    for ci, ri, bi in zip(co, rem, B):
        zi = ri[p + 1] * hp + sum((c * h**i for i, c in enumerate(ci)), arb(0))
        if not (zi.is_finite() and bool(zi.overlaps(bi))):
            return None
        out.append(zi.intersection(bi))
    if not bool(out[_STRIDE] > 0):
        return None
    return out


class _MeanValue:
    """Taylor forms at checkpoints: a box run's jets intersected with the centre's expansions.

    For a quantity q(y), y in the box Y, with q(y_c), ∇q(y_c) in the centre run's (thin) jet and
    D²q(Y) in the box run's, q(Y) ⊂ q(y_c) + ∇q(y_c)·(Y − y_c) + ½ (Y − y_c)ᵀ D²q(Y) (Y − y_c) and
    ∇q(Y) ⊂ ∇q(y_c) + D²q(Y)(Y − y_c) (Taylor's theorem with the Lagrange remainder, on the convex
    Y). The centre run records (``dy`` None); the box run, calling the same checkpoints in the same
    order (grid nodes only, so halved steps cannot shift them), tightens its value and gradient.
    """

    def __init__(self, dy=None, recorded=None):
        self.dy, self.points = dy, [] if recorded is None else list(recorded)
        self.k = 0

    def __call__(self, x: _Dual) -> _Dual:
        if self.dy is None:
            self.points.append(x)
            return x
        c, dy = self.points[self.k], self.dy
        self.k += 1
        # q(y) = q(c) + ∇q(c)·dy + ½ dyᵀ H(ξ) dy, and ∂q/∂y_i(y) = ∂q/∂y_i(c) + Σ_j H_ij(ξ) dy_j
        hij = {}
        for k, (i, j) in enumerate(_PAIRS):
            hij[i, j] = hij[j, i] = x.h[k]
        sq = [arb(0).union(u.abs_upper() * u.abs_upper()) for u in dy]  # dy_i² ∈ [0, r²] (a ball through 0 ** 2 is nan)
        quad = sum((hij[i, i] * sq[i] for i in range(3)), arb(0)) * 0.5
        quad += sum((hij[i, j] * dy[i] * dy[j] for i, j in _PAIRS if i < j), arb(0))
        v = c.v + sum((a * b for a, b in zip(c.d, dy)), arb(0)) + quad
        d = [c.d[i] + sum((hij[i, j] * dy[j] for j in range(3)), arb(0)) for i in range(3)]
        if not (bool(v.overlaps(x.v)) and all(bool(a.overlaps(b)) for a, b in zip(d, x.d))):
            raise Unproven("Taylor and direct enclosures disagree (internal error)")
        return _Dual(x.v.intersection(v), [a.intersection(b) for a, b in zip(x.d, d)], x.h)


def _phase(th_start, th_end, flat0, par, w, n_steps: int, label: str, mv: _MeanValue) -> list:
    """Validated flow of z = (t, E) (with derivatives) from θ_start to θ_end (equal steps, halved on failure)."""
    H = (th_end - th_start) / n_steps
    flat = flat0
    for j in range(n_steps):
        flat = _span(th_start + j * H, flat, H, par, w, 0, label)
        t, E = (mv(x) for x in _unflat(flat))
        flat = t.flat() + E.flat()
    return flat


def _span(th0, flat, h, par, w, depth: int, label: str):
    try:
        out = _step(th0, flat, h, par, w)
    except (ValueError, ZeroDivisionError):  # a series division by a ball through 0 (E's box reached 0)
        out = None
    if out is not None:
        return out
    if depth >= MAX_HALVINGS:
        raise Unproven(f"{label}: no validated step at θ ≈ {float(th0.mid()):+.4f} rad (step {float(h.mid()):.2e}): "
                       "E may reach 0 (a stall) or the enclosure is too wide")
    half = h / 2
    flat = _span(th0, flat, half, par, w, depth + 1, label)
    return _span(th0 + half, flat, half, par, w, depth + 1, label)


def _xi12(phi, w: ArbFullDT):
    """(ξ1, ξ2)(φ) of eq. (3) (``model.impact``), φ a dual number."""
    a, mt = w.alpha, w.m_total
    l12, l22 = w.l1**2, w.l2**2
    den = (w.I1 * w.I2 + w.I1 * w.m2 * l22 + w.I2 * mt * l12
           + w.m2 * l12 * l22 * (w.m1 + w.m2 * _fn(a - phi, "sin") * _fn(a - phi, "sin")))
    n1 = (w.I1 * w.I2 + w.I1 * w.m2 * l22 + (w.I2 * mt * l12 + w.m2 * l12 * l22 * (w.m1 + w.m2 / 2)) * (2 * a).cos()
          - 0.5 * w.m2**2 * l12 * l22 * _fn(2 * phi, "cos"))
    n2 = w.m2 * w.l1 * w.l2 * (w.I1 * (_fn(a - phi, "cos") - _fn(a + phi, "cos"))
                                + mt * l12 * ((2 * a).cos() * _fn(a - phi, "cos") - _fn(a + phi, "cos")))
    return n1 / den, n2 / den


@dataclass
class MapEnclosure:
    """P over a box of starts: its value enclosure, its Jacobian enclosure and the phases' durations."""

    value: list
    """P(Y) ⊂ these three balls (φ, θ̇, φ̇)."""
    jacobian: list
    """DP(Y): 3 × 3 balls, row i = ∂P_i/∂y."""
    durations: tuple
    """Enclosures of the two phases' durations [s]."""


def arb_full_map(box, w: ArbFullDT, n_steps: int = STEPS_PER_PHASE, mean_value: bool = True) -> MapEnclosure:
    """The section map P of the PFL + DT closed loop and its Jacobian over a box of starts, proven.

    Arguments:
        box: three ``arb`` balls (φ, θ̇, φ̇) at θ = 0 [rad, rad/s, rad/s].
        w: the closed loop as exact reals.
        n_steps: θ steps per swing phase.
        mean_value: tighten every checkpoint's value and gradient by the Taylor forms about the
            box's centre (:class:`_MeanValue`; one more run from the centre, thin); False: the plain
            interval enclosure.

    Returns:
        The :class:`MapEnclosure`: every start in the box walks the step (E > 0 on both phases,
        θ̇ < 0 after the impact) and lands in ``value``; the Jacobian at every point of the box lies
        in ``jacobian``.

    Raises:
        Unproven: a start may roll back, stall or impact backwards, the DT reference is clipped
            somewhere on the box, or a phase's enclosure did not prove (message says which).
    """
    cap = ctx.cap
    ctx.cap = max(cap, TAYLOR_ORDER + 3)
    try:
        with ctx.workprec(PRECISION_BITS):
            if not mean_value or all(b.rad() == 0 for b in box):
                return _map(box, w, n_steps, _MeanValue(dy=None))
            centre = [arb(b.mid()) for b in box]
            rec = _MeanValue(dy=None)
            _map(centre, w, n_steps, rec)
            return _map(box, w, n_steps, _MeanValue(dy=[b - c for b, c in zip(box, centre)], recorded=rec.points))
    finally:
        ctx.cap = cap


def _map(box, w, n_steps, mv: _MeanValue):
    zero = arb(0)
    phi, thd, phid = (_seed(b, i) for i, b in enumerate(box))
    if not bool(thd.v < 0):
        raise Unproven("the box reaches θ̇0 ≥ 0 (rolling back first: not covered)")
    phi_ref = w.phi0 + w.K * (thd - w.theta_dot_star)
    if not (bool(phi_ref.v > w.clip_lo) and bool(phi_ref.v < w.clip_hi)):
        raise Unproven("the DT reference reaches its clip on the box")
    e0 = mv(phi - phi_ref)
    t0 = _const(zero)
    flat = _phase(zero, -w.alpha, t0.flat() + mv(thd * thd).flat(), (e0, phid, phi_ref), w, n_steps,
                  "before heel-strike", mv)
    t1, E1 = _unflat(flat)
    e_m, ed_m = (mv(x) for x in _torso_error(t1, e0, phid, w))
    thd_m = mv(-E1.sqrt())
    x1, x2 = (mv(x) for x in _xi12(mv(phi_ref + e_m), w))
    thd_p = mv(x1 * thd_m)
    if not bool(thd_p.v < 0):
        raise Unproven("an impact may send the wheel backwards (θ̇⁺ ≥ 0)")
    phid_p = mv(ed_m + x2 * thd_m)
    flat = _phase(w.alpha, zero, t0.flat() + mv(thd_p * thd_p).flat(), (e_m, phid_p, phi_ref), w, n_steps,
                  "after heel-strike", mv)
    t2, E2 = _unflat(flat)
    e2, ed2 = (mv(x) for x in _torso_error(t2, e_m, phid_p, w))
    out = (mv(phi_ref + e2), mv(-E2.sqrt()), ed2)
    return MapEnclosure(value=[o.v for o in out], jacobian=[list(o.d) for o in out], durations=(t1.v, t2.v))


# --- the certificate ------------------------------------------------------------------------------------


@dataclass
class ValidatedFull:
    """A proven ellipsoid {(y − y*)ᵀ S (y − y*) ≤ ρ} in the PFL + DT loop's region of attraction."""

    y_star: list
    """The ellipsoid's centre: the float cycle (φ*, θ̇*, φ̇*) [rad, rad/s, rad/s]."""
    shape: list
    """S = UᵀU in float64 (the proof is for the exact product of the float factor U, which differs by
    rounding: ``contains`` is a float test, for sampling checks; the proven margins are 1e-12)."""
    rho: float | None
    """The largest proven level ρ (None: none proven down to the smallest tried)."""
    contraction: float | None
    """q: sup ‖L DP L⁻¹‖₂ over the ellipsoid's box hull (an upper bound; < 1)."""
    half_widths: list | None
    """Half-widths of the ellipsoid's box hull (φ, θ̇, φ̇) [rad, rad/s, rad/s]."""
    volume: float | None
    """(4/3) π ρ^{3/2} / √det S [rad · (rad/s)²]."""
    failure: str
    """Why the next larger level did not prove."""
    seconds: float
    duration_upper: list | None = None
    """Upper bounds on the two phases' durations (section → heel-strike, impact → section) over the
    proven set [s] (the claim is about the true loop: a simulator's t_max does not enter it)."""
    tried: list = field(default_factory=list)
    """(ρ, proven) of every level tried."""

    def report(self) -> dict:
        """The JSON fields (``rimless-jax roa --full --json``'s ``full.dt`` entry, beside the empirical ones)."""
        return {"certified_rho": self.rho, "certified_shape": self.shape, "certified_center": self.y_star,
                "certified_contraction": self.contraction, "certified_half_widths": self.half_widths,
                "certified_failure": self.failure, "certified_phase_duration_upper": self.duration_upper,
                "certified_seconds": self.seconds}

    def contains(self, ys) -> np.ndarray:
        """Which rows of ``ys`` (n × 3) lie in the proven ellipsoid (float test, for sampling checks)."""
        if self.rho is None:
            return np.zeros(len(ys), bool)
        d = np.asarray(ys, float) - np.asarray(self.y_star)
        return np.einsum("ni,ij,nj->n", d, np.asarray(self.shape), d) <= self.rho


def _arb_mat(a) -> arb_mat:
    return arb_mat([[arb(float(v)) for v in row] for row in np.asarray(a, float)])


def _positive_definite(b: arb_mat) -> bool:
    """Sylvester's criterion on a symmetric 3 × 3 interval matrix: every member is positive definite."""
    m1 = b[0, 0]
    m2 = b[0, 0] * b[1, 1] - b[0, 1] * b[1, 0]
    return bool(m1 > 0) and bool(m2 > 0) and bool(b.det() > 0)


def _norm2_upper(m: arb_mat) -> float | None:
    """q with ‖A‖₂ < q for every matrix A of the interval matrix m, or None if no q < 1 proves.

    The candidate is σ_max of the midpoint matrix plus the Frobenius norm of the radii; it is
    proven by q² I − mᵀm positive definite (Sylvester), and raised by 1 % until it is or q ≥ 1.
    """
    n = m.nrows()
    mid = np.array([[float(m[i, j].mid()) for j in range(n)] for i in range(n)])
    rad = np.array([[float(m[i, j].rad()) for j in range(n)] for i in range(n)])
    q = float(np.linalg.norm(mid, 2)) * (1 + 1e-9) + float(np.linalg.norm(rad)) + 1e-15
    gram = m.transpose() * m
    eye = arb_mat([[arb(1) if i == j else arb(0) for j in range(n)] for i in range(n)])
    while q < 1:
        if _positive_definite(arb(q) ** 2 * eye - gram):
            return q
        q *= 1.01
    return None


def _check_level(rho: float, y_star, L, Linv: arb_mat, Sinv: arb_mat, delta_norm: float, w, n_steps, split: int):
    """(proven, q, half_widths, reason, duration bounds) for the level ρ: the box hull in split³ boxes."""
    with ctx.workprec(PRECISION_BITS):
        r = [float((arb(rho) * Sinv[i, i]).sqrt().upper()) * (1 + 1e-12) for i in range(3)]
        q_all, dur = 0.0, [0.0, 0.0]
        for cell in itertools.product(range(split), repeat=3):
            # cell c of split along each axis: centre y* − r + (2c + 1) r / split, half-width r / split
            box = [arb(float(y_star[i])) + arb(r[i]) * arb(2 * c + 1 - split) / split + arb(0, r[i] / split * (1 + 1e-12))
                   for i, c in enumerate(cell)]
            try:
                enc = arb_full_map(box, w, n_steps)
            except Unproven as exc:
                return False, None, r, str(exc), None
            q = _norm2_upper(L * arb_mat(enc.jacobian) * Linv)
            if q is None:
                return False, None, r, "not a contraction at this level: no bound ‖L DP L⁻¹‖₂ < 1 over the box hull", None
            q_all = max(q_all, q)
            dur = [max(a, float(t.upper())) for a, t in zip(dur, enc.durations)]
        ok = delta_norm + q_all * math.sqrt(rho) < math.sqrt(rho) * (1 - 1e-12)
        why = "" if ok else f"the cycle's offset ‖L δ‖ = {delta_norm:.2e} is not covered"
        return ok, q_all, r, why, dur


def _check_settings(*, n_steps, bisections, rho_start, split, shape_rate) -> None:
    """Refuse a bad :func:`certify_full` argument by name."""
    is_int = lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool)
    is_num = lambda v: isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
    for name, v, lo in (("n_steps", n_steps, 1), ("bisections", bisections, 0), ("split", split, 1)):
        if not (is_int(v) and v >= lo):
            raise RimlessError(f"validated full-model certificate: {name} must be an integer >= {lo}, got {v!r}")
    if rho_start is not None and not (is_num(rho_start) and rho_start > 0):
        raise RimlessError(f"validated full-model certificate: rho_start must be a finite number > 0 or None, got {rho_start!r}")
    if shape_rate is not None and not (is_num(shape_rate) and 0 < shape_rate < 1):
        raise RimlessError(f"validated full-model certificate: shape_rate must be in (0, 1) or None, got {shape_rate!r}")


def certify_full(loop, *, n_steps: int = STEPS_PER_PHASE, bisections: int = BISECTIONS,
                 rho_start: float | None = None, split: int = 1, shape_rate: float | None = None) -> ValidatedFull:
    """The largest proven Lyapunov ellipsoid of the full PFL + DT loop (module docstring).

    Arguments:
        loop: an ``analysis.full_roa.FullLoop`` with controller "dt" (its ``y_star`` the cycle).
        n_steps: θ steps per swing phase of the validated integration.
        bisections: bisection steps on log ρ once the largest level is bracketed.
        rho_start: the first level tried (None: the one whose box hull is 1e-2 wide in θ̇); the
            levels grow ×8 until one fails (or shrink ÷10 until one proves), then bisect.
        split: the ellipsoid's box hull is cut into split³ boxes for the Jacobian enclosure
            (tighter, split³ times the cost; 2 proved a level 3.7× larger with the first-order
            enclosure of 2026-12-21's first version, and with the :data:`SHAPE_FRACTION` shape a
            level 3.4× and a volume 6.4× larger, in 148 s against 26 s: benchmarks/README.md).
        shape_rate: r of the Lyapunov shape (module docstring; None: :data:`SHAPE_FRACTION` of the way from
            DP(y*)'s spectral radius to 1).

    Returns:
        The :class:`ValidatedFull` (``rho`` None if no level down to 1e-7 of the first one tried proved).

    Raises:
        RimlessError: a bad argument (named), not the DT reference, a saturating torque, batched
            parameters, or a cycle whose Jacobian is not a contraction (no Lyapunov shape).
    """
    t0 = time.perf_counter()
    _check_settings(n_steps=n_steps, bisections=bisections, rho_start=rho_start, split=split, shape_rate=shape_rate)
    w = ArbFullDT.from_loop(loop)
    ys = np.asarray(loop.y_star, float)
    with ctx.workprec(PRECISION_BITS):
        point = arb_full_map([arb(float(v)) for v in ys], w, n_steps)
    J0 = np.array([[float(v.mid()) for v in row] for row in point.jacobian])
    if not np.all(np.abs(np.linalg.eigvals(J0)) < 1):
        raise RimlessError(f"validated full-model certificate: DP(y*) has multipliers "
                           f"{np.abs(np.linalg.eigvals(J0)).tolist()} (not all < 1)")
    # Lyapunov shape of J0 / r, r between the spectral radius and 1, so ‖L J0 L⁻¹‖₂ < r
    # (:data:`SHAPE_FRACTION` of the way up)
    sr = float(np.max(np.abs(np.linalg.eigvals(J0))))
    r = sr + SHAPE_FRACTION * (1.0 - sr) if shape_rate is None else max(shape_rate, sr * (1 + 1e-6))
    A = J0 / r  # Aᵀ S A − S = −I, i.e. (I − Aᵀ ⊗ Aᵀ) vec S = vec I (row-major vec)
    S = np.linalg.solve(np.eye(9) - np.kron(A.T, A.T), np.eye(3).ravel()).reshape(3, 3)
    S = 0.5 * (S + S.T)
    try:
        U = np.linalg.cholesky(S).T  # S = Uᵀ U, V(y) = ‖U (y − y*)‖²
    except np.linalg.LinAlgError as exc:
        raise RimlessError(f"validated full-model certificate: no Lyapunov shape for DP(y*) ({exc})") from exc
    S = U.T @ U  # the exact-real shape is the one L defines
    with ctx.workprec(PRECISION_BITS):
        L = _arb_mat(U)
        Linv = L.inv()
        Sinv = (L.transpose() * L).inv()
        dvec = arb_mat([[v - arb(float(c))] for v, c in zip(point.value, ys)])
        Ld = L * dvec
        delta_norm = float(sum((Ld[i, 0].abs_upper() ** 2 for i in range(3)), arb(0)).sqrt().upper())
        if rho_start is None:
            rho_start = (5e-3) ** 2 / float(Sinv[1, 1].mid())
    tried = []
    check = lambda rho: _check_level(rho, ys, L, Linv, Sinv, delta_norm, w, n_steps, split)
    best, lo_res, hi, why = None, None, None, ""
    rho = rho_start
    for _ in range(8):  # shrink until one proves
        res = check(rho)
        tried.append((rho, res[0]))
        if res[0]:
            best, lo_res = rho, res
            break
        hi, why = rho, res[3]
        rho /= 10.0
    if best is not None and hi is None:
        rho = best
        for _ in range(12):  # grow until one fails
            rho *= 8.0
            res = check(rho)
            tried.append((rho, res[0]))
            if not res[0]:
                hi, why = rho, res[3]
                break
            best, lo_res = rho, res
    if best is not None and hi is not None:
        for _ in range(bisections):
            mid = math.sqrt(best * hi)
            res = check(mid)
            tried.append((mid, res[0]))
            if res[0]:
                best, lo_res = mid, res
            else:
                hi, why = mid, res[3]
    vol = None if best is None else 4.0 / 3.0 * math.pi * best**1.5 / math.sqrt(float(np.linalg.det(S)))
    return ValidatedFull(
        y_star=ys.tolist(), shape=S.tolist(), rho=best, contraction=None if lo_res is None else lo_res[1],
        half_widths=None if lo_res is None else lo_res[2], volume=vol, failure=why,
        duration_upper=None if lo_res is None else lo_res[4],
        seconds=time.perf_counter() - t0, tried=tried)
