"""Taylor coefficients of the closed-form DT loop map: one ``jet`` pass vs nested ``jax.grad``.

Run by hand: ``python benchmarks/bench_taylor.py [degree]`` (default 6). Prints the wall time of
each (trace + compile + run, first call) and their largest coefficient difference: the numbers
quoted in ``analysis.taylor``'s docstring.
"""

from __future__ import annotations

import sys
import time

import jax.numpy as jnp
import numpy as np

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.analysis.dt_certificate import dt_exact_map
from rimless_jax.analysis.taylor import _nested_grad_jit, _taylor_jit
from rimless_jax.control import design_dt
from rimless_jax.model import WheelParams, paper

if __name__ == "__main__":
    degree = int(sys.argv[1]) if len(sys.argv) > 1 else 6
    d = design_dt(WheelParams(), paper.PHI0, n_check=0)
    f = lambda v: dt_exact_map(d, v)
    at = jnp.asarray(0.0)
    t = time.perf_counter()
    jet = np.asarray(_taylor_jit(f, degree, at))
    t_jet = time.perf_counter() - t
    t = time.perf_counter()
    nested = np.asarray(_nested_grad_jit(f, degree, at))
    t_nested = time.perf_counter() - t
    print(f"degree {degree}: jet {t_jet:.2f} s, nested grad {t_nested:.2f} s, ratio {t_nested / t_jet:.1f}, "
          f"max |difference| {np.max(np.abs(jet - nested)):.2e}")
