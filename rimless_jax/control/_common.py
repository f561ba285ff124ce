"""Backwards alias, kept only until ``control/cli.py`` imports from the public modules.

``PHI_EPS``, ``clip_phi`` moved to :mod:`rimless_jax.control.torso_range`;
``resolve_phi0``, ``nominal_theta_dot0`` to :mod:`rimless_jax.control.nominal`.
"""

from rimless_jax.control.nominal import nominal_theta_dot0, resolve_phi0  # noqa: F401
from rimless_jax.control.torso_range import PHI_EPS, clip_phi  # noqa: F401
