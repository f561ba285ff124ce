"""Orbit diagram: the attractors of a section map P(y; λ) over a λ grid, by batched iteration.

For every λ_l of a grid and initial condition y_lm, the map is iterated n_transient steps (the
transient, discarded) and then n_keep steps, which are kept: at a stable fixed point the kept
iterates collapse onto it, on a stable p-cycle onto its p points, and after a period-doubling
cascade they fill the attractor (the classic orbit diagram, drawn beside the continued branches
by ``plotting.save_bifurcation_diagram``). The grid × initial conditions run in one ``vmap`` of a
``lax.scan``: one compiled program for the whole diagram.

A run whose step stops walking (stall, rollback, …) is frozen at its last walking state and its
first failing status is kept: its iterates are not an orbit (``OrbitDiagram.walking``), never a
silent NaN.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from rimless_jax.continuation.branch import _split
from rimless_jax.errors import RimlessError
from rimless_jax.model.types import Scalar, SectionState
from rimless_jax.status import Status, first_failure

__all__ = ["OrbitDiagram", "orbit_diagram"]

ParameterGrid = Float[Array, "L"]
"""The λ grid of an orbit diagram (L values)."""
OrbitIterates = Float[Array, "L M K *state"]
"""Kept iterates per λ (L), initial condition (M) and step (K), the section state's shape last."""
RunStatus = Int[Array, "L M"]
"""The first non-walking status of each run."""


class OrbitDiagram(eqx.Module):
    """The kept iterates of P over a λ grid and initial conditions (traceable result)."""

    values: ParameterGrid
    """The λ grid."""
    iterates: OrbitIterates
    """The n_keep = K iterates after the transient, per λ and initial condition (shape of y last)."""
    status: RunStatus
    """The first non-walking step status of each run (WALKING where every step walked)."""

    @property
    def walking(self) -> Array:
        """(L, M) bool: every step of the run walked (its iterates are an orbit)."""
        return self.status == Status.WALKING


def orbit_diagram(
    P: Callable[[SectionState, Scalar], object],
    values,
    y0,
    *,
    n_transient: int = 500,
    n_keep: int = 64,
) -> OrbitDiagram:
    """Iterate P from y0 at every λ of ``values`` (module docstring).

    Arguments:
        P: (y, λ) ↦ y_next or (y_next, status) (as :func:`~rimless_jax.continuation.continue_branch`
            takes); traceable and vmappable.
        values: the λ grid, (L,).
        y0: initial conditions per λ, (L, M, *shape) (broadcast a shared (M, *shape) set with
            ``np.broadcast_to``).
        n_transient: steps discarded first.
        n_keep: steps kept after them.

    Returns:
        The :class:`OrbitDiagram` (iterates (L, M, n_keep, *shape), first failing status (L, M)).

    Raises:
        RimlessError: a non-finite or empty grid, y0 not (L, M, ...), n_transient < 0 or n_keep < 1.
    """
    lam = np.asarray(values, float)
    y0 = np.asarray(y0, float)
    if lam.ndim != 1 or lam.size == 0 or not np.all(np.isfinite(lam)):
        raise RimlessError(f"orbit diagram: values must be a non-empty finite 1-D grid, got shape {lam.shape}")
    if y0.ndim < 2 or y0.shape[0] != lam.size or not np.all(np.isfinite(y0)):
        raise RimlessError(f"orbit diagram: y0 must be finite with shape (L={lam.size}, M, ...), got {y0.shape}")
    for name, v, least in (("n_transient", n_transient, 0), ("n_keep", n_keep, 1)):
        if not (isinstance(v, int) and v >= least):
            raise RimlessError(f"orbit diagram: {name} must be an integer >= {least}, got {v!r}")
    return _orbits(P, jnp.asarray(lam), jnp.asarray(y0), n_transient, n_keep)


@eqx.filter_jit
def _orbits(P, lam, y0, n_transient: int, n_keep: int) -> OrbitDiagram:
    def run(y, lam):
        def step(c, _):
            y, status = c
            y1, s = _split(P(y, lam))
            status = first_failure(status, s)
            y = jnp.where(status == Status.WALKING, y1, y)  # frozen at the last walking state
            return (y, status), y

        c = (y, jnp.asarray(Status.WALKING, jnp.int32))
        c, _ = jax.lax.scan(step, c, None, length=n_transient)
        (_, status), kept = jax.lax.scan(step, c, None, length=n_keep)
        return kept, status

    iterates, status = jax.vmap(lambda ys, v: jax.vmap(lambda y: run(y, v))(ys))(y0, lam)
    return OrbitDiagram(lam, iterates, status)

