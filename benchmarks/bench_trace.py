"""Tracing cost of the batched maps: Python function calls (deterministic) and seconds (noisy).

Run by hand (not a test): ``python benchmarks/bench_trace.py``. Traces (``jax.jit(...).trace``, no
lowering or compile) ``vmap(poincare_map)`` over 24 states for: the full model under PFL tracking
the CT reference (time engine and θ engine: kinks located), the reduced model under the CT law (θ
engine) and the constant-φ reduced model (θ engine), and a vmapped ``solve_limit_cycle`` of the
reduced model; then ``jacfwd``/``jacrev`` of one full map and the gradient of a batched reduced CT
map. Function calls are counted by cProfile, so two commits can be compared on a noisy
machine; the seconds are one trace each, under the profiler.
"""

from __future__ import annotations

import cProfile
import math
import pstats
import time

import jax
import jax.numpy as jnp

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.control import CTTorso, design_ct
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.model import WheelParams
from rimless_jax.poincare import poincare_map, solve_limit_cycle
from rimless_jax.simulate import ReducedSystem, SolverConfig, full_system, reduced_system

PHI0 = math.radians(18.26)


def _count(fn, *args):
    pr = cProfile.Profile()
    t = time.perf_counter()
    pr.enable()
    jax.jit(fn).trace(*args)
    pr.disable()
    return pstats.Stats(pr).total_calls, time.perf_counter() - t


def main() -> None:
    p = WheelParams()
    ct = design_ct(p, PHI0)
    pfl = full_system(PFLTorque(CTTorso(ct), p), p)
    y3 = jnp.tile(jnp.asarray([PHI0 - 0.023, float(ct.theta_dot0) - 0.484, -0.127]), (24, 1))
    y1 = jnp.full((24,), float(ct.theta_dot0) - 0.3)
    cases = {
        "full PFL-CT, time engine": (pfl, y3, SolverConfig(engine="time")),
        "full PFL-CT, theta engine": (pfl, y3, SolverConfig(engine="theta")),
        "reduced CT, theta engine": (ReducedSystem(p, CTTorso(ct)), y1, SolverConfig(engine="theta")),
        "reduced constant phi, theta engine": (reduced_system(PHI0, p), y1, SolverConfig(engine="theta")),
    }
    print(f"{'traced (vmap over 24 states)':42s} {'calls':>10s} {'seconds':>8s}")
    for name, (system, ys, cfg) in cases.items():
        calls, secs = _count(jax.vmap(lambda y, s=system, c=cfg: poincare_map(s, y, c)), ys)
        print(f"{name:42s} {calls:10d} {secs:8.2f}")
    sysr = reduced_system(PHI0, p)
    calls, secs = _count(jax.vmap(lambda y: solve_limit_cycle(sysr, y).section_state), y1)
    print(f"{'reduced solve_limit_cycle (Newton)':42s} {calls:10d} {secs:8.2f}")




def main_derivatives() -> None:
    """Forward and reverse mode: ``jacfwd`` and ``jacrev`` of one map (full model, PFL tracking the
    CT reference, both engines) and the gradient of a masked sum over a batch (reduced, CT)."""
    p = WheelParams()
    ct = design_ct(p, PHI0)
    pfl = full_system(PFLTorque(CTTorso(ct), p), p)
    y3 = jnp.asarray([PHI0 - 0.023, float(ct.theta_dot0) - 0.484, -0.127])
    print(f"{'traced (one map, 3 states)':42s} {'calls':>10s} {'seconds':>8s}")
    for eng in ("theta", "time"):
        for name, jac in (("jacfwd", jax.jacfwd), ("jacrev", jax.jacrev)):
            # the time engine differentiates in one mode per config (SolverConfig.autodiff)
            cfg = SolverConfig(engine=eng, autodiff="forward" if name == "jacfwd" else "reverse")
            calls, secs = _count(jac(lambda y: poincare_map(pfl, y, cfg)[0]), y3)
            print(f"{'full PFL-CT, ' + eng + ' engine, ' + name:42s} {calls:10d} {secs:8.2f}")
    red = ReducedSystem(p, CTTorso(ct))
    y1 = jnp.full((6,), float(ct.theta_dot0) - 0.3)
    cfg = SolverConfig(engine="theta")
    calls, secs = _count(jax.grad(lambda v: jnp.sum(jax.vmap(lambda y: poincare_map(red, y, cfg)[0])(v))), y1)
    print(f"{'reduced CT, theta engine, grad of a batch':42s} {calls:10d} {secs:8.2f}")


if __name__ == "__main__":
    main()
    main_derivatives()
