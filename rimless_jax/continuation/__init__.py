"""Continuation and bifurcation of limit cycles (issue 13).

Pseudo-arclength continuation of the fixed points of a section map P(y; λ) in one scalar λ,
with Floquet multipliers, stability and the located special points (fold, branch point,
period doubling, Neimark–Sacker, and the walking boundary where the cycle grazes the stall),
branch switching at a period doubling onto the period-2 branch (fixed points of P∘P) and at a
branch point onto the crossing branch, and the orbit diagram by batched iteration, beside the analysis and design layers.

Modules::

    branch     continue_branch (any traceable map, or an iterate P^k: Iterated), Branch,
               Bifurcation, BifurcationType
    switching  continue_period_doubling: the period-2p branch born at a period doubling;
               continue_branch_point: the branch crossing at a branch point (algebraic
               bifurcation equation, branch_point_tangents)
    orbit      orbit_diagram: the attractors over a λ grid (vmap × lax.scan), OrbitDiagram
    problems   the reduced model's maps in φ or a WheelParams field (closed form or integrated),
               the DT-controlled map in the gain K, dt_gain_crossings, and the checked front
               door gait_problem / continue_gait; the full model under PFL in kp or kd
               (PFLGainMap, continue_full_gait, continue_pfl_gain)
"""

from rimless_jax.continuation.branch import GAIT_ENDS, Bifurcation, BifurcationType, Branch, Iterated, continue_branch
from rimless_jax.continuation.orbit import OrbitDiagram, orbit_diagram
from rimless_jax.continuation.problems import (
    PARAMETERS,
    DTCrossings,
    DTGainMap,
    GaitProblem,
    PFLGainMap,
    ReducedMap,
    continue_gait,
    continue_full_gait,
    continue_pfl_gain,
    dt_gain_crossings,
    gait_problem,
)
from rimless_jax.continuation.switching import (
    branch_point_tangents,
    continue_branch_point,
    continue_period_doubling,
    period_doubling_direction,
)

__all__ = [
    "GAIT_ENDS", "PARAMETERS", "Bifurcation", "BifurcationType", "Branch", "DTCrossings", "DTGainMap", "GaitProblem",
    "Iterated", "OrbitDiagram", "PFLGainMap", "ReducedMap", "branch_point_tangents", "continue_branch",
    "continue_branch_point", "continue_full_gait", "continue_gait", "continue_pfl_gain", "continue_period_doubling",
    "dt_gain_crossings", "gait_problem", "orbit_diagram", "period_doubling_direction",
]
