"""Slope sweeps of the nominal gait, and the paper's (φ0, θ̇*) pair.

Everything here is vectorised over the slope γ with ``jax.vmap`` and uses only exact
pieces: eq. (13) is minimised per slope (its minimiser φ* does not depend on γ at all — Ξ
has no γ in it — as long as it lies in the interval), the walking boundary φ_min(γ) is a
bisection on the closed-form stall margin, θ̇* is the closed-form fixed point
(``exact_limit_cycle``) and the energetics are ``gait.energetics.cycle_energetics``.

Because eq. (13) is unimodal on (γ, π/2 + γ) (checked per sweep), the constrained optimum of
§3.5 is φ0 = max(φ*, φ_min + ``STALL_MARGIN_RAD``) (``gait.torso.nominal_torso_angle``, the
one φ0 rule shared with ``nominal_gait``).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.gait.energetics import cycle_energetics
from rimless_jax.gait.torso import (
    count_local_minima,
    impact_optimal_torso_angle,
    nominal_torso_angle,
    walking_lower_bound,
)
from rimless_jax.model import paper
from rimless_jax.model.params import WheelParams, with_fields
from rimless_jax.numerics import bisect
from rimless_jax.poincare.cycles import find_walking_boundary
from rimless_jax.poincare.exact import BOUNDARY_HALVINGS, exact_limit_cycle, walking_boundary
from rimless_jax.results import fields_dict


@eqx.filter_jit
def _sweep_core(slopes, phi_star, p: WheelParams):
    def one(gam):
        q = eqx.tree_at(lambda t: t.slope, p, gam)
        phi_min, never = walking_boundary(q)
        phi0 = nominal_torso_angle(phi_star, phi_min, gam)
        bound = (phi_min > gam) & (phi0 <= walking_lower_bound(phi_min, gam))
        e = cycle_energetics(phi0, q)
        return phi_min, phi0, bound, never, e

    return jax.vmap(one)(slopes)


class SlopeSweep(eqx.Module):
    """The nominal gait of §3.5 on each slope of a sweep (:func:`slope_sweep`): every field is a
    numpy array of shape (n,), one entry per slope, in the order given."""

    slope: np.ndarray
    """Ground slope γ [rad]."""
    phi_star: np.ndarray
    """Minimiser φ* of eq. (13) [rad] (γ-independent, so one value repeated)."""
    phi_min: np.ndarray
    """Walking boundary φ_min(γ) [rad]."""
    phi0: np.ndarray
    """Nominal torso angle φ0 = max(φ*, φ_min + ``STALL_MARGIN_RAD``) [rad]."""
    on_boundary: np.ndarray
    """True where φ0 sits on the stall bound (the constraint is active)."""
    theta_dot: np.ndarray
    """θ̇* at θ = 0 of the constant-φ0 cycle [rad/s]."""
    period: np.ndarray
    """Step period [s]."""
    speed: np.ndarray
    """Average hip speed along the ground [m/s]."""
    energy_lost: np.ndarray
    """Kinetic energy lost at each impact [J]."""
    motor_positive_work: np.ndarray
    """Positive motor work per step holding φ0 [J]."""
    motor_work_impact: np.ndarray
    """Work of the impulsive torque that holds φ̇ = 0 through impact [J]."""
    gravity_work: np.ndarray
    """Work of gravity per step [J]."""
    cost_of_transport: np.ndarray
    """Positive motor work per step / (m_t g · step length)."""
    balance_residual: np.ndarray
    """Energy balance residual per step, zero up to round-off [J]."""
    status: np.ndarray
    """Status code of the closed-form step (WALKING = 0)."""


def slope_sweep(slopes_rad, params: WheelParams = WheelParams()) -> SlopeSweep:
    """The nominal gait of §3.5 on each slope: φ*, φ_min, φ0, θ̇*, speed, energetics.

    Arguments:
        slopes_rad: the slopes γ [rad] (any shape; flattened), each in (−α, α).
        params: the wheel (its slope is replaced by each γ).

    Returns:
        A :class:`SlopeSweep`, one entry per slope.

    Raises:
        RimlessError: a slope outside (−α, α), eq. (13) not unimodal on a slope, a range so wide
            that φ* leaves (γ, π/2 + γ), or a slope with no gait at any φ.
    """
    slopes = np.asarray(slopes_rad, dtype=float).ravel()
    for g in (slopes.min(), slopes.max()):
        q = with_fields(params, slope=float(g))  # validates |γ| < α
        if count_local_minima(q) != 1:
            raise RimlessError(f"eq. (13) is not unimodal on slope {g:.6f} rad; sweep needs the general optimiser")
    # φ* is γ-independent; it must lie in every (γ, π/2 + γ) of the sweep
    phi_star = impact_optimal_torso_angle(with_fields(params, slope=float(np.median(slopes))))
    if not (slopes.max() < phi_star < slopes.min() + math.pi / 2):
        raise RimlessError("the slope range is so wide that phi* leaves (slope, pi/2 + slope) for some slope")
    p = params
    phi_min, phi0, bound, never, e = _sweep_core(jnp.asarray(slopes), jnp.asarray(phi_star), p)
    if bool(jnp.any(never)):
        bad = slopes[np.asarray(never)]
        raise RimlessError(f"no torso angle gives a gait on slope(s) {bad.tolist()} rad")
    return SlopeSweep(
        slope=slopes,
        phi_star=np.full_like(slopes, phi_star),
        phi_min=np.asarray(phi_min),
        phi0=np.asarray(phi0),
        on_boundary=np.asarray(bound),
        theta_dot=np.asarray(e.theta_dot),
        period=np.asarray(e.period),
        speed=np.asarray(e.speed),
        energy_lost=np.asarray(e.energy_lost),
        motor_positive_work=np.asarray(e.motor_positive_work),
        motor_work_impact=np.asarray(e.motor_work_impact),
        gravity_work=np.asarray(e.gravity_work),
        cost_of_transport=np.asarray(e.cost_of_transport),
        balance_residual=np.asarray(e.balance_residual),
        status=np.asarray(e.status),
    )


def slope_for_boundary(phi, params: WheelParams = WheelParams()) -> float:
    """The slope γ at which the walking boundary is φ_min(γ) = ``phi`` (bisection in γ).

    The stall margin at fixed φ increases with γ (downhill feeds energy in), so
    φ_min(γ) = φ ⇔ margin(φ; γ) = 0 has one root in γ; ``BOUNDARY_HALVINGS`` halvings
    (``numerics.bisect``) give it to round-off, on the walking side (margin > 0).
    """
    p = params
    a = params.alpha
    margin = lambda g: exact_limit_cycle(phi, eqx.tree_at(lambda t: t.slope, p, g)).margin
    lo, hi = max(-a + 1e-9, phi - math.pi / 2 + 1e-9), min(a - 1e-9, phi - 1e-9)
    if not (float(margin(lo)) < 0 < float(margin(hi))):
        raise RimlessError(f"phi = {phi:.6f} rad is the walking boundary of no slope in ({lo:.4f}, {hi:.4f}) rad")
    _, g = bisect(lambda g: margin(g) > 0, jnp.asarray(lo), jnp.asarray(hi), steps=BOUNDARY_HALVINGS)
    return float(g)


def slope_for_theta_dot(phi, theta_dot, params: WheelParams = WheelParams()) -> float:
    """The slope γ at which the constant-φ cycle has θ̇*(φ; γ) = ``theta_dot`` (bisection).

    θ̇* < 0 decreases with γ (downhill walks faster); the root is bracketed between the
    boundary slope (``slope_for_boundary``) and α, and found to round-off.
    """
    p = params
    gb = slope_for_boundary(phi, params)  # below it no gait at φ
    f = lambda g: exact_limit_cycle(phi, eqx.tree_at(lambda t: t.slope, p, g)).theta_dot - theta_dot
    lo, hi = gb + 1e-10, params.alpha - 1e-9
    if not (float(f(lo)) > 0 > float(f(hi))):
        raise RimlessError(f"theta_dot = {theta_dot} rad/s is not reached at phi = {phi:.6f} rad on any slope")
    _, g = bisect(lambda g: f(g) < 0, jnp.asarray(lo), jnp.asarray(hi), steps=BOUNDARY_HALVINGS)
    return float(g)


class PaperPairAnalysis(eqx.Module):
    """Whether any slope reproduces the paper's pair (φ0, θ̇*) under §3.5 (:func:`paper_pair_analysis`)."""

    phi_paper: float
    """The paper's φ0 [rad]."""
    theta_dot_paper: float
    """The paper's θ̇* [rad/s]."""
    phi_star: float
    """Minimiser φ* of eq. (13) [rad] (γ-independent)."""
    slope_boundary: float
    """γ_b: the slope where the walking boundary φ_min(γ_b) = φ_paper [rad]."""
    theta_dot_at_boundary: float
    """θ̇* on slope γ_b at the walking lower bound of φ_paper [rad/s]."""
    slope_theta_dot: float
    """γ_θ: the slope where θ̇*(φ_paper) = θ̇_paper [rad]."""
    phi_min_at_slope_theta_dot: float
    """φ_min(γ_θ) [rad]."""
    phi0_at_slope_theta_dot: float
    """φ0 that the §3.5 procedure gives on γ_θ [rad]."""
    pair_reproducible: bool
    """|θ̇*(γ_b) − θ̇_paper| < 5e-3 rad/s: the procedure gives the paper's pair on γ_b."""

    def report(self) -> dict:
        """The fields as a JSON-able dict, in declaration order."""
        return fields_dict(self)


def paper_pair_analysis(phi_deg: float = paper.PHI0_DEG, theta_dot: float = paper.THETA_DOT_STAR,
                        params: WheelParams = WheelParams()) -> PaperPairAnalysis:
    """Can any slope reproduce the paper's pair (φ0 = 18.26°, θ̇* = −0.65 rad/s) under §3.5?

    The procedure gives φ0 = max(φ*, φ_min(γ)) with φ* γ-independent (≈ 16.476° ≠ 18.26°),
    so φ0 = 18.26° needs φ_min(γ) = 18.26°: one slope γ_b, where the gait is at its stall
    boundary. θ̇* there is compared with −0.65; separately, γ_θ is the slope where θ̇*(18.26°)
    = −0.65, and φ0 from the procedure is reported there.

    Arguments:
        phi_deg: the paper's φ0 [deg].
        theta_dot: the paper's θ̇* [rad/s].
        params: the wheel (its slope is replaced).

    Returns:
        The :class:`PaperPairAnalysis`.

    Raises:
        RimlessError: φ0 is the walking boundary of no slope, or θ̇* is reached on none.
    """
    phi = math.radians(phi_deg)
    g_b = slope_for_boundary(phi, params)
    q_b = with_fields(params, slope=g_b)
    thd_b = float(exact_limit_cycle(walking_lower_bound(phi, g_b), q_b).theta_dot)
    g_t = slope_for_theta_dot(phi, theta_dot, params)
    q_t = with_fields(params, slope=g_t)
    phi_star = impact_optimal_torso_angle(q_t)
    phi_min_t = find_walking_boundary(q_t)
    return PaperPairAnalysis(
        phi_paper=phi,
        theta_dot_paper=theta_dot,
        phi_star=phi_star,
        slope_boundary=g_b,
        theta_dot_at_boundary=thd_b,
        slope_theta_dot=g_t,
        phi_min_at_slope_theta_dot=phi_min_t,
        phi0_at_slope_theta_dot=float(nominal_torso_angle(phi_star, phi_min_t, g_t)),
        pair_reproducible=bool(abs(thd_b - theta_dot) < 5e-3),
    )
