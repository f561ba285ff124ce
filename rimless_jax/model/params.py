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

import rimless_jax.runtime  # noqa: F401  (JAX's settings before the first array: rimless_jax.runtime)
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper

Scalar = jax.Array | float


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


MAX_LENGTH = 1e3
"""Largest length accepted [m] (``l1``, ``l2``)."""
MAX_MASS = 1e6
"""Largest mass accepted [kg] (``m1``, ``m2``)."""
MAX_INERTIA = 1e6
"""Largest moment of inertia accepted [kg m²] (``I1``, ``I2``)."""
MAX_GRAVITY = 1e3
"""Largest gravitational acceleration accepted [m/s²] (``g``)."""

# field -> (predicate, allowed range as text, unit)
_RULES = {
    "l1": (lambda v: (v > 0) & (v <= MAX_LENGTH), "> 0 and <= 1e3", "m"),
    "l2": (lambda v: (v >= 0) & (v <= MAX_LENGTH), ">= 0 and <= 1e3", "m"),
    "m1": (lambda v: (v > 0) & (v <= MAX_MASS), "> 0 and <= 1e6", "kg"),
    "m2": (lambda v: (v >= 0) & (v <= MAX_MASS), ">= 0 and <= 1e6", "kg"),
    "I1": (lambda v: (v >= 0) & (v <= MAX_INERTIA), ">= 0 and <= 1e6", "kg m^2"),
    "I2": (lambda v: (v >= 0) & (v <= MAX_INERTIA), ">= 0 and <= 1e6", "kg m^2"),
    "g": (lambda v: (v > 0) & (v <= MAX_GRAVITY), "> 0 and <= 1e3", "m/s^2"),
    "slope": (lambda v: jnp.abs(v) < math.pi / 3, "in (-pi/3, pi/3)", "rad"),
}
"""The traced check of ``slope`` is the loosest one (n ≥ 3); the exact |γ| < π/n needs
``n_spokes`` and is checked on concrete values in :func:`validate`.

The upper bounds (a kilometre of spoke or torso, a thousand tonnes, 100 g) are far beyond any
walking machine, so no real design is refused; they exist because an absurd magnitude (say
g = 1e300) is finite but overflows float64 as soon as the equations of motion square it or
multiply it by another large term (θ̇² ~ g/l, the energies m g l), which would surface deep in
a solver as a non-finite value instead of a message naming the field. There are no lower
bounds beyond the signs: absurdly small positive values (l1 = 1e-200) are accepted and fail
later, as a one-line "Newton did not find a gait" error, not as a message naming the field."""


def _show(v) -> str:
    """A value for a message: a scalar as a plain number (1e+300, not array(1.e+300))."""
    return repr(float(v)) if np.ndim(v) == 0 else repr(np.asarray(v))


def _refuse_non_number(label: str, unit: str, v) -> None:
    """Raise :class:`RimlessError` unless ``v`` is a real number or an array of them (no bools, no strings)."""
    dtype = getattr(v, "dtype", None)
    if isinstance(v, (bool, np.bool_, str, bytes)) or (dtype is not None and not np.issubdtype(dtype, np.number)):
        raise RimlessError(f"{label} must be a real number [{unit}], got {v!r}")
    try:
        np.asarray(v, np.float64)
    except (TypeError, ValueError):
        raise RimlessError(f"{label} must be a real number [{unit}], got {v!r}") from None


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
        _refuse_non_number(name, unit, v)
        return float_array(v)

    return convert


def float_array(v):
    """Converter for float fields of Modules (policies, designs): float64 arrays from the start.

    numpy for concrete values (no JAX device work at construction), JAX arrays and tracers
    unchanged but float64, so ``eqx.filter_jit`` traces the field instead of recompiling per value.
    """
    if isinstance(v, jax.Array):
        return jnp.asarray(v, jnp.float64)
    return np.asarray(v, np.float64)


def checked_float(label: str, unit: str, ok=None, text: str = "", *, finite: bool = True, convert=float_array):
    """Converter for a real parameter of a Module (a policy's gains): refuse bad concrete values.

    Arguments:
        label: the field's name in messages, e.g. ``"PFLTorque.kp"``.
        unit: its unit, e.g. ``"1/s^2"``.
        ok: the allowed range as a predicate on a numpy array (None: any value).
        text: that range in words, e.g. ``">= 0"``.
        finite: also require a finite value (False: ±inf may pass ``ok``, e.g. u_max = inf).
        convert: the conversion applied to an accepted value (and to tracers).

    Returns:
        A converter ``v ↦ convert(v)``. A traced value passes unchecked: a NaN gain built inside
        ``jit``/``vmap`` is data (the rollout reports status NONFINITE), as for the states.

    Raises:
        RimlessError: (from the converter) a concrete ``v`` that is not a real number, not
            finite (when ``finite``), or outside ``ok``; the message names ``label``, the range
            and the unit.
    """

    def check(v):
        if isinstance(v, jax.core.Tracer):
            return convert(v)
        _refuse_non_number(label, unit, v)
        a = np.asarray(v, np.float64)
        bad = ~np.isfinite(a) if finite else np.isnan(a)
        if ok is not None:
            bad |= ~ok(a)
        if np.any(bad):
            rng = " ".join(t for t in (text, "and finite" if finite else "") if t) or "a number"
            raise RimlessError(f"{label} must be {rng} [{unit}], got {_show(a)}")
        return convert(v)

    return check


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

    Every field has an upper bound as well (:data:`MAX_LENGTH` = 1e3 m, :data:`MAX_MASS` = 1e6 kg,
    :data:`MAX_INERTIA` = 1e6 kg m², :data:`MAX_GRAVITY` = 1e3 m/s²): far beyond any walking
    machine, but small enough that the products of eq. (1) cannot overflow float64, so an absurd
    value is refused here, by name, instead of surfacing as a non-finite number in a solver.

    Raises:
        RimlessError: a concrete field outside its range, not finite, or not a real number
            (bools and strings are refused); the message names the field, its range and unit.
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
    for name, (ok, text, unit) in _RULES.items():
        v = getattr(p, name)
        if name != "slope" and _is_concrete(v):
            a = np.asarray(v, dtype=float)
            if not np.all(np.isfinite(a)) or not np.all(ok(a)):
                raise RimlessError(f"{name} must be {text} [{unit}] and finite, got {_show(v)}")
    if _is_concrete(p.slope):
        a = np.asarray(p.slope, dtype=float)
        alpha = math.pi / n
        if not np.all(np.isfinite(a)) or not np.all(np.abs(a) < alpha):
            raise RimlessError(
                f"slope must satisfy |slope| < alpha = pi/n_spokes = {alpha:.6f} rad "
                f"({math.degrees(alpha):.3f} deg), got {_show(p.slope)} rad"
            )


def check_torso_angle(phi, params: WheelParams, *, allow_outside: bool = False) -> None:
    """Check the torso angle is finite and lies in the papers' range γ < φ < π/2 + γ.

    The papers restrict the torso to this range (it hangs between the downhill vertical and
    horizontal forward); outside it the results are not the paper's, so we refuse unless the
    caller opts out with ``allow_outside=True``. A non-finite angle is refused either way (it
    is no torso angle at all). Traced values are not checked.

    Arguments:
        phi: the torso angle φ [rad] (a scalar or an array, every element checked).
        params: the wheel (its slope γ).
        allow_outside: skip the range check (not the finiteness check).

    Raises:
        RimlessError: φ not finite, or (unless ``allow_outside``) outside (γ, π/2 + γ).
    """
    if not (_is_concrete(phi) and _is_concrete(params.slope)):
        return
    ph = np.asarray(phi, dtype=float)
    g = np.asarray(params.slope, dtype=float)
    if not np.all(np.isfinite(ph)):
        raise RimlessError(f"torso angle phi must be finite, got {phi!r}")
    if allow_outside:
        return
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
