"""The proven ellipsoid of the full PFL + DT loop (analysis.validated_full): size, cost, and a check.

    python benchmarks/check_full_certificate.py [--samples N] [--split K] [--fractions F,F,...]

Prints the certificate at the default settings (and, with --split K > 1, with the ellipsoid's box
hull cut into K³ boxes for the Jacobian enclosure), and the plain interval enclosure's level for
comparison (no Taylor forms at checkpoints), the empirical 3-D region's volume from N samples (analysis.full_roa,
the paper's φ0, the default box), the certified volume's fraction of it, and the samples that fall
inside the ellipsoid (all must recover). With --fractions, first the proven volume for the Lyapunov
shape's r at each fraction F of the way from DP(y*)'s spectral radius to 1 (the default is
validated_full.SHAPE_FRACTION; benchmarks/README.md, "The full-model certificate's Lyapunov shape").
"""
import argparse
import time

import numpy as np

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.analysis.full_roa import full_loop, full_model_roa
from rimless_jax.analysis.validated_full import certify_full
from rimless_jax.model import WheelParams, paper


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--split", type=int, default=1, help="also certify with the box hull cut into K^3 boxes")
    ap.add_argument("--fractions", default="", help="comma-separated shape fractions to scan first")
    a = ap.parse_args()
    p = WheelParams()
    t = time.perf_counter()
    loop = full_loop(p, paper.PHI0, "dt")
    print(f"cycle y* = {np.asarray(loop.y_star).round(6).tolist()}, |multipliers| "
          f"{np.asarray(loop.multipliers).round(4).tolist()} ({time.perf_counter() - t:.1f} s)")
    sr = float(np.max(np.abs(np.asarray(loop.multipliers))))
    for f in [float(v) for v in a.fractions.split(",") if v]:
        c = certify_full(loop, shape_rate=sr + f * (1.0 - sr))
        print(f"shape fraction {f}: volume {c.volume if c.rho is not None else 0.0:.3e}, rho = {c.rho}, "
              f"half-widths {None if c.rho is None else np.round(c.half_widths, 5).tolist()}, {c.seconds:.1f} s")
    for split in sorted({1, a.split}):
        c = certify_full(loop, split=split)
        if c.rho is None:
            print(f"split {split}: no level proved ({c.failure})")
            continue
        print(f"split {split}: rho = {c.rho:.4e}, q = {c.contraction:.4f}, half-widths (phi, theta_dot, phi_dot) = "
              f"{np.round(c.half_widths, 5).tolist()}, volume {c.volume:.3e}, {c.seconds:.1f} s, "
              f"{len(c.tried)} levels; next level: {c.failure}")
    import rimless_jax.analysis.validated_full as vf

    plain = vf.arb_full_map
    vf.arb_full_map = lambda box, w, n=vf.STEPS_PER_PHASE: plain(box, w, n, mean_value=False)
    c0 = certify_full(loop)
    vf.arb_full_map = plain
    print(f"plain interval enclosure (no Taylor forms): rho = {c0.rho:.4e}, half-widths "
          f"{np.round(c0.half_widths, 5).tolist()}, volume {c0.volume:.3e}, {c0.seconds:.1f} s")
    c1 = certify_full(loop)
    if c1.rho is None:
        return
    t = time.perf_counter()
    r = full_model_roa(p, paper.PHI0, "dt", n_samples=a.samples, loop=loop, progress=False)
    inside = c1.contains(r.samples)
    print(f"empirical volume {r.empirical_volume:.4f} +- {r.volume_standard_error:.4f} rad (rad/s)^2 "
          f"({a.samples} samples, {time.perf_counter() - t:.1f} s); certified (split 1) / empirical = "
          f"{c1.volume / r.empirical_volume:.2e}; samples inside the ellipsoid {int(inside.sum())}, "
          f"all recovered: {bool(np.all(r.recovered[inside]))}")
    rng = np.random.default_rng(0)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    L = np.linalg.cholesky(np.asarray(c1.shape)).T
    ys = np.asarray(c1.y_star) + (np.linalg.solve(L, d.T).T * np.sqrt(c1.rho)) * rng.uniform(size=(2000, 1)) ** (1 / 3)
    dense = full_model_roa(p, paper.PHI0, "dt", n_samples=2000, loop=loop, progress=False,
                           box=np.stack([ys.min(0), ys.max(0)], 1))
    ok = c1.contains(dense.samples)
    print(f"dense check: {int(ok.sum())} uniform samples of the ellipsoid's box hull inside it, all recovered: "
          f"{bool(np.all(dense.recovered[ok]))}")


if __name__ == "__main__":
    main()
