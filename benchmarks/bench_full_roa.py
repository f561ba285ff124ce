"""The full model's empirical 3-D ROA under PFL (``analysis.full_roa``): time and recovered fraction.

    python benchmarks/bench_full_roa.py [--samples N] [--controller ct|dt]

For the CT reference, whose clip puts kinks (a jump of the reference's rate) inside the swing,
it runs the study twice on the same samples: with the θ engine's kinks located (the default) and
without (``theta_kinks=0``, the engine before 2026-12-20), and prints wall time, the recovered
fraction and how many samples the two classify differently. For DT (no kinks) one run.
"""
import argparse
import dataclasses
import math
import time

import numpy as np

from rimless_jax.analysis.full_roa import FULL_CONFIG, full_loop, full_model_roa
from rimless_jax.model import WheelParams

ap = argparse.ArgumentParser()
ap.add_argument("--samples", type=int, default=20_000)
ap.add_argument("--controller", choices=("ct", "dt"), default="ct")
args = ap.parse_args()
p, phi0 = WheelParams(), math.radians(18.26)
configs = [("kinks located", FULL_CONFIG)]
if args.controller == "ct":
    configs.append(("kinks not located", dataclasses.replace(FULL_CONFIG, theta_kinks=0)))
results = []
for label, cfg in configs:
    t = time.perf_counter()
    loop = full_loop(p, phi0, args.controller, config=cfg)
    r = full_model_roa(p, phi0, args.controller, n_samples=args.samples, config=cfg, loop=loop, progress=False)
    results.append(r)
    print(f"{args.controller} {label:<18} {args.samples} samples: {time.perf_counter() - t:6.1f} s "
          f"(study {r.seconds:.1f} s), recovered {r.recovered.mean():.4f}, y* = {np.round(r.fixed_point, 6)}")
if len(results) == 2:
    print(f"samples classified differently: {int(np.sum(results[0].recovered != results[1].recovered))}")
