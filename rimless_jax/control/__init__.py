"""Control layer: the DT and CT controllers of paper §3.1–3.3 (Algorithm 1) and their
full-model implementation by partial feedback linearisation (eq. 11)."""

from rimless_jax.control.nominal import nominal_theta_dot0, resolve_phi0
from rimless_jax.control.ct import CTDesign, CTTorso, design_ct
from rimless_jax.control.dt import DTDesign, DTTorso, closed_form_linearisation, design_dt, dlqr_scalar, dt_torso_angle, exact_linearisation
from rimless_jax.control.fit import PoincareFit, fit_poincare_map, monomial_exponents, sample_section
from rimless_jax.control.transverse import AbstractTransverseLaw, nominal_theta_dot, transverse_ab, transverse_field

__all__ = [
    "AbstractTransverseLaw", "CTDesign", "CTTorso", "DTDesign", "DTTorso", "PoincareFit", "closed_form_linearisation",
    "design_ct", "design_dt",
    "dlqr_scalar", "dt_torso_angle", "exact_linearisation", "fit_poincare_map", "monomial_exponents", "nominal_theta_dot",
    "nominal_theta_dot0", "resolve_phi0", "sample_section", "transverse_ab", "transverse_field",
]
