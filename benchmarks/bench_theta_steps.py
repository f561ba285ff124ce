"""θ engine: accuracy and speed of 4 vs 3 Dopri8 steps per phase (why the default stays 4).

Run: python benchmarks/bench_theta_steps.py. Prints, per step count, the max |θ̇'| error and the
max relative period error (away from stall) against the closed form on 1e4 random section
states, and the batched time per sample (best of 3, same process, so the ratio is fair).
"""

import time

import jax
import jax.numpy as jnp
import numpy as np

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare import exact_poincare_map, poincare_map
from rimless_jax.simulate import SolverConfig, reduced_system

phi, p = paper.PHI0, WheelParams()
system = reduced_system(phi)
ys = jnp.asarray(np.random.default_rng(0).uniform(-3.0, -0.8, 10_000))
ex = jax.jit(jax.vmap(lambda y: exact_poincare_map(y, phi, p)))(ys)
for n in (4, 3):
    cfg = SolverConfig(engine="theta", theta_steps=n)
    f = jax.jit(jax.vmap(lambda y: poincare_map(system, y, cfg)))
    y1, st = jax.block_until_ready(f(ys))
    ok = np.asarray(st.status) == 0
    far = ok & ~np.asarray(st.near_stall)
    err = np.max(np.abs(np.asarray(y1) - np.asarray(ex.theta_dot_next))[ok])
    per = np.max(np.abs(np.asarray(st.t_end) - np.asarray(ex.period))[far] / np.asarray(ex.period)[far])
    best = min((lambda t0: (jax.block_until_ready(f(ys)[0]), time.perf_counter() - t0)[1])(time.perf_counter())
               for _ in range(3))
    print(f"{n} steps: map error {err:.1e} rad/s, period error {per:.1e} (relative, away from stall), "
          f"{best / ys.size * 1e6:.2f} us/sample")
