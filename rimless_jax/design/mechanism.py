"""Gradient-based mechanism design of the wheel (paper Remark 1, and beyond).

Design variables: any subset of the continuous ``WheelParams`` fields (``DESIGNABLE``) in a
box. Two objectives, differentiated with ``jax.grad`` and minimised by projected gradient
(``numerics.projected_gradient_box``):

* ``impact`` (Remark 1): the mean of eq. (13), (1/(φ_b − φ_a)) ∫ ‖I − Ξ₂(φ)‖² dφ over a torso
  range (through the impact map, eq. 3);
* ``cot``: the cost of transport at a required speed v, CoT(φ_v(p), p) with speed(φ_v, p) = v,
  φ_v differentiated by the implicit function theorem (+inf where no gait reaches v).

Each optimum is verified (projected-gradient norm, ±δ perturbations, a 5ⁿ start grid).

Derivation: docs/derivations.md#mechanism-design
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.design.gait_opt import speed_lower_bound, speed_root
from rimless_jax.errors import RimlessError
from rimless_jax.gait.energetics import cycle_energetics, cycle_speed
from rimless_jax.gait.torso import OPEN_EDGE_RAD, impact_optimal_torso_angle, walking_lower_bound
from rimless_jax.model.impact import impact_objective
from rimless_jax.model.params import WheelParams, with_fields
from rimless_jax.model.types import DesignVector, Scalar
from rimless_jax.numerics import gauss_legendre, projected_gradient_box, value_and_grad_at
from rimless_jax.poincare.cycles import find_walking_boundary
from rimless_jax.poincare.exact import walking_boundary

DESIGNABLE = ("l1", "l2", "m1", "m2", "I1", "I2")
_IMPACT_NODES = 32


class MechanismResult(eqx.Module):
    """An optimised mechanism design: the optimum, the start, and the checks of its optimality."""

    objective: str
    """"impact" (mean of eq. 13 over a torso range) or "cot" (cost of transport at a speed)."""
    names: tuple[str, ...]
    """The design variables (``WheelParams`` field names)."""
    x: np.ndarray
    """Their optimal values (SI units of each field)."""
    x_start: np.ndarray
    """The start of the descent."""
    value: float
    """The objective at ``x``."""
    value_start: float
    """The objective at the start."""
    iterations: int
    """Projected-gradient steps taken."""
    projected_gradient: float
    """Projected-gradient norm at ``x`` in unit-box coordinates (KKT residual)."""
    perturbation_ok: bool
    """No ±δ move of any single variable (inside the box) lowers the objective, and the
    optimum is no worse than the best point of the 5ⁿ start grid."""
    best_perturbation_gain: float
    """max over ±δ moves of (J(x) − J(x ± δ e_i)); ≤ 0 (up to round-off) at an optimum."""
    extra: dict
    """Objective-specific numbers (worst-case impact objective, φ_v, speed, ...)."""

    @property
    def verified(self) -> bool:
        """``perturbation_ok`` and a projected-gradient norm ≤ 1e-6."""
        return bool(self.perturbation_ok and self.projected_gradient <= 1e-6)

    def report(self) -> dict:
        """The result as a JSON-able dict (optimum and start by variable name, checks, ``extra``)."""
        return {
            "objective": self.objective,
            "names": list(self.names),
            "optimum": dict(zip(self.names, map(float, self.x))),
            "start": dict(zip(self.names, map(float, self.x_start))),
            "value_before": self.value_start,
            "value_after": self.value,
            "iterations": self.iterations,
            "projected_gradient": self.projected_gradient,
            "perturbation_ok": self.perturbation_ok,
            "best_perturbation_gain": self.best_perturbation_gain,
            "verified": self.verified,
            **{k: v for k, v in self.extra.items()},
        }


def _set(p: WheelParams, names, x) -> WheelParams:
    return eqx.tree_at(lambda t: tuple(getattr(t, n) for n in names), p, tuple(x[i] for i in range(len(names))))


# --- (a) impact objective, mean over a torso-angle range -------------------------------------


def mean_impact_objective(x: DesignVector, args) -> Scalar:
    """Mean of eq. (13) over the torso-angle range [lo, hi] for the design x of ``names``.

    Arguments:
        x: values of the design variables ``names`` (1-D array).
        args: (params, names, lo, hi): the base design, the variable names, the φ range [rad].

    Returns:
        J_a = (1/(hi − lo)) ∫ ‖I − Ξ₂(φ)‖²_F dφ (dimensionless; 32-node Gauss–Legendre).
    """
    p, names, lo, hi = args
    q = _set(p, names, x)
    return gauss_legendre(lambda f: impact_objective(f, q), lo, hi, _IMPACT_NODES) / (hi - lo)


# --- (b) cost of transport at a required speed -------------------------------------------------


def _phi_at_speed(p: WheelParams, v):
    """φ_v = max(φ_lb, φ with speed(φ) = v) on [φ_lb, π/2 + γ]; (φ_v, feasible). IFT-differentiable.

    φ_lb = ``walking_lower_bound``(φ_min, γ). Both branches carry the implicit-function
    derivative of the equation that pins them:

    * speed active: speed(φ_v, p) = v  ⇒  dφ_v/dp = −s_p/s_φ (``speed_root``);
    * slowest gait already fast enough: φ_v = φ_min(p) + δ with margin(φ_min, p) = 0
      ⇒  dφ_v/dp = −m_p/m_φ at φ_min (``walking_boundary``; dγ where φ_min = γ:
      φ_lb then depends on γ only).
    """
    phi_min, never = walking_boundary(p)
    lo = walking_lower_bound(phi_min, p.slope)
    hi = p.slope + 0.5 * jnp.pi - OPEN_EDGE_RAD
    feasible = ~never & (cycle_speed(hi, p) >= v)
    at_lo = cycle_speed(lo, p) >= v  # the slowest gait is already fast enough: φ = lower bound
    phi = jnp.where(at_lo, lo, speed_root(p, v, lo, hi))
    # infeasible designs: a fixed, harmless φ (the objective is +inf there; no NaN cotangents)
    return jnp.where(feasible, phi, jax.lax.stop_gradient(hi)), feasible


def cot_at_speed(x: DesignVector, args) -> Scalar:
    """Cost of transport of the design x's gait at the speed v (+inf where no gait reaches v).

    Arguments:
        x: values of the design variables ``names`` (1-D array).
        args: (params, names, v): the base design, the variable names, the required speed [m/s].

    Returns:
        J_b = CoT(φ_v, p) (dimensionless) on the closed-form cycle at the lowest admissible torso
        angle with speed ≥ v, differentiable through φ_v by the implicit function theorem;
        +inf where no gait reaches v.
    """
    p, names, v = args
    q = _set(p, names, x)
    phi, ok = _phi_at_speed(q, v)
    cot = cycle_energetics(phi, q).cost_of_transport
    return jnp.where(ok, cot, jnp.inf)  # φ is a safe point where not ok: no NaN cotangent


def compiled_value(fun):
    """x, args ↦ fun(x, args) through the optimiser's compiled value-and-gradient (no new compile).

    Arguments:
        fun: an objective (x, args) ↦ scalar, e.g. :func:`mean_impact_objective`.

    Returns:
        (x, args) ↦ the objective's value as a Python float.
    """
    return lambda x, args: value_and_grad_at(fun, x, args)[0]


# --- driver ------------------------------------------------------------------------------------


def _check_box(names, lower, upper, base: WheelParams):
    names = tuple(names)
    if not names:
        raise RimlessError("give at least one design variable")
    for n in names:
        if n not in DESIGNABLE:
            raise RimlessError(f"design variable {n!r} is not one of {', '.join(DESIGNABLE)}")
    if len(set(names)) != len(names):
        raise RimlessError(f"design variables repeat: {names}")
    lo, hi = np.asarray(lower, float).ravel(), np.asarray(upper, float).ravel()
    if lo.size != len(names) or hi.size != len(names):
        raise RimlessError(f"need one lower and one upper bound per design variable ({len(names)}), got {lo.size} and {hi.size}")
    for n, a, b in zip(names, lo, hi):
        if not (math.isfinite(a) and math.isfinite(b)) or not a < b:
            raise RimlessError(f"bounds for {n} must be finite with lower < upper, got [{a}, {b}]")
        strict = n in ("l1", "m1")
        if a < 0 or (strict and a <= 0):
            raise RimlessError(f"lower bound for {n} must be {'> 0' if strict else '>= 0'}, got {a}")
        try:  # both ends within the field's range (WheelParams' upper bounds included)
            for v in (a, b):
                with_fields(base, **{n: float(v)})
        except RimlessError as e:
            raise RimlessError(f"bounds for {n}: {e}") from None
    return names, lo, hi


def _verify(fun, args, x, lo, hi, value, rel_delta):
    """Try x ± δ e_i (δ = rel_delta · box width, clipped to the box); return (ok, best gain)."""
    best = -np.inf
    for i in range(x.size):
        for s in (-1.0, 1.0):
            y = x.copy()
            y[i] = np.clip(y[i] + s * rel_delta * (hi[i] - lo[i]), lo[i], hi[i])
            if y[i] == x[i]:
                continue
            best = max(best, value - float(fun(jnp.asarray(y), args)))
    tol = 1e-12 * max(1.0, abs(value))
    return bool(best <= tol), float(best)


def design_for_impact(
    *,
    names=("l1", "l2"),
    lower=(0.15, 0.01),
    upper=(0.40, 0.15),
    params: WheelParams = WheelParams(),
    phi_range: tuple[float, float] | None = None,
    max_iter: int = 500,
    rel_delta: float = 1e-3,
) -> MechanismResult:
    """Optimise ``names`` in the box [lower, upper] for the mean of eq. (13) over ``phi_range``.

    Remark 1: make the impact matrix close to the identity uniformly over a torso range. Start,
    global grid check and verification as in the module docstring.

    Arguments:
        names: the design variables (a subset of ``DESIGNABLE``).
        lower: their lower bounds (SI units of each field).
        upper: their upper bounds.
        params: the base design (the other fields, and the start).
        phi_range: (φ_a, φ_b) [rad]; None: φ* ± 5° with φ* the base design's eq. (13) minimiser
            (``impact_optimal_torso_angle``; Table 1: [11.476°, 21.476°]).
        max_iter: most projected-gradient steps per descent.
        rel_delta: the ±δ perturbation check's step, relative to each box width.

    Returns:
        The :class:`MechanismResult` (``extra``: φ_min, the range and the worst case over it).

    Raises:
        RimlessError: bad bounds or range, or an optimum with no walking gait in ``phi_range``.
    """
    names, lo, hi = _check_box(names, lower, upper, params)
    gam = float(params.slope)
    if phi_range is None:
        ps = impact_optimal_torso_angle(params)
        phi_range = (ps - math.radians(5.0), ps + math.radians(5.0))
    a, b = phi_range
    if not (gam <= a < b <= gam + math.pi / 2):
        raise RimlessError(f"phi_range must satisfy slope <= a < b <= pi/2 + slope, got ({a}, {b})")
    args = (params, names, jnp.asarray(a), jnp.asarray(b))
    return _design("impact", mean_impact_objective, args, params, names, lo, hi, max_iter, rel_delta, None)


def design_for_cot(
    speed: float = 0.3,
    *,
    names=("l1", "l2"),
    lower=(0.15, 0.01),
    upper=(0.40, 0.15),
    params: WheelParams = WheelParams(),
    max_iter: int = 500,
    rel_delta: float = 1e-3,
) -> MechanismResult:
    """Optimise ``names`` in the box [lower, upper] for the cost of transport at ``speed``.

    Arguments:
        speed: the required cycle speed v [m/s].
        names: the design variables (a subset of ``DESIGNABLE``).
        lower: their lower bounds (SI units of each field).
        upper: their upper bounds.
        params: the base design (the other fields, and the start).
        max_iter: most projected-gradient steps per descent.
        rel_delta: the ±δ perturbation check's step, relative to each box width.

    Returns:
        The :class:`MechanismResult` (``extra``: φ_min, the torso angle φ_v, speed and θ̇*).

    Raises:
        RimlessError: bad bounds, a speed no design in the box reaches, or an optimum with no gait.
    """
    names, lo, hi = _check_box(names, lower, upper, params)
    if not (math.isfinite(speed) and speed > 0):
        raise RimlessError(f"required speed must be a positive number of m/s, got {speed!r}")
    args = (params, names, jnp.asarray(speed))
    return _design("cot", cot_at_speed, args, params, names, lo, hi, max_iter, rel_delta, speed)


def _design(objective, fun, args, base, names, lo, hi, max_iter, rel_delta, speed) -> MechanismResult:
    """The shared driver: grid start, projected gradient (restarted from the grid's best), checks."""
    jfun = compiled_value(fun)
    x0 = np.clip(np.array([float(getattr(base, n)) for n in names]), lo, hi)
    grid_pt, grid_best = _grid_start(jfun, args, lo, hi, x0, objective, speed)
    # descend from the user's design (if it walks at the speed); the grid is the global check
    start = x0 if math.isfinite(float(jfun(jnp.asarray(x0), args))) else grid_pt
    res = projected_gradient_box(fun, start, lo, hi, args, max_iter=max_iter, tol=1e-10)
    if res.value > grid_best + 1e-12 * max(1.0, abs(grid_best)):  # a better basin exists: restart there
        res2 = projected_gradient_box(fun, grid_pt, lo, hi, args, max_iter=max_iter, tol=1e-10)
        if res2.value < res.value:
            res = eqx.tree_at(lambda r: (r.value_start, r.iterations), res2,
                              (res.value_start, res.iterations + res2.iterations))
    ok, gain = _verify(jfun, args, res.x, lo, hi, res.value, rel_delta)
    ok = ok and res.value <= grid_best + 1e-12 * max(1.0, abs(grid_best))
    q = with_fields(base, **dict(zip(names, map(float, res.x))))
    extra = _extra(objective, q, args, res.x)
    extra["grid_best"] = grid_best
    return MechanismResult(objective=objective, names=names, x=res.x, x_start=start, value=res.value,
                           value_start=res.value_start, iterations=res.iterations,
                           projected_gradient=res.projected_gradient, perturbation_ok=ok,
                           best_perturbation_gain=gain, extra=extra)


_GRID_PER_AXIS = 5


def _grid_start(jfun, args, lo, hi, x0, objective, speed):
    """Best of a 5ⁿ grid over the box and the (clipped) base design: a global start for the
    local projected-gradient method (the objectives have several box-corner local minima)."""
    axes = [np.linspace(a, b, _GRID_PER_AXIS) for a, b in zip(lo, hi)]
    pts = np.concatenate([x0[None], np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, lo.size)])
    vals = np.array([float(jfun(jnp.asarray(x), args)) for x in pts])
    if not np.any(np.isfinite(vals)):
        why = f"walks at the required speed {speed} m/s" if objective == "cot" else "gives a finite objective"
        raise RimlessError(f"no design in the box {why} ({_GRID_PER_AXIS}^n grid searched); widen the bounds"
                           + (" or ask for a lower speed" if objective == "cot" else ""))
    k = int(np.nanargmin(np.where(np.isfinite(vals), vals, np.nan)))
    return pts[k], float(vals[k])


def _extra(objective, q: WheelParams, args, x) -> dict:
    try:
        phi_min = find_walking_boundary(q)
    except RimlessError as e:
        raise RimlessError(f"the optimal design {dict(zip(args[1], map(float, x)))} has no walking gait: {e}") from None
    out = {"phi_min": phi_min}
    if objective == "impact":
        a, b = float(args[2]), float(args[3])
        ph = jnp.linspace(a, b, 2001)
        f = jax.vmap(lambda t: impact_objective(t, q))(ph)
        out.update(phi_range=[a, b], worst_case=float(jnp.max(f)))
        if not phi_min < b:
            raise RimlessError(
                f"the optimal design has no walking gait in phi_range: phi_min = {phi_min:.6f} rad >= {b:.6f}; "
                "narrow the bounds (e.g. a longer torso l2) or move phi_range up"
            )
    else:
        lo = float(walking_lower_bound(phi_min, float(q.slope)))
        phi = speed_lower_bound(q, float(args[2]), lo, float(q.slope) + 0.5 * math.pi - OPEN_EDGE_RAD, check=False)
        e = cycle_energetics(phi, q)
        out.update(phi=float(phi), speed=float(e.speed), theta_dot=float(e.theta_dot),
                   required_speed=float(args[2]))
    return out
