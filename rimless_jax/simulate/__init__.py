"""Hybrid simulation layer: systems, policies, swing phases with events, rollouts."""

from rimless_jax.simulate.policies import (
    ConstantTorso,
    PDTorsoHold,
    TorquePolicy,
    TorsoAnglePolicy,
    ZeroTorque,
)
from rimless_jax.simulate.rollout import (
    Rollout,
    StepResult,
    hybrid_step,
    post_impact_phase,
    pre_impact_phase,
    rollout,
    section_step,
    segment_rollout,
)
from rimless_jax.status import Status, status_name
from rimless_jax.simulate.swing import PhaseResult, SolverConfig, integrate_swing
from rimless_jax.simulate.systems import FullSystem, ReducedSystem, full_system, reduced_system, rotate_frame

__all__ = [
    "ConstantTorso", "FullSystem", "PDTorsoHold", "PhaseResult", "ReducedSystem", "Rollout",
    "SolverConfig", "Status", "StepResult", "TorquePolicy", "TorsoAnglePolicy", "ZeroTorque",
    "full_system", "hybrid_step", "integrate_swing", "post_impact_phase", "pre_impact_phase", "reduced_system",
    "rollout", "rotate_frame", "section_step", "segment_rollout", "status_name",
]
