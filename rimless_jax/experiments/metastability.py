"""Metastable walking on rough terrain (issue 13): the mean first passage time against σ.

``run(out_dir, quick) -> dict`` (a stage of ``rimless-jax reproduce``) writes
``metastability.png`` (left: MFPT against σ on a log axis for each controller, Markov chain
and Monte Carlo; right: the chain's quasi-stationary distributions) and ``metastability.json``
(every run's ``MetastabilityResult.report``), both atomically. Table 1 parameters, level mean
slope, the paper's φ0; the controllers are designed on level ground and not told the terrain.

* quick (≤ 30 s on 2 cores): open loop on three σ and DT on two (chain, at most 4 mesh levels: a
  mesh that has not converged by then says so), Monte Carlo with 4096 walkers for the open loop
  at σ = 1°.
* full: open loop and DT on eight σ (chain, at most 5 levels), Monte Carlo with 10⁵ walkers at
  two σ each; CT (integrated reduced model, its chain at most 4 levels: each transition is an
  integrated step) on four larger σ, with 4096 walkers at one; the full model under PFL (eq. 11)
  tracking DT and CT (1000 walkers each) by Monte Carlo at one σ each (the θ engine, see NOTES).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from rimless_jax.analysis.metastability import build_engine, metastability
from rimless_jax.experiments.io import save_figure, write_json
from rimless_jax.model import WheelParams, paper
from rimless_jax.plotting import mfpt_sweep_figure

QUICK = {
    "none": {"sigma_deg": (0.6, 1.0, 1.5), "levels": 4, "mc": {1.0: 4096}},
    "dt": {"sigma_deg": (1.0, 1.5), "levels": 4, "mc": {}},
}
FULL = {
    "none": {"sigma_deg": (0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0), "levels": 5, "mc": {0.6: 100_000, 1.0: 100_000}},
    "dt": {"sigma_deg": (0.5, 0.6, 0.8, 1.0, 1.25, 1.5, 2.0), "levels": 5, "mc": {0.8: 100_000, 1.0: 100_000}},
    "ct": {"sigma_deg": (1.5, 2.0, 2.5, 3.0), "levels": 4, "mc": {2.5: 4096}},
}
FULL_MODEL = {"dt": (1.0, 1000), "ct": (2.5, 1000)}
"""Full model under PFL: controller → (σ [deg], walkers)."""

NOTES = [
    "Slopes i.i.d. N(0, sigma^2) per terrain segment (step k on slope k until heel-strike, on slope k+1 after it, "
    "control.terrain's kink rule); MFPT = steps completed before the first fall or stall, from the nominal "
    "cycle state. Controllers are designed on level ground and do not know the terrain.",
    "Markov chain on (theta_dot, slope): theta_dot alone is not Markov (consecutive steps share a slope). The slope "
    "is discretised into equal-width bins in (slope - mean)/sigma (variance matched); the mesh is refined until "
    "the MFPT changes by < 2 %, from the third mesh on ('mesh_converged'; the CT chain, whose transitions are "
    "integrated steps, is capped at 4 levels; at sigma = 2.5 deg it converges there, 1.05 %).",
    "markov_eigen = 1/(1 - lambda2) - 1 counts completed steps from the quasi-stationary distribution; the MFPT "
    "from the nominal start differs from it by the O(1) transient.",
    "Monte Carlo walkers censored at max_steps (20 x the chain's MFPT) are counted; the comparison 'agree' "
    "(|MC - Markov| <= 3 s.e. + the last mesh change) is made only without censoring.",
    "Full model under PFL: integrated on the theta engine (metastability.FULL_CONFIG). Where the CT reference "
    "reaches the torso range's clip its rate jumps and the PFL torque switches between tracking and holding, a "
    "sliding mode the adaptive time engine cannot step through (it ended a third of the walks at sigma = 2.5 deg "
    "with status max_steps); the fixed theta steps pass through it, and on the same terrains 175 of 200 walkers "
    "end at the same step on both engines, the rest as falls (stall). The DT reference (held per step) has no "
    "such switch: its full-model MFPT matches the reduced model's chain.",
]


def _runs(plan: dict, base_kw: dict) -> list:
    out = []
    p = base_kw["params"]
    for ctrl, spec in plan.items():
        engine = build_engine(p, ctrl, paper.PHI0)  # one design per controller for the whole sweep
        for s in spec["sigma_deg"]:
            walkers = spec["mc"].get(s)
            out.append(metastability(math.radians(s), controller=ctrl, method="both" if walkers else "markov",
                                     max_levels=spec["levels"], walkers=walkers or 2, engine=engine, **base_kw))
    return out


def _row(r) -> dict:
    """The numbers of one run for the stage record (the QSDs stay in metastability.json)."""
    rep = r.report()
    return {k: rep.get(k) for k in ("controller", "model", "sigma", "mfpt_steps", "lambda2", "mesh_size",
                                    "mesh_converged", "mesh_changes", "walkers", "stderr", "censored", "failures",
                                    "z_score",
                                    "agree", "seconds") if k in rep}


def run(out_dir, quick: bool = False) -> dict:
    """Run the sweep (see the module docstring) and write the figure and the JSON."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base_kw = {"params": WheelParams(), "progress": False}
    results = _runs(QUICK if quick else FULL, base_kw)
    if not quick:
        for ctrl, (s, walkers) in FULL_MODEL.items():
            results.append(metastability(math.radians(s), controller=ctrl, model="full", method="montecarlo",
                                         walkers=walkers, max_steps=20_000, **base_kw))
    save_figure(mfpt_sweep_figure(results), out / "metastability.png", dpi=110)
    seconds = time.perf_counter() - t0
    write_json(out / "metastability.json", {"runs": results, "notes": NOTES, "quick": bool(quick), "seconds": seconds})
    rows = [_row(r) for r in results]
    compared = [r for r in rows if r.get("agree") is not None]
    return {
        "runs": rows,
        "all_compared_agree": all(r["agree"] for r in compared) if compared else None,
        "n_compared": len(compared),
        "all_meshes_converged": all(r["mesh_converged"] for r in rows if "mesh_converged" in r),
        "seconds": seconds,
        "figures": ["metastability.png"],
        "notes": NOTES,
    }
