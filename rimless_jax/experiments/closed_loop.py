"""Closed loop on the full model (paper §3.3, §4.1–4.2): Fig. 3, actual cycles, Remark 2,
varying slope, torque saturation.

``run(out_dir, quick)``: DT and CT references tracked by PFL (eq. 11) from the paper's
initial state (0, π/2 + γ, 1/2, 0) at the paper's φ0 (``model.paper.PHI0``; on level ground the eq. 13
nominal φ0 equals φ*, which would make Remark 2 void). Full mode adds: Newton on the 3-D
full-model section map for the actual closed-loop cycles and their Floquet multipliers,
Remark 2 (blend φ_ref → φ* before heel-strike; motor work per step), a per-step slope
sequence with a GIF, and a torque limit that makes the task infeasible.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rimless_jax.control.closed_loop import (  # noqa: E402
    BlendToOptimal,
    actual_cycle,
    full_closed_loop,
    make_reference,
    motor_work,
    paper_initial_state,
    summarize,
)
from rimless_jax.control.ct import design_ct  # noqa: E402
from rimless_jax.control.dt import design_dt  # noqa: E402
from rimless_jax.control.terrain import slope_sequence, terrain_rollout  # noqa: E402
from rimless_jax.control.transverse import nominal_theta_dot  # noqa: E402
from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.gait import impact_optimal_torso_angle  # noqa: E402
from rimless_jax.model import WheelParams, paper  # noqa: E402
from rimless_jax.plotting import animate_walk, dense_trajectory, phase_breaks  # noqa: E402
from rimless_jax.poincare import poincare_map  # noqa: E402
from rimless_jax.status import Status, status_name  # noqa: E402
from rimless_jax.simulate import rollout  # noqa: E402


def _mult(cyc):
    m = np.asarray(cyc.multipliers)
    return {"abs": np.abs(m).tolist(), "real": m.real.tolist(), "imag": m.imag.tolist()}


def run(out_dir, quick: bool = False) -> dict:
    t0 = time.time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    p = WheelParams()
    phi0 = paper.PHI0
    dt = design_dt(p, phi0, n_check=0)  # the one DT design (its defaults), as roa and simulate use
    ct = design_ct(p, phi0)
    thd_star = float(dt.theta_dot_star)
    x0 = paper_initial_state(p)
    n = 15 if quick else 30
    res = {"phi0": phi0, "nominal_theta_dot": thd_star, "x0": np.asarray(x0).tolist(), "kp": 100.0, "kd": 20.0,
           "K": float(dt.K), "runs": {}}
    systems, runs = {}, {}
    for name in ("dt", "ct") if quick else ("dt", "ct", "none"):
        systems[name] = full_closed_loop(make_reference(name, phi0, dt=dt, ct=ct), p)
        runs[name] = rollout(systems[name], x0, n)
        res["runs"][name] = summarize(runs[name], systems[name], thd_star).report()
    cycles = {}
    if not quick:
        for name in ("dt", "ct"):
            y = np.asarray(runs[name].steps.x_end[-1, 1:])
            cyc = actual_cycle(systems[name], y)
            cycles[name] = float(cyc.theta_dot)
            res["runs"][name]["actual_cycle"] = {
                "section_state": np.asarray(cyc.section_state).tolist(), "theta_dot": float(cyc.theta_dot),
                "multipliers": _mult(cyc), "period": float(cyc.period), "residual": float(cyc.residual),
                "energy_lost": float(cyc.energy_lost), "iterations": int(cyc.iterations),
                "distance_to_nominal_theta_dot": float(cyc.theta_dot) - thd_star,
                # independent check of the autodiff Jacobian: central differences, h = 1e-6
                "multipliers_fd_abs": np.sort(np.abs(_fd_multipliers(systems[name], cyc.section_state)))[::-1].tolist(),
            }
    else:
        cycles = {k: r["final_theta_dot"] for k, r in res["runs"].items() if r["final_theta_dot"] is not None}
    _fig3(out_dir / "fig3_closed_loop.png", runs, systems, cycles, thd_star, ct, p,
          portrait=not quick)  # the phase portrait re-integrates every step (compile time)
    if not quick:
        res["remark2"] = _remark2(p, phi0, ct, x0)
        res["terrain"] = _terrain(out_dir, p, phi0, ct, dt, x0)
        sat = full_closed_loop(make_reference("ct", phi0, ct=ct), p, u_max=1.0)
        summ = summarize(rollout(sat, x0, n), sat, thd_star)
        res["saturation"] = {"u_max": 1.0, "status": summ.status, "converged": summ.converged, "steps": summ.steps}
    res["seconds"] = time.time() - t0
    write_json(out_dir / "closed_loop.json", res)
    return res


def _fd_multipliers(system, y, h: float = 1e-6):
    P = eqx.filter_jit(lambda s, v: poincare_map(s, v)[0])
    cols = [(np.asarray(P(system, y + h * e)) - np.asarray(P(system, y - h * e))) / (2 * h) for e in jnp.eye(3)]
    return np.linalg.eigvals(np.stack(cols, 1))


def _fig3(path, runs, systems, cycles, thd_star, ct, p, portrait=True):
    style = {"dt": dict(color="r", ls=":", marker="D", label="DT"),
             "ct": dict(color="b", ls="-", marker="^", label="CT"),
             "none": dict(color="g", ls="--", marker="o", label=r"none ($\varphi_{ref}=\varphi_0$)")}
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, r in runs.items():
        y = np.asarray(r.steps.x_end[: int(r.n_completed), 2])
        st = style[name]
        if y.size == 0:  # no step completed: say why in the legend instead of an empty entry
            st = {**st, "label": f"{st['label']}: {status_name(int(r.status))} at step 0 (no step)"}
        ax[0].plot(np.arange(1, y.size + 1), y, ms=4, **st)
        if name in cycles:
            ax[0].axhline(cycles[name], color=style[name]["color"], lw=0.8, ls="-.")
        if not portrait:
            continue
        _, X, seg = dense_trajectory(systems[name], r, 30)
        X = phase_breaks(X, seg)
        ax[1].plot(X[:, 0], X[:, 2], color=style[name]["color"], ls=style[name]["ls"], lw=0.8, label=style[name]["label"])
    ax[0].axhline(thd_star, color="k", ls="--", lw=1, label=r"nominal $\dot\theta^*$")
    ax[0].set_xlabel("step k")
    ax[0].set_ylabel(r"$\dot\theta$ at $\theta=0$ [rad/s]")
    ax[0].legend(fontsize=8)
    th = np.linspace(-p.alpha, p.alpha, 200)
    nom = np.asarray(jax.vmap(lambda t: nominal_theta_dot(t, ct.phi0, ct.theta_dot0, ct.params))(th))
    ax[1].plot(th, nom, "k--", lw=1.5, label="nominal cycle")
    ax[1].set_xlabel(r"$\theta$ [rad]")
    ax[1].set_ylabel(r"$\dot\theta$ [rad/s]")
    ax[1].legend(fontsize=8)
    fig.suptitle("Full model, PFL torso tracking: convergence to the nominal and actual cycles (dash-dot)")
    fig.tight_layout()
    save_figure(fig, path, dpi=110)


def _remark2(p, phi0, ct, x0):
    phi_star = impact_optimal_torso_angle(p)
    out = {"phi_star": phi_star, "theta_on": 0.0}
    base = make_reference("ct", phi0, ct=ct)
    for name, ref in (("ct", base), ("ct_blend", BlendToOptimal(base, jnp.asarray(phi_star), jnp.asarray(0.0), p.alpha))):
        s = full_closed_loop(ref, p)
        r = rollout(s, x0, 40)
        summ = summarize(r, s, float(ct.theta_dot0))
        w = np.asarray(motor_work(r.steps, s.params))
        out[name] = {"status": summ.status, "converged": summ.converged, "motor_work_per_step": summ.motor_work_per_step,
                     "energy_lost_per_impact": float(r.steps.energy_lost[-1]), "final_theta_dot": summ.final_theta_dot,
                     "period": summ.period, "total_motor_work_40_steps": float(np.sum(w[: int(r.n_completed)]))}
        if summ.period:
            out[name]["speed"] = 2 * p.l1 * math.sin(p.alpha) / summ.period
    a, b = out["ct"]["motor_work_per_step"], out["ct_blend"]["motor_work_per_step"]
    if a and b:
        out["work_saving_fraction"] = 1 - b / a
    return out


def _terrain(out_dir, p, phi0, ct, dt, x0):
    """Rolling terrain of growing amplitude; figure + GIF at the largest one CT walks."""
    n = 30
    systems = {name: full_closed_loop(make_reference(name, phi0, dt=dt, ct=ct), p) for name in ("ct", "dt")}
    out, runs = {"n_steps": n, "period_steps": 12.0, "noise_deg": 0.5, "amplitudes": {}}, {}
    for amp in (1.0, 2.0, 3.0):
        slopes = slope_sequence(n, amplitude_deg=amp, period_steps=12.0, seed=0, noise_deg=0.5)
        row = {"slope_range_deg": [float(np.degrees(slopes.min())), float(np.degrees(slopes.max()))]}
        for name, s in systems.items():
            r = terrain_rollout(s, x0, slopes)
            summ = summarize(r, s, float(ct.theta_dot0))
            row[name] = {"status": summ.status, "steps": summ.steps}
            runs[(amp, name)] = (r, slopes)
        out["amplitudes"][f"{amp:g}"] = row
    walking = [a for a in (1.0, 2.0, 3.0) if out["amplitudes"][f"{a:g}"]["ct"]["status"] == "walking"]
    amp = max(walking) if walking else 1.0
    out["figure_amplitude_deg"] = amp
    slopes = runs[(amp, "ct")][1]
    fig, ax = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    ax[0].plot(np.arange(n + 1), np.degrees(slopes), "k.-")
    ax[0].set_ylabel("slope [deg] (> 0 downhill)")
    for name, color in (("ct", "b"), ("dt", "r")):
        r = runs[(amp, name)][0]
        y = np.asarray(r.steps.x_end[: int(r.n_completed), 2])
        ax[1].plot(np.arange(1, y.size + 1), y, color=color, marker=".", label=name.upper())
        if int(r.status) != Status.WALKING:  # mark where the run ended and why (e.g. the DT stall)
            k = y.size + 1
            ax[1].axvline(k, color=color, ls=":", lw=1)
            ax[1].annotate(f"{name.upper()}: {status_name(int(r.status))} in step {k}", (k, ax[1].get_ylim()[0]),
                           color=color, fontsize=7, rotation=90, va="bottom", ha="right")
    ax[1].axhline(float(ct.theta_dot0), color="k", ls="--", lw=1, label=r"nominal $\dot\theta^*$ (level)")
    ax[1].set_xlabel("step k")
    ax[1].set_ylabel(r"$\dot\theta$ at $\theta=0$ [rad/s]")
    ax[1].legend(fontsize=8)
    fig.suptitle(f"Rolling terrain, amplitude {amp:g} deg (controllers designed on level ground)")
    fig.tight_layout()
    save_figure(fig, out_dir / "terrain.png", dpi=110)
    r = runs[(amp, "ct")][0]
    t, X, seg = dense_trajectory(systems["ct"], r, 20, slopes=slopes)
    out["gif_frames"] = animate_walk(out_dir / "terrain_ct.gif", t, X, seg, p, slopes)
    return out
