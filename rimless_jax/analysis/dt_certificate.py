"""SOS region of attraction of the DT loop on the section θ = 0 (paper §3.4, eq. 12; thesis §2.3.3).

With y = θ̇ − θ̇* on θ = 0, V(y) = p y² (p the DLQR's scalar DARE solution) and the closed-loop
section map y ↦ P_cl(y), a polynomial (the paper's degree-2 fit, or a Taylor polynomial of the
exact map, ``analysis.taylor``), the decrease is

    dV(y) = V(P_cl(y)) − V(y) = p (P_cl(y)² − y²),

and its largest SOS level set is ``analysis.level_set.roa_level``.

What is proven, and for what: {V < ρ} on θ = 0 is forward invariant for the polynomial map
y ↦ P_cl(y) and every start in it converges to y_f (V decreases from step to step) — for the
*model* map (the degree-2 fit, or a Taylor polynomial of the exact map), not the exact map —
and only when ``DTEstimate.sdp_verified`` (the SDP solved accurately and matched the roots; an
inaccurate solve is not a proof, ``analysis.level_set``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import numpy.polynomial.polynomial as npoly

from rimless_jax.analysis.level_set import LevelSet, roa_level, trim_trailing
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import PolyCoefficients, Scalar
from rimless_jax.poincare.exact import exact_poincare_map

__all__ = ["DTEstimate", "dt_dv", "dt_exact_map", "dt_roa", "recentre_map"]


def recentre_map(c: PolyCoefficients) -> tuple[PolyCoefficients, float]:
    """Shift y_next = Σ c_i yⁱ to its own fixed point y_f nearest 0.

    A least-squares fit need not pass exactly through (0, 0); V must be centred on the fixed
    point of the map it certifies, so we use z = y − y_f, z_next = P(y_f + z) − y_f.

    Arguments:
        c: ascending coefficients of the map y ↦ y_next, y = θ̇ − θ̇* [rad/s].

    Returns:
        (c̃, y_f): the ascending coefficients of z ↦ z_next and y_f [rad/s] (0 if no real fixed
        point).
    """
    c = np.asarray(c, dtype=np.float64)
    g = c.copy()
    g[1] -= 1.0
    r = npoly.polyroots(trim_trailing(g)) if len(trim_trailing(g)) > 1 else np.zeros(1)
    real = r[np.abs(r.imag) <= 1e-9].real
    yf = float(real[np.argmin(np.abs(real))]) if real.size else 0.0
    shifted = np.zeros(len(c))
    for i, ci in enumerate(c):  # Σ c_i (y_f + z)^i
        t = npoly.polypow([yf, 1.0], i)
        shifted[: len(t)] += ci * t
    shifted[0] -= yf
    shifted[0] = 0.0 if abs(shifted[0]) < 1e-12 * (1 + np.abs(c).max()) else shifted[0]
    return shifted, yf


def dt_dv(p: float, c: PolyCoefficients) -> PolyCoefficients:
    """The DT decrease dV(y) = V(P(y)) − V(y) = p (P(y)² − y²) as a polynomial (eq. 12's dV).

    Arguments:
        p: the weight of V = p y² (the DLQR's DARE solution).
        c: ascending coefficients of y_next = P(y) = Σ c_i yⁱ.

    Returns:
        Ascending coefficients of dV (length ≥ 3).
    """
    sq = npoly.polymul(c, c)
    sq = np.pad(sq, (0, max(0, 3 - len(sq))))
    sq[2] -= 1.0
    return p * sq


@dataclass(frozen=True)
class DTEstimate:
    """DT estimate on θ = 0 from one polynomial section map."""

    level: LevelSet
    map_coefficients: PolyCoefficients
    """Ascending coefficients of the (re-centred) closed-loop map z ↦ z_next."""
    fixed_point: float
    """y_f, the map's own fixed point [rad/s] (the interval is y_f + level.interval)."""
    source: str
    """A label for the map (e.g. "fit", "taylor")."""

    @property
    def sdp_verified(self) -> bool:
        """Did the SDP solve accurately and match the model map's roots (``level.sdp_verified``)? About the
        polynomial model, not the exact map; False for an inaccurate or unverified SDP."""
        return self.level.sdp_verified

    @property
    def interval(self) -> tuple[float, float]:
        """The SOS interval of y = θ̇ − θ̇* [rad/s]: y_f + level.interval."""
        lo, hi = self.level.interval
        return (self.fixed_point + lo, self.fixed_point + hi)


def dt_roa(p: float, map_coefficients: PolyCoefficients, *, source: str = "") -> DTEstimate:
    """SOS ROA of the DT loop from a polynomial map (degree-2 fit, or a Taylor expansion).

    Arguments:
        p: the weight of V = p y² (the DLQR's DARE solution, eq. 7).
        map_coefficients: ascending coefficients of y ↦ y_next (re-centred here, :func:`recentre_map`).
        source: a label for the map.

    Returns:
        The :class:`DTEstimate` (its level from ``roa_level`` on :func:`dt_dv`).
    """
    c, yf = recentre_map(map_coefficients)
    return DTEstimate(roa_level(p, dt_dv(p, c)), c, yf, source)


def dt_exact_map(design, y: Scalar, params: WheelParams | None = None) -> Scalar:
    """The true DT closed-loop reduced section map y ↦ y_next (closed form, JAX).

    The DT torso angle φ = φ0 + K y (clipped) is held for the whole step, so a closed-loop step
    *is* a constant-φ step and ``exact_poincare_map`` is the exact map (no fit, no integrator).

    Arguments:
        design: a ``control.DTDesign``.
        y: θ̇ − θ̇* at the section θ = 0 [rad/s] (traceable).
        params: the wheel the step runs on (default ``design.params``).

    Returns:
        y_next = θ̇_next − θ̇* [rad/s].
    """
    from rimless_jax.control.dt import DTTorso

    pol = DTTorso(design)
    thd = design.theta_dot_star + y
    phi = pol.at_section(jnp.stack([jnp.zeros_like(thd), thd]))
    return exact_poincare_map(thd, phi, params if params is not None else design.params).theta_dot_next - design.theta_dot_star
