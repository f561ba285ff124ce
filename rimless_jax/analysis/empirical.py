"""Empirical regions of attraction: batched closed-loop runs, grids, bisection, 2-D maps (paper §4.3).

A sample is a state on a section θ_i: x0 = (θ_i, θ̇*(θ_i) + y) for the reduced model, plus
torso perturbations (φ0 + δφ, δφ̇) for the full model. It is run for ``n_steps`` hybrid steps
and classified

    recovered  ⇔  every step walks (status WALKING) and the run converged to the cycle:
                  |θ̇_N − θ̇*(0)| ≤ conv_tol at the last section crossing (reduced), or
                  |θ̇_N − θ̇_{N−1}| ≤ conv_tol (full model: it settles on its own cycle,
                  which differs from the reduced one, paper §4.3).

Two engines give the same classification (tested against each other):

* :class:`ClosedFormEngine`: for torso policies that hold φ constant over a step (open loop
  ``ConstantTorso``, the DT controller) every step is a constant-φ step, whose map is the
  closed form of ``poincare.exact`` (first integral ½(m̃θ̇)² + W; the first step from an
  off-section start is ``exact_step_from_state``): exact, and far cheaper than integrating;
* :class:`IntegratedEngine`: ``simulate.rollout`` (the hybrid system of eq. 5; diffrax, events)
  for any system/policy (CT controller, full model with PFL, eq. 11).

All batches go through :func:`rimless_jax.analysis.batch.batch_apply` (vmap, sharded over
the devices, chunked). The boundary of the recovered interval around y = 0 is refined by a
batched bisection: every (section, side) bracket is halved in one batch per iteration.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from rimless_jax.analysis.batch import MIN_CHUNK, as_rows, batch_apply
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import AngleGrid, SampleRows, SectionBatch
from rimless_jax.poincare.exact import exact_poincare_map, exact_step_from_state
from rimless_jax.simulate.rollout import rollout
from rimless_jax.status import Status
from rimless_jax.simulate.swing import SolverConfig

__all__ = [
    "BATCH_CONFIG", "VALUES_BATCH_CONFIG", "ClosedFormEngine", "EmpiricalROA", "IntegratedEngine", "Outcome", "Soundness",
    "empirical_roa", "evaluate", "soundness", "steps_map",
]

BATCH_CONFIG = SolverConfig(engine="time", rtol=1e-9, atol=1e-9, event_tol=1e-11)
"""The time engine for both models: ROA samples include rolling-back and near-stall starts,
which the θ engine hands to the time engine anyway (``fallback``), and under ``vmap`` a
fallback runs both engines for every lane. Moving the batches onto the θ engine is ROA work
(issue 12). Tolerance 1e-9 is far below any boundary resolution we report (the bisection stops
at ~1e-4 rad/s) and cheaper than the 1e-12 defaults."""
VALUES_BATCH_CONFIG = dataclasses.replace(BATCH_CONFIG, theta_kinks=0)
"""``BATCH_CONFIG`` for batches that need values only (no Jacobian): one adaptive solve across a
policy's kinks instead of one per branch, which keeps the map's accuracy and loses only the
Jacobian's jump term. ``IntegratedEngine``'s default for the reduced model (the CT clip: φ, hence θ̈,
has a kink, not a jump): ``python benchmarks/check_batch_kinks.py`` (4096 CT starts × 30 steps,
2026-12-21) gave the same status, steps and recovered flag for every row, convergence errors within
1.5e-11; compile 12.9 → 8.4 s and 7.7 → 5.2 s (two runs), the warm run 16.6 → 13.3 s and 8.52 → 8.61 s
(no clear change). ``IntegratedEngine`` keeps ``BATCH_CONFIG`` for the full model (PFL's field jumps
at the clip, where one solve across the jump can run slower: benchmarks/README.md, "The time engine
through the same kinks"); ``analysis.full_roa``'s slow starts use this one (measured there)."""



StartRow = Float[Array, "4"]
"""One start (θ, θ̇, δφ, δφ̇) [rad, rad/s, rad, rad/s] of a batch (``evaluate`` pads (θ, θ̇) with zeros)."""


class Outcome(eqx.Module):
    """The classification of one run (or, batched, of many: leading axis N)."""

    status: jax.Array
    """Final status (first failure, or WALKING)."""
    steps: jax.Array
    """Steps completed before the failure (n_steps if none): 'steps to failure'."""
    error: jax.Array
    """Convergence error at the end [rad/s] (see module docstring)."""
    recovered: jax.Array
    """Every step walked and the run converged (the module docstring's "recovered")."""


def _phi_of(policy, x):
    return policy(x, policy.at_section(x))


class ClosedFormEngine(eqx.Module):
    """Exact reduced-model runs for policies whose φ is constant over each step.

    ``policy.at_section`` is evaluated at the start state and then at every section
    crossing, as ``simulate.hybrid_step`` does; ``policy(x, ctx)`` must not depend on x
    within the step (true for ``ConstantTorso`` and ``DTTorso``).
    """

    params: WheelParams
    policy: eqx.Module
    target: jax.Array
    """θ̇*(0) of the cycle the runs must converge to [rad/s]."""
    conv_tol: jax.Array
    """Largest |θ̇_N − θ̇*(0)| of a recovered run [rad/s]."""
    n_steps: int = eqx.field(static=True, default=30)
    """Hybrid steps per run."""

    def __call__(self, row: StartRow) -> Outcome:
        """Run ``n_steps`` closed-form steps from one row and classify the run.

        Arguments:
            row: (θ, θ̇, δφ, δφ̇): the start state is (θ, θ̇) [rad, rad/s]; δφ, δφ̇ are ignored.

        Returns:
            The run's :class:`Outcome`.
        """
        p = self.params
        theta, thd = row[0], row[1]
        x0 = jnp.stack([theta, thd])
        thd1, st1 = exact_step_from_state(theta, thd, _phi_of(self.policy, x0), p)

        def body(c, _):
            v, status, n = c
            phi = _phi_of(self.policy, jnp.stack([jnp.zeros_like(v), v]))
            e = exact_poincare_map(v, phi, p)
            alive = status == Status.WALKING
            new_status = jnp.where(alive, e.status, status)
            ok = new_status == Status.WALKING
            return (jnp.where(ok, e.theta_dot_next, v), new_status, n + ok.astype(jnp.int32)), None

        init = (thd1, st1, (st1 == Status.WALKING).astype(jnp.int32))
        (v, status, n), _ = jax.lax.scan(body, init, None, length=self.n_steps - 1)
        err = jnp.abs(v - self.target)
        ok = (status == Status.WALKING) & (err <= self.conv_tol)
        return Outcome(status, n, err, ok)


class IntegratedEngine(eqx.Module):
    """``simulate.rollout`` of any reduced or full system (diffrax with events).

    Rows are (θ, θ̇, δφ, δφ̇); the full model starts at (θ, phi_start + δφ, θ̇, δφ̇).
    ``target`` None-like (NaN): converge to the run's own cycle (|θ̇_N − θ̇_{N−1}|).
    """

    system: eqx.Module
    """A ``ReducedSystem`` or ``FullSystem`` (policy included)."""
    target: jax.Array
    """θ̇*(0) the runs must converge to [rad/s], or NaN: to the run's own cycle."""
    conv_tol: jax.Array
    """Largest convergence error of a recovered run [rad/s]."""
    phi_start: jax.Array
    """Full model: the torso angle the perturbation δφ is added to [rad]."""
    n_steps: int = eqx.field(static=True, default=30)
    """Hybrid steps per run."""
    config: SolverConfig | None = eqx.field(static=True, default=None)
    """The engine's settings; None: ``VALUES_BATCH_CONFIG`` for a reduced system, else ``BATCH_CONFIG``."""

    def _x0(self, row):
        if self.system.theta_dot_index == 1:
            return row[:2]
        return jnp.stack([row[0], self.phi_start + row[2], row[1], row[3]])

    def __call__(self, row: StartRow) -> Outcome:
        """Roll out ``n_steps`` hybrid steps from one row and classify the run.

        Arguments:
            row: (θ, θ̇, δφ, δφ̇) [rad, rad/s, rad, rad/s]; the reduced model uses (θ, θ̇).

        Returns:
            The run's :class:`Outcome`.
        """
        config = self.config
        if config is None:
            config = VALUES_BATCH_CONFIG if self.system.theta_dot_index == 1 else BATCH_CONFIG
        r = rollout(self.system, self._x0(row), self.n_steps, config)
        i = self.system.theta_dot_index
        last = r.steps.x_end[-1, i]
        prev = r.steps.x_end[-2, i] if self.n_steps > 1 else r.steps.x_start[-1, i]
        err = jnp.where(jnp.isfinite(self.target), jnp.abs(last - self.target), jnp.abs(last - prev))
        ok = (r.status == Status.WALKING) & (err <= self.conv_tol)
        return Outcome(r.status, r.n_completed, err, ok)


def _evaluate(row, engine):
    return engine(row)


def evaluate(engine, rows: SampleRows, **batch_kw) -> Outcome:
    """Run ``engine`` on every row (θ, θ̇[, δφ, δφ̇]) — sharded, chunked — as host numpy.

    Arguments:
        engine: a :class:`ClosedFormEngine` or :class:`IntegratedEngine`.
        rows: (N, 2) starts (θ, θ̇) [rad, rad/s], or (N, 4) with torso perturbations (δφ, δφ̇).
        batch_kw: passed to :func:`~rimless_jax.analysis.batch.batch_apply` (chunk_size, mesh, ...).

    Returns:
        The :class:`Outcome` of every row (host numpy, leading axis N).

    Raises:
        RimlessError: ``rows`` is not (N, 2) or (N, 4).
    """
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] < 2:
        raise RimlessError("evaluate: rows must be (N, 2) (theta, theta_dot) or (N, 4) with torso perturbations")
    if rows.shape[1] == 2:
        rows = np.hstack([rows, np.zeros((len(rows), 2))])
    return batch_apply(_evaluate, rows, (engine,), **batch_kw)


@dataclass(frozen=True)
class EmpiricalROA:
    """Recovered intervals of y = θ̇ − θ̇*(θ) around y = 0, one per section."""

    theta: AngleGrid
    """The sections θ_i [rad] (S of them)."""
    theta_dot_star: np.ndarray
    """θ̇*(θ_i) [rad/s]."""
    y_grid: np.ndarray
    """The G offsets y [rad/s] (0 included)."""
    recovered: np.ndarray
    """(S, G) grid classification."""
    steps: np.ndarray
    """(S, G) steps to failure."""
    status: np.ndarray
    """(S, G) final statuses."""
    interval: np.ndarray
    """(S, 2): [lo, hi], the innermost recovered points of the refined brackets (NaN if y = 0 fails)."""
    outer: np.ndarray
    """(S, 2): the failed points bracketing lo and hi (±inf where the grid edge recovered)."""
    open_ends: np.ndarray
    """(S, 2) bool: no failure found on the grid on that side (the interval is a lower bound)."""
    n_samples: int = 0
    """Runs evaluated (grid and bisection)."""
    seconds: float = 0.0
    """Wall time [s]."""

    @property
    def width(self) -> np.ndarray:
        """(S,): hi − lo of each recovered interval [rad/s]."""
        return self.interval[:, 1] - self.interval[:, 0]


def _rows(thetas, thd, dphi=0.0, dphid=0.0):
    return as_rows(thetas, thd, dphi, dphid)


SHARED_PROGRAM_CHUNKS = 64
"""Largest grid, in chunks of the bisection's size, that :func:`empirical_roa` runs with the
bisection's compiled program instead of compiling one for the grid's own size. An integrated
engine compiles in 5-10 s (2-core CPU) and runs a lane for 15 steps in ~1.5 ms, and vmapped over
16-32 lanes instead of the whole grid it costs up to ~2x per lane: up to ~60 chunks one compile
saved is worth more than the slower chunks (the `roa` stage of `reproduce --quick`: 2026-12-21,
benchmarks/README.md, "One program per empirical ROA")."""


def _chunking(n_grid: int, n_brackets: int, batch_kw: dict) -> tuple[dict, dict]:
    """Batch options of the grid and of the bisection batches: one compiled program for both.

    Every bisection batch has at most ``n_brackets`` rows: padded to one chunk of ``c`` rows
    (MIN_CHUNK · 2ᵏ ≥ n_brackets), one program serves all of them, and the grid too while it
    has at most SHARED_PROGRAM_CHUNKS such chunks. Only on CPU devices (where compiling is slow
    and a small chunk is not latency-bound; a GPU runs the grid in one call). A caller's own
    ``chunk_size`` or ``pad_to_chunk`` wins (returned unchanged for both).
    """
    if "chunk_size" in batch_kw or "pad_to_chunk" in batch_kw or jax.default_backend() != "cpu":
        return batch_kw, batch_kw
    c = MIN_CHUNK
    while c < n_brackets:
        c *= 2
    shared = {**batch_kw, "chunk_size": c, "pad_to_chunk": True}
    return (shared if n_grid <= SHARED_PROGRAM_CHUNKS * c else batch_kw), shared


def empirical_roa(
    engine,
    thetas: AngleGrid,
    nominal: Callable[[AngleGrid], SectionBatch],
    y_grid: SectionBatch,
    *,
    n_bisect: int = 14,
    dphi: float = 0.0,
    dphid: float = 0.0,
    **batch_kw,
) -> EmpiricalROA:
    """Grid classification per section, then batched bisection of both interval ends.

    The interval on each side is the connected recovered run from y = 0; each (section, side)
    bracket is halved in one batch per iteration. Unless ``batch_kw`` sets the chunking, the
    bisection batches and a grid of up to SHARED_PROGRAM_CHUNKS of their chunks run one
    compiled program (padded chunks of the bisection's size): a study compiles each engine once.

    Arguments:
        engine: a :class:`ClosedFormEngine` or :class:`IntegratedEngine`.
        thetas: the sections θ_i [rad].
        nominal: θ ↦ θ̇*(θ) [rad/s] (vectorised JAX/numpy function).
        y_grid: offsets y = θ̇ − θ̇*(θ) [rad/s] (0 is added if absent).
        n_bisect: bisection halvings of every bracket.
        dphi: torso angle perturbation δφ of every start [rad] (full model).
        dphid: torso rate perturbation δφ̇ [rad/s] (full model).
        batch_kw: passed to :func:`~rimless_jax.analysis.batch.batch_apply`.

    Returns:
        The :class:`EmpiricalROA` (grid classification, refined intervals and brackets).

    Raises:
        RimlessError: bad batch arguments (``batch_apply``).
    """
    import time

    t0 = time.perf_counter()
    thetas = np.atleast_1d(np.asarray(thetas, dtype=np.float64))
    y = np.unique(np.append(np.asarray(y_grid, dtype=np.float64), 0.0))
    star = np.asarray(nominal(jnp.asarray(thetas)), dtype=np.float64)
    S, G = len(thetas), len(y)
    grid_kw, bisect_kw = _chunking(S * G, 2 * S, batch_kw)
    out = evaluate(engine, _rows(thetas[:, None], star[:, None] + y[None, :], dphi, dphid), **grid_kw)
    rec = out.recovered.reshape(S, G)
    j0 = int(np.flatnonzero(y == 0.0)[0])
    inner = np.full((S, 2), np.nan)
    outer = np.full((S, 2), np.nan)
    open_ends = np.zeros((S, 2), bool)
    for s in range(S):
        if not rec[s, j0]:
            continue
        for side, step in ((1, 1), (0, -1)):
            j = j0
            while 0 <= j + step < G and rec[s, j + step]:
                j += step
            inner[s, side] = y[j]
            if 0 <= j + step < G:
                outer[s, side] = y[j + step]
            else:
                open_ends[s, side] = True
                outer[s, side] = np.inf if step > 0 else -np.inf
    n = S * G
    live = np.isfinite(outer) & np.isfinite(inner)
    idx = np.argwhere(live)
    for _ in range(n_bisect if len(idx) else 0):
        a, b = inner[live], outer[live]
        mid = 0.5 * (a + b)
        th = thetas[idx[:, 0]]
        res = evaluate(engine, _rows(th, star[idx[:, 0]] + mid, dphi, dphid), **bisect_kw)
        n += len(mid)
        ok = res.recovered
        inner[live] = np.where(ok, mid, a)
        outer[live] = np.where(ok, b, mid)
    return EmpiricalROA(
        thetas, star, y, rec, out.steps.reshape(S, G), out.status.reshape(S, G), inner, outer,
        open_ends, n, time.perf_counter() - t0,
    )


def steps_map(engine, thetas: AngleGrid, theta_dots: SectionBatch, **batch_kw) -> tuple[np.ndarray, np.ndarray]:
    """2-D map over (θ, θ̇) (absolute θ̇): steps to failure and recovery of every start.

    Arguments:
        engine: a :class:`ClosedFormEngine` or :class:`IntegratedEngine`.
        thetas: T wheel angles θ [rad].
        theta_dots: D absolute angular rates θ̇ [rad/s].
        batch_kw: passed to :func:`~rimless_jax.analysis.batch.batch_apply`.

    Returns:
        (steps to failure, recovered), numpy arrays of shape (T, D).
    """
    thetas = np.asarray(thetas, dtype=np.float64)
    theta_dots = np.asarray(theta_dots, dtype=np.float64)
    out = evaluate(engine, _rows(thetas[:, None], theta_dots[None, :]), **batch_kw)
    shape = (len(thetas), len(theta_dots))
    return out.steps.reshape(shape), out.recovered.reshape(shape)


@dataclass(frozen=True)
class Soundness:
    """Every sampled state inside an SOS estimate must recover."""

    sound: bool
    """No violation."""
    violations: list[tuple[float, float]]
    """(θ, y) of sampled states inside the SOS interval that did not recover."""
    conservativeness: np.ndarray
    """Per section: SOS width / empirical width (≤ 1 for a sound, informative estimate)."""


def soundness(emp: EmpiricalROA, sos_intervals, *, warn: bool = True, label: str = "") -> Soundness:
    """Check the SOS intervals (S, 2) against every sample of ``emp`` (grid and bisection).

    Violations are reported loudly: ``sound=False``, the offending states, and a
    ``RuntimeWarning``. Infinite SOS intervals (unbounded SOS estimates) are checked too.

    Arguments:
        emp: the empirical ROA on the same sections.
        sos_intervals: (S, 2) SOS intervals of y [rad/s] (eq. 12 estimates), NaN rows
            skipped.
        warn: issue the ``RuntimeWarning`` on a violation.
        label: names the estimate in the warning.

    Returns:
        The :class:`Soundness` (violations and per-section conservativeness).
    """
    sos = np.asarray(sos_intervals, dtype=np.float64).reshape(-1, 2)
    viol = []
    for s in range(len(emp.theta)):
        lo, hi = sos[s]
        if np.isnan(lo) or np.isnan(hi) or hi <= lo:
            continue
        inside = (emp.y_grid > lo) & (emp.y_grid < hi)
        bad = inside & ~emp.recovered[s]
        viol += [(float(emp.theta[s]), float(v)) for v in emp.y_grid[bad]]
        for v in emp.outer[s]:  # the failed ends of the bisection brackets
            if np.isfinite(v) and lo < v < hi:
                viol.append((float(emp.theta[s]), float(v)))
    with np.errstate(invalid="ignore", divide="ignore"):
        cons = (sos[:, 1] - sos[:, 0]) / emp.width
    if viol and warn:
        warnings.warn(
            f"UNSOUND SOS estimate{(' (' + label + ')') if label else ''}: {len(viol)} sampled states inside "
            f"the SOS estimate did not recover, e.g. (theta, y) = {viol[0]}",
            RuntimeWarning,
            stacklevel=2,
        )
    return Soundness(not viol, viol, cons)
