"""The CT law's cost inside the θ engine: its vector field, the Chebyshev gain k(θ), the batched map.

Run by hand (not a test): ``python benchmarks/bench_ct_field.py``. Prints nanoseconds per lane of
the jitted, vmapped θ-domain field (4096 lanes) for the constant-φ and the CT law and of the parts
of the CT law (k(θ) by ``chebyshev_linear_ext``, θ̇*(θ), φ_ref, the clip's switching function),
then the Clenshaw recurrence alone at several ``lax.scan`` unroll factors, and the batched reduced
CT map (4096 samples, θ engine, the default config) in µs per sample beside the constant-φ map.
Ratios are within one run on one machine (XLA's default code generation).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

import rimless_jax  # noqa: F401  (float64)
import rimless_jax.control.ct as ctm
from rimless_jax.model import WheelParams
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import ReducedSystem, SolverConfig, reduced_system
from rimless_jax.simulate.theta import theta_field

N = 4096


def per_lane_ns(fn, *args, repeats=200):
    f = jax.jit(fn)
    jax.block_until_ready(f(*args))
    t = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(f(*args))
    return (time.perf_counter() - t) / repeats / N * 1e9


def clenshaw_unrolled(c, x, unroll):
    def body(carry, ck):
        b1, b2 = carry
        return (2 * x * b1 - b2 + ck, b1), None

    (b1, b2), _ = jax.lax.scan(body, (jnp.zeros_like(x), jnp.zeros_like(x)), c[:0:-1], unroll=unroll)
    return x * b1 - b2 + c[0]


def main():
    p = WheelParams()
    d = ctm.design_ct(p)
    pol = ctm.CTTorso(d)
    th = jnp.linspace(-0.3, 0.3, N)
    thd = jnp.linspace(0.8, 1.5, N)
    z = jnp.stack([jnp.zeros(N), thd**2], 1)
    x = jnp.stack([th, -thd], 1)
    print(f"k(θ): {d.k_cheb.shape[0]} Chebyshev coefficients; ns per lane, {N} lanes")
    for name, s in (("constant phi", reduced_system(math.radians(18.26))), ("CT", ReducedSystem(p, pol))):
        print(f"  theta_field, {name:12s} {per_lane_ns(jax.vmap(lambda a, b: theta_field(s, a, b, None)), th, z):8.1f}")
    print(f"  k(θ) (chebyshev_linear_ext) {per_lane_ns(jax.vmap(d.k_at), th):8.1f}")
    print(f"  θ̇*(θ)                      {per_lane_ns(jax.vmap(d.nominal_theta_dot), th):8.1f}")
    print(f"  φ_ref                       {per_lane_ns(jax.vmap(d.phi_ref), x):8.1f}")
    print(f"  switching                   {per_lane_ns(jax.vmap(lambda v: pol.switching(v, None)), x):8.1f}")
    s_ = th / d.alpha
    for u in (1, 4, 8, 16, True):
        ns = per_lane_ns(jax.vmap(lambda v: clenshaw_unrolled(d.k_cheb, v, u)), s_)
        print(f"  Clenshaw alone, unroll={str(u):4s}  {ns:8.1f}" + ("   <- library" if u == getattr(ctm, "CLENSHAW_UNROLL", 1) else ""))
    y = jnp.asarray(np.random.default_rng(0).uniform(-1.3, -0.9, N))
    print(f"batched reduced map, {N} samples, θ engine (default SolverConfig): µs per sample")
    for name, s in (("constant phi", reduced_system(math.radians(18.26))), ("CT", ReducedSystem(p, pol))):
        f = jax.jit(jax.vmap(lambda v: poincare_map(s, v, SolverConfig())[0]))
        t = time.perf_counter()
        jax.block_until_ready(f(y))
        first = time.perf_counter() - t
        print(f"  {name:12s} {per_lane_ns(f, y, repeats=5) / 1e3:8.1f}   (compile + first call {first:.1f} s)")


if __name__ == "__main__":
    main()
