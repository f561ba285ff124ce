"""Compile time (trace + XLA compile, no run) of the core programs, one fresh process per call.

The A/B behind the 2026-12-18 notes (time engine: one phase body scanned over both phases):
run it on two commits one after the other, in the same quiet window, and compare the TOTAL.
Programs: the full model's section map under PFL tracking the CT reference and under a PD torso
hold, each on the θ and the time engine, plus the PD map's Jacobian (forward mode on the θ
engine, reverse on the time engine).

    python benchmarks/bench_compile.py
"""
import math
import time
import equinox as eqx
import jax
import jax.numpy as jnp
from rimless_jax.control import CTTorso, design_ct
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.model import WheelParams
from rimless_jax.simulate import full_system, SolverConfig, PDTorsoHold
from rimless_jax.poincare import poincare_map
p = WheelParams(); PHI0 = math.radians(18.26)
ct = design_ct(p, PHI0)
tot = 0
for name, s in [("pfl", full_system(PFLTorque(CTTorso(ct), p), p)), ("pd", full_system(PDTorsoHold(phi_ref=PHI0)))]:
  for eng in ("theta", "time"):
    cfg = SolverConfig(engine=eng)
    y = jnp.asarray([PHI0, -1.1, 0.0])
    for kind, f in [("map", lambda s, y: poincare_map(s, y, cfg)[0]), ("jac", lambda s, y: (jax.jacfwd if eng == "theta" else jax.jacrev)(lambda v: poincare_map(s, v, cfg)[0])(y))]:
        if name == "pfl" and kind == "jac": continue
        t0 = time.perf_counter(); low = eqx.filter_jit(f).lower(s, y); c = low.compile(); dt = time.perf_counter() - t0
        tot += dt
        print(f"{name} {eng} {kind} {dt:.1f}", end="; ", flush=True)
print(f"TOTAL {tot:.1f}")
