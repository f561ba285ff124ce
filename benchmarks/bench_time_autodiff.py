"""The time engine's Jacobian in forward mode (``SolverConfig(autodiff="forward")``: diffrax.ForwardMode,
``jax.jacfwd``) against reverse mode (the default: diffrax.RecursiveCheckpointAdjoint, ``jax.jacrev``).

    python benchmarks/bench_time_autodiff.py [--rounds 2]

Each case runs in a fresh child process (no persistent compilation cache), the two modes alternating
so a noisy machine hurts both alike: trace + lower, XLA compile and run (median of 20 calls) of the
3×3 Jacobian of the full section map under the PD torso hold and under PFL tracking the CT reference
(whose rate jumps at the φ clip: a kink event), and a cold full-model ``find_limit_cycle`` (Newton
takes its Jacobian in forward mode since this change; "reverse" runs the same Newton with a
reverse-mode Jacobian, as before). Also prints the largest difference between the two Jacobians,
relative to the largest entry (both differentiate the discretised solve, whose step-size decisions
they treat differently: they agree to the solver's tolerance, not to round-off).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r'''
import json, math, statistics, sys, time
import equinox as eqx, jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_compilation_cache", False)
from rimless_jax.control import CTTorso, design_ct
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.model import WheelParams
from rimless_jax.simulate import full_system, SolverConfig, PDTorsoHold
from rimless_jax.poincare import poincare_map
import rimless_jax.poincare.cycles as cycles
case, mode = sys.argv[1], sys.argv[2]
p = WheelParams(); PHI0 = math.radians(18.26)
cfg = SolverConfig(engine="time", autodiff=mode)
out = {}
if case == "newton":
    if mode == "reverse":  # the same Newton with a reverse-mode Jacobian (one VJP per row), as before
        def _mrj(system, y, config):
            def f(v):
                y1, step = poincare_map(system, v, config.reverse_mode())
                return jnp.atleast_1d(y1), step
            fy, vjp, step = jax.vjp(f, y, has_aux=True)
            return fy - y, jax.vmap(vjp)(jnp.eye(fy.size))[0], step
        cycles._map_residual_jacobian = _mrj
    system = full_system(PDTorsoHold(phi_ref=PHI0))
    t0 = time.perf_counter()
    cyc = cycles.find_limit_cycle(system, jnp.asarray([PHI0, -1.1, 0.0]), config=SolverConfig(engine="time"))
    out["cold find_limit_cycle [s]"] = time.perf_counter() - t0
    out["multipliers"] = [abs(complex(m)) for m in np.asarray(cyc.multipliers)]
else:
    if case == "pd":
        system, y = full_system(PDTorsoHold(phi_ref=PHI0)), jnp.asarray([PHI0, -1.1, 0.0])
    else:
        system, y = full_system(PFLTorque(CTTorso(design_ct(p, PHI0)), p), p), jnp.asarray([PHI0 - 0.023, -1.6, -0.127])
    jac = jax.jacfwd if mode == "forward" else jax.jacrev
    f = lambda s, v: jac(lambda w: poincare_map(s, w, cfg)[0])(v)
    t0 = time.perf_counter(); low = eqx.filter_jit(f).lower(system, y); t1 = time.perf_counter()
    c = low.compile(); t2 = time.perf_counter()
    J = jax.block_until_ready(c(system, y))
    runs = []
    for _ in range(20):
        t = time.perf_counter(); jax.block_until_ready(c(system, y)); runs.append(time.perf_counter() - t)
    out.update({"trace + lower [s]": t1 - t0, "compile [s]": t2 - t1, "run [ms]": 1e3 * statistics.median(runs),
                "J": np.asarray(J).tolist()})
print("JSON" + json.dumps(out))
'''


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    res = {}
    for r in range(args.rounds):
        for case in ("pd", "pfl", "newton"):
            for mode in ("reverse", "forward"):
                o = subprocess.run([sys.executable, "-c", CHILD, case, mode], capture_output=True, text=True,
                                   env=dict(os.environ))
                line = [ln for ln in o.stdout.splitlines() if ln.startswith("JSON")]
                if not line:
                    sys.exit(f"{case} {mode} failed:\n{o.stderr[-3000:]}")
                d = json.loads(line[0][4:])
                res.setdefault((case, mode), []).append(d)
                print(r, case, mode, {k: (round(v, 3) if isinstance(v, float) else "...") for k, v in d.items()}, flush=True)
    print("\n| case | measurement | reverse | forward | forward/reverse |\n|---|---|---|---|---|")
    for case in ("pd", "pfl", "newton"):
        rows = res[(case, "reverse")][0].keys()
        for k in rows:
            if k in ("J", "multipliers"):
                continue
            a = statistics.median(d[k] for d in res[(case, "reverse")])
            b = statistics.median(d[k] for d in res[(case, "forward")])
            print(f"| {case} | {k} | {a:.2f} | {b:.2f} | {b / a:.2f} |")
    import numpy as np
    for case in ("pd", "pfl"):
        Jr, Jf = np.asarray(res[(case, "reverse")][0]["J"]), np.asarray(res[(case, "forward")][0]["J"])
        print(f"{case}: max |J_forward − J_reverse| / max |J| = {np.max(np.abs(Jf - Jr)) / np.max(np.abs(Jr)):.1e}")
    mr, mf = res[("newton", "reverse")][0]["multipliers"], res[("newton", "forward")][0]["multipliers"]
    print(f"newton: |multipliers| reverse {np.round(mr, 10)}, forward {np.round(mf, 10)}")


if __name__ == "__main__":
    main()
