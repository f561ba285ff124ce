"""Controllers tuned by gradient (issue 13, part 3): a wider region of attraction (objective (a))
and a longer mean first passage time on rough terrain (objective (b)).

``run(out_dir, quick) -> dict`` (a stage of ``rimless-jax reproduce``) writes ``tuning.json`` and
``tuning.png``; ``python experiments/tuning.py [--quick] [--out DIR]`` is the command-line caller.

* DT: the gain K tuned from the DLQR design (the paper's method, eq. 7) by Adam on the
  closed-form soft-survival surrogate; the exact upper end y_hi of the recovered interval at
  θ = 0 before and after, beside the paper's K used literally, the roll-back bound every DT
  gain obeys (``dt_roll_back_bound``) and a scan of S(K) and y_hi(K).
* CT (full run only: its surrogate integrates, and compiling its forward-mode gradient and the
  time-engine exact measure takes over a minute on 2 cores): the first three Chebyshev
  coefficients of k(θ) tuned from the transverse LQR design (§3.2).
* The surrogate's gradient against central differences, at the start and at the optimum.
* Objective (b), DT: K tuned for the MFPT at σ = 2° (rough: the LQR gain walks ~5 steps), kept
  within the gains that keep the nominal cycle stable (|A + B K| ≤ 0.95); the chain's MFPT
  before and after (quick: fewer walkers and a coarser chain).
* Every tuned controller also under the other objective's exact measure (``cross_measures``): the
  ROA-tuned gain's MFPT and the MFPT-tuned gain's y_hi, before and after (the LQR start).
* Objective (b) in the figure's fourth panel: the exact MFPT before and after, per controller.
* Objective (b), CT (full run only): k(θ)'s first three Chebyshev coefficients tuned for the MFPT
  at σ = 3° (the LQR law walks ~35 steps), the Monte Carlo MFPT on fresh slopes before and after.

Settings follow the ``roa`` stage: N = 15 steps (quick) or 25, conv_tol = 0.05 rad/s; the exact
measure's grid is 41 points over y ∈ [−3, 3] with 14 halvings per end (resolution ~1e-5 rad/s).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rimless_jax.analysis.controller_tuning import (  # noqa: E402
    CT_ITERATIONS, CT_LEARNING_RATE, CT_MFPT_ITERATIONS, DT_ITERATIONS, DT_LEARNING_RATE, MFPT_ITERATIONS, MFPT_LEARNING_RATE, ct_problem,
    ct_mfpt_problem, dt_mfpt_problem, dt_problem, dt_roll_back_bound, gradient_check, surrogate_gradient, tune,
)
from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.model import WheelParams, paper  # noqa: E402
from rimless_jax.results import to_jsonable  # noqa: E402

MFPT_SIGMA_STAGE = math.radians(2.0)
"""σ of objective (b) in this stage [rad]: rough enough that the gain matters (the MFPT of the LQR
gain is ~5 steps; at σ = 1° the DLQR gain is already at the surrogate's optimum)."""

NOTES = [
    "Objective (a) is the upper end y_hi of the recovered interval of y = theta_dot - theta_dot* at theta = 0: "
    "on the paper's gait both loops recover every start down to the grid's edge (y = -3 rad/s; a faster start "
    "only walks faster), so only y_hi moves. It is the roll-back edge: a start rolling backwards too fast rolls "
    "over the spoke at +alpha.",
    "Surrogate: the soft recovered fraction of a fixed window of starts, mean over starts of prod_k "
    "sigmoid(margin_k/tau) * sigmoid(convergence). DT margins are the closed form's (roll-back, reach "
    "heel-strike, complete the post-impact swing) with a softplus-cornered phi clip; CT integrates the first "
    "roll-back in theta (E = theta_dot^2) and the rest on the theta engine.",
    "The paper's K = -0.212 used literally (phi_ref = phi0 + K y) is unstable on the true map; its row is the "
    "recovered interval of that loop (y = 0 itself is the fixed point).",
    "A tuned controller that is not better under the exact measure (by more than the bisection resolution) is "
    "reported as 'not better'.",
    "cross_measures: each tuned controller under the other objective's exact measure. The objectives conflict: "
    "the ROA-tuned DT gain walks fewer steps on rough terrain than the LQR gain, and the MFPT-tuned gain (on the "
    "box, multiplier 0.95) recovers almost no start by the ROA measure, which counts a start only if it is within "
    "conv_tol of the gait after N steps (0.95^N shrinks an error too slowly for that).",
]


def _scan(problem, Ks):
    s = [surrogate_gradient(problem, [k])[0] for k in Ks]
    m = [problem.measure(np.array([k])).value for k in Ks]
    return {"K": np.asarray(Ks), "surrogate": np.asarray(s), "y_hi": np.asarray(m)}


def _figure(dt, ct, scan, bound, paper_measure, path: Path, mfpt=()) -> None:
    fig, ax = plt.subplots(1, 4, figsize=(21, 4.6))
    a = ax[0]
    a.plot(scan["K"], scan["y_hi"], "-o", ms=3, c="tab:red", label="exact $y_{hi}$(K)")
    a.axhline(bound[0], ls=":", c="k", lw=1, label="roll-back bound (any DT gain)")
    a.axvline(dt.parameters_before[0], ls="--", c="tab:gray", lw=1, label="DLQR K")
    a.axvline(dt.parameters_after[0], ls="-", c="tab:green", lw=1, label="tuned K")
    a.set(xlabel="DT gain K [s]", ylabel="$y_{hi}$ [rad/s]", title="DT: exact upper end and surrogate against K")
    b = a.twinx()
    b.plot(scan["K"], scan["surrogate"], "-", c="tab:blue", lw=1.2, label="surrogate S(K)")
    b.set_ylabel("surrogate S [1]", color="tab:blue")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = b.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize=7, loc="lower left")
    c = ax[1]
    for r, colour in ((dt, "tab:red"), (ct, "tab:blue")):
        if r is not None:
            c.plot(np.arange(len(r.surrogate_history)), r.surrogate_history, "-", c=colour,
                   label=f"{r.controller.upper()} ({', '.join(r.parameter_names)})")
    c.set(xlabel="Adam iteration", ylabel="surrogate S [1]", title="surrogate over the iterations")
    c.legend(fontsize=8)
    d = ax[2]
    rows = []
    for r, colour in ((dt, "tab:red"), (ct, "tab:blue")):
        if r is not None:
            rows += [(f"{r.controller.upper()} LQR", r.interval_before, colour, 0.35),
                     (f"{r.controller.upper()} tuned ({r.verdict})", r.interval_after, colour, 0.85)]
    for i, (label, (lo, hi), colour, alpha) in enumerate(rows):
        d.barh(i, hi - lo, left=lo, color=colour, alpha=alpha)
        d.text(hi + 0.004, i, f"{hi:.4f}", va="center", fontsize=8)
    d.axvline(bound[0], ls=":", c="k", lw=1, label=f"DT roll-back bound {bound[0]:.4f}")
    his = [r[1][1] for r in rows]
    d.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=8)
    d.set(xlabel="y = θ̇ − θ̇* at θ = 0 [rad/s]", xlim=(min(his) - 0.04, bound[0] + 0.03),
          title=f"exact upper ends (lower ends: the grid's edge {rows[0][1][0]:g};\n"
                f"paper's K = {paper.DT_GAIN_K} literal: y_hi = {paper_measure.value:.4f})")
    d.legend(fontsize=8, loc="lower right")
    _mfpt_panel(ax[3], [r for r in mfpt if r is not None])
    fig.tight_layout()
    save_figure(fig, path)


def _mfpt_panel(e, results) -> None:
    """Objective (b): the exact MFPT before (LQR) and after (tuned), per controller, with its resolution."""
    for i, r in enumerate(results):
        colour = "tab:red" if r.controller == "dt" else "tab:blue"
        res = r.measure_resolution if math.isfinite(r.measure_resolution) else 0.0  # inf: no mesh change known
        for j, (v, alpha, what) in enumerate(((r.measure_before, 0.35, "LQR"), (r.measure_after, 0.85, "tuned"))):
            e.bar(2 * i + j, v, yerr=res, color=colour, alpha=alpha, capsize=3)
            e.text(2 * i + j, v + res, f"{v:.1f}", ha="center", va="bottom", fontsize=8)
    labels = [f"{r.controller.upper()} {w}\nσ = {math.degrees(r.settings['sigma']):g}°" for r in results
              for w in ("LQR", f"tuned ({r.verdict})")]
    e.set_xticks(range(len(labels)), labels, fontsize=7)
    e.set(ylabel="mean first passage time [steps]",
          title="objective (b): exact MFPT, ± the measure's resolution\n(DT: Markov chain; CT: Monte Carlo walkers)")


def _cross(result, other) -> dict:
    """A tuned controller under the *other* objective's exact measure (the issue: verify each tuned
    controller by the exact measures of the ROA study and of the rough-terrain study), before and after."""
    before, after = other.measure(result.parameters_before), other.measure(result.parameters_after)
    return {"tuned_for": result.objective, "measure": other.objective, "unit": other.measure_unit,
            "before": before.value, "after": after.value,
            "resolution": max(before.resolution, after.resolution),
            "settings": {k: other.settings[k] for k in ("sigma", "n_steps", "conv_tol") if k in other.settings}}


def run(out_dir, quick: bool = False) -> dict:
    """Tune the DT gain (and, full run, the CT gain), verify, draw; return the key numbers."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = WheelParams()
    n_steps = 15 if quick else 25
    dtp = dt_problem(p, paper.PHI0, n_steps=n_steps)
    dt = tune(dtp, iterations=DT_ITERATIONS, learning_rate=DT_LEARNING_RATE)
    bound = dt_roll_back_bound(dtp.surrogate.params, dtp.settings["theta_dot_star"])
    paper_measure = dtp.measure(np.array([paper.DT_GAIN_K]))
    scan = _scan(dtp, np.linspace(-0.3, 0.85, 24 if quick else 47))
    checks = {"dt_lqr": gradient_check(dtp, dt.parameters_before), "dt_tuned": gradient_check(dtp, dt.parameters_after)}
    mfp = dt_mfpt_problem(p, paper.PHI0, sigma=MFPT_SIGMA_STAGE, **(dict(n_walkers=300, n_steps=100, n_theta_dot=40,
                                                                           max_levels=3) if quick else {}))
    mfpt = tune(mfp, iterations=MFPT_ITERATIONS, learning_rate=MFPT_LEARNING_RATE)
    cross = {"dt_roa_tuned_mfpt": _cross(dt, mfp), "dt_mfpt_tuned_roa": _cross(mfpt, dtp)}
    ct = ct_mfpt = None
    if not quick:
        ctp = ct_problem(p, paper.PHI0, n_steps=n_steps)
        ct = tune(ctp, iterations=CT_ITERATIONS, learning_rate=CT_LEARNING_RATE)
        checks["ct_lqr"] = gradient_check(ctp, ct.parameters_before)
        ctm = ct_mfpt_problem(p, paper.PHI0)
        ct_mfpt = tune(ctm, iterations=CT_MFPT_ITERATIONS, learning_rate=CT_LEARNING_RATE)
        checks["ct_mfpt_lqr"] = gradient_check(ctm, ct_mfpt.parameters_before)
        cross.update(ct_roa_tuned_mfpt=_cross(ct, ctm), ct_mfpt_tuned_roa=_cross(ct_mfpt, ctp))
    _figure(dt, ct, scan, bound, paper_measure, out / "tuning.png", mfpt=(mfpt, ct_mfpt))
    res = {
        "dt": dt, "ct": ct, "dt_mfpt": mfpt, "ct_mfpt": ct_mfpt, "cross_measures": cross,
        "dt_bound": {"y_hi": bound[0], "phi": bound[1]},
        "paper_K": {"K": paper.DT_GAIN_K, "interval": list(paper_measure.interval), "y_hi": paper_measure.value},
        "dt_scan": scan,
        "gradient_check": checks,
        "epsilon_roa_lqr": (ct.measure_before - dt.measure_before) if ct is not None else None,
        "epsilon_roa_tuned": (ct.measure_after - dt.measure_after) if ct is not None else None,
        "notes": NOTES + [
            f"Every DT gain obeys y_hi <= max over phi of the constant-phi roll-back limit (dt_bound = {bound[0]:.6f} "
            f"rad/s): the tuned K = {dt.parameters_after[0]:.4f} s reaches {dt.measure_after:.6f} rad/s. It trades "
            f"local convergence for it (closed-loop multiplier {dt.multiplier_after:.3f} instead of the DLQR's "
            f"{dt.multiplier_before:.3f}); beyond it a start is no longer recovered within N = {n_steps} steps.",
            f"Objective (b): at sigma = {math.degrees(MFPT_SIGMA_STAGE):g} deg the chain's MFPT of the DT loop grows as K "
            f"falls towards the edge of stability of the nominal cycle (A + B K -> +1), so the tuned gain "
            f"K = {mfpt.parameters_after[0]:.4f} s sits on the box |A + B K| <= 0.95 (MFPT {mfpt.measure_before:.3f} -> "
            f"{mfpt.measure_after:.3f} steps, {mfpt.verdict}). Without the box (tune --objective mfpt --unconstrained) "
            "the gain runs away to a destabilising value whose walks leave the nominal gait for a faster one at the "
            "torso clip (chain MFPT ~5e7 steps at K = -0.71 s): a different gait, so the box is the default. At "
            "sigma = 1 deg the DLQR gain is already at the surrogate's optimum (not better).",
        ] + ([] if ct is not None else ["quick run: the CT tunings (objectives (a) and (b)) run in the full stage only."]),
        "quick": bool(quick),
        "figures": ["tuning.png"],
    }
    res["seconds"] = time.perf_counter() - t0
    write_json(out / "tuning.json", res)
    return to_jsonable(res)
