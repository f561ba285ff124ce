"""The full model's empirical region of attraction under PFL (issue 12 item 4): 2-D slices.

One row per controller (DT, CT), two panels per row: the (φ, θ̇) plane at φ̇ = φ̇* and the
(θ̇, φ̇) plane at φ = φ* (:func:`rimless_jax.analysis.full_roa.full_model_roa_slices`), each a
two-colour map of recovered against failed starts (the colours of ``plotting.roa``), the cycle y*
marked, the line θ̇ = 0 (right of it the start rolls back first), legends below the axes; where a
proven ellipsoid is given (``analysis.validated_full``, DT), its section by the panel's plane is
drawn (green outline: every start inside is proven to recover). Save with ``bbox_inches="tight"`` so the legends are kept.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from rimless_jax.analysis.full_roa import FullROASlice  # noqa: E402
from rimless_jax.plotting.roa import LEGEND, MAP_COLOURS  # noqa: E402

__all__ = ["certified_section", "full_roa_figure", "save_full_roa_figure"]

LABELS = {"phi": r"$\varphi$ [rad]", "theta_dot": r"$\dot\theta$ [rad/s]", "phi_dot": r"$\dot\varphi$ [rad/s]"}
SYMBOLS = {"phi": r"\varphi", "theta_dot": r"\dot\theta", "phi_dot": r"\dot\varphi"}
INDEX = {"phi": 0, "theta_dot": 1, "phi_dot": 2}


def certified_section(cert, axes: tuple[str, str], n: int = 200) -> np.ndarray:
    """(n, 2) points on the boundary of the proven ellipsoid's section by a slice's plane through y*.

    With the third coordinate at y*, the section is {d : d_abᵀ S_ab d_ab ≤ ρ} (S_ab the 2 × 2 block of
    S for the plane's axes): the boundary is y*_ab + √ρ R⁻¹(cos t, sin t), S_ab = RᵀR.
    """
    ij = [INDEX[a] for a in axes]
    S = np.asarray(cert.shape)[np.ix_(ij, ij)]
    R = np.linalg.cholesky(S).T
    t = np.linspace(0.0, 2 * np.pi, n)
    return np.asarray(cert.y_star)[ij] + np.sqrt(cert.rho) * np.linalg.solve(R, np.stack([np.cos(t), np.sin(t)])).T


def _panel(ax, s: FullROASlice, volume: str | None, cert=None) -> None:
    ax.pcolormesh(s.x, s.y, s.recovered.T.astype(int), shading="nearest", cmap=ListedColormap(MAP_COLOURS),
                  vmin=-0.5, vmax=1.5, rasterized=True, gid=f"full-{s.controller}-{s.axes[0]}-{s.axes[1]}")
    a, b = s.axes
    (pt,) = ax.plot(s.fixed_point[INDEX[a]], s.fixed_point[INDEX[b]], "o", mfc="w", mec="k", ms=7, ls="none",
                    label=r"cycle $y^*$")
    handles = [Patch(color=MAP_COLOURS[1], label=rf"recovered: walked until $\|y_k - y^*\|_\infty \leq$ "
                     f"{s.conv_tol:g}, some k ≤ {s.n_steps}"),
               Patch(color=MAP_COLOURS[0], label="failed (stall, roll-back) or not converged"), pt]
    if cert is not None and cert.rho is not None:
        e = certified_section(cert, (a, b))
        hw = ", ".join(f"{v:.3g}" for v in (cert.half_widths[INDEX[a]], cert.half_widths[INDEX[b]]))
        (line,) = ax.plot(e[:, 0], e[:, 1], color="tab:green", lw=1.5, gid=f"certified-{s.controller}-{a}-{b}",
                          label=f"proven to recover (ball arithmetic): the ellipsoid's section, half-widths {hw}")
        handles.append(line)
    for name, draw in ((a, ax.axvline), (b, ax.axhline)):
        if name == "theta_dot":
            handles.append(draw(0.0, color="k", lw=0.8, ls="--", label=r"$\dot\theta = 0$ (right/above: rolls back first)"))
    ax.set_xlabel(LABELS[a])
    ax.set_ylabel(LABELS[b])
    fixed, val = s.fixed
    frac = float(np.mean(s.recovered))
    ax.set_title(f"{s.controller.upper()} + PFL: ${SYMBOLS[fixed]} = {SYMBOLS[fixed]}^*$ = {val:.4f}\n"
                 f"{len(s.x)} × {len(s.y)} grid, {frac:.1%} recovered" + (f"; {volume}" if volume else ""), fontsize=9)
    ax.legend(handles=handles, **LEGEND)


def full_roa_figure(slices: dict[str, tuple[FullROASlice, FullROASlice]], volumes: dict[str, str] | None = None,
                    certified: dict | None = None):
    """The 2-D slices of the full model's empirical ROA, one row per controller.

    Arguments:
        slices: controller name ↦ (the (φ, θ̇) slice, the (θ̇, φ̇) slice).
        volumes: controller name ↦ a short text for the titles (e.g. the 3-D empirical volume), optional.
        certified: controller name ↦ its proven ellipsoid (``analysis.validated_full.ValidatedFull``),
            optional: drawn where given.

    Returns:
        The matplotlib figure (legends outside the axes: save with ``bbox_inches="tight"``).
    """
    volumes, certified = volumes or {}, certified or {}
    names = list(slices)
    fig = plt.figure(figsize=(11, 5.6 * len(names)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(names), 2))
    for row, c in zip(axes, names):
        for ax, s in zip(row, slices[c]):
            _panel(ax, s, volumes.get(c), certified.get(c))
    proven = [c.upper() for c in names if getattr(certified.get(c), "rho", None) is not None]
    fig.suptitle("Full model under PFL (eq. 11): empirical region of attraction at the section θ = 0, "
                 "slices through the cycle; " + (f"proven ellipsoid: {', '.join(proven)}" if proven else
                                                 "no proven inner estimate drawn"), fontsize=10)
    return fig


def save_full_roa_figure(path, slices: dict[str, tuple[FullROASlice, FullROASlice]],
                         volumes: dict[str, str] | None = None, certified: dict | None = None) -> None:
    """Draw :func:`full_roa_figure`, write it to ``path`` (legends kept) and close it. (The experiments
    stage writes it atomically instead: ``experiments.io.save_figure(full_roa_figure(...), ...)``.)

    Arguments:
        path: the image file (``.png``).
        slices: as :func:`full_roa_figure`.
        volumes: as :func:`full_roa_figure`.
        certified: as :func:`full_roa_figure`.
    """
    fig = full_roa_figure(slices, volumes, certified)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
