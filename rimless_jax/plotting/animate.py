"""A small GIF of the walking wheel (matplotlib + PillowWriter).

World frame: x horizontal, y up. A terrain segment of slope γ has the down-slope unit
vector e_x = (cos γ, −sin γ) and outward normal e_y = (sin γ, cos γ); the model's terrain
frame coordinates (``model.hip_position``) map to the world as F + v_x e_x + v_y e_y with
F the stance foot. Consecutive feet are 2 l1 sin α apart along the segment.
"""

from __future__ import annotations

import numpy as np

from rimless_jax.model.params import WheelParams


def world_frames(X: np.ndarray, seg: np.ndarray, slopes, p: WheelParams):
    """Per sample: stance foot F, hip H, torso T (world), and the terrain polyline."""
    n_steps = int(seg.max()) // 2 + 1 if seg.size else 0
    sl = np.asarray(slopes if slopes is not None else np.zeros(n_steps + 1), dtype=float)
    step = 2 * p.l1 * np.sin(p.alpha)
    feet = [np.zeros(2)]
    for k in range(n_steps + 1):
        feet.append(feet[-1] + step * np.array([np.cos(sl[k]), -np.sin(sl[k])]))
    feet = np.array(feet)
    k = seg // 2
    post = seg % 2
    g = np.where(post == 1, sl[np.minimum(k + 1, sl.size - 1)], sl[k])
    F = feet[k + post]
    ex = np.stack([np.cos(g), -np.sin(g)], 1)
    ey = np.stack([np.sin(g), np.cos(g)], 1)
    th, ph = X[:, 0], X[:, 1]
    H = F + p.l1 * (-np.sin(th))[:, None] * ex + p.l1 * np.cos(th)[:, None] * ey
    T = H + p.l2 * np.sin(ph)[:, None] * ex - p.l2 * np.cos(ph)[:, None] * ey
    return F, H, T, g, feet


def animate_walk(path, t: np.ndarray, X: np.ndarray, seg: np.ndarray, p: WheelParams, slopes=None,
                 fps: int = 12, max_frames: int = 120) -> int:
    """Write a GIF of the whole run with a step counter; returns the number of frames.

    Frames are spread evenly over the run: real time when the run fits in ``max_frames`` frames
    at ``fps``, else faster than real time (every step is shown either way)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import PillowWriter

    F, H, T, g, feet = world_frames(X, seg, slopes, p)
    n_frames = int(min(max_frames, max(2, np.ceil((t[-1] - t[0]) * fps))))
    tf = np.linspace(t[0], t[-1], n_frames)
    idx = np.minimum(np.searchsorted(t, tf), t.size - 1)
    fig, ax = plt.subplots(figsize=(4.0, 2.0))
    ax.set_aspect("equal")
    ax.axis("off")
    ax.plot(feet[:, 0], feet[:, 1], "k-", lw=1)
    spokes = [ax.plot([], [], "C0-", lw=1.2)[0] for _ in range(p.n_spokes)]
    torso, = ax.plot([], [], "C3-", lw=2)
    mass, = ax.plot([], [], "C3o", ms=5)
    counter = ax.text(0.02, 0.92, "", transform=ax.transAxes, fontsize=8)
    n_steps = int(np.max(seg)) // 2 + 1  # seg counts phases: two per step (before/after the impact)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi=80):
        for i in idx:
            # spoke j at angle θ + 2αj in the terrain frame of the current segment
            ex = np.array([np.cos(g[i]), -np.sin(g[i])])
            ey = np.array([np.sin(g[i]), np.cos(g[i])])
            for j, ln in enumerate(spokes):
                a = X[i, 0] + 2 * p.alpha * j
                tip = H[i] + p.l1 * (np.sin(a) * ex - np.cos(a) * ey)
                ln.set_data([H[i, 0], tip[0]], [H[i, 1], tip[1]])
            torso.set_data([H[i, 0], T[i, 0]], [H[i, 1], T[i, 1]])
            mass.set_data([T[i, 0]], [T[i, 1]])
            counter.set_text(f"step {int(seg[i]) // 2 + 1}/{n_steps}, t = {t[i]:.2f} s")
            ax.set_xlim(H[i, 0] - 0.6, H[i, 0] + 0.6)
            ax.set_ylim(H[i, 1] - 0.4, H[i, 1] + 0.2)
            writer.grab_frame()
    plt.close(fig)
    return len(idx)
