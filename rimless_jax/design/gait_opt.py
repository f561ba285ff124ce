"""The torso angle that minimises the true cost of transport, and a box-constrained optimiser.

Eq. (13) minimises a proxy of the impact loss; here the true cost of the constant-φ cycle,

    minimise CoT(φ) = W⁺(φ) / (m_t g d)   s.t.   φ_min(γ) + δ ≤ φ ≤ π/2 + γ,   speed(φ) ≥ v_req,

is minimised (closed form, exact). The cycle speed is increasing in φ, so the speed
requirement is the interval [φ_v, π/2 + γ] (``speed_root``) and the feasible set is a box
(projected gradient, ``numerics.projected_gradient_box``). On the slopes checked CoT increases
with φ and the optimum is the lowest admissible angle; ``cot_optimal_torso_angle`` does not
assume it.

Derivation: docs/derivations.md#cot-optimal-torso-angle
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.gait.energetics import cycle_energetics, cycle_speed
from rimless_jax.gait.torso import OPEN_EDGE_RAD, impact_optimal_torso_angle, walking_lower_bound
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import AngleGrid, Scalar
from rimless_jax.numerics import bisection_root, projected_gradient_box
from rimless_jax.poincare.cycles import find_walking_boundary
from rimless_jax.poincare.exact import BOUNDARY_HALVINGS


class GaitOptimum(eqx.Module):
    """The CoT-optimal constant torso angle and how it compares with eq. (13)."""

    phi: float
    """The CoT-optimal torso angle [rad]."""
    cost_of_transport: float
    """CoT at ``phi`` (dimensionless)."""
    speed: float
    """Cycle speed at ``phi`` [m/s]."""
    theta_dot: float
    """θ̇* at θ = 0 at ``phi`` [rad/s]."""
    lower: float
    """Lower end of the feasible φ interval: max(φ_min + δ, φ_v) [rad]."""
    upper: float
    """Upper end, π/2 + γ − 1e-9 [rad]."""
    active: str
    """'stall boundary', 'slope (torso hanging down)', 'speed', 'upper' or 'none' (interior optimum)."""
    projected_gradient: float
    """Projected-gradient norm at the optimum (KKT residual on the box)."""
    iterations: int
    phi_star: float
    """Eq. (13)'s minimiser, for comparison."""
    cost_of_transport_at_phi_star: float
    speed_at_phi_star: float


def _cot_objective(x, p):
    return cycle_energetics(x[0], p).cost_of_transport


_speed = eqx.filter_jit(cycle_speed)


def speed_root(params: WheelParams, speed: Scalar, lo: Scalar, hi: Scalar) -> Scalar:
    """φ in [lo, hi] with cycle speed(φ) = ``speed``, for speed(lo) < speed ≤ speed(hi); traced.

    Bisection to round-off on the closed-form speed, which is increasing in φ (Proposition 1)
    (``numerics.bisection_root``, ``BOUNDARY_HALVINGS`` halvings).

    Arguments:
        params: the wheel.
        speed: the required cycle speed v [m/s].
        lo: lower end of the bracket [rad].
        hi: upper end [rad].

    Returns:
        φ_v [rad]: the fast end of the final bracket, speed(φ_v) > ``speed``, with the
        implicit-function derivative dφ/dz = −(∂s/∂z)/(∂s/∂φ) in z = (params, speed).
    """
    return bisection_root(lambda ph, a: cycle_speed(ph, a[0]) - a[1], lo, hi, (params, speed), steps=BOUNDARY_HALVINGS)


_speed_root = eqx.filter_jit(speed_root)


@eqx.filter_jit
def cot_speed_grid(phis: AngleGrid, p: WheelParams) -> tuple[AngleGrid, AngleGrid]:
    """Cost of transport and hip speed of the constant-torso cycle at each torso angle.

    Arguments:
        phis: 1-D array of torso angles φ [rad], each with a gait on ``p``.
        p: the wheel.

    Returns:
        (cost_of_transport, speed [m/s]), arrays shaped like ``phis``
        (``gait.cycle_energetics`` vmapped over φ).
    """
    e = jax.vmap(lambda ph: cycle_energetics(ph, p))(phis)
    return e.cost_of_transport, e.speed


def speed_lower_bound(params: WheelParams, speed: float, lo: float, hi: float, *, check: bool = True) -> float:
    """φ_v on [lo, hi] with cycle speed(φ_v) = ``speed`` (``speed_root``; speed increasing in φ).

    Arguments:
        params: the wheel.
        speed: the required cycle speed v [m/s].
        lo: lowest admissible torso angle [rad] (e.g. ``walking_lower_bound``).
        hi: highest [rad].
        check: first verify on a 257-point grid that the speed is increasing (so that
            {speed ≥ v} is the interval [φ_v, hi]); otherwise only the end points are evaluated.

    Returns:
        φ_v [rad] as a Python float; ``lo`` where the slowest gait is fast enough.

    Raises:
        RimlessError: the speed is not increasing on the grid (``check``), or no gait on
            [lo, hi] reaches ``speed``.
    """
    p = params
    s = lambda ph: float(_speed(jnp.asarray(ph), p))
    if check:
        sv = np.asarray(cot_speed_grid(jnp.linspace(lo, hi, 257), p)[1])
        if not np.all(np.diff(sv) > 0):
            raise RimlessError("cycle speed is not increasing in phi for these parameters; "
                               "the speed constraint is not an interval")
    else:
        sv = np.array([s(lo), s(hi)])
    if speed <= sv[0]:
        return lo
    if speed > sv[-1]:
        raise RimlessError(
            f"required speed {speed} m/s is not reachable: the fastest constant-torso gait on this slope walks at "
            f"{sv[-1]:.4f} m/s (phi = pi/2 + slope); ask for less, or a downhill slope"
        )
    return float(_speed_root(p, jnp.asarray(speed, jnp.float64), jnp.asarray(lo, jnp.float64), jnp.asarray(hi, jnp.float64)))


def cot_optimal_torso_angle(params: WheelParams = WheelParams(), *, speed: float | None = None) -> GaitOptimum:
    """argmin of the cost of transport over walking torso angles (optionally speed ≥ ``speed``).

    Grid start (257 points) plus projected gradient over [max(φ_min + δ, φ_v), π/2 + γ], compared
    with eq. (13)'s φ* (docs/derivations.md#cot-optimal-torso-angle).

    Arguments:
        params: the wheel.
        speed: the required cycle speed [m/s]; None: no speed requirement.

    Returns:
        The :class:`GaitOptimum` (φ, CoT, speed, the active bound, φ* and its CoT).

    Raises:
        RimlessError: ``speed`` not a positive number, no torso angle walks, or the speed is not
            reachable.
    """
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise RimlessError(f"required speed must be a positive number of m/s, got {speed!r}")
    gam = float(params.slope)
    phi_min = find_walking_boundary(params)
    lo = float(walking_lower_bound(phi_min, gam))
    hi = gam + math.pi / 2 - OPEN_EDGE_RAD
    active_lo = "stall boundary" if phi_min > gam else "slope (torso hanging down)"
    if speed is not None:
        phi_v = speed_lower_bound(params, speed, lo, hi)
        if phi_v > lo:
            lo, active_lo = phi_v, "speed"
    p = params
    grid = np.linspace(lo, hi, 257)
    start = grid[int(np.argmin(np.asarray(cot_speed_grid(jnp.asarray(grid), p)[0])))]
    res = projected_gradient_box(_cot_objective, [start], [lo], [hi], p)
    phi = float(res.x[0])
    active = active_lo if phi - lo < 1e-9 else ("upper" if hi - phi < 1e-9 else "none")
    e = cycle_energetics(phi, p)
    ps = impact_optimal_torso_angle(params)
    es = cycle_energetics(ps, p)
    return GaitOptimum(
        phi=phi, cost_of_transport=float(e.cost_of_transport), speed=float(e.speed),
        theta_dot=float(e.theta_dot), lower=lo, upper=hi, active=active,
        projected_gradient=res.projected_gradient, iterations=res.iterations, phi_star=ps,
        cost_of_transport_at_phi_star=float(es.cost_of_transport) if int(es.status) == 0 else float("nan"),
        speed_at_phi_star=float(es.speed) if int(es.status) == 0 else float("nan"),
    )
