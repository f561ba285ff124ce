"""Dense samples of a closed-loop rollout for plots: each completed phase re-integrated on a
time grid, and NaN breaks at the impacts so a line plot does not draw the jumps."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from rimless_jax.control.terrain import with_slope
from rimless_jax.simulate.rollout import Rollout


@eqx.filter_jit
def _phase_samples(system, x0, ctx, T, n: int):
    ts = T * jnp.linspace(0.0, 1.0, n)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, x, args: system.vector_field(x, ctx)), diffrax.Tsit5(),
        t0=0.0, t1=T, dt0=None, y0=x0, saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-9), max_steps=8192, throw=False,
    )
    return ts, sol.ys


def dense_trajectory(system, run: Rollout, n_per_phase: int = 40, slopes=None):
    """Re-integrate a rollout's completed phases on a time grid (Tsit5, 1e-9) for plots.

    Arguments:
        system: the system ``run`` came from (a ``FullSystem``).
        run: the rollout; only its ``n_completed`` steps are sampled.
        n_per_phase: samples per phase (pre- and post-impact phase of each step).
        slopes: for a terrain run (``control.terrain.terrain_rollout``) the per-step slopes:
            phase 2k uses slope γ_k and 2k + 1 uses γ_{k+1}.

    Returns:
        numpy (t, x, seg): times [s], states (θ, φ, θ̇, φ̇), and seg = 2k for the pre-impact
        phase of step k, 2k + 1 for its post-impact phase.
    """
    st = run.steps
    ts, xs, seg = [], [], []
    t0 = 0.0
    for k in range(int(run.n_completed)):
        sa = system if slopes is None else with_slope(system, jnp.asarray(slopes[k], jnp.float64))
        sb = system if slopes is None else with_slope(system, jnp.asarray(slopes[k + 1], jnp.float64))
        ctx = sa.policy.at_section(st.x_start[k])
        t_imp = float(st.t_impact[k]) - t0
        t_end = float(st.t_end[k]) - t0
        ta, xa = _phase_samples(sa, st.x_start[k], ctx, jnp.asarray(t_imp), n_per_phase)
        tb, xb = _phase_samples(sb, st.x_post[k], ctx, jnp.asarray(t_end - t_imp), n_per_phase)
        ts += [t0 + np.asarray(ta), t0 + t_imp + np.asarray(tb)]
        xs += [np.asarray(xa), np.asarray(xb)]
        seg += [np.full(n_per_phase, 2 * k), np.full(n_per_phase, 2 * k + 1)]
        t0 = float(st.t_end[k])
    if not ts:
        return np.zeros(0), np.zeros((0, 4)), np.zeros(0, int)
    return np.concatenate(ts), np.concatenate(xs), np.concatenate(seg)


def phase_breaks(X: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Insert a NaN row between phases so a line plot does not draw the impact jumps.

    Arguments:
        X: samples, one row per time (``dense_trajectory``'s x).
        seg: the phase index of each row (``dense_trajectory``'s seg).

    Returns:
        X as float with a NaN row before each change of phase.
    """
    cut = np.flatnonzero(np.diff(seg)) + 1
    return np.insert(np.asarray(X, float), cut, np.nan, axis=0)
