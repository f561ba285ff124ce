"""The built-in continuation problems: reduced-model gaits in φ, a wheel parameter, or the DT gain.

* :class:`ReducedMap`: the reduced model at constant torso angle (eq. 2 with the impact of eq. 4),
  P(θ̇; λ) with λ = φ or any continuous ``WheelParams`` field (slope, l2, m2, …): the closed-form
  map ``poincare.exact_poincare_map`` (default) or the integrated one
  (``poincare_map(reduced_system(φ, params), θ̇)``).
* :class:`DTGainMap`: the DT-controlled reduced model (paper §3.1, eq. 7) in the gain K: each
  step is a constant-φ step with φ = clip(φ0 + K (θ̇ − θ̇*)) (``control.dt_torso_angle``), in closed
  form. Its fixed point is θ̇* for every K, with multiplier

      μ(K) = ∂P/∂θ̇ + ∂P/∂φ K = A + B K     (the linearised loop, exactly),

  so the branch is straight and μ crosses +1 at K₊ = (1 − A)/B (a branch point: another branch of
  fixed points crosses there) and −1 at K₋ = (−1 − A)/B (period doubling):
  :func:`dt_gain_crossings`, with A and B of ``control.closed_form_linearisation`` (autodiff of
  the closed-form map at the open-loop cycle: the analytic crossing, against which the
  bisection on the continued branch's multiplier is tested).

:func:`gait_problem` is the checked front door (``rimless-jax continuation``): it validates the
parameter name and range (and the torso range at both ends), finds the cycle at the start and
returns a :class:`GaitProblem`, whose methods continue the branch
(:func:`~rimless_jax.continuation.branch.continue_branch`), switch onto the period-2 branch at a
period doubling (:func:`~rimless_jax.continuation.switching.continue_period_doubling`) and draw
the orbit diagram (:func:`~rimless_jax.continuation.orbit.orbit_diagram`);
:func:`continue_gait` is its branch in one call.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.continuation.branch import Bifurcation, Branch, continue_branch
from rimless_jax.continuation.orbit import OrbitDiagram, orbit_diagram
from rimless_jax.continuation.switching import continue_branch_point, continue_period_doubling
from rimless_jax.control.dt import closed_form_linearisation, dt_torso_angle
from rimless_jax.control.nominal import resolve_phi0
from rimless_jax.control.pfl import check_pfl, check_theta_engine_rate
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle, with_fields
from rimless_jax.model.types import Gain, ReducedSection, Scalar, StatusCode
from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_walking_boundary, poincare_map
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import reduced_system

__all__ = ["DTCrossings", "DTGainMap", "GaitProblem", "PARAMETERS", "PFLGainMap", "PFL_GAINS", "ReducedMap",
           "continue_full_gait", "continue_gait", "continue_pfl_gain", "dt_gain_crossings", "gait_problem"]

WHEEL_FIELDS = tuple(f.name for f in dataclasses.fields(WheelParams) if f.name != "n_spokes")
"""The continuous ``WheelParams`` fields (``n_spokes`` is an integer: not continuable)."""
PARAMETERS = ("phi", *WHEEL_FIELDS, "K")
"""Every λ :func:`continue_gait` takes: the torso angle, a wheel field, the DT gain (controller "dt")."""


class ReducedMap(eqx.Module):
    """P(θ̇; λ): the reduced section map at constant torso angle, λ = φ or a ``WheelParams`` field."""

    params: WheelParams
    phi: jax.Array
    """The constant torso angle [rad] (unused when λ is φ)."""
    param: str = eqx.field(static=True)
    """"phi" or a field name of ``WheelParams``."""
    integrated: bool = eqx.field(static=True, default=False)
    """Integrate the swing (``poincare_map``) instead of the closed form."""
    config: SolverConfig = SolverConfig()
    """Solver settings of the integrated map."""

    def at(self, lam: Scalar) -> tuple[Scalar, WheelParams]:
        """(φ, params) with λ put in its place.

        Arguments:
            lam: λ in its unit (rad for φ and slope, m, kg, kg m², m/s²).

        Returns:
            The torso angle [rad] and the wheel (``eqx.tree_at``: traceable, not re-validated).
        """
        if self.param == "phi":
            return lam, self.params
        return self.phi, eqx.tree_at(lambda q: getattr(q, self.param), self.params, jnp.asarray(lam, jnp.float64))

    def __call__(self, y: ReducedSection, lam: Scalar) -> tuple[ReducedSection, StatusCode]:
        """One step from θ̇ = ``y`` at θ = 0.

        Arguments:
            y: θ̇ at the section [rad/s].
            lam: the parameter λ.

        Returns:
            (θ̇ at the next section [rad/s], the step's ``Status``).
        """
        phi, p = self.at(lam)
        if self.integrated:
            y1, step = poincare_map(reduced_system(phi, p), y, self.config)
            return y1, step.status
        e = exact_poincare_map(y, phi, p)
        return e.theta_dot_next, e.status

    @property
    def jacobian(self) -> str:
        """The autodiff mode of this map: forward, except for a time-engine solve in reverse mode
        (``SolverConfig.autodiff``; :func:`gait_problem` builds its maps in forward mode)."""
        cfg = self.config
        forward = (not self.integrated or cfg.autodiff == "forward"
                   or (cfg.engine_for(reduced_system(self.phi, self.params)) == "theta" and not cfg.fallback))
        return "forward" if forward else "reverse"


class DTGainMap(eqx.Module):
    """P(θ̇; K): the DT-controlled reduced section map in the gain K (closed form, module docstring).

    One step is the open-loop constant-φ step (:class:`ReducedMap` in φ) at the DT law's torso
    angle φ = clip(φ0 + K (θ̇ − θ̇*)) (``control.dt_torso_angle``): the closed loop of
    ``analysis.dt_exact_map`` with the gain as the parameter.
    """

    params: WheelParams
    phi0: jax.Array
    """The nominal torso angle φ0 [rad]."""
    theta_dot_star: jax.Array
    """The open-loop cycle's θ̇* at θ = 0 [rad/s] (the DT law's set point)."""

    @property
    def open_loop(self) -> ReducedMap:
        """The constant-φ map in φ (closed form)."""
        return ReducedMap(self.params, self.phi0, "phi")

    def __call__(self, y: ReducedSection, K: Gain) -> tuple[ReducedSection, StatusCode]:
        """One DT step: φ = clip(φ0 + K (θ̇ − θ̇*)) held over a closed-form constant-φ step.

        Arguments:
            y: θ̇ at the section [rad/s].
            K: the DT gain [s].

        Returns:
            (θ̇ at the next section less :meth:`defect` [rad/s], the step's ``Status``).
        """
        y1, status = self.open_loop(y, dt_torso_angle(y, K, self.phi0, self.theta_dot_star, self.params))
        return y1 - self.defect(), status

    def defect(self) -> Scalar:
        """ε = P(θ̇*; φ0) − θ̇*: the open-loop map's round-off residual at the closed-form θ̇* (~1e-15).

        Subtracted from every step, so that θ̇* is the fixed point for every K to the last bit:
        a constant defect ε would unfold the transcritical branch point at K₊ into an imperfect
        bifurcation with a gap ∝ √ε (~1e-7 in K), and the branch would turn near K₊ instead of
        crossing the other branch.

        Returns:
            ε [rad/s].
        """
        return self.open_loop(self.theta_dot_star, self.phi0)[0] - self.theta_dot_star


@dataclasses.dataclass(frozen=True)
class DTCrossings:
    """The linearised DT loop's multiplier A + B K and where it crosses ±1."""

    A: float
    """∂P/∂θ̇ at the open-loop cycle (its Floquet multiplier)."""
    B: float
    """∂P/∂φ at the open-loop cycle [rad/s per rad]."""
    K_plus: float
    """(1 − A)/B [s]: the multiplier crosses +1 (branch point)."""
    K_minus: float
    """(−1 − A)/B [s]: the multiplier crosses −1 (period doubling)."""


def dt_gain_crossings(phi0: float, params: WheelParams = WheelParams()) -> DTCrossings:
    """The DT gains at which the closed loop's multiplier A + B K crosses ±1 (module docstring).

    Arguments:
        phi0: the nominal torso angle φ0 [rad].
        params: the wheel.

    Returns:
        :class:`DTCrossings` with A = ∂P/∂θ̇ and B = ∂P/∂φ of the closed-form map at the
        open-loop cycle θ̇* (``control.closed_form_linearisation``), K₊ = (1 − A)/B and
        K₋ = (−1 − A)/B [s].

    Raises:
        RimlessError: no gait at φ0, or B = 0 (the torso angle does not act on the map).
    """
    cyc = exact_limit_cycle(jnp.asarray(phi0, jnp.float64), params)
    _require_gait(cyc, "phi0", float(phi0), phi0, params)
    _, A, B = closed_form_linearisation(params, float(phi0))
    if B == 0:
        raise RimlessError(f"dP/dphi = 0 at phi0 = {phi0}: the DT gain does not act on the map")
    return DTCrossings(A, B, (1 - A) / B, (-1 - A) / B)


def _require_gait(cyc, param: str, value: float, phi, params: WheelParams) -> None:
    if float(cyc.margin) > 0:
        return
    msg = (f"continuation: no gait at the start {param} = {value:.6g} (torso angle {float(phi):.6f} rad, slope "
           f"{float(params.slope):.6f} rad): the wheel stalls")
    try:
        msg += f"; at these parameters gaits exist for phi >= {find_walking_boundary(params):.6f} rad"
    except RimlessError as e:
        msg += f"; {e}"
    raise RimlessError(msg + "; start the range where the wheel walks")


def _check_range(param: str, start: float, stop: float, params: WheelParams, controller: str) -> None:
    """The name is known for the controller, and both ends (hence the interval) lie in its domain."""
    if param not in PARAMETERS:
        raise RimlessError(f"continuation: unknown parameter {param!r}; known: {', '.join(PARAMETERS)}")
    if controller not in ("none", "dt"):
        raise RimlessError(f"continuation: controller must be 'none' or 'dt', got {controller!r}")
    if (param == "K") != (controller == "dt"):
        raise RimlessError("continuation: the DT gain K is the parameter of controller 'dt', and 'dt' continues only K; "
                           f"got parameter {param!r} with controller {controller!r}")
    for end in (start, stop):
        if not math.isfinite(end):
            raise RimlessError(f"continuation: the range of {param} must be finite, got {start} to {stop}")
        try:
            if param == "phi":
                check_torso_angle(end, params)
            elif param != "K":
                with_fields(params, **{param: end})
        except RimlessError as e:
            raise RimlessError(f"continuation: the range {start} to {stop} of {param} leaves its domain: {e}") from None


def _torso_angle(param: str, start: float, stop: float, params: WheelParams, phi: float | None) -> float:
    """φ0 of a problem in a wheel field or K: ``phi`` or the nominal gait's, on the start's wheel,
    in the torso range γ < φ0 < π/2 + γ at both ends of a slope range (the range moves with γ)."""
    if param == "phi":
        if phi is not None:
            raise RimlessError("continuation: with parameter 'phi' the range (--from/--to) is the torso angle; "
                               f"a separate torso angle ({phi!r}, --phi-deg) has no meaning: drop it")
        return start
    wheel = with_fields(params, **{param: start}) if param in WHEEL_FIELDS else params
    phi0 = resolve_phi0(wheel, phi)
    if param == "slope":
        try:
            check_torso_angle(phi0, with_fields(params, slope=stop))
        except RimlessError as e:
            raise RimlessError(f"continuation: the range {start} to {stop} of slope leaves its domain at the "
                               f"torso angle phi = {phi0:.6f} rad: {e}") from None
    return phi0


@dataclasses.dataclass(frozen=True)
class GaitProblem:
    """A checked continuation problem of the reduced gait (host data; :func:`gait_problem`)."""

    map: ReducedMap | DTGainMap
    """P(θ̇; λ)."""
    param: str
    """The name of λ."""
    start: float
    """λ at the start of the range (a gait exists there)."""
    stop: float
    """λ at the end of the range."""
    theta_dot: float
    """The closed-form cycle's θ̇ at the start [rad/s] (the continuation's first guess)."""
    jacobian: str
    """The map's autodiff mode ("forward" or "reverse")."""

    def branch(self, **controls) -> Branch:
        """The branch from the start's cycle over the range.

        Arguments:
            controls: step controls of :func:`~rimless_jax.continuation.branch.continue_branch`.

        Returns:
            The continued :class:`~rimless_jax.continuation.branch.Branch`.
        """
        return continue_branch(self.map, self.theta_dot, self.start, self.stop, param=self.param,
                               jacobian=self.jacobian, **controls)

    def period_two(self, bifurcation: Bifurcation, **controls) -> Branch:
        """The period-2p branch born at a period doubling of one of this problem's branches.

        Arguments:
            bifurcation: a located ``period_doubling``.
            controls: of :func:`~rimless_jax.continuation.switching.continue_period_doubling`.

        Returns:
            The branch of 2p-cycles, within this problem's range.
        """
        return continue_period_doubling(self.map, bifurcation, (self.start, self.stop), param=self.param,
                                        jacobian=self.jacobian, shape=(), **controls)

    def crossing(self, bifurcation: Bifurcation, side: int = 1, **controls) -> Branch:
        """One half of the branch crossing at a branch point of one of this problem's branches.

        For the DT gain map at K₊ the crossing branch is the family of constant-φ cycles, each
        a fixed point of the DT loop at the one gain K = (φ − φ0)/(θ̇*(φ) − θ̇*(φ0)) that makes
        the law hold φ there (tests/test_continuation.py).

        Arguments:
            bifurcation: a located ``branch_point``.
            side: +1 (towards larger λ, or growing θ̇ where the crossing branch has no λ part) or −1.
            controls: of :func:`~rimless_jax.continuation.switching.continue_branch_point`.

        Returns:
            The crossing branch, within this problem's range.
        """
        return continue_branch_point(self.map, bifurcation, (self.start, self.stop), side=side, param=self.param,
                                     jacobian=self.jacobian, shape=(), **controls)

    def orbit_diagram(self, branch: Branch, n_values: int = 200, offsets=(-0.05, -0.01, 0.01, 0.05),
                      **kwargs) -> OrbitDiagram:
        """The orbit diagram over the range, started near the branch.

        Arguments:
            branch: a branch of this problem; at each λ of the grid the runs start at the
                nearest (in λ) branch point's θ̇ times (1 + offset), one per offset.
            n_values: λ values of the grid (evenly spaced, both ends included).
            offsets: relative offsets of the initial conditions (none zero: a run started on an
                unstable fixed point would stay there).
            kwargs: ``n_transient``, ``n_keep`` of :func:`~rimless_jax.continuation.orbit.orbit_diagram`.

        Returns:
            The :class:`~rimless_jax.continuation.orbit.OrbitDiagram`.
        """
        values = np.linspace(self.start, self.stop, n_values)
        near = np.argmin(np.abs(values[:, None] - branch.values[None, :]), axis=1)
        thd = branch.section_states[near, 0]
        y0 = thd[:, None] * (1 + np.asarray(offsets, float))[None, :]
        return orbit_diagram(self.map, values, y0, **kwargs)


def gait_problem(
    param: str,
    start: float,
    stop: float,
    *,
    params: WheelParams = WheelParams(),
    phi: float | None = None,
    controller: str = "none",
    integrated: bool = False,
    config: SolverConfig = SolverConfig(),
) -> GaitProblem:
    """The checked continuation problem of the reduced-model gait in ``param`` from ``start`` to ``stop``.

    Arguments:
        param: "phi" (the constant torso angle [rad]), a ``WheelParams`` field (slope [rad], l1,
            l2 [m], m1, m2 [kg], I1, I2 [kg m²], g [m/s²]), or "K" (the DT gain [s], controller "dt").
        start, stop: the range of λ, in its unit; the branch starts at ``start``.
        params: the wheel (λ replaces its field).
        phi: the constant torso angle (controller "none", λ a field) or the DT design's φ0
            [rad]; None: the nominal gait's φ0 (``control.resolve_phi0``) on the start's wheel.
            Not allowed with param "phi" (the range is the torso angle).
        controller: "none" (open loop, constant φ) or "dt" (the DT law in the gain K).
        integrated: continue the integrated map under ``config`` (controller "none") instead of
            the closed form.
        config: solver settings of the integrated map.

    Returns:
        The :class:`GaitProblem`.

    Raises:
        RimlessError: an unknown parameter, a parameter that does not belong to the controller,
            a range leaving the parameter's domain (the torso range γ < φ < π/2 + γ, at both
            ends of a slope range too; the ``WheelParams`` rules), ``phi`` given with param
            "phi", no gait at the start.
    """
    start, stop = float(start), float(stop)
    _check_range(param, start, stop, params, controller)
    if integrated and controller != "none":
        raise RimlessError("continuation: the integrated map is available for controller 'none' only")
    phi0 = jnp.asarray(_torso_angle(param, start, stop, params, phi), jnp.float64)
    if controller == "dt":
        cyc = exact_limit_cycle(phi0, params)
        _require_gait(cyc, "phi0", float(phi0), phi0, params)
        return GaitProblem(DTGainMap(params, phi0, cyc.theta_dot), param, start, stop, float(cyc.theta_dot), "forward")
    P = ReducedMap(params, phi0, param, integrated, config.forward_mode())  # forward mode on either engine
    ph, p = P.at(jnp.asarray(start, jnp.float64))
    cyc = exact_limit_cycle(ph, p)
    _require_gait(cyc, param, start, ph, p)
    return GaitProblem(P, param, start, stop, float(cyc.theta_dot), P.jacobian)


def continue_gait(
    param: str,
    start: float,
    stop: float,
    *,
    params: WheelParams = WheelParams(),
    phi: float | None = None,
    controller: str = "none",
    integrated: bool = False,
    config: SolverConfig = SolverConfig(),
    **controls,
) -> Branch:
    """Continue the reduced-model gait in ``param`` from ``start`` to ``stop`` (checked).

    ``gait_problem(param, start, stop, ...).branch(**controls)``: the arguments and errors are
    :func:`gait_problem`'s.

    Arguments:
        param, start, stop, params, phi, controller, integrated, config: as :func:`gait_problem`.
        controls: step controls of :func:`~rimless_jax.continuation.branch.continue_branch`
            (ds, ds_min, ds_max, max_points, locate_tol, ...).

    Returns:
        The :class:`~rimless_jax.continuation.branch.Branch` (``param`` named as given).

    Raises:
        RimlessError: as :func:`gait_problem`, or bad step controls.
    """
    problem = gait_problem(param, start, stop, params=params, phi=phi, controller=controller, integrated=integrated,
                           config=config)
    return problem.branch(**controls)


PFL_GAINS = ("kp", "kd")
"""λ of :func:`continue_pfl_gain`: the PFL gains of eq. (11) [1/s², 1/s]."""
PFL_CONFIG = SolverConfig(engine="theta")
"""The full map's engine for continuation: the θ engine (the full model's default, the time engine,
works too, in forward mode: ``SolverConfig.autodiff``). PFL makes the torso error obey φ̈ = −k_p e − k_d ė,
not stiff for moderate gains (k_d = 20: a double root at −10 1/s), so 32 θ steps per phase suffice."""


class _Full:
    theta_dot_index = 2


_FULL = _Full()  # ``SolverConfig.steps_for`` and ``engine_for`` read only the model's θ̇ index


class PFLGainMap(eqx.Module):
    """P(y; λ): the full model (eq. 1, impact eq. 3) under PFL (eq. 11) tracking a reduced
    reference, y = (φ, θ̇, φ̇) at θ = 0, λ = k_p, k_d, a ``WheelParams`` field or (constant
    reference) its torso angle φ0."""

    system: eqx.Module
    """The closed loop (``control.closed_loop.full_closed_loop``); λ replaces its gain or field."""
    param: str = eqx.field(static=True)
    """"kp", "kd", "phi" or a continuous ``WheelParams`` field."""
    config: SolverConfig = PFL_CONFIG

    def at(self, lam: Scalar):
        """The closed loop with λ in its place: a gain of the PFL; φ0 of a constant reference; a
        wheel field of the plant and of the PFL's plant model alike (eq. 11 cancels the true
        plant's dynamics). A DT reference keeps its design (made at the start's wheel, as a
        controller designed once and not told the change)."""
        lam = jnp.asarray(lam, jnp.float64)
        if self.param in PFL_GAINS:
            return eqx.tree_at(lambda s: getattr(s.policy, self.param), self.system, lam)
        if self.param == "phi":
            return eqx.tree_at(lambda s: s.policy.reference.phi, self.system, lam)
        sysm = eqx.tree_at(lambda s: getattr(s.params, self.param), self.system, lam)
        return eqx.tree_at(lambda s: getattr(s.policy.params, self.param), sysm, lam)

    def __call__(self, y, lam: Scalar):
        """One step of the closed loop from the section state ``y`` with the gain λ.

        Arguments:
            y: (φ, θ̇, φ̇) at θ = 0 [rad, rad/s, rad/s].
            lam: k_p [1/s²], k_d [1/s], φ0 [rad] or the wheel field in its unit.

        Returns:
            (the next section state, the step's ``Status``).
        """
        y1, step = poincare_map(self.at(lam), y, self.config)
        return y1, step.status


def _check_full_model_range(param: str, start: float, stop: float, params: WheelParams) -> None:
    """The full model under PFL exists on the whole range of a wheel field: a torso with inertia,
    I2 + m2 l2² > 0, and eq. (11) defined, I1 + m_t l1² − m2 l1 l2 > 0 (``control.pfl.check_pfl``).
    Both are linear in every field but l1, where the second is a parabola: the ends, and for l1 its
    vertex l1 = m2 l2 / (2 m_t) when it lies inside, decide the whole interval."""
    points = [start, stop]
    if param == "l1":
        vertex = float(params.m2) * float(params.l2) / (2 * float(params.m_total))
        if min(start, stop) < vertex < max(start, stop):
            points.append(vertex)
    for v in points:
        q = with_fields(params, **{param: v})
        try:
            if not float(q.I2 + q.m2 * q.l2**2) > 0:
                raise RimlessError("the full model needs a torso with inertia, I2 + m2 l2^2 > 0")
            check_pfl(q)
        except RimlessError as e:
            raise RimlessError(f"continuation: the range {start} to {stop} of {param} leaves the full model's "
                               f"domain at {param} = {v:.6g}: {e}") from None


def continue_full_gait(
    param: str,
    start: float,
    stop: float,
    *,
    params: WheelParams = WheelParams(),
    phi0: float | None = None,
    controller: str = "none",
    kp: float = 100.0,
    kd: float = 20.0,
    config: SolverConfig = PFL_CONFIG,
    **controls,
) -> Branch:
    """Continue the full-model gait under PFL (eq. 11) in a gain, a wheel field or φ0 (issue 13, part 1).

    The reference is the constant torso angle φ0 (controller "none") or the DT law designed at
    φ0 (controller "dt", ``control.design_dt``, on the start's wheel; its design is kept along a
    wheel-field branch). λ = "phi" continues the constant reference's φ0 (controller "none"). The first point is Newton's fixed point of the
    full closed loop at λ = ``start`` (``poincare.find_limit_cycle``, started at (φ0, θ̇*(0), 0)
    of the reduced gait); the branch, its Floquet multipliers (three: the reduced gait's and the
    torso error's pair) and its bifurcations follow from
    :func:`~rimless_jax.continuation.branch.continue_branch` with forward-mode Jacobians.

    Arguments:
        param: "kp" or "kd" (the other gain stays at its value below), "phi", or a continuous
            ``WheelParams`` field (slope, l1, l2, m1, m2, I1, I2, g).
        start, stop: the range of λ in its unit (gains > 0; a field or φ0 inside its domain at
            both ends).
        params: the wheel.
        phi0: the reference's torso angle [rad]; None: the nominal gait's (``control.resolve_phi0``).
        controller: "none" or "dt".
        kp, kd: the PFL gains [1/s², 1/s] (the continued one is replaced by λ).
        config: the full map's solver settings (default: the θ engine; forward-mode Jacobians on
            either engine, ``SolverConfig.autodiff``).
        controls: step controls of :func:`~rimless_jax.continuation.branch.continue_branch`.

    Returns:
        The :class:`~rimless_jax.continuation.branch.Branch` (y = (φ, θ̇, φ̇); ``theta_dot_index`` 1).

    Raises:
        RimlessError: an unknown parameter or controller, a range not finite (gains: not > 0) or
            leaving the domain, "phi" with the DT reference, gains whose torso error is too fast for
            the θ engine's steps (``control.pfl.THETA_ENGINE_MAX_RATE``), no cycle at the start, or bad step controls.
    """
    from rimless_jax.control.closed_loop import full_closed_loop, make_reference
    from rimless_jax.control.dt import design_dt
    from rimless_jax.control.nominal import nominal_theta_dot0

    if param not in PFL_GAINS + ("phi",) + WHEEL_FIELDS:
        raise RimlessError(f"continuation: unknown full-model parameter {param!r}; known: "
                           f"{', '.join(PFL_GAINS + ('phi',) + WHEEL_FIELDS)}")
    if controller not in ("none", "dt"):
        raise RimlessError(f"continuation: the PFL reference must be 'none' or 'dt', got {controller!r}")
    if param == "phi" and controller != "none":
        raise RimlessError("continuation: 'phi' is the constant reference's torso angle (controller 'none'); "
                           "the DT reference's phi0 is its design point")
    start, stop = float(start), float(stop)
    if param in PFL_GAINS:
        if not (math.isfinite(start) and math.isfinite(stop) and start > 0 and stop > 0 and start != stop):
            raise RimlessError(f"continuation: the {param} range must be finite, > 0 and not empty, got [{start}, {stop}]")
    else:
        _check_range(param, start, stop, params, "none")
        if start == stop:
            raise RimlessError(f"continuation: the {param} range is empty ({start} to {stop})")
        if param in WHEEL_FIELDS:
            _check_full_model_range(param, start, stop, params)
    for v in (start, stop) if config.engine_for(_FULL) == "theta" else ():
        g = {"kp": kp, "kd": kd, **({param: v} if param in PFL_GAINS else {})}
        check_theta_engine_rate(g["kp"], g["kd"], config.steps_for(_FULL), "continuation")
    wheel = with_fields(params, **{param: start}) if param in WHEEL_FIELDS else params
    phi0 = _torso_angle(param, start, stop, params, phi0) if param not in PFL_GAINS else resolve_phi0(wheel, phi0)
    dt = design_dt(wheel, phi0, n_check=0) if controller == "dt" else None
    gains = {"kp": kp, "kd": kd, **({param: start} if param in PFL_GAINS else {})}
    system = full_closed_loop(make_reference(controller, phi0, dt=dt), wheel, kp=gains["kp"], kd=gains["kd"])
    # the reduced gait's section state: PFL holds φ near φ0, so the full cycle is close to it
    # (the continuation's own corrector converges from it, or says there is no cycle)
    guess = jnp.asarray([phi0, nominal_theta_dot0(wheel, phi0), 0.0])
    P = PFLGainMap(system, param, config.forward_mode())  # forward mode on either engine
    return continue_branch(P, guess, start, stop, param=param, jacobian="forward", theta_dot_index=1, **controls)


continue_pfl_gain = continue_full_gait
"""The name :func:`continue_full_gait` had while it continued only the PFL gains (kept for callers)."""
