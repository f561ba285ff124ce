"""The bifurcation diagram of a continued branch (``rimless-jax continuation --plot``)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.continuation.branch import Branch  # noqa: E402

_MARKERS = {"fold": "s", "branch_point": "D", "period_doubling": "o", "neimark_sacker": "^", "walking_boundary": "x"}


def save_bifurcation_diagram(path, branch: Branch) -> None:
    """Save θ̇* against λ (stable solid, unstable dashed) over max |μ| against λ, special points marked.

    Arguments:
        path: the PNG file to write.
        branch: the continued branch (``continuation.continue_branch`` / ``continue_gait``).
    """
    lam = branch.values
    thd = branch.section_states[:, branch.theta_dot_index]
    mu = np.max(np.abs(branch.multipliers), axis=1)
    stable = branch.stable
    # a segment is solid iff both its ends are stable, dashed otherwise (so the curve has no gaps)
    unstable = ~stable | np.append(~stable[1:], False) | np.insert(~stable[:-1], 0, False)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(5.5, 5))
    for ax, v in ((top, thd), (bottom, mu)):
        ax.plot(lam, np.where(stable, v, np.nan), "k-", lw=1.4, label="stable")
        ax.plot(lam, np.where(unstable, v, np.nan), "k--", lw=1.0, label="unstable")
    bottom.axhline(1.0, color="0.6", lw=0.8)
    for b in branch.bifurcations:
        m = _MARKERS[b.type]
        top.plot(b.value, branch.theta_dot(b.section_state), m, ms=7, mfc="none", label=b.type)
        bottom.plot(b.value, np.max(np.abs(b.multipliers)), m, ms=7, mfc="none")
    top.set_ylabel(r"$\dot\theta^*$ at $\theta = 0$ [rad/s]")
    bottom.set_ylabel(r"max $|\mu|$")
    bottom.set_xlabel(branch.param)
    top.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
