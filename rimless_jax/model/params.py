"""Model parameters of the rimless wheel with torso (paper §2, Table 1).

:class:`WheelParams` is an equinox Module, hence a pytree: every continuous field is a leaf
that ``jax.grad``/``jax.vmap`` can go through (mechanism design differentiates through
``l1``, ``l2``, ...); ``n_spokes`` is static because it fixes the hybrid structure.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.model import paper

Scalar = jax.Array | float


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


# field -> (predicate, allowed range as text, unit)
_RULES = {
    "l1": (lambda v: v > 0, "> 0", "m"),
    "l2": (lambda v: v >= 0, ">= 0", "m"),
    "m1": (lambda v: v > 0, "> 0", "kg"),
    "m2": (lambda v: v >= 0, ">= 0", "kg"),
    "I1": (lambda v: v >= 0, ">= 0", "kg m^2"),
    "I2": (lambda v: v >= 0, ">= 0", "kg m^2"),
    "g": (lambda v: v > 0, "> 0", "m/s^2"),
    "slope": (lambda v: jnp.abs(v) < math.pi / 3, "in (-pi/3, pi/3)", "rad"),
}
"""The traced check of ``slope`` is the loosest one (n ≥ 3); the exact |γ| < π/n needs
``n_spokes`` and is checked on concrete values in :func:`validate`."""


def _to_array(name: str):
    """Field converter: a real float64 array, refusing bools, strings and non-numbers.

    Concrete values become numpy arrays (no JAX device work at construction, so a
    ``WheelParams()`` default costs nothing and does not initialise a backend); JAX arrays
    stay JAX arrays. A traced value is checked with ``eqx.error_if``, so a bad value built
    inside ``jit``/``vmap`` raises at run time instead of walking (``l1 = 0`` used to give
    P = −3.43).
    """
    ok, text, unit = _RULES[name]

    def convert(v):
        if isinstance(v, jax.core.Tracer):
            v = jnp.asarray(v, jnp.float64)
            return eqx.error_if(v, ~(jnp.isfinite(v) & ok(v)), f"WheelParams.{name} must be {text} [{unit}] and finite")
        dtype = getattr(v, "dtype", None)
        if isinstance(v, (bool, np.bool_, str, bytes)) or (dtype is not None and not np.issubdtype(dtype, np.number)):
            raise RimlessError(f"{name} must be a real number [{unit}], got {v!r}")
        try:
            return float_array(v)
        except (TypeError, ValueError):
            raise RimlessError(f"{name} must be a real number [{unit}], got {v!r}") from None

    return convert


def float_array(v):
    """Converter for float fields of Modules (policies, designs): float64 arrays from the start.

    numpy for concrete values (no JAX device work at construction), JAX arrays and tracers
    unchanged but float64, so ``eqx.filter_jit`` traces the field instead of recompiling per value.
    """
    if isinstance(v, jax.Array):
        return jnp.asarray(v, jnp.float64)
    return np.asarray(v, np.float64)


def _param(name: str, default: float):
    return eqx.field(default=default, converter=_to_array(name))


class WheelParams(eqx.Module):
    """Physical parameters; defaults are Table 1 of the paper (:data:`~rimless_jax.model.paper.TABLE_1`,
    ``n_spokes`` :data:`~rimless_jax.model.paper.N_SPOKES`), g = 9.81 m/s², level ground.

    Every continuous field is converted to a float64 array at construction (numpy for
    concrete values, JAX for JAX arrays and tracers), so a ``WheelParams`` is ready for
    ``jax.jit``/``jax.grad``/``jax.vmap`` as it is: ``eqx.filter_jit`` traces its fields
    instead of recompiling per value. Batched (array-valued) fields are allowed.

    Attributes:
        l1: spoke length [m] (hip to foot).
        l2: torso length [m] (hip to the torso point mass).
        m1: wheel mass, concentrated at the hip [kg].
        m2: torso point mass [kg]; ``m2 = 0`` is the classic passive rimless wheel.
        I1: wheel moment of inertia about the hip [kg m²].
        I2: torso moment of inertia about its centre of mass [kg m²].
        g: gravitational acceleration [m/s²].
        slope: ground slope γ [rad]; γ > 0 is downhill in the walking direction.
        n_spokes: number of spokes n (static); half inter-spoke angle α = π/n.

    Raises:
        RimlessError: a concrete field outside its range, not finite, or not a real number
            (bools and strings are refused); the message names the field.
        EquinoxRuntimeError: at run time, a traced field outside its range.
    """

    l1: Scalar = _param("l1", paper.TABLE_1["l1"])
    l2: Scalar = _param("l2", paper.TABLE_1["l2"])
    m1: Scalar = _param("m1", paper.TABLE_1["m1"])
    m2: Scalar = _param("m2", paper.TABLE_1["m2"])
    I1: Scalar = _param("I1", paper.TABLE_1["I1"])
    I2: Scalar = _param("I2", paper.TABLE_1["I2"])
    g: Scalar = _param("g", 9.81)
    slope: Scalar = _param("slope", 0.0)
    n_spokes: int = eqx.field(static=True, default=paper.N_SPOKES)

    def __check_init__(self):
        validate(self)

    @property
    def alpha(self) -> float:
        """Half the angle between two spokes, α = π/n."""
        return math.pi / self.n_spokes

    @property
    def m_total(self) -> Scalar:
        """Total mass m_t = m1 + m2."""
        return self.m1 + self.m2


def validate(p: WheelParams) -> None:
    """Raise :class:`RimlessError` naming the first field outside its allowed range.

    Batched (array) fields are checked elementwise; traced fields are skipped.
    """
    n = p.n_spokes
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
        raise RimlessError(f"n_spokes must be an integer >= 3, got {n!r}")
    for name, (ok, text, _) in _RULES.items():
        v = getattr(p, name)
        if name != "slope" and _is_concrete(v):
            a = np.asarray(v, dtype=float)
            if not np.all(np.isfinite(a)) or not np.all(ok(a)):
                raise RimlessError(f"{name} must be {text} (and finite), got {v!r}")
    if _is_concrete(p.slope):
        a = np.asarray(p.slope, dtype=float)
        alpha = math.pi / n
        if not np.all(np.isfinite(a)) or not np.all(np.abs(a) < alpha):
            raise RimlessError(
                f"slope must satisfy |slope| < alpha = pi/n_spokes = {alpha:.6f} rad "
                f"({math.degrees(alpha):.3f} deg), got {p.slope!r} rad"
            )


def check_torso_angle(phi, params: WheelParams, *, allow_outside: bool = False) -> None:
    """Check the torso angle lies in the papers' range γ < φ < π/2 + γ.

    The papers restrict the torso to this range (it hangs between the downhill vertical and
    horizontal forward); outside it the results are not the paper's, so we refuse unless the
    caller opts out with ``allow_outside=True``.
    """
    if allow_outside or not (_is_concrete(phi) and _is_concrete(params.slope)):
        return
    ph = np.asarray(phi, dtype=float)
    g = np.asarray(params.slope, dtype=float)
    if not np.all(np.isfinite(ph)):
        raise RimlessError(f"torso angle phi must be finite, got {phi!r}")
    if not np.all((ph > g) & (ph < np.pi / 2 + g)):
        raise RimlessError(
            f"torso angle phi = {phi!r} rad is outside (slope, pi/2 + slope) = "
            f"({float(np.min(g)):.6f}, {float(np.max(np.pi / 2 + g)):.6f}) rad, the range the "
            "papers use; pass allow_outside=True to simulate it anyway"
        )


def with_fields(params: WheelParams, **changes) -> WheelParams:
    """Return a copy of ``params`` with fields replaced (validated); names are checked."""
    fields = {f for f in WheelParams.__dataclass_fields__}
    for k in changes:
        if k not in fields:
            raise RimlessError(f"unknown parameter {k!r}; known: {', '.join(sorted(fields))}")
    kwargs = {f: getattr(params, f) for f in fields}
    kwargs.update(changes)
    return WheelParams(**kwargs)
