"""The energy-optimal nominal torso angle of paper §3.5 (eq. 13), done exactly.

The eq. (13) objective f(φ) = ‖I − Ξ₂(φ)‖²_F = (1 − ξ1(φ))² + ξ2(φ)² is minimised over
γ < φ < π/2 + γ (φ*: L-BFGS on a sigmoid reparameterisation). When φ* admits no gait the
nominal angle is the constrained optimum over the walking angles,

    φ0 = argmin f(φ)   over   [φ_lb, π/2 + γ],   φ_lb = walking_lower_bound(φ_min, γ),

i.e. φ0 = max(φ*, φ_lb) for unimodal f (projected gradient on the box), with φ_min(γ) the
walking boundary and φ_lb = φ_min + ``STALL_MARGIN_RAD`` when the stall bound is active. This
is the single φ0 rule of ``nominal_gait``, ``gait.sweep`` and ``design``.

Derivation: docs/derivations.md#nominal-torso-angle
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from rimless_jax.errors import RimlessError
from rimless_jax.model.impact import impact_objective
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.model.types import Scalar
from rimless_jax.numerics import projected_gradient_box
from rimless_jax.poincare.cycles import LimitCycle, find_gait, find_walking_boundary

STALL_MARGIN_RAD = 1e-6
"""Nudge above φ_min when the constrained optimum sits on the stall boundary [rad].

Why 1e-6: the closed-form stall margin min (m̃θ̇)² grows like ≈ 3 (kg m²/s)²/rad · (φ − φ_min)
(Table 1), so 1e-6 rad gives a margin of ≈ 3e-6, an apex speed of ≈ 3e-3 rad/s — far above the
integrator's 1e-12 tolerances, so Newton on the integrated map converges — while the eq.
(13) objective changes by only f'(φ_min)·1e-6 ≈ 2e-7 relative (γ = −0.41585°), and 1e-6 rad is the accuracy
to which φ* itself is verified. (The gait there is fragile by construction: it is the
paper's procedure pushed to its limit.)"""

_GRID = 200_001
_PG_STEPS = 200  # fixed projected-gradient steps of ``constrained_impact_optimum``


class NominalGait(eqx.Module):
    """The nominal gait of §3.5: eq. (13) optimum, walking boundary, φ0 and its cycle."""

    phi_star: float
    """Minimiser of eq. (13) on the open interval (γ, π/2 + γ) [rad]."""
    phi_min: float
    """Walking boundary φ_min(γ) [rad]: the smallest φ with a gait."""
    phi0: float
    """Nominal torso angle [rad]: the user's φ, else the constrained optimum of eq. (13)."""
    cycle: LimitCycle
    """The reduced-model limit cycle at φ0 (``find_limit_cycle``)."""
    on_boundary: bool = False
    """True when φ0 sits on the stall bound φ_min + ``STALL_MARGIN_RAD`` (bound active)."""


@eqx.filter_jit
def _objective_grid(lo, hi, p):
    phis = lo + (hi - lo) * jnp.linspace(0.0, 1.0, _GRID)
    return phis, jax.vmap(lambda ph: impact_objective(ph, p))(phis)


def count_local_minima(params: WheelParams, lo: float | None = None, hi: float | None = None) -> int:
    """Number of strict local minima of eq. (13) on a 2·10⁵-point grid of [lo, hi].

    Arguments:
        params: the wheel.
        lo: lower end [rad] (None: γ).
        hi: upper end [rad] (None: π/2 + γ).

    Returns:
        Strict interior grid minima plus the ends that are lower than their neighbour (1 for a
        unimodal f).
    """
    gam = float(params.slope)
    lo = gam if lo is None else lo
    hi = gam + math.pi / 2 if hi is None else hi
    _, f = _objective_grid(jnp.asarray(lo), jnp.asarray(hi), params)
    f = np.asarray(f)
    inner = np.sum((f[1:-1] < f[:-2]) & (f[1:-1] < f[2:]))
    return int(inner + (f[0] < f[1]) + (f[-1] < f[-2]))


def _grid_argmin(lo: float, hi: float, p: WheelParams) -> float:
    phis, f = _objective_grid(jnp.asarray(lo), jnp.asarray(hi), p)
    return float(phis[int(jnp.argmin(f))])


@eqx.filter_jit
def _lbfgs_sigmoid(z0, gam, p, n_iter: int = 60):
    """L-BFGS on z with φ = γ + (π/2)·sigmoid(z)."""
    fz = lambda z: impact_objective(gam + 0.5 * jnp.pi * jax.nn.sigmoid(z), p)
    opt = optax.lbfgs()
    vg = optax.value_and_grad_from_state(fz)

    def body(c, _):
        z, s = c
        v, g = vg(z, state=s)
        u, s = opt.update(g, s, z, value=v, grad=g, value_fn=fz)
        return (optax.apply_updates(z, u), s), None

    (z, _), _ = jax.lax.scan(body, (z0, opt.init(z0)), None, length=n_iter)
    return gam + 0.5 * jnp.pi * jax.nn.sigmoid(z)


def _impact_objective_box(x, p):
    """Eq. (13) as a function of a 1-vector, the form ``projected_gradient_box`` takes."""
    return impact_objective(x[0], p)


OPEN_EDGE_RAD = 1e-9
"""Distance kept from the ends of the open interval (γ, π/2 + γ) [rad]."""


def walking_lower_bound(phi_min: Scalar, slope: Scalar) -> Scalar:
    """Lowest admissible nominal torso angle: φ_min + δ if the boundary is active, else γ + 1e-9.

    δ = ``STALL_MARGIN_RAD`` (at φ_min itself no cycle exists); where the wheel walks at
    every φ (φ_min = γ) the bound is the open interval's lower edge γ + ``OPEN_EDGE_RAD``.
    Traced-safe (``jnp.where``).

    Arguments:
        phi_min: the walking boundary φ_min(γ) [rad].
        slope: γ [rad].

    Returns:
        φ_lb [rad], a 0-d array.
    """
    return jnp.where(phi_min > slope, phi_min + STALL_MARGIN_RAD, slope + OPEN_EDGE_RAD)


def nominal_torso_angle(phi_star: Scalar, phi_min: Scalar, slope: Scalar) -> Scalar:
    """φ0 = max(φ*, ``walking_lower_bound``): the §3.5 constrained optimum when eq. (13) is unimodal.

    Traced-safe. (``nominal_gait`` runs the general constrained optimiser instead, which gives
    the same value on unimodal designs and guards the others.)

    Arguments:
        phi_star: the eq. (13) minimiser φ* [rad].
        phi_min: the walking boundary φ_min(γ) [rad].
        slope: γ [rad].

    Returns:
        φ0 [rad], a 0-d array.
    """
    return jnp.maximum(phi_star, walking_lower_bound(phi_min, slope))


def impact_optimal_torso_angle(params: WheelParams = WheelParams()) -> float:
    """φ* = argmin of eq. (13) over γ < φ < π/2 + γ (optax L-BFGS, sigmoid-reparameterised).

    On steep downhill slopes γ above the unconstrained minimiser (≈ 16.476° < γ < α = 18° for
    Table 1) f is increasing on the whole open interval and has no minimiser in it: the
    infimum is approached as φ → γ⁺. We then return the open interval's lower edge
    γ + ``OPEN_EDGE_RAD`` — the constrained optimum at the boundary, which is also where the
    wheel walks (it walks at every φ there), so ``nominal_gait`` stays defined.

    Arguments:
        params: the wheel (``slope`` is γ).

    Returns:
        φ* [rad] as a Python float.

    Raises:
        RimlessError: L-BFGS leaves the interval or returns a non-finite angle.
    """
    p = params
    gam = float(params.slope)
    edge = gam + OPEN_EDGE_RAD
    x0 = _grid_argmin(edge, gam + math.pi / 2 - OPEN_EDGE_RAD, p)
    if x0 == edge and float(jax.grad(impact_objective)(jnp.asarray(edge), p)) >= 0:
        return edge  # infimum at φ → γ⁺ (see docstring)
    s = (x0 - gam) / (0.5 * math.pi)
    z0 = jnp.asarray(math.log(s / (1 - s)))
    phi = float(_lbfgs_sigmoid(z0, jnp.asarray(gam), p))
    if not (gam < phi < gam + math.pi / 2) or not math.isfinite(phi):
        raise RimlessError(f"eq. (13) minimiser not found in (slope, pi/2 + slope) for slope {gam:.6f} rad")
    return phi


def constrained_impact_optimum(params: WheelParams, lo: float, hi: float) -> float:
    """argmin of eq. (13) over the closed interval [lo, hi] (``numerics.projected_gradient_box``).

    From the best point of a dense grid, ``_PG_STEPS`` fixed steps 1/L, L a bound on |f''| from
    the grid's second differences: with no line search the iterate converges to round-off in
    f', also at an interior optimum.

    Arguments:
        params: the wheel.
        lo: lower end of the torso-angle interval [rad].
        hi: upper end [rad].

    Returns:
        The constrained minimiser [rad] as a Python float (``lo`` when the bound is active).

    Raises:
        RimlessError: an empty interval (lo ≥ hi).
    """
    if not lo < hi:
        raise RimlessError(f"empty torso-angle interval [{lo:.6f}, {hi:.6f}] rad")
    p = params
    x0 = _grid_argmin(lo, hi, p)
    phis, f = _objective_grid(jnp.asarray(lo), jnp.asarray(hi), p)
    h = float(phis[1] - phis[0])
    curv = float(jnp.max(jnp.abs(jnp.diff(f, 2)))) / h**2
    # unit-box coordinates z = (φ − lo)/(hi − lo): f_zz = (hi − lo)² f_φφ
    lr = 1.0 / (max(curv, 1e-12) * (hi - lo) ** 2)
    res = projected_gradient_box(_impact_objective_box, [x0], [lo], [hi], p, tol=0.0, max_iter=_PG_STEPS, fixed_lr=lr)
    return float(res.x[0])


def nominal_gait(params: WheelParams = WheelParams(), *, phi: float | None = None) -> NominalGait:
    """The nominal gait of paper §3.5 with the eq. (13) optimum constrained to walking angles.

    Arguments:
        params: the wheel.
        phi: φ0 [rad] to use (checked against the papers' range); None:
            φ0 = argmin f over [``walking_lower_bound``(φ_min, γ), π/2 + γ] (= ``nominal_torso_angle``
            for unimodal f).

    Returns:
        The :class:`NominalGait`: φ*, φ_min, φ0 [rad] and the reduced-model limit cycle at φ0.

    Raises:
        RimlessError: no torso angle gives a gait, ``phi`` outside the papers' range, or no gait
            at ``phi``.
    """
    gam = float(params.slope)
    phi_star = impact_optimal_torso_angle(params)
    phi_min = find_walking_boundary(params)  # raises RimlessError when no φ walks
    on_boundary = False
    if phi is not None:
        check_torso_angle(phi, params)
        phi0 = float(phi)
    else:
        lo = float(walking_lower_bound(phi_min, gam))
        hi = gam + math.pi / 2 - OPEN_EDGE_RAD
        phi0 = phi_star if phi_star >= lo else constrained_impact_optimum(params, lo, hi)
        on_boundary = phi_min > gam and phi0 <= lo
    cycle = find_gait(phi0, params)
    return NominalGait(phi_star=phi_star, phi_min=phi_min, phi0=phi0, cycle=cycle, on_boundary=on_boundary)
