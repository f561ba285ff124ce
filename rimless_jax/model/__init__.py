"""Model layer: parameters (Table 1), swing dynamics (eqs. 1–2), impact maps (eqs. 3–4), and
the seeds' numbers (:mod:`rimless_jax.model.paper`).

The names below load on first use (PEP 562 module ``__getattr__``): ``from rimless_jax.model
import WheelParams`` works as usual, while ``rimless_jax.model.paper`` (plain numbers) can be
read without importing JAX, which the command line's ``--help`` relies on.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "rimless_jax.model.dynamics": (
        "B", "coriolis_matrix", "coriolis_vector", "full_dynamics", "gravity_vector", "holding_torque",
        "hip_position", "kinetic_energy", "lagrangian", "mass_matrix", "potential_energy", "reduced_dynamics",
        "reduced_first_integral_potential", "reduced_gravity", "reduced_mass", "torso_position",
        "total_energy",
    ),
    "rimless_jax.model.impact": (
        "impact_map", "impact_objective", "reduced_impact_map", "velocity_impact_matrix", "xi1", "xi2",
        "xi_reduced",
    ),
    "rimless_jax.model.params": ("WheelParams", "check_torso_angle", "validate", "with_fields"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
