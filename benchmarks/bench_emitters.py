"""Compile and run time with XLA's CPU fusion emitters (jaxlib's default) against its classic emitters.

``rimless_jax.compilation_cache.prefer_fast_cpu_compiles`` (called by the CLI and the test suite)
sets ``--xla_cpu_use_fusion_emitters=false``. This benchmark is the evidence: fresh child
processes, alternately with and without the flag (so a noisy machine hurts both alike), no
persistent cache; each child compiles and runs the core programs and reports seconds.

    python benchmarks/bench_emitters.py [--rounds 3]

Prints, per measurement, the median over rounds of each variant and the ratio classic/fusion.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r'''
import json, math, time
import equinox as eqx, jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_compilation_cache", False)
from rimless_jax.simulate import full_system, SolverConfig, PDTorsoHold, reduced_system
from rimless_jax.poincare import poincare_map, find_gait
PHI0 = math.radians(18.26)
out = {}
def timed(key, thunk):
    t0 = time.perf_counter(); r = thunk(); out[key] = time.perf_counter() - t0; return r
def best(f, x, n):
    f(x).block_until_ready(); ts = []
    for _ in range(n):
        t0 = time.perf_counter(); f(x).block_until_ready(); ts.append(time.perf_counter() - t0)
    return min(ts)
timed("find_gait(phi), cold [s]", lambda: find_gait(PHI0))
sr = reduced_system(PHI0)
yr = jnp.linspace(-3.0, -0.8, 10000)
fr = timed("reduced batched map, compile [s]", lambda: jax.jit(jax.vmap(lambda y: poincare_map(sr, y)[0])).lower(yr).compile())
out["reduced batched map, 1e4 samples [us/sample]"] = best(fr, yr, 50) / 1e4 * 1e6
one = jax.jit(lambda y: poincare_map(sr, y)[0]); y1 = jnp.asarray(-1.2)
out["reduced map, one call, best [us]"] = best(one, y1, 2000) * 1e6
s = full_system(PDTorsoHold(phi_ref=PHI0))
ys = jnp.asarray(np.stack([PHI0 + np.zeros(2000), np.linspace(-2.5, -1.0, 2000), np.zeros(2000)], 1))
y3 = ys[0]
for eng in ("theta", "time"):
    cfg = SolverConfig(engine=eng)
    f = timed(f"full map ({eng} engine) batched, compile [s]",
              lambda: jax.jit(jax.vmap(lambda y: poincare_map(s, y, cfg)[0])).lower(ys).compile())
    out[f"full map ({eng} engine), 2e3 samples [us/sample]"] = best(f, ys, 5) / 2000 * 1e6
    jac = jax.jacfwd if eng == "theta" else jax.jacrev
    timed(f"full map ({eng} engine) {jac.__name__}, compile [s]",
          lambda: jax.jit(jac(lambda y: poincare_map(s, y, cfg)[0])).lower(y3).compile())
print("RESULT " + json.dumps(out))
'''

FLAG = "--xla_cpu_use_fusion_emitters=false"


def run_child(classic: bool) -> dict:
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if "fusion_emitters" not in f)
    env = dict(os.environ, XLA_FLAGS=f"{flags} {FLAG if classic else ''}".strip(), RIMLESS_JAX_NO_CACHE="1")
    res = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    line = next(ln for ln in res.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    runs = {False: [], True: []}
    for r in range(args.rounds):
        for classic in (False, True):
            runs[classic].append(run_child(classic))
            print(f"round {r + 1}/{args.rounds} {'classic' if classic else 'fusion'} done", flush=True)
    print(f"\nmedian of {args.rounds} rounds; load average {os.getloadavg()[0]:.2f} at the end")
    print(f"{'measurement':56s} {'fusion (default)':>17s} {'classic':>10s} {'classic/fusion':>15s}")
    for key in runs[False][0]:
        a = statistics.median(r[key] for r in runs[False])
        b = statistics.median(r[key] for r in runs[True])
        print(f"{key:56s} {a:17.3f} {b:10.3f} {b / a:15.2f}")


if __name__ == "__main__":
    main()
