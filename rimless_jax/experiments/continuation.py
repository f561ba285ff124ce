"""Gait continuation and bifurcations (issue 13, part 1): a stage of ``rimless-jax reproduce``.

``run(out_dir, quick) -> dict`` writes ``continuation.png`` (the DT-controlled wheel continued in
its gain K from −0.5 to 1.5 s at the paper's φ0, Table 1 parameters, level ground: the branch
θ̇ = θ̇*, its branch point K₊ and period doubling K₋, the period-2 branch born at K₋ and both
halves of the branch crossing at K₊, with the orbit diagram of the period-doubling cascade by
batched iteration beside them) and ``continuation.json`` (every branch's report), both
atomically. Each located point is set beside an independent truth:

* K₊ and K₋ against (±1 − A)/B of the linearised loop, A = ∂P/∂θ̇ and B = ∂P/∂φ by autodiff of the
  closed-form map at the open-loop cycle (``continuation.dt_gain_crossings``);
* the crossing branch against the closed-form constant-φ cycle: each of its points (θ̇, K) is the
  open-loop cycle at the torso angle the law holds there, φ = φ0 + K (θ̇ − θ̇*);
* the open-loop branch in φ, continued from 0.5 rad downwards, ends at the walking boundary: against
  the closed form's φ_min (``poincare.find_walking_boundary``).

The full run adds the full model under PFL (eq. 11) tracking φ0, continued in k_d from 2 to 0.001
1/s on the θ engine (``continuation.continue_pfl_gain``): its Neimark–Sacker point.
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.continuation import BifurcationType, continue_gait, continue_pfl_gain, dt_gain_crossings, gait_problem
from rimless_jax.experiments.io import save_figure, write_json
from rimless_jax.model import WheelParams, paper
from rimless_jax.plotting import bifurcation_figure
from rimless_jax.poincare import exact_limit_cycle, find_walking_boundary

K_RANGE = (-0.5, 1.5)
"""The DT gain's range [s] (the issue's example)."""
PHI_START = 0.5
"""Start of the open-loop branch in φ [rad]; it is continued downwards to the walking boundary."""
KD_RANGE = (2.0, 0.001)
"""Full run: the PFL damping gain's range [1/s] (k_p = 100 1/s²)."""
ORBIT_VALUES = 200
"""K values of the stage's orbit diagram (the CLI's ``--orbit`` grid)."""

NOTES = [
    "Closed-form reduced map (poincare.exact), Table 1 parameters, level ground, the paper's phi0; the DT law holds "
    "phi = clip(phi0 + K (theta_dot - theta_dot*)) over each step, so theta_dot* is a fixed point for every K.",
    "At K+ the multiplier A + B K crosses +1 without a turn of K: a transcritical branch point. The crossing "
    "branch (algebraic bifurcation equation, continuation.switching) is the family of constant-phi cycles, each a "
    "fixed point of the loop at the one gain that makes the law hold its phi; stability is exchanged at K+.",
    "At K- the multiplier crosses -1: the period-2 branch (fixed points of P o P) is continued from there.",
]


def _by_type(branch, kind):
    return [b for b in branch.bifurcations if b.type == kind]


def _crossing_error(problem, branch) -> float:
    """max |θ̇ − θ̇*(φ)| over the branch, φ = φ0 + K (θ̇ − θ̇*), θ̇*(φ) the closed-form cycle."""
    m = problem.map
    y, K = branch.section_states[:, 0], branch.values
    phi = float(m.phi0) + K * (y - float(m.theta_dot_star))
    cycle = jax.jit(jax.vmap(lambda ph: exact_limit_cycle(ph, m.params).theta_dot))
    return float(np.max(np.abs(np.asarray(cycle(jnp.asarray(phi))) - y)))


def _stability(branch) -> str:
    return "all stable" if branch.stable.all() else "all unstable" if not branch.stable.any() else "mixed"


def _dt_gain(params: WheelParams) -> tuple[dict, list, tuple]:
    problem = gait_problem("K", *K_RANGE, params=params, phi=paper.PHI0, controller="dt")
    branch = problem.branch()
    (bp,), (pd,) = _by_type(branch, BifurcationType.BRANCH_POINT), _by_type(branch, BifurcationType.PERIOD_DOUBLING)
    lin = dt_gain_crossings(paper.PHI0, params)
    period2 = problem.period_two(pd)
    crossing = [(side, problem.crossing(bp, side)) for side in (1, -1)]
    rec = {
        "K_plus": {"continuation": bp.value, "linearised": lin.K_plus, "difference": bp.value - lin.K_plus},
        "K_minus": {"continuation": pd.value, "linearised": lin.K_minus, "difference": pd.value - lin.K_minus},
        "A": lin.A, "B": lin.B,
        "branch_points": len(branch.values),
        "period2": {"points": len(period2.values), "end": period2.end},
        "crossing": [{"side": side, "end": b.end, "points": len(b.values),
                      "K_range": [float(b.values.min()), float(b.values.max())],
                      "theta_dot_range": [float(b.section_states[:, 0].min()), float(b.section_states[:, 0].max())],
                      "max_theta_dot_error": _crossing_error(problem, b), "stability": _stability(b),
                      # off the parent branch θ̇ = θ̇*: the error above would be ~0 there too
                      "min_departure": float(np.min(np.abs(b.section_states[1:, 0] - float(problem.map.theta_dot_star))))}
                     for side, b in crossing],
    }
    reports = [branch.report(), period2.report(), *({**b.report(), "side": side} for side, b in crossing)]
    # the period-doubling cascade beside the continued branches: batched iteration over the K range
    orbit = problem.orbit_diagram(branch, ORBIT_VALUES)
    return rec, reports, (branch, period2, [b for _, b in crossing], orbit)


def _phi_branch(params: WheelParams) -> tuple[dict, dict]:
    branch = continue_gait("phi", PHI_START, float(params.slope) + 1e-3, params=params)
    pm = find_walking_boundary(params)
    (wb,) = _by_type(branch, BifurcationType.WALKING_BOUNDARY) or (None,)
    value = None if wb is None else wb.value
    return {"end": branch.end, "walking_boundary": {"continuation": value, "closed_form": pm,
                                                     "difference": None if value is None else value - pm}}, branch.report()


def _pfl_kd(params: WheelParams) -> tuple[dict, dict]:
    branch = continue_pfl_gain("kd", *KD_RANGE, params=params, phi0=paper.PHI0)
    ns = _by_type(branch, BifurcationType.NEIMARK_SACKER)
    return {"end": branch.end, "points": len(branch.values),
            "neimark_sacker": [b.value for b in ns]}, branch.report()


def run(out_dir, quick: bool = False) -> dict:
    """Continue the branches (module docstring); write the figure and the JSON; return the record."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = WheelParams()
    dt, reports, (branch, period2, crossing, orbit) = _dt_gain(params)
    phi, phi_report = _phi_branch(params)
    rec = {"dt_gain": dt, "phi_branch": phi, "quick": bool(quick)}
    payload = {"dt_gain_branches": reports, "phi_branch": phi_report}
    if not quick:
        rec["pfl_kd"], payload["pfl_kd_branch"] = _pfl_kd(params)
    save_figure(bifurcation_figure(branch, [period2], orbit=orbit, crossing=crossing), out / "continuation.png", dpi=110)
    rec["seconds"] = time.perf_counter() - t0
    write_json(out / "continuation.json", {**payload, "record": rec, "notes": NOTES})
    return {**rec, "figures": ["continuation.png"], "notes": NOTES}
