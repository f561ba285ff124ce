"""One SOS level over all CT sections, with the impact and the torso clip checked (cf. thesis Thm 2.3.1).

The per-section slices of ``analysis.ct_certificate`` each have their own level ρ_i; a tube
D = {p(θ) y² < ρ_tube} with one ρ over all sections is closer to the thesis' single compact
D = {V ≤ ρ}: V̇ < 0 on every slice, the clipped and unclipped laws agree inside D, θ̇ < 0, and the
exact reduced impact maps D's pre-impact slice into its post-impact slice (:func:`ct_tube`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.ct_certificate import CTFamily
from rimless_jax.control.torso_range import clip_distance, clip_phi
from rimless_jax.control.transverse import AbstractTransverseLaw
from rimless_jax.model.impact import xi_reduced
from rimless_jax.model.types import AngleGrid

__all__ = ["CTTube", "ct_tube"]


@dataclass(frozen=True)
class CTTube:
    """One level ρ_tube of V(θ, y) = p(θ) y² over all sections: D = {V < ρ_tube} (see :func:`ct_tube`)."""

    rho: float
    """ρ_tube = min(rho_sections, rho_clip, rho_rolling, rho_impact); nan if a section failed."""
    theta: AngleGrid
    """The sections θ_i [rad]."""
    p: np.ndarray
    """p(θ_i) per section."""
    caps: dict
    """The individual bounds on ρ (``sections``, ``clip_cap``, ``rolling``, ``impact``)."""
    impact_ok: bool
    """Does the impact check hold at ρ_tube (dense grid)?"""
    n_impact_grid: int
    """Grid points of the impact check (0 when it was not run)."""
    sections_sdp_verified: bool
    """Did every section's SDP solve accurately and match its Taylor model's roots (``CTFamily.sdp_verified``)? Not a proof for the true system; False if any SDP was inaccurate
    or unverified: the ``sections`` cap then rests on an unproven level."""

    @property
    def half_width(self) -> np.ndarray:
        """√(ρ_tube/p(θ_i)) [rad/s] per section (nan if ρ_tube is nan)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(self.rho / self.p) if self.rho >= 0 else np.full(len(self.p), np.nan)

    @property
    def intervals(self) -> np.ndarray:
        """(S, 2): |y| < √(ρ_tube/p(θ_i)) [rad/s] on each section."""
        h = self.half_width
        return np.stack([-h, h], 1)


def _impact_image(design, y):
    """p(+α) x⊥⁺(y)² after the exact reduced impact from (−α, θ̇*(−α) + y), φ = CTTorso's (clipped) law."""
    a = design.params.alpha
    thd_m = design.nominal_theta_dot(-a) + y
    phi = clip_phi(design.phi0 + design.k_at(-a) * y, design.params)
    x_perp = xi_reduced(phi, design.params) * thd_m - design.nominal_theta_dot(a)
    return design.p_at(a) * x_perp**2


@eqx.filter_jit
def _tube_data(design, thetas):
    """|k(θ_i)|, θ̇*(θ_i) and p(−α) in one compiled call."""
    a = design.params.alpha
    return (jnp.abs(jax.vmap(design.k_at)(thetas)), jax.vmap(design.nominal_theta_dot)(thetas), design.p_at(-a))


@eqx.filter_jit
def _impact_on_grid(design, y):
    g = jax.vmap(lambda v: _impact_image(design, v))
    return jnp.maximum(g(y), g(-y))


def ct_tube(design: AbstractTransverseLaw, family: CTFamily, *, n_grid: int = 4001) -> CTTube:
    """A tube estimate D = {p(θ) y² < ρ_tube} with one ρ over all sections (cf. thesis Thm 2.3.1).

    ρ_tube is the minimum of

    * ``sections``: min_i ρ_i of the per-section slices (V̇ < 0 on every slice of D);
    * ``clip_cap``: min_i p(θ_i) (d/|k(θ_i)|)², d = distance of φ0 to the nearer clip bound of
      ``CTTorso`` (γ + ε, π/2 + γ − ε; ``control.torso_range.clip_distance``): inside D the
      clipped and unclipped laws agree, so the slices' V̇ (computed with the unclipped law) is
      the running law's;
    * ``rolling``: min_i p(θ_i) θ̇*(θ_i)² (θ̇ < 0, needed by the transverse coordinate, eq. 8);
    * ``impact``: the largest ρ ≤ the above with p(+α) x⊥⁺(y)² < ρ for all |y| < √(ρ/p(−α)),
      x⊥⁺ = ξ_r(φ) θ̇⁻ − θ̇*(+α) the exact reduced impact (eq. 4) at the closed-loop φ (impact
      maps D's pre-impact slice into its post-impact slice), checked on ``n_grid`` points.

    Still not a proof: the sections and the impact check are grids (nothing between sections
    or grid points), and each slice's V̇ is a Taylor model (see ``analysis.ct_certificate.ct_roa``).

    Arguments:
        design: the transverse law the family was computed for.
        family: the per-section slices (``ct_roa``).
        n_grid: grid points of the impact check on 0 ≤ y ≤ √(ρ/p(−α)).

    Returns:
        The :class:`CTTube`.
    """
    theta = np.asarray(family.theta, dtype=np.float64)
    pv = np.array([lv.p for lv in family.levels])
    rhos = np.array([lv.rho for lv in family.levels])
    sdp_verified = all(family.sdp_verified)
    k, star, pm = (np.asarray(v) for v in _tube_data(design, jnp.asarray(theta)))
    d = clip_distance(float(design.phi0), float(design.params.slope))
    with np.errstate(divide="ignore"):
        caps = {"sections": float(np.min(rhos)) if not np.any(np.isnan(rhos)) else float("nan"),
                "clip_cap": float(np.min(pv * (d / k) ** 2)),
                "rolling": float(np.min(pv * star**2))}
    rho0 = min(caps.values()) if not math.isnan(caps["sections"]) else float("nan")
    if not (rho0 > 0 and math.isfinite(rho0)):
        caps["impact"] = rho0
        return CTTube(rho0, theta, pv, caps, bool(rho0 == 0), 0, sdp_verified)
    # grid 0 ≤ y ≤ h (both signs): ρ_j = p(−α) y_j² is admissible iff max g over |y| ≤ y_j is < ρ_j
    h = math.sqrt(rho0 / float(pm))
    y = np.linspace(0.0, h, int(n_grid))
    gy = np.asarray(_impact_on_grid(design, jnp.asarray(y)))
    run_max = np.maximum.accumulate(gy)
    rho_j = float(pm) * y**2
    ok = (run_max < rho_j) & (rho_j > 0)
    rho_imp = rho0 if ok[-1] else (float(rho_j[np.flatnonzero(ok)[-1]]) if ok.any() else 0.0)
    caps["impact"] = rho_imp
    return CTTube(min(rho0, rho_imp), theta, pv, caps, bool(ok.any()), int(n_grid), sdp_verified)
