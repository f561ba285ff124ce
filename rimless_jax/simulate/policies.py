"""The torso input as a policy argument (a pytree callable).

A policy is an equinox Module with two methods:

* ``at_section(x)``: called once per step at the start of the step (the Poincaré section
  θ = 0, or the initial state); returns a context pytree held fixed for that step (the
  discrete-time controller stores its per-step torso angle here);
* ``__call__(x, ctx)``: the input at state ``x`` during the step. For the reduced model it
  is the torso angle φ; for the full model it is the motor torque u.

A policy whose input has a kink inside a step (a saturation) also overrides
``switching(x, ctx)``, a scalar that changes sign exactly at the kink, and ``sided(side)``, the
policy with the branch frozen: for side > 0 (< 0) the smooth law that holds where
switching > 0 (< 0), extended analytically past the kink; side = 0 the policy itself. The θ
engine locates the zeros and integrates each step on one branch, since a fixed-step tableau
loses its order across a kink, and its derivatives their accuracy where a stage sits on the kink
itself (``simulate.theta``). The time engine ends a solve at each zero (an event) and starts the
next on the other branch, so its reverse-mode derivatives carry a jump of the field there
(``simulate.swing``). The defaults (``None``; ``self``) say the input is smooth within a step.

A reduced-model policy whose φ within a step depends on θ and the context only, never on θ̇
(``ConstantTorso``, the DT controller, Remark 2's blend of one), says so by ``rate_free = True``.
The θ engine's dE/dθ = 2θ̈ is then linear in E = θ̇² (eq. 2: θ̈ = −(m2 l1 l2 sin(θ−φ) E + g̃)/m̃),
so its map is as accurate near stall as away from it and only its step time is not
(``poincare.find_limit_cycle`` then takes the time from one time-engine step, not a second Newton).

Controllers of later modules subclass these without touching the simulator.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from rimless_jax.model.params import checked_float, float_array


def _nonnegative(v):
    return v >= 0


def _smooth(self, x: jax.Array, ctx):
    """The input is smooth in x within a step: no switching function (module docstring)."""
    return None


def _itself(self, side):
    """A smooth policy has one branch: itself (module docstring)."""
    return self


class TorsoAnglePolicy(eqx.Module):
    """Base class: torso angle φ(x, ctx) for the reduced model x = (θ, θ̇)."""

    switching = _smooth
    sided = _itself
    rate_free = False
    """φ within a step does not depend on θ̇ (module docstring); False unless a subclass says so. A
    subclass of a rate-free policy whose ``__call__`` reads θ̇ must set it back to False."""

    def at_section(self, x: jax.Array):
        return jnp.zeros(())

    def __call__(self, x: jax.Array, ctx) -> jax.Array:
        raise NotImplementedError


class ConstantTorso(TorsoAnglePolicy):
    """φ ≡ phi: the open-loop reduced model of eq. (2) with constant torso angle."""

    phi: jax.Array = eqx.field(converter=float_array)
    rate_free = True

    def __call__(self, x, ctx):
        return jnp.asarray(self.phi, dtype=jnp.float64)


class TorquePolicy(eqx.Module):
    """Base class: motor torque u(x, ctx) for the full model x = (θ, φ, θ̇, φ̇)."""

    switching = _smooth
    sided = _itself

    def at_section(self, x: jax.Array):
        return jnp.zeros(())

    def __call__(self, x: jax.Array, ctx) -> jax.Array:
        raise NotImplementedError


class ZeroTorque(TorquePolicy):
    """u ≡ 0: the unforced full model (torso swings freely)."""

    def __call__(self, x, ctx):
        return jnp.zeros((), dtype=jnp.float64)


class PDTorsoHold(TorquePolicy):
    """u = −kp(φ − φ_ref) − kd φ̇ + u_ff: a plain PD torso hold (no feedback linearisation).

    A simple full-model policy for examples and tests; the paper's partial feedback
    linearisation (eq. 11) belongs to the control layer.

    Attributes:
        phi_ref: the held torso angle φ_ref [rad].
        kp: stiffness k_p >= 0 [N m/rad].
        kd: damping k_d >= 0 [N m s/rad].

    Raises:
        RimlessError: a concrete gain that is negative or not finite (the message names it);
            traced gains are not checked (a NaN gain is data: status NONFINITE).
    """

    phi_ref: jax.Array = eqx.field(converter=float_array)
    kp: jax.Array = eqx.field(default=200.0, converter=checked_float("PDTorsoHold.kp", "N m/rad", _nonnegative, ">= 0"))
    kd: jax.Array = eqx.field(default=20.0, converter=checked_float("PDTorsoHold.kd", "N m s/rad", _nonnegative, ">= 0"))

    def __call__(self, x, ctx):
        return -self.kp * (x[1] - self.phi_ref) - self.kd * x[3]
