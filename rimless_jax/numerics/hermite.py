"""The cubic Hermite interpolant of a scalar over one integration step: value, interior minimum,
roots, and the test for zeros that the end values do not show.

The θ swing engine (``simulate.theta``) evaluates functions along the flow (E = θ̇², a policy's
switching function s) only at step ends, each with its derivative along the flow there. On
σ ∈ [0, 1] of a step of length h, with end values e0, e1 and end slopes d0 = h·de/dt(0),
d1 = h·de/dt(1), the interpolant is

    p(σ) = (2σ³ − 3σ² + 1) e0 + (σ³ − 2σ² + σ) d0 + (−2σ³ + 3σ²) e1 + (σ³ − σ²) d1,

exact for cubics and O(h⁴) for a smooth function. A switching function that leaves a branch's side
and comes back within one step keeps its sign at both ends, and one with three zeros in a step
changes sign but its first zero is not the only one: :func:`hermite_dip` finds both from the
interpolant's interior minimum, :func:`hermite_first_root` the first zero.

Values only: the roots are found by iteration, without tangents; call these on stop-gradient'ed
values (the θ engine gives a located zero its implicit-function tangent itself). Non-finite inputs
give a finite point of the bracket, no NaN.
"""

from __future__ import annotations

import jax.numpy as jnp

from rimless_jax.numerics.safe import safe_sqrt

__all__ = ["hermite", "hermite_dip", "hermite_first_root", "hermite_last_root", "hermite_min", "hermite_root"]

NEWTON_ITERATIONS = 8
"""Safeguarded Newton iterations of :func:`hermite_root`, :func:`hermite_first_root` and
:func:`hermite_last_root` (from the secant root; the θ engine then corrects the estimate by one
Newton step on the integrated flow)."""


def hermite(s, e0, e1, d0, d1):
    """The cubic Hermite interpolant p on s ∈ [0, 1] of end values e0, e1 and end slopes (per unit
    s) d0, d1, and its derivative: (p(s), p'(s))."""
    s2, s3 = s * s, s * s * s
    value = (2 * s3 - 3 * s2 + 1) * e0 + (s3 - 2 * s2 + s) * d0 + (-2 * s3 + 3 * s2) * e1 + (s3 - s2) * d1
    slope = (6 * s2 - 6 * s) * e0 + (3 * s2 - 4 * s + 1) * d0 + (-6 * s2 + 6 * s) * e1 + (3 * s2 - 2 * s) * d1
    return value, slope


def hermite_min(e0, e1, d0, d1):
    """Interior minimum of the cubic Hermite interpolant on s ∈ (0, 1): (value, s), (inf, 0.5) if none.

    ``d0``/``d1`` are the end slopes times the step (de/ds). p'(s) = a s² + b s + c.
    """
    a = 6 * e0 + 3 * d0 - 6 * e1 + 3 * d1
    b = -6 * e0 - 4 * d0 + 6 * e1 - 2 * d1
    c = d0
    disc = b * b - 4 * a * c
    sq = safe_sqrt(disc)  # no NaN gradient at 0
    small_a = jnp.abs(a) <= 1e-12 * (jnp.abs(b) + jnp.abs(c) + 1e-300)
    a_safe = jnp.where(small_a, 1.0, a)
    b_safe = jnp.where(jnp.abs(b) > 0, b, 1.0)
    roots = jnp.stack([
        jnp.where(small_a, -c / b_safe, (-b - sq) / (2 * a_safe)),
        jnp.where(small_a, -c / b_safe, (-b + sq) / (2 * a_safe)),
    ])

    curv = 2 * a * roots + b  # p''(s)
    valid = (disc >= 0) & (roots > 0) & (roots < 1) & (curv > 0)
    vals = jnp.where(valid, hermite(jnp.where(valid, roots, 0.5), e0, e1, d0, d1)[0], jnp.inf)
    j = jnp.argmin(vals)
    return vals[j], jnp.where(valid[j], roots[j], 0.5)


def _bracketed_newton(lo, hi, p_lo, p_hi, e0, e1, d0, d1):
    """A root of the interpolant in [lo, hi], where it changes sign (values p_lo, p_hi there).

    Safeguarded Newton from the secant root of the bracket: each iterate shrinks the bracket to
    the half that keeps the sign change, and a Newton step that leaves it is replaced by the
    bracket's midpoint. (Plain Newton kept in [lo, hi] can stick at an end: from a start where
    the interpolant still climbs away from zero, as it does near the top of a shallow excursion
    of a switching function, Newton steps away from the root.)
    """
    den = p_lo - p_hi
    sig = jnp.clip(lo + (hi - lo) * p_lo / jnp.where(den != 0, den, 1.0), lo, hi)
    sig = jnp.where(jnp.isfinite(sig), sig, 0.5 * (lo + hi))
    neg_lo = p_lo < 0
    for _ in range(NEWTON_ITERATIONS):
        val, der = hermite(sig, e0, e1, d0, d1)
        right = (val < 0) == neg_lo  # sig on lo's side of the root
        lo, hi = jnp.where(right, sig, lo), jnp.where(right, hi, sig)
        newton = sig - val / jnp.where(der != 0, der, 1.0)
        ok = (der != 0) & jnp.isfinite(newton) & (newton >= lo) & (newton <= hi)
        sig = jnp.where(val == 0, sig, jnp.where(ok, newton, 0.5 * (lo + hi)))
    return sig


def hermite_root(s0, s1, d0, d1):
    """A root σ ∈ [0, 1] of the cubic Hermite interpolant of values s0, s1 and slopes (per unit σ)
    d0, d1, where s0 and s1 have opposite signs."""
    return _bracketed_newton(jnp.zeros_like(s0), jnp.ones_like(s0), s0, s1, s0, s1, d0, d1)


def hermite_dip(s0, s1, d0, d1):
    """Whether a function positive at a step's start falls below zero at an interior minimum of its
    interpolant: (dip, σ_m), σ_m that minimum (0.5 where there is none). Then the interpolant's first
    zero lies in (0, σ_m] (:func:`hermite_first_root`), whatever the sign at the end: a pair of zeros
    inside the step (positive again at the end) or three (negative at the end), as well as one.

    Arguments:
        s0, s1: the function's end values (side · s: positive on the branch's side).
        d0, d1: its end slopes per unit σ (the step times its derivative along the flow).
    """
    value, at = hermite_min(s0, s1, d0, d1)
    return (s0 > 0) & (value < 0), at


def hermite_first_root(s0, s1, d0, d1, at):
    """The first zero σ ∈ [0, at] of the interpolant of a :func:`hermite_dip` (positive at 0,
    negative at its minimum ``at``)."""
    return _bracketed_newton(jnp.zeros_like(s0), at, s0, hermite(at, s0, s1, d0, d1)[0], s0, s1, d0, d1)


def hermite_last_root(s0, s1, d0, d1):
    """The zero σ ∈ (0, 1] of the interpolant of a step that starts on a zero (s0 ≈ 0, leaving it:
    the step after a located kink) and ends on the other sign: (σ, found, σ_e).

    The interpolant leaves s0 away from s1's sign, turns at an interior extremum σ_e and falls (or
    rises) to s1; the root is bracketed by σ_e and the end. ``found`` is False where the interpolant
    does not leave that way or has no such extremum (the caller keeps its own estimate there; σ_e is
    then 0).
    """
    sign = jnp.where(s1 < 0, 1.0, -1.0)  # sign · p: positive at the extremum, negative at the end
    value, at = hermite_min(-sign * s0, -sign * s1, -sign * d0, -sign * d1)
    found = (value < 0) & (sign * d0 > 0)
    at = jnp.where(found, at, 0.0)
    root = _bracketed_newton(at, jnp.ones_like(at), hermite(at, s0, s1, d0, d1)[0], s1, s0, s1, d0, d1)
    return root, found, at
