"""Poincaré maps (integrated and closed-form), limit cycles, walking boundary.

Naming rule: a pure, traceable function is named for what it computes (``poincare_map``,
``solve_limit_cycle``, ``exact_limit_cycle``, ``walking_boundary``: statuses, never
exceptions); its checked front door, which validates the request, raises
:class:`~rimless_jax.errors.RimlessError` and returns Python numbers where it can, is named
``find_*`` (``find_limit_cycle``, ``find_gait``, ``find_walking_boundary``).
"""

from rimless_jax.poincare.cycles import LimitCycle, find_gait, find_limit_cycle, find_walking_boundary, solve_limit_cycle
from rimless_jax.poincare.exact import (
    ExactCycle,
    ExactStep,
    StepMargins,
    apex_angle,
    exact_limit_cycle,
    exact_poincare_map,
    exact_step_from_state,
    exact_step_margins,
    exact_terrain_margins,
    exact_terrain_step,
    max_potential,
    walking_boundary,
)
from rimless_jax.poincare.maps import poincare_map

__all__ = [
    "ExactCycle", "ExactStep", "LimitCycle", "apex_angle", "exact_limit_cycle",
    "exact_poincare_map", "exact_step_from_state", "exact_step_margins", "exact_terrain_margins", "exact_terrain_step", "StepMargins", "find_gait",
    "find_limit_cycle", "max_potential", "poincare_map", "solve_limit_cycle",
    "find_walking_boundary", "walking_boundary",
]
