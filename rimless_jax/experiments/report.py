"""``report.md``: our numbers beside the seeds', with the reason wherever they differ.

Built only from ``results.json`` (the stage records of ``reproduce``), so every number in
the report is also in the machine-readable file. No value here is tuned to match a seed:
the seed values are quoted, ours are computed, and the "why" column says what differs in
the set-up (an unstated slope, a sampling range, a corrected SOS program, unstated masses).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rimless_jax.model import paper


def seed_number(x: float) -> str:
    """A seed's number as the seed prints it: ``repr`` digits, with a true minus sign (U+2212)."""
    return f"{x}".replace("-", "−")


_PHI0 = f"{paper.PHI0_DEG}°"
_THD = seed_number(paper.THETA_DOT_STAR)


def get(d: Any, path: str, default: Any = None) -> Any:
    """``get(results, 'a.b.c')``: nested lookup that tolerates missing stages and keys."""
    for key in path.split("."):
        if isinstance(d, dict) and key in d:
            d = d[key]
        elif isinstance(d, list) and key.isdigit() and int(key) < len(d):
            d = d[int(key)]
        else:
            return default
    return d


def fmt(x: Any, digits: int = 5) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return str(x)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(fmt(v, min(digits, 4)) for v in x) + "]"
    if isinstance(x, dict):
        return ", ".join(f"{k} = {fmt(v, digits)}" for k, v in x.items())
    if isinstance(x, float):
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.2e}"
        return f"{x:.{digits}g}"
    return str(x)


def _printed_decimals(x: float) -> int:
    """Decimals the seed prints ``x`` with (``repr``): 18.26 → 2, 0.5 → 1, 3e-05 → 5."""
    text = repr(float(x)).lower()
    mantissa, _, exp = text.partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa and mantissa.split(".")[1] != "0" else 0
    return max(decimals - (int(exp) if exp else 0), 0)


def matches(seed: Any, ours: Any) -> str:
    """The "matches the seed?" cell: ✓ when ours rounds to the seed's printed digits (|ours −
    seed| ≤ half a unit of the seed's last printed decimal), "differs" otherwise, "—" when
    there is no seed number or no number of ours (the "why" column then carries the note)."""
    if not (isinstance(seed, (int, float)) and isinstance(ours, (int, float))) or isinstance(ours, bool):
        return "—"
    if not (math.isfinite(seed) and math.isfinite(ours)):
        return "—"
    half_unit = 0.5 * 10.0 ** (-_printed_decimals(seed))
    return "✓" if abs(float(ours) - float(seed)) <= half_unit * (1 + 1e-9) else "differs"


def _diff(seed: Any, ours: Any) -> str:
    if isinstance(seed, (int, float)) and isinstance(ours, (int, float)):
        return fmt(float(ours) - float(seed), 3)
    return "—"


def _cell(text: str) -> str:
    """A markdown table cell: a literal | would end the cell."""
    return str(text).replace("|", "\\|")


class _Table:
    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str, str, str]] = []

    def add(self, quantity: str, seed: Any, ours: Any, why: str = "", digits: int = 5) -> None:
        row = (quantity, fmt(seed, digits), fmt(ours, digits), _diff(seed, ours), matches(seed, ours), why)
        self.rows.append(tuple(_cell(c) for c in row))

    def markdown(self) -> str:
        head = ("| quantity | seed | ours | ours − seed | matches the seed? | why they differ / note |\n"
                "|---|---|---|---|---|---|\n")
        return head + "".join(f"| {' | '.join(r)} |\n" for r in self.rows)


def _deg(x: Any) -> Any:
    return math.degrees(x) if isinstance(x, (int, float)) else None


CAPTIONS = {
    "slope_sweep.png": "φ*, φ_min and φ0 against the slope, with θ̇*, speed and cost of transport of the nominal gait",
    "fig2_ct_design.png": "Fig. 2 analogue: a(θ), b(θ), the periodic-Riccati gain k(θ) and φ_ref over (θ, θ̇)",
    "fig3_closed_loop.png": "Fig. 3 analogue: full model from the paper's initial state under the DT and CT references (PFL, eq. 11)",
    "terrain.png": "CT and DT controllers on a per-step varying slope",
    "terrain_ct.gif": "animation of the CT-controlled wheel on the varying slope",
    "roa.png": "Fig. 4 analogue: SOS and empirical regions of attraction against θ (left), DT steps-to-failure map (right)",
    "full_roa.png": "full model under PFL (no seed has it): recovered/failed slices (φ, θ̇) and (θ̇, φ̇) through each "
                    "loop's cycle, with the DT loop's proven ellipsoid",
    "pareto.png": "thesis Fig. 3.2: certified Pareto front of GII vs GDI with three designs drawn",
    "mechanism_design.png": "cost of transport against φ, and the objective landscapes of the two mechanism designs",
    "tuning.png": "controllers tuned by gradient: DT surrogate and exact ROA upper end against K, the surrogate over "
                  "the Adam iterations, exact recovered intervals at θ = 0 before and after",
    "continuation.png": "continuation (issue 13): the DT-controlled wheel in its gain K, θ̇ at θ = 0 and max |μ| "
                        "(stable solid, unstable dashed), with the period-2 branch born at K₋ and the crossing branch "
                        "of constant-φ cycles at the branch point K₊",
    "metastability.png": "rough terrain (issue 13): mean first passage time against the slope σ (log axis), Markov chain and "
                         "Monte Carlo, with the chain's quasi-stationary distributions",
}


def _full_roa_rows(t: _Table, full: dict | None) -> None:
    """The full model's 3-D ROA (the full run's ``full_roa`` stage): no seed has one."""
    for c in ("dt", "ct"):
        f = get(full, c)
        if f is None:
            t.add(f"full model under PFL ({c.upper()} reference): 3-D ROA, recovered fraction of the sampling box",
                  None, None, "full run only")
            continue
        t.add(f"full model under PFL ({c.upper()} reference): 3-D ROA, recovered fraction of the sampling box", None,
              f["volume_fraction"], f"{f['n_samples']} samples of (φ, θ̇, φ̇) at θ = 0: empirical volume "
              f"{fmt(f['empirical_volume'])} ± {fmt(f['empirical_volume_standard_error'], 2)} of "
              f"{fmt(f['box_volume'])} rad·(rad/s)² (Monte Carlo; the box cuts the region); the seeds have no "
              "full-model ROA (analysis.full_roa)")
        if f["certified_volume"] is not None:
            inside = f["certified_samples_inside"]
            check = (f"sound: {fmt(f['certified_sound'])} ({inside} samples inside, every one must recover)" if inside
                     else "no sample falls inside it, so these samples cannot check it "
                          "(benchmarks/check_full_certificate.py checks it against dense samples)")
            t.add(f"full model under PFL ({c.upper()} reference): proven ellipsoid volume (rad·(rad/s)²)", None,
                  f["certified_volume"], f"{fmt(f['certified_fraction_of_empirical'], 2)} of the empirical volume; "
                  f"{check}; ball arithmetic on the true loop, analysis.validated_full")
        else:
            t.add(f"full model under PFL ({c.upper()} reference): proven inner estimate", None, None,
                  f["certified_reason"] or "none proven")


def _comparison_table(st: dict) -> str:
    t = _Table()
    g = get(st, "gait.result", {})
    t.add("φ0 (deg), Table 1, level ground", paper.PHI0_DEG, _deg(get(g, "level.phi0")),
          "procedure of §3.5 done exactly: φ0 = max(φ*, φ_min); on level ground φ0 = φ* (interior)")
    t.add("θ̇* (rad/s) at that φ0, level ground", paper.THETA_DOT_STAR, get(g, "level.theta_dot"),
          "same gait as the row above")
    t.add(f"θ̇* (rad/s) at the paper's φ0 = {_PHI0}, level ground", paper.THETA_DOT_STAR,
          get(g, "paper_phi_level.theta_dot"), "the paper's slope is unstated; level ground is our default")
    t.add(f"slope (deg) where φ_min = {_PHI0}", None, _deg(get(g, "paper_pair.slope_boundary")),
          f"the only slope where the procedure gives φ0 = {_PHI0}; θ̇* there = {fmt(get(g, 'paper_pair.theta_dot_at_boundary'))} rad/s")
    t.add(f"slope (deg) where θ̇*({_PHI0}) = {_THD}", None, _deg(get(g, "paper_pair.slope_theta_dot")),
          f"there φ_min = {fmt(_deg(get(g, 'paper_pair.phi_min_at_slope_theta_dot')))}° > φ*, so the procedure "
          f"gives φ0 = φ_min, not {_PHI0}: no slope reproduces the paper's pair under our model")
    t.add("CoT-optimal φ (deg), level ground", None, _deg(get(g, "cot_optimal.phi")),
          f"true cost of transport {fmt(get(g, 'cot_optimal.cost_of_transport'))} vs "
          f"{fmt(get(g, 'cot_optimal.cost_of_transport_at_phi_star'))} at eq. 13's φ*; optimum at the stall boundary")
    c = get(st, "controllers.result", {})
    fit_note = (f"our fit over the paper's sampling box, at φ0 = {_PHI0}, level ground (θ̇* = "
                f"{fmt(get(c, 'theta_dot_star'))}); centred at the fixed point, so α00 is the fit's "
                "fixed-point error; the paper's centring is not stated")
    for key, v in paper.TABLE_2.items():
        ij = key[2:]
        t.add(f"Table 2 α{ij}", v, get(c, f"table2.fit2.coefficients.{key}"),
              fit_note if ij == "00" else "coefficients depend on the sampling range (see controllers/controller_design.json)")
    t.add("∂P/∂θ̇ at the fixed point: fit vs autodiff", get(c, "A_true"), get(c, "A_fit"),
          "'seed' column here is the exact autodiff value; the wide-box linear fit is far from it")
    t.add("∂P/∂φ at the fixed point: fit vs autodiff", get(c, "B_true"), get(c, "B_fit"), "as above")
    t.add("DLQR on the paper's Table 2 (Q = R = 1), u = +K y", paper.DT_GAIN_K, get(c, "paper_K_interpretation.dlqr_on_table2_QR1_u_eq_plus_K_y"),
          "the paper's |K| is reproduced; its sign is MATLAB's u = −K y. Used literally (φ_ref = φ0 + K y, "
          f"K = {seed_number(paper.DT_GAIN_K)}) the true loop has multiplier {fmt(get(c, 'paper_K_interpretation.closed_loop_true_if_phi_ref_plus_K'))} (unstable)")
    t.add("our DLQR gain K (s), u = φ − φ0 = K y", paper.DT_GAIN_K, get(c, "K"), "from our fit of the map (Q = R = 1)")
    t.add("CT closed-loop linear multiplier (transverse LQR)", None, get(c, "ct.linear_multiplier_closed_loop"),
          f"open loop {fmt(get(c, 'ct.linear_multiplier_open_loop'))}; Riccati periodic after {fmt(get(c, 'ct.riccati_periods'))} periods")
    cl = get(st, "closed_loop.result", {})
    for name in ("dt", "ct"):
        mult = get(cl, f"runs.{name}.actual_cycle.multipliers.abs")
        mult = ", ".join(fmt(m, 3) for m in mult) if mult else "— (full run only)"
        t.add(f"{name.upper()} full-model closed-loop cycle θ̇ (rad/s)", None,
              get(cl, f"runs.{name}.actual_cycle.theta_dot") or get(cl, f"runs.{name}.final_theta_dot"),
              f"nominal {fmt(get(cl, 'nominal_theta_dot'))}; |Floquet multipliers| (Newton on the 3-D map) {mult}; status "
              f"{get(cl, f'runs.{name}.status')}")
    t.add("Remark 2: motor work per step, CT blended to φ* (J)", None,  # the seeds give no number
          get(cl, "remark2.ct_blend.motor_work_per_step"),
          (f"plain CT {fmt(get(cl, 'remark2.ct.motor_work_per_step'))} J; blending saves "
           f"{fmt(100 * get(cl, 'remark2.work_saving_fraction'), 3)} % "
           f"per step but walks slower ({fmt(get(cl, 'remark2.ct_blend.speed'))} vs {fmt(get(cl, 'remark2.ct.speed'))} m/s)")
          if get(cl, "remark2") else "full run only")
    for amp, rec in (get(cl, "terrain.amplitudes", {}) or {}).items():
        t.add(f"varying slope ±{amp}° nominal amplitude: CT / DT steps walked", None, None,
              f"slopes {fmt(rec.get('slope_range_deg'))}°: CT {rec['ct']['status']} after {rec['ct']['steps']}, "
              f"DT {rec['dt']['status']} after {rec['dt']['steps']} steps")
    r = get(st, "roa.result", {})
    # the headline ε_ROA is the measured one; the SOS estimates follow beside it
    t.add("ε_ROA (rad/s), empirical (headline)", paper.EPSILON_ROA, get(r, "epsilon_roa_empirical"),
          f"measured by simulation (batched bisection); SOS estimate {fmt(get(r, 'epsilon_roa'))} in the next row")
    t.add("ε_ROA (rad/s), SOS, CT − DT upper bound at θ = 0", paper.EPSILON_ROA, get(r, "epsilon_roa"),
          f"different nominal gait (θ̇* = −1.07 vs {_THD}); the DT SOS uses the degree-2 fit, whose "
          "level set misses the stall edge (flagged unsound)")
    t.add("ε_ROA (rad/s), SOS capped to the model's domain", paper.EPSILON_ROA, get(r, "epsilon_roa_in_domain"), "")
    t.add("DT certified interval of y at θ = 0 (ball arithmetic on the true map)", None,
          get(r, "dt_certified_theta0"), f"exact ROA {fmt(get(r, 'dt_exact_theta0'))}; upper end "
          f"{fmt(get(r, 'dt_certified_fraction_of_true_upper'))} of the exact one; sound: "
          f"{fmt(get(r, 'dt_certified_sound'))} (analysis.validated; the papers have no proven ROA)")
    t.add("CT certified interval of y at θ = 0 (ball arithmetic on the true loop, θ̇0 < 0)", None,
          get(r, "ct_certified_theta0"), (f"empirical {fmt(get(r, 'ct_empirical_theta0'))}; upper end "
          f"{fmt(get(r, 'ct_certified_fraction_of_empirical_upper'))} of the empirical one (starts above "
          f"{fmt(get(r, 'ct_certified_rollback_edge'))} roll back first and are not covered); sound: "
          f"{fmt(get(r, 'ct_certified_sound'))} (analysis.validated_ct)") if get(r, "ct_certified_theta0")
          else "full run only")
    secs = get(r, "ct_certified_sections")
    if secs:
        snd = get(r, "ct_certified_sections_sound") or [None] * len(secs)
        shown = [f"{t:+.3f}: {fmt(iv)} (sound: {fmt(ok)})"
                 for t, iv, ok in zip(get(r, "ct_certified_sections_theta"), secs, snd) if iv[0] is not None and t != 0.0]
        t.add("CT certified intervals of y at the other sections (starts proven to reach the θ = 0 interval)", None,
              None, "; ".join(shown) + " (analysis.validated_ct.certify_ct_section; sound: no failing sample "
              "inside)" if shown else "none proven or asked for")
    t.add("ε_ROA (rad/s), certified, CT − DT upper end at θ = 0", paper.EPSILON_ROA, get(r, "epsilon_roa_certified"),
          "both validated intervals, both sound; the CT one stops at its roll-back edge" if
          get(r, "epsilon_roa_certified") is not None else "full run only (needs the CT certificate)")
    _full_roa_rows(t, get(st, "full_roa.result.full_model_roa"))
    t.add("DT SOS interval of y at θ = 0 (degree-2 fit, paper's method; not certified)", None, get(r, "dt_sos_theta0"),
          f"empirical {fmt(get(r, 'dt_empirical_theta0'))}; sound: {fmt(get(r, 'dt_sos_sound'))}")
    t.add("CT SOS slice interval of y at θ = 0", None, get(r, "ct_sos_theta0"),
          f"empirical {fmt(get(r, 'ct_empirical_theta0'))}; per-section slice estimate, sound: {fmt(get(r, 'ct_sound'))}")
    t.add("CT SOS tube interval of y at θ = 0 (one level set, impact and clip checked)", None,
          get(r, "ct_sos_tube_theta0"), f"sound: {fmt(get(r, 'ct_tube_sound'))}; caps on ρ: "
          f"{fmt(get(r, 'ct_tube_caps'))}")
    _continuation_rows(t, get(st, "continuation.result", {}))
    for row in get(st, "metastability.result.runs", []) or []:
        _metastability_row(t, row)
    m = get(st, "manipulator.result.table_3_3", {})
    for kind in ("kinematic", "dynamic"):
        for key in ("GII", "GDI", "l1", "l2"):
            why = ("GDI depends on the unstated masses (we use m1 = 1, m2 = 2, I = 0, fitted to this table)"
                   if key == "GDI" else "")
            t.add(f"Table 3.3 {kind} {key}", paper.THESIS_TABLE_3_3[kind][key], get(m, f"{kind}.{key}"), why)
    secs = get(st, "manipulator.result.seconds")
    n = len(get(st, "manipulator.result.gamma", []) or [])
    t.add(f"Pareto front time (min), {n} points", paper.THESIS_PARETO_MINUTES if n == paper.THESIS_PARETO_POINTS else None,
          secs / 60 if isinstance(secs, (int, float)) else None,
          "different machine; cvxpy Parameters reuse one compiled program")
    md = get(st, "mechanism.result", {})
    for key, label in (("impact_design", "Remark 1 design (eq. 13 over φ* ± 5°)"),
                       ("cot_design", "CoT design at a required speed")):
        if get(md, key):
            t.add(f"{label}: objective before → after", get(md, f"{key}.value_before"), get(md, f"{key}.value_after"),
                  f"optimum {fmt(get(md, f'{key}.optimum'))}, verified {fmt(get(md, f'{key}.verified'))}")
    _tuning_rows(t, get(st, "tuning.result", {}))
    return t.markdown()


def _continuation_rows(t: _Table, c: dict) -> None:
    """The ``continuation`` stage: located points beside their independent truths (no seed numbers)."""
    if not c:
        return
    for key, what, mu in (("K_plus", "branch point K₊ (multiplier +1)", "(1 − A)/B"),
                          ("K_minus", "period doubling K₋ (multiplier −1)", "(−1 − A)/B")):
        t.add(f"DT gain (s) at the {what}, by continuation", None, get(c, f"dt_gain.{key}.continuation"),
              f"linearised loop {mu} = {fmt(get(c, f'dt_gain.{key}.linearised'), 10)} (A, B autodiff of the closed "
              f"form); difference {fmt(get(c, f'dt_gain.{key}.difference'), 2)}", digits=10)
    for half in get(c, "dt_gain.crossing", []) or []:
        side = "larger" if half.get("side", 0) > 0 else "smaller"
        t.add(f"crossing branch at K₊ towards {side} K: largest θ̇ error against θ̇*(φ) (rad/s)", None, half.get("max_theta_dot_error"),
              f"{half.get('points')} points, K in {fmt(half.get('K_range'))}, {half.get('stability')}, ended: "
              f"{half.get('end')}; θ̇*(φ) the closed-form cycle at φ = φ0 + K (θ̇ − θ̇*); off the DT branch θ̇ = θ̇* "
              f"by ≥ {fmt(half.get('min_departure'), 2)} rad/s after its first point", digits=2)
    t.add("walking boundary φ_min (deg), end of the open-loop branch in φ", None,
          _deg(get(c, "phi_branch.walking_boundary.continuation")),
          f"closed form {fmt(_deg(get(c, 'phi_branch.walking_boundary.closed_form')), 10)}°; difference "
          f"{fmt(get(c, 'phi_branch.walking_boundary.difference'), 2)} rad", digits=10)
    ns = get(c, "pfl_kd.neimark_sacker")
    t.add("full model under PFL: Neimark–Sacker k_d (1/s), continued from 2 to 0.001", None,
          ns[0] if ns else None, "the impacts pump the torso oscillation below it" if ns else "full run only", digits=8)


def _tuning_rows(t: _Table, tu: dict) -> None:
    """The ``tuning`` stage: LQR against gradient-tuned gains by the exact ROA upper end at θ = 0."""
    for key, what in (("dt", "DT gain K"), ("ct", "CT gain k(θ), first Chebyshev coefficients")):
        r = get(tu, key)
        if not r:
            if key == "ct" and tu:
                t.add("CT exact ROA upper end y_hi at θ = 0 (rad/s), tuned", None, None, "full run only")
            continue
        t.add(f"{key.upper()} exact ROA upper end y_hi at θ = 0 (rad/s), {what} tuned by gradient", None,
              r.get("measure_after"),
              f"LQR design {fmt(r.get('measure_before'))} → tuned: {r.get('verdict')} (parameters "
              f"{fmt(r.get('parameters_before'))} → {fmt(r.get('parameters_after'))} s; local multiplier "
              f"{fmt(r.get('multiplier_before'), 3)} → {fmt(r.get('multiplier_after'), 3)})")
    if tu:
        t.add("DT roll-back bound on y_hi at θ = 0, any gain (rad/s)", None, get(tu, "dt_bound.y_hi"),
              f"the paper's K = {seed_number(paper.DT_GAIN_K)} used literally recovers only "
              f"{fmt(get(tu, 'paper_K.interval'))}")
    mf = get(tu, "dt_mfpt")
    if mf:
        sd = get(mf, "settings.sigma")
        t.add(f"DT mean first passage time (steps) at σ = {fmt(None if sd is None else math.degrees(sd), 3)}°, "
              "gain tuned for it (objective (b), |A + B K| ≤ 0.95)", None, mf.get("measure_after"),
              f"LQR gain {fmt(mf.get('measure_before'))} → tuned: {mf.get('verdict')} (K "
              f"{fmt(mf.get('parameters_before'))} → {fmt(mf.get('parameters_after'))} s, on the box "
              f"{fmt(get(mf, 'settings.K_bounds'))}; Markov-chain MFPT, resolution {fmt(mf.get('measure_resolution'))})")
    names = {"roa_upper_end": "ROA upper end y_hi at θ = 0", "mfpt": "MFPT"}
    for key, c in (get(tu, "cross_measures") or {}).items():
        ctrl = key.split("_")[0].upper()
        sd = get(c, "settings.sigma")
        at = f" at σ = {fmt(math.degrees(sd), 3)}°" if sd is not None else ""
        t.add(f"{ctrl} tuned for the {names.get(c.get('tuned_for'), c.get('tuned_for'))}: its "
              f"{names.get(c.get('measure'), c.get('measure'))}{at} ({c.get('unit')})", None, c.get("after"),
              f"the other objective's exact measure: LQR {fmt(c.get('before'))} → tuned {fmt(c.get('after'))} "
              f"(resolution {fmt(c.get('resolution'), 2)}); a controller tuned for one objective is not "
              "claimed better at the other")
    cm = get(tu, "ct_mfpt")
    if cm:
        sd = get(cm, "settings.sigma")
        t.add(f"CT mean first passage time (steps) at σ = {fmt(None if sd is None else math.degrees(sd), 3)}°, "
              "k(θ) tuned for it (objective (b))", None, cm.get("measure_after"),
              f"LQR law {fmt(cm.get('measure_before'))} → tuned: {cm.get('verdict')} (Δc "
              f"{fmt(cm.get('parameters_after'))} s; local multiplier {fmt(cm.get('multiplier_before'), 3)} → "
              f"{fmt(cm.get('multiplier_after'), 3)}; Monte Carlo MFPT of {get(cm, 'settings.measure_walkers')} walkers "
              f"on fresh slopes, resolution 2√2 s.e. = {fmt(cm.get('measure_resolution'))})")
    elif tu:
        t.add("CT mean first passage time (steps), k(θ) tuned for it (objective (b))", None, None, "full run only")
    if get(tu, "epsilon_roa_tuned") is not None:
        t.add("ε_ROA (rad/s), empirical, both loops tuned", paper.EPSILON_ROA, get(tu, "epsilon_roa_tuned"),
              f"LQR designs: {fmt(get(tu, 'epsilon_roa_lqr'))}; upper ends of the tuning stage's exact measure")


_CONTROLLER = {"none": "open loop", "dt": "DT", "ct": "CT"}


def _metastability_row(t: _Table, row: dict) -> None:
    """One rough-terrain run: the chain's MFPT (or the walkers' for the full model) with the other beside it."""
    mfpt = row.get("mfpt_steps") or {}
    sigma = _deg(row.get("sigma"))
    name = _CONTROLLER.get(row.get("controller"), row.get("controller"))
    full = row.get("model") == "full"
    mc = (f"Monte Carlo {fmt(mfpt['montecarlo'])} ± {fmt(row.get('stderr'), 2)} ({row.get('walkers')} walkers"
          f"{', ' + str(row['censored']) + ' censored' if row.get('censored') else ''})") if "montecarlo" in mfpt else ""
    if full:
        ends = ", ".join(f"{n} {'max_steps (the solver step budget)' if k == 'max_steps' else k}"
                         for k, n in row.get("failures") or [])
        t.add(f"MFPT (steps), σ = {fmt(sigma, 3)}°, {name}, full model under PFL (Monte Carlo)", None,
              mfpt.get("montecarlo"), mc + f"; walks ended: {ends}; compare the reduced model's row at this σ"
              + ("; solver failures (max_steps) end walks early: a lower bound (see notes)" if "max_steps" in ends else ""))
        return
    changes = ", ".join(f"{fmt(100 * c, 2)} %" for c in row.get("mesh_changes") or [])
    chain = (f"λ₂ = {fmt(row.get('lambda2'), 8)}, 1/(1 − λ₂) − 1 = {fmt(mfpt.get('markov_eigen'))}; mesh "
             f"{row.get('mesh_size')} states, refinement changes {changes or '—'}"
             f"{'' if row.get('mesh_converged') else ' (NOT converged)'}")
    agree = "" if row.get("agree") is None else f"; {'agree' if row['agree'] else 'DISAGREE'} (z = {fmt(row['z_score'], 3)})"
    t.add(f"MFPT (steps), σ = {fmt(sigma, 3)}°, {name}, reduced model (Markov chain)", None, mfpt.get("markov"),
          "; ".join(x for x in (mc, chain) if x) + agree)


def _checks(st: dict) -> str:
    c = get(st, "checks.result")
    if not c:
        return "_checks stage not available_\n"
    rows = [
        ("eq. (1) vs Euler–Lagrange from positions (max |Δq̈|)", c.get("eom_vs_euler_lagrange_max_abs")),
        ("full impact (3) vs both momentum laws (max abs)", c.get("full_impact_momentum_max_abs")),
        ("reduced impact (4) vs momentum about the new foot", c.get("reduced_impact_momentum_max_abs")),
        ("unforced full swing: relative energy drift", c.get("unforced_swing_energy_drift_max_rel")),
        ("integrated vs closed-form reduced map, θ̇ (max abs), θ engine (default)", c.get("map_vs_closed_form_theta_dot_max_abs")),
        ("integrated vs closed-form reduced map, period (s), θ engine (default)", c.get("map_vs_closed_form_period_max_abs")),
        ("integrated vs closed-form reduced map, θ̇ (max abs), time engine (reference)",
         c.get("map_vs_closed_form_theta_dot_max_abs_time_engine")),
        ("integrated vs closed-form reduced map, period (s), time engine (reference)",
         c.get("map_vs_closed_form_period_max_abs_time_engine")),
        ("passive wheel (m2 = 0, γ = 0.08) θ̇* vs textbook closed form", get(c, "passive_wheel.theta_dot_error")),
        ("passive wheel Floquet multiplier vs ξ²", get(c, "passive_wheel.multiplier_error")),
    ]
    for name, v in (c.get("ift_gradient_vs_central_difference") or {}).items():
        rows.append((f"IFT dθ̇*/d{name} vs central difference (relative)", v.get("relative_error")))
    for key, label in (("roa.result.sos_exactness_max_abs", "SOS ρ vs exact univariate level set (max abs)"),
                       ("roa.result.soundness_violations", "sampled failures inside the SOS estimates (paper method; see roa notes)")):
        rows.append((label, get(st, key)))
    body = "".join(f"| {_cell(n)} | {_cell(fmt(v, 3))} |\n" for n, v in rows)
    return f"| check ({c.get('samples')} random samples each) | residual |\n|---|---|\n" + body


def _figures(st: dict, out: Path) -> str:
    lines = []
    for name in st:
        d = out / name
        for f in sorted(d.glob("*.png")) + sorted(d.glob("*.gif")) if d.is_dir() else []:
            cap = CAPTIONS.get(f.name, "")
            lines.append(f"* `{name}/{f.name}`{': ' + cap if cap else ''}\n\n  ![{f.name}]({name}/{f.name})\n")
    return "\n".join(lines) if lines else "_no figures_\n"


def _status(st: dict) -> str:
    lines = ["| stage | status | seconds |", "|---|---|---|"]
    for name, rec in st.items():
        s = f"FAILED: {rec['error']}" if "error" in rec else ("reused" if rec.get("reused") else "ran")
        lines.append(f"| {name} | {s} | {fmt(rec.get('seconds'), 3)} |")
    return "\n".join(lines) + "\n"


OUT_OF_SCOPE = (
    ("paper Fig. 1 / thesis Fig. 4.1", "schematic of the rimless wheel with torso (a drawing, no data)"),
    ("paper Fig. 5 / thesis Fig. 4.5", "photograph of the experimental prototype (hardware)"),
    ("paper Fig. 6 / thesis Fig. 4.6", "measurements on the prototype (hardware; no simulation reproduces them)"),
    ("thesis Fig. 2.1", "sketch of a Poincaré section (illustration)"),
    ("thesis Fig. 3.1", "schematic of the two-link manipulator (a drawing)"),
)
"""The seeds' figures that ``reproduce`` does not regenerate, and why; every other figure has an
analogue under Figures (paper Figs. 2–4 = thesis Figs. 4.2–4.4, thesis Fig. 3.2)."""


def _out_of_scope() -> str:
    return "| seed figure | why it is not reproduced |\n|---|---|\n" + "".join(
        f"| {_cell(f)} | {_cell(why)} |\n" for f, why in OUT_OF_SCOPE)


def _provenance(results: dict) -> str:
    libs = ", ".join(f"{k} {v}" for k, v in (results.get("libraries") or {}).items() if v)
    commit = results.get("commit")
    return (f"**Provenance.** rimless_jax {results.get('version', '?')}"
            f"{f' (commit {commit[:12]})' if commit else ''}; {libs or 'library versions not recorded'}.\n\n")


def build_report(results: dict, out: Path) -> str:
    st = results.get("stages", {})
    notes = []
    for name, rec in st.items():
        for n in get(rec, "result.notes", []) or []:
            notes.append(f"* **{name}**: {n}")
    return (
        "# rimless_jax reproduction report\n\n"
        f"Generated by `rimless-jax reproduce{' --quick' if results.get('quick') else ''}`; every number "
        "below is in `results.json`. Seed values are quoted from the paper (Sirichotiyakul et al., "
        "IDETC 2019) and the thesis (ch. 3–4); ours are computed, never tuned to match.\n\n"
        "**Set-up.** Table 1 parameters, level ground (the paper does not state its slope). The gait "
        "stage applies the paper's §3.5 procedure exactly; the controller, closed-loop and ROA stages use "
        f"the paper's own φ0 = {_PHI0} so that Table 2, K and Figs. 2–4 are at the paper's torso angle "
        "(and Remark 2's blend to φ* ≠ φ0 is not empty).\n\n"
        + _provenance(results) +
        "## Stages\n\n" + _status(st) +
        "\n## Ours beside the seeds\n\n" + _comparison_table(st) +
        "\n## Independent checks\n\n" + _checks(st) +
        ("\n## Notes and decisions\n\n" + "\n".join(notes) + "\n" if notes else "") +
        "\n## Figures\n\n" + _figures(st, out) +
        "\n## Seed figures out of scope\n\n" + _out_of_scope()
    )
