"""Walking over a per-step slope sequence (the paper's video: varying terrain).

The terrain is piecewise planar with its kinks at the foot contact points: step k runs
with the stance foot on a segment of slope γ_k, and the swing foot lands (at θ = −α in the
old frame — the kink lies on the old plane, so the heel-strike geometry and the impact
map (eq. 3) are those of the old segment) on the next segment, of slope γ_{k+1}. The
angles are measured from the terrain normal, so after the impact they are rotated into
the new frame keeping the world angles θ − γ, φ − γ continuous:

    θ⁺ ← θ⁺ + (γ_{k+1} − γ_k),    φ⁺ ← φ⁺ + (γ_{k+1} − γ_k),    velocities unchanged.

A "step" here runs from the section θ = 0 on segment k, through heel-strike, to the section
on segment k+1. For the reduced model (x = (θ, θ̇), φ set by the policy relative to the
current terrain normal) only θ is rotated.

What changes with the slope: the plant's parameters (``system.params``) and, for the full
model under ``PFLTorque``, the PFL's plant model (``policy.params``; eq. 11 cancels the
gravity of the *true* plant, so φ̈ = v holds on every segment). What does not: the
controller's design (DT/CT gains, nominal cycle, φ_ref range), which is for level ground
— the reference policy keeps its design parameters.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.simulate.rollout import Rollout, StepResult, integrate_phase
from rimless_jax.simulate.status import Status, first_failure
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import FullSystem, ReducedSystem


def slope_sequence(n_steps: int, *, amplitude_deg: float = 3.0, period_steps: float = 12.0, seed: int = 0,
                   noise_deg: float = 0.5) -> np.ndarray:
    """A smooth rolling terrain: γ_k = A sin(2π k / period) + small noise [rad] (n_steps + 1 values)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n_steps + 1)
    deg = amplitude_deg * np.sin(2 * np.pi * k / period_steps) + noise_deg * rng.standard_normal(k.size)
    return np.radians(deg)


def with_slope(system, slope):
    """The system with its plant's slope replaced (an array leaf: no recompile).

    Replaces ``system.params.slope`` and, when the policy carries a plant model
    (``policy.params``, e.g. ``PFLTorque``), that model's slope too; the reference's
    design parameters are left alone (the controller is designed for level ground).
    """
    system = eqx.tree_at(lambda s: s.params.slope, system, slope)
    if isinstance(getattr(system.policy, "params", None), WheelParams):
        system = eqx.tree_at(lambda s: s.policy.params.slope, system, slope)
    return system


def rotate_frame(system, x, d):
    """Rotate the post-impact state into the next segment's frame: θ += d (and φ += d for
    the full model); velocities unchanged. RimlessError for other systems."""
    if isinstance(system, FullSystem):
        return x.at[0].add(d).at[1].add(d)
    if isinstance(system, ReducedSystem):
        return x.at[0].add(d)
    raise RimlessError(
        f"terrain walking supports ReducedSystem and FullSystem, got {type(system).__name__}"
    )


def terrain_step(system, x0, slope, slope_next, config: SolverConfig = SolverConfig()) -> StepResult:
    """One step: section on slope γ_k → heel-strike → section on slope γ_{k+1}."""
    sa = with_slope(system, slope)
    sb = with_slope(system, slope_next)
    ctx = sa.policy.at_section(x0)
    a = integrate_phase(sa, x0, ctx, False, config)
    ok_a = a.status == Status.WALKING
    x_post = sa.impact(a.x_end, ctx)
    d = slope_next - slope
    x_post = rotate_frame(sa, x_post, d)
    x_post = jnp.where(ok_a, x_post, sa.benign_post_impact(x0))
    b = integrate_phase(sb, x_post, ctx, True, config)
    # energy lost at impact (same frame): K(x⁻) − K(x⁺)
    lost = sa.kinetic_energy(a.x_end, ctx) - sa.kinetic_energy(x_post, ctx)
    return StepResult(x0, a.x_end, x_post, b.x_end, a.duration, a.duration + b.duration, lost,
                      first_failure(a.status, b.status), jnp.asarray(a.near_stall | b.near_stall))


@eqx.filter_jit
def terrain_rollout(system, x0, slopes: jax.Array, config: SolverConfig = SolverConfig()) -> Rollout:
    """Walk len(slopes) − 1 steps over the slope sequence (lax.scan; failures freeze)."""
    slopes = jnp.asarray(slopes, jnp.float64)

    def body(carry, gs):
        x, t, status = carry
        s = terrain_step(system, x, gs[0], gs[1], config)
        new_status = jnp.where(status == Status.WALKING, s.status, status)
        ok = new_status == Status.WALKING
        rec = eqx.tree_at(lambda r: (r.t_impact, r.t_end, r.status), s, (t + s.t_impact, t + s.t_end, new_status))
        return (jnp.where(ok, s.x_end, x), jnp.where(ok, t + s.t_end, t), new_status), rec

    init = (x0, jnp.zeros(()), jnp.asarray(Status.WALKING, jnp.int32))
    (_, _, status), steps = jax.lax.scan(body, init, jnp.stack([slopes[:-1], slopes[1:]], axis=1))
    return Rollout(steps=steps, status=status, n_completed=jnp.sum(steps.status == Status.WALKING).astype(jnp.int32))


def check_slopes(slopes, alpha: float) -> None:
    s = np.asarray(slopes, dtype=float)
    if s.ndim != 1 or s.size < 2 or not np.all(np.isfinite(s)) or not np.all(np.abs(s) < alpha):
        raise RimlessError(f"slopes must be a 1-D sequence (>= 2 values) with |slope| < alpha = {alpha:.4f} rad")
