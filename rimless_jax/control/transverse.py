"""Transverse linearisation of the reduced model along its nominal cycle, eqs. (8)–(10).

The constant-φ0 cycle is parameterised by θ ∈ [−α, α]; the transverse coordinate is
x⊥ = θ̇ − θ̇*(θ) [rad/s] with the closed-form orbit

    θ̇*(θ) = −√(π0² − 2 (W(θ) − W(0))) / m̃(θ),     π0 = m̃(0) θ̇*(0),

and the linearisation of eq. (10) is

    a(θ) = ∂f₂/∂θ̇ (θ, θ̇*(θ), φ0) − dθ̇*/dθ,      b(θ) = ∂f₂/∂φ (θ, θ̇*(θ), φ0),

f₂ = θ̈ of eq. (2), every derivative by autodiff. :class:`AbstractTransverseLaw` is the
interface of a torso law φ_ref = φ0 + k(θ) x⊥ with a Lyapunov weight p(θ) (the CT design and
the open loop).

Derivation: docs/derivations.md#transverse-linearisation
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.model.dynamics import reduced_dynamics, reduced_first_integral_potential, reduced_mass
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Gain, ReducedState, Scalar
from rimless_jax.numerics import safe_sqrt


def nominal_theta_dot(theta: Scalar, phi0: Scalar, theta_dot0: Scalar, p: WheelParams) -> Scalar:
    """θ̇*(θ) on the constant-φ0 nominal cycle through θ̇*(0) = ``theta_dot0`` (closed form).

    θ̇*(θ) = −√(π0² − 2 (W(θ) − W(0))) / m̃(θ), π0 = m̃(0) θ̇*(0): the first integral of eq. (2)
    at constant φ0 (``model.reduced_first_integral_potential``). Also valid a little beyond ±α.

    Arguments:
        theta: the wheel angle θ [rad].
        phi0: the constant torso angle φ0 [rad].
        theta_dot0: θ̇*(0) [rad/s] (negative: walking).
        p: the wheel.

    Returns:
        θ̇*(θ) [rad/s]; 0, with a zero (not NaN) gradient, where the orbit cannot reach θ
        (π0² − 2ΔW ≤ 0).
    """
    pi0_2 = (reduced_mass(0.0, phi0, p) * theta_dot0) ** 2
    dW = reduced_first_integral_potential(theta, phi0, p) - reduced_first_integral_potential(0.0, phi0, p)
    # safe_sqrt: sqrt's derivative at 0 is inf, and 0·inf = NaN through a plain maximum
    return -safe_sqrt(pi0_2 - 2 * dW) / reduced_mass(theta, phi0, p)


def _f2(theta, theta_dot, phi, p):
    return reduced_dynamics(jnp.stack([theta, theta_dot]), phi, p)[1]


def transverse_ab(theta: Scalar, phi0: Scalar, theta_dot0: Scalar, p: WheelParams) -> tuple[Scalar, Scalar]:
    """(a(θ), b(θ)) of eq. (10) for the transverse coordinate x⊥ = θ̇ − θ̇*(θ).

    a = ∂f₂/∂θ̇ (θ, θ̇*(θ), φ0) − dθ̇*/dθ and b = ∂f₂/∂φ (θ, θ̇*(θ), φ0), f₂ = θ̈ of eq. (2), by
    ``jax.grad``.

    Arguments:
        theta: the section θ [rad] (a scalar).
        phi0: the nominal torso angle φ0 [rad].
        theta_dot0: θ̇*(0) [rad/s].
        p: the wheel.

    Returns:
        (a [1/s], b [rad/s² per rad]).
    """
    theta = jnp.asarray(theta, jnp.float64)
    phi0 = jnp.asarray(phi0, jnp.float64)
    thd_star, dthd = jax.value_and_grad(nominal_theta_dot)(theta, phi0, theta_dot0, p)
    df_dthd, df_dphi = jax.grad(_f2, argnums=(1, 2))(theta, thd_star, phi0, p)
    return df_dthd - dthd, df_dphi


def transverse_field(theta: Scalar, x_perp: Scalar, phi: Scalar, phi0: Scalar, theta_dot0: Scalar,
                     p: WheelParams) -> Scalar:
    """The nonlinear transverse dynamics d x⊥/dt = f₂(θ, θ̇*+x⊥, φ) − θ̇*'(θ)(θ̇*+x⊥), eq. (8).

    Arguments:
        theta: the wheel angle θ [rad].
        x_perp: x⊥ = θ̇ − θ̇*(θ) [rad/s].
        phi: the torso angle φ applied [rad].
        phi0: the nominal cycle's torso angle φ0 [rad].
        theta_dot0: θ̇*(0) [rad/s].
        p: the wheel.

    Returns:
        d x⊥/dt [rad/s²].
    """
    thd_star, dthd = jax.value_and_grad(nominal_theta_dot)(theta, phi0, theta_dot0, p)
    thd = thd_star + x_perp
    return _f2(theta, thd, phi, p) - dthd * thd


class AbstractTransverseLaw(eqx.Module):
    """A torso law on the constant-φ0 nominal cycle in transverse form (eq. 8), with a Lyapunov weight:

        φ_ref(θ, θ̇) = φ0 + k(θ) x⊥,      V(θ, x⊥) = p(θ) x⊥²,      x⊥ = θ̇ − θ̇*(θ),

    θ̇*(θ) the nominal cycle through θ̇*(0) = ``theta_dot0`` (:func:`nominal_theta_dot`).
    Subclasses hold ``params``, ``phi0`` and ``theta_dot0`` as fields and give the gain ``k_at``
    and the weight ``p_at``; the other methods are final.
    """

    params: eqx.AbstractVar[WheelParams]
    phi0: eqx.AbstractVar[jax.Array]
    """φ0 [rad], the nominal gait's constant torso angle."""
    theta_dot0: eqx.AbstractVar[jax.Array]
    """θ̇*(0) [rad/s]."""

    @abc.abstractmethod
    def k_at(self, theta: Scalar) -> Gain:
        """The feedback gain k(θ) [s] (traceable, differentiable in θ).

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            k(θ) [s] of φ_ref = φ0 + k(θ) x⊥.
        """

    @abc.abstractmethod
    def p_at(self, theta: Scalar) -> Scalar:
        """The Lyapunov weight p(θ) > 0 of V = p(θ) x⊥² (traceable, differentiable in θ).

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            p(θ) (the Riccati solution of eq. 9's cost for the CT design).
        """

    def nominal_theta_dot(self, theta: Scalar) -> Scalar:
        """θ̇*(θ) on the nominal cycle (closed form, :func:`nominal_theta_dot`; also valid a little
        beyond ±α).

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            θ̇*(θ) [rad/s].
        """
        return nominal_theta_dot(theta, self.phi0, self.theta_dot0, self.params)

    def transverse(self, x: ReducedState) -> Scalar:
        """The transverse coordinate of eq. (8) at the reduced state.

        Arguments:
            x: the reduced state (θ, θ̇) [rad, rad/s].

        Returns:
            x⊥ = θ̇ − θ̇*(θ) [rad/s].
        """
        return x[1] - self.nominal_theta_dot(x[0])

    def phi_ref(self, x: ReducedState) -> Scalar:
        """The torso reference of the law at the reduced state (unclipped; the policies clip).

        Arguments:
            x: the reduced state (θ, θ̇) [rad, rad/s].

        Returns:
            φ_ref = φ0 + k(θ)(θ̇ − θ̇*(θ)) [rad].
        """
        return self.phi0 + self.k_at(x[0]) * self.transverse(x)
