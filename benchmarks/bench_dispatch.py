"""One unbatched jitted reduced map call, returning y alone or (y, StepResult), with JAX's CPU async dispatch on and off.

Run by hand (not a test): ``python benchmarks/bench_dispatch.py [rounds]``. Each round starts two
fresh processes (``jax_cpu_enable_async_dispatch`` True, then False: the option acts only when set
before the CPU backend starts; ``RIMLESS_JAX_ASYNC_DISPATCH=1`` keeps rimless_jax's import from
turning it off, its default since 2026-12-22) and prints the median of 1500 calls (each followed by
``block_until_ready``) of ``jax.jit(lambda y: poincare_map(reduced_system(phi), y)[0])`` and of the
same map returning its whole ``(y, StepResult)``. With async dispatch on, the CPU client runs a
program its cost analysis finds expensive on a worker thread; the hand-off to that thread is part
of what the second number adds (bench_core.py's "returning (y, StepResult)" row): see
benchmarks/README.md, "One unbatched call".
"""

import subprocess
import sys

CHILD = r"""
import math, os, sys, time
import jax
jax.config.update("jax_cpu_enable_async_dispatch", sys.argv[1] == "on")
os.environ["RIMLESS_JAX_ASYNC_DISPATCH"] = "1"  # keep this choice: importing rimless_jax turns it off
import jax.numpy as jnp, numpy as np
import rimless_jax  # noqa: F401
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import SolverConfig, reduced_system
s = reduced_system(math.radians(18.26))
y = jnp.asarray(-1.07)
fs = {"y only": jax.jit(lambda v: poincare_map(s, v, SolverConfig())[0]),
      "(y, StepResult)": jax.jit(lambda v: poincare_map(s, v, SolverConfig()))}
out = []
for name, f in fs.items():
    jax.block_until_ready(f(y))
    ts = []
    for _ in range(1500):
        t = time.perf_counter()
        jax.block_until_ready(f(y))
        ts.append(time.perf_counter() - t)
    out.append(f"{name} {np.median(ts) * 1e6:6.1f} us")
print(f"async dispatch {sys.argv[1]:3s}: " + ", ".join(out))
"""


def main(rounds: int = 3):
    for _ in range(rounds):
        for mode in ("on", "off"):
            subprocess.run([sys.executable, "-c", CHILD, mode], check=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
