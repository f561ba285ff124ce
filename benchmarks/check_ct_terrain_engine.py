"""Accuracy of the CT loop's terrain step on the θ engine (the metastability study's CT engine).

    python benchmarks/check_ct_terrain_engine.py [--walkers 2048]
    python benchmarks/check_ct_terrain_engine.py --full [--walkers 200]

The CT law clips φ into the torso range, so θ̈ has kinks inside a step where the law saturates,
and a fixed-step Runge–Kutta method loses its order across them. This prints, for 200 random
section states and slope pairs at σ = 3°, the next-section θ̇ of the θ engine (4, 16 and 64
Dopri8 steps per phase) and of the tuning surrogate's E-in-θ pass (``energy_pass``, 8 and 64
Dopri5 steps) against the time engine at 1e-12, and the Monte Carlo MFPT of the θ engine and
of the time engine (same seed: the same terrains) — does the per-step error move the statistic?

``--full``: the full model under PFL tracking the CT reference at σ = 2.5° (the metastability
study's full-model row): Monte Carlo walkers on the θ engine (``metastability.FULL_CONFIG``) and
on the time engine (``analysis.empirical.BATCH_CONFIG``) on the same terrains, with how the walks
ended and how many walkers end at the same step on both.
"""
import argparse
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.controller_tuning import CTSoftFirstPassage
from rimless_jax.analysis.metastability import IntegratedTerrain, monte_carlo_mfpt, terrain_step
from rimless_jax.compilation_cache import prefer_fast_cpu_compiles
from rimless_jax.control.ct import CTTorso, design_ct
from rimless_jax.model import WheelParams, paper
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import ReducedSystem

prefer_fast_cpu_compiles()
ap = argparse.ArgumentParser()
ap.add_argument("--walkers", type=int, default=None)
ap.add_argument("--full", action="store_true")
args = ap.parse_args()

if args.full:
    from rimless_jax.analysis.empirical import BATCH_CONFIG
    from rimless_jax.analysis.metastability import FULL_CONFIG, build_engine

    p = WheelParams()
    eng, x0 = build_engine(p, "ct", paper.PHI0, model="full")
    runs = {}
    for name, cfg in (("theta engine (FULL_CONFIG)", FULL_CONFIG), ("time engine (BATCH_CONFIG)", BATCH_CONFIG)):
        t = time.perf_counter()
        m = monte_carlo_mfpt(IntegratedTerrain(eng.system, cfg), math.radians(2.5), 0.0, x0, float(p.alpha),
                             walkers=args.walkers or 200, seed=0)
        runs[name] = m
        print(f"MFPT, {name}: {m.mfpt_steps:.3f} +- {m.stderr:.3f} steps, ended {m.failures} "
              f"({time.perf_counter() - t:.1f} s)")
    a, b = (m.first_passage for m in runs.values())
    print(f"walkers ending at the same step on both engines: {int(np.sum(a == b))} of {a.size}")
    raise SystemExit(0)
args.walkers = args.walkers or 2048

p, sig = WheelParams(), math.radians(3.0)
d = design_ct(p, paper.PHI0)
system = ReducedSystem(p, CTTorso(d))
rng = np.random.default_rng(1)
v = -rng.uniform(0.5, 1.8, 200)
g0, g1 = sig * rng.standard_normal((2, 200))
TIME = SolverConfig(engine="time", rtol=1e-12, atol=1e-12, event_tol=1e-13)


def step(config):
    eng = IntegratedTerrain(system, config)
    x, st = jax.jit(jax.vmap(lambda a, b, c: terrain_step(eng, jnp.stack([0.0 * a, a]), b, c, p.alpha)))(v, g0, g1)
    return np.asarray(x)[:, 1], np.asarray(st) == 0


ref, ref_ok = step(TIME)
print(f"walking steps: {ref_ok.sum()} of {v.size}; error of the next-section theta_dot against the time engine (1e-12):")
for n in (None, 16, 64):
    thd, ok = step(SolverConfig(theta_steps=n))
    e = np.abs(thd - ref)[ok & ref_ok]
    print(f"  theta engine, {n or 4:>2} Dopri8 steps/phase: max {e.max():.2e}  median {np.median(e):.2e} rad/s  "
          f"status differs {np.sum(ok != ref_ok)}")
for n in (8, 64):
    s = CTSoftFirstPassage(d, jnp.zeros((1, 2)), jnp.asarray(1.0), jnp.asarray(1.0), n)
    thd, r, c = jax.jit(jax.vmap(lambda a, b, cc: s.step(CTTorso(d), a, b, cc)))(v, g0, g1)
    ok = (np.asarray(r) > 0) & (np.asarray(c) > 0)
    e = np.abs(np.asarray(thd) - ref)[ok & ref_ok]
    print(f"  surrogate energy_pass, {n:>2} Dopri5 steps/half: max {e.max():.2e}  median {np.median(e):.2e} rad/s  "
          f"status differs {np.sum(ok != ref_ok)}")
x0 = jnp.array([0.0, float(d.theta_dot0)])
for name, cfg in (("theta engine (metastability's)", SolverConfig()),
                  ("time engine, rtol 1e-10", SolverConfig(engine="time", rtol=1e-10, atol=1e-10, event_tol=1e-11))):
    t = time.perf_counter()
    m = monte_carlo_mfpt(IntegratedTerrain(system, cfg), sig, 0.0, x0, float(p.alpha), walkers=args.walkers, seed=1)
    print(f"MFPT, {name}: {m.mfpt_steps:.3f} +- {m.stderr:.3f} steps ({m.walkers} walkers, {time.perf_counter() - t:.1f} s)")
