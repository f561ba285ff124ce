"""Empirical 3-D region of attraction of the full model under PFL (eq. 11), DT and CT references.

State: the section coordinates y = (φ, θ̇, φ̇) of the full model at θ = 0 [rad, rad/s, rad/s]
(``FullSystem``: x0 = (0, φ, θ̇, φ̇)); the torso torque is the PFL law of eq. (11) with gains
(k_p, k_d) tracking the DT or the CT reference (``control.closed_loop.full_closed_loop``). The
full loop's own cycle y* is the fixed point of its 3-D section map P (Newton,
``poincare.solve_limit_cycle``, with the runs' θ-engine tableau and steps, stages in a loop).

Samples y0 are drawn uniformly (numpy ``default_rng(seed)``) in an axis-aligned box B around y*,
each is run for at most ``n_steps`` hybrid steps and classified

    recovered  ⇔  every step walks (status WALKING) until, at some step k ≤ N, ‖y_k − y*‖_∞ ≤ conv_tol

(max norm over the three components, mixed units rad and rad/s: the cycle's multipliers are
≤ 0.5 in modulus for both loops (0.28, 0.024, 0.015 for CT at the paper's φ0), so a run within
conv_tol = 1e-2 of y* is deep in the local basin). A run stops at its first step that falls or
lands in that ball: the runs go in rounds of :data:`ROUND_STEPS` steps, after each of which the
decided rows are set aside (on the host) and only the rest run on, in chunks of one shape, so a
batch costs about the steps its rows need, not N each. (Until 2026-12-20 the rule was
‖y_N − y*‖ ≤ conv_tol at k = N exactly, with every row run N steps: a row that enters the ball and
leaves it again would differ; ``benchmarks/bench_full_roa.py`` counts such rows.) The empirical volume is vol(B) · (recovered fraction), a Monte-Carlo
estimate with binomial standard error vol(B)·√(f(1 − f)/n) (reported). It is the volume of the
region *inside B*: the region is unbounded towards fast starts (θ̇ → −∞ recovers), so B cuts it.

Engines (the choice this module makes, issue 12 item 4). The θ engine (fixed steps in the wheel
angle, ``simulate.theta``) is the fast engine: under PFL the torso error obeys ë = −k_p e − k_d ė
(k_d = 20: double pole at −10 1/s, not stiff), so 12 Dopri8 steps per phase agree with 32 to ~1e-6
on the section state. Its domain is θ̇ < 0 (rolling forward), and near θ̇ = 0 it is inaccurate:
against the time engine (1e-12) the classifications of 4000 DT starts differed only for
θ̇0 ∈ (−0.063, 0) (any of 8…32 steps per phase). So

* a start with θ̇0 < :data:`SLOW_START` (−0.15 rad/s) runs ``n_steps`` θ-engine steps;
* a *slow start* θ̇0 ≥ SLOW_START — including θ̇0 > 0, which rolls back first (outside the θ
  engine's domain; the paper's initial state has θ̇ = +1/2) — runs its first hybrid step with the
  time engine (``VALUES_BATCH_CONFIG``, diffrax with events; the CT clip's kinks not located: values
  only. With 1e5 CT samples the 16 174 slow starts came out bit for bit as with them located — so no
  first step reached the clip there: a located kink splits the solve — and a step that does is one
  adaptive solve across PFL's jump, its error controlled as elsewhere; the gain is compile time,
  ``benchmarks/check_slow_start_kinks.py``), in a second batch of only those rows
  (``fallback=True`` would run the time engine for every lane under vmap), and then the same
  ``n_steps`` θ-engine steps from where that step ended (a failed first step stays failed). A slow
  start is thus run for at most n_steps + 1 steps; its time-engine step is not tested for the ball.

Certified inner estimate (DT reference, ``certify=True``): the largest ball-arithmetic-proven Lyapunov
ellipsoid of ``analysis.validated_full`` (every start in it walks every step and converges; checked
here against the samples that fall inside it: ``certified_sound``). None for the CT reference:
:data:`CERTIFIED_REASON`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.batch import batch_apply
from rimless_jax.analysis.empirical import VALUES_BATCH_CONFIG, Outcome
from rimless_jax.analysis.validated_full import ValidatedFull, certify_full
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams, check_torso_angle
from rimless_jax.simulate.rollout import rollout
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.status import Status, status_name

__all__ = [
    "CERTIFIED_REASON", "CONTROLLERS", "NOT_REQUESTED", "FULL_CONFIG", "SLOW_START", "FullLoop", "FullROA", "FullROASlice",
    "default_box", "full_loop", "full_model_roa", "full_model_roa_slices",
]

CONTROLLERS = ("dt", "ct")
"""The references the PFL law can track here."""

SLOW_START = -0.15
"""Starts with θ̇0 ≥ this [rad/s] take their first step on the time engine (module docstring):
2.4× the largest |θ̇0| at which the θ and time engines were seen to disagree (0.063 rad/s)."""

FULL_CONFIG = SolverConfig(engine="theta", theta_steps=12, stage_loop=False)
"""The θ engine of the sampled runs: 12 Dopri8 steps per phase, stages unrolled (the fastest batched
run; it compiles slower, once per controller). One step from the default box's fast starts (CT,
16 710 of 20 000), against 32 steps: |Δy| median 8e-12, 99 % 2.6e-6, 99.9 % 5.4e-5, largest 2.3e-3
(at y0 = (0.035, −0.165, −1.80), close to stall; it was 5.2e-3, at a start whose reference enters and
leaves the clip within 0.02 rad, before the θ engine's kink roots were safeguarded:
tests/test_clip_excursion.py), below ``conv_tol``; 8 steps reach 3.7e-2 (at a start with θ̇0 ≈ −0.165
rad/s, close to stall), above it, so 12 stay although 8 ran faster (the 20 000-sample study 41.9 vs
55.6 s cold in one run; ``benchmarks/check_full_roa_steps.py``). Stages in a loop
compile in ~7 s instead of ~17 s but ran the 1e5-sample study 12 % slower (126.9 vs 113.7 s).
The CT clip's kinks stay located (the engine's 2 per phase): with 1 or 0 the study ran 49.0 / 25.4 s
against 58.4 s and classified 20 000 samples alike, but one step across the clip was off by up to
7.6e-2 / 0.44 (``check_full_roa_steps.py --steps 12 --kinks 2,1,0``, before the safeguarded roots)."""

CERTIFIED_REASON = (
    "not computed for the CT reference: the proven ellipsoid (analysis.validated_full) covers PFL tracking "
    "the DT reference, whose torso error has a closed form on a step; the CT reference's clip kink and its "
    "rate in PFL's damping are not handled (issue 12 item 4); the empirical volume is a Monte-Carlo "
    "estimate, not a proof"
)
"""Why ``certified_volume`` is null for the CT reference."""

NOT_REQUESTED = "not requested (certify=False; rimless-jax roa --full computes it for DT)"
"""Why ``certified_volume`` is null when the certificate was not asked for."""

NAMES = ("phi", "theta_dot", "phi_dot")
"""The section coordinates y = (φ, θ̇, φ̇) [rad, rad/s, rad/s]."""


ROUND_STEPS = 1
"""Hybrid steps per round of the sampled runs: after each round the rows that fell or reached the
ball ‖y − y*‖_∞ ≤ conv_tol are classified and set aside, and only the others run on (module
docstring). The classification does not depend on it; the cost does: with one step per round a row
costs the steps it needs (CT, 8000 samples, counted ad hoc from ``FullROA``'s steps: 36 066 sample-steps,
4.5 per row; rounds of 3 ran 71 667; the time: ``benchmarks/bench_full_roa.py --round-steps M``)."""

ROUND_CHUNK = 2048
"""Rows per device call of every round and of the slow starts' batch, whatever the number of samples
(``chunk_size`` may ask for fewer): one compiled program of each for a loop's study and its slices
(which have other row counts), and a later round, with fewer rows left, pads at most one chunk."""

ROUND_MIN_ROWS = 256
"""A batch of fewer rows runs as one chunk of its own size (small runs: little padding)."""


class _Round(eqx.Module):
    """``n`` hybrid steps of ``system`` from a section state: every step's section state and status."""

    system: eqx.Module
    n: int = eqx.field(static=True)
    config: SolverConfig = eqx.field(static=True)

    def __call__(self, y: jax.Array) -> tuple[jax.Array, jax.Array]:
        r = rollout(self.system, self.system.from_section(y), self.n, self.config)
        return r.steps.x_end[:, 1:], r.steps.status


def _run_row(y, runs):
    return runs(y)


def _first_step_row(y, system, config):
    r = rollout(system, system.from_section(y), 1, config)
    return system.to_section(r.steps.x_end[-1]), r.status


class FullLoop(eqx.Module):
    """One closed loop of the full model and its cycle (:func:`full_loop`)."""

    controller: str = eqx.field(static=True)
    """"dt" or "ct"."""
    system: eqx.Module
    """The ``FullSystem`` with PFL (eq. 11) tracking the reference."""
    y_star: jax.Array
    """The cycle's section state (φ*, θ̇*, φ̇*) [rad, rad/s, rad/s]."""
    multipliers: jax.Array
    """|eigenvalues| of DP(y*) (all < 1)."""


def full_loop(params: WheelParams, phi0: float, controller: str, *, kp: float = 100.0, kd: float = 20.0,
              config: SolverConfig = FULL_CONFIG, design=None) -> FullLoop:
    """The full model under PFL tracking the DT or CT reference, and its stable cycle.

    Arguments:
        params: the wheel.
        phi0: nominal torso angle φ0 [rad] (inside the torso range).
        controller: "dt" or "ct".
        kp: PFL proportional gain k_p [1/s²].
        kd: PFL derivative gain k_d [1/s].
        config: the θ-engine settings of the runs (the cycle is solved with the same tableau and
            steps, its RK stages in a loop).
        design: a ``DTDesign``/``CTDesign`` to reuse (None: ``design_dt(params, phi0, n_check=0)`` or
            ``design_ct(params, phi0)``, as the ROA study builds them).

    Returns:
        The :class:`FullLoop`.

    Raises:
        RimlessError: an unknown controller, φ0 outside the torso range, or no stable cycle
            (Newton failed or a multiplier has modulus ≥ 1).
    """
    from rimless_jax.control import design_ct, design_dt
    from rimless_jax.control.closed_loop import full_closed_loop, make_reference
    from rimless_jax.control.nominal import nominal_theta_dot0
    from rimless_jax.poincare import solve_limit_cycle

    if controller not in CONTROLLERS:
        raise RimlessError(f"controller must be one of {', '.join(CONTROLLERS)}; got {controller!r}")
    for name, v in (("kp", kp), ("kd", kd)):
        if not np.isfinite(v) or v <= 0:
            raise RimlessError(f"{name} must be finite and > 0, got {v}")
    check_torso_angle(phi0, params)
    if design is None:
        design = design_dt(params, phi0, n_check=0) if controller == "dt" else design_ct(params, phi0)
    ref = make_reference(controller, phi0, **{controller: design})
    system = full_closed_loop(ref, params, kp=kp, kd=kd)
    guess = jnp.array([phi0, nominal_theta_dot0(params, phi0), 0.0])
    # Newton's forward-mode Jacobian compiles ~3× faster with the RK stages in a loop (the same
    # tableau and steps: the cycle moves by round-off; CT: 10.8 s instead of 30.1 s cold). Set here,
    # not left to poincare.cycles.newton_config: the sampled runs' FULL_CONFIG unrolls explicitly.
    lc = solve_limit_cycle(system, guess, dataclasses.replace(config, stage_loop=True))
    mult = np.abs(np.asarray(lc.multipliers))
    if int(lc.status) != Status.WALKING or not np.all(mult < 1.0):
        raise RimlessError(
            f"controller {controller!r}: no stable full-model cycle under PFL (kp={kp}, kd={kd}): status "
            f"{status_name(int(lc.status))}, |multipliers| {mult.tolist()}"
        )
    return FullLoop(controller, system, lc.section_state, jnp.asarray(mult))


def default_box(y_star, params: WheelParams) -> np.ndarray:
    """The default sampling box around y* (rows φ, θ̇, φ̇; columns lo, hi).

    φ* ± 0.3 rad (±17°: larger than the torso swings the DT/CT laws command about φ0), cut to the
    torso range (γ, π/2 + γ); θ̇ ∈ [θ̇* − 2, θ̇* + 1.5]: the slow side reaches past θ̇ = 0 (starts
    that roll back first, as the paper's initial state; the stall boundary lies there), the fast side
    recovers throughout (the region is unbounded there, the box cuts it); φ̇* ± 2 rad/s.

    Arguments:
        y_star: the cycle's (φ*, θ̇*, φ̇*).
        params: the wheel (slope γ).

    Returns:
        (3, 2) float array [[φ_lo, φ_hi], [θ̇_lo, θ̇_hi], [φ̇_lo, φ̇_hi]].
    """
    ys = np.asarray(y_star, float)
    g = float(params.slope)
    return np.array([[max(ys[0] - 0.3, g + 1e-6), min(ys[0] + 0.3, g + np.pi / 2 - 1e-6)],
                     [ys[1] - 2.0, ys[1] + 1.5], [ys[2] - 2.0, ys[2] + 2.0]])


def _check_box(box) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    if b.shape != (3, 2):
        raise RimlessError(f"box must be 3 rows (phi, theta_dot, phi_dot) of [lo, hi], got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise RimlessError(f"box must be finite, got {b.tolist()}")
    if not np.all(b[:, 1] > b[:, 0]):
        raise RimlessError(f"box: every row needs lo < hi, got {b.tolist()}")
    return b


def _check_settings(n_steps: int, conv_tol: float, chunk_size: int) -> None:
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise RimlessError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    if int(n_steps) < 1:
        raise RimlessError(f"n_steps must be >= 1, got {n_steps}")
    if not (np.isfinite(conv_tol) and conv_tol > 0):
        raise RimlessError(f"conv_tol must be finite and > 0, got {conv_tol}")


def _round_chunk(n_rows: int, chunk_size: int) -> int:
    """Rows per device call (padded) for a batch of ``n_rows``: :data:`ROUND_CHUNK` or ``chunk_size``
    if smaller, the same for every batch of at least :data:`ROUND_MIN_ROWS` rows (or that chunk),
    and ``n_rows`` itself for a smaller one."""
    c = min(chunk_size, ROUND_CHUNK)
    return c if n_rows >= min(c, ROUND_MIN_ROWS) else max(n_rows, 1)


def _classify(loop: FullLoop, ys: np.ndarray, *, n_steps: int, conv_tol: float, config: SolverConfig,
              chunk_size: int, progress: bool | None) -> tuple[Outcome, np.ndarray]:
    """Every row's :class:`Outcome` and the mask of slow starts (module docstring's engines and rounds).

    ``steps``: steps completed when the row was decided (a fall: before it; an entry to the ball:
    including it; unconverged: n_steps; a slow start's time-engine step counted). ``error``:
    ‖y − y*‖_∞ at the entry step, at step N if unconverged, inf for a fall.
    """
    n_steps = int(n_steps)
    ys = np.array(ys, dtype=np.float64)
    n = len(ys)
    slow = ys[:, 1] >= SLOW_START
    status = np.full(n, Status.WALKING, np.int32)  # a slow start's first-step status, then the run's
    if slow.any():
        y1, st1 = batch_apply(_first_step_row, ys[slow], (loop.system, VALUES_BATCH_CONFIG),
                              chunk_size=_round_chunk(int(slow.sum()), int(chunk_size)), pad_to_chunk=True,
                              progress=progress, desc="full ROA, slow starts (time engine)")
        status[slow] = st1
        ys[slow] = np.where((st1 == Status.WALKING)[:, None], y1, ys[slow])
    first_failed = status != Status.WALKING
    steps = np.zeros(n, np.int64)
    err = np.full(n, np.inf)
    rec = np.zeros(n, bool)
    active = np.flatnonzero(status == Status.WALKING)
    m = min(ROUND_STEPS, int(n_steps))
    step = _Round(loop.system, m, config)
    chunk = _round_chunk(len(active), int(chunk_size))
    y_star = np.asarray(loop.y_star)
    done = 0
    while active.size:
        ends, sts = batch_apply(_run_row, ys[active], (step,), chunk_size=chunk, pad_to_chunk=True,
                                progress=progress,
                                desc=f"full ROA, step {done + 1}" if m == 1 else f"full ROA, steps {done + 1}-{done + m}")
        ends, sts = np.asarray(ends), np.asarray(sts)
        e = np.max(np.abs(ends - y_star), axis=2)
        usable = np.arange(m) < n_steps - done
        fell = (sts != Status.WALKING) & usable
        inside = ~fell & (e <= conv_tol) & usable
        hit = fell | inside
        decided = hit.any(1)  # fell, or reached the ball, at its first hit j of this round
        j = np.where(decided, hit.argmax(1), min(m, n_steps - done) - 1)
        rows = np.arange(len(active))
        fell_j, in_j = fell[rows, j] & decided, inside[rows, j] & decided
        fin = decided | (done + m >= n_steps)  # or walked every step, never inside: unconverged
        i = active[fin]
        status[i] = np.where(fell_j, sts[rows, j], Status.WALKING)[fin]
        steps[i] = (done + np.where(decided, j + in_j, n_steps - done))[fin]  # steps completed
        rec[i] = in_j[fin]
        err[i] = np.where(fell_j, np.inf, e[rows, j])[fin]
        ys[active[~fin]] = ends[~fin, m - 1]
        active = active[~fin]
        done += m
    steps = np.where(slow & ~first_failed, steps + 1, steps)  # a slow start's time-engine first step
    return Outcome(status, steps, err, rec), slow


@dataclass(frozen=True)
class FullROA:
    """The empirical 3-D region of attraction of one full closed loop (:func:`full_model_roa`)."""

    controller: str
    """"dt" or "ct" (the reference the PFL law tracks)."""
    phi0: float
    """Nominal torso angle φ0 [rad]."""
    fixed_point: np.ndarray
    """y* = (φ*, θ̇*, φ̇*) of the full loop's cycle [rad, rad/s, rad/s]."""
    multipliers: np.ndarray
    """|eigenvalues| of DP(y*)."""
    box: np.ndarray
    """(3, 2) sampling box [[lo, hi]] of (φ, θ̇, φ̇)."""
    samples: np.ndarray
    """(N, 3) sampled starts y0."""
    recovered: np.ndarray
    """(N,) bool: walked every step until ‖y_k − y*‖_∞ ≤ conv_tol at some step k ≤ n_steps."""
    status: np.ndarray
    """(N,) int32 final :class:`~rimless_jax.status.Status` (WALKING for a walking but unconverged run)."""
    slow_start: np.ndarray
    """(N,) bool: θ̇0 ≥ SLOW_START, first step on the time engine."""
    n_steps: int
    """The most θ-engine steps per run (slow starts: one time-engine step more)."""
    conv_tol: float
    """Convergence tolerance, max norm over (φ, θ̇, φ̇) [rad, rad/s]."""
    kp: float
    """PFL k_p [1/s²]."""
    kd: float
    """PFL k_d [1/s]."""
    theta_steps: int
    """θ-engine Dopri8 steps per phase."""
    seed: int
    """Seed of numpy's ``default_rng`` for the samples."""
    seconds: float
    """Wall time, cycle solve included [s]."""
    certified: ValidatedFull | None = None
    """The proven ellipsoid (DT reference with ``certify=True``; its ``rho`` None if no level proved)."""
    certified_reason: str = field(default=NOT_REQUESTED)
    """Why ``certified`` is None or empty ('' when an ellipsoid is proven)."""

    @property
    def certified_volume(self) -> float | None:
        """Volume of the proven ellipsoid [rad · (rad/s)²], or None."""
        return None if self.certified is None else self.certified.volume

    @property
    def certified_inside(self) -> np.ndarray:
        """(N,) bool: the samples inside the proven ellipsoid."""
        return np.zeros(self.n_samples, bool) if self.certified is None else self.certified.contains(self.samples)

    @property
    def certified_sound(self) -> bool | None:
        """Every sample inside the proven ellipsoid recovered (None: no ellipsoid, or no sample inside:
        with the default box ~2 of 1e5 samples fall in it, so this is a weak check there)."""
        inside = self.certified_inside
        if self.certified_volume is None or not inside.any():
            return None
        return bool(np.all(self.recovered[inside]))

    @property
    def certified_fraction_of_empirical(self) -> float | None:
        """certified_volume / empirical_volume (None: no ellipsoid or an empty empirical region)."""
        v = self.certified_volume
        return None if v is None or self.empirical_volume <= 0 else v / self.empirical_volume

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(len(self.recovered))

    @property
    def box_volume(self) -> float:
        """vol(B) = Π (hi − lo) [rad · (rad/s)²]."""
        return float(np.prod(self.box[:, 1] - self.box[:, 0]))

    @property
    def volume_fraction(self) -> float:
        """Recovered fraction f of the samples."""
        return float(np.mean(self.recovered))

    @property
    def empirical_volume(self) -> float:
        """vol(B) · f [rad · (rad/s)²]: the Monte-Carlo volume of the region inside B."""
        return self.box_volume * self.volume_fraction

    @property
    def volume_standard_error(self) -> float:
        """vol(B) √(f(1 − f)/N): the binomial standard error of ``empirical_volume``."""
        f = self.volume_fraction
        return self.box_volume * float(np.sqrt(f * (1 - f) / self.n_samples))

    def failures(self) -> dict[str, int]:
        """Count of the failed samples by final status name ("walking": walked but did not converge)."""
        bad = self.status[~self.recovered]
        return {status_name(c): int(n) for c, n in zip(*np.unique(bad, return_counts=True))}

    def report(self) -> dict:
        """The JSON summary (``rimless-jax roa --full --json``'s per-controller ``full`` entry)."""
        return {
            "empirical_volume": self.empirical_volume,
            "empirical_volume_standard_error": self.volume_standard_error,
            "volume_fraction": self.volume_fraction,
            "box": self.box.tolist(),
            "box_volume": self.box_volume,
            "box_axes": list(NAMES),
            "n_samples": self.n_samples,
            "n_slow_starts": int(self.slow_start.sum()),
            "failed_by_status": [{"status": k, "count": v} for k, v in self.failures().items()],
            "certified_volume": self.certified_volume,
            "certified_reason": self.certified_reason,
            "certified_fraction_of_empirical": self.certified_fraction_of_empirical,
            "certified_sound": self.certified_sound,
            "certified_samples_inside": int(self.certified_inside.sum()),
            **({} if self.certified is None else self.certified.report()),
            "fixed_point": self.fixed_point.tolist(),
            "multipliers": self.multipliers.tolist(),
            "n_steps": self.n_steps,
            "conv_tol_max_norm": self.conv_tol,
            "kp": self.kp,
            "kd": self.kd,
            "theta_steps": self.theta_steps,
            "seed": self.seed,
            "seconds": self.seconds,
        }


def full_model_roa(
    params: WheelParams,
    phi0: float,
    controller: str,
    *,
    n_samples: int = 100_000,
    box=None,
    n_steps: int = 12,
    conv_tol: float = 1e-2,
    seed: int = 0,
    kp: float = 100.0,
    kd: float = 20.0,
    config: SolverConfig = FULL_CONFIG,
    chunk_size: int = 1 << 14,
    progress: bool | None = None,
    loop: FullLoop | None = None,
    certify: bool = False,
) -> FullROA:
    """Monte-Carlo region of attraction of the full loop in (φ, θ̇, φ̇) at θ = 0 (module docstring).

    y0 ~ U(B) (``numpy.random.default_rng(seed)``), each run for at most ``n_steps`` steps and
    classified recovered ⇔ every step WALKING until ‖y_k − y*‖_∞ ≤ conv_tol at some k ≤ n_steps.

    Arguments:
        params: the wheel.
        phi0: nominal torso angle φ0 [rad].
        controller: "dt" or "ct": the reference the PFL law tracks.
        n_samples: N ≥ 1 samples.
        box: (3, 2) [[lo, hi]] of (φ, θ̇, φ̇); None: :func:`default_box`.
        n_steps: the most θ-engine steps per run (≥ 1).
        conv_tol: max-norm radius of the ball around y* that ends a run as recovered (> 0).
        seed: sample seed.
        kp: PFL k_p [1/s²].
        kd: PFL k_d [1/s].
        config: θ-engine settings (``engine="theta"``).
        chunk_size: rows per device call (``batch_apply``; the result does not depend on it).
        progress: progress bars (``batch_apply``).
        loop: a :class:`FullLoop` to reuse (None: :func:`full_loop`).
        certify: also the proven ellipsoid of ``analysis.validated_full`` (DT reference only; ~15 s
            on 2 cores; the CT reference gets :data:`CERTIFIED_REASON`, a refusal its message).

    Returns:
        The :class:`FullROA`.

    Raises:
        RimlessError: n_samples < 1, a bad box (shape, NaN, lo ≥ hi), bad n_steps/conv_tol/gains, a
            non-θ engine, an unknown controller, or no stable cycle.
    """
    t0 = time.perf_counter()
    if int(n_samples) < 1:
        raise RimlessError(f"n_samples must be >= 1, got {n_samples}")
    _check_settings(n_steps, conv_tol, chunk_size)
    if box is not None:
        _check_box(box)
    if config.engine != "theta":
        raise RimlessError(f"config.engine must be 'theta' (the fast engine of this study), got {config.engine!r}")
    if loop is None:
        loop = full_loop(params, phi0, controller, kp=kp, kd=kd, config=config)
    ys = np.asarray(loop.y_star)
    b = _check_box(box if box is not None else default_box(ys, params))
    rng = np.random.default_rng(int(seed))
    samples = b[:, 0] + rng.uniform(size=(int(n_samples), 3)) * (b[:, 1] - b[:, 0])
    cert, reason = None, NOT_REQUESTED
    if certify and loop.controller == "dt":  # before the sampling: its failure costs no samples
        try:
            cert = certify_full(loop)
            reason = "" if cert.rho is not None else f"no level proved: {cert.failure}"
        except RimlessError as exc:
            reason = f"not proven: {exc}"
    elif certify:
        reason = CERTIFIED_REASON
    out, slow = _classify(loop, samples, n_steps=n_steps, conv_tol=conv_tol, config=config,
                          chunk_size=chunk_size, progress=progress)
    return FullROA(
        controller=loop.controller, phi0=float(phi0), fixed_point=ys, multipliers=np.asarray(loop.multipliers),
        box=b, samples=samples, recovered=np.asarray(out.recovered, bool), status=np.asarray(out.status),
        slow_start=slow, n_steps=int(n_steps), conv_tol=float(conv_tol), kp=float(kp), kd=float(kd),
        theta_steps=int(config.steps_for(loop.system)), seed=int(seed), seconds=time.perf_counter() - t0,
        certified=cert, certified_reason=reason,
    )


@dataclass(frozen=True)
class FullROASlice:
    """Recovered/failed starts on a dense grid of one coordinate plane through y*."""

    controller: str
    """"dt" or "ct"."""
    axes: tuple[str, str]
    """Names of the two varied coordinates (of ``NAMES``)."""
    fixed: tuple[str, float]
    """The held coordinate and its value (the cycle's)."""
    x: np.ndarray
    """(nx,) values of ``axes[0]``."""
    y: np.ndarray
    """(ny,) values of ``axes[1]``."""
    recovered: np.ndarray
    """(nx, ny) bool."""
    status: np.ndarray
    """(nx, ny) final statuses."""
    fixed_point: np.ndarray
    """y* (φ*, θ̇*, φ̇*)."""
    n_steps: int
    """The most steps per run."""
    conv_tol: float
    """Max-norm convergence tolerance."""


def full_model_roa_slices(
    params: WheelParams,
    phi0: float,
    controller: str,
    *,
    n: int = 100,
    box=None,
    n_steps: int = 12,
    conv_tol: float = 1e-2,
    kp: float = 100.0,
    kd: float = 20.0,
    config: SolverConfig = FULL_CONFIG,
    chunk_size: int = 1 << 14,
    progress: bool | None = None,
    loop: FullLoop | None = None,
) -> tuple[FullROASlice, FullROASlice]:
    """Two 2-D slices of the region through y*: (φ, θ̇) at φ̇ = φ̇*, and (θ̇, φ̇) at φ = φ*.

    Each an n × n grid spanning the box's ranges, classified as in :func:`full_model_roa`.

    Arguments:
        params, phi0, controller, box, n_steps, conv_tol, kp, kd, config, chunk_size, progress, loop:
            as :func:`full_model_roa`.
        n: grid points per axis (≥ 2).

    Returns:
        (the (φ, θ̇) slice, the (θ̇, φ̇) slice).

    Raises:
        RimlessError: n < 2, or any error of :func:`full_model_roa`.
    """
    if int(n) < 2:
        raise RimlessError(f"n (grid points per axis) must be >= 2, got {n}")
    _check_settings(n_steps, conv_tol, chunk_size)
    if box is not None:
        _check_box(box)
    if loop is None:
        loop = full_loop(params, phi0, controller, kp=kp, kd=kd, config=config)
    ys = np.asarray(loop.y_star)
    b = _check_box(box if box is not None else default_box(ys, params))
    g = [np.linspace(lo, hi, int(n)) for lo, hi in b]
    planes = (((0, 1), 2), ((1, 2), 0))
    rows = []
    for (i, j), k in planes:
        A, Bm = np.meshgrid(g[i], g[j], indexing="ij")
        r = np.empty((A.size, 3))
        r[:, i], r[:, j], r[:, k] = A.ravel(), Bm.ravel(), ys[k]
        rows.append(r)
    out, _ = _classify(loop, np.concatenate(rows), n_steps=n_steps, conv_tol=conv_tol, config=config,
                       chunk_size=chunk_size, progress=progress)
    m = int(n) ** 2
    res = []
    for s, ((i, j), k) in enumerate(planes):
        sl = slice(s * m, (s + 1) * m)
        res.append(FullROASlice(
            controller=loop.controller, axes=(NAMES[i], NAMES[j]), fixed=(NAMES[k], float(ys[k])), x=g[i], y=g[j],
            recovered=np.asarray(out.recovered[sl], bool).reshape(int(n), int(n)),
            status=np.asarray(out.status[sl]).reshape(int(n), int(n)), fixed_point=ys, n_steps=int(n_steps),
            conv_tol=float(conv_tol)))
    return res[0], res[1]
