"""The full model's empirical 3-D ROA under PFL (``analysis.full_roa``): time and recovered fraction.

    python benchmarks/bench_full_roa.py [--samples N] [--controller ct|dt] [--round-steps M] [--no-reference]
        [--stage-loop 0|1] [--round-chunk C]

Runs the study (rows in rounds of ``ROUND_STEPS`` steps, each stopped at its first step that falls
or lands in the conv_tol ball) and then, on the same samples, every row for all ``n_steps`` steps
in one program (the cost before 2026-12-20), and classifies those full runs by both rules: the
study's (first hit) and the one before (‖y_N − y*‖ ≤ conv_tol at step N). Prints both times and
how many samples each rule classifies differently from the study. ``--round-steps`` sets
``full_roa.ROUND_STEPS`` for the run; ``--no-reference`` skips the all-steps runs; ``--stage-loop``
overrides ``FULL_CONFIG.stage_loop`` (the RK stages in a loop, 1, or unrolled, 0) for the runs (Newton's
cycle always loops: ``full_loop``); ``--round-chunk`` sets ``full_roa.ROUND_CHUNK``.
"""
import argparse
import dataclasses
import math
import time

import numpy as np

from rimless_jax.analysis import full_roa
from rimless_jax.analysis.batch import batch_apply
from rimless_jax.analysis.empirical import VALUES_BATCH_CONFIG
from rimless_jax.analysis.full_roa import FULL_CONFIG as DEFAULT_CONFIG, SLOW_START, _first_step_row, _Round, _run_row, full_loop, full_model_roa
from rimless_jax.compilation_cache import prefer_fast_cpu_compiles
from rimless_jax.model import WheelParams
from rimless_jax.status import Status

prefer_fast_cpu_compiles()
ap = argparse.ArgumentParser()
ap.add_argument("--samples", type=int, default=20_000)
ap.add_argument("--controller", choices=("ct", "dt"), default="ct")
ap.add_argument("--round-steps", type=int, default=full_roa.ROUND_STEPS)
ap.add_argument("--no-reference", action="store_true")
ap.add_argument("--stage-loop", type=int, choices=(0, 1), default=None)
ap.add_argument("--round-chunk", type=int, default=full_roa.ROUND_CHUNK)
args = ap.parse_args()
full_roa.ROUND_CHUNK = args.round_chunk
FULL_CONFIG = DEFAULT_CONFIG if args.stage_loop is None else dataclasses.replace(DEFAULT_CONFIG, stage_loop=bool(args.stage_loop))
full_roa.ROUND_STEPS = args.round_steps
p, phi0 = WheelParams(), math.radians(18.26)
t = time.perf_counter()
loop = full_loop(p, phi0, args.controller, config=FULL_CONFIG)
t_loop = time.perf_counter() - t
r = full_model_roa(p, phi0, args.controller, n_samples=args.samples, loop=loop, config=FULL_CONFIG, progress=False)
print(f"{args.controller} study, {args.samples} samples, rounds of {args.round_steps} steps in chunks of "
      f"{full_roa.ROUND_CHUNK}, stages "
      f"{'in a loop' if FULL_CONFIG.stage_loop else 'unrolled'}: cycle {t_loop:.1f} s, study {r.seconds:.1f} s, "
      f"recovered {r.recovered.mean():.4f}, y* = {np.round(r.fixed_point, 6)}, |multipliers| {np.round(r.multipliers, 4)}")
if args.no_reference:
    raise SystemExit(0)
# every row for all n_steps steps (slow starts: their time-engine first step, then n_steps)
t = time.perf_counter()
ys = np.array(r.samples)
slow = ys[:, 1] >= SLOW_START
ok1 = np.ones(len(ys), bool)
if slow.any():
    y1, st1 = batch_apply(_first_step_row, ys[slow], (loop.system, VALUES_BATCH_CONFIG), chunk_size=1 << 14)
    ok1[slow] = np.asarray(st1) == Status.WALKING
    ys[slow] = np.where(ok1[slow][:, None], np.asarray(y1), ys[slow])
ends, sts = batch_apply(_run_row, ys, (_Round(loop.system, r.n_steps, FULL_CONFIG),), chunk_size=1 << 14)
ends, sts = np.asarray(ends), np.asarray(sts)
t_full = time.perf_counter() - t
walk = (sts == Status.WALKING) & ok1[:, None]
err = np.max(np.abs(ends - np.asarray(r.fixed_point)), axis=2)
old = walk.all(1) & (err[:, -1] <= r.conv_tol)
hit = ~walk | (err <= r.conv_tol)
first = hit.argmax(1)
new = hit.any(1) & walk[np.arange(len(ys)), first]
print(f"every row {r.n_steps} steps: {t_full:.1f} s (study / this: {r.seconds / t_full:.2f})")
print(f"classified differently from the study: by its own rule on the full runs {int(np.sum(new != r.recovered))}, "
      f"by the rule before (at step N) {int(np.sum(old != r.recovered))} of {len(ys)}")
