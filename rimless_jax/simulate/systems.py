"""Hybrid systems: a model (reduced or full) together with its parameters and policy.

Both systems expose the same small interface, so one simulator serves both:
``vector_field(x, ctx)``, ``impact(x, ctx)``, the Poincaré-section coordinates
(``to_section``/``from_section``) and the indices of θ and θ̇ in the state.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.model.dynamics import full_dynamics, kinetic_energy, reduced_dynamics
from rimless_jax.model.impact import impact_map, reduced_impact_map
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.simulate.policies import ConstantTorso, TorquePolicy, TorsoAnglePolicy
from rimless_jax.model.types import Scalar


class ReducedSystem(eqx.Module):
    """Reduced hybrid model: x = (θ, θ̇), flow eq. (2), impact eq. (4); φ from ``policy``.

    Section coordinate: y = θ̇ at θ = 0 (a scalar).
    """

    params: WheelParams
    policy: TorsoAnglePolicy

    theta_dot_index = 1
    takes_theta_trig = True
    """``vector_field`` takes (sin θ, cos θ) computed by the caller (the θ engine's grid)."""

    def vector_field(self, x, ctx, trig=None):
        return reduced_dynamics(x, self.policy(x, ctx), self.params, trig)

    def impact(self, x, ctx):
        return reduced_impact_map(x, self.policy(x, ctx), self.params)

    def switching(self, x, ctx):
        """The policy's switching function at x, or None (``simulate.policies``)."""
        return self.policy.switching(x, ctx)

    def from_section(self, y):
        return jnp.stack([jnp.zeros_like(y), y])

    def to_section(self, x):
        return x[1]

    def benign_post_impact(self, x):
        """A harmless post-impact state used in place of a failed phase's (keeps batches cheap)."""
        return jnp.array([self.params.alpha, -1.0], dtype=x.dtype)

    def kinetic_energy(self, x, ctx):
        """Kinetic energy with the torso locked: ½ (I1 + m_t l1²) θ̇² (φ̇ = 0)."""
        p = self.params
        return 0.5 * (p.I1 + p.m_total * p.l1**2) * x[1] ** 2


class FullSystem(eqx.Module):
    """Full hybrid model: x = (θ, φ, θ̇, φ̇), flow eq. (1) with u = policy(x), impact eq. (3).

    Section coordinates: y = (φ, θ̇, φ̇) at θ = 0.
    """

    params: WheelParams
    policy: TorquePolicy

    theta_dot_index = 2

    def __check_init__(self):
        inertia = self.params.I2 + self.params.m2 * self.params.l2**2
        # numpy, not jnp: under jit jnp.all of a constant is traced and cannot be branched on
        if not isinstance(inertia, jax.core.Tracer) and not bool(np.all(np.asarray(inertia) > 0)):
            raise RimlessError(
                "the full model needs a torso with inertia, I2 + m2 l2^2 > 0 (the torso angle has no "
                "dynamics otherwise); use the reduced model for the passive wheel (m2 = 0)"
            )

    def vector_field(self, x, ctx):
        return full_dynamics(x, self.policy(x, ctx), self.params)

    def impact(self, x, ctx):
        return impact_map(x, self.params)

    def switching(self, x, ctx):
        """The policy's switching function at x, or None (``simulate.policies``)."""
        return self.policy.switching(x, ctx)

    def from_section(self, y):
        return jnp.concatenate([jnp.zeros((1,), dtype=y.dtype), y])

    def to_section(self, x):
        return x[1:]

    def benign_post_impact(self, x):
        one = jnp.ones((), x.dtype)
        return jnp.stack([self.params.alpha * one, x[1], -one, 0.0 * one])

    def kinetic_energy(self, x, ctx):
        return kinetic_energy(x[:2], x[2:], self.params)


def rotate_frame(system, x, d):
    """The state x in a terrain frame rotated by d (the next segment's slope minus this one's).

    Angles are measured from the terrain normal, so keeping the world angles θ − γ (and φ − γ)
    continuous adds d to θ (and to φ for the full model); velocities are unchanged.

    Raises:
        RimlessError: ``system`` is neither a ``ReducedSystem`` nor a ``FullSystem``.
    """
    if isinstance(system, FullSystem):
        return x.at[0].add(d).at[1].add(d)
    if isinstance(system, ReducedSystem):
        return x.at[0].add(d)
    raise RimlessError(
        f"terrain walking supports ReducedSystem and FullSystem, got {type(system).__name__}"
    )


def reduced_system(phi: Scalar, params: WheelParams = WheelParams()) -> ReducedSystem:
    """The reduced system at constant torso angle φ (Table 1 parameters by default)."""
    return ReducedSystem(params, ConstantTorso(phi))


def full_system(policy: TorquePolicy, params: WheelParams = WheelParams()) -> FullSystem:
    """The full system driven by a torque policy (Table 1 parameters by default)."""
    return FullSystem(params, policy)


__all__ = ["FullSystem", "ReducedSystem", "full_system", "reduced_system", "rotate_frame"]
