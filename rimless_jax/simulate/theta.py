"""One swing phase integrated in the wheel angle θ (Hénon's trick): no event location at all.

While the wheel rolls forward (θ̇ < 0) θ is monotone and replaces time as the independent
variable of the flow of eq. (1) or (2), a swing phase of the hybrid system (5). The state is
z = (t, x without θ, with θ̇ replaced by E = θ̇²), with

    dt/dθ = 1/θ̇,   dxⱼ/dθ = fⱼ(x)/θ̇ (j ≠ θ, θ̇),   dE/dθ = 2 θ̈,   θ̇ = −√E,

integrated between fixed end points by a fixed number of Dopri8 steps in ``lax.scan`` (jit,
vmap, forward and reverse mode). A stall is decided on the minimum of E (Hermite location plus
one Newton step). A policy with kinks inside the phase (a switching function: the CT clip) has
each zero located and every step integrated on one branch of it. A phase that starts rolling back
gets status ROLLBACK and one that passes
close to stall is flagged ``near_stall`` (``SolverConfig(fallback=True)`` hands both to the time
engine).

Derivation: docs/derivations.md#theta-engine
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.model.types import Scalar, State
from rimless_jax.numerics.hermite import hermite_dip, hermite_first_root, hermite_last_root, hermite_min, hermite_root
from rimless_jax.numerics.carries import constant_like
from rimless_jax.status import Status
from rimless_jax.simulate.swing import PhaseResult

_TABLEAU = diffrax.Dopri8.tableau
_C = tuple(float(c) for c in np.asarray(_TABLEAU.c))
_A = tuple(tuple(float(a) for a in np.asarray(row)) for row in _TABLEAU.a_lower)
_B = tuple(float(b) for b in np.asarray(_TABLEAU.b_sol))

NEAR_STALL = 0.15
"""A phase with min E < NEAR_STALL · max E is flagged ``near_stall`` (its time is less accurate:
tests/test_theta_engine.py measures the period error against the closed form on both sides)."""

_E_FLOOR = 1e-300
"""Smallest E used inside √E (the stall itself is decided on the unclipped E)."""


def to_theta_state(system, x: jax.Array) -> jax.Array:
    """z(x) = (t = 0, x without θ, with θ̇ replaced by E = θ̇²)."""
    i = system.theta_dot_index
    rest = x[1:].at[i - 1].set(x[i] ** 2)
    return jnp.concatenate([jnp.zeros((1,), x.dtype), rest])


def from_theta_state(system, theta, z: jax.Array) -> jax.Array:
    """x(θ, z) on a forward-rolling phase (θ̇ = −√E)."""
    i = system.theta_dot_index
    e = z[i]
    big = e > _E_FLOOR
    thd = -jnp.sqrt(jnp.where(big, e, _E_FLOOR))  # double-where: finite gradients at a stall
    return jnp.concatenate([jnp.reshape(theta, (1,)), z[1:].at[i - 1].set(thd)])


def theta_field(system, theta, z: jax.Array, ctx, trig=None) -> jax.Array:
    """dz/dθ: the time-domain flow divided by θ̇, with dE/dθ = 2 θ̈ (module docstring).

    ``trig``: (sin θ, cos θ), computed once for every lane of a batch that shares the θ grid
    (``_grid_phase``), for a system whose field takes them (``takes_theta_trig``); else None.
    """
    i = system.theta_dot_index
    x = from_theta_state(system, theta, z)
    f = system.vector_field(x, ctx) if trig is None else system.vector_field(x, ctx, trig)
    inv = 1.0 / x[i]
    return jnp.concatenate([jnp.reshape(inv, (1,)), (f[1:] * inv).at[i - 1].set(2.0 * f[i])])


_N_USED = max(i for i, b in enumerate(_B) if b != 0.0) + 1
"""Stages the step's sum uses: Dopri8's 14th (FSAL) stage has b = 0, so the loop stops before it
(the unrolled step's unused stage is dead code XLA drops; a scan would evaluate it)."""
_A_FULL = np.zeros((_N_USED, _N_USED))
for _r, _row in enumerate(_A[: _N_USED - 1]):
    _A_FULL[_r + 1, : len(_row)] = _row[:_N_USED]
_C_FULL = np.asarray((0.0,) + _C[: _N_USED - 1])
_B_USED = np.asarray(_B[:_N_USED])


def _rk_step(system, theta, z, k1, h, ctx, loop: bool = False, trig=None):
    """One explicit RK step of the tableau from (θ, z) with dz/dθ = k1 there.

    ``loop``: the stages k₂…k₁₃ in a ``lax.scan`` over the rows of the tableau (kᵢ = f(θ + cᵢh,
    z + h Σⱼ aᵢⱼ kⱼ) with the stage matrix carried), so the field is traced once; else unrolled.
    Both evaluate the 12 new stages the solution uses (not the FSAL stage k₁₄, whose b is 0).
    ``trig``: None, or (sin, cos) of the stage angles θ + cⱼh, one entry per c of the tableau.
    """
    stage_trig = (lambda j: None) if trig is None else (lambda j: (trig[0][j], trig[1][j]))
    if loop:
        stages = jnp.zeros((_A_FULL.shape[0],) + z.shape, z.dtype).at[0].set(k1)

        def stage(ks, i):
            zi = z + h * (jnp.asarray(_A_FULL)[i] @ ks)
            f = theta_field(system, theta + jnp.asarray(_C_FULL)[i] * h, zi, ctx, stage_trig(i - 1))
            return ks.at[i].set(f), None

        stages, _ = jax.lax.scan(stage, stages, jnp.arange(1, _A_FULL.shape[0]))
        return z + h * (jnp.asarray(_B_USED) @ stages)
    ks = [k1]
    for j, (c, row) in enumerate(zip(_C, _A)):
        zi = z + h * sum(a * k for a, k in zip(row, ks) if a != 0.0)
        ks.append(theta_field(system, theta + c * h, zi, ctx, stage_trig(j)))
    return z + h * sum(b * k for b, k in zip(_B, ks) if b != 0.0)


def _grid_phase(system, ctx, th0, h, n, z0, x0, loop, shared):
    """The phase of a policy without kinks: ``n`` RK steps on the grid θ₀ + kh, then one step
    from the node before the smallest interior minimum of E's Hermite interpolant to it.

    The grid's stage angles do not depend on the state: where the lanes of a batch share θ₀ and
    h (``shared``: a Poincaré map from the section, ``rollout.section_step``) and the system's
    field takes their sin/cos (``takes_theta_trig``: the reduced model, where they are most of the
    arithmetic), they are computed here, outside the loop, once for the batch. Otherwise each field
    evaluation computes its own (per lane a table would cost more: XLA merges a step's stage
    angles that coincide).

    Returns:
        The loop's carry: ``z`` (the end state), ``e_lo``/``e_hi`` (E's extremes at the nodes),
        ``best_e`` (the smallest interpolated E) and the refinement step's end ``th_m``, ``z_m``,
        ``dz_m`` (integrate_swing_theta's Newton step on E there decides a stall).
    """
    i = system.theta_dot_index
    sg = jax.lax.stop_gradient
    ks = jnp.arange(n)
    with_trig = shared and getattr(system, "takes_theta_trig", False)
    trig_of = (lambda a: (jnp.sin(a), jnp.cos(a))) if with_trig else (lambda a: None)
    stage_trig = trig_of(th0 + (ks[:, None] + jnp.asarray(_C)[None, :]) * h)  # (n, 13) each
    node_trig = trig_of(th0 + (ks + 1) * h)
    k0 = theta_field(system, th0, z0, ctx, trig_of(th0))

    def body(c, xs):
        k, st, nt = xs
        th_in = th0 + k * h
        z1 = _rk_step(system, th_in, c["z"], c["dz"], h, ctx, loop, st)
        dz1 = theta_field(system, th_in + h, z1, ctx, nt)
        # Everything below only decides the status: no tangents (a much smaller reverse pass).
        e_h, s_h = hermite_min(*(sg(v) for v in (c["z"][i], z1[i], h * c["dz"][i], h * dz1[i])))
        better = e_h < c["best_e"]
        pick = lambda new, old: jnp.where(better, sg(new), old)
        out = dict(
            z=z1, dz=dz1, best_e=pick(e_h, c["best_e"]), best_th=pick(th_in, c["best_th"]),
            best_s=pick(s_h, c["best_s"]), best_z=pick(c["z"], c["best_z"]), best_dz=pick(c["dz"], c["best_dz"]),
            # fmin/fmax skip NaN: a phase that blows up (1/θ̇ at a stall) keeps its finite history
            e_lo=jnp.fmin(c["e_lo"], sg(z1[i])), e_hi=jnp.fmax(c["e_hi"], sg(z1[i])),
        )
        return out, None

    # constants batched wherever x0 is: one batching pass over the body, not two (numerics.carries)
    like = lambda v: constant_like(x0, v, jnp.shape(v), x0.dtype)
    init = {"z": z0, "dz": k0, "best_e": like(jnp.inf), "best_th": like(sg(th0)), "best_s": like(0.5),
            "best_z": sg(z0), "best_dz": sg(k0), "e_lo": sg(z0[i]), "e_hi": sg(z0[i])}
    xs = (ks, stage_trig, node_trig) if with_trig else (ks, None, None)
    c, _ = jax.lax.scan(body, init, xs)
    # the refinement step: its angles differ per lane, so its sin/cos are its own
    h_m = c["best_s"] * sg(h)
    c["th_m"] = sg(c["best_th"] + h_m)
    # (a model without grid trigonometry, the full one, loops over its stages: one more field in
    # the graph, not thirteen, for a step that is one of n + 1: compile time)
    c["z_m"] = sg(_rk_step(system, c["best_th"], c["best_z"], c["best_dz"], h_m, ctx, loop or not with_trig))
    c["dz_m"] = sg(theta_field(system, c["th_m"], c["z_m"], ctx))
    return c


def _kink_tangent(system, ctx, th, z, f_in, at_kink):
    """The located kink (θ, z) with the tangent of the true kink θ_c(p): values unchanged.

    The split point is found without tangents; by the implicit function theorem the kink
    moves by dθ_c = −ṡ/s' (ṡ: the tangent of s(θ, z), s' = ds/dθ along the incoming branch
    f_in) and the state with it by f_in dθ_c. The next step then starts there on the other
    branch, and the map's derivative gains the saltation term DΦ₊ (f₋ − f₊) dθ_c: O(1) under
    PFL, whose field jumps at the clip, and the first-order effect of the location error for a
    C⁰ kink. ``at_kink`` False: (θ, z) as given.
    """
    sg = jax.lax.stop_gradient
    s_of = lambda th_, z_: system.switching(from_theta_state(system, th_, z_), ctx)
    s_val = s_of(th, z)
    _, slope = jax.jvp(s_of, (sg(th), sg(z)), (jnp.ones_like(th), sg(f_in)))
    dth = -(s_val - sg(s_val)) / jnp.where(slope != 0, slope, 1.0)  # 0 in value, −ṡ/s' in tangent
    dth = jnp.where(at_kink, dth, 0.0)
    return th + dth, z + f_in * dth


def integrate_swing_theta(system, x0: State, ctx, goal: Scalar, config, theta0: Scalar | None = None) -> PhaseResult:
    """Integrate one swing phase of ``system`` from ``x0`` to the wheel angle ``goal``, in θ.

    ``n`` equal Dopri8 steps from θ₀ to the goal. If the policy has a switching function
    (``policies``: a kink of the input inside the phase, the CT clip), a step across a sign change
    is replaced by a step to its zero θ_c (cubic Hermite root, safeguarded: ``numerics.hermite``,
    then one Newton step on the integrated flow, so |θ_c − θ_true| ~ δ² for a first estimate off
    by δ) and a step on to the node, up to ``config.kinks_for(system)`` times: every step then has
    a smooth field and the tableau its order. Where the switching function's Hermite interpolant
    falls below zero at an interior minimum (the clip entered and left within one step, which keeps
    the end signs, or three zeros in a step) the step counts as a crossing at the interpolant's first
    zero, the correction kept before the minimum; after a located kink the next zero is bracketed
    past the interpolant's extremum, the correction kept there (tests/test_clip_excursion.py: a start
    whose reference enters and leaves the clip within 0.018 rad was off by up to 6e-4 rad at
    heel-strike with 8, 10, 12 or 16 steps before, within 1e-8 of scipy now). A graze within the
    interpolant's O(h⁴) error of zero can count as a dip: two kinks close together, the budget
    spent (a later crossing in the phase then runs on the policy itself). The zero is found without tangents and then given the implicit-function tangent of the
    true kink (``_kink_tangent``: the saltation term, O(1) where PFL's field jumps at the clip).
    Each located kink costs three more RK steps for every lane of a batch.

    Arguments:
        system: a ``ReducedSystem`` or ``FullSystem`` (pytree; differentiable).
        x0: initial state (θ₀ first; θ̇₀ < 0 and θ₀ ≥ goal for the θ-domain).
        ctx: the policy's per-step context (from ``policy.at_section``).
        goal: end angle: the section 0 or heel-strike −α (may be traced).
        config: ``SolverConfig``; ``theta_steps`` RK steps per phase, ``t_max`` bounds the time.
        theta0: None, or x0's wheel angle θ₀ as a value every lane of a batch shares (the section
            θ = 0, the post-impact +α (+ the change of slope onto a next system):
            ``rollout.section_step``; the caller's promise, x0[0] is not read). The θ grid
            and, for the reduced model, its stage angles' sin/cos are then computed once per batch,
            not per lane (the batched reduced map's trigonometry was most of its arithmetic).

    Returns:
        ``PhaseResult`` with the state at the goal, the phase's duration, a status (WALKING,
        STALL, TIMEOUT, NONFINITE or ROLLBACK: outside the θ-domain: docs/derivations.md#theta-engine)
        and the ``near_stall`` flag. Every field is finite whatever the input; a failed phase
        reports the state it was integrated from (its start, or a benign substitute when the
        start is outside the domain) and duration 0 — with ``fallback=True`` the time engine
        reports where a stall happened. A near-stall phase whose approximate time exceeds
        ``t_max`` keeps its (E-based, exact) WALKING status rather than TIMEOUT.
    """
    n = config.steps_for(system)
    i = system.theta_dot_index
    goal = jnp.asarray(goal, x0.dtype)
    # Non-finite or absurd (|x| ≥ 1e100: E = θ̇² would overflow) starts are NONFINITE data.
    finite_in = jnp.all(jnp.isfinite(x0) & (jnp.abs(x0) < 1e100))
    in_domain = finite_in & (x0[i] < 0) & (x0[0] >= goal)
    # Outside the domain integrate a harmless state instead (double-where: no NaN, no NaN gradient).
    # (with a shared start angle the substitute starts there too, so θ₀ stays one value for the
    # batch, unless it lies below the goal, where no lane is in the domain)
    th_benign = goal + 0.5 if theta0 is None else jnp.where(theta0 > goal, jnp.asarray(theta0, x0.dtype), goal + 0.5)
    benign = jnp.zeros_like(x0).at[0].set(th_benign).at[i].set(-1.0)
    x_start = jnp.where(in_domain, x0, benign)
    sg = jax.lax.stop_gradient
    kinks = system.switching(x_start, ctx) is not None
    th0 = x_start[0] if theta0 is None else th_benign
    if kinks and theta0 is not None:
        # the kink loop's carries start batched wherever x0 is (numerics.carries), a shared θ₀ too
        th0 = th0 + constant_like(x0, 0.0, (), x0.dtype, tangent=True)
    h = (goal - th0) / n  # ≤ 0: θ decreases
    z0 = to_theta_state(system, x_start)
    inf = jnp.asarray(jnp.inf, x0.dtype)
    loop = config.stage_loop_for(system, kinks)
    n_iter = n + 3 * config.kinks_for(system) + 1  # (the kink loop's)
    on_side = lambda side: eqx.tree_at(lambda q: q.policy, system, system.policy.sided(side)) if kinks else system
    field = lambda th, z, side=0.0: theta_field(on_side(side), th, z, ctx)

    def switch(th, z, dz):
        """The switching function and its θ-derivative along the flow (no tangents)."""
        s_of = lambda th_, z_: system.switching(from_theta_state(system, th_, z_), ctx)
        return jax.jvp(s_of, (sg(th), sg(z)), (jnp.ones_like(th), sg(dz)))

    # A policy with kinks (a smooth one runs _grid_phase). Iterations 0..n_iter-2 step from the
    # current node θ (mode 0: to the next grid node; mode 1: to the kink's first estimate, rejected
    # after one Newton step on its switching value; mode 2: to the corrected kink, accepted), every stage on the branch
    # ``side`` of the policy (0: the policy itself, for a lane without the budget to locate a kink).
    # A lane past its last node takes empty steps. The last iteration is one more step, from the
    # node before the smallest interior minimum of E's Hermite interpolant to that minimum θ_m
    # (one RK step body in the graph, not two: compile time).
    def body(c, k):
        last = k == n_iter - 1
        mode, node = c["mode"], c["node"]
        done = node >= n
        grid_target = jnp.where(done, c["th"], th0 + (node + 1) * h)
        target = jnp.where(mode == 1, c["th_c"], jnp.where(mode == 2, c["th_c2"], grid_target))
        # the budget to locate a zero crossed on this grid step and still reach the goal: this
        # rejected step, the steps to the estimate and to the zero, then n − node grid steps
        room = k + 2 + n - node <= n_iter - 2
        side_in = jnp.where(last | ((mode == 0) & ~room), 0.0, c["side"])
        th_in = jnp.where(last, c["best_th"], c["th"])
        z_in = jnp.where(last, c["best_z"], c["z"])
        dz_in = jnp.where(last, c["best_dz"], c["dz"])
        h_in = jnp.where(last, c["best_s"] * c["best_h"], target - c["th"])
        th1 = th_in + h_in
        z1 = _rk_step(on_side(side_in), th_in, z_in, dz_in, h_in, ctx, loop)
        out = dict(c)
        f_in = field(th1, z1, c["side"])  # the end slope on this step's own branch
        s1, ds_in = switch(th1, z1, f_in)
        grid_try = (mode == 0) & ~done & ~last & (side_in != 0)
        # a pair of zeros inside the step (the clip entered and left) keeps the end signs, and of
        # three the bracketed root may be a later one: where side · s's Hermite interpolant falls
        # below 0 at an interior minimum, the first zero lies before it (numerics.hermite)
        dip, dip_at = hermite_dip(*(side_in * v for v in (c["s"], s1, h_in * c["ds"], h_in * ds_in)))
        dip = grid_try & ~c["just"] & dip
        cross = (grid_try & (s1 * side_in < 0)) | dip
        accept = ~last & ~cross & (mode != 1) & ~(done & (mode == 0))
        side_next = jnp.where(accept & (mode == 2), -c["side"],
                              jnp.where(accept & (s1 != 0), jnp.sign(s1), c["side"]))
        th1, z1 = _kink_tangent(system, ctx, th1, z1, f_in, accept & (mode == 2))
        dz1 = field(th1, z1, side_next)  # the next step's first stage, on its branch
        dz_end = jnp.where(side_in == 0, dz1, f_in)
        s1, ds1 = switch(th1, z1, dz1)
        # first estimate: the cubic Hermite root of s; after a kink s ≈ 0 at the start, so the
        # root past the interpolant's extremum (or, without one, a Newton step from the end)
        last_root, has_last, last_at = hermite_last_root(c["s"], s1, h_in * c["ds"], h_in * ds1)
        has_last = c["just"] & has_last
        from_end = jnp.clip(1.0 - s1 / jnp.where(ds1 != 0, h_in * ds1, 1.0), 0.0, 1.0)
        sigma = jnp.where(c["just"], jnp.where(has_last, last_root, from_end),
                          hermite_root(c["s"], s1, h_in * c["ds"], h_in * ds1))
        # a dip's first zero, and its Newton correction kept before the minimum (not the second zero)
        sigma = jnp.where(dip, hermite_first_root(*(side_in * v for v in (c["s"], s1, h_in * c["ds"],
                                                                         h_in * ds_in)), dip_at), sigma)
        newton = th1 - s1 / jnp.where(ds1 != 0, ds1, 1.0)
        # the Newton correction stays in [th_near, th_grid]: past the interpolant's extremum
        # after a kink (not back onto the kink just located), before its minimum for a dip
        lo, hi = jnp.minimum(c["th_near"], c["th_grid"]), jnp.maximum(c["th_near"], c["th_grid"])
        out.update(
            mode=jnp.where(last, mode, jnp.where(cross, 1, jnp.where(mode == 1, 2, 0))).astype(jnp.int32),
            th_c=jnp.where(cross, sg(c["th"] + sigma * h_in), c["th_c"]),
            th_c2=jnp.where(mode == 1, sg(jnp.clip(newton, lo, hi)), c["th_c2"]),
            th_grid=jnp.where(cross, sg(jnp.where(dip, c["th"] + dip_at * h_in, grid_target)), c["th_grid"]),
            th_near=jnp.where(cross, sg(c["th"] + jnp.where(has_last, last_at, 0.0) * h_in), c["th_near"]),
            just=jnp.where(accept, mode == 2, c["just"]), side=side_next,
            s=jnp.where(accept, s1, c["s"]), ds=jnp.where(accept, ds1, c["ds"]),
        )
        grid_step = accept & (mode == 0)
        # Everything below only decides the status: no tangents (a much smaller reverse pass).
        e_h, s_h = hermite_min(*(sg(v) for v in (z_in[i], z1[i], h_in * dz_in[i], h_in * dz_end[i])))
        better = accept & (e_h < c["best_e"])
        pick = lambda new, old: jnp.where(better, sg(new), old)
        out.update(
            th=jnp.where(accept, th1, c["th"]), node=node + grid_step.astype(jnp.int32),
            z=jnp.where(accept, z1, c["z"]), dz=jnp.where(accept, dz1, c["dz"]),
            best_e=pick(e_h, c["best_e"]), best_th=pick(th_in, c["best_th"]), best_s=pick(s_h, c["best_s"]),
            best_h=pick(h_in, c["best_h"]), best_z=pick(z_in, c["best_z"]), best_dz=pick(dz_in, c["best_dz"]),
            z_m=sg(z1), dz_m=sg(dz1), th_m=sg(th1),
            # fmin/fmax skip NaN: a phase that blows up (1/θ̇ at a stall) keeps its finite history
            e_lo=jnp.where(accept, jnp.fmin(c["e_lo"], sg(z1[i])), c["e_lo"]),
            e_hi=jnp.where(accept, jnp.fmax(c["e_hi"], sg(z1[i])), c["e_hi"]),
        )
        return out, None

    if kinks:
        # constants batched wherever x0 is: one batching pass over the body, not two (numerics.carries)
        zero_int = constant_like(x0, 0, (), jnp.int32)
        init = {"th": th0, "node": zero_int, "mode": zero_int}
        s0 = sg(system.switching(x_start, ctx))
        side0 = jnp.sign(s0)
        k0 = field(th0, z0, side0)
        s0, ds0 = switch(th0, z0, k0)
        init.update(th_c=sg(th0), th_c2=sg(th0), th_grid=sg(th0), th_near=sg(th0), just=constant_like(x0, False, (), bool), side=side0,
                    s=s0, ds=ds0)
        init.update({"z": z0, "dz": k0, "best_e": constant_like(x0, jnp.inf, (), x0.dtype), "best_th": sg(th0),
                     "best_s": constant_like(x0, 0.5, (), x0.dtype),
                     "best_h": sg(h), "best_z": sg(z0), "best_dz": sg(k0), "z_m": sg(z0), "dz_m": sg(k0),
                     "th_m": sg(th0), "e_lo": sg(z0[i]), "e_hi": sg(z0[i])})
        c, _ = jax.lax.scan(body, init, jnp.arange(n_iter))
    else:
        c = _grid_phase(system, ctx, th0, h, n, z0, x0, loop, theta0 is not None)
    z_end = c["z"]
    # One Newton step on dE/dθ = 0 at θ_m: E_min ≈ E(θ_m) − E'²/(2E''), E'' by a JVP along the flow.
    _, ddz_m = jax.jvp(field, (c["th_m"], c["z_m"]), (jnp.ones_like(th0), c["dz_m"]))
    e1, e2 = c["dz_m"][i], ddz_m[i]
    newton = jnp.where(e2 > 0, e1 * e1 / (2 * jnp.where(e2 > 0, e2, 1.0)), 0.0)
    e_refined = jnp.where(jnp.isfinite(c["best_e"]), c["z_m"][i] - newton, inf)
    # A refinement that blew up (full model: 1/θ̇ right at a stall) counts as reaching E = 0.
    e_refined = jnp.where(jnp.isnan(e_refined), 0.0, e_refined)
    e_min = jnp.fmin(c["e_lo"], e_refined)
    x_end = from_theta_state(system, goal, z_end)
    duration = z_end[0]
    finite_out = jnp.all(jnp.isfinite(z_end))
    # A blow-up after E fell to near zero is the 1/θ̇ singularity of a stall (full model: φ̇/θ̇).
    stalled = (e_min <= 0.0) | (~finite_out & (c["e_lo"] < NEAR_STALL * c["e_hi"]))
    status = jnp.where(
        ~finite_in, Status.NONFINITE,
        jnp.where(~in_domain, Status.ROLLBACK,
                  jnp.where(stalled, Status.STALL,
                            jnp.where(~finite_out, Status.NONFINITE,
                                      jnp.where(duration > config.t_max, Status.TIMEOUT, Status.WALKING))))
    ).astype(jnp.int32)
    alive = (status == Status.WALKING) | (status == Status.TIMEOUT)
    near = alive & (e_min < NEAR_STALL * c["e_hi"])
    # Near stall the time may be inaccurate (even past t_max): trust the E-based status then.
    status = jnp.where(near & (status == Status.TIMEOUT), Status.WALKING, status).astype(jnp.int32)
    ok = status == Status.WALKING
    x_end = jnp.where(ok, x_end, jnp.where(jnp.isfinite(x_start), x_start, 0.0))
    duration = jnp.where(ok & jnp.isfinite(duration), duration, 0.0)
    return PhaseResult(x_end=x_end, duration=duration, status=status, near_stall=near)


__all__ = ["from_theta_state", "integrate_swing_theta", "theta_field", "to_theta_state"]
