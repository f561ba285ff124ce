"""Fig. 4 (``reproduce`` stage ``roa``, ``experiments/roa.py``): regions of attraction of the DT and CT
loops, the certified and sampled-sound estimates against the empirical ones.

The study's intervals are of y = θ̇ − θ̇*(θ) (:mod:`rimless_jax.analysis.study`); every panel draws
absolute θ̇ = θ̇*(θ) + y [rad/s]. Panels of :func:`roa_figure`:

* **DT, section θ = 0** (the DT study's only section): the exact ROA (closed form, ends bisected;
  ``DTSummary.exact``), the validated interval (``certified``: proven by ball arithmetic on the true
  map, the rest state θ̇ = 0 excluded), the empirical interval (``empirical``), and, faint, the two
  SOS estimates of polynomial models of the map (``sos``: the paper's degree-2 fit, ``sos_taylor``),
  labelled as unsound diagnostics. An end the study reports as ``None`` is unbounded and is drawn
  to the axis edge with an arrow; an end at the sample grid's edge (``*_open_ends``: no failure found on
  that side, so the true end lies further out) gets a black tick.
* **CT, per section θ_i**: the empirical band, the single-level SOS tube (``sos_tube``: sound by the
  sampled check, not proven, so never called certified), the per-section slices (``sos``) faint as an
  unsound diagnostic, the open loop φ ≡ φ0 for contrast, and θ̇*(θ).
* **DT over (θ, θ̇)**: a two-colour map of recovered against failed starts (:class:`StepsMap`), with
  the validated interval at θ = 0 on top; the failed starts' steps to failure (median, max) in its
  legend (nearly all fall in their first step, so a colour scale of them would be one flat colour).

Every legend lies outside its axes; save with ``bbox_inches="tight"`` so they are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from rimless_jax.analysis.study import StudySummary  # noqa: E402

__all__ = ["MAP_COLOURS", "StepsMap", "absolute_intervals", "roa_figure"]

MAP_COLOURS = ("#f4a582", "#92c5de")
"""(failed, recovered) cells of the two-colour map: light orange and light blue (readable in grey
and for red–green colour blindness; dark overlays stay visible on both)."""

DT_COLOUR, CT_COLOUR = "tab:red", "tab:blue"
"""As Fig. 3 (``plotting.metastability.STYLE``)."""

LEGEND = dict(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.17), borderaxespad=0.0, frameon=False)
"""Every legend: below its axes, outside them (below the tick and axis labels)."""

DIAGNOSTIC = "unsound diagnostic (not certified)"
"""The label suffix of every estimate the sampled check refutes or that proves only a model's decrease."""


@dataclass(frozen=True)
class StepsMap:
    """Closed-loop runs of the DT loop from a (θ, θ̇) grid (``analysis.empirical.steps_map``)."""

    theta: np.ndarray
    """(T,) wheel angles θ of the starts [rad]."""
    theta_dot: np.ndarray
    """(D,) absolute angular rates θ̇ of the starts [rad/s]."""
    steps: np.ndarray
    """(T, D) steps walked before the first failure (``n_steps`` when none)."""
    recovered: np.ndarray
    """(T, D) bool: walked every step and |θ̇_N − θ̇*(0)| ≤ ``conv_tol``."""
    n_steps: int
    """Steps per run."""
    conv_tol: float
    """Convergence tolerance of a recovered run [rad/s]."""


def absolute_intervals(intervals, theta_dot_star) -> np.ndarray:
    """Intervals of y per section as absolute θ̇: θ̇*(θ_i) + [lo_i, hi_i].

    Arguments:
        intervals: S intervals ``[lo, hi]`` of y [rad/s]; ``None`` (or NaN) for an unbounded end.
        theta_dot_star: θ̇*(θ_i) of the S sections [rad/s].

    Returns:
        (S, 2) float array [rad/s], NaN where the end is unbounded.
    """
    y = np.array([[np.nan if v is None else float(v) for v in iv] for iv in intervals], float).reshape(-1, 2)
    return y + np.asarray(theta_dot_star, float)[:, None]


def _limits(summary: StudySummary) -> tuple[float, float]:
    """A θ̇ range [rad/s] holding every finite end of the intervals that are not diagnostics."""
    ends = []
    for r, names in ((summary.dt, ("exact", "certified", "empirical")),
                     (summary.ct, ("empirical", "sos_tube")), (summary.open_loop, ("empirical",))):
        if r is not None:
            ends += [absolute_intervals(getattr(r, n), r.theta_dot_star).ravel() for n in names]
            ends.append(np.asarray(r.theta_dot_star, float))
    v = np.concatenate(ends + [np.zeros(1)])
    v = v[np.isfinite(v)]
    pad = 0.08 * (v.max() - v.min())
    return float(v.min() - pad), float(v.max() + pad)


def _bar(ax, x: float, lo: float, hi: float, ylim, *, width: float, gid: str, arrow: str, note_clip: bool = False,
         **style):
    """A vertical interval bar [lo, hi] at x; an unbounded (NaN) or off-axes end runs to the axis edge
    and gets an arrow of colour ``arrow`` ("unbounded", or the end's value when ``note_clip``)."""
    a, b = (ylim[0] if not np.isfinite(lo) else max(lo, ylim[0]), ylim[1] if not np.isfinite(hi) else min(hi, ylim[1]))
    bar = ax.bar(x, b - a, bottom=a, width=width, gid=gid, **style)
    for end, edge, marker, va in ((lo, ylim[0], "v", "bottom"), (hi, ylim[1], "^", "top")):
        if np.isfinite(end) and ylim[0] <= end <= ylim[1]:
            continue
        ax.plot(x, edge, marker=marker, color=arrow, ms=7, clip_on=False, zorder=5)
        text = "unbounded" if not np.isfinite(end) else (f"to {end:.2f}" if note_clip else "")
        if text:
            ax.annotate(text, (x, edge), xytext=(0, 9 if va == "bottom" else -9), textcoords="offset points",
                        ha="center", va=va, fontsize=6.5, color="k", zorder=6,
                        bbox=dict(boxstyle="round,pad=0.15", fc="w", ec="none", alpha=0.85))
    return bar


def _dt_panel(ax, summary: StudySummary, ylim) -> None:
    dt = summary.dt
    star = float(dt.theta_dot_star[0])
    rows = [
        ("exact", "exact ROA (closed form, ends bisected)", dict(color="0.55", edgecolor="k", alpha=0.6)),
        ("certified", "certified: validated interval (ball arithmetic on the true map)" if dt.sound[0]
         else "validated interval: UNSOUND against the exact ROA", dict(color=DT_COLOUR, edgecolor="k", alpha=0.9)),
        ("empirical", f"empirical ({dt.n_samples} runs of {summary.n_steps} steps)",
         dict(color="none", edgecolor=DT_COLOUR, hatch="///", lw=1.2)),
        ("sos", "SOS of the degree-2 fit: " + DIAGNOSTIC, dict(color=DT_COLOUR, alpha=0.15, edgecolor="none")),
        ("sos_taylor", "SOS of the Taylor map: " + DIAGNOSTIC, dict(color=DT_COLOUR, alpha=0.15, edgecolor="none")),
    ]
    ticks = ["exact", "certified", "empirical", "SOS fit\n(diag.)", "SOS Taylor\n(diag.)"]
    handles = []
    for i, (name, label, style) in enumerate(rows):
        lo, hi = absolute_intervals(getattr(dt, name), dt.theta_dot_star)[0]
        handles.append(_bar(ax, i, lo, hi, ylim, width=0.6, gid=f"dt-{name}",
                            arrow="k" if name == "exact" else DT_COLOUR, note_clip=name.startswith("sos"),
                            label=label, **style))
    for i, name in ((0, "exact"), (2, "empirical")):
        ends = absolute_intervals(getattr(dt, name), dt.theta_dot_star)[0]
        for end, is_open in zip(ends, getattr(dt, name + "_open_ends")[0]):
            if is_open:
                ax.plot(i, end, marker="_", color="k", ms=16, mew=2)
    handles += ax.plot([], [], marker="_", color="k", ms=12, mew=2, ls="none",
                       label="end at the sample grid's edge (still recovering)")
    excl = [star + e for e in dt.certified_excluded[0]]
    if excl:
        handles += ax.plot(np.ones(len(excl)), excl, "X", mfc="w", mec="k", ms=8, ls="none",
                           label=r"excluded from the certificate: rest state $\dot\theta = 0$")
    handles.append(ax.axhline(star, color="k", lw=0.8, label=rf"$\dot\theta^*(0)$ = {star:.3f} rad/s"))
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xticks(range(len(ticks)), ticks, fontsize=7.5)
    ax.set_xlim(-0.6, len(ticks) - 0.4)
    frac = dt.certified_fraction_of_true_upper[0]
    ax.set_title(r"DT, section $\theta = 0$" + (f"\ncertified / exact upper end = {frac:.9f}"
                                                if np.isfinite(frac) else ""), fontsize=9)
    ax.set_ylabel(r"$\dot\theta$ at the section [rad/s]")
    ax.legend(handles=handles, **LEGEND)


def _ct_panel(ax, summary: StudySummary, ylim) -> None:
    ct, ol = summary.ct, summary.open_loop
    th, star = np.asarray(ct.theta, float), np.asarray(ct.theta_dot_star, float)
    emp = absolute_intervals(ct.empirical, star)
    ax.fill_between(th, emp[:, 0], emp[:, 1], color=CT_COLOUR, alpha=0.18, lw=0, gid="ct-empirical",
                    label=f"empirical ({ct.n_samples} integrated runs of {summary.n_steps} steps)")
    ax.plot(th, emp[:, 1], "-", color=CT_COLOUR, lw=1.2)
    ax.plot(th, emp[:, 0], "-", color=CT_COLOUR, lw=1.2)
    opened = np.asarray(ct.empirical_open_ends, bool)
    if opened.any():
        ax.plot(np.r_[th[opened[:, 0]], th[opened[:, 1]]], np.r_[emp[opened[:, 0], 0], emp[opened[:, 1], 1]],
                "_", color="k", ms=12, mew=2, ls="none", label="end at the sample grid's edge (still recovering)")
    tube = absolute_intervals(ct.sos_tube, star)
    label = ("SOS tube, one level (sampled-sound, not certified)" if ct.sound_tube
             else f"SOS tube, one level: UNSOUND ({ct.n_violations_tube} sampled failures inside)")
    ax.fill_between(th, tube[:, 0], tube[:, 1], color=CT_COLOUR, alpha=0.55, lw=1.0, edgecolor="navy",
                    gid="ct-sos-tube", label=label)
    sl = absolute_intervals(ct.sos, star)
    ax.plot(th, sl[:, 1], ":", color=CT_COLOUR, lw=0.9, alpha=0.6, gid="ct-sos",
            label="per-section SOS slices: " + DIAGNOSTIC)
    ax.plot(th, sl[:, 0], ":", color=CT_COLOUR, lw=0.9, alpha=0.6)
    if ol is not None:
        e = absolute_intervals(ol.empirical, ol.theta_dot_star)
        ax.plot(ol.theta, e[:, 1], "--", color="0.35", lw=0.8, label=r"open loop $\varphi \equiv \varphi_0$, empirical")
        ax.plot(ol.theta, e[:, 0], "--", color="0.35", lw=0.8)
    ax.plot(th, star, "k.-", lw=0.8, label=r"$\dot\theta^*(\theta)$ (CT cycle)")
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xlabel(r"section $\theta$ [rad]")
    ax.set_ylabel(r"$\dot\theta$ at the section [rad/s]")
    cert = ct.certified
    if cert is not None:
        i0 = ct.theta.index(0.0)
        rows = np.array([[np.nan if v is None else v for v in r] for r in cert], dtype=float)
        ok = np.isfinite(rows).all(axis=1)
        if ok.any():
            mid, half = star[ok] + rows[ok].mean(axis=1), (rows[ok, 1] - rows[ok, 0]) / 2
            unsound = not all(ct.sound[i] for i in np.flatnonzero(ok))
            ax.errorbar(th[ok], mid, yerr=[half], fmt="none", ecolor="darkgreen", elinewidth=3, capsize=5,
                        gid="ct-certified",
                        label=(r"certified (ball arithmetic on the true loop, $\dot\theta_0 < 0$): at $\theta = 0$"
                               "\n" r"a cover, elsewhere the starts proven to reach it" if not unsound else
                               "certified: UNSOUND against the samples at some section"))
        frac = ct.certified_fraction_of_empirical_upper[i0]
        title = (f"CT, {len(th)} sections; certified at {int(ok.sum())} (θ = 0: upper end {frac:.3f} of the "
                 "empirical one); the tube is sampled-sound only" if frac is not None and np.isfinite(frac) else
                 f"CT, {len(th)} sections: no certified set (the tube is sampled-sound only)")
    else:
        title = f"CT, {len(th)} sections: certificate not run (--certify-ct); the tube is sampled-sound only"
    ax.set_title(title, fontsize=9)
    if len(th) <= 9:  # one tick per section while they fit; beyond, the θ̇* dots mark the sections
        ax.set_xticks(th, [f"{t:.3f}" for t in th], fontsize=7.5)
    ax.legend(**LEGEND)


def _map_panel(ax, summary: StudySummary, dmap: StepsMap) -> None:
    rec = np.asarray(dmap.recovered, bool)
    ax.pcolormesh(dmap.theta, dmap.theta_dot, rec.T.astype(int), shading="nearest", cmap=ListedColormap(MAP_COLOURS),
                  vmin=-0.5, vmax=1.5, gid="dt-map", rasterized=True)
    # steps to failure as numbers, not a third colour: almost every failed start falls in its first
    # steps, so a colour scale of them is one flat colour (the two-colour map is the readable picture)
    failed = np.asarray(dmap.steps)[~rec]
    walked = ("" if not failed.size else "; every one fell in its first step" if failed.max() == 0
              else f"; steps walked before failing: median {np.median(failed):g}, max {failed.max():g}")
    handles = [Patch(color=MAP_COLOURS[1], label=f"recovered: walked {dmap.n_steps} steps and\n"
                     rf"$|\dot\theta_N - \dot\theta^*(0)| \leq$ {dmap.conv_tol:g} rad/s"),
               Patch(color=MAP_COLOURS[0], label=f"failed: fell (stall, roll-back, torso limit)\nor not converged in "
                     f"{dmap.n_steps} steps ({failed.size} of {rec.size} starts{walked})")]
    dt = summary.dt
    if dt is not None:
        star = float(dt.theta_dot_star[0])
        lo, hi = absolute_intervals(dt.certified, dt.theta_dot_star)[0]
        lo = dmap.theta_dot[0] if not np.isfinite(lo) else lo  # unbounded below: to the grid's edge
        (line,) = ax.plot([0.0, 0.0], [lo, hi], "k-", lw=3, gid="dt-map-certified",
                          label=r"DT certified interval at $\theta = 0$ (sound against the exact ROA)" if dt.sound[0]
                          else r"DT validated interval at $\theta = 0$ (UNSOUND)")
        (pt,) = ax.plot([0.0], [star], "o", mfc="w", mec="k", ls="none", label=r"$\dot\theta^*(0)$")
        handles += [line, pt]
        excl = [star + e for e in dt.certified_excluded[0]]
        if excl:
            (x,) = ax.plot(np.zeros(len(excl)), excl, "X", mfc="w", mec="k", ms=8, ls="none",
                           label=r"excluded: rest state $\dot\theta = 0$ (stalls)")
            handles.append(x)
    ax.set_xlabel(r"$\theta$ at the start [rad]")
    ax.set_ylabel(r"$\dot\theta$ at the start [rad/s]")
    ax.set_title(f"DT closed loop (reduced, exact closed form):\n{dmap.n_steps}-step runs from a "
                 f"{len(dmap.theta)} × {len(dmap.theta_dot)} grid of (θ, θ̇)", fontsize=9)
    ax.legend(handles=handles, **LEGEND)


def _fmt(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.3f}"


def roa_figure(summary: StudySummary, dmap: StepsMap):
    """Fig. 4: the DT and CT regions of attraction, certified against empirical, and the DT map.

    Left to right: DT at θ = 0 and CT per section (absolute θ̇, one y-axis), then the DT loop's
    recovered/failed map over (θ, θ̇) (the failed starts' steps to failure summarised in its legend).
    A loop the study did not run leaves its panel with a note. The suptitle gives ε_ROA (CT minus
    DT upper end at θ = 0) three ways: empirical, certified (only when both loops have a sound
    certificate), and the paper's method (SOS, not certified).

    Arguments:
        summary: the ROA study (``analysis.study.study(...).summary``).
        dmap: the DT loop's runs over a (θ, θ̇) grid.

    Returns:
        The matplotlib figure (legends outside the axes: save with ``bbox_inches="tight"``).
    """
    fig = plt.figure(figsize=(17, 7), layout="constrained")
    ax_dt, ax_ct, ax_map = fig.subplots(1, 3, width_ratios=(1, 1.45, 1.15))
    ax_ct.sharey(ax_dt)
    ylim = _limits(summary)
    ax_dt.set_ylim(*ylim)
    for ax, part, draw in ((ax_dt, summary.dt, _dt_panel), (ax_ct, summary.ct, _ct_panel)):
        if part is None:
            ax.text(0.5, 0.5, "not run", ha="center", transform=ax.transAxes)
        else:
            draw(ax, summary, ylim)
    _map_panel(ax_map, summary, dmap)
    fig.suptitle(r"Regions of attraction (Fig. 4).  $\varepsilon_{ROA}$ = CT $-$ DT upper end at $\theta = 0$ [rad/s]:"
                 "\n"
                 f"empirical {_fmt(summary.epsilon_roa_empirical)}, certified {_fmt(summary.epsilon_roa_certified)}"
                 f" (needs both loops certified), paper's method (SOS, not certified) {_fmt(summary.epsilon_roa)}; "
                 f"paper {summary.paper_epsilon_roa}", fontsize=10)
    return fig
