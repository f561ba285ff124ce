"""The θ engine on the CT loops, where the φ clip puts kinks inside a swing phase: accuracy and cost.

    python benchmarks/check_ct_kink_accuracy.py

Reduced model, CTTorso at the paper's φ0, 401 starts y = θ̇ − θ̇* ∈ [−3, 0.6] on θ = 0 (most of them
reach the clip mid-swing; above 0.6 the starts are near stall, where the θ engine's map carries its
near-stall error and ``near_stall`` is flagged), and the full model under PFL tracking it (64 random
section states, near-stall ones left out). Max and median |P − P_ref| against the time engine at
rtol = atol = 1e-13, status mismatches, and µs per sample of the batched jitted map, for the θ engine
with its kinks located (the default) and without (``theta_kinks=0``: the engine before 2026-12-20,
which was 4e-4 off on the reduced and 7e-2 on the full loop), at 4 and 8 (reduced) or 12 and 32
(full) steps per phase. Timings are relative within one run (the time engine's own is printed).
"""
import time

import numpy as np

import jax
import jax.numpy as jnp

from rimless_jax.control.ct import CTTorso, design_ct  # (the package import enables float64)
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import ReducedSystem, SolverConfig, full_system


def batch(system, ys, cfg):
    f = jax.jit(jax.vmap(lambda y: poincare_map(system, y, cfg)))
    jax.block_until_ready(f(ys))
    t = time.perf_counter()
    out, step = jax.block_until_ready(f(ys))
    return np.asarray(out), step, (time.perf_counter() - t) / len(ys) * 1e6


def report(name, system, ys, configs, far_only):
    ref, ref_step, t_ref = batch(system, ys, SolverConfig(engine="time", rtol=1e-13, atol=1e-13))
    print(f"{name}: time engine (1e-13) {t_ref:.0f} us/sample")
    for label, cfg in configs:
        out, step, t = batch(system, ys, cfg)
        both = (np.asarray(ref_step.status) == 0) & (np.asarray(step.status) == 0)
        if far_only:
            both &= ~np.asarray(step.near_stall)
        err = np.abs(out - ref).reshape(len(ys), -1).max(1)[both]
        print(f"  {label:<36} max {err.max():.1e}  median {np.median(err):.1e}  status mismatches "
              f"{int(np.sum(np.asarray(step.status) != np.asarray(ref_step.status)))}  {t:.1f} us/sample")


p = WheelParams()
d = design_ct(p, paper.PHI0)
s0 = float(d.theta_dot0)
ys = jnp.asarray(s0 + np.linspace(-3, 0.6, 401))
report("reduced CT", ReducedSystem(p, CTTorso(d)), ys,
       [(f"theta, {n} steps{', kinks not located' if k == 0 else ''}", SolverConfig(engine="theta", theta_steps=n, theta_kinks=k))
        for n in (4, 8) for k in (None, 0)], far_only=False)
rng = np.random.default_rng(0)
yf = jnp.asarray(np.stack([paper.PHI0 + rng.uniform(-0.05, 0.05, 64), s0 + rng.uniform(-2.5, 0.5, 64),
                           rng.uniform(-0.3, 0.3, 64)], 1))
report("full PFL + CT", full_system(PFLTorque(CTTorso(d), p), p), yf,
       [(f"theta, {n} steps{', kinks not located' if k == 0 else ''}", SolverConfig(engine="theta", theta_steps=n, theta_kinks=k))
        for n in (12, 32) for k in (None, 0)], far_only=True)
