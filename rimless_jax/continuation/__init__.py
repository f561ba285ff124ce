"""Continuation and bifurcation of limit cycles (issue 13, part 1).

Pseudo-arclength continuation of the fixed points of a section map P(y; λ) in one scalar λ,
with Floquet multipliers, stability and the located special points (fold, branch point,
period doubling, Neimark–Sacker, and the walking boundary where the cycle grazes the stall),
beside the analysis and design layers.

Modules::

    branch    continue_branch (any traceable map), Branch, Bifurcation, BifurcationType
    problems  the reduced model's maps in φ or a WheelParams field (closed form or integrated),
              the DT-controlled map in the gain K, and their checked front door continue_gait

Out of scope for now: branch switching (at a branch point, onto the period-2 branch at a period
doubling) and the full model's cycles.
"""

from rimless_jax.continuation.branch import Bifurcation, BifurcationType, Branch, continue_branch
from rimless_jax.continuation.problems import (
    PARAMETERS,
    DTCrossings,
    DTGainMap,
    ReducedMap,
    continue_gait,
    dt_gain_crossings,
)

__all__ = [
    "PARAMETERS", "Bifurcation", "BifurcationType", "Branch", "DTCrossings", "DTGainMap", "ReducedMap", "continue_branch",
    "continue_gait", "dt_gain_crossings",
]
