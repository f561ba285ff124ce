"""The ROA study behind ``rimless-jax roa`` and Fig. 4: SOS and empirical ROA of the DT and CT loops.

Result (``study(...).summary``, JSON-able via :mod:`rimless_jax.results`): for each controller key ``dt`` and ``ct``: ``theta`` (sections, rad), ``sos`` and
``empirical`` (one ``[lo, hi]`` interval of y = θ̇ − θ̇*(θ) per section, rad/s; ``null`` for
an unbounded or failed end), ``sos_status``, ``conservativeness``, ``sound``, and
diagnostics; top level ``epsilon_roa`` (CT minus DT upper SOS bound at θ = 0, rad/s; null
unless both controllers ran) beside ``paper_epsilon_roa`` (:data:`~rimless_jax.model.paper.EPSILON_ROA`).

Reduced-model study (φ0 = the paper's :data:`~rimless_jax.model.paper.PHI0` by default):

* DT: section θ = 0. SOS from the paper's degree-2 fit of the map (``sos``) and from the
  degree-``dt_degree`` Taylor expansion of the exact closed-loop map (``sos_taylor``); the
  empirical interval from exact closed-form runs (a DT step is a constant-φ step).
* CT: ``sections`` sections in [−α, α] (θ = 0 always included); empirical from integrated runs
  (diffrax). ``sos``: per-section slice estimates — each proves only V̇ < 0 on
  |y| < √(ρ_i/p(θ_i)) for the degree-``ct_degree`` Taylor model of V̇ at that θ_i with the
  unclipped law (no tube over θ, no impact step, nothing between sections; ``ct_certificate.ct_roa``).
  ``sos_tube``: one level ρ_tube over all sections (min of the slices' ρ_i, capped by the φ clip,
  θ̇ < 0 and a dense-grid impact check; ``ct_tube.ct_tube``), interval ±√(ρ_tube/p(θ_i)).
  ``sound``/``sound_tube`` compare each against every empirical sample.
* Open loop (φ ≡ φ0) for contrast: closed-form empirical intervals on the CT sections.
* Full model (``full_model=True``): PFL (eq. 11) tracking each reference, θ = 0, δφ ∈ {0, 0.05}.
"""

from __future__ import annotations

import time
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.empirical import ClosedFormEngine, IntegratedEngine, empirical_roa, soundness
from rimless_jax.analysis.ct_certificate import OpenLoopCT, ct_roa
from rimless_jax.analysis.ct_tube import ct_tube
from rimless_jax.analysis.dt_certificate import dt_exact_map, dt_roa
from rimless_jax.analysis.taylor import taylor_coefficients
from rimless_jax.control import CTTorso, DTTorso, design_ct, design_dt
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.model.params import WheelParams
from rimless_jax.poincare.exact import exact_limit_cycle
from rimless_jax.simulate.policies import ConstantTorso
from rimless_jax.simulate.systems import FullSystem, ReducedSystem

__all__ = ["ROAStudy", "check_study_sizes", "study"]


class ROAStudy(eqx.Module):
    """The result of :func:`study`: the numbers and the objects behind them.

    ``summary`` is what ``rimless-jax roa --json`` prints (``report()``; the keys are in the
    module docstring; numpy numbers and NaN until encoded by :mod:`rimless_jax.results`).
    """

    summary: dict
    """Intervals, statuses, soundness and ε_ROA (see the module docstring)."""
    designs: dict
    """The controller designs that ran: ``"dt"`` (DTDesign), ``"ct"`` (CTDesign)."""
    empirical: dict
    """The raw :class:`~rimless_jax.analysis.empirical.EmpiricalROA` per ``"dt"``, ``"ct"``, ``"open_loop"``."""

    def report(self) -> dict:
        return self.summary


def _interval_list(a) -> list:
    return [[(float(v) if np.isfinite(v) else None) for v in row] for row in np.asarray(a, dtype=float)]


def _sections(n: int, alpha: float) -> np.ndarray:
    """n sections in [−α, α] (ends pulled in by 1e-9 rad; harmless: the CT interpolants are C¹ at ±α and extend linearly beyond), 0 included."""
    th = np.linspace(-alpha, alpha, n) * (1 - 1e-9) if n > 1 else np.zeros(1)
    return np.unique(np.append(th, 0.0))


def _y_grid(n: int, y_range: tuple[float, float]) -> np.ndarray:
    return np.linspace(y_range[0], y_range[1], n)


def check_study_sizes(n_sections: int, n_samples: int, n_steps: int) -> None:
    """Check the sizes of a :func:`study` before any work (the ``roa`` command's flags).

    Arguments:
        n_sections: CT sections in [−α, α] (``--sections``), at least 1.
        n_samples: grid points per section (``--samples``), at least 3.
        n_steps: closed-loop steps per run (``--steps``), at least 2.

    Raises:
        RimlessError: naming the flag that is too small.
    """
    if int(n_sections) < 1:
        raise RimlessError(f"--sections must be >= 1, got {n_sections}")
    if int(n_samples) < 3:
        raise RimlessError(f"--samples must be >= 3 (grid points per section), got {n_samples}")
    if int(n_steps) < 2:
        raise RimlessError(f"--steps must be >= 2, got {n_steps}")



def _dt_part(params, phi0, y, *, n_steps, n_bisect, conv_tol, dt_degree, batch_kw):
    design = design_dt(params, phi0, n_check=0)
    p = float(design.p)
    fit = dt_roa(p, design.closed_loop_polynomial(design.fit2), source="degree-2 fit (paper)")
    coef = taylor_coefficients(lambda v: dt_exact_map(design, v), dt_degree)
    tay = dt_roa(p, coef, source=f"degree-{dt_degree} Taylor expansion of the exact closed-loop map")
    ref = OpenLoopCT(design.params, design.phi0, design.theta_dot_star)
    eng = ClosedFormEngine(design.params, DTTorso(design), design.theta_dot_star, jnp.asarray(conv_tol), n_steps)
    emp = empirical_roa(eng, np.zeros(1), ref.nominal_theta_dot, y, n_bisect=n_bisect, **batch_kw)
    s_fit = soundness(emp, [fit.interval], label="DT, degree-2 fit")
    s_tay = soundness(emp, [tay.interval], label="DT, Taylor")
    # the model's domain: where one closed-loop step from the section walks (closed form)
    one = ClosedFormEngine(design.params, DTTorso(design), design.theta_dot_star, jnp.asarray(np.inf), 1)
    dom = empirical_roa(one, np.zeros(1), ref.nominal_theta_dot, y, n_bisect=30, **batch_kw).interval[0]
    fit_in = fit.level.within(dom[0] - fit.fixed_point, dom[1] - fit.fixed_point)
    s_in = soundness(emp, [np.add(fit.fixed_point, fit_in.interval)], label="DT, degree-2 fit within the domain")
    return {
        "theta": [0.0],
        "theta_dot_star": [float(design.theta_dot_star)],
        "sos": _interval_list([fit.interval]),
        "sos_status": [fit.level.status.value],
        "sos_in_domain": _interval_list([np.add(fit.fixed_point, fit_in.interval)]),
        "domain": _interval_list([dom]),
        "sound_in_domain": bool(s_in.sound),
        "sos_taylor": _interval_list([tay.interval]),
        "sos_taylor_status": [tay.level.status.value],
        "sos_exact_rho": [fit.level.exact_rho],
        "sos_rho": [fit.level.rho],
        "sos_rho_sdp": [fit.level.rho_sos],
        "empirical": _interval_list(emp.interval),
        "empirical_open_ends": emp.open_ends.tolist(),
        "conservativeness": [float(s_fit.conservativeness[0])],
        "conservativeness_taylor": [float(s_tay.conservativeness[0])],
        "sound": bool(s_fit.sound),
        "sound_taylor": bool(s_tay.sound),
        "violations": s_fit.violations[:20],
        "violations_taylor": s_tay.violations[:20],
        "K": float(design.K),
        "p": p,
        "fit_map": fit.map_coefficients.tolist(),
        "fit_fixed_point": fit.fixed_point,
        "taylor_map": tay.map_coefficients.tolist(),
        "closed_loop_multiplier_taylor": float(coef[1]),
        "closed_loop_multiplier_autodiff_integrated": float(design.closed_loop_multiplier_true),
        "closed_loop_multiplier_fit": float(design.closed_loop_multiplier_fit),
        "n_samples": emp.n_samples,
    }, design, emp


def _ct_part(params, phi0, thetas, y, *, n_steps, n_bisect, conv_tol, ct_degree, batch_kw):
    design = design_ct(params, phi0)
    fam = ct_roa(design, thetas, degree=ct_degree)
    tube = ct_tube(design, fam)
    eng = IntegratedEngine(
        ReducedSystem(design.params, CTTorso(design)), design.theta_dot0, jnp.asarray(conv_tol),
        design.phi0, n_steps,
    )
    emp = empirical_roa(eng, thetas, design.nominal_theta_dot, y, n_bisect=n_bisect, **batch_kw)
    snd = soundness(emp, fam.intervals, label="CT")
    snd_tube = soundness(emp, tube.intervals, label="CT tube")
    # transverse coordinates (eq. 8) need θ̇ < 0: y < −θ̇*(θ)
    inside = [lv.within(-np.inf, -float(ts)) for lv, ts in zip(fam.levels, emp.theta_dot_star)]
    snd_in = soundness(emp, [lv.interval for lv in inside], label="CT within theta_dot < 0")
    return {
        "theta": thetas.tolist(),
        "theta_dot_star": emp.theta_dot_star.tolist(),
        "sos": _interval_list(fam.intervals),
        "sos_kind": "per-section slice estimates",
        "sos_status": [st.value for st in fam.statuses],
        "sos_tube": _interval_list(tube.intervals),
        "sos_tube_rho": tube.rho,
        "sos_tube_caps": tube.caps,
        "sos_tube_impact_ok": tube.impact_ok,
        "sound_tube": bool(snd_tube.sound),
        "violations_tube": snd_tube.violations[:20],
        "n_violations_tube": len(snd_tube.violations),
        "conservativeness_tube": snd_tube.conservativeness.tolist(),
        "sos_in_domain": _interval_list([lv.interval for lv in inside]),
        "sound_in_domain": bool(snd_in.sound),
        "sos_rho": [lv.rho for lv in fam.levels],
        "sos_rho_sdp": [lv.rho_sos for lv in fam.levels],
        "sos_exact_rho": [lv.exact_rho for lv in fam.levels],
        "p": [lv.p for lv in fam.levels],
        "taylor_degree": fam.degree,
        "truncation_error": fam.truncation_error.tolist(),
        "relative_truncation_error": fam.relative_truncation_error.tolist(),
        "true_dv_negative": fam.true_dv_negative.tolist(),
        "empirical": _interval_list(emp.interval),
        "empirical_open_ends": emp.open_ends.tolist(),
        "conservativeness": snd.conservativeness.tolist(),
        "sound": bool(snd.sound),
        "violations": snd.violations[:20],
        "n_violations": len(snd.violations),
        "n_samples": emp.n_samples,
        "sos_seconds": fam.seconds,
    }, design, emp


def _full_part(designs, y, *, n_steps, n_bisect, conv_tol, batch_kw, dphi=(0.0, 0.05)):
    """Full model with the PFL torso law (eq. 11) tracking the DT / CT reference, θ = 0 only.

    Start: (θ, φ, θ̇, φ̇) = (0, φ0 + δφ, θ̇*(0) + y, 0); recovered = walks all steps and settles
    on its own cycle (|θ̇_N − θ̇_{N−1}| ≤ conv_tol; the full loop's cycle differs, §4.3).
    """
    res = {}
    for key, make in (("dt", DTTorso), ("ct", CTTorso)):
        if key not in designs:
            continue
        d = designs[key]
        sysm = FullSystem(d.params, PFLTorque(make(d), d.params))
        star0 = d.theta_dot_star if key == "dt" else d.theta_dot0
        eng = IntegratedEngine(sysm, jnp.asarray(np.nan), jnp.asarray(conv_tol), d.phi0, n_steps)
        ivs = []
        for dp in dphi:
            emp = empirical_roa(eng, np.zeros(1), lambda th: star0 + 0.0 * th, y, n_bisect=n_bisect,
                                dphi=dp, **batch_kw)
            ivs.append(emp.interval[0])
        res[key] = {"theta": [0.0], "dphi": list(dphi), "empirical": _interval_list(ivs)}
    return res


def _open_loop_part(params, phi0, thetas, y, *, n_steps, n_bisect, conv_tol, batch_kw):
    phi = jnp.asarray(phi0, jnp.float64)
    ts = exact_limit_cycle(phi, params).theta_dot
    ref = OpenLoopCT(params, phi, ts)
    eng = ClosedFormEngine(params, ConstantTorso(phi), ts, jnp.asarray(conv_tol), n_steps)
    emp = empirical_roa(eng, thetas, ref.nominal_theta_dot, y, n_bisect=n_bisect, **batch_kw)
    return {"theta": thetas.tolist(), "theta_dot_star": emp.theta_dot_star.tolist(),
            "empirical": _interval_list(emp.interval), "empirical_open_ends": emp.open_ends.tolist()}, emp


def study(
    params: WheelParams,
    phi0: float | None = None,
    *,
    controllers: tuple[str, ...] = ("dt", "ct"),
    n_sections: int = 9,
    n_samples: int = 41,
    y_range: tuple[float, float] = (-3.0, 3.0),
    n_steps: int = 25,
    n_bisect: int = 12,
    conv_tol: float = 0.05,
    dt_degree: int = 4,
    ct_degree: int = 8,
    open_loop: bool = True,
    full_model: bool = False,
    progress: bool | None = None,
) -> ROAStudy:
    """Run the SOS and empirical ROA analyses (see the module docstring).

    Returns:
        An :class:`ROAStudy`: ``summary`` (keys ``dt``, ``ct``, ``open_loop``, ``epsilon_roa``,
        ...), the designs and the raw empirical results.

    Raises:
        RimlessError: a grid size below its minimum, or an unknown controller.
    """
    check_study_sizes(n_sections, n_samples, n_steps)
    for c in controllers:
        if c not in ("dt", "ct"):
            raise RimlessError(f"unknown controller {c!r}: use dt, ct or both")
    phi0 = float(phi0) if phi0 is not None else paper.PHI0
    thetas = _sections(int(n_sections), float(params.alpha))
    y = _y_grid(int(n_samples), y_range)
    kw = dict(n_steps=int(n_steps), n_bisect=int(n_bisect), conv_tol=conv_tol,
              batch_kw=dict(progress=progress))
    t0 = time.perf_counter()
    out: dict = {"phi0": phi0, "slope": float(params.slope), "n_steps": int(n_steps),
                 "y_grid": [float(y[0]), float(y[-1]), len(y)], "paper_epsilon_roa": paper.EPSILON_ROA}
    designs, empirical = {}, {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        if "dt" in controllers:
            out["dt"], designs["dt"], empirical["dt"] = _dt_part(params, phi0, y, dt_degree=dt_degree, **kw)
        if "ct" in controllers:
            out["ct"], designs["ct"], empirical["ct"] = _ct_part(params, phi0, thetas, y, ct_degree=ct_degree, **kw)
        if open_loop:
            out["open_loop"], empirical["open_loop"] = _open_loop_part(params, phi0, thetas, y, **kw)
        if full_model:
            out["full_model"] = _full_part(designs, y, **kw)
    out["warnings"] = [str(w.message) for w in caught if "UNSOUND" in str(w.message)]
    for msg in out["warnings"]:  # re-raise loudly outside the recorder
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    out["epsilon_roa"] = None
    out["epsilon_roa_in_domain"] = None
    out["epsilon_roa_empirical"] = None
    if "dt" in out and "ct" in out:
        i0 = int(np.flatnonzero(np.asarray(out["ct"]["theta"]) == 0.0)[0])
        ct_hi, dt_hi = out["ct"]["sos"][i0][1], out["dt"]["sos"][0][1]
        out["epsilon_roa"] = (ct_hi - dt_hi) if (ct_hi is not None and dt_hi is not None) else None
        ct_in, dt_in = out["ct"]["sos_in_domain"][i0][1], out["dt"]["sos_in_domain"][0][1]
        out["epsilon_roa_in_domain"] = (ct_in - dt_in) if (ct_in is not None and dt_in is not None) else None
        e_ct, e_dt = out["ct"]["empirical"][i0][1], out["dt"]["empirical"][0][1]
        out["epsilon_roa_empirical"] = (e_ct - e_dt) if (e_ct is not None and e_dt is not None) else None
    out["seconds"] = time.perf_counter() - t0
    return ROAStudy(summary=out, designs=designs, empirical=empirical)
