"""θ engine: RK stages unrolled vs in a ``lax.scan`` (``SolverConfig.stage_loop``), compile and run.

Run by hand (not a test): ``python benchmarks/bench_stage_loop.py``. Prints, for both settings,
the compile time of the reduced batched map, the full model's map, its ``jacfwd`` and ``jacrev``
(PD torso hold kp = 20, kd = 2, 8 θ steps), and the run time of the batched maps (reduced 1e4
samples, full 2e3) and of one reduced call; then the reduced model under the CT law (a switching
function: kinks located), the compile of the gradient of a batched map (6 members) and the
batched map's run time (1e4 samples). Ratios are within one run on one machine.
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.poincare import poincare_map
from rimless_jax.control import CTTorso, design_ct
from rimless_jax.model import WheelParams
from rimless_jax.simulate import PDTorsoHold, ReducedSystem, SolverConfig, full_system, reduced_system

PHI0 = math.radians(18.26)


def _compile(fn, *args):
    t = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c, time.perf_counter() - t


def _run(c, *args, repeats=5):
    jax.block_until_ready(c(*args))
    t = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(c(*args))
    return (time.perf_counter() - t) / repeats


def measure(loop: bool) -> dict:
    out = {}
    cfg = SolverConfig(engine="theta", stage_loop=loop)
    sysr = reduced_system(PHI0)
    ys = jnp.asarray(np.random.default_rng(0).uniform(-3, -0.8, 10_000))
    c, out["reduced batched compile [s]"] = _compile(jax.vmap(lambda y: poincare_map(sysr, y, cfg)[0]), ys)
    out["reduced batched [us/sample]"] = _run(c, ys) / ys.size * 1e6
    one, _ = _compile(lambda y: poincare_map(sysr, y, cfg)[0], ys[0])
    out["reduced one call [us]"] = _run(one, ys[0], repeats=500) * 1e6
    sysf = full_system(PDTorsoHold(phi_ref=PHI0, kp=20.0, kd=2.0))
    cf = SolverConfig(engine="theta", theta_steps=8, stage_loop=loop)
    g = lambda y: poincare_map(sysf, y, cf)[0]
    y3 = jnp.asarray([PHI0 + 0.01, -1.1, 0.1])
    for name, fn in (("full map", g), ("full jacfwd", jax.jacfwd(g)), ("full jacrev", jax.jacrev(g))):
        _, out[f"{name} compile [s]"] = _compile(fn, y3)
    yb = jnp.asarray(np.stack([PHI0 + np.zeros(2000), np.linspace(-2.5, -1, 2000), np.zeros(2000)], 1))
    c, _ = _compile(jax.vmap(g), yb)
    out["full batched [us/sample]"] = _run(c, yb) / 2000 * 1e6
    ct = design_ct(WheelParams(), PHI0)
    sys_ct = ReducedSystem(WheelParams(), CTTorso(ct))
    batch = lambda v: jax.vmap(lambda y: poincare_map(sys_ct, y, cfg)[0])(v)
    y6 = float(ct.theta_dot0) + jnp.asarray([-1.2, -0.9, -0.6, -0.4, -0.2, 0.3])
    _, out["CT reduced batch grad compile [s]"] = _compile(jax.grad(lambda v: jnp.sum(batch(v))), y6)
    yc = float(ct.theta_dot0) + jnp.asarray(np.random.default_rng(1).uniform(-2.0, 0.3, 10_000))
    c, _ = _compile(batch, yc)
    out["CT reduced batched [us/sample]"] = _run(c, yc) / yc.size * 1e6
    return out


if __name__ == "__main__":
    a, b = measure(False), measure(True)
    print(f"{'measurement':34s} {'unrolled':>10s} {'loop':>10s} {'loop/unrolled':>14s}")
    for k in a:
        print(f"{k:34s} {a[k]:10.2f} {b[k]:10.2f} {b[k] / a[k]:14.2f}")
