"""Design layer: the CoT-optimal gait and gradient-based mechanism design (paper Remark 1)."""

from rimless_jax.design.gait_opt import GaitOptimum, cot_optimal_torso_angle, cot_speed_grid, speed_lower_bound, speed_root

__all__ = ["GaitOptimum", "cot_optimal_torso_angle", "cot_speed_grid", "speed_lower_bound", "speed_root"]
from rimless_jax.design.mechanism import DESIGNABLE, MechanismResult, design_mechanism  # noqa: E402

__all__ += ["DESIGNABLE", "MechanismResult", "design_mechanism"]
