"""Poincaré maps at the section θ = 0 (paper §3.1).

Reduced model: y = θ̇ ↦ θ̇ at the next crossing (1-D). Full model: y = (φ, θ̇, φ̇) ↦ next
(3-D). Differentiable (``jax.grad``/``jax.jacrev``; forward mode, ``jax.jvp``/``jax.jacfwd``, on the
θ engine or with ``SolverConfig(autodiff="forward")``) in ``y`` and in every array leaf of ``system``
(model parameters, policy parameters).
"""

from __future__ import annotations

from rimless_jax.simulate.rollout import StepResult, section_step
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.model.types import SectionState


def poincare_map(system, y: SectionState, config: SolverConfig = SolverConfig()) -> tuple[SectionState, StepResult]:
    """P(y): one hybrid step from the section state ``y``; returns (P(y), the step record).

    Check ``step.status`` (``Status.WALKING`` = 0) before trusting P(y). The step is
    ``simulate.section_step``'s: ``hybrid_step`` from ``system.from_section(y)`` with the start
    angle shared by a batch (the θ engine's grid trigonometry computed once per batch).
    """
    step = section_step(system, y, config)
    return system.to_section(step.x_end), step
