"""Paper Fig. 4 / thesis Fig. 4.4: regions of attraction of the DT and CT controllers.

``run(out_dir, quick) -> dict`` (a stage of ``rimless-jax reproduce``) runs the study
(``analysis.study``) and the DT loop's (θ, θ̇) map, and writes ``roa.png`` and ``roa.json``, both
atomically (tmp + ``os.replace``). The figure (drawn by :func:`rimless_jax.plotting.roa.roa_figure`,
all in absolute θ̇, legends outside the axes):

* DT at θ = 0: the exact ROA (closed form), the validated interval (the only certified set: ball
  arithmetic on the true map), the empirical interval; the SOS estimates of the degree-2 fit and
  of the Taylor map faint, labelled unsound diagnostics.
* CT per section θ: the empirical band, the single-level SOS tube (sampled-sound, NOT certified),
  the per-section SOS slices faint as an unsound diagnostic, the open loop for contrast.
* the DT loop over (θ, θ̇): two colours, recovered (walked every step and converged) against
  failed, with the certified interval at θ = 0 on top.

``python experiments/roa.py [--quick] [--out DIR]`` is the command-line caller.

ε_ROA is CT minus DT of the upper SOS bound at θ = 0 (the direction the paper discusses:
starting with too large a wheel velocity against the walking direction); the paper reports
``model.paper.EPSILON_ROA``. See the JSON's ``notes`` for why our numbers differ.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.empirical import ClosedFormEngine, steps_map
from rimless_jax.analysis.study import study
from rimless_jax.control import DTTorso
from rimless_jax.experiments.io import save_figure, write_json
from rimless_jax.model import WheelParams, paper
from rimless_jax.plotting.roa import StepsMap, roa_figure
from rimless_jax.results import to_jsonable

NOTES = [
    f"Our nominal gait at phi0 = {paper.PHI0_DEG} deg on level ground has theta_dot* = -1.074 rad/s "
    f"(paper: {paper.THETA_DOT_STAR}; "
    "the paper's value needs slope ~ -0.416 deg in this model), so all intervals are in a different place.",
    "The paper's DT SOS uses its degree-2 least-squares fit of the map over a wide sample range; that "
    "fit misses the stall/backward-roll failure (a non-polynomial edge of the map's domain), so its "
    "level set is far larger than the true ROA and fails the soundness check. The same holds for the "
    "Taylor expansion of the exact map beyond its radius of convergence.",
    "CT certified (full run): analysis.validated_ct proves, by ball arithmetic on the true reduced closed loop "
    "(theta as the independent variable, E = theta_dot^2 a scalar monotone flow, validated Taylor steps), that "
    "every start on theta = 0 with y in the interval walks and converges. It covers theta_dot0 < 0 only: a start "
    "above y = -theta_dot*(0) first rolls back and turns (E = 0, where theta is no coordinate), and at theta = 0 "
    "the CT loop's empirical upper end lies beyond it (theta_dot0 > 0), so the roll-back edge caps the certified "
    "fraction of the empirical upper end (the report row gives both). The lower end is the sampling grid's. At "
    "theta = 0 it is a cover of the section; at the other sections the certified "
    "interval is the set of starts proven (same ball arithmetic, analysis.validated_ct.certify_ct_section) to reach "
    "theta = 0 inside that cover (the full run certifies 4 sections besides theta = 0): per-section proven "
    "intervals, not the thesis' tube with a level rho(theta).",
    "CT 'sos' are per-section slice estimates: each proves only V-dot < 0 on |y| < sqrt(rho_i/p(theta_i)) "
    "for the Taylor model (in y) of the reduced flow's V-dot at that section, with the unclipped law "
    "phi0 + k y. That is not an invariant tube over theta, nothing between sections, not the impact step "
    "V(x+) <= V(x-), not the clipped law CTTorso runs, so not recovery of the hybrid system.",
    "CT 'sos_tube' is one level rho_tube over all sections (closer to thesis Thm 2.3.1's single compact "
    "D = {V <= rho}): min_i rho_i, capped so the phi clip is inactive (|y| < dist(phi0, clip)/|k|) and "
    "theta_dot < 0, and so that the exact reduced impact at the closed-loop phi maps the pre-impact slice "
    "|y| < sqrt(rho/p(-alpha)) into p(+alpha) x_perp+^2 < rho (checked on a dense 1-D grid, not proven). "
    "Interval per section: +-sqrt(rho_tube/p(theta_i)); sound_tube compares it with the samples.",
    "Each SOS level is reported as rho = min(rho_SDP, rho*), rho* from the real roots of dV (in one "
    "variable the roots are themselves a proof); status 'unverified' when rho_SDP > rho*(1 + 1e-6). "
    "sos_rho_sdp keeps the SDP value; sos_exactness_max_abs compares it with rho*.",
    "Intervals capped to the model's domain (sos_in_domain: DT where one step walks, CT theta_dot < 0) "
    "are reported beside.",
    "Eq. 12 as printed is infeasible (it equals -rho at y = 0); we use y^2 (V - rho) + lambda dV SOS.",
]


DT_MAP_CONV_TOL = 0.05
"""Convergence tolerance of a recovered run of the DT map [rad/s] (as the study's ``conv_tol``)."""


def _dt_map(design, quick: bool, n_steps: int) -> StepsMap:
    """Runs of the DT loop from a (θ, θ̇) grid (closed-form engine: exact, cheap)."""
    eng = ClosedFormEngine(design.params, DTTorso(design), design.theta_dot_star, jnp.asarray(DT_MAP_CONV_TOL), n_steps)
    a = float(design.params.alpha)
    th = np.linspace(-a, a, 41 if quick else 161)
    thd = np.linspace(-5.0, 2.5, 61 if quick else 301)
    steps, rec = steps_map(eng, th, thd, progress=False)
    return StepsMap(theta=th, theta_dot=thd, steps=steps, recovered=rec, n_steps=n_steps, conv_tol=DT_MAP_CONV_TOL)


def run(out_dir, quick: bool = False) -> dict:
    """Compute Fig. 4 (quick: 5 sections, 21 samples; full: 15 sections, 61 samples)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    kw = dict(n_sections=5, n_samples=21, n_steps=15, n_bisect=8) if quick else \
        dict(n_sections=15, n_samples=61, n_steps=25, n_bisect=12)
    # the CT certificate at θ = 0 (~65 s) and 4 more sections (the two ends and two between, ~20 s
    # each); the other 10 would add ~3.5 min (rimless-jax roa --certify-ct does them all)
    raw = study(WheelParams(), paper.PHI0, progress=False, full_model=not quick, ct_certificate=not quick,
                ct_certificate_sections=4, **kw)
    s, dt, ct = raw.summary, raw.summary.dt, raw.summary.ct
    dmap = _dt_map(raw.designs["dt"], quick, kw["n_steps"])
    # the legends lie outside the axes: "tight" keeps them on the canvas
    save_figure(roa_figure(s, dmap), out / "roa.png", bbox_inches="tight")
    seconds = time.perf_counter() - t0
    write_json(out / "roa.json", {
        **s.report(), "seconds": seconds,
        "dt_map": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dataclasses.asdict(dmap).items()},
        "notes": NOTES, "quick": bool(quick),
    })
    i0 = ct.theta.index(0.0)
    rho = [(a, b) for r in (dt, ct)
           for a, b in zip(np.atleast_1d(r.sos_rho_sdp), np.atleast_1d(r.sos_exact_rho))
           if a is not None and b is not None]
    return to_jsonable({
        "sos_exactness_max_abs": max((abs(a - b) for a, b in rho), default=None),
        "soundness_violations": {"dt": len(dt.violations), "ct": len(ct.violations)},
        "soundness_violations_ct_tube": ct.n_violations_tube,
        "epsilon_roa": s.epsilon_roa,
        "epsilon_roa_in_domain": s.epsilon_roa_in_domain,
        "epsilon_roa_empirical": s.epsilon_roa_empirical,
        "paper_epsilon_roa": paper.EPSILON_ROA,
        "dt_sos_theta0": dt.sos[0],
        "dt_sos_taylor_theta0": dt.sos_taylor[0],
        "dt_empirical_theta0": dt.empirical[0],
        "ct_sos_theta0": ct.sos[i0],
        "ct_empirical_theta0": ct.empirical[i0],
        "ct_sos_tube_theta0": ct.sos_tube[i0],
        "ct_tube_rho": ct.sos_tube_rho,
        "ct_tube_caps": ct.sos_tube_caps,
        "ct_tube_sound": ct.sound_tube,
        "dt_sos_sound": dt.sos_sound,
        "dt_certified_theta0": dt.certified[0],
        "dt_certified_sound": dt.sound[0],
        "dt_certified_fraction_of_true_upper": dt.certified_fraction_of_true_upper[0],
        "dt_exact_theta0": dt.exact[0],
        "ct_certified_theta0": ct.certified[i0] if ct.certified is not None else None,
        "ct_certified_sound": ct.sound[i0] if ct.sound is not None else None,
        "ct_certified_fraction_of_empirical_upper": (ct.certified_fraction_of_empirical_upper[i0]
                                                     if ct.certified is not None else None),
        "ct_certified_rollback_edge": ct.certified_rollback_edge[0] if ct.certified is not None else None,
        "ct_certified_sections": ct.certified,
        "ct_certified_sections_theta": ct.theta if ct.certified is not None else None,
        "ct_certified_sections_sound": ct.sound if ct.certified is not None else None,
        "ct_certified_seconds": ct.certified_seconds,
        "epsilon_roa_certified": s.epsilon_roa_certified,
        "ct_sound": ct.sos_sound,
        "dt_sound_in_domain": dt.sound_in_domain,
        "ct_sound_in_domain": ct.sound_in_domain,
        "ct_max_relative_truncation_error": max(ct.relative_truncation_error),
        "full_model": s.full_model,
        "seconds": seconds,
        "figures": ["roa.png"],
        "notes": NOTES,
    })


FULL_RUN_SAMPLES = 20_000
"""3-D samples per loop in the full ``reproduce`` run's ``full_roa`` stage (binomial standard error of the
recovered fraction ≈ 0.12 % at the measured 97 %, 0.35 % at worst; ``rimless-jax roa --full`` draws 1e5)."""

FULL_RUN_GRID = 60
"""Points per axis of the full run's 2-D slices (``run_full``'s own full default: 100)."""

FULL_REPORT_KEYS = ("volume_fraction", "empirical_volume", "empirical_volume_standard_error", "box_volume",
                    "n_samples", "fixed_point", "multipliers", "certified_volume", "certified_fraction_of_empirical",
                    "certified_sound", "certified_samples_inside", "certified_reason", "seconds")
"""The keys of each loop's ``FullROA.report()`` that the stage record (results.json, report.md) keeps;
``full_roa.json`` has them all."""


def full_record(summary: dict) -> dict:
    """The stage record's ``full_model_roa``: each loop's :data:`FULL_REPORT_KEYS` of ``run_full``'s summary."""
    return {c: {k: r[k] for k in FULL_REPORT_KEYS} for c, r in summary["full"].items()}


def run_full(out_dir, quick: bool = False, *, n_samples: int | None = None, n_grid: int | None = None) -> dict:
    """The full model's empirical 3-D ROA under PFL for DT and CT (``analysis.full_roa``): writes
    ``full_roa.png`` (2-D slices through each cycle, with the DT loop's proven ellipsoid) and
    ``full_roa.json`` (the 3-D Monte-Carlo volumes, the certificate, the slices' recovered
    fractions), atomically. The full ``reproduce`` run's ``full_roa`` stage
    (``experiments.full_roa``) calls it with :data:`FULL_RUN_SAMPLES` and :data:`FULL_RUN_GRID`.

    Arguments:
        out_dir: the output folder.
        quick: 40 × 40 slices and 4000 samples (full: 100 × 100 and 100 000).
        n_samples: override the 3-D sample count.
        n_grid: override the slices' points per axis.

    Returns:
        The JSON-able summary written to ``full_roa.json``.
    """
    from rimless_jax.analysis.full_roa import full_loop, full_model_roa, full_model_roa_slices
    from rimless_jax.plotting.full_roa import full_roa_figure

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_grid = int(n_grid) if n_grid is not None else (40 if quick else 100)
    n = int(n_samples) if n_samples is not None else (4000 if quick else 100_000)
    p = WheelParams()
    slices, vols, res, cert = {}, {}, {}, {}
    for c in ("dt", "ct"):
        loop = full_loop(p, paper.PHI0, c)
        r = full_model_roa(p, paper.PHI0, c, n_samples=n, loop=loop, progress=False, certify=True)
        cert[c] = r.certified
        slices[c] = full_model_roa_slices(p, paper.PHI0, c, n=n_grid, loop=loop, progress=False)
        vols[c] = f"3-D: {r.volume_fraction:.1%} of the box ({r.n_samples} samples)"
        res[c] = {**r.report(), "slice_recovered_fraction": [float(np.mean(s.recovered)) for s in slices[c]],
                  "slice_planes": [[*s.axes, s.fixed[0]] for s in slices[c]]}
    save_figure(full_roa_figure(slices, vols, cert), out / "full_roa.png", bbox_inches="tight")
    summary = to_jsonable({"full": res, "quick": bool(quick), "seconds": time.perf_counter() - t0,
                           "figures": ["full_roa.png"]})
    write_json(out / "full_roa.json", summary)
    return summary
