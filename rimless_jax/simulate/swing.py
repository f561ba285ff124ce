"""One swing phase: diffrax integration in time with event location.

A phase starts right after an impact (or at any initial state) and ends at the first of

* its goal: heel-strike θ = −α crossed downwards (``to_section=False``), or the Poincaré
  section θ = 0 crossed downwards (``to_section=True``);
* stall: θ̇ crossing 0 upwards (the wheel stops and would fall back);
* backward impact: θ = +α crossed upwards (impact phases only).

Each is a continuous event located by Newton root finding on the dense output, so the
event time and the end state are differentiable (implicit function theorem in diffrax).
Every phase is its own ``diffeqsolve``: we never continue integrating after an event inside
one solve, the pattern that has given wrong gradients in diffrax. A policy with a kink (a
switching function, ``simulate.policies``) adds one more event, its zero, where the solve ends
and a new one starts on the policy's other branch (``integrate_swing``).
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from rimless_jax.errors import RimlessError
from rimless_jax.numerics.carries import constant_like
from rimless_jax.numerics.hermite import hermite_dip, hermite_first_root, hermite_min
from rimless_jax.status import Status
from rimless_jax.model.types import State, StatusCode


class SolverConfig(eqx.Module):
    """Integrator settings (static: changing them recompiles).

    ``engine="theta"`` integrates each swing phase in the wheel angle θ with a fixed number of
    explicit Runge–Kutta steps (``simulate.theta``): no event location, forward and reverse
    mode, equal cost per batch member. ``engine="time"`` is the reference: diffrax in time with
    event location (this module; one autodiff mode per config, ``autodiff``), tolerances ``rtol``/``atol``/
    ``event_tol``/``max_steps``. ``engine="auto"`` (default) is "theta" for the reduced model and
    "time" for the full model: a stiff torso loop (PD, kd/I ≈ 400 1/s) needs ~48 explicit
    steps per phase for 1e-8, which is slower than adaptive stepping (benchmarks/README.md).
    A policy with a kink inside a phase (the φ clip of ``control.CTTorso``, whose unclipped law
    crosses the bound mid-swing) declares it by a switching function (``simulate.policies``); the
    θ engine then steps to each zero (up to ``theta_kinks`` per phase) and integrates every step on
    one branch, so the map keeps its accuracy there (benchmarks/check_ct_kink_accuracy.py), and
    gives each zero its implicit-function tangent, so derivatives through a jump of the field
    (PFL tracking that reference: its rate jumps at the clip) are right too. The time engine
    ends a segment at each zero (a diffrax event, up to ``theta_kinks`` per phase) and goes on
    from there on the other branch, so its map is a composition of smooth flows to surfaces and
    its reverse-mode Jacobian is right there too (it was 48–69 % off central differences with
    one adaptive solve across the jump: benchmarks/check_pfl_jacobians.py).
    ``fallback=True`` lets the θ engine hand a phase that starts rolling back (status ROLLBACK),
    stalls, or is flagged ``near_stall`` to the time engine (``lax.cond``: under ``vmap`` both
    run; Newton's forward-mode Jacobians go through both: ``autodiff``). ``t_max`` bounds a phase's duration for
    both (status TIMEOUT; the θ engine does not apply it to a near-stall phase, whose time is
    approximate).
    """

    engine: str = eqx.field(static=True, default="auto")
    """"auto" (default: θ for the reduced model, time for the full), "theta" or "time"."""
    theta_steps: int | None = eqx.field(static=True, default=None)
    """θ engine: Dopri8 steps per swing phase (a half-step, |Δθ| ≤ α); None: 4 for the reduced
    model (map error ~4e-15, step time ~4e-10 relative away from stall: benchmarks/README.md),
    32 for the full model (a stiff torso loop, e.g. PD kd/I ≈ 400 1/s, needs the smaller
    steps for the explicit tableau's stability)."""
    theta_kinks: int | None = eqx.field(static=True, default=None)
    """Zeros of a policy's switching function located per phase. θ engine: each costs three more
    RK steps for every lane of a batch; a lane with more steps over the rest on the policy itself,
    which loses the tableau's order there. Time engine: each is an event that ends a segment (at
    most 2 · theta_kinks + 1 solves per phase, the extra ones of zero length on lanes that do not
    need them); 0: one solve across them, whose map is as accurate but whose Jacobian misses the
    jump of a discontinuous field (it compiles 1.35–2.6× faster: a value-only reference). None: 2 (the CT clip, entered and left in one phase:
    on terrain; PFL tracking the clipped CT reference, whose rate jumps there). Unused for a policy
    without one (benchmarks/check_ct_kink_accuracy.py)."""
    fallback: bool = eqx.field(static=True, default=False)
    """θ engine: integrate ROLLBACK, STALL and near-stall phases with the time engine."""
    stage_loop: bool | None = eqx.field(static=True, default=None)
    """θ engine: evaluate the Dopri8 stages of a step in a ``lax.scan`` (True: the vector
    field appears once in the program) or unrolled (False: the fastest run of a smooth policy).
    Measured by ``benchmarks/bench_stage_loop.py`` (2-core AMD EPYC, 2026-12-21): the loop compiles
    the full map 1.5×, its ``jacfwd`` 2.3× and its ``jacrev`` 1.9× faster, and runs the batched full
    map 1.15× and the constant-φ reduced one 3× slower. None: unrolled for the reduced model (the throughput
    benchmark) except inside ``solve_limit_cycle`` (``poincare.cycles.newton_config``: a loop; the
    continuation corrector still unrolls), a loop for the full
    model (whose θ engine is chosen for Newton, continuation and forward mode, where the compile
    dominates) and for a policy with a switching function (the CT
    clip: with its kinks located the unrolled step's gradient program compiles 2.6× slower, 28 s
    against 11 s for a batched CT map, and the batched map runs no faster, 99 against 91 µs per
    sample: benchmarks/bench_stage_loop.py, 2026-12-21)."""
    rtol: float = eqx.field(static=True, default=1e-12)
    atol: float = eqx.field(static=True, default=1e-12)
    event_tol: float = eqx.field(static=True, default=1e-13)
    max_steps: int = eqx.field(static=True, default=4096)
    """Time engine: steps per ``diffeqsolve`` (status MAX_STEPS); a phase of a policy with kinks
    has one solve per branch (and per retry), each with this budget."""
    t_max: float = eqx.field(static=True, default=20.0)
    """Longest allowed phase [s]; a phase that reaches it has status TIMEOUT."""
    autodiff: str = eqx.field(static=True, default="reverse")
    """Time engine: the one autodiff mode its solves support (diffrax's ``adjoint``): "reverse"
    (default; ``jax.grad``, ``jax.vjp``, ``jax.jacrev``: ``diffrax.RecursiveCheckpointAdjoint``) or
    "forward" (``jax.jvp``, ``jax.jacfwd``: ``diffrax.ForwardMode``). The values are the same; the
    two derivatives of the discretised solve agree to its tolerance, not to round-off (1e-11 of
    the largest entry of the full map's Jacobian under a PD hold, 2e-9 under PFL through the CT
    clip's kinks). The θ engine supports both modes whatever this says (except its ``fallback``, a
    time-engine solve). Newton, the IFT backward pass of a cycle, the DT design's linearisation and
    continuation take their Jacobians in forward mode (:meth:`forward_mode`): the full map's 3×3
    Jacobian under a PD hold traces in 4.2 s instead of 9.8 s, compiles in 5.0 s instead of 9.9 s
    and runs 2.9× faster, and a cold full-model ``find_limit_cycle`` takes 9.6 s instead of 18.1 s
    (``benchmarks/bench_time_autodiff.py``; benchmarks/README.md, "Forward mode on the time engine")."""

    def forward_mode(self) -> "SolverConfig":
        """This config with ``autodiff="forward"`` (``jax.jvp``/``jax.jacfwd`` through either engine)."""
        return self if self.autodiff == "forward" else dataclasses.replace(self, autodiff="forward")

    def reverse_mode(self) -> "SolverConfig":
        """This config with ``autodiff="reverse"`` (``jax.grad``/``jax.vjp`` through either engine)."""
        return self if self.autodiff == "reverse" else dataclasses.replace(self, autodiff="reverse")

    def engine_for(self, system) -> str:
        """The engine used for ``system``: "theta" or "time" (``engine="auto"`` resolved)."""
        if self.engine != "auto":
            return self.engine
        return "theta" if system.theta_dot_index == 1 else "time"

    def steps_for(self, system) -> int:
        """θ-engine steps per phase for ``system`` (``theta_steps`` or the model's default)."""
        if self.theta_steps is not None:
            return self.theta_steps
        return 4 if system.theta_dot_index == 1 else 32

    def kinks_for(self, system) -> int:
        """Kinks either engine locates per phase for ``system`` (``theta_kinks`` resolved)."""
        return 2 if self.theta_kinks is None else self.theta_kinks

    def stage_loop_for(self, system, kinks: bool = False) -> bool:
        """Whether the θ engine loops over the RK stages for ``system`` (``stage_loop`` resolved;
        ``kinks``: its policy has a switching function)."""
        if self.stage_loop is not None:
            return self.stage_loop
        return system.theta_dot_index != 1 or kinks

    def __check_init__(self):
        if self.engine not in ("auto", "theta", "time"):
            raise RimlessError(f"SolverConfig.engine must be 'auto', 'theta' or 'time', got {self.engine!r}")
        if self.autodiff not in ("reverse", "forward"):
            raise RimlessError(f"SolverConfig.autodiff must be 'reverse' or 'forward', got {self.autodiff!r}")
        steps = self.theta_steps
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
            raise RimlessError(f"SolverConfig.theta_steps must be None or an integer >= 1, got {self.theta_steps!r}")
        kinks = self.theta_kinks
        if kinks is not None and (isinstance(kinks, bool) or not isinstance(kinks, int) or kinks < 0):
            raise RimlessError(f"SolverConfig.theta_kinks must be None or an integer >= 0, got {self.theta_kinks!r}")
        if self.stage_loop is not None and not isinstance(self.stage_loop, bool):
            raise RimlessError(f"SolverConfig.stage_loop must be None, True or False, got {self.stage_loop!r}")


class PhaseResult(eqx.Module):
    """One swing phase's end: state, duration, status (either engine)."""

    x_end: State
    """State at the terminating event (or at t_max / the last step on failure; a kinked policy's
    non-finite segment: the start of that segment)."""
    duration: jax.Array
    """Time from the start of the phase to its end [s]."""
    status: StatusCode
    """int32 :class:`Status`."""
    near_stall: jax.Array = False
    """θ engine: E = θ̇² fell below ``NEAR_STALL`` × its largest value in the phase, where the
    phase's duration (and the full model's φ, φ̇) carry more than the usual error; always False
    for the time engine."""


class _GivenFirstStepController(diffrax.PIDController):
    """diffrax's PID controller whose first step is ``first_step``, given as data.

    The first step comes from diffrax's own heuristic evaluated outside the differentiated path:
    its derivative is 0 in exact arithmetic but NaN for fast starts (|θ̇0| ≳ 1e4 rad/s), which
    would poison a batch's gradient. It enters through the controller rather than as
    ``diffeqsolve(dt0=...)``: a traced ``dt0`` argument makes diffrax insert a runtime sign check
    (an ``eqx.error_if`` host callback), and an executable with a host callback is never written
    to the persistent compilation cache.
    """

    first_step: jax.Array = eqx.field(kw_only=True)
    """The first step [s] (> 0; diffrax's heuristic for this start, computed by the caller)."""
    side: jax.Array | None = eqx.field(kw_only=True, default=None)
    """A segment on one branch of a kinked policy: the side (±1; 0: none) whose switching function
    must not dip across zero inside an accepted step (:meth:`adapt_step_size`); None: no check."""

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        return super().init(terms, t0, t1, y0, jax.lax.stop_gradient(self.first_step), args, func, error_order)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        """diffrax's PID decision, and a step rejected where the kink event could miss a zero of the
        branch's switching function s, judged on side · s's cubic Hermite interpolant (end values
        and rates along the branch's flow; ``numerics.hermite``):

        (a) from the side into an interior minimum below zero: the reference entered the clip and
            left it within the step (no sign change at the ends), or the event's Newton root find,
            which starts at the step's end, lands past the turn and misses the zero inside the step;
            the retry ends between the interpolant's first zero and its minimum, where side · s
            falls monotonically across zero, so the event finds the zero there;
        (b) a segment's first step (it starts on the kink the last one located, side · s ≈ 0 of
            either sign by round-off) that rises and falls back across: the retry ends at the
            interpolant's maximum, so the next step starts on the side and shows the sign change.

        The reference engine's values at such a start were 2.7e-3 off before
        (tests/test_clip_excursion.py); derivatives are untouched (step choices carry none)."""
        out = super().adapt_step_size(t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state)
        if self.side is None:
            return out
        keep, next_t0, next_t1, jump, state, result = out
        sg = jax.lax.stop_gradient
        system, ctx = args
        h = sg(t1 - t0)

        def along(y):
            y = sg(y)
            return jax.jvp(lambda q: system.switching(q, ctx), (y,), (sg(system.vector_field(y, ctx)),))

        (s0, ds0), (s1, ds1) = along(y0), along(y1_candidate)
        v = [self.side * a for a in (s0, s1, h * ds0, h * ds1)]
        finite = jnp.all(jnp.isfinite(jnp.stack(v)))
        # (a) from the branch's side into an interior minimum below zero: the first zero lies before
        # it, but the event's root find from the step's end may not find it (or no sign change shows)
        dip, at = hermite_dip(*v)
        first = hermite_first_root(*v, at)
        # (b) the segment's first step, from the kink it starts on (side · s ≈ 0, either sign by
        # round-off), ending across again: the sign change need not show; end at the interpolant's
        # maximum instead, so the next step starts on the side
        back = (t0 == 0) & (v[1] < 0) & (v[2] > 0)
        top, at_top = hermite_min(*(-a for a in v))
        back = back & (top < 0)
        dip = finite & (dip | back)
        end = t0 + h * jnp.where(back, at_top, 0.5 * (first + at))
        next_t0 = jnp.where(dip, t0, next_t0)
        next_t1 = jnp.where(dip, jnp.minimum(jnp.where(keep, end, next_t1), end), next_t1)
        state = jax.tree_util.tree_map(lambda new, old: jnp.where(dip, old, new), state, controller_state)
        return keep & ~dip, next_t0, next_t1, jump, state, result


def _theta(x):
    return x[0]


def _solve_segment(system, x0: State, ctx, to_section, config: SolverConfig, side, t1, retry=False):
    """One ``diffeqsolve`` of ``system`` from ``x0`` (time 0) to its first event or ``t1``.

    Events: the goal (heel-strike or section), stall, backward impact and, where ``side`` ≠ 0,
    the policy's switching function leaving the side ``side`` (side · s crossing zero downwards:
    a kink of the input). diffrax locates the first *listed* of the events flagged in one step,
    not the earliest; the kink is listed last, and ``retry`` (a traced bool: the second solve of
    a segment whose end was located past a kink, ``integrate_swing``) switches the other three off.

    Returns:
        (x_end, t_end, (goal, stall, backward, kink) event flags, diffrax result); a non-finite
        end is the caller's to flag.
    """
    alpha = system.params.alpha
    i_dot = system.theta_dot_index

    def vf(t, x, args):
        sys, c = args
        return sys.vector_field(x, c)

    # diffrax calls event functions with keywords (t=, y=, args=, ...). ``to_section`` may be
    # traced (``hybrid_step`` scans one phase body over both phases, which halves the compile):
    # the goal's offset is selected, and the backward-impact condition of a section phase is a
    # constant that never changes sign.
    goal = lambda t, y, args, **kw: _goal(y, to_section, alpha)
    stall = lambda t, y, args, **kw: y[i_dot]
    backward = lambda t, y, args, **kw: jnp.where(to_section, -1.0, _theta(y) - alpha)
    cond_fn, direction = (goal, stall, backward), (False, True, True)
    if side is not None:
        # a retry's goal, stall and backward events are constants that never change sign; side 0
        # (no kink budget left, or a start exactly on the kink) makes the kink's one too
        off = lambda fn, value: lambda t, y, args, **kw: jnp.where(retry, value, fn(t, y, args))
        kink = lambda t, y, args, **kw: jnp.where(side == 0, 1.0, side * args[0].switching(y, args[1]))
        cond_fn, direction = (off(goal, 1.0), off(stall, -1.0), off(backward, -1.0), kink), direction + (False,)
    event = diffrax.Event(
        cond_fn=cond_fn,
        root_finder=optx.Newton(rtol=config.event_tol, atol=config.event_tol),
        direction=direction,
    )
    term, solver = diffrax.ODETerm(vf), diffrax.Dopri8()
    heuristic = diffrax.PIDController(rtol=config.rtol, atol=config.atol)
    sg = lambda tree: jax.tree_util.tree_map(lambda a: jax.lax.stop_gradient(a) if eqx.is_array(a) else a, tree)
    first_step, _ = heuristic.init(term, 0.0, config.t_max, sg(x0), None, sg((system, ctx)), solver.func,
                                   solver.error_order(term))
    controller = _GivenFirstStepController(rtol=config.rtol, atol=config.atol, first_step=first_step,
                                           side=None if side is None else jnp.asarray(side, x0.dtype))
    sol = diffrax.diffeqsolve(
        term,
        solver,
        t0=0.0,
        t1=t1,
        dt0=None,
        y0=x0,
        args=(system, ctx),
        event=event,
        stepsize_controller=controller,
        saveat=diffrax.SaveAt(t1=True),
        max_steps=config.max_steps,
        throw=False,
        adjoint=diffrax.ForwardMode() if config.autodiff == "forward" else diffrax.RecursiveCheckpointAdjoint(),
    )
    return sol.ys[-1], sol.ts[-1], sol.event_mask, sol.result


def _goal(x, to_section, alpha):
    """The goal's event function: θ (section) or θ + α (heel-strike); > 0 before it."""
    return _theta(x) + jnp.where(to_section, 0.0, alpha)


def _status_of(mask, result):
    """The phase status of a segment that ended by ``mask``'s event (goal, stall, backward) or not."""
    return jnp.where(
        mask[0],
        Status.WALKING,
        jnp.where(
            mask[1],
            Status.STALL,
            jnp.where(
                mask[2],
                Status.BACKWARD,
                jnp.where(result == diffrax.RESULTS.max_steps_reached, Status.MAX_STEPS, Status.TIMEOUT),
            ),
        ),
    )


def _entered(system, x, ctx, side):
    """The side a flow at a zero of the switching function enters, leaving the side ``side``
    (0: none): sign of ds/dt along the other branch's field, where the flow crosses; ``side``
    itself where that field points back (a graze, a sliding mode: the next kink event then
    comes at once and spends the budget). No tangents."""
    sg = jax.lax.stop_gradient
    other = eqx.tree_at(lambda q: q.policy, system, system.policy.sided(-side))
    x = sg(x)
    _, ds = jax.jvp(lambda y: system.switching(y, ctx), (x,), (sg(other.vector_field(x, ctx)),))
    return jnp.where((side == 0) | (ds * side < 0), jnp.sign(ds), side)


def integrate_swing(system, x0: State, ctx, to_section: bool, config: SolverConfig) -> PhaseResult:
    """Integrate one swing phase of ``system`` from ``x0`` until its first event.

    A policy with a switching function (``simulate.policies``: the clip of ``control.CTTorso``)
    is integrated in segments, each on one smooth branch of the policy (``policy.sided``) and
    ended by an event where the switching function leaves that branch's side; the next starts
    there on the branch the flow enters (sign of ds/dt on it: a graze or a sliding mode keeps
    its side). The step-size controller rejects a step across which the kink event could miss a
    zero (an excursion into the clip and back within one step: ``_GivenFirstStepController``). After ``config.kinks_for(system)`` kinks the rest of the phase runs the policy
    itself without a kink event. A segment whose terminal event was located past a kink
    (diffrax locates the first listed event of a step, not the earliest) is solved again with
    only the kink event: at most 2K + 1 solves, each with its own ``max_steps``. The phase map is then the composition of smooth flows to
    surfaces, so its derivative (diffrax's event-time tangent at each end) carries the jump of
    the field at the kink, which one adaptive solve across a discontinuity of the field does
    not (PFL tracking the clipped CT reference: 48–69 % off before,
    benchmarks/check_pfl_jacobians.py).

    Args:
        system: a ``ReducedSystem`` or ``FullSystem`` (pytree; differentiable).
        x0: initial state.
        ctx: the policy's per-step context (from ``policy.at_section``).
        to_section: stop at θ = 0 (True) or at heel-strike θ = −α (False); a bool or a traced
            boolean scalar.
        config: solver settings.

    Returns:
        ``PhaseResult``: the state at the terminating event, the phase's duration (summed over
        its segments) and its status (WALKING, STALL, BACKWARD, MAX_STEPS, TIMEOUT, NONFINITE).
    """
    alpha = system.params.alpha
    i_dot = system.theta_dot_index
    # Non-finite or absurd (|x| ≥ 1e100) starts are NONFINITE data: integrate a harmless state
    # instead (double-where), so no NaN reaches diffrax's event root find or its linear solves,
    # and such a member contributes an exact zero to a batch's gradient.
    finite_in = jnp.all(jnp.isfinite(x0) & (jnp.abs(x0) < 1e100))
    benign = jnp.zeros_like(x0).at[0].set(0.5 * alpha).at[i_dot].set(-1.0)
    x0 = jnp.where(finite_in, x0, benign)
    # Non-finite dynamics (a NaN gain or reference, an inf parameter) would make the step-size
    # controller reject every step until max_steps: they are NONFINITE too.
    finite_in = finite_in & jnp.all(jnp.isfinite(jax.lax.stop_gradient(system.vector_field(x0, ctx))))
    s0 = system.switching(x0, ctx)
    if s0 is None or config.kinks_for(system) == 0:  # smooth, or kinks not to be located
        x_end, t_end, mask, result = _solve_segment(system, x0, ctx, to_section, config, None, config.t_max)
        status = _status_of(mask, result)
        finite_out = jnp.all(jnp.isfinite(x_end)) & jnp.isfinite(t_end)
    else:
        kinks = config.kinks_for(system)
        n_seg = 2 * kinks + 1  # each kink: perhaps one retry, then its segment; then the last
        t_max = jnp.asarray(config.t_max, x0.dtype)

        def segment(c, j):
            # the policy itself, without a kink event, once the budget is spent (and always last)
            side = jnp.where((j == n_seg - 1) | (c["kinks"] >= kinks), 0.0, c["side"])
            branch = eqx.tree_at(lambda q: q.policy, system, system.policy.sided(side))
            # a finished phase takes a zero-length solve (its state and status carried); a retry
            # looks for the kink before the end it rejected
            t1 = jnp.where(c["done"], 0.0, jnp.where(c["retry"], c["dt_prev"], jnp.maximum(t_max - c["t"], 0.0)))
            x1, dt, mask, result = _solve_segment(branch, c["x"], ctx, to_section, config, side, t1, c["retry"])
            ok = jnp.all(jnp.isfinite(x1)) & jnp.isfinite(dt)
            live = ~c["done"]
            kink = live & ok & mask[3]
            # an end located past a kink (both in diffrax's last step, the goal listed first):
            # solve the segment again with only the kink event
            event = mask[0] | mask[1] | mask[2]
            missed = live & ok & event & (side != 0) & ~c["retry"] & (side * branch.switching(x1, ctx) < 0)
            # a retry that finds no kink (the kink within the root tolerance of the end): that end stands
            keep = live & c["retry"] & ~kink
            # a retry's kink located on (or past) the goal it rejected ends the phase there
            at_goal = (kink & c["retry"] & (c["status_prev"] == Status.WALKING)
                       & (_goal(x1, to_section, system.params.alpha) <= 0))
            ends = live & ~kink & ~missed | at_goal
            take = live & ~missed & ~keep & ok
            status = jnp.where(keep, c["status_prev"], jnp.where(at_goal, Status.WALKING, _status_of(mask, result)))
            return dict(
                x=jnp.where(keep, c["x_prev"], jnp.where(take, x1, c["x"])),
                t=c["t"] + jnp.where(keep, c["dt_prev"], jnp.where(take, dt, 0.0)),
                side=jnp.where(kink, _entered(system, x1, ctx, side), c["side"]),
                kinks=c["kinks"] + kink.astype(jnp.int32),
                retry=missed,
                x_prev=jnp.where(missed, x1, c["x_prev"]),
                dt_prev=jnp.where(missed, dt, c["dt_prev"]),
                status_prev=jnp.where(missed, _status_of(mask, result), c["status_prev"]).astype(jnp.int32),
                done=c["done"] | ends,
                status=jnp.where(ends, status, c["status"]).astype(jnp.int32),
                finite=c["finite"] & (c["done"] | ok | keep),
            ), None

        # constants batched wherever x0 is: one batching pass over the segment body (numerics.carries)
        zero, no = constant_like(x0, 0.0, (), x0.dtype, tangent=True), constant_like(x0, False, (), bool)
        timeout = constant_like(x0, Status.TIMEOUT, (), jnp.int32)
        # a start on the surface takes the side its flow enters
        side0 = jnp.where(s0 != 0, jnp.sign(jax.lax.stop_gradient(s0)), _entered(system, x0, ctx, 0.0))
        init = dict(x=x0, t=zero, side=side0, kinks=constant_like(x0, 0, (), jnp.int32),
                    retry=no, x_prev=x0, dt_prev=zero, status_prev=timeout, done=no, status=timeout,
                    finite=constant_like(x0, True, (), bool))
        c, _ = jax.lax.scan(segment, init, jnp.arange(n_seg))
        x_end, t_end, status, finite_out = c["x"], c["t"], c["status"], c["finite"]
    status = jnp.where(finite_in & finite_out, status, Status.NONFINITE).astype(jnp.int32)
    # A failed solve must not hand NaN/inf to the next phase (or to a batch's gradient).
    x_end = jnp.where(jnp.isfinite(x_end), x_end, 0.0)
    duration = jnp.where(jnp.isfinite(t_end), t_end, 0.0)
    return PhaseResult(x_end=x_end, duration=duration, status=status, near_stall=jnp.asarray(False))
