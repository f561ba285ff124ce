"""ROA benchmarks (run by hand, not a test): ``python benchmarks/bench_roa.py [--samples N]``.

1. A 1e6-sample empirical map on 2 CPU devices (``--xla_force_host_platform_device_count=2``,
   set below before JAX starts): the DT closed loop of the reduced model on a 1000 × 1000
   (θ, θ̇) grid, each sample run for ``--steps`` hybrid steps by the closed-form engine (a DT
   step is a constant-φ step, so ``exact_poincare_map`` is the exact map). Wall time and peak
   resident memory (``resource.getrusage``; targets < 60 s, < 4 GB).
2. The CT SOS family over 50 sections (Taylor degree 8): total and SOS-only time (target < 10 s).
3. Throughput, same run: steps/s of the closed-form engine, of the integrated engine (diffrax,
   ``IntegratedEngine``, the DT loop from θ = 0) and of a Python loop of scipy ``solve_ivp``
   (DOP853, rtol = atol = 1e-9, the same event set) on the same closed loop.
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import rimless_jax  # noqa: E402, F401
from rimless_jax.analysis.empirical import ClosedFormEngine, IntegratedEngine, evaluate, steps_map  # noqa: E402
from rimless_jax.analysis.ct_certificate import ct_roa  # noqa: E402
from rimless_jax.control import DTTorso, design_ct, design_dt  # noqa: E402
from rimless_jax.model import WheelParams, xi_reduced  # noqa: E402
from rimless_jax.simulate.systems import ReducedSystem  # noqa: E402

PHI0 = math.radians(18.26)


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB on Linux


def scipy_dt_run(thd0: float, design, n_steps: int) -> int:
    """The DT closed loop from (0, θ̇0) with scipy: returns the number of walking steps."""
    from scipy.integrate import solve_ivp

    p = WheelParams()
    l1, l2, m2, g, mt = p.l1, p.l2, p.m2, p.g, p.m_total
    a0 = p.I1 + mt * l1**2
    alpha = math.pi / p.n_spokes
    phi0, K, ts = float(design.phi0), float(design.K), float(design.theta_dot_star)
    lo, hi = 1e-6, math.pi / 2 - 1e-6

    def rhs(t, x, phi):
        th, thd = x
        m = a0 - m2 * l1 * l2 * math.cos(th - phi)
        gt = -mt * g * l1 * math.sin(th) + m2 * g * l2 * math.sin(phi)
        return [thd, -(m2 * l1 * l2 * math.sin(th - phi) * thd * thd + gt) / m]

    def ev(f, direction):
        f.terminal, f.direction = True, direction
        return f

    heel = ev(lambda t, x, phi: x[0] + alpha, -1)
    stall = ev(lambda t, x, phi: x[1], 1)
    back = ev(lambda t, x, phi: x[0] - alpha, 1)
    section = ev(lambda t, x, phi: x[0], -1)
    x = [0.0, thd0]
    for k in range(n_steps):
        phi = min(max(phi0 + K * (x[1] - ts), lo), hi)
        s = solve_ivp(rhs, (0, 20), x, "DOP853", events=[heel, stall, back], args=(phi,), rtol=1e-9, atol=1e-9)
        if not len(s.t_events[0]):
            return k
        xi = float(xi_reduced(phi, p))
        s = solve_ivp(rhs, (0, 20), [alpha, xi * s.y_events[0][0][1]], "DOP853", events=[section, stall],
                      args=(phi,), rtol=1e-9, atol=1e-9)
        if not len(s.t_events[0]):
            return k
        x = [0.0, s.y_events[0][0][1]]
    return n_steps


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--chunk", type=int, default=1 << 17)
    ap.add_argument("--out", default=str(Path(__file__).parent / "out" / "bench_roa.json"))
    a = ap.parse_args()
    res: dict = {"devices": [str(d) for d in jax.devices()], "nproc": os.cpu_count(),
                 "load_start": os.getloadavg()}
    dt = design_dt(WheelParams(), PHI0, n_check=0)
    eng = ClosedFormEngine(dt.params, DTTorso(dt), dt.theta_dot_star, jnp.asarray(0.05), a.steps)

    # 1. 1e6-sample 2-D map (closed form)
    side = int(round(math.sqrt(a.samples)))
    alpha = float(dt.params.alpha)
    th, thd = np.linspace(-alpha, alpha, side), np.linspace(-5.0, 2.5, side)
    steps_map(eng, th[:4], thd[:4], chunk_size=a.chunk)  # compile
    rss0 = _rss_gb()
    t0 = time.perf_counter()
    steps, rec = steps_map(eng, th, thd, chunk_size=a.chunk, progress=True, desc="1e6 map ")
    t_map = time.perf_counter() - t0
    res["map"] = {"samples": side * side, "steps_per_sample": a.steps, "seconds": t_map,
                  "sample_steps_per_s": side * side * a.steps / t_map, "peak_rss_gb": _rss_gb(),
                  "rss_before_gb": rss0, "recovered_fraction": float(rec.mean()), "chunk": a.chunk,
                  "what": "DT closed loop, reduced model, closed-form (exact) steps on a (theta, theta_dot) grid"}

    # 2. CT SOS family, 50 sections
    ct = design_ct(WheelParams(), PHI0)
    secs = np.linspace(-alpha, alpha, 50) * (1 - 1e-9)
    t0 = time.perf_counter()
    fam = ct_roa(ct, secs, degree=8)
    t_ct = time.perf_counter() - t0
    res["ct_sos"] = {"sections": 50, "degree": 8, "seconds_total_incl_compile": t_ct,
                     "seconds_sdp": float(sum(lv.seconds for lv in fam.levels)),
                     "statuses": {s: fam.statuses.count(s) for s in set(fam.statuses)}}
    t0 = time.perf_counter()
    ct_roa(ct, secs + 1e-12, degree=8)
    res["ct_sos"]["seconds_warm"] = time.perf_counter() - t0

    # 3. throughput vs scipy (same closed loop: DT from theta = 0)
    rng = np.random.default_rng(0)
    y0 = float(dt.theta_dot_star) + rng.uniform(-1.5, 1.0, 2000)
    rows = np.stack([np.zeros_like(y0), y0], 1)
    ig = IntegratedEngine(ReducedSystem(dt.params, DTTorso(dt)), dt.theta_dot_star, jnp.asarray(0.05), dt.phi0, a.steps)
    evaluate(ig, rows[:4])
    t0 = time.perf_counter()
    out_ig = evaluate(ig, rows)
    t_ig = time.perf_counter() - t0
    out_cf = evaluate(eng, rows)
    n_sc = 40
    t0 = time.perf_counter()
    sc = [scipy_dt_run(float(v), dt, a.steps) for v in y0[:n_sc]]
    t_sc = time.perf_counter() - t0
    res["throughput"] = {
        "closed_form_sample_steps_per_s": res["map"]["sample_steps_per_s"],
        "integrated_sample_steps_per_s": len(rows) * a.steps / t_ig,
        "scipy_sample_steps_per_s": n_sc * a.steps / t_sc,
        "integrated_vs_scipy": (len(rows) / t_ig) / (n_sc / t_sc),
        "closed_form_vs_scipy": res["map"]["sample_steps_per_s"] / (n_sc * a.steps / t_sc),
        "scipy_samples": n_sc, "integrated_samples": len(rows),
        "steps_agree_scipy_vs_integrated": float(np.mean(np.array(sc) == out_ig.steps[:n_sc])),
        "steps_agree_closed_form_vs_integrated": float(np.mean(out_cf.steps == out_ig.steps)),
    }
    res["load_end"] = os.getloadavg()
    res["peak_rss_gb"] = _rss_gb()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
