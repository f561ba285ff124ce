"""The stages of ``rimless-jax reproduce``: name, title and the experiment module that runs each.

Only names here (no numerics imported), so the command line can list the stages in its
``--help`` without loading JAX; :mod:`rimless_jax.experiments.reproduce` runs them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Stage:
    name: str
    title: str
    module: str
    """An importable module with ``run(out_dir, quick) -> dict``."""
    seconds: float = 10.0
    """Roughly how long the quick run takes on 2 cores (2026-12-21, two at a time): parallel runs start the
    longest stages first, so that a short one ends the run, not a long one started last."""
    seconds_full: float = 60.0
    """The same for the full run (2026-12-21, fifth session: ``rimless-jax reproduce``, two at a time)."""
    full_only: bool = False
    """Run in full runs only (a ``--quick`` run skips it: its time budget)."""

    def expected_seconds(self, quick: bool) -> float:
        """:attr:`seconds` or :attr:`seconds_full`: the order in which parallel runs start the stages."""
        return self.seconds if quick else self.seconds_full

    def run(self, out_dir: Path, quick: bool) -> dict:
        return importlib.import_module(self.module).run(out_dir, quick)


STAGES: tuple[Stage, ...] = (
    Stage("gait", "nominal gait, eq. 13 optimum and the paper's (phi0, theta_dot*) pair",
          "rimless_jax.experiments.gait", 12, 7),
    Stage("slope_sweep", "slope sweep: phi*, phi_min, phi0, gait, cost of transport",
          "rimless_jax.experiments.slope_sweep", 3, 3),
    Stage("controllers", "DT fit (Table 2), DLQR gain K, CT transverse LQR (Fig. 2)",
          "rimless_jax.experiments.controller_design", 3, 10),
    Stage("closed_loop", "full-model closed loop with PFL (Fig. 3), Remark 2, varying slope",
          "rimless_jax.experiments.closed_loop", 13, 131),
    Stage("roa", "regions of attraction: SOS and empirical (Fig. 4, epsilon_ROA)",
          "rimless_jax.experiments.roa", 28, 272),
    Stage("full_roa", "full model's 3-D ROA under PFL (DT/CT): slices, proven ellipsoid (full run only)",
          "rimless_jax.experiments.full_roa", 0, 130, full_only=True),
    Stage("continuation", "gait continuation in the DT gain K: branch point, period doubling, branch switching",
          "rimless_jax.experiments.continuation", 12, 18),
    Stage("metastability", "rough terrain: mean first passage time vs slope sigma (Markov chain, Monte Carlo)",
          "rimless_jax.experiments.metastability", 9, 622),
    Stage("manipulator", "thesis ch. 3: Table 3.3 and the Pareto front (Fig. 3.2)",
          "rimless_jax.experiments.manipulator", 3, 11),
    Stage("mechanism", "mechanism design (Remark 1): impact proxy and cost of transport",
          "rimless_jax.experiments.mechanism_design", 2, 29),
    Stage("tuning", "controllers tuned by gradient for a wider ROA (DT gain K; CT k(theta), full run)",
          "rimless_jax.experiments.tuning", 14, 345),
    Stage("checks", "independent checks and their residuals",
          "rimless_jax.experiments.checks", 14, 19),
)
"""Every stage, in the order ``reproduce`` runs them."""

__all__ = ["STAGES", "Stage"]
