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

SEED = {
    "phi0_deg": 18.26,                # paper §4.1
    "theta_dot_star": -0.65,          # paper §4.1, rad/s at θ = 0
    "table2": {"a00": -0.842, "a10": 0.498, "a01": -1.813, "a20": -0.0567, "a02": 0.623, "a11": -0.183},
    "K": -0.212,                      # paper §4.1, s
    "epsilon_roa": 1.038,             # paper Fig. 4, rad/s
    "table_3_3": {"kinematic": {"GII": 0.57735, "GDI": 0.89354, "l1": 0.22361, "l2": 0.22361},
                  "dynamic": {"GII": 0.28021, "GDI": 0.95012, "l1": 0.10000, "l2": 0.30000}},
    "pareto_minutes": 2.0,            # thesis §3.4, 101 points
}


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
    if isinstance(x, float):
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.2e}"
        return f"{x:.{digits}g}"
    return str(x)


def _diff(seed: Any, ours: Any) -> str:
    if isinstance(seed, (int, float)) and isinstance(ours, (int, float)):
        return fmt(float(ours) - float(seed), 3)
    return "—"


class _Table:
    def __init__(self) -> None:
        self.rows: list[tuple[str, str, str, str, str]] = []

    def add(self, quantity: str, seed: Any, ours: Any, why: str = "", digits: int = 5) -> None:
        self.rows.append((quantity, fmt(seed, digits), fmt(ours, digits), _diff(seed, ours), why))

    def markdown(self) -> str:
        head = "| quantity | seed | ours | ours − seed | why they differ / note |\n|---|---|---|---|---|\n"
        return head + "".join(f"| {' | '.join(r)} |\n" for r in self.rows)


def _deg(x: Any) -> Any:
    return math.degrees(x) if isinstance(x, (int, float)) else None


def _comparison_table(st: dict) -> str:
    t = _Table()
    g = get(st, "gait.result", {})
    t.add("φ0 (deg), Table 1, level ground", SEED["phi0_deg"], _deg(get(g, "level.phi0")),
          "procedure of §3.5 done exactly: φ0 = max(φ*, φ_min); the paper's slope is unstated")
    t.add("θ̇* (rad/s) at φ0, level ground", SEED["theta_dot_star"], get(g, "level.theta_dot"),
          "same gait as the row above")
    t.add("θ̇* (rad/s) at the paper's φ0 = 18.26°, level ground", SEED["theta_dot_star"],
          get(g, "paper_phi_level.theta_dot"), "the paper's φ0 on level ground: the slope must differ")
    t.add("slope (deg) giving θ̇* = −0.65 at φ = 18.26°", None, _deg(get(g, "paper_pair.slope_for_theta_dot")),
          get(g, "paper_pair.verdict", ""))
    c = get(st, "controllers.result", {})
    for k, v in SEED["table2"].items():
        t.add(f"Table 2 {k}", v, get(c, f"table2.{k}"), get(c, "table2_note", "fit of eq. 6 over the paper's ranges at our nominal gait"))
    t.add("DLQR gain K (s)", SEED["K"], get(c, "dt.K"), get(c, "K_note", "Q, R unstated in the paper"))
    r = get(st, "roa.result", {})
    t.add("ε_ROA (rad/s)", SEED["epsilon_roa"], get(r, "epsilon_roa"), get(r, "epsilon_note", ""))
    m = get(st, "manipulator.result.table_3_3", {})
    for kind in ("kinematic", "dynamic"):
        for key in ("GII", "GDI", "l1", "l2"):
            why = ("GDI depends on the unstated masses (we use m1 = 1, m2 = 2, I = 0)"
                   if key == "GDI" else "")
            t.add(f"Table 3.3 {kind} {key}", SEED["table_3_3"][kind][key], get(m, f"{kind}.{key}"), why)
    secs = get(st, "manipulator.result.seconds")
    n = len(get(st, "manipulator.result.gamma", []) or [])
    t.add(f"Pareto front time (min), {n} points", SEED["pareto_minutes"] if n == 101 else None,
          secs / 60 if isinstance(secs, (int, float)) else None, "different machine; cvxpy Parameters reuse one compiled program")
    return t.markdown()


def _checks(st: dict) -> str:
    c = get(st, "checks.result")
    if not c:
        return "_checks stage not available_\n"
    rows = [
        ("eq. (1) vs Euler–Lagrange from positions (max |Δq̈|)", c.get("eom_vs_euler_lagrange_max_abs")),
        ("full impact (3) vs both momentum laws (max abs)", c.get("full_impact_momentum_max_abs")),
        ("reduced impact (4) vs momentum about the new foot", c.get("reduced_impact_momentum_max_abs")),
        ("unforced full swing: relative energy drift", c.get("unforced_swing_energy_drift_max_rel")),
        ("integrated vs closed-form reduced map, θ̇ (max abs)", c.get("map_vs_closed_form_theta_dot_max_abs")),
        ("integrated vs closed-form reduced map, period (s)", c.get("map_vs_closed_form_period_max_abs")),
        ("passive wheel (m2 = 0, γ = 0.08) θ̇* vs textbook closed form", get(c, "passive_wheel.theta_dot_error")),
        ("passive wheel Floquet multiplier vs ξ²", get(c, "passive_wheel.multiplier_error")),
    ]
    for name, v in (c.get("ift_gradient_vs_central_difference") or {}).items():
        rows.append((f"IFT dθ̇*/d{name} vs central difference (relative)", v.get("relative_error")))
    for key, label in (("roa.result.sos_exactness_max_abs", "SOS ρ vs exact univariate level set (max abs)"),
                       ("roa.result.soundness_violations", "sampled states inside SOS estimates that failed")):
        rows.append((label, get(st, key)))
    body = "".join(f"| {n} | {fmt(v, 3)} |\n" for n, v in rows)
    return f"| check ({c.get('samples')} random samples each) | residual |\n|---|---|\n" + body


def _figures(st: dict, out: Path) -> str:
    lines = []
    for name, rec in st.items():
        figs = get(rec, "result.figures", []) or []
        captions = get(rec, "result.captions", {}) or {}
        for f in figs:
            cap = captions.get(f, "")
            lines.append(f"* `{name}/{f}`{': ' + cap if cap else ''}\n\n  ![{f}]({name}/{f})\n")
    return "\n".join(lines) if lines else "_no figures_\n"


def _status(st: dict) -> str:
    lines = ["| stage | status | seconds |", "|---|---|---|"]
    for name, rec in st.items():
        s = f"FAILED: {rec['error']}" if "error" in rec else ("reused" if rec.get("reused") else "ran")
        lines.append(f"| {name} | {s} | {fmt(rec.get('seconds'), 3)} |")
    return "\n".join(lines) + "\n"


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
        "## Stages\n\n" + _status(st) +
        "\n## Ours beside the seeds\n\n" + _comparison_table(st) +
        "\n## Independent checks\n\n" + _checks(st) +
        ("\n## Notes and decisions\n\n" + "\n".join(notes) + "\n" if notes else "") +
        "\n## Figures\n\n" + _figures(st, out)
    )
