"""Peer benchmark against Drake's ``RimlessWheel`` (run on demand; not part of the tests).

    python benchmarks/bench_peers.py            # B = 1000 initial conditions x N = 10 steps
    python benchmarks/bench_peers.py --quick    # B = 200, smaller accuracy sweep

Needs the optional ``drake`` wheel (``pip install drake``); scipy for the closed form.
The scipy ``solve_ivp`` peer (reduced and full model) is ``bench_core.py``; not repeated here.

The wheel
---------
Drake's default passive rimless wheel (``pydrake.examples.RimlessWheelParams``): a point
mass m = 1 kg at the hip, spoke length l = 1 m, g = 9.81, n = 8 spokes, slope γ = 0.08 rad.
In rimless_jax it is ``WheelParams(m1=1, l1=1, I1=0, m2=0, l2=0, I2=0, slope=0.08,
n_spokes=8)`` on the *reduced* model (``ConstantTorso``; φ is irrelevant when m2 = 0; the
full model needs I2 + m2 l2² > 0). Both use α = π/n and, with m2 = I1 = 0, the same
impact θ̇⁺ = cos(2α) θ̇⁻ (ours is ξ_r of eq. 4b; Drake's is angular momentum about the new
toe, ``StepForwardReset``).

Conventions: Drake's θ is measured from the *vertical*, positive rolling downhill
(θ̈ = (g/l) sin θ, forward impact at θ = γ + α). Ours is measured from the slope normal,
counter-clockwise, walking with θ̇ < 0. Hence θ_ours = γ − θ_drake and θ̇_ours = −θ̇_drake;
our section θ = 0 is Drake's θ = γ, our heel-strike θ = −α is Drake's θ = γ + α.

Closed form (energy balance + impact; McGeer 1990, Coleman et al. 1997, Tedrake,
*Underactuated Robotics*, ch. "Simple models of walking"). With k = g/l, along a stance
½θ̇² + k cos θ is conserved, so from θ = γ − α to γ + α

    θ̇⁻² = θ̇⁺² + 4k sin α sin γ,       θ̇⁺_{next} = cos(2α) θ̇⁻,

an affine map in θ̇² with multiplier cos²(2α); its fixed point is

    θ̇*⁺ = cot(2α) √(4k sin α sin γ),   θ̇*⁻ = θ̇*⁺ / cos(2α)

(the formula Drake's own ``rimless_wheel_test.cc`` uses). The stance time from θa to θb at
speed ωa is an incomplete elliptic integral of the first kind: with
c = ωa² − 2k(1 − cos θa) > 0 (speed² at the apex θ = 0) and m = −4k/c,

    t = (2/√c) [F(θb/2 | m) − F(θa/2 | m)]     (scipy.special.ellipkinc),

which gives the impact times of every step and the steady period T*, hence the steady
average hip speed v* = 2 l sin α / T*. From any section speed ω0 the N-step sequence
(θ̇⁻_k, t_k) is closed form too; both codes are scored against it.

What is timed
-------------
B initial section speeds ω0 ~ U(0.5, 3) rad/s (Drake θ = γ, θ̇ = ω0; ours x0 = (0, −ω0)),
the first one replaced by the steady section speed (so the batch contains the limit cycle),
N impacts each.

* Drake: one ``Simulator``, reused: per IC the context is reset (time, continuous state,
  toe, double-support flag), ``Initialize()``, ``AdvanceTo(t_max)``; a Python monitor counts
  the toe advances and terminates after the N-th impact (the simulator reports the
  pre-impact state at the isolated witness time, so θ̇⁻ and t_k are read there). The
  integrator is ``runge_kutta5`` (``ResetIntegratorFromFlags``, max step 1 s, error control)
  with ``target_accuracy`` = context accuracy = the value chosen below (Drake derives its
  witness isolation window from the accuracy; its reset θ ← θ − 2α keeps the small overshoot).
  The monitor costs a Python call per simulator step, so the same loop is also timed
  without it, advancing to the closed-form N-th impact time.
* ours: ``jax.jit(jax.vmap(rollout(system, x0, N, SolverConfig())))``: compile (first call
  minus a warm call) reported separately; warm time is the best of ``repeats``.

"Equal accuracy": a sweep of Drake's accuracy (RK5 1e-6 ... 1e-12, RK3 at 1e-8 in the
default mode; RK5 1e-8 ... 1e-12 with ``--quick``) on a subset scores max|θ̇⁻ − closed
form| and max|t_k − closed form| over all N impacts. The headline times Drake's whole batch at
the loosest RK5 accuracy whose θ̇⁻ *and* t_k errors are both no worse than ours (if none, the
tightest tried, and the row says so). Ours runs in three configurations: the default (the
reduced model's θ engine, 4 Dopri8 steps per phase: θ̇⁻ to round-off, t_k less accurate), the θ
engine with 8 steps per phase, and the time engine (diffrax with events, 1e-12); each is paired
with the sweep (Drake's time extrapolated from the subset) by each error and by both; where
ours is more accurate than even Drake's tightest setting, the ratio against that setting is
printed as a lower bound ("≥") on the matched one.
The headline ratio is given in wall and in process CPU
time: on a shared machine the long Drake loop is descheduled more than the short JAX call,
so the CPU-time ratio is the fairer one there (JAX's CPU/wall is printed; above 1 means it
used a second core).

Prints a table and writes JSON to ``benchmarks/out/bench_peers.json`` (``--quick``:
``bench_peers_quick.json``; ``--out`` to change).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import sys
import time

import numpy as np
from scipy.integrate import quad
from scipy.special import ellipkinc

import rimless_jax  # noqa: F401  (float64)
import jax
import jax.numpy as jnp

from rimless_jax.model import WheelParams
from rimless_jax.simulate import SolverConfig, Status, reduced_system, rollout

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_core import machine_info, print_rows  # noqa: E402  (shared helpers)

try:
    import pydrake  # noqa: F401
    from pydrake.examples import RimlessWheel
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import EventStatus
except ImportError as e:  # pragma: no cover - optional dependency
    sys.exit(f"bench_peers.py needs Drake: pip install drake ({e})")

# Drake's defaults (checked against RimlessWheelParams() at start-up)
MASS, LENGTH, G, N_SPOKES, SLOPE = 1.0, 1.0, 9.81, 8, 0.08
ALPHA = math.pi / N_SPOKES
K = G / LENGTH
STEP_LENGTH = 2 * LENGTH * math.sin(ALPHA)
W0_RANGE = (0.5, 3.0)
T_MAX = 100.0  # Drake AdvanceTo horizon (the monitor stops earlier)

SIZES = {
    "default": dict(batch=1000, steps=10, sweep=100, repeats=3,
                    sweep_settings=(("runge_kutta5", 1e-6), ("runge_kutta5", 1e-8), ("runge_kutta5", 1e-9),
                                    ("runge_kutta5", 1e-10), ("runge_kutta5", 1e-12),
                                    ("runge_kutta3", 1e-8))),
    "quick": dict(batch=200, steps=10, sweep=30, repeats=2,
                  sweep_settings=(("runge_kutta5", 1e-8), ("runge_kutta5", 1e-9), ("runge_kutta5", 1e-10),
                                  ("runge_kutta5", 1e-12))),
}


# --------------------------------------------------------------------------------------------
# closed form (Drake's coordinates: θ from the vertical, rolling with θ̇ > 0)
# --------------------------------------------------------------------------------------------


def stance_time(theta_a, omega_a, theta_b):
    """Time to roll from θa (speed ωa > 0) to θb under θ̈ = k sin θ (elliptic F, see module doc)."""
    c = omega_a**2 - 2 * K * (1 - np.cos(theta_a))
    if np.any(c <= 0):
        raise ValueError("the wheel does not pass the apex; the closed form needs c > 0")
    m = -4 * K / c
    return 2 / np.sqrt(c) * (ellipkinc(theta_b / 2, m) - ellipkinc(theta_a / 2, m))


def steady_state():
    """Fixed point of the passive wheel: θ̇*⁺, θ̇*⁻, period T*, hip speed v*, section speed."""
    w_post = math.sqrt(4 * K * math.sin(ALPHA) * math.sin(SLOPE)) / math.tan(2 * ALPHA)
    w_pre = w_post / math.cos(2 * ALPHA)
    period = float(stance_time(SLOPE - ALPHA, w_post, SLOPE + ALPHA))
    w_sec = math.sqrt(w_post**2 + 2 * K * (math.cos(SLOPE - ALPHA) - math.cos(SLOPE)))
    return dict(omega_post=w_post, omega_pre=w_pre, period=period,
                hip_speed=STEP_LENGTH / period, omega_section=w_sec,
                multiplier=math.cos(2 * ALPHA) ** 2)


def exact_steps(w0, n_steps):
    """Closed-form pre-impact speeds θ̇⁻_k and absolute impact times t_k, k = 1..N (arrays B×N)."""
    w0 = np.asarray(w0, dtype=float)
    pre, times = [], []
    w_pre = np.sqrt(w0**2 + 2 * K * (np.cos(SLOPE) - np.cos(SLOPE + ALPHA)))
    t = stance_time(SLOPE, w0, SLOPE + ALPHA)
    for _ in range(n_steps):
        pre.append(w_pre)
        times.append(t)
        w_post = math.cos(2 * ALPHA) * w_pre
        w_pre = np.sqrt(w_post**2 + 4 * K * math.sin(ALPHA) * math.sin(SLOPE))
        t = t + stance_time(SLOPE - ALPHA, w_post, SLOPE + ALPHA)
    return np.stack(pre, -1), np.stack(times, -1)


def check_closed_form_time(w0):
    """|elliptic − quad| for the first stance time of a few ICs (sanity of the closed form)."""
    out = 0.0
    for w in w0:
        f = lambda th: 1 / math.sqrt(w**2 + 2 * K * (math.cos(SLOPE) - math.cos(th)))
        q = quad(f, SLOPE, SLOPE + ALPHA, epsabs=1e-14, epsrel=1e-14)[0]
        out = max(out, abs(q - float(stance_time(SLOPE, w, SLOPE + ALPHA))))
    return out


# --------------------------------------------------------------------------------------------
# Drake
# --------------------------------------------------------------------------------------------


class DrakeWheel:
    """One reusable Drake Simulator of the default RimlessWheel with a given integrator."""

    def __init__(self, scheme: str, accuracy: float):
        self.plant = RimlessWheel()
        self.sim = Simulator(self.plant)
        self.ctx = self.sim.get_mutable_context()
        # (mass, length, gravity, number_of_spokes, slope), RimlessWheelParams order
        got = tuple(self.ctx.get_numeric_parameter(0).CopyToVector())
        if not np.allclose(got, (MASS, LENGTH, G, N_SPOKES, SLOPE)):
            raise RuntimeError(f"Drake's default RimlessWheelParams changed: {got}")
        ResetIntegratorFromFlags(self.sim, scheme, 1.0)  # (scheme, max step size [s])
        self.ctx.SetAccuracy(accuracy)
        self.integrator = self.sim.get_mutable_integrator()
        self.integrator.set_target_accuracy(accuracy)
        self.scheme, self.accuracy = scheme, accuracy
        self._n, self._log, self._last = 0, [], None

    def _monitor(self, c):
        toe = c.get_discrete_state_vector().GetAtIndex(0)
        if toe > (len(self._log) + 0.5) * STEP_LENGTH:
            # the previous monitor call saw the isolated pre-impact state
            self._log.append(self._last)
            if len(self._log) >= self._n:
                return EventStatus.ReachedTermination(self.plant, "N impacts")
        self._last = (c.get_time(), c.get_continuous_state_vector().GetAtIndex(1))
        return EventStatus.DidNothing()

    def _reset(self, w0):
        self.ctx.SetTime(0.0)
        self.ctx.get_mutable_continuous_state_vector().SetFromVector([SLOPE, w0])
        self.ctx.get_mutable_discrete_state_vector().SetAtIndex(0, 0.0)
        self.ctx.get_mutable_abstract_state(0).set_value(False)

    def run(self, w0s, n_steps):
        """N impacts per IC; returns (θ̇⁻ B×N, t B×N, wall, cpu, summed step/evaluation counts)."""
        self.sim.set_monitor(self._monitor)
        self._n = n_steps
        pre = np.full((len(w0s), n_steps), np.nan)
        ts = np.full((len(w0s), n_steps), np.nan)
        n_st = n_de = n_sim = 0
        t0, c0 = time.perf_counter(), time.process_time()
        for i, w0 in enumerate(w0s):
            self._log, self._last = [], None
            self._reset(float(w0))
            self.sim.Initialize()  # also resets the integrator's statistics
            self.sim.AdvanceTo(T_MAX)
            n_st += self.integrator.get_num_steps_taken()
            n_de += self.integrator.get_num_derivative_evaluations()
            n_sim += self.sim.get_num_steps_taken()
            k = len(self._log)
            if k:
                ts[i, :k], pre[i, :k] = np.asarray(self._log).T
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return pre, ts, wall, cpu, dict(integrator_steps=n_st, derivative_evals=n_de, simulator_steps=n_sim)

    def run_to_times(self, w0s, t_end):
        """Same loop without the monitor, advancing each IC to a given time (timing only)."""
        self.sim.clear_monitor()
        t0, c0 = time.perf_counter(), time.process_time()
        toes = np.empty(len(w0s))
        for i, (w0, te) in enumerate(zip(w0s, t_end)):
            self._reset(float(w0))
            self.sim.Initialize()
            self.sim.AdvanceTo(float(te))
            toes[i] = self.ctx.get_discrete_state_vector().GetAtIndex(0)
        return time.perf_counter() - t0, time.process_time() - c0, toes


# --------------------------------------------------------------------------------------------
# rimless_jax
# --------------------------------------------------------------------------------------------


def jax_params() -> WheelParams:
    return WheelParams(l1=LENGTH, l2=0.0, m1=MASS, m2=0.0, I1=0.0, I2=0.0,
                                       g=G, slope=SLOPE, n_spokes=N_SPOKES)


def jax_batched_rollout(n_steps, config):
    system = reduced_system(jnp.asarray(0.3), jax_params())  # φ is irrelevant with m2 = 0

    @jax.jit
    def run(w0s):
        x0 = jnp.stack([jnp.zeros_like(w0s), -w0s], -1)
        r = jax.vmap(lambda x: rollout(system, x, n_steps, config))(x0)
        # back to Drake's sign: θ̇_drake = −θ̇_ours
        return -r.steps.x_pre[..., 1], r.steps.t_impact, r.status

    return run


def time_jax(fn, w0s, repeats):
    arg = jnp.asarray(w0s)
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(arg))
    first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = jax.block_until_ready(fn(arg))
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return first, walls, cpus, [np.asarray(o) for o in out]


# --------------------------------------------------------------------------------------------
# benchmark
# --------------------------------------------------------------------------------------------


def _errs(pre, ts, ex_pre, ex_t):
    return dict(pre=float(np.nanmax(np.abs(pre - ex_pre))), t=float(np.nanmax(np.abs(ts - ex_t))),
                n_nan=int(np.isnan(pre).sum()))


def _steady(pre, ts, ss):
    """Steady speeds of IC 0 (started on the cycle) after its last impact vs closed form."""
    period = ts[0, -1] - ts[0, -2]
    return dict(omega_pre=float(pre[0, -1]), omega_post=float(math.cos(2 * ALPHA) * pre[0, -1]),
                period=float(period), hip_speed=float(STEP_LENGTH / period),
                err_omega_pre=float(abs(pre[0, -1] - ss["omega_pre"])),
                err_hip_speed=float(abs(STEP_LENGTH / period - ss["hip_speed"])))


DEFAULT = "θ engine (default)"
"""Our default configuration (``SolverConfig()``: the reduced model's θ engine, 4 Dopri8 steps per phase)."""


def _matched(drake_errors, ours_errors, keys) -> bool:
    """Drake's max errors no worse than ours in every one of ``keys`` ("pre": θ̇⁻, "t": t_k)."""
    return all(drake_errors[k] <= ours_errors[k] for k in keys)


def bench(sz, rng, rows, res):
    B, N = sz["batch"], sz["steps"]
    ss = steady_state()
    w0 = rng.uniform(*W0_RANGE, size=B)
    w0[0] = ss["omega_section"]
    ex_pre, ex_t = exact_steps(w0, N)
    res["steady_closed_form"] = ss
    res["closed_form_time_vs_quad"] = check_closed_form_time(w0[:5])
    rows.append(("0", "closed form: θ̇*⁺ / θ̇*⁻ / T* / hip speed v*",
                 f"{ss['omega_post']:.10f} / {ss['omega_pre']:.10f} rad/s / {ss['period']:.10f} s / "
                 f"{ss['hip_speed']:.10f} m/s",
                 f"multiplier cos²2α = {ss['multiplier']:.3f}; elliptic t vs quad {res['closed_form_time_vs_quad']:.1e}"))

    # -- ours
    cfgs = {DEFAULT: SolverConfig(), "θ engine, 8 steps/phase": SolverConfig(theta_steps=8),
            "time engine, 1e-12": SolverConfig(engine="time")}
    res["jax"] = {}
    for name, cfg in cfgs.items():
        fn = jax_batched_rollout(N, cfg)
        first, walls, cpus, (pre, ts, status) = time_jax(fn, w0, sz["repeats"])
        e = _errs(pre, ts, ex_pre, ex_t)
        st = _steady(pre, ts, ss)
        res["jax"][name] = dict(first_call_s=first, compile_s=first - min(walls), walls=walls, cpus=cpus,
                                errors=e, steady=st, n_walking=int(np.sum(status == Status.WALKING)))
        rows.append(("1", f"ours jit(vmap(rollout)), {name}: B={B} × N={N}, warm",
                     f"{min(walls):.3f} s ({min(walls) / (B * N) * 1e6:.1f} µs/step)",
                     f"compile {first - min(walls):.2f} s; CPU/wall {cpus[int(np.argmin(walls))] / min(walls):.2f}; "
                     f"{res['jax'][name]['n_walking']}/{B} walking"))
        rows.append(("1", f"ours, {name}: max|θ̇⁻−cf| / max|t_k−cf| (all B×N)",
                     f"{e['pre']:.1e} rad/s / {e['t']:.1e} s",
                     f"steady: |θ̇⁻−θ̇*⁻| {st['err_omega_pre']:.1e}, |v−v*| {st['err_hip_speed']:.1e}"))
        if name == DEFAULT:
            jax_pre = pre
    jax_err = res["jax"][DEFAULT]["errors"]
    jax_best = min(res["jax"][DEFAULT]["walls"])

    # -- Drake accuracy sweep on a subset
    n_sw = min(sz["sweep"], B)
    res["drake_sweep"] = []
    for scheme, acc in sz["sweep_settings"]:
        d = DrakeWheel(scheme, acc)
        pre, ts, wall, cpu, cnt = d.run(w0[:n_sw], N)
        e = _errs(pre, ts, ex_pre[:n_sw], ex_t[:n_sw])
        per_ic = {k: v / n_sw for k, v in cnt.items()}
        res["drake_sweep"].append(dict(scheme=scheme, accuracy=acc, wall=wall, cpu=cpu, errors=e, per_ic=per_ic))
        rows.append(("2", f"Drake {scheme} accuracy {acc:.0e} ({n_sw} ICs × {N})",
                     f"{wall / n_sw * 1e3:.2f} ms/IC; err θ̇⁻ {e['pre']:.1e}, t {e['t']:.1e}",
                     f"per IC: {per_ic['simulator_steps']:.0f} simulator / {per_ic['integrator_steps']:.0f} "
                     f"integrator steps, {per_ic['derivative_evals']:.0f} f-evals; {e['n_nan']} missing"))
    rk5 = [s for s in res["drake_sweep"] if s["scheme"] == "runge_kutta5"]
    ok = [s for s in rk5 if _matched(s["errors"], jax_err, ("pre", "t"))]
    pick = max(ok, key=lambda s: s["accuracy"]) if ok else min(rk5, key=lambda s: s["accuracy"])
    res["drake_pick"] = dict(scheme=pick["scheme"], accuracy=pick["accuracy"], matched=bool(ok))

    # -- Drake full batch at the chosen accuracy
    d = DrakeWheel(pick["scheme"], pick["accuracy"])
    pre, ts, wall, cpu, cnt = d.run(w0, N)
    e = _errs(pre, ts, ex_pre, ex_t)
    st = _steady(pre, ts, ss)
    wall_nm, cpu_nm, toes = d.run_to_times(w0, ex_t[:, -1] + 1e-3)
    res["drake"] = dict(scheme=pick["scheme"], accuracy=pick["accuracy"], wall=wall, cpu=cpu, errors=e,
                        steady=st, per_ic={k: v / B for k, v in cnt.items()},
                        no_monitor=dict(wall=wall_nm, cpu=cpu_nm,
                                        impacts_ok=int(np.sum(np.abs(toes - N * STEP_LENGTH) < 1e-9))))
    match = "both errors ≤ ours" if ok else "NOT matched in both errors: tightest tried"
    rows.append(("3", f"Drake {pick['scheme']} {pick['accuracy']:.0e} ({match}): B={B} × N={N}, Python loop",
                 f"{wall:.3f} s ({wall / B * 1e3:.2f} ms/IC)",
                 f"without monitor (AdvanceTo closed-form t_N): {wall_nm:.3f} s; CPU/wall {cpu / wall:.2f}"))
    rows.append(("3", "Drake: max|θ̇⁻−cf| / max|t_k−cf| (all B×N)", f"{e['pre']:.1e} rad/s / {e['t']:.1e} s",
                 f"steady: |θ̇⁻−θ̇*⁻| {st['err_omega_pre']:.1e}, |v−v*| {st['err_hip_speed']:.1e}"))
    res["max_abs_drake_minus_ours_pre"] = float(np.nanmax(np.abs(pre - jax_pre)))
    jd = res["jax"][DEFAULT]
    jax_cpu = jd["cpus"][int(np.argmin(jd["walls"]))]
    res["speedup"] = dict(wall=wall / jax_best, wall_no_monitor=wall_nm / jax_best, cpu=cpu / jax_cpu,
                          cpu_no_monitor=cpu_nm / jax_cpu)
    rows.append(("4", f"speed-up Drake {pick['accuracy']:.0e} loop / ours warm ({DEFAULT}): CPU time (wall)",
                 f"{cpu / jax_cpu:.0f}× ({wall / jax_best:.0f}×); no monitor {cpu_nm / jax_cpu:.0f}× "
                 f"({wall_nm / jax_best:.0f}×)",
                 f"incl. our compile once: {wall / (jax_best + res['jax'][DEFAULT]['compile_s']):.1f}×; "
                 f"max|θ̇⁻ Drake − ours| {res['max_abs_drake_minus_ours_pre']:.1e}"))
    # the same Drake loop against ours' other configurations (measured, not extrapolated)
    for name, jr in res["jax"].items():
        if name == DEFAULT:
            continue
        j_cpu = jr["cpus"][int(np.argmin(jr["walls"]))]
        dominated = _matched(jr["errors"], e, ("pre", "t"))
        res.setdefault("speedup_other", {})[name] = dict(cpu=cpu / j_cpu, wall=wall / min(jr["walls"]),
                                                         ours_as_accurate_in_both=dominated)
        rows.append(("4", f"speed-up Drake {pick['accuracy']:.0e} loop / ours warm ({name}): CPU time (wall)",
                     f"{cpu / j_cpu:.0f}× ({wall / min(jr['walls']):.0f}×)",
                     "ours at least as accurate in θ̇⁻ and t_k" if dominated else
                     f"ours θ̇⁻ {jr['errors']['pre']:.1e}, t {jr['errors']['t']:.1e} against Drake's {e['pre']:.1e}, {e['t']:.1e}"))
    # every configuration of ours paired with the sweep (Drake's time extrapolated from its subset):
    # the loosest RK5 accuracy whose θ̇⁻ error, whose t_k error, and whose both are no worse than ours
    res["pairings"] = []
    for name, jr in res["jax"].items():
        j_cpu = jr["cpus"][int(np.argmin(jr["walls"]))]
        for label, keys in (("θ̇⁻", ("pre",)), ("t_k", ("t",)), ("both", ("pre", "t"))):
            fit = [s for s in rk5 if _matched(s["errors"], jr["errors"], keys)]
            tightest = min(rk5, key=lambda s: s["accuracy"])
            # none as accurate as ours: if ours beats even the tightest in every key, its ratio is a
            # lower bound on the matched one (Drake would have to run tighter, hence slower)
            bound = not fit and _matched(jr["errors"], tightest["errors"], keys)
            if not fit and not bound:
                res["pairings"].append(dict(ours=name, criterion=label, drake_accuracy=None))
                rows.append(("4", f"pairing: ours {name} / Drake RK5 with {label} error ≤ ours",
                             "none in the sweep", f"ours θ̇⁻ {jr['errors']['pre']:.1e}, t {jr['errors']['t']:.1e}"))
                continue
            q = tightest if bound else max(fit, key=lambda s: s["accuracy"])
            drake_b, drake_cpu_b = q["wall"] / n_sw * B, q["cpu"] / n_sw * B
            res["pairings"].append(dict(ours=name, criterion=label, drake_accuracy=q["accuracy"], lower_bound=bound,
                                        drake_wall_extrapolated=drake_b, ratio_wall=drake_b / min(jr["walls"]),
                                        ratio_cpu=drake_cpu_b / j_cpu))
            how = f"{label} error ≤ ours" if not bound else f"the tightest tried, less accurate than ours in {label}"
            rows.append(("4", f"pairing: ours {name} / Drake RK5 {q['accuracy']:.0e} ({how}; "
                              f"sweep ×B/{n_sw}): CPU (wall)",
                         ("≥ " if bound else "") + f"{drake_cpu_b / j_cpu:.0f}× ({drake_b / min(jr['walls']):.0f}×)",
                         f"θ̇⁻ Drake {q['errors']['pre']:.1e} / ours {jr['errors']['pre']:.1e}; "
                         f"t Drake {q['errors']['t']:.1e} / ours {jr['errors']['t']:.1e}"))
    rows.append(("4", "steady hip speed v (IC on the cycle, last step): closed form / ours / Drake",
                 f"{ss['hip_speed']:.10f} / {res['jax'][DEFAULT]['steady']['hip_speed']:.10f} / "
                 f"{st['hip_speed']:.10f} m/s", f"θ̇*⁻ {ss['omega_pre']:.10f} rad/s"))


def print_table(rows, info, mode):
    print_rows(rows, f"rimless_jax vs Drake RimlessWheel ({mode}) — {info['cpu_model']}, nproc={info['nproc']}, "
               f"jax {info['jax']}, drake {info['drake']}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes (~1 min)")
    ap.add_argument("--out", default=None,
                    help="JSON path (default benchmarks/out/bench_peers.json, or bench_peers_quick.json with --quick)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    mode = "quick" if args.quick else "default"
    sz = SIZES[mode]
    if args.out is None:
        name = "bench_peers_quick.json" if args.quick else "bench_peers.json"
        args.out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out", name)
    info = machine_info()
    info["drake"] = importlib.metadata.version("drake")
    print(json.dumps(info, indent=1))
    t_all = time.perf_counter()
    rows, res = [], {}
    bench(sz, np.random.default_rng(args.seed), rows, res)
    total = time.perf_counter() - t_all
    info["loadavg_at_end"] = list(os.getloadavg())
    print_table(rows, info, mode)
    print(f"\ntotal benchmark time {total:.1f} s")
    doc = dict(mode=mode, command=" ".join(["python", "benchmarks/bench_peers.py"] + (["--quick"] if args.quick else [])),
               date_utc=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), sizes=sz, seed=args.seed,
               wheel=dict(mass=MASS, length=LENGTH, g=G, n_spokes=N_SPOKES, slope=SLOPE, w0_range=W0_RANGE),
               machine=info, results=res, table=[list(r) for r in rows], total_seconds=total)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(doc, fh, indent=1, default=str)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
