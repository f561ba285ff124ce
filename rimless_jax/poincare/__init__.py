"""Poincaré maps (integrated and closed-form), limit cycles, walking boundary."""

from rimless_jax.poincare.cycles import LimitCycle, find_limit_cycle, solve_limit_cycle, walking_boundary
from rimless_jax.poincare.exact import (
    ExactCycle,
    ExactStep,
    apex_angle,
    exact_limit_cycle,
    exact_poincare_map,
    exact_step_from_state,
    max_potential,
    walking_boundary_traced,
)
from rimless_jax.poincare.maps import poincare_map

__all__ = [
    "ExactCycle", "ExactStep", "LimitCycle", "apex_angle", "exact_limit_cycle",
    "exact_poincare_map", "exact_step_from_state", "find_limit_cycle", "max_potential", "poincare_map", "solve_limit_cycle",
    "walking_boundary", "walking_boundary_traced",
]
