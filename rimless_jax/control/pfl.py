"""Partial feedback linearisation of the torso, paper §3.3, eq. (11).

Eliminating θ̈ from eq. (1) gives Δ22 φ̈ + h(q, q̇) = b u with b = 1 + m12/m11 > 0, so

    u = (h + Δ22 v) / b,      v = −k_p (φ − φ_ref) − k_d (φ̇ − φ̇_ref),

makes φ̈ = v exactly (eq. 11). φ_ref is a reduced-model reference (DT, CT, constant torso
policy); φ̇_ref uses θ̈ at φ̈ = 0 and there is no φ̈_ref feed-forward (a deliberate, kept
approximation). ``params`` is the PFL's model of the plant and must equal the simulated
system's, slope included (``control.terrain.with_slope`` updates both).

Derivation: docs/derivations.md#partial-feedback-linearisation
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.model.dynamics import coriolis_vector, gravity_vector, mass_matrix
from rimless_jax.model.params import WheelParams, checked_float
from rimless_jax.model.types import FullState, Scalar
from rimless_jax.simulate.policies import TorquePolicy, TorsoAnglePolicy


def pfl_terms(x: FullState, p: WheelParams) -> tuple[Scalar, Scalar, Scalar]:
    """(Δ22, h, b) of §3.3: eq. (1) with θ̈ eliminated reads Δ22 φ̈ + h = b u.

    Arguments:
        x: the full state (θ, φ, θ̇, φ̇) [rad, rad/s].
        p: the plant's parameters.

    Returns:
        (Δ22, h, b): Δ22 = m22 − m12²/m11 [kg m²], h = (C q̇)₂ + g₂ − (m12/m11)((C q̇)₁ + g₁)
        [N m], b = 1 + m12/m11 (dimensionless), with M, C, G of eq. (1).
    """
    q, qd = x[:2], x[2:]
    M = mass_matrix(q, p)
    n = coriolis_vector(q, qd, p) + gravity_vector(q, p)
    r = M[0, 1] / M[0, 0]
    return M[1, 1] - r * M[0, 1], n[1] - r * n[0], 1.0 + r


def check_pfl(p: WheelParams) -> None:
    """Check that eq. (11) is defined everywhere: b(q) = 1 + m12/m11 bounded away from 0.

    b > 0 for every q iff m11 + m12 ≥ I1 + m_t l1² − m2 l1 l2 > 0.

    Arguments:
        p: the plant's parameters (concrete, or batched: every member is checked).

    Raises:
        RimlessError: I1 + m_t l1² ≤ m2 l1 l2 for some member.
    """
    lo = np.asarray(p.I1 + p.m_total * p.l1**2 - p.m2 * p.l1 * p.l2)
    if not np.all(lo > 0):
        raise RimlessError(
            "partial feedback linearisation needs b(q) = 1 + m12/m11 != 0, i.e. "
            "I1 + m_t l1^2 > m2 l1 l2; shorten the torso (l2) or lighten it (m2)"
        )


def _as_given(v):
    return v


def _gain(label: str, unit: str):
    """A finite gain >= 0, kept as given (a Python float stays static under ``filter_jit``)."""
    return checked_float(label, unit, lambda v: v >= 0, ">= 0", convert=_as_given)


class PFLTorque(TorquePolicy):
    """Eq. (11): the motor torque that makes φ̈ = −k_p(φ − φ_ref) − k_d(φ̇ − φ̇_ref).

    Raises:
        RimlessError: concrete gains that are negative or not finite, ``u_max`` not > 0 (NaN
            included), or parameters for which eq. (11) is undefined (:func:`check_pfl`); traced
            values are not checked (a NaN gain is data: status NONFINITE).
    """

    reference: TorsoAnglePolicy
    params: WheelParams
    """The plant model (must be the simulated system's, slope included)."""
    kp: jax.Array | float = eqx.field(default=100.0, converter=_gain("PFLTorque.kp", "1/s^2"))
    """Stiffness k_p >= 0 of the commanded φ̈ [1/s²]."""
    kd: jax.Array | float = eqx.field(default=20.0, converter=_gain("PFLTorque.kd", "1/s"))
    """Damping k_d >= 0 of the commanded φ̈ [1/s]."""
    u_max: jax.Array | float = eqx.field(default=float("inf"), converter=checked_float(
        "PFLTorque.u_max", "N m", lambda v: v > 0, "> 0 (inf: no saturation)", finite=False, convert=_as_given))
    """Torque saturation [N m] (inf: none)."""
    rate_feedforward: bool = eqx.field(static=True, default=True)
    """Use φ̇_ref = dφ_ref/dt in the damping term (False: φ̇_ref = 0)."""

    def __check_init__(self):
        # only with concrete parameters (under jit/vmap any field may be a tracer)
        if not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(self.params)):
            check_pfl(self.params)

    def at_section(self, x: FullState):
        """The reference's per-step context at the reduced state (θ, θ̇) of ``x`` (eq. 5: once per step).

        Arguments:
            x: the full state (θ, φ, θ̇, φ̇) at the start of the step.

        Returns:
            ``reference.at_section((θ, θ̇))`` (e.g. the DT controller's φ_ref for the step).
        """
        return self.reference.at_section(_reduced(x))

    def switching(self, x: FullState, ctx):
        """The reference's kinks at the reduced state (θ, θ̇) of x (a clipped CT reference).

        The torque saturation ``u_max`` is not located: with it finite the θ engine loses its
        order where |u| reaches u_max (the full model's default engine is the time engine).
        """
        return self.reference.switching(_reduced(x), ctx)

    def sided(self, side):
        """This torque tracking the reference's branch ``side`` (``simulate.policies``)."""
        return eqx.tree_at(lambda q: q.reference, self, self.reference.sided(side))

    def reference_and_rate(self, x: FullState, ctx) -> tuple[Scalar, Scalar]:
        """(φ_ref, φ̇_ref) at the full state x.

        φ̇_ref = ∂φ_ref/∂θ θ̇ + ∂φ_ref/∂θ̇ θ̈ (one JVP), with θ̈ from the first row of eq. (1) at
        φ̈ = 0; 0 when ``rate_feedforward`` is False.

        Arguments:
            x: the full state (θ, φ, θ̇, φ̇) [rad, rad/s].
            ctx: the step's context (from :meth:`at_section`).

        Returns:
            (φ_ref [rad], φ̇_ref [rad/s]).
        """
        d22, h, b = pfl_terms(x, self.params)
        M = mass_matrix(x[:2], self.params)
        n = coriolis_vector(x[:2], x[2:], self.params) + gravity_vector(x[:2], self.params)
        thdd0 = (-h / b - n[0]) / M[0, 0]  # θ̈ when φ̈ = 0 (u = h/b, first row of eq. 1)
        if not self.rate_feedforward:
            return self.reference(_reduced(x), ctx), jnp.zeros((), x.dtype)
        # forward mode inside: φ̇_ref = Dφ_ref(x_r)·(θ̇, θ̈)
        return jax.jvp(lambda xr: self.reference(xr, ctx), (_reduced(x),), (jnp.stack([x[2], thdd0]),))

    def command(self, x: FullState, ctx) -> Scalar:
        """v = −k_p (φ − φ_ref) − k_d (φ̇ − φ̇_ref), the commanded φ̈ of eq. (11).

        Arguments:
            x: the full state (θ, φ, θ̇, φ̇) [rad, rad/s].
            ctx: the step's context (from :meth:`at_section`).

        Returns:
            v [rad/s²].
        """
        phi_r, dphi_r = self.reference_and_rate(x, ctx)
        return -self.kp * (x[1] - phi_r) - self.kd * (x[3] - dphi_r)

    def __call__(self, x: FullState, ctx) -> Scalar:
        """The motor torque u = clip((h + Δ22 v) / b, ±u_max) of eq. (11).

        Arguments:
            x: the full state (θ, φ, θ̇, φ̇) [rad, rad/s].
            ctx: the step's context (from :meth:`at_section`).

        Returns:
            u [N m].
        """
        d22, h, b = pfl_terms(x, self.params)
        u = (h + d22 * self.command(x, ctx)) / b
        return jnp.clip(u, -self.u_max, self.u_max)


def _reduced(x):
    return jnp.stack([x[0], x[2]])


THETA_ENGINE_MAX_RATE = 200.0
"""Largest |λ| of the torso error φ̈ = −k_p e − k_d ė under PFL [1/s] that 32 Dopri8 θ-engine steps
per phase integrate stably (a step lasts ~0.01 s: |hλ| ≈ 2, inside Dopri8's stability region);
scale it with ``SolverConfig.theta_steps``."""


def torso_error_rate(kp: float, kd: float) -> float:
    """max |λ| of s² + k_d s + k_p = 0 [1/s]: how fast the PFL torso error moves (eq. 11).

    Arguments:
        kp: stiffness k_p ≥ 0 [1/s²].
        kd: damping k_d ≥ 0 [1/s].

    Returns:
        The largest root magnitude [1/s].
    """
    disc = kd * kd - 4.0 * kp
    return (kd + float(np.sqrt(disc))) / 2.0 if disc >= 0 else float(np.sqrt(kp))


def check_theta_engine_rate(kp: float, kd: float, theta_steps: int, what: str) -> None:
    """Refuse PFL gains whose torso error is too fast for ``theta_steps`` explicit θ steps per phase.

    Arguments:
        kp: k_p [1/s²].
        kd: k_d [1/s].
        theta_steps: the θ engine's steps per phase.
        what: the caller, for the message.

    Raises:
        RimlessError: the rate exceeds :data:`THETA_ENGINE_MAX_RATE` · theta_steps / 32.
    """
    rate, allowed = torso_error_rate(kp, kd), THETA_ENGINE_MAX_RATE * theta_steps / 32
    if rate > allowed:
        raise RimlessError(f"{what}: the torso error's fastest rate {rate:.4g} 1/s exceeds what {theta_steps} "
                           f"explicit theta steps per phase integrate stably ({allowed:.4g} 1/s); lower the gains "
                           "or raise SolverConfig.theta_steps")
