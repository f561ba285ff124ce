"""The reduced map on the time engine (the reference), batched: best of 5 over 1e4 samples, no cache.

    python benchmarks/bench_time_engine_batch.py    # run it on two commits, alternately, to compare
"""
import math
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_compilation_cache", False)
from rimless_jax.poincare import poincare_map  # noqa: E402
from rimless_jax.simulate import SolverConfig, reduced_system  # noqa: E402

sr = reduced_system(math.radians(18.26))
cfg = SolverConfig(engine="time")
f = jax.jit(jax.vmap(lambda y: poincare_map(sr, y, cfg)[0]))
ys = jnp.linspace(-3, -0.8, 10000)
f(ys).block_until_ready()
ts = []
for _ in range(5):
    t = time.perf_counter()
    f(ys).block_until_ready()
    ts.append(time.perf_counter() - t)
print(f"{min(ts):.3f} s for 1e4 samples (best of 5)")
