"""Benchmark: the 101-point SOS Pareto front (thesis §3.5 reports ~2 min with Mosek).

Times, in one run on this machine:
  reuse    one compiled (3.9) program + one certifier, γ and the design as cvxpy Parameters
  rebuild  both programs rebuilt (polynomials, certificates, cvxpy compilation) at every point
  full     `Designer.pareto` (reuse + sampled verification of every certificate)

Usage: python benchmarks/bench_manipulator.py [--points 101] [--rebuild-points 101]
Writes benchmarks/out/bench_manipulator.json.  Not run by the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

import rimless_jax  # noqa: F401  (float64)
from rimless_jax.manipulator import Designer, DesignCertifier, DesignProgram, gamma_schedule


def _front(program_factory, certifier_factory, gammas, rebuild: bool) -> tuple[float, np.ndarray]:
    t0 = time.perf_counter()
    prog, cert = (None, None) if rebuild else (program_factory(), certifier_factory())
    pts = []
    for g in gammas:
        if rebuild:
            prog, cert = program_factory(), certifier_factory()
        sol = prog.solve(g)
        c = cert.certify(sol.l1, sol.l2)
        pts.append([c.gii, c.gdi])
    return time.perf_counter() - t0, np.array(pts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=101)
    ap.add_argument("--rebuild-points", type=int, default=None, help="default: same as --points")
    ap.add_argument("--out", default="benchmarks/out")
    args = ap.parse_args()
    gammas = gamma_schedule(args.points)
    n_rb = args.rebuild_points or args.points
    gam_rb = gamma_schedule(n_rb)

    DesignProgram().solve(0.0)  # warm imports / first-call overheads out of the timings
    t_reuse, pts = _front(DesignProgram, DesignCertifier, gammas, rebuild=False)
    t_rebuild, pts_rb = _front(DesignProgram, DesignCertifier, gam_rb, rebuild=True)
    t0 = time.perf_counter()
    front = Designer().pareto(args.points)
    t_full = time.perf_counter() - t0
    same = bool(n_rb == args.points and np.allclose(pts, pts_rb, atol=1e-6))

    rows = [
        ("reuse (Parameters)", args.points, t_reuse),
        ("rebuild each point", n_rb, t_rebuild),
        ("full (reuse + sampling)", args.points, t_full),
    ]
    print(f"{'variant':26s} {'points':>6s} {'seconds':>9s} {'ms/point':>9s}")
    for name, n, sec in rows:
        print(f"{name:26s} {n:6d} {sec:9.2f} {1e3 * sec / n:9.1f}")
    speedup = (t_rebuild / n_rb) / (t_reuse / args.points)
    print(f"speed-up of reuse over rebuild (per point): {speedup:.1f}x; same front: {same}")
    print(f"all certificates tight and valid: {all(d.tight and d.valid for d in front.designs)}")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = {
        "points": args.points,
        "rebuild_points": n_rb,
        "seconds": {"reuse": t_reuse, "rebuild": t_rebuild, "full": t_full},
        "speedup_per_point": speedup,
        "same_front": same,
        "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(),
    }
    (out / "bench_manipulator.json").write_text(json.dumps(data, indent=2))
    print(f"wrote {out / 'bench_manipulator.json'}")


if __name__ == "__main__":
    main()
