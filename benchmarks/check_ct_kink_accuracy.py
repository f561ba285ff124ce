"""How far the fixed-step θ engine is from the time engine on the CT loop, where the φ clip has a kink mid-swing.

    python benchmarks/check_ct_kink_accuracy.py

Prints max and median |P_theta(y) − P_time(y)| over y ∈ [−3, 1] (81 starts at the paper's φ0)
for 4 (default), 8 and 16 θ steps per phase, status mismatches, and the error at a few y. The
2026-12-20 run (2-core AMD EPYC): max 4.3e-4 / 8.9e-5 / 3.2e-5 rad/s, median ~1e-10, no status
mismatch; the largest errors where the unclipped law crosses the clip (|y| ≈ 0.6–1).
"""
import numpy as np

import jax
import jax.numpy as jnp

from rimless_jax.control.ct import CTTorso, design_ct  # (the package import enables float64)
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import ReducedSystem, SolverConfig

p = WheelParams()
d = design_ct(p, paper.PHI0)
s0 = float(d.theta_dot0)
system = ReducedSystem(p, CTTorso(d))
ys = np.linspace(-3, 1.0, 81)
batch = lambda cfg: jax.jit(jax.vmap(lambda y: poincare_map(system, y, cfg)))(jnp.asarray(ys + s0))
ref, ref_step = batch(SolverConfig(engine="time"))
ok = np.asarray(ref_step.status) == 0
for n in (None, 8, 16):
    out, step = batch(SolverConfig(engine="theta", theta_steps=n))
    err = np.abs(np.asarray(out) - np.asarray(ref))
    both = ok & (np.asarray(step.status) == 0)
    print(f"theta steps {n or 4:>2}: max {err[both].max():.1e}  median {np.median(err[both]):.1e}  "
          f"status mismatches {int(np.sum(np.asarray(step.status) != np.asarray(ref_step.status)))}")
    if n is None:
        print("  " + "  ".join(f"y={y:+.1f}: {e:.0e}" for y, e in zip(ys[::10], err[::10])))
