"""Pictures of the metastability study (``rimless-jax metastability --plot``, the reproduce stage):
the quasi-stationary distribution of one run, and the MFPT against σ on a log axis."""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.analysis.metastability import MetastabilityResult  # noqa: E402

STYLE = {"none": dict(color="g", marker="o", label="open loop"), "dt": dict(color="r", marker="D", label="DT"),
         "ct": dict(color="b", marker="^", label="CT")}
"""Colour, marker and label of each controller (as Fig. 3's)."""


QSD_BINS = 80
"""The QSD is drawn as a histogram of about this many bins over the θ̇ mesh."""


def draw_qsd(ax, result: MetastabilityResult, **style) -> None:
    """The QSD's θ̇ marginal of one run (the chain's), with the start θ̇*(0) dotted.

    Drawn as a histogram over groups of mesh nodes: on the nodes themselves the chain's QSD is a
    comb where the map contracts strongly (the DT loop's θ̇ lives near the few values the slope
    bins allow; the comb's teeth move as the mesh is refined), which a density estimate should
    not show.

    Arguments:
        ax: the matplotlib axes.
        result: a run with the Markov chain (nothing is drawn without one).
        style: passed to ``ax.plot`` (colour, label).
    """
    m = result.markov
    if m is None:
        return
    g = max(1, len(m.qsd_theta_dot) // QSD_BINS)
    cut = len(m.qsd_theta_dot) // g * g
    x = m.qsd_theta_dot[:cut].reshape(-1, g).mean(axis=1)
    ax.plot(x, m.qsd_density[:cut].reshape(-1, g).mean(axis=1), drawstyle="steps-mid", **style)
    ax.axvline(result.theta_dot_star, color="k", ls=":", lw=0.8)
    ax.set_xlabel(r"$\dot\theta$ at $\theta = 0$ [rad/s]")
    ax.set_ylabel(r"QSD density [1/(rad/s)]")


def save_qsd_plot(path, result: MetastabilityResult) -> None:
    """Save the QSD of one run (``metastability --plot``), the MFPTs in the title.

    Arguments:
        path: the image file (format from the suffix).
        result: the run.
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    st = STYLE[result.controller]
    if result.markov is not None:
        draw_qsd(ax, result, color=st["color"], label=f"{st['label']}, QSD (Markov chain)")
        m = result.markov
        lo = m.qsd_theta_dot[np.argmax(m.qsd_density > 1e-6 * m.qsd_density.max())]
        ax.set_xlim(lo, 0.0)
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no Markov chain (Monte Carlo only): no QSD", ha="center", transform=ax.transAxes)
    parts = [f"{k} {v:.4g}" for k, v in result.report()["mfpt_steps"].items() if v is not None]
    ax.set_title(f"{st['label']} ({result.model}), σ = {math.degrees(result.sigma):.3g}°: MFPT " + ", ".join(parts)
                 + " steps", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mfpt_sweep_figure(results: Sequence[MetastabilityResult]):
    """MFPT against σ (log axis) per controller and model, with the QSDs of the chain.

    Left: the chain's MFPT from the nominal start (line), 1/(1 − λ₂) − 1 (dashed), Monte Carlo ±2
    standard errors (filled markers for the reduced model, hollow squares for the full model under
    PFL). Right, one panel per controller with a chain: the QSDs at its smallest, middle and
    largest σ (lighter for larger σ).

    Arguments:
        results: the runs (any mix of controllers, models and σ).

    Returns:
        The matplotlib figure.
    """
    groups: dict[tuple[str, str], list[MetastabilityResult]] = {}
    for r in results:
        groups.setdefault((r.controller, r.model), []).append(r)
    chains = [c for (c, model), rs in groups.items() if any(r.markov is not None for r in rs)]
    fig = plt.figure(figsize=(12, 5))
    grid = fig.add_gridspec(max(len(chains), 1), 2, width_ratios=(1.3, 1))
    ax = fig.add_subplot(grid[:, 0])
    panels = {c: fig.add_subplot(grid[i, 1]) for i, c in enumerate(chains)}
    for (ctrl, model), rs in groups.items():
        rs = sorted(rs, key=lambda r: r.sigma)
        st = STYLE[ctrl]
        full = model == "full"
        label = st["label"] + (" (full model, PFL)" if full else "")
        mk = [r for r in rs if r.markov is not None]
        if mk:
            s = [math.degrees(r.sigma) for r in mk]
            ax.plot(s, [r.markov.mfpt_steps for r in mk], "-", marker=".", color=st["color"], label=f"{label}: Markov chain")
            ax.plot(s, [r.markov.mfpt_eigen_steps for r in mk], ls="--", lw=0.8, color=st["color"])
            show = sorted({0, len(mk) // 2, len(mk) - 1})
            for n, i in enumerate(show):
                draw_qsd(panels[ctrl], mk[i], color=st["color"], alpha=1.0 - 0.6 * n / max(len(show) - 1, 1),
                         label=f"σ = {math.degrees(mk[i].sigma):.3g}°")
        mc = [r for r in rs if r.montecarlo is not None]
        marker = "s" if full else st["marker"]
        for r in mc:
            c = r.montecarlo
            ax.errorbar(math.degrees(r.sigma), c.mfpt_steps, yerr=2 * c.stderr, color=st["color"], marker=marker,
                        mfc="none" if (full or c.censored) else st["color"], ms=8 if full else 6, ls="none", capsize=3)
        if mc:
            ax.plot([], [], color=st["color"], marker=marker, mfc="none" if full else st["color"], ls="none",
                    label=f"{label}: Monte Carlo ({mc[0].montecarlo.walkers} walkers, ±2 s.e.)")
    ax.set_yscale("log")
    ax.set_xlabel(r"slope standard deviation $\sigma$ [deg]")
    ax.set_ylabel("mean first passage time [steps]")
    ax.set_title("Metastable walking on i.i.d. Gaussian slopes (dashed: 1/(1 − λ₂) − 1)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower left")
    lo = min(r.theta_dot_star for r in results) - 0.6
    for i, (ctrl, bx) in enumerate(panels.items()):
        bx.set_xlim(lo, min(0.0, lo + 1.2))
        bx.legend(fontsize=6, title=f"{STYLE[ctrl]['label']}: QSD", title_fontsize=7, loc="upper left")
        if i < len(panels) - 1:
            bx.set_xlabel("")
    fig.tight_layout()
    return fig
