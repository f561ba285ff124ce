"""The full-model PFL continuation on the time engine (forward mode through diffrax, SolverConfig.autodiff)
against Newton on the θ engine (the default) at every branch point: section states and Floquet multipliers.

    python benchmarks/check_time_engine_continuation.py

2026-12-21 (2-core AMD EPYC): 6 points of k_d from 2 down in 14.1 s; states within 1.0e-10, multipliers
within 1.3e-9 of the θ engine's (32 Dopri8 steps per phase) Newton cycles.
"""
import time, numpy as np, jax.numpy as jnp, equinox as eqx
from rimless_jax.model import paper
from rimless_jax.continuation import continue_pfl_gain
from rimless_jax.continuation.problems import PFL_CONFIG
from rimless_jax.simulate import SolverConfig
from rimless_jax.poincare import solve_limit_cycle
from rimless_jax.control.closed_loop import full_closed_loop, make_reference
from rimless_jax.model import WheelParams
t0 = time.perf_counter()
br = continue_pfl_gain("kd", 2.0, 1.0, phi0=paper.PHI0, max_points=6, config=SolverConfig(engine="time"))
print("time-engine branch", round(time.perf_counter() - t0, 1), "s, points", len(br.values), "end", br.end)
base = full_closed_loop(make_reference("none", paper.PHI0), WheelParams(), kp=100.0, kd=2.0)
newton = eqx.filter_jit(lambda s, y: solve_limit_cycle(s, y, PFL_CONFIG))
by_size = lambda z: np.asarray(sorted(np.asarray(z), key=lambda v: (-abs(v), v.imag)))
for k in range(len(br.values)):
    s = eqx.tree_at(lambda s: s.policy.kd, base, jnp.asarray(float(br.values[k])))
    cyc = newton(s, jnp.asarray(br.section_states[k]) + 1e-3)
    print(float(br.values[k]), np.max(np.abs(np.asarray(cyc.section_state) - br.section_states[k])),
          np.max(np.abs(by_size(cyc.multipliers) - by_size(br.multipliers[k]))))
