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
``design_ct`` requires to be < 1 in magnitude. For the cost ∫ (Q x⊥² + R δu²) dt the cost-to-go p x⊥²
obeys, backward in time,

    −dp/dt = 2 a p + Q − b² p² / R,    i.e.   dp/dθ = −(2 a p + Q − b² p²/R) / θ̇*(θ),

integrated in *increasing* θ from −α (just before an impact) to +α (just after the
previous one), and the jump condition p(−α⁻) = F² p(+α⁺) (cost-to-go is continuous through
the impact: p⁻ x⁻² = p⁺ x⁺²). The periodic solution is the fixed point of the one-period
map p(−α) ↦ F² p(+α); we iterate it from p = 0 (a contraction when the periodic system
is stabilisable) and raise RimlessError if it does not settle. Gain: δu = k x⊥ with
k(θ) = −b(θ) p(θ) / R.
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
    """dp/dθ of the transverse Riccati equation (θ as the independent variable)."""

    phi0: jax.Array
    theta_dot0: jax.Array
    params: WheelParams
    Q: jax.Array
    R: jax.Array

    def __call__(self, theta, p, args=None):
        a, b = transverse_ab(theta, self.phi0, self.theta_dot0, self.params)
        speed = nominal_theta_dot(theta, self.phi0, self.theta_dot0, self.params)
        return -(2 * a * p + self.Q - b * b * p * p / self.R) / speed


@eqx.filter_jit
def riccati_period(field: RiccatiField, p_minus, grid):
    """Integrate one stance backward in time: p(−α⁻) ↦ p on ``grid`` (ascending, ends ±α)."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: field(t, y)),
        diffrax.Dopri8(),
        t0=grid[0], t1=grid[-1], dt0=None, y0=p_minus,
        saveat=diffrax.SaveAt(ts=grid),
        stepsize_controller=diffrax.PIDController(rtol=1e-12, atol=1e-12),
        max_steps=4096, throw=False,
    )
    return sol.ys, sol.result == diffrax.RESULTS.successful


def periodic_riccati(field: RiccatiField, F, grid, *, tol: float = 1e-12, max_periods: int = 200):
    """Periodic solution on ``grid``: returns (p on grid, periods used).

    Iterates p⁻ ← F² p(+α) until |Δp⁻| ≤ tol (1 + p⁻). RimlessError if the solve fails,
    p is not finite/positive, or it does not converge within ``max_periods``.
    """
    p_minus = jnp.zeros((), jnp.float64)
    F2 = float(F) ** 2
    for k in range(1, max_periods + 1):
        ps, ok = riccati_period(field, p_minus, grid)
        new = F2 * float(ps[-1])
        if not bool(ok) or not np.all(np.isfinite(np.asarray(ps))):
            raise RimlessError(
                "periodic Riccati solve failed (ODE solver error or non-finite p); the nominal "
                "cycle may be too close to stalling (choose a larger phi0) or the weights Q, R extreme"
            )
        if abs(new - float(p_minus)) <= tol * (1 + abs(new)):
            ps = ps.at[0].set(new)  # p(−α⁻) on the periodic orbit
            if not float(jnp.min(ps)) > 0:
                raise RimlessError("periodic Riccati solution is not positive: the design is not stabilising")
            return ps, k
        p_minus = jnp.asarray(new, jnp.float64)
    raise RimlessError(
        f"periodic Riccati solution did not converge in {max_periods} periods "
        f"(last change {abs(new - float(p_minus)):.3e}); the transverse system may not be stabilisable"
    )
