"""Periodic Riccati equation of the hybrid scalar LTV transverse system (paper §3.2).

The transverse system of eq. (9) flows with d x⊥/dt = a(θ) x⊥ + b(θ) δu over one stance and
jumps x⊥⁺ = F x⊥⁻ at the impact, F = ξ_r(φ0) (eq. 4; the impact treated as uncontrolled). For
the cost ∫ (Q x⊥² + R δu²) dt the cost-to-go s x⊥² obeys, in θ,

    ds/dθ = −(2 a s + Q − b² s²/R) / θ̇*(θ),      s(−α⁻) = F² s(+α⁺),

and the periodic solution is the fixed point of the one-period map, iterated from s = 0. Gain:
δu = k x⊥ with k(θ) = −b(θ) s(θ) / R.

Derivation: docs/derivations.md#periodic-riccati-equation
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.control.transverse import nominal_theta_dot, transverse_ab
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import AngleGrid, Flag, Scalar


class RiccatiField(eqx.Module):
    """ds/dθ of the transverse Riccati equation (θ as the independent variable)."""

    phi0: jax.Array
    """φ0 [rad] of the nominal cycle."""
    theta_dot0: jax.Array
    """θ̇*(0) [rad/s]."""
    params: WheelParams
    Q: jax.Array
    """State weight of the cost ∫ (Q x⊥² + R δu²) dt."""
    R: jax.Array
    """Input weight of the cost."""

    def __call__(self, theta: Scalar, s: Scalar, args=None) -> Scalar:
        """ds/dθ = −(2 a s + Q − b² s²/R) / θ̇*(θ), with a, b of eq. (10).

        Arguments:
            theta: the wheel angle θ [rad].
            s: the cost-to-go weight s(θ) of s x⊥².
            args: unused (the diffrax signature).

        Returns:
            ds/dθ [per rad].
        """
        a, b = transverse_ab(theta, self.phi0, self.theta_dot0, self.params)
        speed = nominal_theta_dot(theta, self.phi0, self.theta_dot0, self.params)
        return -(2 * a * s + self.Q - b * b * s * s / self.R) / speed


@eqx.filter_jit
def riccati_period(field: RiccatiField, s_minus: Scalar, grid: AngleGrid) -> tuple[AngleGrid, Flag]:
    """Integrate one stance backward in time: s(−α⁻) ↦ s on ``grid`` (ascending, ends ±α).

    Arguments:
        field: the Riccati right-hand side.
        s_minus: s(−α⁻), just before an impact.
        grid: ascending θ nodes [rad] from −α to +α.

    Returns:
        (s on ``grid``, whether every ODE solve succeeded) (Dopri8, rtol = atol = 1e-12).

    One solve per grid cell in a ``lax.scan``, not one solve with ``SaveAt(ts=grid)``: diffrax
    checks saved times with ``eqx.error_if``, a host callback, and XLA programs with host callbacks
    are never written to the persistent compilation cache, so every CLI run recompiled this one
    (~0.8 s compile + 0.6 s trace on 2 cores).
    """

    def cell(s, ends):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, args: field(t, y)),
            diffrax.Dopri8(),
            t0=ends[0], t1=ends[1], dt0=None, y0=s,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12),
            max_steps=4096, throw=False,
        )
        s1 = sol.ys[-1]
        return s1, (s1, sol.result == diffrax.RESULTS.successful)

    _, (ss, ok) = jax.lax.scan(cell, jnp.asarray(s_minus, jnp.float64), (grid[:-1], grid[1:]))
    return jnp.concatenate([jnp.reshape(s_minus, (1,)).astype(ss.dtype), ss]), jnp.all(ok)


def periodic_riccati(field: RiccatiField, F: Scalar, grid: AngleGrid, *, tol: float = 1e-12,
                     max_periods: int = 200) -> tuple[AngleGrid, int]:
    """Periodic solution of the hybrid Riccati equation on ``grid`` (paper §3.2).

    Iterates s⁻ ← F² s(+α) (the jump condition s(−α⁻) = F² s(+α⁺)) from s = 0 until
    |Δs⁻| ≤ tol (1 + s⁻).

    Arguments:
        field: the Riccati right-hand side ds/dθ.
        F: the impact jump x⊥⁺ = F x⊥⁻ (ξ_r(φ0) of eq. 4).
        grid: ascending θ nodes [rad] from −α to +α.
        tol: relative tolerance on s(−α⁻).
        max_periods: most periods iterated.

    Returns:
        (s on ``grid`` with s(−α⁻) at its first node, periods used).

    Raises:
        RimlessError: the ODE solve fails, s is not finite or not positive, or the iteration does
            not converge within ``max_periods``.
    """
    s_minus = jnp.zeros((), jnp.float64)
    F2 = float(F) ** 2
    for k in range(1, max_periods + 1):
        ss, ok = riccati_period(field, s_minus, grid)
        new = F2 * float(ss[-1])
        if not bool(ok) or not np.all(np.isfinite(np.asarray(ss))):
            raise RimlessError(
                "periodic Riccati solve failed (ODE solver error or non-finite s); the nominal "
                "cycle may be too close to stalling (choose a larger phi0) or the weights Q, R extreme"
            )
        if abs(new - float(s_minus)) <= tol * (1 + abs(new)):
            ss = ss.at[0].set(new)  # s(−α⁻) on the periodic orbit
            if not float(jnp.min(ss)) > 0:
                raise RimlessError("periodic Riccati solution is not positive: the design is not stabilising")
            return ss, k
        s_minus = jnp.asarray(new, jnp.float64)
    raise RimlessError(
        f"periodic Riccati solution did not converge in {max_periods} periods "
        f"(last change {abs(new - float(s_minus)):.3e}); the transverse system may not be stabilisable"
    )
