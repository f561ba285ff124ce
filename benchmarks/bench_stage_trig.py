"""Stage trigonometry by rotation (``SolverConfig.rotate_trig``) against evaluating it, in one process.

    python benchmarks/bench_stage_trig.py [rounds]

The constant-φ reduced map on the θ engine (φ = 18.26°, defaults otherwise, 1e4 speeds
θ̇0 ~ U(−3, −0.8)) compiled twice: ``rotate_trig=True`` (the default: every Runge–Kutta stage's
sin/cos θ is its node's rotated by the stage's offset, whose sin/cos are computed once per phase)
and ``rotate_trig=False`` (sin/cos(θ − φ) evaluated at every stage, two transcendentals). Then,
alternating, ``rounds`` timings of each batched program (default 15) and of each unbatched
one-call program (2000 calls per round), best and median, the XLA cost analysis's flop count of the
unbatched program (the CPU client runs a program under 1000 flops inline: benchmarks/README.md,
"One unbatched call and XLA's cost analysis"), and the largest difference of the two maps.
"""

import math
import sys
import time

import numpy as np

import rimless_jax  # noqa: F401  (float64)
import jax
import jax.numpy as jnp

from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import SolverConfig, reduced_system


def main(rounds: int) -> None:
    s = reduced_system(math.radians(18.26))
    ys = jnp.asarray(np.random.default_rng(0).uniform(-3.0, -0.8, 10_000))
    v = jnp.asarray(-1.2)
    progs, outs, flops = {}, {}, {}
    for rotate in (True, False):
        cfg = SolverConfig(engine="theta", rotate_trig=rotate)
        batched = jax.jit(jax.vmap(lambda y, c=cfg: poincare_map(s, y, c)))
        one = jax.jit(lambda y, c=cfg: poincare_map(s, y, c)[0])
        outs[rotate] = jax.block_until_ready(batched(ys))
        one(v).block_until_ready()
        flops[rotate] = one.lower(v).compile().cost_analysis()["flops"]
        progs[rotate] = (batched, one)
    batch_t = {r: [] for r in progs}
    call_t = {r: [] for r in progs}
    for _ in range(rounds):
        for r, (batched, one) in progs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(batched(ys))
            batch_t[r].append((time.perf_counter() - t0) / len(ys) * 1e6)
            calls = []
            for _ in range(2000):
                t0 = time.perf_counter()
                one(v).block_until_ready()
                calls.append(time.perf_counter() - t0)
            call_t[r].append(float(np.median(calls)) * 1e6)
    (ya, sa), (yb, sb) = outs[True], outs[False]
    print(f"constant-phi reduced map, theta engine, {len(ys)} samples, {rounds} alternating rounds; "
          f"statuses equal: {bool(np.all(np.asarray(sa.status) == np.asarray(sb.status)))}; "
          f"max |difference of the maps| {float(jnp.max(jnp.abs(ya - yb))):.1e}")
    for r in progs:
        print(f"  rotate_trig={r!s:5s} batched best {min(batch_t[r]):6.2f} median {np.median(batch_t[r]):6.2f} us/sample;"
              f" one call median-of-medians {np.median(call_t[r]):6.1f} us (best round {min(call_t[r]):6.1f});"
              f" cost analysis {flops[r]:.0f} flops")
    print(f"  batched median ratio (False / True) {np.median(batch_t[False]) / np.median(batch_t[True]):.2f}x; "
          f"one call (True / False) {np.median(call_t[True]) / np.median(call_t[False]):.2f}x")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 15)
