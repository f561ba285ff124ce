"""The ROA batches' time engine on the reduced CT loop with the clip's kinks located (``theta_kinks=2``,
one solve per branch) and without (``theta_kinks=0``, ``analysis.empirical.VALUES_BATCH_CONFIG``).

    python benchmarks/check_batch_kinks.py

A fresh process per setting (no persistent cache): 4096 random CT starts (θ ∈ [−0.3, 0.3],
θ̇ − θ̇*(0) ∈ [−3, 1]) rolled 30 steps by ``IntegratedEngine`` (``evaluate``): the first call's time (a
16-row chunk: compile), the 4096-row call twice (a second shape: compile + run, then run), and whether
every row gets the same status, step count and recovered flag, with the largest difference of the
convergence errors. 2026-12-21 (2-core AMD EPYC), two runs: compile 12.9 → 8.4 s and 7.7 → 5.2 s, 4096 rows
warm 16.6 → 13.3 s and 8.52 → 8.61 s (no clear change), every row classified alike, errors within 1.5e-11.
"""
import os
import subprocess
import sys
import tempfile

CHILD = r'''
import sys, time, math, dataclasses, numpy as np, jax, jax.numpy as jnp
jax.config.update("jax_enable_compilation_cache", False)
from rimless_jax.model import WheelParams
from rimless_jax.control import CTTorso, design_ct
from rimless_jax.simulate import ReducedSystem
from rimless_jax.analysis.empirical import IntegratedEngine, BATCH_CONFIG, evaluate
k, out = int(sys.argv[1]), sys.argv[2]
p = WheelParams(); d = design_ct(p, math.radians(18.26))
cfg = dataclasses.replace(BATCH_CONFIG, theta_kinks=k)
eng = IntegratedEngine(ReducedSystem(d.params, CTTorso(d)), d.theta_dot0, jnp.asarray(1e-2), d.phi0, 30, cfg)
rng = np.random.default_rng(0)
rows = np.stack([rng.uniform(-0.3, 0.3, 4096), float(d.theta_dot0) + rng.uniform(-3, 1, 4096)], 1)
t = time.perf_counter(); evaluate(eng, rows[:16]); t1 = time.perf_counter() - t
t = time.perf_counter(); o = evaluate(eng, rows, chunk_size=4096); t2 = time.perf_counter() - t
t = time.perf_counter(); o = evaluate(eng, rows, chunk_size=4096); t3 = time.perf_counter() - t
print(f"theta_kinks={k}: first call (compile) {t1:.1f} s, 4096 rows {t2:.1f} s, again {t3:.2f} s, recovered {int(np.sum(o.recovered))}")
np.save(out, np.stack([o.status, o.steps, o.error, o.recovered], 1))
'''

if __name__ == "__main__":
    d = tempfile.mkdtemp()
    for k in (2, 0):
        subprocess.run([sys.executable, "-c", CHILD, str(k), os.path.join(d, f"k{k}.npy")], check=True)
    import numpy as np
    a, b = np.load(os.path.join(d, "k2.npy")), np.load(os.path.join(d, "k0.npy"))
    ok = np.isfinite(a[:, 2]) & np.isfinite(b[:, 2])
    print("same status / steps / recovered for every row:", bool(np.array_equal(a[:, 0], b[:, 0])),
          bool(np.array_equal(a[:, 1], b[:, 1])), bool(np.array_equal(a[:, 3], b[:, 3])),
          f"; max |convergence error difference| {np.max(np.abs(a[ok, 2] - b[ok, 2])):.1e}")
