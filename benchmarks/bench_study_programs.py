"""Compiles a study pays for, by hand (not a test): ``python benchmarks/bench_study_programs.py [gait|roa|near_stall|ct_chain]``.

* ``near_stall``: ``find_gait`` at torso angles near the walking boundary φ_min (the paper's
  eq. 13 optimum φ* = 0.2876 rad is one: its step's min E is below 0.15 max E), each in the same
  process after ``find_gait(18.26°)`` compiled Newton, and the cycle's errors against the closed
  form (θ̇*, period, multiplier). A near-stall cycle was re-solved by Newton on the time engine
  (a reverse-mode Jacobian through the event solver: ~10 s to trace and compile); a ``rate_free``
  policy's cycle now takes one time-engine step at the θ engine's fixed point.
* ``gait`` / ``roa``: one ``reproduce`` stage (``experiments.<stage>.run(quick=True)``) in a fresh
  process, with every ``batch_apply`` call's wall time, engine and row count, and the stage's
  wall time (``empirical_roa`` runs its grid and its bisection on one compiled program).
* ``ct_chain [halves|whole] [levels]``: the metastability stage's CT Markov chain (σ = 2.5°,
  ``markov_mfpt`` on the integrated θ-engine terrain step, ``levels`` meshes, default 3), with each
  step's first half integrated once per (θ̇_i, γ_j) (``halves``, the library's path) or the whole
  step per transition (``whole``: the engine wrapped without its halves, the path before); run
  the two in turn, in fresh processes. Prints the time, calls and rows of each batched row
  function (``_map_row``: whole steps; ``_pre_row``/``_post_row``: the halves).

A/B against an older commit (2-core CPU: alternate the two, compare within one hour)::

    git worktree add /tmp/wt_old 5a0cc56 && cd /tmp && \\
      PYTHONPATH=/tmp/wt_old python /work/main/benchmarks/bench_study_programs.py near_stall; \\
      PYTHONPATH=/work/main python /work/main/benchmarks/bench_study_programs.py near_stall
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings

from rimless_jax.compilation_cache import prefer_fast_cpu_compiles

prefer_fast_cpu_compiles()  # as the CLI does


def near_stall() -> None:
    from rimless_jax.model import WheelParams, paper
    from rimless_jax.poincare import exact_limit_cycle, exact_poincare_map, find_gait
    from rimless_jax.poincare.exact import walking_boundary

    p = WheelParams()
    t = time.perf_counter()
    find_gait(paper.PHI0, p)
    print(f"find_gait(18.26 deg), cold: {time.perf_counter() - t:.2f} s")
    phi_min = float(walking_boundary(p)[0])
    for label, phi in (("phi* (eq. 13)", 0.2875624399907777), ("phi_min + 1e-3", phi_min + 1e-3),
                       ("phi_min + 1e-4", phi_min + 1e-4), ("phi_min + 1e-6", phi_min + 1e-6)):
        t = time.perf_counter()
        c = find_gait(phi, p)
        dt = time.perf_counter() - t
        ex = exact_limit_cycle(phi, p)
        period = float(exact_poincare_map(ex.theta_dot, phi, p).period)
        print(f"{label:15s} {dt:6.2f} s  |d theta_dot*| {abs(float(c.theta_dot) - float(ex.theta_dot)):.1e}  "
              f"period rel {abs(float(c.period) - period) / period:.1e}  "
              f"|d multiplier| {abs(complex(c.multipliers[0]) - float(ex.multiplier)):.1e}  "
              f"residual {float(c.residual):.1e}")


def stage(name: str) -> None:
    import importlib

    import rimless_jax.analysis.batch as batch
    import rimless_jax.analysis.empirical as empirical

    real = batch.batch_apply

    def timed(fn, xs, args=(), **kw):
        t = time.perf_counter()
        out = real(fn, xs, args, **kw)
        eng = args[0] if args else None
        what = type(eng).__name__
        if hasattr(eng, "system"):
            what += f"[{type(eng.system.policy).__name__}, {eng.config.engine} engine]"
        elif hasattr(eng, "policy"):
            what += f"[{type(eng.policy).__name__}]"
        print(f"  {time.perf_counter() - t:6.2f} s  {what}  rows {len(xs)}  "
              f"chunk {kw.get('chunk_size', 'default')}", flush=True)
        return out

    empirical.batch_apply = timed
    mod = importlib.import_module({"gait": "rimless_jax.experiments.gait",
                                   "roa": "rimless_jax.experiments.roa"}[name])
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mod.run(tempfile.mkdtemp(), quick=True)
    print(f"stage {name} (quick): {time.perf_counter() - t:.1f} s")


def ct_chain(path: str = "halves", levels: int = 3) -> None:
    import math

    import equinox as eqx

    from rimless_jax.analysis import metastability as M
    from rimless_jax.model import WheelParams, paper

    class Whole(eqx.Module):
        engine: M.IntegratedTerrain
        theta_dot_index = 1

        def __call__(self, x, slope, next_slope):
            return self.engine(x, slope, next_slope)

    if path not in ("halves", "whole"):
        raise SystemExit(f"ct_chain: path must be halves or whole, not {path!r}")
    real, spent = M.batch_apply, {}

    def timed(fn, xs, args=(), **kw):  # wall time and calls per row function (compiles included)
        t = time.perf_counter()
        out = real(fn, xs, args, **kw)
        sec, calls, rows = spent.get(fn.__name__, (0.0, 0, 0))
        spent[fn.__name__] = (sec + time.perf_counter() - t, calls + 1, rows + len(xs))
        return out

    M.batch_apply = timed
    p = WheelParams()
    engine, x0 = M.build_engine(p, "ct", paper.PHI0)
    engine = engine if path == "halves" else Whole(engine)
    t = time.perf_counter()
    m = M.markov_mfpt(engine, math.radians(2.5), float(p.slope), float(x0[1]), float(p.alpha), max_levels=levels,
                      progress=False)
    print(f"CT chain, {path}, {levels} levels: {time.perf_counter() - t:.1f} s  MFPT {m.mfpt_steps:.6f}  "
          f"lambda2 {m.lambda2:.9f}  finest mesh {m.n_theta_dot} x {m.n_slopes}")
    for name, (sec, calls, rows) in spent.items():
        print(f"  {name}: {sec:.1f} s in {calls} calls, {rows} rows")


if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else "near_stall"
    if which == "ct_chain":
        ct_chain(*(sys.argv[2:3] or ["halves"]), *[int(a) for a in sys.argv[3:4]])
    else:
        near_stall() if which == "near_stall" else stage(which)
