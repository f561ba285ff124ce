"""θ-engine steps per phase for the full-model ROA runs (``analysis.full_roa.FULL_CONFIG``): accuracy
against 32 steps, and each value's classification against the first value's.

    python benchmarks/check_full_roa_steps.py [--samples N] [--steps 8,12] [--kinks 2,1,0] [--controller ct|dt] [--no-study]

Every (steps, kinks) pair of ``--steps`` × ``--kinks`` is one tested setting (``--kinks``: the CT clip's
zeros located per phase, ``SolverConfig.theta_kinks``; default the engine's 2; the 32-step reference
always locates 2).

1. One hybrid step from ``--samples`` starts drawn from the study's default box (fast starts only:
   θ̇0 < SLOW_START, the θ engine's share of the study), for each setting and for 32 steps:
   |Δy| (largest component of the section state) over the rows that walk in both: its 50/99/99.9 %
   quantiles, its maximum and the start where it is largest, and the rows whose status differs.
2. The study (``full_model_roa``, same samples and seed) with each setting, the cycle solved with the
   same setting: study seconds (cold: its compiles included; the first setting also pays the slow starts'
   time-engine compile) and the rows whose recovered flag or status differs from the first setting's
   (``--no-study``: skip it).
"""
import argparse
import dataclasses
import math

import numpy as np

from rimless_jax.analysis import full_roa as fr
from rimless_jax.analysis.batch import batch_apply
from rimless_jax.compilation_cache import prefer_fast_cpu_compiles
from rimless_jax.model import WheelParams
from rimless_jax.status import Status

prefer_fast_cpu_compiles()
ap = argparse.ArgumentParser()
ap.add_argument("--samples", type=int, default=20_000)
ap.add_argument("--steps", default="8,12")
ap.add_argument("--controller", choices=("ct", "dt"), default="ct")
ap.add_argument("--kinks", default=None, help="theta_kinks values, comma-separated (default: the engine's)")
ap.add_argument("--no-study", action="store_true")
args = ap.parse_args()
kinks = [None] if args.kinks is None else [int(k) for k in args.kinks.split(",")]
settings = [(n, k) for n in (int(s) for s in args.steps.split(",")) for k in kinks]
p, phi0 = WheelParams(), math.radians(18.26)
cfg = lambda n, k=None: dataclasses.replace(fr.FULL_CONFIG, theta_steps=n, theta_kinks=k)
name = lambda n, k: f"{n:2d} steps" + ("" if k is None else f", {k} kinks")

loop = fr.full_loop(p, phi0, args.controller, config=cfg(32))
box = fr.default_box(loop.y_star, p)
ys = np.random.default_rng(0).uniform(box[:, 0], box[:, 1], size=(args.samples, 3))
ys = ys[ys[:, 1] < fr.SLOW_START]
one = lambda n, k=None: batch_apply(fr._run_row, ys, (fr._Round(loop.system, 1, cfg(n, k)),), chunk_size=4096)
ref_y, ref_s = (np.asarray(v) for v in one(32))
for n, k in settings:
    y, s = (np.asarray(v) for v in one(n, k))
    both = (s[:, 0] == Status.WALKING) & (ref_s[:, 0] == Status.WALKING)
    e = np.max(np.abs(y - ref_y)[:, 0], axis=1)[both]
    q = np.quantile(e, [0.5, 0.99, 0.999])
    print(f"{name(n, k)} vs 32, one step from {len(ys)} fast starts ({both.sum()} walk in both): |dy| median "
          f"{q[0]:.1e}, 99% {q[1]:.1e}, 99.9% {q[2]:.1e}, max {e.max():.2e} at y0 = {np.round(ys[both][e.argmax()], 3)}; "
          f"status differs in {(s != ref_s).sum()}")
if args.no_study:
    raise SystemExit(0)

first = None
for n, k in settings:
    lp = fr.full_loop(p, phi0, args.controller, config=cfg(n, k))
    r = fr.full_model_roa(p, phi0, args.controller, n_samples=args.samples, loop=lp, config=cfg(n, k), progress=False)
    first = first or r
    print(f"{name(n, k)}: study {r.seconds:.1f} s, recovered {r.recovered.mean():.5f}, y* {np.asarray(lp.y_star)}, "
          f"rows differing from {name(*settings[0])}: recovered {(r.recovered != first.recovered).sum()}, "
          f"status {(r.status != first.status).sum()} of {args.samples}")
