"""Gait layer: the energy-optimal nominal gait of paper §3.5 (eq. 13), energetics, slope sweeps."""

from rimless_jax.gait.energetics import (
    QUANTITIES,
    StepEnergetics,
    cycle_energetics,
    cycle_gradient,
    cycle_quantities,
    integrated_cycle_quantities,
    cycle_speed,
    exact_cycle_ift,
    step_energetics,
)
from rimless_jax.gait.summary import NominalGaitSummary, nominal_gait_summary
from rimless_jax.gait.sweep import (
    PaperPairAnalysis,
    SlopeSweep,
    paper_pair_analysis,
    slope_for_boundary,
    slope_for_theta_dot,
    slope_sweep,
)
from rimless_jax.gait.torso import (
    OPEN_EDGE_RAD,
    STALL_MARGIN_RAD,
    NominalGait,
    constrained_impact_optimum,
    count_local_minima,
    impact_optimal_torso_angle,
    nominal_gait,
    nominal_torso_angle,
    walking_lower_bound,
)

__all__ = [
    "OPEN_EDGE_RAD", "QUANTITIES", "STALL_MARGIN_RAD", "NominalGait", "StepEnergetics",
    "constrained_impact_optimum", "count_local_minima", "cycle_energetics", "cycle_gradient",
    "cycle_quantities", "integrated_cycle_quantities", "cycle_speed", "exact_cycle_ift", "impact_optimal_torso_angle", "nominal_gait",
    "PaperPairAnalysis", "SlopeSweep", "paper_pair_analysis", "slope_for_boundary", "slope_for_theta_dot", "slope_sweep",
    "step_energetics", "walking_lower_bound",
    "nominal_torso_angle", "NominalGaitSummary", "nominal_gait_summary",
]
