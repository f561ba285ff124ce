"""The bifurcation diagram of continued branches (``rimless-jax continuation --plot``)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.continuation.branch import Branch  # noqa: E402
from rimless_jax.continuation.orbit import OrbitDiagram  # noqa: E402

_MARKERS = {"fold": "s", "branch_point": "D", "period_doubling": "o", "neimark_sacker": "^", "walking_boundary": "x"}


def _dashed_where_unstable(ax, lam, v, stable, colour, label):
    # a segment is solid iff both its ends are stable, dashed otherwise (so the curve has no gaps)
    unstable = ~stable | np.append(~stable[1:], False) | np.insert(~stable[:-1], 0, False)
    ax.plot(lam, np.where(stable, v, np.nan), "-", color=colour, lw=1.4,
            label=f"{label} stable" if stable.any() else "_nolegend_")
    ax.plot(lam, np.where(unstable, v, np.nan), "--", color=colour, lw=1.0,
            label=f"{label} unstable" if (~stable).any() else "_nolegend_")


def save_bifurcation_diagram(path, branch: Branch, period2: tuple[Branch, ...] | list[Branch] = (),
                             orbit: OrbitDiagram | None = None,
                             crossing: tuple[Branch, ...] | list[Branch] = ()) -> None:
    """Save :func:`bifurcation_figure` to the PNG ``path`` (arguments as there)."""
    fig = bifurcation_figure(branch, period2, orbit, crossing)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bifurcation_figure(branch: Branch, period2: tuple[Branch, ...] | list[Branch] = (),
                       orbit: OrbitDiagram | None = None,
                       crossing: tuple[Branch, ...] | list[Branch] = ()):
    """θ̇* against λ (stable solid, unstable dashed) over max |μ| against λ, special points marked.

    Arguments:
        branch: the continued branch (``continuation.continue_branch`` / ``continue_gait``).
        period2: branches of higher period (``continuation.continue_period_doubling``): every
            point of the cycle is drawn (a 2-cycle as two curves), and their max |μ| below.
        orbit: an orbit diagram (``continuation.orbit_diagram``), drawn as grey dots behind the
            branches (the runs that walked).
        crossing: branches switched onto at a branch point (``continuation.continue_branch_point``),
            drawn in one colour as "crossing branch".

    Returns:
        The matplotlib figure (two axes sharing λ).
    """
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(5.5, 5.5), height_ratios=(2, 1))
    if orbit is not None:
        walking = np.asarray(orbit.walking)
        it = np.asarray(orbit.iterates)[..., branch.theta_dot_index] if np.asarray(orbit.iterates).ndim > 3 \
            else np.asarray(orbit.iterates)
        lam = np.broadcast_to(np.asarray(orbit.values)[:, None, None], it.shape)
        keep = np.broadcast_to(walking[..., None], it.shape)
        top.plot(lam[keep], it[keep], ",", color="0.55", alpha=0.6, zorder=0)
        top.plot([], [], ".", color="0.55", ms=3, label="orbit (iterates)")
    _dashed_where_unstable(top, branch.values, branch.section_states[:, branch.theta_dot_index], branch.stable,
                           "k", "period 1")
    mu = np.max(np.abs(branch.multipliers), axis=1)
    _dashed_where_unstable(bottom, branch.values, mu, branch.stable, "k", "period 1")
    for k, b in enumerate(period2):
        colour = f"C{k}"
        for j in range(b.period):  # every point of the cycle: a 2-cycle is two curves, one legend entry
            label = f"period {b.period}" if j == 0 else "_nolegend_"
            _dashed_where_unstable(top, b.values, b.orbits[:, j, b.theta_dot_index], b.stable, colour, label)
        _dashed_where_unstable(bottom, b.values, np.max(np.abs(b.multipliers), axis=1), b.stable, colour, "_nolegend_")
    for b in crossing:  # one legend entry per line style (the legend drops repeated labels)
        _dashed_where_unstable(top, b.values, b.section_states[:, b.theta_dot_index], b.stable, "C3", "crossing branch")
        _dashed_where_unstable(bottom, b.values, np.max(np.abs(b.multipliers), axis=1), b.stable, "C3", "_nolegend_")
    bottom.axhline(1.0, color="0.6", lw=0.8)
    for b in (branch, *period2, *crossing):
        for x in b.bifurcations:
            m = _MARKERS[x.type]
            top.plot(x.value, b.theta_dot(x.section_state), m, ms=7, mfc="none", color="k", label=x.type)
            bottom.plot(x.value, np.max(np.abs(x.multipliers)), m, ms=7, mfc="none", color="k")
    top.set_ylabel(r"$\dot\theta$ at $\theta = 0$ [rad/s]")
    bottom.set_ylabel(r"max $|\mu|$")
    bottom.set_xlabel(branch.param)
    handles, labels = top.get_legend_handles_labels()
    unique = {lb: h for h, lb in zip(handles, labels) if not lb.startswith("_")}
    top.legend(unique.values(), unique.keys(), fontsize=7)
    fig.tight_layout()
    return fig
