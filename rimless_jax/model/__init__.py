"""Model layer: parameters (Table 1), swing dynamics (eqs. 1–2), impact maps (eqs. 3–4)."""

from rimless_jax.model.dynamics import (
    B,
    coriolis_matrix,
    full_dynamics,
    gravity_vector,
    holding_torque,
    hip_position,
    kinetic_energy,
    lagrangian,
    mass_matrix,
    potential_energy,
    reduced_dynamics,
    reduced_first_integral_potential,
    reduced_gravity,
    reduced_mass,
    torso_position,
    total_energy,
)
from rimless_jax.model.impact import (
    impact_map,
    impact_objective,
    reduced_impact_map,
    velocity_impact_matrix,
    xi1,
    xi2,
    xi_reduced,
)
from rimless_jax.model.params import WheelParams, check_torso_angle, validate, with_fields

__all__ = [
    "B", "WheelParams", "check_torso_angle", "coriolis_matrix",
    "full_dynamics", "gravity_vector", "hip_position", "holding_torque", "impact_map",
    "impact_objective", "kinetic_energy", "lagrangian", "mass_matrix", "potential_energy",
    "reduced_dynamics", "reduced_first_integral_potential", "reduced_gravity",
    "reduced_impact_map", "reduced_mass", "torso_position", "total_energy", "validate",
    "velocity_impact_matrix", "with_fields", "xi1", "xi2", "xi_reduced",
]
