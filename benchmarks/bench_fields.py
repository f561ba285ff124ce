"""Vector fields' cost per lane inside the θ engine: the CT law (its Chebyshev gain k(θ)), the full model.

Run by hand (not a test): ``python benchmarks/bench_fields.py`` (XLA's default CPU emitters) and
``XLA_FLAGS=--xla_cpu_use_fusion_emitters=false python benchmarks/bench_fields.py`` (the classic
emitters, which the CLI and the test suite ask for). Prints nanoseconds per lane (best of 7
rounds of 100 calls, 4096 lanes, jitted and vmapped):
- the θ-domain field of the constant-φ and the CT law, and the parts of the CT law: k(θ) by the
  library's ``chebyshev_linear_ext`` beside the form of commit 80f5392 (end values and slopes
  summed per point over an (n_points, n_coefficients) array), θ̇*(θ), φ_ref, the clip's switching
  function; the library's ``clenshaw`` at several ``CLENSHAW_UNROLL`` factors;
- the batched reduced CT map (4096 samples, θ engine, default config) beside the constant-φ map;
- the full model's field eq. (1) as the library writes it (``full_dynamics``, C q̇ by
  ``coriolis_vector``) beside the same field with C q̇ as ``coriolis_matrix(q, q̇) @ q̇`` (80f5392),
  and the batched full map under a PD torso hold (kp = 20, kd = 2; 2000 samples, θ engine);
- the compile time of the gradient of a 6-member batched CT map at each ``CLENSHAW_UNROLL``.
Ratios are within one run on one machine. Against an older commit (its library, this script):
``git worktree add /tmp/wt 80f5392 && cd /tmp && PYTHONPATH=/tmp/wt python /work/main/benchmarks/bench_fields.py``
(a library without ``CLENSHAW_UNROLL`` skips the unroll rows).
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
UNROLLS = (1, 4, 8, 16)


def per_lane_ns(fn, *args, lanes=N, calls=100, rounds=7):
    """Best of ``rounds`` mean call times of ``jax.jit(fn)`` over ``calls`` calls, per lane [ns]."""
    f = jax.jit(fn)
    jax.block_until_ready(f(*args))
    best = math.inf
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(calls):
            jax.block_until_ready(f(*args))
        best = min(best, (time.perf_counter() - t) / calls)
    return best / lanes * 1e9


def chebyshev_linear_ext_80f5392(c, x):
    """``ct.chebyshev_linear_ext`` as of commit 80f5392: end values and slopes summed per point."""
    k = jnp.arange(c.shape[0])
    sign = jnp.where(x > 0, 1.0, -1.0)
    sk = jnp.where(k % 2 == 0, 1.0, sign[..., None])
    end = jnp.sum(c * sk, axis=-1)
    slope = jnp.sum(c * sign[..., None] * sk * k * k, axis=-1)
    inside = jnp.abs(x) <= 1
    return jnp.where(inside, ctm.clenshaw(c, jnp.where(inside, x, 0.0)), end + slope * (x - sign))


def full_dynamics_80f5392(x, u, p):
    """Eq. (1) as ``full_dynamics`` wrote it at commit 80f5392: C q̇ as ``coriolis_matrix(q, q̇) @ q̇``."""
    q, qd = x[:2], x[2:]
    rhs = B * u - coriolis_matrix(q, qd, p) @ qd - gravity_vector(q, p)
    M = mass_matrix(q, p)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    qdd = jnp.stack([M[1, 1] * rhs[0] - M[0, 1] * rhs[1], M[0, 0] * rhs[1] - M[1, 0] * rhs[0]]) / det
    return jnp.concatenate([qd, qdd])


HAS_UNROLL = hasattr(ctm, "CLENSHAW_UNROLL")


def with_unroll(u, fn):
    """Run ``fn()`` with ``ct.CLENSHAW_UNROLL = u`` (read when a function is traced)."""
    old = ctm.CLENSHAW_UNROLL
    ctm.CLENSHAW_UNROLL = u
    try:
        return fn()
    finally:
        ctm.CLENSHAW_UNROLL = old


def ct_law(p, d, pol):
    th = jnp.linspace(-0.3, 0.3, N)
    thd = jnp.linspace(0.8, 1.5, N)
    z = jnp.stack([jnp.zeros(N), thd**2], 1)
    x = jnp.stack([th, -thd], 1)
    print(f"CT law, k(θ) with {d.k_cheb.shape[0]} Chebyshev coefficients: ns per lane, {N} lanes")
    for name, s in (("constant phi", reduced_system(math.radians(18.26))), ("CT", ReducedSystem(p, pol))):
        print(f"  theta_field, {name:24s} {per_lane_ns(jax.vmap(lambda a, b: theta_field(s, a, b, None)), th, z):8.1f}")
    s_ = th / d.alpha
    print(f"  k(θ), chebyshev_linear_ext           {per_lane_ns(jax.vmap(d.k_at), th):8.1f}")
    print(f"  k(θ), the form of 80f5392            "
          f"{per_lane_ns(jax.vmap(lambda v: chebyshev_linear_ext_80f5392(d.k_cheb, v)), s_):8.1f}")
    print(f"  θ̇*(θ)                               {per_lane_ns(jax.vmap(d.nominal_theta_dot), th):8.1f}")
    print(f"  φ_ref                                {per_lane_ns(jax.vmap(d.phi_ref), x):8.1f}")
    print(f"  switching                            {per_lane_ns(jax.vmap(lambda v: pol.switching(v, None)), x):8.1f}")
    for u in UNROLLS if HAS_UNROLL else ():
        ns = with_unroll(u, lambda: per_lane_ns(jax.vmap(lambda v: ctm.clenshaw(d.k_cheb, v)), s_))
        print(f"  clenshaw, CLENSHAW_UNROLL = {u:2d}       {ns:8.1f}" + ("   <- library" if u == ctm.CLENSHAW_UNROLL else ""))


def maps(p, pol):
    y = jnp.asarray(np.random.default_rng(0).uniform(-1.3, -0.9, N))
    print(f"batched reduced map, {N} samples, θ engine (default SolverConfig): µs per sample")
    for name, s in (("constant phi", reduced_system(math.radians(18.26))), ("CT", ReducedSystem(p, pol))):
        fn = jax.vmap(lambda v, s=s: poincare_map(s, v, SolverConfig())[0])
        print(f"  {name:12s} {per_lane_ns(fn, y, calls=3, rounds=3) / 1e3:8.1f}")


def full_model(p):
    x = jnp.stack([jnp.linspace(-0.3, 0.3, N), jnp.full(N, 0.3), jnp.linspace(-1.5, -0.8, N),
                   jnp.linspace(-0.1, 0.1, N)], 1)
    u = jnp.linspace(-1.0, 1.0, N)
    print(f"full model, eq. (1): ns per lane, {N} lanes")
    for name, fd in (("full_dynamics (this library)", full_dynamics), ("C q̇ as a 2×2 matvec (80f5392)", full_dynamics_80f5392)):
        print(f"  {name:34s} {per_lane_ns(jax.vmap(lambda a, b, fd=fd: fd(a, b, p)), x, u):8.1f}")
    phi0 = math.radians(18.26)
    s = full_system(PDTorsoHold(phi_ref=phi0, kp=20.0, kd=2.0))
    rng = np.random.default_rng(0)
    ys = jnp.asarray(np.stack([phi0 + rng.uniform(-0.05, 0.05, 2000), rng.uniform(-2.0, -0.9, 2000),
                               rng.uniform(-0.3, 0.3, 2000)], 1))
    fn = jax.vmap(lambda y: poincare_map(s, y, SolverConfig(engine="theta"))[0])
    print(f"batched full map, PD torso hold, 2000 samples, θ engine: "
          f"{per_lane_ns(fn, ys, lanes=2000, calls=3, rounds=3) / 1e3:.1f} µs per sample")


def grad_compile(p, pol):
    s = ReducedSystem(p, pol)
    ys = jnp.asarray(np.random.default_rng(1).uniform(-1.3, -0.9, 6))
    print("gradient of a 6-member batched CT map (θ engine): trace + compile [s]")
    for u in UNROLLS if HAS_UNROLL else (None,):
        def lower_compile():
            g = jax.jit(jax.grad(lambda v: jnp.sum(jax.vmap(lambda w: poincare_map(s, w, SolverConfig())[0])(v))))
            t = time.perf_counter()
            g.lower(ys).compile()
            return time.perf_counter() - t
        if u is None:
            print(f"  (this library's clenshaw)  {lower_compile():6.1f}")
        else:
            print(f"  CLENSHAW_UNROLL = {u:2d}  {with_unroll(u, lower_compile):6.1f}" + ("   <- library" if u == ctm.CLENSHAW_UNROLL else ""))


def main():
    p = WheelParams()
    d = ctm.design_ct(p)
    pol = ctm.CTTorso(d)
    ct_law(p, d, pol)
    maps(p, pol)
    full_model(p)
    grad_compile(p, pol)


if __name__ == "__main__":
    main()
