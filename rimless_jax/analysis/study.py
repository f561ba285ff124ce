"""The ROA study behind ``rimless-jax roa`` and Fig. 4: SOS and empirical ROA of the DT and CT loops.

Reduced-model study (φ0 = the paper's :data:`~rimless_jax.model.paper.PHI0` by default); the
result is a :class:`StudySummary` (one :class:`DTSummary`, :class:`CTSummary`,
:class:`OpenLoopSummary`, :class:`FullModelSummary` per part that ran), JSON-able via
:mod:`rimless_jax.results`. Intervals are of y = θ̇ − θ̇*(θ) [rad/s], one ``[lo, hi]`` per
section, ``None`` (JSON ``null``) for an unbounded or failed end.

* DT: section θ = 0. ``certified``: the validated interval of ``analysis.validated`` — proven
  by ball arithmetic on the true closed-loop section map (lower end ``None``: the unbounded tail
  is proven too; ``certified_excluded``: the rest state θ̇ = 0), compared with ``exact``, the
  exact ROA (closed-form runs of ``TRUTH_STEPS`` steps, ends bisected ``TRUTH_HALVINGS`` times):
  ``sound`` per section, ``certified_fraction_of_true_upper`` = certified / exact upper end.
  Not certified (diagnostics, ``sos_kind``): SOS from the paper's degree-2 fit of the map (``sos``)
  and from the degree-``dt_degree`` Taylor expansion of the exact closed-loop map
  (``sos_taylor``), which prove decrease only for those polynomials; the empirical interval from
  exact closed-form runs of ``n_steps`` steps (a DT step is a constant-φ step).
* CT: ``sections`` sections in [−α, α] (θ = 0 always included); empirical from integrated runs
  (diffrax). ``sos``: per-section slice estimates — each proves only V̇ < 0 on
  |y| < √(ρ_i/p(θ_i)) for the degree-``ct_degree`` Taylor model of V̇ at that θ_i with the
  unclipped law (no tube over θ, no impact step, nothing between sections; ``ct_certificate.ct_roa``).
  ``sos_tube``: one level ρ_tube over all sections (min of the slices' ρ_i, capped by the φ clip,
  θ̇ < 0 and a dense-grid impact check; ``ct_tube.ct_tube``), interval ±√(ρ_tube/p(θ_i)).
  ``sound``/``sound_tube`` compare each against every empirical sample.
* ``*_sdp_verified``: did each SDP solve accurately and match the polynomial model's roots
  (``LevelSet.ok``)? A statement about the fit/Taylor model, not a proof for the true system. False for an inaccurate
  (``optimal_inaccurate``) or unverified solve, whatever the samples say; ``sound`` stays the
  sampled check (``analysis.level_set``, decision on inaccurate solves).
* Open loop (φ ≡ φ0) for contrast: closed-form empirical intervals on the CT sections.
* Full model (``full_model=True``): PFL (eq. 11) tracking each reference, θ = 0, δφ ∈ {0, 0.05}.
* ε_ROA: CT minus DT upper SOS bound at θ = 0 [rad/s], beside the paper's
  :data:`~rimless_jax.model.paper.EPSILON_ROA`; ``epsilon_roa_certified`` from the two
  ``certified`` intervals, only where both loops have one and both are ``sound``.
"""

from __future__ import annotations

import dataclasses
import time
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.empirical import ClosedFormEngine, IntegratedEngine, empirical_roa, soundness
from rimless_jax.analysis.ct_certificate import OpenLoopCT, ct_roa
from rimless_jax.analysis.ct_tube import ct_tube
from rimless_jax.analysis.validated_ct import certify_ct, certify_ct_section
from rimless_jax.analysis.dt_certificate import dt_exact_map, dt_roa
from rimless_jax.analysis.taylor import taylor_coefficients
from rimless_jax.analysis.validated import certify_dt
from rimless_jax.control import CTTorso, DTTorso, design_ct, design_dt
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.poincare.exact import exact_limit_cycle
from rimless_jax.simulate.policies import ConstantTorso
from rimless_jax.simulate.systems import FullSystem, ReducedSystem
from rimless_jax.status import LevelStatus

__all__ = [
    "CTSummary", "DTSummary", "FullModelIntervals", "FullModelSummary", "OpenLoopSummary", "ROAStudy",
    "StudySummary", "check_study_sizes", "study",
]

Intervals = list[list[float | None]]
"""One ``[lo, hi]`` interval of y = θ̇ − θ̇*(θ) per section [rad/s]; ``None`` for an unbounded or failed end."""


def _without_absent(module: eqx.Module, optional: tuple[str, ...]) -> dict:
    """The fields of ``module`` in declaration order, less those named in ``optional`` that are
    ``None``: a part that did not run is absent from the JSON, not ``null``."""
    fields = {f.name: getattr(module, f.name) for f in dataclasses.fields(module)}
    return {k: v for k, v in fields.items() if not (k in optional and v is None)}


class DTSummary(eqx.Module):
    """The DT loop on the section θ = 0: the validated interval against the exact ROA, SOS from
    the paper's degree-2 fit and from a Taylor expansion of the exact map (not certified), the
    empirical interval, and their comparison."""

    theta: list[float]
    """Section angles θ [rad]: ``[0.0]``."""
    theta_dot_star: list[float]
    """θ̇* of the nominal cycle at each section [rad/s]."""
    phi0: float
    """The nominal torso angle φ0 of the DT law [rad]."""
    clip: list[float]
    """[γ + ε, π/2 + γ − ε]: the range the DT torso angle is clipped into [rad]."""
    certified: Intervals
    """Proven inside the ROA (``analysis.validated``), ``certified_excluded`` aside: ball arithmetic
    on the true closed-loop map; ``None`` lower end: the unbounded tail is proven."""
    certified_excluded: list[list[float]]
    """Per section: points of ``certified`` left out, the rest state y = −θ̇* (θ̇ = 0 is a STALL of
    the closed form's strict test, every neighbour walks) [rad/s]."""
    sound: list[bool]
    """Per section: ``certified`` has no failing start of ``exact`` (grid and bisection ends) inside it."""
    certified_fraction_of_true_upper: list[float]
    """Per section: certified upper end / ``exact`` upper end (NaN where ``exact`` is open there)."""
    certified_core: Intervals
    """The proven contraction core [−r, r] (``analysis.validated``)."""
    certified_lipschitz: list[float]
    """Proven bound λ < 1 on |P'| over the core."""
    certified_fixed_point_bound: list[float]
    """Proven bound on |y_f|, the closed-loop fixed point's offset from θ̇* [rad/s]."""
    certified_stopped: list[str]
    """Why each end of the search stopped (the condition not proven at the last box)."""
    certified_seconds: float
    """Wall time of the validated certificate [s]."""
    exact: Intervals
    """The exact ROA: closed-form runs of ``TRUTH_STEPS`` steps, ends bisected to float64 resolution."""
    exact_open_ends: list[list[bool]]
    """Per end of ``exact``: no failure on the grid on that side (the end is the grid's)."""
    certified_violations: list[tuple[float, float]]
    """(θ [rad], y [rad/s]) of up to 20 failing starts of ``exact`` inside ``certified``."""
    sos_kind: str
    """What ``sos`` and ``sos_taylor`` are: not certified for the true map."""
    sos: Intervals
    """SOS interval from the paper's degree-2 least-squares fit of the closed-loop map (eq. 12)."""
    sos_status: list[LevelStatus]
    """Status of the fit's level-set program."""
    sos_sdp_verified: list[bool]
    """Did the fit's SDP solve accurately and match the roots of the polynomial model (``DTEstimate.sdp_verified``)?
    Not a proof for the true map; False for an inaccurate or unverified SDP."""
    sos_in_domain: Intervals
    """``sos`` shrunk to the largest level set inside ``domain``."""
    domain: Intervals
    """The model's domain: where one closed-loop step from the section walks (closed form)."""
    sound_in_domain: bool
    """Did every sampled state inside ``sos_in_domain`` recover?"""
    sos_taylor: Intervals
    """SOS interval from the degree-``dt_degree`` Taylor expansion of the exact closed-loop map."""
    sos_taylor_status: list[LevelStatus]
    """Status of the Taylor map's level-set program."""
    sos_taylor_sdp_verified: list[bool]
    """Is the Taylor map's level proven?"""
    sos_exact_rho: list[float]
    """ρ* of the fit from the real roots of dV."""
    sos_rho: list[float]
    """SOS level ρ = min(ρ_SDP, ρ*) of the fit (a polynomial model: not certified) (inf when unbounded)."""
    sos_rho_sdp: list[float]
    """The SDP's own optimum ρ_SOS for the fit (nan if not solved)."""
    empirical: Intervals
    """Recovered interval from exact closed-form runs."""
    empirical_open_ends: list[list[bool]]
    """Per end: no failure found on the grid on that side (the interval is a lower bound)."""
    conservativeness: list[float]
    """SOS width / empirical width of the fit (≤ 1 for a sound, informative estimate)."""
    conservativeness_taylor: list[float]
    """SOS width / empirical width of the Taylor estimate."""
    sos_sound: bool
    """Did every sampled state inside ``sos`` recover?"""
    sound_taylor: bool
    """Did every sampled state inside ``sos_taylor`` recover?"""
    violations: list[tuple[float, float]]
    """(θ [rad], y [rad/s]) of up to 20 samples inside ``sos`` that did not recover."""
    violations_taylor: list[tuple[float, float]]
    """(θ, y) of up to 20 samples inside ``sos_taylor`` that did not recover."""
    K: float
    """DLQR gain, φ − φ0 = K y [s]."""
    p: float
    """Weight of the Lyapunov function V = p y² (the scalar DARE solution of the DLQR design)."""
    fit_map: list[float]
    """Ascending coefficients of the re-centred degree-2 closed-loop map z ↦ z_next."""
    fit_fixed_point: float
    """The fit map's own fixed point y_f [rad/s] (``sos`` is y_f + its level interval)."""
    taylor_map: list[float]
    """Ascending coefficients of the re-centred Taylor closed-loop map."""
    closed_loop_multiplier_taylor: float
    """dy_next/dy at the fixed point from the Taylor expansion of the exact map."""
    closed_loop_multiplier_autodiff_integrated: float
    """The same multiplier by autodiff through the integrated map."""
    closed_loop_multiplier_fit: float
    """The same multiplier from the degree-2 fit."""
    n_samples: int
    """Closed-loop runs behind ``empirical``."""


class CTSummary(eqx.Module):
    """The CT loop on its sections in [−α, α]: per-section SOS slices, the one-ρ
    tube, the empirical intervals, and their comparison."""

    theta: list[float]
    """Section angles θ_i [rad] (0 always included)."""
    theta_dot_star: list[float]
    """θ̇*(θ_i) of the nominal cycle [rad/s]."""
    certified: Intervals | None
    """Per section: proven inside the ROA (``analysis.validated_ct``: ball arithmetic on the true
    reduced closed loop): at θ = 0 the cover of ``certify_ct``, at every other section the starts
    proven to reach θ = 0 inside it (``certify_ct_section``; the grid's ends lie 1e-9 rad inside
    [−α, α], so they are swing starts; [None, None] where a section was not asked for,
    ``ct_certificate_sections``); ``None`` when the certificate was not asked for."""
    sound: list[bool] | None
    """Per section: ``certified`` has no failing sample of ``empirical`` (dense integrated maps) inside it."""
    certified_fraction_of_empirical_upper: list[float] | None
    """Per section: certified upper end / empirical upper end."""
    certified_core: Intervals | None
    """The proven contraction core [−r, r] [rad/s] at θ = 0."""
    certified_lipschitz: list[float] | None
    """Proven bound on |P'| over the core."""
    certified_rollback_edge: list[float] | None
    """−θ̇*(0) [rad/s]: starts above it roll back first, which the certificate does not cover."""
    certified_stopped: list[str] | None
    """Why each side of the θ = 0 cover stopped ('' when both reached their targets)."""
    certified_sections_stopped: list[str] | None
    """Per section: why its cover stopped ('' when both sides reached their targets)."""
    certified_seconds: float | None
    """Wall time of the certificates, every section's [s]."""
    sos: Intervals
    """Per-section slice estimates |y| < √(ρ_i/p(θ_i)) (V̇ < 0 on that slice only, see the module)."""
    sos_kind: str
    """``"per-section slice estimates"``: what ``sos`` proves."""
    sos_status: list[LevelStatus]
    """Status of each section's level-set program."""
    sos_sdp_verified: list[bool]
    """Per section: did its SDP solve accurately and match the Taylor model's roots (``CTFamily.sdp_verified``)?
    Not a proof for the true system; False for an inaccurate or unverified SDP."""
    sos_tube: Intervals
    """±√(ρ_tube/p(θ_i)): one level ρ_tube over all sections (``ct_tube.ct_tube``)."""
    sos_tube_rho: float
    """ρ_tube = the least of ``sos_tube_caps`` (nan if a section failed)."""
    sos_tube_caps: dict[str, float]
    """The individual bounds on ρ_tube: ``sections``, ``clip``, ``domain``, ``impact``."""
    sos_tube_impact_ok: bool
    """Does the impact check hold at ρ_tube (dense grid, not a proof)?"""
    sos_tube_sections_sdp_verified: bool
    """Did every section's SDP behind ρ_tube solve accurately (``CTTube.sections_sdp_verified``)? Not a proof."""
    sound_tube: bool
    """Did every sampled state inside ``sos_tube`` recover?"""
    violations_tube: list[tuple[float, float]]
    """(θ [rad], y [rad/s]) of up to 20 samples inside ``sos_tube`` that did not recover."""
    n_violations_tube: int
    """All such samples."""
    conservativeness_tube: list[float]
    """Per section: ``sos_tube`` width / empirical width."""
    sos_in_domain: Intervals
    """``sos`` shrunk to θ̇ < 0 (y < −θ̇*(θ)), where the transverse coordinates (eq. 8) exist."""
    sound_in_domain: bool
    """Did every sampled state inside ``sos_in_domain`` recover?"""
    sos_rho: list[float]
    """Certified level ρ_i = min(ρ_SDP, ρ*) per section (inf when unbounded)."""
    sos_rho_sdp: list[float]
    """The SDP's own optimum ρ_SOS per section (nan if not solved)."""
    sos_exact_rho: list[float]
    """ρ* per section from the real roots of dV."""
    p: list[float]
    """p(θ_i) of the Lyapunov function V = p(θ) y² (periodic Riccati solution)."""
    taylor_degree: int
    """Degree in y of the Taylor model of V̇ (``ct_degree``)."""
    truncation_error: list[float]
    """max |V̇_true − V̇_Taylor| over each certified interval (0 if empty)."""
    relative_truncation_error: list[float]
    """``truncation_error`` / max |V̇_true| on the same interval."""
    true_dv_negative: list[bool]
    """Is the true V̇ < 0 on a grid inside each certified interval? (a heuristic, not a proof)"""
    empirical: Intervals
    """Recovered interval per section from integrated runs (diffrax)."""
    empirical_open_ends: list[list[bool]]
    """Per section and end: no failure found on the grid on that side (a lower bound)."""
    conservativeness: list[float]
    """Per section: ``sos`` width / empirical width."""
    sos_sound: bool
    """Did every sampled state inside ``sos`` recover?"""
    violations: list[tuple[float, float]]
    """(θ [rad], y [rad/s]) of up to 20 samples inside ``sos`` that did not recover."""
    n_violations: int
    """All such samples."""
    n_samples: int
    """Closed-loop runs behind ``empirical``."""
    sos_seconds: float
    """Wall time of the per-section SOS programs [s]."""


class OpenLoopSummary(eqx.Module):
    """The open loop φ ≡ φ0 on the CT sections, for contrast."""

    theta: list[float]
    """Section angles θ_i [rad]."""
    theta_dot_star: list[float]
    """θ̇*(θ_i) of the constant-φ0 cycle [rad/s]."""
    empirical: Intervals
    """Recovered interval per section from closed-form runs."""
    empirical_open_ends: list[list[bool]]
    """Per section and end: no failure found on the grid on that side (a lower bound)."""


class FullModelIntervals(eqx.Module):
    """Empirical intervals of one controller on the full model (PFL, eq. 11) at θ = 0."""

    theta: list[float]
    """``[0.0]`` [rad]."""
    dphi: list[float]
    """Initial torso offsets δφ from φ0 [rad], one run set each."""
    empirical: Intervals
    """Recovered interval of y per δφ."""


class FullModelSummary(eqx.Module):
    """The full-model check; a controller that did not run is ``None``."""

    dt: FullModelIntervals | None
    """PFL tracking the DT reference."""
    ct: FullModelIntervals | None
    """PFL tracking the CT reference."""

    def report(self) -> dict:
        """The controllers that ran."""
        return _without_absent(self, ("dt", "ct"))


class StudySummary(eqx.Module):
    """What ``rimless-jax roa --json`` prints; a part that did not run is ``None`` (absent from the JSON).

    Numbers are numpy/Python floats with NaN until encoded by :mod:`rimless_jax.results`.
    """

    phi0: float
    """Nominal torso angle φ0 [rad]."""
    slope: float
    """Ground slope γ [rad]."""
    n_steps: int
    """Closed-loop steps per run."""
    y_grid: list[float | int]
    """``[y_min, y_max, n]``: the grid of y per section [rad/s]."""
    paper_epsilon_roa: float
    """The paper's ε_ROA (:data:`~rimless_jax.model.paper.EPSILON_ROA`) [rad/s]."""
    dt: DTSummary | None
    """The DT loop, if it ran."""
    ct: CTSummary | None
    """The CT loop, if it ran."""
    open_loop: OpenLoopSummary | None
    """The open loop, if asked for (``open_loop=True``)."""
    full_model: FullModelSummary | None
    """The full-model check, if asked for (``full_model=True``)."""
    warnings: list[str]
    """UNSOUND warnings raised during the study (each also re-raised as a RuntimeWarning)."""
    epsilon_roa: float | None
    """CT minus DT upper SOS bound at θ = 0 [rad/s]; ``None`` unless both ran and both ends are finite."""
    epsilon_roa_in_domain: float | None
    """The same from ``sos_in_domain`` [rad/s]."""
    epsilon_roa_empirical: float | None
    """The same from the empirical intervals [rad/s]."""
    epsilon_roa_certified: float | None
    """The same from the validated ``certified`` intervals [rad/s]; ``None`` unless both loops have one
    and both are ``sound`` (an UNSOUND certificate is not used)."""
    seconds: float
    """Wall time of the study [s]."""

    def report(self) -> dict:
        """The fields, without the parts that did not run."""
        return _without_absent(self, ("dt", "ct", "open_loop", "full_model"))


class ROAStudy(eqx.Module):
    """The result of :func:`study`: the numbers and the objects behind them.

    ``summary`` is what ``rimless-jax roa --json`` prints (``report()``).
    """

    summary: StudySummary
    """Intervals, statuses, soundness and ε_ROA."""
    designs: dict
    """The controller designs that ran: ``"dt"`` (DTDesign), ``"ct"`` (CTDesign)."""
    empirical: dict
    """The raw :class:`~rimless_jax.analysis.empirical.EmpiricalROA` per ``"dt"``, ``"ct"``, ``"open_loop"``."""

    def report(self) -> StudySummary:
        """The summary (the designs and raw samples stay in memory)."""
        return self.summary


def _interval_list(a) -> Intervals:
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



TRUTH_STEPS = 200
"""Steps of the exact-ROA runs the DT certificate is checked against: a start in the ROA from the
far tail needs many steps to come within the convergence tolerance."""

TRUTH_HALVINGS = 48
"""Bisection halvings of each end of the exact ROA: a grid spacing of ~0.1 rad/s bisected to ~1e-15."""


def _dt_certified(design, ref, y, *, conv_tol, batch_kw):
    """The validated interval (``analysis.validated.certify_dt``) against the exact ROA."""
    cert = certify_dt(design)
    eng = ClosedFormEngine(design.params, DTTorso(design), design.theta_dot_star, jnp.asarray(conv_tol), TRUTH_STEPS)
    truth = empirical_roa(eng, np.zeros(1), ref.nominal_theta_dot, y, n_bisect=TRUTH_HALVINGS, **batch_kw)
    snd = soundness(truth, [cert.interval], label="DT, validated certificate") if cert.proven else None
    bracketed = cert.proven and not truth.open_ends[0, 1]  # an open end is the grid's, not the truth's
    frac = cert.interval[1] / truth.interval[0, 1] if bracketed else float("nan")
    return cert, truth, snd, frac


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
    cert, truth, s_cert, frac = _dt_certified(design, ref, y, conv_tol=conv_tol, batch_kw=batch_kw)
    return DTSummary(
        theta=[0.0],
        theta_dot_star=[float(design.theta_dot_star)],
        phi0=float(design.phi0),
        clip=list(cert.clip),
        certified=_interval_list([cert.interval]),
        certified_excluded=[list(cert.excluded)],
        sound=[bool(s_cert is not None and s_cert.sound)],
        certified_fraction_of_true_upper=[float(frac)],
        certified_core=_interval_list([cert.core]),
        certified_lipschitz=[cert.core_lipschitz],
        certified_fixed_point_bound=[cert.fixed_point_bound],
        certified_stopped=[cert.failure],
        certified_seconds=cert.seconds,
        exact=_interval_list(truth.interval),
        exact_open_ends=truth.open_ends.tolist(),
        certified_violations=s_cert.violations[:20] if s_cert is not None else [],
        sos_kind="not certified: SOS decrease of V = p y^2 for a polynomial model of the map (fit, Taylor)",
        sos=_interval_list([fit.interval]),
        sos_status=[fit.level.status],
        sos_sdp_verified=[fit.sdp_verified],
        sos_in_domain=_interval_list([np.add(fit.fixed_point, fit_in.interval)]),
        domain=_interval_list([dom]),
        sound_in_domain=bool(s_in.sound),
        sos_taylor=_interval_list([tay.interval]),
        sos_taylor_status=[tay.level.status],
        sos_taylor_sdp_verified=[tay.sdp_verified],
        sos_exact_rho=[fit.level.exact_rho],
        sos_rho=[fit.level.rho],
        sos_rho_sdp=[fit.level.rho_sos],
        empirical=_interval_list(emp.interval),
        empirical_open_ends=emp.open_ends.tolist(),
        conservativeness=[float(s_fit.conservativeness[0])],
        conservativeness_taylor=[float(s_tay.conservativeness[0])],
        sos_sound=bool(s_fit.sound),
        sound_taylor=bool(s_tay.sound),
        violations=s_fit.violations[:20],
        violations_taylor=s_tay.violations[:20],
        K=float(design.K),
        p=p,
        fit_map=fit.map_coefficients.tolist(),
        fit_fixed_point=fit.fixed_point,
        taylor_map=tay.map_coefficients.tolist(),
        closed_loop_multiplier_taylor=float(coef[1]),
        closed_loop_multiplier_autodiff_integrated=float(design.closed_loop_multiplier_true),
        closed_loop_multiplier_fit=float(design.closed_loop_multiplier_fit),
        n_samples=emp.n_samples,
    ), design, emp


def _sections_to_certify(thetas, at_most: int | None) -> set[int]:
    """Indices of the sections (θ = 0 excluded) to certify: all, or ``at_most`` spread evenly over them
    (from the first to the last for ``at_most`` ≥ 2)."""
    others = [i for i, t in enumerate(thetas) if float(t) != 0.0]
    if at_most is None or at_most >= len(others):
        return set(others)
    if at_most <= 0:
        return set()
    pick = np.unique(np.round(np.linspace(0, len(others) - 1, int(at_most))).astype(int))
    return {others[k] for k in pick}


def _ct_certified(design, emp, thetas, certify: bool, at_most: int | None = None):
    """The validated θ = 0 interval (``analysis.validated_ct.certify_ct``, down to the grid's lower
    end) and, from it, every other section's (``certify_ct_section``: the starts whose flow lands
    in the θ = 0 interval; exactly θ = −α, the impact surface, would be left out, but the grid's ends
    lie 1e-9 rad inside), against the empirical samples;
    the CTSummary fields (all None when not asked for)."""
    keys = ("certified", "sound", "certified_fraction_of_empirical_upper", "certified_core", "certified_lipschitz",
            "certified_rollback_edge", "certified_stopped", "certified_sections_stopped", "certified_seconds")
    if not certify:
        return dict.fromkeys(keys)
    i0 = list(thetas).index(0.0)
    lower = float(emp.y_grid[0])
    cert = certify_ct(design, lower=lower)
    alpha = float(design.params.alpha)
    chosen = _sections_to_certify(thetas, at_most)
    secs = [cert if i == i0 else
            (certify_ct_section(design, float(t), cert, lower=lower)
             if cert.proven and i in chosen and float(t) > -alpha * (1 - 1e-12) else None)
            for i, t in enumerate(thetas)]
    rows = np.full((len(thetas), 2), np.nan)
    for i, c in enumerate(secs):
        if c is not None and c.proven:
            rows[i] = c.interval
    snd = soundness(emp, rows, label="CT, validated certificate")
    bad = {t for t, _ in snd.violations}
    frac = [float("nan")] * len(thetas)
    for i, c in enumerate(secs):
        hi = emp.interval[i, 1]
        if c is not None and c.proven and hi > 0:
            frac[i] = c.interval[1] / hi
    stopped = ["not proven: no theta = 0 certificate" if c is None and not cert.proven else
               "not asked for (ct_certificate_sections)" if c is None and i not in chosen else
               "not proven: the impact surface theta = -alpha" if c is None else c.failure
               for i, c in enumerate(secs)]
    return dict(
        certified=_interval_list(rows),
        sound=[c is not None and bool(c.proven) and float(t) not in bad for c, t in zip(secs, thetas)],
        certified_fraction_of_empirical_upper=frac, certified_core=_interval_list([cert.core]),
        certified_lipschitz=[cert.core_lipschitz], certified_rollback_edge=[cert.rollback_edge],
        certified_stopped=[cert.failure], certified_sections_stopped=stopped,
        certified_seconds=sum(c.seconds for c in secs if c is not None),
    )


def _ct_part(params, phi0, thetas, y, *, n_steps, n_bisect, conv_tol, ct_degree, batch_kw, certify=False,
             certify_sections=None):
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
    return CTSummary(
        theta=thetas.tolist(),
        theta_dot_star=emp.theta_dot_star.tolist(),
        **_ct_certified(design, emp, thetas, certify, certify_sections),
        sos=_interval_list(fam.intervals),
        sos_kind="per-section slice estimates",
        sos_status=fam.statuses,
        sos_sdp_verified=fam.sdp_verified,
        sos_tube=_interval_list(tube.intervals),
        sos_tube_rho=tube.rho,
        sos_tube_caps=tube.caps,
        sos_tube_impact_ok=tube.impact_ok,
        sos_tube_sections_sdp_verified=tube.sections_sdp_verified,
        sound_tube=bool(snd_tube.sound),
        violations_tube=snd_tube.violations[:20],
        n_violations_tube=len(snd_tube.violations),
        conservativeness_tube=snd_tube.conservativeness.tolist(),
        sos_in_domain=_interval_list([lv.interval for lv in inside]),
        sound_in_domain=bool(snd_in.sound),
        sos_rho=[lv.rho for lv in fam.levels],
        sos_rho_sdp=[lv.rho_sos for lv in fam.levels],
        sos_exact_rho=[lv.exact_rho for lv in fam.levels],
        p=[lv.p for lv in fam.levels],
        taylor_degree=fam.degree,
        truncation_error=fam.truncation_error.tolist(),
        relative_truncation_error=fam.relative_truncation_error.tolist(),
        true_dv_negative=fam.true_dv_negative.tolist(),
        empirical=_interval_list(emp.interval),
        empirical_open_ends=emp.open_ends.tolist(),
        conservativeness=snd.conservativeness.tolist(),
        sos_sound=bool(snd.sound),
        violations=snd.violations[:20],
        n_violations=len(snd.violations),
        n_samples=emp.n_samples,
        sos_seconds=fam.seconds,
    ), design, emp


def _full_part(designs, y, *, n_steps, n_bisect, conv_tol, batch_kw, dphi=(0.0, 0.05)) -> FullModelSummary:
    """Full model with the PFL torso law (eq. 11) tracking the DT / CT reference, θ = 0 only.

    Start: (θ, φ, θ̇, φ̇) = (0, φ0 + δφ, θ̇*(0) + y, 0); recovered = walks all steps and settles
    on its own cycle (|θ̇_N − θ̇_{N−1}| ≤ conv_tol; the full loop's cycle differs, §4.3).
    """
    res = {"dt": None, "ct": None}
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
        res[key] = FullModelIntervals(theta=[0.0], dphi=list(dphi), empirical=_interval_list(ivs))
    return FullModelSummary(**res)


def _open_loop_part(params, phi0, thetas, y, *, n_steps, n_bisect, conv_tol, batch_kw):
    phi = jnp.asarray(phi0, jnp.float64)
    ts = exact_limit_cycle(phi, params).theta_dot
    ref = OpenLoopCT(params, phi, ts)
    eng = ClosedFormEngine(params, ConstantTorso(phi), ts, jnp.asarray(conv_tol), n_steps)
    emp = empirical_roa(eng, thetas, ref.nominal_theta_dot, y, n_bisect=n_bisect, **batch_kw)
    return OpenLoopSummary(theta=thetas.tolist(), theta_dot_star=emp.theta_dot_star.tolist(),
                           empirical=_interval_list(emp.interval), empirical_open_ends=emp.open_ends.tolist()), emp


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
    ct_certificate: bool = False,
    ct_certificate_sections: int | None = None,
    progress: bool | None = None,
) -> ROAStudy:
    """Run the SOS and empirical ROA analyses (see the module docstring).

    Arguments:
        params: the wheel (slope included).
        phi0: nominal torso angle φ0 [rad]; default the paper's :data:`~rimless_jax.model.paper.PHI0`.
        controllers: which loops to study, of ``"dt"``, ``"ct"``.
        n_sections: CT sections in [−α, α] (θ = 0 added).
        n_samples: grid points of y per section.
        y_range: the grid's [y_min, y_max] [rad/s].
        n_steps: closed-loop steps per run.
        n_bisect: bisection halvings of each empirical interval end.
        conv_tol: convergence tolerance of a recovered run on θ̇ at the section [rad/s]
            (:mod:`~rimless_jax.analysis.empirical`).
        dt_degree: degree of the Taylor expansion of the exact DT map.
        ct_degree: degree in y of the Taylor model of the CT V̇.
        open_loop: also run the open loop φ ≡ φ0.
        full_model: also run the full model with PFL tracking (slow).
        ct_certificate: also prove the CT loop's interval at θ = 0 (``analysis.validated_ct``,
            ~65 s on 2 cores) and, from it, the other sections' (10–25 s each).
        ct_certificate_sections: prove at most this many sections besides θ = 0 (evenly spread,
            the two ends first); None: every section (``rimless-jax roa --certify-ct``).
        progress: show progress bars (None: when interactive).

    Returns:
        An :class:`ROAStudy`: its :class:`StudySummary`, the designs and the raw empirical results.

    Raises:
        RimlessError: a grid size below its minimum, a bad ``ct_certificate_sections``, an unknown
            controller, or φ0 not finite or outside the torso range (``model.check_torso_angle``).
    """
    check_study_sizes(n_sections, n_samples, n_steps)
    cs = ct_certificate_sections
    if cs is not None and not (isinstance(cs, (int, np.integer)) and not isinstance(cs, bool) and cs >= 0):
        raise RimlessError(f"ct_certificate_sections must be an integer >= 0 or None, got {cs!r}")
    for c in controllers:
        if c not in ("dt", "ct"):
            raise RimlessError(f"unknown controller {c!r}: use dt, ct or both")
    phi0 = float(phi0) if phi0 is not None else paper.PHI0
    check_torso_angle(phi0, params)  # before any work (the designs would refuse it later)
    thetas = _sections(int(n_sections), float(params.alpha))
    y = _y_grid(int(n_samples), y_range)
    kw = dict(n_steps=int(n_steps), n_bisect=int(n_bisect), conv_tol=conv_tol,
              batch_kw=dict(progress=progress))
    t0 = time.perf_counter()
    dt = ct = ol = full = None
    designs, empirical = {}, {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        if "dt" in controllers:
            dt, designs["dt"], empirical["dt"] = _dt_part(params, phi0, y, dt_degree=dt_degree, **kw)
        if "ct" in controllers:
            ct, designs["ct"], empirical["ct"] = _ct_part(params, phi0, thetas, y, ct_degree=ct_degree,
                                                                 certify=ct_certificate,
                                                                 certify_sections=ct_certificate_sections, **kw)
        if open_loop:
            ol, empirical["open_loop"] = _open_loop_part(params, phi0, thetas, y, **kw)
        if full_model:
            full = _full_part(designs, y, **kw)
    unsound = [str(w.message) for w in caught if "UNSOUND" in str(w.message)]
    for msg in unsound:  # re-raise loudly outside the recorder
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    eps = _epsilons(dt, ct)
    summary = StudySummary(
        phi0=phi0, slope=float(params.slope), n_steps=int(n_steps), y_grid=[float(y[0]), float(y[-1]), len(y)],
        paper_epsilon_roa=paper.EPSILON_ROA, dt=dt, ct=ct, open_loop=ol, full_model=full, warnings=unsound,
        epsilon_roa=eps[0], epsilon_roa_in_domain=eps[1], epsilon_roa_empirical=eps[2],
        epsilon_roa_certified=eps[3],
        seconds=time.perf_counter() - t0,
    )
    return ROAStudy(summary=summary, designs=designs, empirical=empirical)


def _epsilons(dt: DTSummary | None, ct: CTSummary | None) -> tuple[float | None, ...]:
    """CT minus DT upper end at θ = 0 of ``sos``, ``sos_in_domain``, ``empirical`` and ``certified``
    [rad/s] (``None`` unless both loops ran and both ends are finite; for ``certified``, also unless
    both loops have a certificate and both are sound there)."""
    if dt is None or ct is None:
        return None, None, None, None
    i0 = ct.theta.index(0.0)

    def diff(c: Intervals, d: Intervals) -> float | None:
        hi_ct, hi_dt = c[i0][1], d[0][1]
        return (hi_ct - hi_dt) if (hi_ct is not None and hi_dt is not None) else None

    ct_cert, ct_sound = getattr(ct, "certified", None), getattr(ct, "sound", None)
    both_sound = isinstance(ct_sound, list) and bool(ct_sound[i0]) and bool(dt.sound[0])
    cert = diff(ct_cert, dt.certified) if (ct_cert is not None and both_sound) else None
    return (diff(ct.sos, dt.sos), diff(ct.sos_in_domain, dt.sos_in_domain), diff(ct.empirical, dt.empirical),
            cert)
