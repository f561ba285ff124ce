"""Convex design of a planar two-link manipulator by sum-of-squares (thesis chapter 3).

Layering (dependencies point down only)::

    api         optimal_design, pareto_front, table_3_3, gdi_mass_dependence
    verify      sampled check of every certificate (validity and tightness)
    gradient    optax cross-check of the SOS optima on a sampled workspace
    program     SOS programs (3.8), (3.9) and the GDI bound, compiled once (cvxpy parameters)
    design      DesignBounds (Table 3.2)
    workspace   Workspace: circle constraints and G (3.5)
    kinematics  polynomial J (3.1), M (3.2), H (3.4); Masses
"""

from rimless_jax.manipulator.api import (
    Designer,
    DesignResult,
    GDIMassDependence,
    ParetoFront,
    gamma_schedule,
    gdi_closed_form,
    gdi_mass_dependence,
    optimal_design,
    pareto_front,
    table_3_3,
)
from rimless_jax.manipulator.design import DesignBounds
from rimless_jax.manipulator.gradient import GradientResult, gradient_design
from rimless_jax.manipulator.kinematics import (
    Masses,
    jacobian_poly,
    manipulability_poly,
    mass_matrix_poly,
)
from rimless_jax.manipulator.program import Certificate, DesignCertifier, DesignProgram, WeightedSolution
from rimless_jax.manipulator.verify import Verification, sampled_metrics, verify_certificate
from rimless_jax.manipulator.workspace import Workspace

__all__ = [
    "Certificate",
    "DesignBounds",
    "DesignCertifier",
    "DesignProgram",
    "DesignResult",
    "Designer",
    "GDIMassDependence",
    "GradientResult",
    "Masses",
    "ParetoFront",
    "Verification",
    "WeightedSolution",
    "Workspace",
    "gamma_schedule",
    "gdi_closed_form",
    "gdi_mass_dependence",
    "gradient_design",
    "jacobian_poly",
    "manipulability_poly",
    "mass_matrix_poly",
    "optimal_design",
    "pareto_front",
    "sampled_metrics",
    "table_3_3",
    "verify_certificate",
]
