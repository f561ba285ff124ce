"""Numbers quoted from the seeds: the paper (Sirichotiyakul et al., IDETC 2019) and the thesis.

Every constant the package takes from the seeds lives here, once, with the section, equation
or table it comes from; everything else imports it from this module (``WheelParams``
defaults, the CLI's ``--phi-deg`` default, the experiments, the report's "seed" column).
The module imports nothing but :mod:`math`, so reading a constant costs no JAX import.

Paper sections map to the thesis's chapter 4: paper §4.1 = thesis §4.3.1, Table 1 = Table 4.1,
Table 2 = Table 4.2, Fig. 4 = Fig. 4.4.
"""

from __future__ import annotations

import math

TABLE_1: dict[str, float] = {
    "l1": 0.26, "l2": 0.05, "m1": 2.32, "m2": 4.194, "I1": 0.0784160, "I2": 0.0380256,
}
"""Paper Table 1 (thesis Table 4.1), the robot's parameters: spoke and torso lengths
(l1, l2) [m], masses (m1, m2) [kg], moments of inertia (I1, I2) [kg m²]."""

N_SPOKES = 10
"""Number of spokes n of the wheel (paper §2: "n = 10 massless spokes"; the prototype of §5.1)."""

PHI0_DEG = 18.26
"""The paper's nominal torso angle φ0 [deg] (paper §4.1 and §4.2; thesis §4.3.1)."""

PHI0 = math.radians(PHI0_DEG)
"""The paper's nominal torso angle φ0 [rad] (:data:`PHI0_DEG` in radians)."""

THETA_DOT_STAR = -0.65
"""The paper's nominal wheel speed θ̇* at θ = 0 on the nominal limit cycle [rad/s]
(paper §4.1 and §4.2; thesis §4.3.1); θ̇ < 0 is walking."""

TABLE_2: dict[str, float] = {
    "a_00": -0.842, "a_10": 0.498, "a_01": -1.813, "a_20": -0.0567, "a_02": 0.623, "a_11": -0.183,
}
"""Paper Table 2 (thesis Table 4.2): the coefficients α_ij of the degree-2 least-squares model
of the reduced Poincaré map, eq. (6), ``a_ij`` multiplying (θ̇ − θ̇*)^i (φ − φ0)^j."""

DT_GAIN_K = -0.212
"""The paper's DLQR gain K [s] of the DT controller, for the linear map y_{k+1} = α_10 y_k +
α_01 u_k of eq. (7); φ_ref = φ0 + K (θ̇ − θ̇*) (paper §4.1; thesis §4.3.1)."""

INITIAL_STATE = (0.0, math.pi / 2, 0.5, 0.0)
"""The paper's initial state of Fig. 3, (θ, φ − γ, θ̇, φ̇) [rad, rad/s]: x_initial =
(0, π/2 + γ, 1/2, 0) on a slope γ (paper §4.1; thesis §4.3.1); θ̇ = +1/2 rolls backwards."""

EPSILON_ROA = 1.038
"""ε_ROA [rad/s]: how much larger the CT controller's region of attraction is than the DT's on
the section θ = 0 (paper Fig. 4 and §4.3; thesis Fig. 4.4)."""

THESIS_TABLE_3_3: dict[str, dict[str, float]] = {
    "kinematic": {"GII": 0.57735, "GDI": 0.89354, "l1": 0.22361, "l2": 0.22361},
    "dynamic": {"GII": 0.28021, "GDI": 0.95012, "l1": 0.10000, "l2": 0.30000},
}
"""Thesis Table 3.3 (§3.5): the SOS designs of the two-link manipulator with the best kinematic
(γ = 0) and the best dynamic (γ = 1) isotropy; link lengths in m."""

THESIS_PARETO_POINTS = 101
"""Number of weights γ on the thesis's Pareto front of GII against GDI (thesis §3.5, Fig. 3.2)."""

THESIS_PARETO_MINUTES = 2.0
"""Time the thesis reports for its :data:`THESIS_PARETO_POINTS`-point Pareto front [min]
(thesis §3.5, one mobile Intel i7-7700HQ)."""

__all__ = [
    "DT_GAIN_K", "EPSILON_ROA", "INITIAL_STATE", "N_SPOKES", "PHI0", "PHI0_DEG", "TABLE_1", "TABLE_2",
    "THESIS_PARETO_MINUTES", "THESIS_PARETO_POINTS", "THESIS_TABLE_3_3", "THETA_DOT_STAR",
]
