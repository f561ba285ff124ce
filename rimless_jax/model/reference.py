"""Reference mechanics from positions alone: the independent truth the closed forms are
checked against (tests and ``rimless-jax reproduce``'s checks stage).

Nothing here uses the paper's M, C, G or ξ formulas: kinetic energy comes from the
velocities of the hip and torso points (autodiff of ``hip_position``/``torso_position``),
potential energy from heights in the world frame, and impacts from angular-momentum laws.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rimless_jax.model.dynamics import hip_position, torso_position
from rimless_jax.model.params import WheelParams


def kinematic_lagrangian(q: jax.Array, qd: jax.Array, p: WheelParams):
    """L = K − P of two point masses and two rotating bodies, from their positions."""

    def pos(q):
        return hip_position(q[0], p), torso_position(q[0], q[1], p)

    (h, t), (vh, vt) = jax.jvp(pos, (q,), (qd,))
    K = 0.5 * p.m1 * vh @ vh + 0.5 * p.m2 * vt @ vt + 0.5 * p.I1 * qd[0] ** 2 + 0.5 * p.I2 * qd[1] ** 2
    up = jnp.array([-jnp.sin(p.slope), jnp.cos(p.slope)])  # world "up" in terrain coordinates
    P = p.g * (p.m1 * h @ up + p.m2 * t @ up)
    return K - P


def euler_lagrange_accelerations(q: jax.Array, qd: jax.Array, u, p: WheelParams) -> jax.Array:
    """Solve d/dt ∂L/∂q̇ − ∂L/∂q = B u (B = [−1, 1]ᵀ) for q̈, every derivative by autodiff."""
    L = lambda q, qd: kinematic_lagrangian(q, qd, p)
    Mq = jax.hessian(L, argnums=1)(q, qd)
    mixed = jax.jacfwd(jax.grad(L, argnums=1), argnums=0)(q, qd)
    dLdq = jax.grad(L, argnums=0)(q, qd)
    return jnp.linalg.solve(Mq, jnp.array([-u, u]) + dLdq - mixed @ qd)


def angular_momenta(x: jax.Array, contact: jax.Array, p: WheelParams) -> jax.Array:
    """(angular momentum of the robot about ``contact``, torso angular momentum about the hip).

    An impulsive contact force at the new foot leaves the first unchanged; the motor torque
    is finite, so with no impulsive motor torque (the free impact, eq. 3) the second is
    unchanged too. ``x = (θ, φ, θ̇, φ̇)``, ``contact`` in the current terrain frame.
    """
    th, ph, thd, phd = x
    hip, tor = hip_position(th, p), torso_position(th, ph, p)
    vh = jax.jvp(lambda t: hip_position(t, p), (th,), (thd,))[1]
    vt = jax.jvp(lambda t, f: torso_position(t, f, p), (th, ph), (thd, phd))[1]
    cross = lambda r, v: r[0] * v[1] - r[1] * v[0]
    total = p.m1 * cross(hip - contact, vh) + p.m2 * cross(tor - contact, vt) + p.I1 * thd + p.I2 * phd
    torso = p.m2 * cross(tor - hip, vt) + p.I2 * phd
    return jnp.array([total, torso])
