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
current terrain normal) only θ is rotated. The stepping itself is the simulator's
(``simulate.segment_rollout`` over the per-segment systems ``with_slope`` makes, i.e.
``simulate.hybrid_step`` with a ``next_system``; ``simulate.rotate_frame``).

What changes with the slope: the plant's parameters (``system.params``) and, for the full
model under ``PFLTorque``, the PFL's plant model (``policy.params``; eq. 11 cancels the
gravity of the *true* plant, so φ̈ = v holds on every segment). What does not: the
controller's design (DT/CT gains, nominal cycle, φ_ref range), which is for level ground
— the reference policy keeps its design parameters.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, float_array
from rimless_jax.model.types import AngleGrid, Scalar, State
from rimless_jax.simulate.rollout import Rollout, segment_rollout
from rimless_jax.simulate.swing import SolverConfig


def slope_sequence(n_steps: int, *, amplitude_deg: float = 3.0, period_steps: float = 12.0, seed: int = 0,
                   noise_deg: float = 0.5) -> np.ndarray:
    """A smooth rolling terrain: γ_k = A sin(2π k / period) + noise.

    Arguments:
        n_steps: steps to walk (the sequence has n_steps + 1 slopes).
        amplitude_deg: A [deg].
        period_steps: period of the sine in steps.
        seed: seed of the noise (numpy ``default_rng``).
        noise_deg: standard deviation of the Gaussian noise [deg].

    Returns:
        γ_0, …, γ_{n_steps} [rad], a numpy array.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(n_steps + 1)
    deg = amplitude_deg * np.sin(2 * np.pi * k / period_steps) + noise_deg * rng.standard_normal(k.size)
    return np.radians(deg)


def with_slope(system, slope: Scalar):
    """The system with its plant's slope replaced (an array leaf: no recompile).

    Replaces ``system.params.slope`` and, when the policy carries a plant model
    (``policy.params``, e.g. ``PFLTorque``: eq. 11 cancels the true plant's gravity), that
    model's slope too; the reference's design parameters are left alone (the controller is
    designed for level ground).

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem``.
        slope: the new slope γ [rad].

    Returns:
        The same kind of system on slope γ.
    """
    # an array even for a Python number: ``tree_at`` runs no converter, and a float leaf would be
    # static (hybrid_step's next_system may differ from its system in array leaves only)
    slope = float_array(slope)
    system = eqx.tree_at(lambda s: s.params.slope, system, slope)
    if isinstance(getattr(system.policy, "params", None), WheelParams):
        system = eqx.tree_at(lambda s: s.policy.params.slope, system, slope)
    return system


@eqx.filter_jit
def terrain_rollout(system, x0: State, slopes: AngleGrid, config: SolverConfig = SolverConfig()) -> Rollout:
    """Walk len(slopes) − 1 steps over the slope sequence (``simulate.segment_rollout``; failures freeze).

    Step k runs on slope γ_k until heel-strike and on γ_{k+1} after it, the post-impact state
    rotated into the new frame (impact map eq. 3/4 of the old segment; module docstring).

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem`` (its slope is replaced per step).
        x0: the start state (reduced or full).
        slopes: γ_0, …, γ_n [rad] (n + 1 values for n steps).
        config: solver settings.

    Returns:
        The :class:`~rimless_jax.simulate.rollout.Rollout` of the n steps.
    """
    slopes = jnp.asarray(slopes, jnp.float64)
    return segment_rollout(eqx.filter_vmap(lambda g: with_slope(system, g))(slopes), x0, config)


def terrain_ok(slope, next_slope, alpha):
    """Is the step from segment slope γ_k to γ_{k+1} inside the walking model?

    Every segment must be walkable terrain, |γ| < α (``WheelParams``'s slope rule), and the kink
    must leave the new stance leg behind the section: after the rotation θ⁺ = α + (γ_{k+1} − γ_k)
    (module docstring) the post-impact half runs from θ⁺ down to θ = 0, so θ⁺ > 0. numpy or JAX
    (traceable, elementwise).

    Arguments:
        slope: γ_k [rad].
        next_slope: γ_{k+1} [rad].
        alpha: half the inter-spoke angle α [rad].

    Returns:
        |γ_k| < α, |γ_{k+1}| < α and γ_{k+1} − γ_k > −α (a boolean array).
    """
    return (abs(slope) < alpha) & (abs(next_slope) < alpha) & (next_slope - slope > -alpha)


def check_slopes(slopes: AngleGrid, alpha: float) -> None:
    """Check a slope sequence for :func:`terrain_rollout`.

    Arguments:
        slopes: γ_0, …, γ_n [rad].
        alpha: half the inter-spoke angle α [rad].

    Raises:
        RimlessError: not a finite 1-D sequence of at least 2 values every step of which is inside
            the model (:func:`terrain_ok`: |γ_k| < α and γ_{k+1} − γ_k > −α).
    """
    s = np.asarray(slopes, dtype=float)
    if s.ndim != 1 or s.size < 2 or not np.all(np.isfinite(s)) or not np.all(terrain_ok(s[:-1], s[1:], alpha)):
        raise RimlessError(f"slopes must be a 1-D sequence (>= 2 values) with |slope| < alpha = {alpha:.4f} rad "
                           "and every change of slope slope[k+1] - slope[k] > -alpha")
