"""Design layer: the CoT-optimal gait and gradient-based mechanism design (paper Remark 1)."""

from rimless_jax.design.gait_opt import GaitOptimum, cot_optimal_torso_angle, cot_speed_grid, speed_lower_bound, speed_root

__all__ = ["GaitOptimum", "cot_optimal_torso_angle", "cot_speed_grid", "speed_lower_bound", "speed_root"]
from rimless_jax.design.mechanism import (  # noqa: E402
    DESIGNABLE, MechanismResult, cot_at_speed, design_for_cot, design_for_impact, mean_impact_objective,
)

__all__ += ["DESIGNABLE", "MechanismResult", "cot_at_speed", "design_for_cot", "design_for_impact", "mean_impact_objective"]
