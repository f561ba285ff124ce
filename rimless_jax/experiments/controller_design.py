"""Controller design (paper §3.1–3.2, §4.1–4.2): Table 2, the DLQR gain K, Fig. 2.

``run(out_dir, quick)`` fits eq. (6) over the paper's sampling box and smaller boxes
(how the coefficients depend on the range), compares the fitted linear model with the
autodiff linearisation, interprets the paper's K (``model.paper.DT_GAIN_K``), designs the CT
transverse LQR and draws the Fig. 2 analogue. Designs are at the paper's φ0 on level ground
(Table 2 and Figs. 2–3 are at that angle; the eq. 13 nominal gait is the ``gait`` stage's).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rimless_jax.control.ct import CTTorso, design_ct, linear_multiplier  # noqa: E402
from rimless_jax.control.dt import DT_FIT_SAMPLES, DT_FIT_SEED, design_dt, dlqr_scalar  # noqa: E402
from rimless_jax.control.fit import fit_poincare_map, sample_section  # noqa: E402
from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.model import WheelParams, paper  # noqa: E402
from rimless_jax.poincare import find_limit_cycle  # noqa: E402
from rimless_jax.simulate import ReducedSystem  # noqa: E402


def _fit_summary(fit):
    return {"coefficients": fit.table(), "rms": fit.rms, "max_abs": fit.max_abs, "n_used": fit.n_used,
            "n_total": fit.n_total}


def run(out_dir, quick: bool = False) -> dict:
    t0 = time.time()
    out_dir = Path(out_dir)
    p = WheelParams()
    phi0 = paper.PHI0
    n = 2000 if quick else 8000  # samples of the range-dependence fits below
    # the one DT design every caller uses (roa, simulate, closed-loop stage): its defaults
    dt = design_dt(p, phi0, n_check=0 if quick else 16)
    thd = float(dt.theta_dot_star)
    # range dependence: boxes around the fixed point, shrinking to the paper's full box
    pa = p
    ranges = {}
    for frac in ((1.0, 0.25, 0.05) if quick else (1.0, 0.5, 0.25, 0.1, 0.02)):
        if frac == 1.0:
            tr, pr = (-math.pi, 0.0), (0.0, math.pi / 2)
        else:
            tr = (thd - frac * math.pi / 2, min(thd + frac * math.pi / 2, -1e-3))
            pr = (max(phi0 - frac * math.pi / 4, 1e-3), phi0 + frac * math.pi / 4)
        s = sample_section(pa, tr, pr, n, 1)
        f1, f2 = (fit_poincare_map(*s, d, thd, phi0) for d in (1, 2))
        ranges[f"{frac:g}"] = {"theta_dot_range": tr, "phi_range": pr, "fit1": _fit_summary(f1),
                               "fit2": _fit_summary(f2),
                               "A_err": f1.coefficient(1, 0) - float(dt.A_true),
                               "B_err": f1.coefficient(0, 1) - float(dt.B_true)}
    # what the paper's K implies: DLQR on its own Table-2 linear part
    A_, B_, K_ = paper.TABLE_2["a_10"], paper.TABLE_2["a_01"], paper.DT_GAIN_K
    Kp, Pp = dlqr_scalar(A_, B_, 1.0, 1.0)
    paper_k = {
        "dlqr_on_table2_QR1_u_eq_plus_K_y": Kp,
        "matlab_convention_K": -Kp,
        "paper_K": K_,
        "closed_loop_table2_if_phi_ref_plus_K": A_ + B_ * K_,
        "closed_loop_table2_if_u_minus_K": A_ - B_ * K_,
        "closed_loop_true_if_phi_ref_plus_K": float(dt.A_true + dt.B_true * K_),
        "closed_loop_true_if_u_minus_K": float(dt.A_true - dt.B_true * K_),
    }
    ct = design_ct(p, phi0)
    cl_lin = float(linear_multiplier(ct, True))
    ol_lin = float(linear_multiplier(ct, False))
    res = {
        "phi0": phi0, "theta_dot_star": thd,
        "table2": {"fit1": _fit_summary(dt.fit1), "fit2": _fit_summary(dt.fit2), "paper": paper.TABLE_2},
        "A_fit": float(dt.A), "B_fit": float(dt.B), "A_true": float(dt.A_true), "B_true": float(dt.B_true),
        "linearisation": "integrated", "n_samples": DT_FIT_SAMPLES, "seed": DT_FIT_SEED,
        "integrated_vs_exact_map": dt.integrated_vs_exact,
        "K": float(dt.K), "p": float(dt.p), "dt_closed_loop_multiplier_model": float(dt.closed_loop_multiplier_fit),
        "dt_closed_loop_multiplier_true": float(dt.closed_loop_multiplier_true),
        "closed_loop_polynomial_fit2": dt.closed_loop_polynomial(dt.fit2).tolist(),
        "range_dependence": ranges, "paper_K_interpretation": paper_k,
        "ct": {"Q": ct.Q, "R": ct.R, "riccati_periods": ct.periods, "jump_F": float(ct.jump),
               "k_range": [float(np.min(ct.k)), float(np.max(ct.k))], "k_at_0": float(ct.k_at(0.0)),
               "p_range": [float(np.min(ct.p)), float(np.max(ct.p))],
               "linear_multiplier_open_loop": ol_lin, "linear_multiplier_closed_loop": cl_lin},
    }
    if not quick:
        cyc = find_limit_cycle(ReducedSystem(ct.params, CTTorso(ct)), y_guess=jnp.asarray(thd))
        res["ct"]["reduced_closed_loop_multiplier_newton"] = float(jnp.real(cyc.multipliers[0]))
        res["ct"]["reduced_closed_loop_theta_dot"] = float(cyc.theta_dot)
    _figure(out_dir / "fig2_ct_design.png", ct)
    res["seconds"] = time.time() - t0
    write_json(out_dir / "controller_design.json", res)
    return res


def _figure(path, ct):
    th = np.asarray(ct.theta)
    fig, ax = plt.subplots(2, 2, figsize=(8, 6))
    for a_, y, lab in ((ax[0, 0], ct.a, r"$a(\theta)$ [1/s]"), (ax[0, 1], ct.b, r"$b(\theta)$ [rad/s$^2$/rad]"),
                       (ax[1, 0], ct.k, r"$k(\theta)$ [s]")):
        a_.plot(th, np.asarray(y), "b-")
        a_.set_xlabel(r"$\theta$ [rad]")
        a_.set_ylabel(lab)
        a_.grid(alpha=0.3)
    T, V = np.meshgrid(np.linspace(th[0], th[-1], 81), np.linspace(-2.5, 0.0, 81))
    pol = CTTorso(ct)  # the clipped reference the policy applies, in (γ, π/2 + γ)
    ref = jax.jit(jax.vmap(lambda t, v: pol(jnp.stack([t, v]), None)))(T.ravel(), V.ravel())
    cs = ax[1, 1].contourf(T, V, np.degrees(np.asarray(ref)).reshape(T.shape), levels=20, cmap="viridis")
    ax[1, 1].plot(th, np.asarray(ct.theta_dot_star), "w--", lw=1.5, label=r"nominal $\dot\theta^*(\theta)$")
    fig.colorbar(cs, ax=ax[1, 1], label=r"$\varphi_{ref}$ [deg]")
    ax[1, 1].set_xlabel(r"$\theta$ [rad]")
    ax[1, 1].set_ylabel(r"$\dot\theta$ [rad/s]")
    ax[1, 1].legend(loc="lower right", fontsize=7)
    fig.suptitle(r"CT controller: transverse linearisation and LQR gain ($\varphi_0$ = %.2f°)" % math.degrees(float(ct.phi0)))
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
