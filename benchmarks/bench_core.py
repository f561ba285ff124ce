"""Core performance benchmark of rimless_jax (run on demand; not part of the tests).

    python benchmarks/bench_core.py            # default sizes (~3-5 min on 2 cores)
    python benchmarks/bench_core.py --quick    # smaller sizes (< 1 min)

Measures, on the CPU JAX device:

1. the batched reduced-model Poincaré map (``jax.jit(jax.vmap(poincare_map))``) on N initial
   speeds θ̇0 ~ U(-3, -0.8) at φ = 18.26°, against a Python loop of ``scipy.integrate.solve_ivp``
   (DOP853, rtol = atol = 1e-10, terminal direction-aware events) written from the same model
   equations; the scipy loop is timed on a subset and extrapolated to N. Both are checked
   against the closed-form map ``exact_poincare_map``. Rows at other tolerances (JAX at
   1e-10 and 1e-13, scipy at 1e-12; default mode only) are given as well, so the ratio is not
   quoted at one accuracy only, and the same map batched in chunks with
   ``jax.lax.map(..., batch_size=2000)`` (vmap per chunk; much faster at N = 1e5 on CPU);
2. the latency of one jitted (non-batched) call of the map, and of the closed-form map;
3. the cold compile time (first call in a fresh ``python`` process, no persistent cache) of the
   reduced map, the full-model map, ``eqx.filter_jit(solve_limit_cycle)`` and
   ``find_limit_cycle``;
4. the full-model map y = (φ, θ̇, φ̇) under ``PDTorsoHold`` batched, against a scipy loop of
   eq. (1) with the impact of eq. (3), and the agreement between the two (plus a scipy
   1e-12 reference on a smaller subset).

Prints a table and writes JSON to ``benchmarks/out/bench_core.json`` (``--quick``:
``benchmarks/out/bench_core_quick.json``; ``--out`` to change).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import os
import platform
import subprocess
import sys
import textwrap
import time

import numpy as np

import rimless_jax  # noqa: F401  (switches JAX to float64 before any array is made)
import equinox as eqx
import jax
import jax.numpy as jnp
import scipy
from scipy.integrate import solve_ivp

from rimless_jax.model import WheelParams
from rimless_jax.poincare import exact_poincare_map, poincare_map
from rimless_jax.simulate import PDTorsoHold, SolverConfig, full_system, reduced_system

PHI_DEG = 18.26
PHI = math.radians(PHI_DEG)
KP, KD = 200.0, 20.0  # PDTorsoHold defaults
SCIPY_RTOL = SCIPY_ATOL = 1e-10
T_MAX = 20.0  # same as SolverConfig.t_max
CHUNK = 2000  # chunk size of the lax.map-batched variant
THETA = SolverConfig(engine="theta")  # the θ-parameterised engine (simulate.theta)

SIZES = {
    "default": dict(n_reduced=100_000, n_scipy=1000, n_scipy_tight=300, n_latency=3000,
                    n_full=20_000, n_full_scipy=200, n_full_scipy_tight=50, repeats=3,
                    cold=("reduced poincare_map (jax.jit)", "full poincare_map PDTorsoHold (jax.jit)",
                          "Newton: eqx.filter_jit(solve_limit_cycle)", "Newton: find_gait(phi)")),
    "quick": dict(n_reduced=10_000, n_scipy=40, n_scipy_tight=0, n_latency=500,
                  n_full=2_000, n_full_scipy=30, n_full_scipy_tight=0, repeats=2,
                  cold=("reduced poincare_map (jax.jit)", "Newton: eqx.filter_jit(solve_limit_cycle)",
                        "Newton: find_gait(phi)")),
}


# --------------------------------------------------------------------------------------------
# machine info
# --------------------------------------------------------------------------------------------


def machine_info() -> dict:
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        nproc = int(subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip())
    except Exception:
        nproc = len(os.sched_getaffinity(0))
    import diffrax
    import jaxlib

    return dict(
        nproc=nproc,
        os_cpu_count=os.cpu_count(),
        cpu_model=cpu,
        platform=platform.platform(),
        python=platform.python_version(),
        jax=jax.__version__,
        jaxlib=jaxlib.__version__,
        diffrax=diffrax.__version__,
        equinox=eqx.__version__,
        scipy=scipy.__version__,
        numpy=np.__version__,
        devices=[str(d) for d in jax.devices()],
        loadavg_at_start=list(os.getloadavg()),
        x64=bool(jax.config.jax_enable_x64),
        cpu_async_dispatch=bool(jax.config.read("jax_cpu_enable_async_dispatch")),
    )


# --------------------------------------------------------------------------------------------
# scipy reference: the same model equations in plain Python (math scalars: the fastest
# straightforward way to feed solve_ivp, so the baseline is not handicapped)
# --------------------------------------------------------------------------------------------


class NumpyModel:
    """Eq. (1)-(4) of the paper, as in rimless_jax/model/{dynamics,impact}.py."""

    def __init__(self, p: WheelParams):
        self.l1, self.l2 = float(p.l1), float(p.l2)
        self.m1, self.m2 = float(p.m1), float(p.m2)
        self.I1, self.I2 = float(p.I1), float(p.I2)
        self.g, self.gam = float(p.g), float(p.slope)
        self.alpha = math.pi / p.n_spokes
        self.mt = self.m1 + self.m2
        self.b = self.m2 * self.l1 * self.l2  # m2 l1 l2

    # ---- reduced model, eq. (2) and (4) ----
    def reduced_rhs(self, phi):
        a = self.I1 + self.mt * self.l1**2
        b, A = self.b, self.mt * self.g * self.l1
        c2 = self.m2 * self.g * self.l2 * math.sin(phi - self.gam)
        gam = self.gam
        sin, cos = math.sin, math.cos

        def f(t, x):
            th, thd = x
            m = a - b * cos(th - phi)                          # m̃
            gt = -A * sin(th - gam) + c2                       # g̃
            return [thd, -(b * sin(th - phi) * thd * thd + gt) / m]

        return f

    def xi_reduced(self, phi):
        a = self.alpha
        num = self.I1 + self.mt * self.l1**2 * math.cos(2 * a) - self.b * math.cos(a + phi)
        den = self.I1 + self.mt * self.l1**2 - self.b * math.cos(a - phi)
        return num / den

    # ---- full model, eq. (1) and (3) ----
    def full_rhs(self, phi_ref, kp, kd):
        M11 = self.I1 + self.mt * self.l1**2
        M22 = self.I2 + self.m2 * self.l2**2
        b, gam = self.b, self.gam
        G1c, G2c = self.g * self.mt * self.l1, self.g * self.m2 * self.l2
        sin, cos = math.sin, math.cos

        def f(t, x):
            th, ph, thd, phd = x
            u = -kp * (ph - phi_ref) - kd * phd
            M12 = -b * cos(th - ph)
            s = b * sin(th - ph)
            # rhs = B u - C q̇ - G,  C = s [[0, -φ̇], [θ̇, 0]],  B = (-1, 1)
            r1 = -u + s * phd * phd + G1c * sin(th - gam)
            r2 = u - s * thd * thd - G2c * sin(ph - gam)
            det = M11 * M22 - M12 * M12
            return [thd, phd, (M22 * r1 - M12 * r2) / det, (M11 * r2 - M12 * r1) / det]

        return f

    def xi_full(self, phi):
        a, p = self.alpha, self
        den = (p.I1 * p.I2 + p.I1 * p.m2 * p.l2**2 + p.I2 * p.mt * p.l1**2
               + p.m2 * p.l1**2 * p.l2**2 * (p.m1 + p.m2 * math.sin(a - phi) ** 2))
        n1 = (p.I1 * p.I2 + p.I1 * p.m2 * p.l2**2
              + (p.I2 * p.mt * p.l1**2 + p.m2 * p.l1**2 * p.l2**2 * (p.m1 + p.m2 / 2)) * math.cos(2 * a)
              - 0.5 * p.m2**2 * p.l1**2 * p.l2**2 * math.cos(2 * phi))
        n2 = p.m2 * p.l1 * p.l2 * (p.I1 * (math.cos(a - phi) - math.cos(a + phi))
                                   + p.mt * p.l1**2 * (math.cos(2 * a) * math.cos(a - phi) - math.cos(a + phi)))
        return n1 / den, n2 / den


def _event(fn, direction):
    fn.terminal = True
    fn.direction = direction
    return fn


def _phase(rhs, x0, events, rtol, atol):
    """One swing phase: returns (index of the event that ended it or -1, state there)."""
    sol = solve_ivp(rhs, (0.0, T_MAX), x0, method="DOP853", rtol=rtol, atol=atol, events=events)
    if sol.status == 1:
        for k, te in enumerate(sol.t_events):
            if te.size:
                return k, sol.y_events[k][0]
    return -1, sol.y[:, -1]


def scipy_reduced_map(model: NumpyModel, phi, thd0, rtol, atol):
    """θ̇0 ↦ θ̇1 at θ = 0; returns (θ̇1, walking?)."""
    f = model.reduced_rhs(phi)
    a = model.alpha
    heel = _event(lambda t, x: x[0] + a, -1)   # θ = −α downwards
    stall = _event(lambda t, x: x[1], +1)      # θ̇ = 0 upwards
    back = _event(lambda t, x: x[0] - a, +1)   # θ = +α upwards (rear spoke)
    k, xm = _phase(f, [0.0, thd0], [heel, stall, back], rtol, atol)
    if k != 0:
        return float("nan"), False
    xp = [-xm[0], model.xi_reduced(phi) * xm[1]]
    section = _event(lambda t, x: x[0], -1)    # θ = 0 downwards
    k, x1 = _phase(f, xp, [section, stall], rtol, atol)
    return float(x1[1]), k == 0


def scipy_full_map(model: NumpyModel, y0, phi_ref, kp, kd, rtol, atol):
    """(φ, θ̇, φ̇) at θ = 0 ↦ next crossing; returns (y1, walking?)."""
    f = model.full_rhs(phi_ref, kp, kd)
    a = model.alpha
    heel = _event(lambda t, x: x[0] + a, -1)
    stall = _event(lambda t, x: x[2], +1)
    back = _event(lambda t, x: x[0] - a, +1)
    k, xm = _phase(f, [0.0, *y0], [heel, stall, back], rtol, atol)
    if k != 0:
        return np.full(3, np.nan), False
    x1_, x2_ = model.xi_full(xm[1])
    xp = [-xm[0], xm[1], x1_ * xm[2], xm[3] + x2_ * xm[2]]
    section = _event(lambda t, x: x[0], -1)
    k, x1 = _phase(f, xp, [section, stall], rtol, atol)
    return np.asarray(x1[1:]), k == 0


@contextlib.contextmanager
def no_gc():
    """A timed region without Python's cyclic garbage collector (collected just before).

    With the traced programs of several engines alive, one full collection takes ~0.16 s: landing
    inside the 40-sample scipy loop of ``--quick`` it made that loop 3.8× slower (5.5–6.4 against
    1.4–1.6 ms/sample, 2026-12-22, the same code; whether a collection lands there depends on
    how many objects the JAX variants before it left), and so the JAX/scipy ratio 4× larger."""
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def time_scipy_loop(fn, inputs):
    outs, oks = [], []
    with no_gc():
        t0, c0 = time.perf_counter(), time.process_time()
        for v in inputs:
            o, ok = fn(v)
            outs.append(o)
            oks.append(ok)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return np.asarray(outs), np.asarray(oks), wall, cpu


# --------------------------------------------------------------------------------------------
# timing helpers
# --------------------------------------------------------------------------------------------


def time_batched(fn, arg, repeats):
    """Compile+first run, then `repeats` timed runs; returns (first_s, [wall_s], [cpu_s], out)."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(arg))
    first = time.perf_counter() - t0
    walls, cpus = [], []
    with no_gc():
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            out = jax.block_until_ready(fn(arg))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    return first, walls, cpus, out


def latency(fn, arg, n):
    jax.block_until_ready(fn(arg))
    jax.block_until_ready(fn(arg))
    ts = np.empty(n)
    with no_gc():
        for i in range(n):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(arg))
            ts[i] = time.perf_counter() - t0
    return dict(median_us=float(np.median(ts) * 1e6), p10_us=float(np.percentile(ts, 10) * 1e6),
                p90_us=float(np.percentile(ts, 90) * 1e6), n_calls=n)


# --------------------------------------------------------------------------------------------
# cold compile in fresh processes
# --------------------------------------------------------------------------------------------

_COLD_PRELUDE = """
import time, math
t_start = time.perf_counter()
import rimless_jax, jax, jax.numpy as jnp, equinox as eqx
from rimless_jax.simulate import reduced_system, full_system, PDTorsoHold, SolverConfig
from rimless_jax.poincare import find_gait, poincare_map, solve_limit_cycle
from rimless_jax.model import WheelParams
phi = math.radians(18.26)
t_import = time.perf_counter() - t_start
"""

COLD_SNIPPETS = {
    "reduced poincare_map (jax.jit)": """
f = jax.jit(lambda y: poincare_map(reduced_system(phi), y, SolverConfig(engine="theta"))[0])
y = jnp.asarray(-1.07)
t0 = time.perf_counter(); jax.block_until_ready(f(y)); first = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(f(y)); second = time.perf_counter() - t0
""",
    "full poincare_map PDTorsoHold (jax.jit)": """
sys_ = full_system(PDTorsoHold(phi_ref=phi))  # built outside jit (see README: FullSystem check)
f = jax.jit(lambda y: poincare_map(sys_, y, SolverConfig())[0])
y = jnp.asarray([phi, -1.07, 0.0])
t0 = time.perf_counter(); jax.block_until_ready(f(y)); first = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(f(y)); second = time.perf_counter() - t0
""",
    "Newton: eqx.filter_jit(solve_limit_cycle)": """
f = eqx.filter_jit(solve_limit_cycle)
sys_ = reduced_system(jnp.asarray(phi))
y = jnp.asarray(-1.0)
t0 = time.perf_counter(); c = jax.block_until_ready(f(sys_, y, SolverConfig(engine="theta"))); first = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(f(sys_, y, SolverConfig(engine="theta"))); second = time.perf_counter() - t0
assert abs(float(c.theta_dot) + 1.0737) < 1e-3, float(c.theta_dot)
""",
    "Newton: find_gait(phi)": """
t0 = time.perf_counter(); c = find_gait(phi, config=SolverConfig(engine="theta")); jax.block_until_ready(c.theta_dot); first = time.perf_counter() - t0
t0 = time.perf_counter(); c = find_gait(phi, config=SolverConfig(engine="theta")); jax.block_until_ready(c.theta_dot); second = time.perf_counter() - t0
assert abs(float(c.theta_dot) + 1.0737) < 1e-3, float(c.theta_dot)
""",
}

_COLD_EPILOGUE = """
import json
print("RESULT " + json.dumps(dict(import_s=t_import, first_call_s=first, second_call_s=second)))
"""


def cold_compile(snippet: str) -> dict:
    env = dict(os.environ)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"  # no persistent cache: a true cold start
    code = textwrap.dedent(_COLD_PRELUDE) + textwrap.dedent(snippet) + textwrap.dedent(_COLD_EPILOGUE)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return dict(error=(r.stderr or r.stdout)[-2000:])


# --------------------------------------------------------------------------------------------
# the benchmark sections
# --------------------------------------------------------------------------------------------


def bench_reduced(sz, rng, rows, res):
    p = WheelParams()
    model = NumpyModel(p)
    n = sz["n_reduced"]
    y_np = rng.uniform(-3.0, -0.8, n)
    y = jnp.asarray(y_np)
    sysr = reduced_system(PHI)

    exact = jax.jit(jax.vmap(lambda v: exact_poincare_map(v, PHI, p)))
    ex = jax.block_until_ready(exact(y))
    ex_y, ex_ok = np.asarray(ex.theta_dot_next), np.asarray(ex.status) == 0

    out = {}
    configs = [("jax theta engine", SolverConfig(engine="theta")),
               ("jax time engine (diffrax events, rtol=atol=1e-12)", SolverConfig(engine="time"))]
    if sz["n_scipy_tight"]:  # extra settings, default mode only
        configs.append(("jax theta engine, theta_steps=4", SolverConfig(engine="theta", theta_steps=4)))
    variants = [(name, jax.jit(jax.vmap(lambda v, cfg=cfg: poincare_map(sysr, v, cfg)))) for name, cfg in configs]
    # the same map batched in cache-sized chunks: jit(lax.map(..., batch_size=CHUNK)) = vmap per chunk
    variants.insert(1, (f"jax theta engine, lax.map batch_size={CHUNK}",
                        jax.jit(lambda v: jax.lax.map(lambda w: poincare_map(sysr, w, THETA), v, batch_size=CHUNK))))
    for name, f in variants:
        first, walls, cpus, (yn, step) = time_batched(f, y, sz["repeats"])
        yn, ok = np.asarray(yn), np.asarray(step.status) == 0
        both = ok & ex_ok
        err = np.abs(yn - ex_y)[both]
        out[name] = dict(n=n, first_call_s=first, wall_s=walls, cpu_s=cpus, best_wall_s=min(walls),
                         per_sample_us=min(walls) / n * 1e6, cpu_over_wall=float(np.sum(cpus) / np.sum(walls)),
                         n_walking=int(ok.sum()), status_mismatch_vs_exact=int((ok != ex_ok).sum()),
                         max_abs_err_vs_exact=float(err.max()), median_abs_err_vs_exact=float(np.median(err)),
                         max_abs_err_vs_exact_on_scipy_subset=float(np.abs(yn - ex_y)[: sz["n_scipy"]][both[: sz["n_scipy"]]].max()))

    scipy_runs = [("scipy DOP853 rtol=atol=1e-10", SCIPY_RTOL, sz["n_scipy"])]
    if sz["n_scipy_tight"]:
        scipy_runs.append(("scipy DOP853 rtol=atol=1e-12", 1e-12, sz["n_scipy_tight"]))
    for name, tol, m in scipy_runs:
        ys, oks, wall, cpu = time_scipy_loop(lambda v: scipy_reduced_map(model, PHI, float(v), tol, tol), y_np[:m])
        both = oks & ex_ok[:m]
        err = np.abs(ys - ex_y[:m])[both]
        out[name] = dict(n_timed=m, wall_s=wall, cpu_s=cpu, per_sample_us=wall / m * 1e6,
                         extrapolated_wall_s=wall / m * n, n_walking=int(oks.sum()),
                         status_mismatch_vs_exact=int((oks != ex_ok[:m]).sum()),
                         max_abs_err_vs_exact=float(err.max()), median_abs_err_vs_exact=float(np.median(err)))
    res["reduced_batched"] = out

    jd = out["jax theta engine"]
    s10, s12 = out["scipy DOP853 rtol=atol=1e-10"], out.get("scipy DOP853 rtol=atol=1e-12")
    ratio = s10["extrapolated_wall_s"] / jd["best_wall_s"]
    res["reduced_batched"]["ratio_scipy1e-10_over_jax_default"] = ratio
    more_acc = jd["max_abs_err_vs_exact"] < s10["max_abs_err_vs_exact"]
    rows.append(("1", f"reduced map, {n:.0e} samples, jit(vmap), jax theta engine",
                 f"{jd['best_wall_s']:.3f} s ({jd['per_sample_us']:.1f} us/sample)", ""))
    rows.append(("1", f"  scipy DOP853 1e-10 loop ({s10['n_timed']} timed, extrapolated to {n:.0e})",
                 f"{s10['extrapolated_wall_s']:.1f} s ({s10['per_sample_us'] / 1e3:.2f} ms/sample)", ""))
    rows.append(("1", "  speed-up scipy(1e-10) / jax(theta)", f"{ratio:.0f}x", _mark(ratio >= 1000, ">= 1000x")))
    jt = out["jax time engine (diffrax events, rtol=atol=1e-12)"]
    rt = s10["extrapolated_wall_s"] / jt["best_wall_s"]
    res["reduced_batched"]["ratio_scipy1e-10_over_jax_time_engine"] = rt
    rows.append(("1", "  time engine (reference) batched / speed-up vs scipy 1e-10 / max |err|",
                 f"{jt['best_wall_s']:.3f} s / {rt:.0f}x / {jt['max_abs_err_vs_exact']:.1e}", ""))
    jc = out[f"jax theta engine, lax.map batch_size={CHUNK}"]
    rc = s10["extrapolated_wall_s"] / jc["best_wall_s"]
    res["reduced_batched"]["ratio_scipy1e-10_over_jax_default_chunked"] = rc
    rows.append(("1", f"  same map, jit(lax.map(batch_size={CHUNK})) / speed-up vs scipy 1e-10",
                 f"{jc['best_wall_s']:.3f} s / {rc:.0f}x", _mark(rc >= 1000, ">= 1000x")))
    rows.append(("1", "  max |err| vs exact map: jax theta (all N; scipy's subset) / scipy 1e-10",
                 f"{jd['max_abs_err_vs_exact']:.1e} ({jd['max_abs_err_vs_exact_on_scipy_subset']:.1e}) / "
                 f"{s10['max_abs_err_vs_exact']:.1e}",
                 "jax MORE accurate" if more_acc else "jax LESS accurate"))
    j4 = out.get("jax theta engine, theta_steps=4")
    if j4 is not None:
        r = s10["extrapolated_wall_s"] / j4["best_wall_s"]
        res["reduced_batched"]["ratio_scipy1e-10_over_jax_theta4"] = r
        rows.append(("1", "  theta engine, 4 steps per phase / speed-up vs scipy 1e-10",
                     f"{j4['best_wall_s']:.3f} s / {r:.0f}x", f"jax err {j4['max_abs_err_vs_exact']:.1e}"))
    if s12 is not None:
        r = s12["extrapolated_wall_s"] / jd["best_wall_s"]
        res["reduced_batched"]["ratio_scipy1e-12_over_jax_default"] = r
        rows.append(("1", f"  same tolerance: scipy 1e-12 ({s12['n_timed']} timed) / speed-up vs jax default",
                     f"{s12['per_sample_us'] / 1e3:.2f} ms/sample / {r:.0f}x",
                     f"scipy err {s12['max_abs_err_vs_exact']:.1e}"))
    rows.append(("1", "  jax status mismatches vs exact (all N) / scipy walking",
                 f"{jd['status_mismatch_vs_exact']} / {s10['n_walking']}/{s10['n_timed']}", ""))
    rows.append(("1", "  jax CPU time / wall time (cores used)", f"{jd['cpu_over_wall']:.2f}", ""))


def bench_latency(sz, rows, res):
    p = WheelParams()
    sysr = reduced_system(PHI)
    y = jnp.asarray(-1.07)
    f = jax.jit(lambda v: poincare_map(sysr, v, THETA)[0])
    f_full = jax.jit(lambda v: poincare_map(sysr, v, THETA))
    g = jax.jit(lambda v: exact_poincare_map(v, PHI, p).theta_dot_next)
    triv = jax.jit(lambda v: v + 1.0)
    n = sz["n_latency"]
    out = {
        "poincare_map -> y only": latency(f, y, n),
        "poincare_map -> (y, StepResult)": latency(f_full, y, n),
        "exact_poincare_map": latency(g, y, n),
        "trivial jit (v + 1), dispatch floor": latency(triv, y, n),
    }
    res["latency"] = out
    m = out["poincare_map -> y only"]["median_us"]
    rows.append(("2", "single jitted reduced map call (returns y), median",
                 f"{m:.0f} us (p10 {out['poincare_map -> y only']['p10_us']:.0f}, p90 {out['poincare_map -> y only']['p90_us']:.0f})",
                 _mark(m <= 20, "<= 20 us")))
    rows.append(("2", "  same, returning (y, StepResult)", f"{out['poincare_map -> (y, StepResult)']['median_us']:.0f} us", ""))
    rows.append(("2", "  closed-form exact_poincare_map, jitted", f"{out['exact_poincare_map']['median_us']:.1f} us", ""))
    rows.append(("2", "  jit dispatch floor (v + 1)", f"{out['trivial jit (v + 1), dispatch floor']['median_us']:.1f} us", ""))
    # With JAX's async CPU dispatch, XLA's CPU client runs a program inline only if its cost analysis
    # counts < 1000 flops (a while loop's body once), else hands it to a worker thread, tens of µs
    # on this VM (benchmarks/README.md, "One unbatched call and XLA's cost analysis"); importing
    # rimless_jax turns async dispatch off, so the count matters only with RIMLESS_JAX_ASYNC_DISPATCH=1
    flops = {}
    for name, fn in (("y only", f), ("(y, StepResult)", f_full)):
        cost = fn.lower(y).compile().cost_analysis()
        cost = (cost[0] if cost else None) if isinstance(cost, (list, tuple)) else cost
        flops[name] = float((cost or {}).get("flops", float("nan")))
    res["latency_cost_analysis_flops"] = flops
    fy = flops["y only"]
    rows.append(("2", "  XLA cost analysis: flops, y only / (y, StepResult)",
                 f"{fy:.0f} / {flops['(y, StepResult)']:.0f}",
                 "no count from XLA" if math.isnan(fy) else ("inline either way (< 1000)" if fy < 1000 else
                                                             "worker thread (>= 1000, async dispatch)" if
                                                             jax.config.read("jax_cpu_enable_async_dispatch") else
                                                             "inline: synchronous dispatch (>= 1000)")))


def bench_cold(sz, rows, res):
    out = {}
    for name, snip in COLD_SNIPPETS.items():
        if name not in sz["cold"]:
            continue
        out[name] = r = cold_compile(snip)
        if "error" in r:
            rows.append(("3", f"cold first call: {name}", "ERROR", r["error"].splitlines()[-1][:60]))
        else:
            rows.append(("3", f"cold first call: {name}",
                         f"{r['first_call_s']:.2f} s (import {r['import_s']:.1f} s)",
                         _mark(r["first_call_s"] <= 3, "<= 3 s")))
    res["cold_compile"] = out


def bench_full(sz, rng, rows, res):
    p = WheelParams()
    model = NumpyModel(p)
    n = sz["n_full"]
    y_np = np.stack([PHI + rng.uniform(-0.05, 0.05, n), rng.uniform(-2.5, -1.0, n), rng.uniform(-0.5, 0.5, n)], axis=1)
    y = jnp.asarray(y_np)
    sysf = full_system(PDTorsoHold(phi_ref=PHI, kp=KP, kd=KD), p)
    f = jax.jit(jax.vmap(lambda v: poincare_map(sysf, v, SolverConfig())))
    first, walls, cpus, (yn, step) = time_batched(f, y, sz["repeats"])
    yn, ok = np.asarray(yn), np.asarray(step.status) == 0
    out = dict(jax=dict(n=n, first_call_s=first, wall_s=walls, cpu_s=cpus, best_wall_s=min(walls),
                        per_sample_us=min(walls) / n * 1e6, n_walking=int(ok.sum())))
    m = sz["n_full_scipy"]
    ys, oks, wall, cpu = time_scipy_loop(
        lambda v: scipy_full_map(model, v, PHI, KP, KD, SCIPY_RTOL, SCIPY_ATOL), y_np[:m])
    both = oks & ok[:m]
    d = np.abs(ys - yn[:m])[both]
    out["scipy DOP853 rtol=atol=1e-10"] = dict(
        n_timed=m, wall_s=wall, cpu_s=cpu, per_sample_us=wall / m * 1e6, extrapolated_wall_s=wall / m * n,
        n_walking=int(oks.sum()), status_mismatch_vs_jax=int((oks != ok[:m]).sum()),
        max_abs_diff_vs_jax=float(d.max()), max_abs_diff_vs_jax_per_component=d.max(axis=0).tolist())
    ratio = wall / m * n / min(walls)
    out["ratio_scipy1e-10_over_jax_default"] = ratio
    rows.append(("4", f"full map PDTorsoHold, {n:.0e} samples, jit(vmap), jax default",
                 f"{min(walls):.3f} s ({min(walls) / n * 1e6:.1f} us/sample)", f"{ok.sum()}/{n} walking"))
    rows.append(("4", f"  scipy DOP853 1e-10 loop ({m} timed, extrapolated)",
                 f"{wall / m * n:.1f} s ({wall / m * 1e3:.2f} ms/sample)", f"{oks.sum()}/{m} walking"))
    rows.append(("4", "  speed-up scipy(1e-10) / jax(default)", f"{ratio:.0f}x", _mark(ratio >= 300, ">= 300x")))
    rows.append(("4", "  max |y_jax - y_scipy1e-10| (phi, thd, phid) / status mismatches",
                 f"{d.max():.1e} / {int((oks != ok[:m]).sum())}", _mark(d.max() <= 1e-9, "<= 1e-9")))
    mt = sz["n_full_scipy_tight"]
    if mt:
        ys12, oks12, wall12, _ = time_scipy_loop(
            lambda v: scipy_full_map(model, v, PHI, KP, KD, 1e-12, 1e-12), y_np[:mt])
        b = oks12 & ok[:mt] & oks[:mt]
        dj = np.abs(yn[:mt] - ys12)[b]
        ds = np.abs(ys[:mt] - ys12)[b]
        out["scipy DOP853 rtol=atol=1e-12 (reference)"] = dict(
            n_timed=mt, wall_s=wall12, per_sample_us=wall12 / mt * 1e6,
            max_abs_diff_jax_vs_ref=float(dj.max()), max_abs_diff_scipy_1e10_vs_ref=float(ds.max()))
        rows.append(("4", f"  vs scipy 1e-12 reference ({mt}): max|jax-ref| / max|scipy1e-10-ref|",
                     f"{dj.max():.1e} / {ds.max():.1e}", "jax MORE accurate" if dj.max() < ds.max() else "jax LESS accurate"))
    res["full_batched"] = out


def _mark(ok, target):
    return f"{'PASS' if ok else 'MISS'} (target {target})"


def print_table(rows, info, mode):
    print_rows(rows, f"rimless_jax core benchmark ({mode}) — {info['cpu_model']}, nproc={info['nproc']}, "
               f"jax {info['jax']}, devices {info['devices']}")


def print_rows(rows, title):
    """Print (#, measurement, value, note) rows under ``title`` (shared by the benchmarks)."""
    print()
    print(title)
    w1 = max(len(r[1]) for r in rows)
    w2 = max(len(r[2]) for r in rows)
    print(f"{'#':<2} {'measurement':<{w1}}  {'value':<{w2}}  note")
    print("-" * (w1 + w2 + 30))
    for r in rows:
        print(f"{r[0]:<2} {r[1]:<{w1}}  {r[2]:<{w2}}  {r[3]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (< 1 min)")
    ap.add_argument("--out", default=None,
                    help="JSON path (default benchmarks/out/bench_core.json, or bench_core_quick.json with --quick)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    mode = "quick" if args.quick else "default"
    sz = SIZES[mode]
    if args.out is None:
        name = "bench_core_quick.json" if args.quick else "bench_core.json"
        args.out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", name)
    rng = np.random.default_rng(args.seed)
    info = machine_info()
    print(json.dumps(info, indent=1))
    t_all = time.perf_counter()
    rows, res = [], {}
    sections = [("1 reduced batched", lambda: bench_reduced(sz, rng, rows, res)),
                ("2 latency", lambda: bench_latency(sz, rows, res)),
                ("3 cold compile", lambda: bench_cold(sz, rows, res)),
                ("4 full batched", lambda: bench_full(sz, rng, rows, res))]
    timings = {}
    for name, fn in sections:
        t0 = time.perf_counter()
        fn()
        timings[name] = time.perf_counter() - t0
        print(f"[section {name}: {timings[name]:.1f} s]", flush=True)
    total = time.perf_counter() - t_all
    info["loadavg_at_end"] = list(os.getloadavg())
    print_table(rows, info, mode)
    print(f"\ntotal benchmark time {total:.1f} s")
    doc = dict(mode=mode, command=" ".join(["python", "benchmarks/bench_core.py"] + (["--quick"] if args.quick else [])),
               date_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), sizes=sz, seed=args.seed,
               phi_deg=PHI_DEG, scipy_tol=SCIPY_RTOL, pd_gains=dict(kp=KP, kd=KD), machine=info,
               results=res, table=[list(r) for r in rows], section_seconds=timings, total_seconds=total)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(doc, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
