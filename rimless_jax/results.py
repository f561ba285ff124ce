"""The one JSON encoder of the package: typed results, arrays and statuses to strict JSON.

Every JSON the package writes (CLI ``--json``, ``reproduce`` records, the ROA study) goes
through :func:`to_jsonable`, by one rule:

* an ``eqx.Module`` or dataclass → an object of its fields (a ``report()`` method, where a result
  defines one, gives the curated view instead);
* a :class:`~rimless_jax.status.LevelStatus`-like string enumeration → its value, an
  integer enumeration (``Status``) → its lower-case name;
* numpy/JAX arrays and scalars → lists and numbers; NaN and ±inf → ``null`` (strict JSON);
* dict keys that start with ``_`` hold in-memory objects (designs, raw samples) and are left out.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from typing import Any

import numpy as np


def to_jsonable(x: Any) -> Any:
    """``x`` as plain Python data that ``json.dumps(..., allow_nan=False)`` accepts (see module)."""
    if isinstance(x, enum.Enum):
        return x.value if isinstance(x.value, str) else x.name.lower()
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items() if not str(k).startswith("_")}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if hasattr(x, "report") and callable(x.report):
        return to_jsonable(x.report())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_jsonable(getattr(x, f.name)) for f in dataclasses.fields(x) if not f.name.startswith("_")}
    if isinstance(x, (str, bytes)) or x is None or isinstance(x, bool):
        return x
    if hasattr(x, "__array__"):
        a = np.asarray(x)
        if a.dtype.kind == "c":
            return to_jsonable(np.stack([a.real, a.imag], axis=-1))
        return to_jsonable(a.tolist()) if a.ndim else to_jsonable(a.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


UNITS: dict[str, str] = {
    # angles and rates (y = θ̇ − θ̇*(θ) is a rate)
    "theta": "rad", "phi": "rad", "phi0": "rad", "phi_star": "rad", "phi_min": "rad", "slope": "rad",
    "phi_range": "rad", "slope_boundary": "rad", "slope_theta_dot": "rad",
    "theta_dot": "rad/s", "theta_dot_star": "rad/s", "final_theta_dot": "rad/s", "nominal_theta_dot": "rad/s",
    "section_theta_dot": "rad/s", "final_section_state": "rad, rad/s, rad/s (phi, theta_dot, phi_dot)",
    "residual": "rad/s", "y_grid": "rad/s (first, last), count",
    "sos": "rad/s", "sos_in_domain": "rad/s", "sos_taylor": "rad/s", "sos_tube": "rad/s", "domain": "rad/s",
    "empirical": "rad/s", "fit_fixed_point": "rad/s", "epsilon_roa": "rad/s", "paper_epsilon_roa": "rad/s",
    "epsilon_roa_in_domain": "rad/s", "epsilon_roa_empirical": "rad/s", "truncation_error": "1/s",
    # validated certificates (analysis.validated)
    "certified": "rad/s", "certified_excluded": "rad/s", "certified_core": "rad/s", "exact": "rad/s",
    "certified_fixed_point_bound": "rad/s", "epsilon_roa_certified": "rad/s", "certified_lipschitz": "1",
    "certified_fraction_of_true_upper": "1", "certified_seconds": "s",
    "certified_fraction_of_empirical_upper": "1", "certified_rollback_edge": "rad/s",
    "ct_certified_sections": "rad/s ([lo, hi] of y per section)", "ct_certified_sections_theta": "rad",
    "certified_violations": "rad, rad/s (theta, y)",
    # time, length, speed, energy
    "period": "s", "seconds": "s", "sos_seconds": "s", "step_length": "m", "speed": "m/s", "l1": "m", "l2": "m",
    "energy_lost_per_impact": "J", "motor_work_per_step": "J", "motor_positive_work": "J",
    # gains and coefficients
    "K": "s", "gain": "s", "p": "s^2 (V = p y^2, y in rad/s)", "sos_rho": "1 (level of V)",
    "sos_rho_sdp": "1 (level of V)", "sos_exact_rho": "1 (level of V)", "sos_tube_rho": "1 (level of V)",
    # dimensionless
    "multiplier": "1", "multipliers": "1", "cost_of_transport": "1", "conservativeness": "1", "conservativeness_taylor": "1",
    "conservativeness_tube": "1", "relative_truncation_error": "1", "closed_loop_multiplier_taylor": "1",
    "closed_loop_multiplier_autodiff_integrated": "1", "closed_loop_multiplier_fit": "1", "GII": "1", "GDI": "1",
    "value_before": "objective's unit", "value_after": "objective's unit", "worst_case": "objective's unit",
    "grid_best": "objective's unit", "best_perturbation_gain": "objective's unit", "projected_gradient": "objective's unit per field unit",
    "sos_tube_caps": "1 (levels of V)", "dphi": "rad", "clip": "rad ([lo, hi] torso-angle clip of a controller)", "clip_cap": "1 (level of V)", "impact": "1 (level of V)", "sections": "1 (level of V)", "rolling": "1 (level of V)",  # caps on ρ_tube
    "fit_map": "(rad/s)^(1-k) for the power y^k", "taylor_map": "(rad/s)^(1-k) for the power y^k",
    "violations": "rad, rad/s (theta, y)", "violations_taylor": "rad, rad/s (theta, y)",
    "violations_tube": "rad, rad/s (theta, y)", "gap_GII": "1", "gap_GDI": "1", "pareto": "1 (GII, GDI)",
    # counts
    "steps": "count", "n_steps": "count", "n_samples": "count", "newton_iterations": "count", "iterations": "count",
    "n_violations": "count", "n_violations_tube": "count", "taylor_degree": "count",
    # controller tuning (analysis.controller_tuning; measure_* carry their unit per objective)
    "parameters_before": "s", "parameters_after": "s", "parameter_history": "s", "learning_rate": "s",
    "surrogate_before": "1", "surrogate_after": "1", "surrogate_history": "1", "tau": "1", "tau_conv": "1",
    "interval_before": "rad/s", "interval_after": "rad/s", "multiplier_before": "1", "multiplier_after": "1",
    "conv_tol": "rad/s", "start_window": "rad/s", "y_range": "rad/s", "phi_width": "rad",
    "n_starts": "count", "n_bisect": "count", "n_coefficients": "count",
    # metastability (rough terrain): first passage times are step counts
    "sigma": "rad", "mean_slope": "rad", "mfpt_steps": "steps", "mfpt_eigen_steps": "steps", "stderr": "steps",
    "lambda2": "1", "mesh_size": "count", "n_theta_dot": "count", "n_slopes": "count",
    "slope_bin_width": "1 (in units of sigma)", "mesh_change": "1", "mesh_changes": "1", "exit_probability": "1",
    "theta_dot_range": "rad/s", "qsd_theta_dot": "rad/s", "qsd_density": "1/(rad/s)", "walkers": "count",
    "max_steps": "count", "censored": "count", "failures": "count (walkers per final status)",
    "seed": "1 (PRNG seed)", "z_score": "1",
    # the full model's empirical 3-D ROA (analysis.full_roa): y = (phi, theta_dot, phi_dot) at theta = 0
    "empirical_volume": "rad (rad/s)^2", "empirical_volume_standard_error": "rad (rad/s)^2",
    "box_volume": "rad (rad/s)^2", "certified_volume": "rad (rad/s)^2", "volume_fraction": "1",
    "box": "rad, rad/s, rad/s ([lo, hi] of phi, theta_dot, phi_dot)",
    "fixed_point": "rad, rad/s, rad/s (phi, theta_dot, phi_dot)",
    "conv_tol_max_norm": "rad, rad/s (max norm over phi, theta_dot, phi_dot)",
    "n_slow_starts": "count", "failed_by_status": "count (samples per final status)", "count": "count",
    "kp": "1/s^2", "kd": "1/s", "theta_steps": "count", "slice_recovered_fraction": "1",
    # its proven ellipsoid (analysis.validated_full): (y - y*)^T S (y - y*) <= rho
    "certified_rho": "1 (level of V = (y - y*)^T S (y - y*), V in the units S gives)",
    "certified_shape": "S: 1/rad^2, 1/(rad rad/s), ... (entry ij: 1/(unit_i unit_j))",
    "certified_center": "rad, rad/s, rad/s (phi, theta_dot, phi_dot)",
    "certified_contraction": "1", "certified_half_widths": "rad, rad/s, rad/s (phi, theta_dot, phi_dot)",
    "certified_fraction_of_empirical": "1", "certified_samples_inside": "count",
    "certified_phase_duration_upper": "s (section to heel-strike, impact to section)",
}
"""The unit of every number a JSON output of the package holds, by key name: one rule
everywhere (a key means the same quantity wherever it appears). SI units; angles in rad; "1"
is dimensionless; ``y`` is the transverse coordinate θ̇ − θ̇*(θ) [rad/s]."""


def units_of(obj: Any) -> dict[str, str]:
    """{key: unit} for every key of :data:`UNITS` in the JSON of ``obj`` (nested objects too)."""
    found: dict[str, str] = {}

    def walk(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k in UNITS and k not in found:
                    found[k] = UNITS[k]
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(to_jsonable(obj))
    return dict(sorted(found.items()))


def fields_dict(obj: Any) -> dict:
    """The fields of a dataclass or ``eqx.Module`` result as a dict, in declaration order (not encoded)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def dumps(obj: Any, **kwargs) -> str:
    """Strict JSON text of :func:`to_jsonable` (``obj``); ``kwargs`` go to ``json.dumps``."""
    return json.dumps(to_jsonable(obj), allow_nan=False, **kwargs)


__all__ = ["UNITS", "dumps", "fields_dict", "to_jsonable", "units_of"]
