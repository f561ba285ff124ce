"""Vector fields' cost per lane inside the θ engine: the CT law (its Chebyshev gain k(θ)), the full model.

Run by hand (not a test): ``python benchmarks/bench_fields.py``. Prints nanoseconds per lane of
the jitted, vmapped θ-domain field (4096 lanes) for the constant-φ and the CT law and of the parts
of the CT law (k(θ) by ``chebyshev_linear_ext``, θ̇*(θ), φ_ref, the clip's switching function),
then the Clenshaw recurrence alone at several ``lax.scan`` unroll factors, and the batched reduced
CT map (4096 samples, θ engine, the default config) in µs per sample beside the constant-φ map;
then the full model's field eq. (1) as the library writes it (``full_dynamics``, C q̇ elementwise by
``coriolis_vector``) beside the same field with C q̇ as a 2×2 matrix-vector product, and the
batched full map under a PD torso hold (kp = 20, kd = 2; 2000 samples, θ engine) in µs per sample.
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
from rimless_jax.model.dynamics import B, coriolis_matrix, full_dynamics, gravity_vector, mass_matrix
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import PDTorsoHold, ReducedSystem, SolverConfig, full_system, reduced_system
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


def full_dynamics_by_matrix(x, u, p):
    """Eq. (1) as ``full_dynamics`` wrote it before 2026-12-21: C q̇ as ``coriolis_matrix(q, q̇) @ q̇``."""
    q, qd = x[:2], x[2:]
    rhs = B * u - coriolis_matrix(q, qd, p) @ qd - gravity_vector(q, p)
    M = mass_matrix(q, p)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    qdd = jnp.stack([M[1, 1] * rhs[0] - M[0, 1] * rhs[1], M[0, 0] * rhs[1] - M[1, 0] * rhs[0]]) / det
    return jnp.concatenate([qd, qdd])


def full_model(p):
    x = jnp.stack([jnp.linspace(-0.3, 0.3, N), jnp.full(N, 0.3), jnp.linspace(-1.5, -0.8, N), jnp.linspace(-0.1, 0.1, N)], 1)
    u = jnp.linspace(-1.0, 1.0, N)
    print(f"full model, eq. (1): ns per lane, {N} lanes")
    for name, fd in (("full_dynamics (C q̇ elementwise)", full_dynamics), ("C q̇ as a 2×2 matvec", full_dynamics_by_matrix)):
        print(f"  {name:34s} {per_lane_ns(jax.vmap(lambda a, b, fd=fd: fd(a, b, p)), x, u):8.1f}")
    phi0 = math.radians(18.26)
    s = full_system(PDTorsoHold(phi_ref=phi0, kp=20.0, kd=2.0))
    rng = np.random.default_rng(0)
    ys = jnp.asarray(np.stack([phi0 + rng.uniform(-0.05, 0.05, 2000), rng.uniform(-2.0, -0.9, 2000),
                               rng.uniform(-0.3, 0.3, 2000)], 1))
    f = jax.jit(jax.vmap(lambda y: poincare_map(s, y, SolverConfig(engine="theta"))[0]))
    jax.block_until_ready(f(ys))
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        jax.block_until_ready(f(ys))
        best = min(best, time.perf_counter() - t)
    print(f"batched full map, PD torso hold, 2000 samples, θ engine: {best / 2000 * 1e6:.1f} µs per sample (best of 5)")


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
    full_model(p)


if __name__ == "__main__":
    main()
