"""Compile time of the CT tuning surrogate's gradient for three ways to write ``energy_pass`` (same numbers).

    for v in old s_steps s_ts; do python benchmarks/bench_energy_pass.py $v; done

old: diffrax over θ with ``SaveAt(ts=...)`` (the library's form of 2026-12-20, before its node clip and end-point
barrier: host callbacks, so no persistent cache);
s_steps: over s ∈ [0, 1] with the steps as nodes and no throw (no host callback); s_ts: over s with
``SaveAt(ts=...)``. First call of ``_value_and_grad`` (compile + run), no cache. 2026-12-20, 2 AMD EPYC
cores: old 17.3 s, s_steps 24.6 s, s_ts 26.3 s — why the library keeps "old".
"""
import sys, time, jax, jax.numpy as jnp, diffrax
jax.config.update("jax_enable_compilation_cache", False)
from rimless_jax.compilation_cache import prefer_fast_cpu_compiles
prefer_fast_cpu_compiles()
import rimless_jax.analysis.controller_tuning as T
from rimless_jax.model import WheelParams, paper
variant = sys.argv[1]
def energy_pass(pol, plant, theta0, theta1, e0, sign, n):
    theta0, theta1 = jnp.asarray(theta0, jnp.float64), jnp.asarray(theta1, jnp.float64)
    span = theta1 - theta0
    f = T._energy_field(pol, plant, sign)
    if variant == "old":
        ts = theta0 + span * jnp.linspace(0.0, 1.0, n + 1)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(f), diffrax.Dopri5(), theta0, theta1, span / n, e0,
            stepsize_controller=diffrax.ConstantStepSize(), saveat=diffrax.SaveAt(ts=ts), adjoint=diffrax.ForwardMode(), max_steps=n + 1)
        return ts, sol.ys
    term = diffrax.ODETerm(lambda s, e, args: span * f(theta0 + s * span, e))
    if variant == "s_ts":
        ss = jnp.linspace(0.0, 1.0, n + 1)
        sol = diffrax.diffeqsolve(term, diffrax.Dopri5(), 0.0, 1.0, 1.0 / n, e0, stepsize_controller=diffrax.ConstantStepSize(),
            saveat=diffrax.SaveAt(ts=ss), adjoint=diffrax.ForwardMode(), max_steps=n + 1, throw=False)
        return theta0 + ss * span, sol.ys
    if variant == "s_steps":
        sol = diffrax.diffeqsolve(term, diffrax.Dopri5(), 0.0, 1.0, 1.0 / n, e0, stepsize_controller=diffrax.ConstantStepSize(),
            saveat=diffrax.SaveAt(t0=True, steps=True), adjoint=diffrax.ForwardMode(), max_steps=n, throw=False)
        return theta0 + sol.ts * span, sol.ys
T.energy_pass = energy_pass
pr = T.ct_problem(WheelParams(), paper.PHI0, n_starts=4, n_steps=25)
t = time.perf_counter(); v, g = T._value_and_grad(pr.surrogate, jnp.zeros(3)); v.block_until_ready()
print(variant, f"first call {time.perf_counter() - t:.1f} s", float(v), g)
