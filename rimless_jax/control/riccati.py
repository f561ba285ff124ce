"""Periodic Riccati equation of the hybrid scalar LTV transverse system (paper §3.2).

On the nominal cycle, parameterised by θ (time runs as θ decreases from +α to −α,
dt = dθ/θ̇*(θ)), the transverse system is

    d x⊥/dt = a(θ) x⊥ + b(θ) δu            (flow, eq. 9),
    x⊥⁺ = F x⊥⁻  at θ = −α ↦ +α             (impact),

with F = ξ_r(φ0): since θ̇*(α) = ξ_r θ̇*(−α) on the cycle and the impact surface θ = −α is
itself the transversal section S(−α), the linearised jump is x⊥⁺ = ξ_r x⊥⁻ (with the
torso at φ0 through the impact). The Riccati thus treats the impact as uncontrolled: under
feedback the torso at impact is φ0 + k(−α) x⊥⁻ and the true closed-loop jump is
F_cl = ξ_r + ξ_r'(φ0) θ̇*(−α) k(−α) (≈ 0.69 vs ξ_r ≈ 0.84 for the default design); the true
closed-loop monodromy is ``CTDesign.linear_multiplier(closed_loop=True)``, which
``design_ct`` requires to be < 1 in magnitude. For the cost ∫ (Q x⊥² + R δu²) dt the cost-to-go s x⊥² (s, not p: p is WheelParams everywhere)
obeys, backward in time,

    −ds/dt = 2 a s + Q − b² s² / R,    i.e.   ds/dθ = −(2 a s + Q − b² s²/R) / θ̇*(θ),

integrated in *increasing* θ from −α (just before an impact) to +α (just after the
previous one), and the jump condition s(−α⁻) = F² s(+α⁺) (cost-to-go is continuous through
the impact: s⁻ x⁻² = s⁺ x⁺²). The periodic solution is the fixed point of the one-period
map s(−α) ↦ F² s(+α); we iterate it from s = 0 (a contraction when the periodic system
is stabilisable) and raise RimlessError if it does not settle. Gain: δu = k x⊥ with
k(θ) = −b(θ) s(θ) / R.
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


class RiccatiField(eqx.Module):
    """ds/dθ of the transverse Riccati equation (θ as the independent variable)."""

    phi0: jax.Array
    theta_dot0: jax.Array
    params: WheelParams
    Q: jax.Array
    R: jax.Array

    def __call__(self, theta, s, args=None):
        a, b = transverse_ab(theta, self.phi0, self.theta_dot0, self.params)
        speed = nominal_theta_dot(theta, self.phi0, self.theta_dot0, self.params)
        return -(2 * a * s + self.Q - b * b * s * s / self.R) / speed


@eqx.filter_jit
def riccati_period(field: RiccatiField, s_minus, grid):
    """Integrate one stance backward in time: s(−α⁻) ↦ s on ``grid`` (ascending, ends ±α)."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: field(t, y)),
        diffrax.Dopri8(),
        t0=grid[0], t1=grid[-1], dt0=None, y0=s_minus,
        saveat=diffrax.SaveAt(ts=grid),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12),
        max_steps=4096, throw=False,
    )
    return sol.ys, sol.result == diffrax.RESULTS.successful


def periodic_riccati(field: RiccatiField, F, grid, *, tol: float = 1e-12, max_periods: int = 200):
    """Periodic solution on ``grid``: returns (s on grid, periods used).

    Iterates s⁻ ← F² s(+α) until |Δs⁻| ≤ tol (1 + s⁻). RimlessError if the solve fails,
    s is not finite/positive, or it does not converge within ``max_periods``.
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
