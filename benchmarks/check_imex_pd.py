"""An IMEX (KenCarp5) θ step for the full model under a stiff PD torso hold, against Dopri8 and the time engine.

    python benchmarks/check_imex_pd.py            # ~7 min on 2 cores (the one-phase part runs op by op)

Not part of the library: the step below replaces ``simulate.theta._rk_step`` by monkeypatching.
Per step the θ-domain field is split as f = [f − L(z − zₙ)] + L(z − zₙ), L = ∂f/∂z at the node
(``jacfwd``), and diffrax's ``KenCarp5`` tableaus (explicit / L-stable ESDIRK, shared diagonal γ)
integrate the two parts; the implicit stages are linear: (I − hγL) Dᵢ = rᵢ, one 4×4 inverse per
step. Prints, for 64 section states of tests/test_theta_engine.py's PD test: the largest error of
the map (φ, θ̇, φ̇) and of the step time against the time engine (rtol = atol = 1e-12) and µs per
sample of a 2048-sample batch; then, for one pre-impact phase, the error against a 2000-step Dopri8
reference for uniform and geometrically graded grids (benchmarks/README.md, "Stage trigonometry by
rotation, and an IMEX θ step for the stiff PD torso").
"""

import math
import time

import diffrax
import numpy as np

import rimless_jax  # noqa: F401  (float64)
import jax
import jax.numpy as jnp

import rimless_jax.simulate.theta as th
from rimless_jax.model import WheelParams
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import PDTorsoHold, SolverConfig, full_system

_E, _I = diffrax.KenCarp5.tableau.tableaus
C = np.concatenate([[0.0], np.asarray(_E.c)])
AE, AI = np.zeros((8, 8)), np.zeros((8, 8))
for r, row in enumerate(_E.a_lower):
    AE[r + 1, : len(row)] = np.asarray(row)
for r, row in enumerate(_I.a_lower):
    AI[r + 1, : len(row)] = np.asarray(row)
G = float(np.asarray(_I.a_diagonal)[1])
B = np.asarray(_E.b_sol)
assert np.allclose(B, np.asarray(_I.b_sol))
RK_STEP = th._rk_step


def imex_step(system, theta, z, k1, h, ctx, loop=False):
    """One KenCarp5 step of the split field from (θ, z), dz/dθ = k1 there."""
    f = lambda zz: th.theta_field(system, theta, zz, ctx)
    L = jax.jacfwd(f)(z)
    inv = jnp.linalg.inv(jnp.eye(z.shape[0], dtype=z.dtype) - (h * G) * L)
    k_ex, k_im = [k1], [jnp.zeros_like(k1)]
    for i in range(1, 8):
        d = inv @ (h * sum(AE[i, j] * k_ex[j] + AI[i, j] * k_im[j] for j in range(i)))
        k_im.append(L @ d)
        k_ex.append(th.theta_field(system, theta + C[i] * h, z + d, ctx) - k_im[-1])
    return z + h * sum(B[j] * (k_ex[j] + k_im[j]) for j in range(8))


def per_sample_us(f, ys):
    f(ys)[0].block_until_ready()
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        f(ys)[0].block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return best / ys.shape[0] * 1e6


def main():
    phi = math.radians(18.26)
    p = WheelParams()
    system = full_system(PDTorsoHold(phi_ref=phi), p)
    rng = np.random.default_rng(2)
    ys = jnp.asarray(np.stack([phi + rng.uniform(-0.05, 0.05, 64), rng.uniform(-2.5, -0.9, 64),
                               rng.uniform(-0.5, 0.5, 64)], 1))
    big = jnp.tile(ys, (32, 1))
    ref_f = jax.jit(jax.vmap(lambda v: poincare_map(system, v, SolverConfig(engine="time"))))
    ref, rs = ref_f(ys)
    ok = np.asarray(rs.status) == 0
    for kind, n in (("imex", 6), ("imex", 8), ("imex", 12), ("dopri8", 48)):
        th._rk_step = imex_step if kind == "imex" else RK_STEP
        cfg = SolverConfig(engine="theta", theta_steps=n, stage_loop=False)
        f = jax.jit(jax.vmap(lambda v, c=cfg: poincare_map(system, v, c)))
        y1, st = f(ys)
        far = ok & ~np.asarray(st.near_stall)
        err = np.abs(np.asarray(y1 - ref))[far].max(0)
        t_err = np.abs(np.asarray(st.t_end - rs.t_end))[far].max()
        print(f"{kind} {n:2d} steps/phase: map error (phi, thd, phid) {np.array2string(err, precision=1)}, "
              f"time {t_err:.1e}, {far.sum()} states; {per_sample_us(f, big):.1f} us/sample")
    th._rk_step = RK_STEP
    print(f"time engine (rtol = atol = 1e-12): {per_sample_us(ref_f, big):.1f} us/sample")

    a = p.alpha
    z0 = th.to_theta_state(system, jnp.asarray([0.0, phi + 0.03, -1.5, 0.4]))
    field = lambda t, z: th.theta_field(system, t, z, None)
    print("eigenvalues of the theta-domain Jacobian at the start [1/rad]:",
          np.array2string(np.linalg.eigvals(np.asarray(jax.jacfwd(lambda z: field(0.0, z))(z0))).real, precision=2))

    def run(step, grid):
        z = z0
        for t0, t1 in zip(grid[:-1], grid[1:]):
            z = step(system, t0, z, field(t0, z), t1 - t0, None)
        return z

    uniform = lambda n: np.linspace(0.0, -a, n + 1)

    def graded(n, r):
        w = r ** np.arange(n)
        return np.concatenate([[0.0], -a * np.cumsum(w / w.sum())])

    z_ref = run(RK_STEP, uniform(2000))
    for n in (24, 200):
        errs = {"dopri8": run(RK_STEP, uniform(n)), "imex": run(imex_step, uniform(n)),
                "imex graded 1.01": run(imex_step, graded(n, 1.01))}
        print(f"one pre-impact phase, {n} steps: " + ", ".join(
            f"{k} {float(jnp.max(jnp.abs(v - z_ref))):.1e}" for k, v in errs.items()))


if __name__ == "__main__":
    main()
