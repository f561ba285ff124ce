"""The full model's empirical 3-D ROA under PFL (DT and CT references) as a ``reproduce`` stage.

``run(out_dir, quick) -> dict``: :func:`rimless_jax.experiments.roa.run_full` with
:data:`~rimless_jax.experiments.roa.FULL_RUN_SAMPLES` samples per loop and
:data:`~rimless_jax.experiments.roa.FULL_RUN_GRID` points per slice axis (``full_roa.png``,
``full_roa.json``); the record keeps each loop's :data:`~rimless_jax.experiments.roa.FULL_REPORT_KEYS`
under ``full_model_roa``. A full-run stage only (``Stage.full_only``: ~2-2.5 min on 2 cores, where the quick
run's whole budget is 60 s); no seed has a full-model ROA, so the report gives ours alone.
"""

from __future__ import annotations

from rimless_jax.experiments.roa import FULL_RUN_GRID, FULL_RUN_SAMPLES, full_record, run_full

NOTES = [
    "Full model (no seed has it): the empirical 3-D region of attraction of (phi, theta_dot, phi_dot) at theta = 0 "
    "under PFL (k_p = 100, k_d = 20) tracking the DT and the CT reference, Monte Carlo in a box around each loop's "
    "own cycle (analysis.full_roa); for DT also an ellipsoid proven by ball arithmetic on the true loop "
    "(analysis.validated_full), tiny beside the empirical region (its contraction bound limits it); 'sound' is "
    "null when no sample falls inside it.",
]


def run(out_dir, quick: bool = False) -> dict:
    """The 3-D study for both loops (``quick`` is not used: a full-run stage, ``Stage.full_only``)."""
    summary = run_full(out_dir, n_samples=FULL_RUN_SAMPLES, n_grid=FULL_RUN_GRID)
    return {"full_model_roa": full_record(summary), "seconds": summary["seconds"],
            "figures": summary["figures"], "notes": NOTES}
