"""Phase portrait of a closed-loop full-model run against the nominal cycle (``rimless-jax
simulate --plot``)."""

from __future__ import annotations

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.control.transverse import nominal_theta_dot  # noqa: E402
from rimless_jax.plotting.trajectory import dense_trajectory, phase_breaks  # noqa: E402
from rimless_jax.simulate.rollout import Rollout  # noqa: E402


def save_phase_portrait(path, system, run: Rollout, phi0: float, theta_dot_star: float) -> None:
    """Save the (θ, θ̇) portrait of ``run`` (dense, impacts broken) over the nominal cycle θ̇*(θ).

    Arguments:
        path: the PNG file to write.
        system: the closed-loop ``FullSystem`` that produced ``run``.
        run: the rollout to draw (its completed steps).
        phi0: nominal torso angle φ0 [rad] of the nominal cycle.
        theta_dot_star: θ̇* [rad/s] at θ = 0 of the nominal cycle.
    """
    _, X, seg = dense_trajectory(system, run, 30)
    X = phase_breaks(X, seg)
    alpha = system.params.alpha
    th = np.linspace(-alpha, alpha, 200)
    nom = np.asarray(jax.vmap(lambda t: nominal_theta_dot(t, phi0, theta_dot_star, system.params))(th))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(X[:, 0], X[:, 2], lw=0.8, label="closed loop")
    ax.plot(th, nom, "k--", lw=1.2, label="nominal cycle")
    ax.set_xlabel(r"$\theta$ [rad]")
    ax.set_ylabel(r"$\dot\theta$ [rad/s]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
