"""Paper Fig. 4 / thesis Fig. 4.4: regions of attraction of the DT and CT controllers.

``run(out_dir, quick) -> dict`` (a stage of ``rimless-jax reproduce``) writes ``roa.png``
(left: ROA against θ, SOS and empirical overlaid, in absolute θ̇; right: steps to failure of
the DT loop over (θ, θ̇)) and ``roa.json``, both atomically (tmp + ``os.replace``).
``python experiments/roa.py [--quick] [--out DIR]`` is the command-line caller.

ε_ROA is CT minus DT of the upper SOS bound at θ = 0 (the direction the paper discusses:
starting with too large a wheel velocity against the walking direction); the paper reports
``model.paper.EPSILON_ROA``. See the JSON's ``notes`` for why our numbers differ.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.analysis.empirical import ClosedFormEngine, steps_map  # noqa: E402
from rimless_jax.analysis.study import CTSummary, StudySummary, study  # noqa: E402
from rimless_jax.results import to_jsonable  # noqa: E402
from rimless_jax.control import DTTorso  # noqa: E402
from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.model import WheelParams, paper  # noqa: E402

NOTES = [
    f"Our nominal gait at phi0 = {paper.PHI0_DEG} deg on level ground has theta_dot* = -1.074 rad/s "
    f"(paper: {paper.THETA_DOT_STAR}; "
    "the paper's value needs slope ~ -0.416 deg in this model), so all intervals are in a different place.",
    "The paper's DT SOS uses its degree-2 least-squares fit of the map over a wide sample range; that "
    "fit misses the stall/backward-roll failure (a non-polynomial edge of the map's domain), so its "
    "level set is far larger than the true ROA and fails the soundness check. The same holds for the "
    "Taylor expansion of the exact map beyond its radius of convergence.",
    "CT 'sos' are per-section slice estimates: each proves only V-dot < 0 on |y| < sqrt(rho_i/p(theta_i)) "
    "for the Taylor model (in y) of the reduced flow's V-dot at that section, with the unclipped law "
    "phi0 + k y. That is not an invariant tube over theta, nothing between sections, not the impact step "
    "V(x+) <= V(x-), not the clipped law CTTorso runs, so not recovery of the hybrid system.",
    "CT 'sos_tube' is one level rho_tube over all sections (closer to thesis Thm 2.3.1's single compact "
    "D = {V <= rho}): min_i rho_i, capped so the phi clip is inactive (|y| < dist(phi0, clip)/|k|) and "
    "theta_dot < 0, and so that the exact reduced impact at the closed-loop phi maps the pre-impact slice "
    "|y| < sqrt(rho/p(-alpha)) into p(+alpha) x_perp+^2 < rho (checked on a dense 1-D grid, not proven). "
    "Interval per section: +-sqrt(rho_tube/p(theta_i)); sound_tube compares it with the samples.",
    "Each SOS level is reported as rho = min(rho_SDP, rho*), rho* from the real roots of dV (in one "
    "variable the roots are themselves a proof); status 'unverified' when rho_SDP > rho*(1 + 1e-6). "
    "sos_rho_sdp keeps the SDP value; sos_exactness_max_abs compares it with rho*.",
    "Intervals capped to the model's domain (sos_in_domain: DT where one step walks, CT theta_dot < 0) "
    "are reported beside.",
    "Eq. 12 as printed is infeasible (it equals -rho at y = 0); we use y^2 (V - rho) + lambda dV SOS.",
]


def _array(intervals) -> np.ndarray:
    """(S, 2) float array of a summary's intervals, NaN for an open (``None``) end."""
    return np.array([[np.nan if v is None else v for v in iv] for iv in intervals], float)


def _figure(res: StudySummary, dmap: dict, path: Path) -> None:
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8))
    ol = res.open_loop
    for r, colour, label in ((res.ct, "tab:blue", "CT"), (res.dt, "tab:red", "DT")):
        if r is None:
            continue
        th, star = np.asarray(r.theta), np.asarray(r.theta_dot_star)
        sos = _array(r.sos)
        emp = _array(r.empirical)
        if len(th) > 1:
            ax.fill_between(th, star + sos[:, 0], star + sos[:, 1], color=colour, alpha=0.2,
                            label=f"{label} SOS (per-section slices)")
            if isinstance(r, CTSummary):
                tb = _array(r.sos_tube)
                ax.plot(th, star + tb[:, 1], "-.", color=colour, lw=1.2, label=f"{label} SOS tube (one rho)")
                ax.plot(th, star + tb[:, 0], "-.", color=colour, lw=1.2)
            ax.plot(th, star + emp[:, 1], "-", color=colour, lw=1.5, label=f"{label} empirical")
            ax.plot(th, star + emp[:, 0], "--", color=colour, lw=1.0,
                    label=f"{label} empirical lower end (dashed: grid edge, still recovering)")
        else:
            ax.errorbar(th, star + sos.mean(1), yerr=np.abs(np.diff(sos, axis=1)).ravel() / 2, fmt="D",
                        color=colour, capsize=6, label=f"{label} SOS (degree-2 fit)")
            ax.plot(np.repeat(th, 2), star + emp[0], "s", mfc="none", color=colour, ms=9,
                    label=f"{label} empirical ends")
    if ol is not None:
        th, star = np.asarray(ol.theta), np.asarray(ol.theta_dot_star)
        e = _array(ol.empirical)
        ax.plot(th, star + e[:, 1], "k:", lw=1, label="open loop empirical")
        ax.plot(th, star + e[:, 0], "k:", lw=1)
        ax.plot(th, star, "k-", lw=0.8, label=r"$\dot\theta^*(\theta)$")
    ax.axhline(0, color="grey", lw=0.5)
    eps = res.epsilon_roa
    ax.set_title(r"ROA vs section; $\varepsilon_{ROA}$ = " + (f"{eps:.3f}" if eps is not None else "n/a")
                 + f" rad/s (paper {paper.EPSILON_ROA})", fontsize=10)
    ax.set_xlabel(r"$\theta$ [rad]")
    ax.set_ylabel(r"$\dot\theta$ [rad/s]")
    lo = min(np.nanmin(np.asarray(r.theta_dot_star)) for r in (res.dt, res.ct) if r is not None) - 3.5
    ax.set_ylim(lo, 3.5)  # the DT fit's SOS bar (about ±7.8 rad/s) runs off the axes: see the JSON
    ax.legend(fontsize=6.5, loc="lower left", framealpha=0.6)
    im = bx.pcolormesh(dmap["theta"], dmap["theta_dot"], np.asarray(dmap["steps"]).T, shading="nearest", cmap="viridis")
    fig.colorbar(im, ax=bx, label="steps to failure")
    bx.contour(dmap["theta"], dmap["theta_dot"], np.asarray(dmap["recovered"]).T.astype(float), [0.5], colors="w")
    bx.set_title(f"DT closed loop (reduced, exact): steps to failure / {dmap['n_steps']}; white: recovered", fontsize=10)
    bx.set_xlabel(r"$\theta$ [rad]")
    bx.set_ylabel(r"$\dot\theta$ [rad/s]")
    fig.tight_layout()
    save_figure(fig, path)


def _dt_map(design, quick: bool, n_steps: int) -> dict:
    """Steps to failure of the DT loop on a (θ, θ̇) grid (closed-form engine: exact, cheap)."""
    eng = ClosedFormEngine(design.params, DTTorso(design), design.theta_dot_star, jnp.asarray(0.05), n_steps)
    a = float(design.params.alpha)
    th = np.linspace(-a, a, 41 if quick else 161)
    thd = np.linspace(-5.0, 2.5, 61 if quick else 301)
    steps, rec = steps_map(eng, th, thd, progress=False)
    return {"theta": th, "theta_dot": thd, "steps": steps, "recovered": rec, "n_steps": n_steps}


def run(out_dir, quick: bool = False) -> dict:
    """Compute Fig. 4 (quick: 5 sections, 21 samples; full: 15 sections, 61 samples)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kw = dict(n_sections=5, n_samples=21, n_steps=15, n_bisect=8) if quick else \
        dict(n_sections=15, n_samples=61, n_steps=25, n_bisect=12)
    raw = study(WheelParams(), paper.PHI0, progress=False, full_model=not quick, **kw)
    s, dt, ct = raw.summary, raw.summary.dt, raw.summary.ct
    dmap = _dt_map(raw.designs["dt"], quick, kw["n_steps"])
    _figure(s, dmap, out / "roa.png")
    seconds = time.perf_counter() - t0
    write_json(out / "roa.json", {
        **s.report(), "seconds": seconds,
        "dt_map": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dmap.items()},
        "notes": NOTES, "quick": bool(quick),
    })
    i0 = ct.theta.index(0.0)
    rho = [(a, b) for r in (dt, ct)
           for a, b in zip(np.atleast_1d(r.sos_rho_sdp), np.atleast_1d(r.sos_exact_rho))
           if a is not None and b is not None]
    return to_jsonable({
        "sos_exactness_max_abs": max((abs(a - b) for a, b in rho), default=None),
        "soundness_violations": {"dt": len(dt.violations), "ct": len(ct.violations)},
        "soundness_violations_ct_tube": ct.n_violations_tube,
        "epsilon_roa": s.epsilon_roa,
        "epsilon_roa_in_domain": s.epsilon_roa_in_domain,
        "epsilon_roa_empirical": s.epsilon_roa_empirical,
        "paper_epsilon_roa": paper.EPSILON_ROA,
        "dt_sos_theta0": dt.sos[0],
        "dt_sos_taylor_theta0": dt.sos_taylor[0],
        "dt_empirical_theta0": dt.empirical[0],
        "ct_sos_theta0": ct.sos[i0],
        "ct_empirical_theta0": ct.empirical[i0],
        "ct_sos_tube_theta0": ct.sos_tube[i0],
        "ct_tube_rho": ct.sos_tube_rho,
        "ct_tube_caps": ct.sos_tube_caps,
        "ct_tube_sound": ct.sound_tube,
        "dt_sos_sound": dt.sos_sound,
        "dt_certified_theta0": dt.certified[0],
        "dt_certified_sound": dt.sound[0],
        "dt_certified_fraction_of_true_upper": dt.certified_fraction_of_true_upper[0],
        "dt_exact_theta0": dt.exact[0],
        "ct_sound": ct.sound,
        "dt_sound_in_domain": dt.sound_in_domain,
        "ct_sound_in_domain": ct.sound_in_domain,
        "ct_max_relative_truncation_error": max(ct.relative_truncation_error),
        "full_model": s.full_model,
        "seconds": seconds,
        "figures": ["roa.png"],
        "notes": NOTES,
    })
