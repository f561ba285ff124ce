"""The nominal gait of paper §3.5 (eq. 13) with its energetics per step, as plain numbers:
what ``rimless-jax optimal-torso`` prints and the ``gait`` stage of ``reproduce`` records."""

from __future__ import annotations


import equinox as eqx

from rimless_jax.gait.energetics import step_energetics
from rimless_jax.gait.torso import nominal_gait
from rimless_jax.model.params import WheelParams
from rimless_jax.results import fields_dict


class NominalGaitSummary(eqx.Module):
    """The nominal gait (:func:`~rimless_jax.gait.torso.nominal_gait`) and its step energetics."""

    phi_star: float
    """Minimiser φ* of eq. (13) [rad]."""
    phi_min: float
    """Walking boundary φ_min(γ) [rad]."""
    phi0: float
    """Nominal torso angle φ0 = the eq. (13) optimum constrained to walking angles [rad]."""
    on_boundary: bool
    """True when φ0 sits on the stall bound (the constraint is active)."""
    theta_dot: float
    """θ̇* at θ = 0 on the nominal cycle [rad/s]."""
    period: float
    """Step period [s]."""
    speed: float
    """Average hip speed [m/s]."""
    energy_lost_per_impact: float
    """Kinetic energy lost at each impact [J]."""
    motor_positive_work: float
    """Positive motor work per step holding φ0 [J]."""
    cost_of_transport: float
    """Positive motor work per step / (m_t g · step length)."""
    multiplier: float
    """Real part of the cycle's Floquet multiplier."""
    slope: float
    """Ground slope γ [rad]."""

    def report(self) -> dict:
        """The fields as a JSON-able dict, in declaration order."""
        return fields_dict(self)


def nominal_gait_summary(params: WheelParams) -> NominalGaitSummary:
    """The nominal gait of §3.5 on ``params`` and its energetics per step.

    Arguments:
        params: the wheel (slope included).

    Returns:
        :class:`NominalGaitSummary` of :func:`~rimless_jax.gait.torso.nominal_gait` and
        :func:`~rimless_jax.gait.energetics.step_energetics` at its θ̇* and φ0.

    Raises:
        RimlessError: no torso angle gives a gait on these parameters.
    """
    ng = nominal_gait(params)
    e = step_energetics(ng.cycle.theta_dot, ng.phi0, params)
    return NominalGaitSummary(
        phi_star=ng.phi_star,
        phi_min=ng.phi_min,
        phi0=ng.phi0,
        on_boundary=bool(ng.on_boundary),
        theta_dot=float(ng.cycle.theta_dot),
        period=float(ng.cycle.period),
        speed=float(ng.cycle.speed),
        energy_lost_per_impact=float(ng.cycle.energy_lost),
        motor_positive_work=float(e.motor_positive_work),
        cost_of_transport=float(e.cost_of_transport),
        multiplier=complex(ng.cycle.multipliers[0]).real,
        slope=float(params.slope),
    )
