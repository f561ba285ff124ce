"""SOS region-of-attraction slices of the CT loop, one per section θ_i (paper §3.4; thesis §2.3.3).

With x⊥ = y = θ̇ − θ̇*(θ) and V(θ, y) = p(θ) y² of a transverse law
(``control.AbstractTransverseLaw``: the CT design, or :class:`OpenLoopCT`), the decrease on a
section θ_i ∈ [−α, α] is the Lie derivative along the closed-loop reduced flow (eq. 2),

    dV(y) = d/dt V = p'(θ) θ̇ y² + 2 p(θ) y ẏ,

Taylor-expanded in y to a stated degree (``analysis.taylor``); each section's largest SOS
level set is ``analysis.level_set.roa_level``.

What is proven, and for what: per section θ_i only, V̇ < 0 on |y| < √(ρ_i/p(θ_i)) for the
degree-``degree`` Taylor polynomial in y of the reduced flow's V̇ at that θ_i, with the
*unclipped* law φ = φ0 + k(θ)y. That is a **per-section slice estimate**: it is not an invariant
tube over θ, it says nothing between grid sections, nothing about the impact step
V(x⁺) ≤ V(x⁻), and nothing about the clipped law ``CTTorso`` runs. ``analysis.ct_tube`` adds a
single level ρ_tube over all sections with an impact and a clip check (closer to thesis
Thm 2.3.1's one compact D = {V ≤ ρ}); see there for what it still does not prove.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import numpy.polynomial.polynomial as npoly

from rimless_jax.analysis.level_set import LevelSet, roa_level
from rimless_jax.analysis.taylor import taylor_jet
from rimless_jax.control.transverse import AbstractTransverseLaw
from rimless_jax.model.dynamics import reduced_dynamics
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import AngleGrid, Gain, Scalar
from rimless_jax.status import LevelStatus

__all__ = ["CTFamily", "OpenLoopCT", "ct_lie_derivative", "ct_roa"]


class OpenLoopCT(AbstractTransverseLaw):
    """The open-loop reduced model as a transverse law: φ ≡ φ0 (``k_at ≡ 0``), ``p_at ≡ 1``."""

    params: WheelParams
    phi0: jax.Array
    """φ0 [rad], the constant torso angle."""
    theta_dot0: jax.Array
    """θ̇*(0) [rad/s] of the constant-φ0 cycle."""

    def p_at(self, theta: Scalar) -> Scalar:
        """The Lyapunov weight of V = x⊥², p ≡ 1.

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            1, shaped like ``theta``.
        """
        return jnp.ones_like(jnp.asarray(theta, jnp.float64))

    def k_at(self, theta: Scalar) -> Gain:
        """The gain of the open loop, k ≡ 0.

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            0 [s], shaped like ``theta``.
        """
        return jnp.zeros_like(jnp.asarray(theta, jnp.float64))


def ct_lie_derivative(design: AbstractTransverseLaw, theta: Scalar, y: Scalar) -> Scalar:
    """d/dt [p(θ) y²] along the closed-loop reduced flow at (θ, θ̇ = θ̇*(θ) + y).

    ẏ = θ̈(θ, θ̇, φ_ref(θ, θ̇)) − θ̇*'(θ) θ̇ (eq. 8a with τ̇ = θ̇/θ̇*), θ̇ = θ̇*(θ) + y, so
    V̇ = p'(θ) θ̇ y² + 2 p(θ) y ẏ. θ-derivatives by ``jax.grad``.

    Arguments:
        design: the transverse law (unclipped φ_ref).
        theta: the section θ [rad] (scalar).
        y: x⊥ [rad/s] (scalar).

    Returns:
        V̇ [unit of p · rad²/s³] (scalar).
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
        return taylor_jet(lambda y: _vdot_local(y, th, c, design.phi0, design.params), degree, jnp.zeros(()))

    return jax.vmap(one)(thetas), jax.vmap(design.p_at)(thetas)


@eqx.filter_jit
def _ct_true_on_grid(design, thetas, ys):
    return jax.vmap(lambda th, yy: jax.vmap(lambda v: ct_lie_derivative(design, th, v))(yy))(thetas, ys)


@dataclass(frozen=True)
class CTFamily:
    """The CT family of SOS programs, one per section θ_i: per-section slice estimates
    (see :func:`ct_roa` for exactly what each one proves)."""

    theta: AngleGrid
    """The sections θ_i [rad]."""
    levels: list[LevelSet]
    """The SOS level set of each section."""
    coefficients: np.ndarray
    """(N, degree + 1) Taylor coefficients of dV in y per section."""
    degree: int
    truncation_error: np.ndarray
    """max |dV_true − dV_Taylor| over the SOS interval, per section (0 if empty)."""
    relative_truncation_error: np.ndarray
    """truncation_error / max |dV_true| on the same interval."""
    true_dv_negative: np.ndarray
    """Is the true (untruncated) dV < 0 on the SOS open interval? A heuristic, not a
    proof: ``n_check`` grid points with 0 < |y| < half-width (the two ends are excluded: the set
    is open and the model dV vanishes there); nothing is checked between grid points."""
    seconds: float = 0.0
    """Wall time of :func:`ct_roa` [s]."""
    notes: list[str] = field(default_factory=list)

    @property
    def intervals(self) -> np.ndarray:
        """(N, 2): the SOS interval of y = x⊥ [rad/s] on each section."""
        return np.array([lv.interval for lv in self.levels])

    @property
    def statuses(self) -> list[LevelStatus]:
        """Each section's :class:`~rimless_jax.status.LevelStatus`."""
        return [lv.status for lv in self.levels]

    @property
    def sdp_verified(self) -> list[bool]:
        """Per section: did its SDP solve accurately and match the Taylor model's roots (``LevelSet.sdp_verified``)?
        About the Taylor model, not the true system; False for an inaccurate or unverified SDP."""
        return [lv.sdp_verified for lv in self.levels]


def ct_roa(design: AbstractTransverseLaw, thetas: AngleGrid, *, degree: int = 6, n_check: int = 401) -> CTFamily:
    """Per-section slice estimates: SOS level p(θ_i) y² < ρ_i of V̇ on each section θ_i.

    What level ρ_i proves: V̇ < 0 on 0 < |y| < √(ρ_i/p(θ_i)) for dV = the degree-``degree``
    Taylor polynomial in y of V̇ = p'(θ)θ̇y² + 2p(θ)yẏ of the reduced flow at θ = θ_i, with the
    unclipped law φ = φ0 + k(θ)y. It is not an invariant tube over θ, it covers neither the
    points between sections, nor the impact step V(x⁺) ≤ V(x⁻), nor the clipped law ``CTTorso``
    runs, nor the Taylor remainder (measured, not bounded: ``truncation_error``). For one level
    over all sections with the impact and the clip checked, see ``analysis.ct_tube.ct_tube``.

    The expansion is Taylor-mode AD in y at each section with θ̇*(θ), θ̇*'(θ), p, p', k frozen
    (first derivatives by ``jax.grad``). The truncation error of the Taylor polynomial is
    measured against the true V̇ on ``n_check`` points of each SOS interval, where the
    true V̇ must also be negative (``true_dv_negative``, a grid heuristic).

    Arguments:
        design: the transverse law (``CTDesign`` or :class:`OpenLoopCT`); the CT law is
            φ = φ0 + k(θ) y.
        thetas: the sections θ_i [rad] (in [−α, α]).
        degree: the Taylor degree in y.
        n_check: grid points per SOS interval for the truncation check.

    Returns:
        The :class:`CTFamily`.
    """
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
