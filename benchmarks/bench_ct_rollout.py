"""The reduced CT loop's batched rollout on the time engine (the ROA batches' config) and on the θ engine.

Run by hand (not a test): ``python benchmarks/bench_ct_rollout.py``. 1024 starts (θ ∈ [−0.15, 0.15],
θ̇ = θ̇*(0) + U(−1.5, 0.9)), 15 hybrid steps each, ``jit(vmap(rollout))`` with the CLI's classic CPU
emitters: compile + first call, one warm run, µs per sample-step and the final statuses of each (the θ
engine gives ROLLBACK to starts with θ̇ ≥ 0, which the time engine rolls back and on). For issue 12:
the empirical CT ROA runs on ``analysis.empirical.BATCH_CONFIG`` (time engine).
"""

import time

import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.compilation_cache import prefer_fast_cpu_compiles

prefer_fast_cpu_compiles()

from rimless_jax.analysis.empirical import BATCH_CONFIG  # noqa: E402
from rimless_jax.control import CTTorso, design_ct  # noqa: E402
from rimless_jax.model import WheelParams  # noqa: E402
from rimless_jax.simulate import ReducedSystem, SolverConfig, rollout  # noqa: E402
from rimless_jax.status import Status  # noqa: E402


def main(n=1024, steps=15):
    p = WheelParams()
    d = design_ct(p)
    s = ReducedSystem(p, CTTorso(d))
    rng = np.random.default_rng(0)
    x0 = jnp.asarray(np.stack([rng.uniform(-0.15, 0.15, n), float(d.theta_dot0) + rng.uniform(-1.5, 0.9, n)], 1))
    for name, cfg in (("time engine, BATCH_CONFIG", BATCH_CONFIG), ("θ engine, default", SolverConfig(engine="theta"))):
        f = jax.jit(jax.vmap(lambda x, cfg=cfg: rollout(s, x, steps, cfg).status))
        t = time.perf_counter()
        st = np.asarray(f(x0))
        first = time.perf_counter() - t
        t = time.perf_counter()
        jax.block_until_ready(f(x0))
        run = time.perf_counter() - t
        counts = {Status(int(c)).name: int(k) for c, k in zip(*np.unique(st, return_counts=True))}
        print(f"{name:26s} compile + first {first:5.1f} s, run {run:5.2f} s ({run / n / steps * 1e6:.0f} µs per "
              f"sample-step), statuses {counts}")


if __name__ == "__main__":
    main()
