"""Least-squares polynomial model of the reduced Poincaré map, paper eq. (6).

With the section coordinate y = θ̇ − θ̇* and the input u = φ − φ0 (both centred on the
nominal fixed point), the map is fitted by

    y_next ≈ P(y, u) = Σ_{η1+η2 ≤ m} α_η y^η1 u^η2,

from simulated samples (θ̇, φ) ↦ θ̇_next. Centring makes α_00 the fit's fixed-point
error and (α_10, α_01) the linear model (A, B) of eq. (7). The paper's Table 2 uses the
same monomials; its absolute numbers depend on the sampling range (they are a global,
not a local, fit), which ``experiments/controller_design.py`` measures.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import AngleGrid, Scalar, SectionBatch
from rimless_jax.poincare.exact import exact_poincare_map
from rimless_jax.status import Status


def monomial_exponents(degree: int) -> np.ndarray:
    """The monomials y^η1 u^η2 of eq. (6), in Table 2's order.

    Arguments:
        degree: m, the total degree.

    Returns:
        (n_terms, 2) int numpy array of (η1, η2) with η1 + η2 ≤ m, ordered by total degree then
        by η2.
    """
    return np.array([(d - j, j) for d in range(degree + 1) for j in range(d + 1)], dtype=int)


class PoincareFit(eqx.Module):
    """A fitted polynomial Poincaré map (eq. 6) in centred coordinates (y, u)."""

    exponents_: tuple = eqx.field(static=True)
    """((η1, η2), ...) integer exponents (a tuple: static metadata)."""
    coefficients: jax.Array
    """α_η, same order as ``exponents``."""
    theta_dot_star: jax.Array
    """Centre of y [rad/s]."""
    phi0: jax.Array
    """Centre of u [rad]."""
    rms: float = eqx.field(static=True)
    """Root-mean-square residual of the fit over the samples used [rad/s]."""
    max_abs: float = eqx.field(static=True)
    """Largest absolute residual [rad/s]."""
    n_used: int = eqx.field(static=True)
    """Samples kept (status WALKING) out of ``n_total``."""
    n_total: int = eqx.field(static=True)

    @property
    def exponents(self) -> np.ndarray:
        """(n_terms, 2) integer array of (η1, η2)."""
        return np.array(self.exponents_, dtype=int)

    @property
    def degree(self) -> int:
        """m, the fit's total degree."""
        return int(self.exponents.sum(axis=1).max())

    def coefficient(self, i: int, j: int) -> float:
        """One coefficient of eq. (6).

        Arguments:
            i: η1, the power of y = θ̇ − θ̇*.
            j: η2, the power of u = φ − φ0.

        Returns:
            α_{i,j} [rad/s per (rad/s)^i rad^j] (0 if the monomial is absent).
        """
        for k, (a, b) in enumerate(self.exponents):
            if a == i and b == j:
                return float(self.coefficients[k])
        return 0.0

    def table(self) -> dict[str, float]:
        """The coefficients by name, the analogue of the paper's Table 2.

        Returns:
            {"a_ij": α_ij} in ``exponents`` order.
        """
        return {f"a_{a}{b}": float(c) for (a, b), c in zip(self.exponents, self.coefficients)}

    def centred(self, y: Scalar, u: Scalar) -> Scalar:
        """Eq. (6) in centred coordinates.

        Arguments:
            y: θ̇ − θ̇* at the section [rad/s] (arrays broadcast with ``u``).
            u: φ − φ0 [rad].

        Returns:
            y_next = P(y, u) = Σ α_η y^η1 u^η2 [rad/s].
        """
        # integer_pow per static exponent: y**e with an exponent array has NaN derivatives at 0
        y, u = jnp.asarray(y), jnp.asarray(u)
        terms = jnp.stack([jax.lax.integer_pow(y, i) * jax.lax.integer_pow(u, j) for i, j in self.exponents_], -1)
        return terms @ self.coefficients

    def __call__(self, theta_dot: Scalar, phi: Scalar) -> Scalar:
        """The fitted section map in absolute coordinates.

        Arguments:
            theta_dot: θ̇ at θ = 0 [rad/s] (arrays broadcast with ``phi``).
            phi: the torso angle held over the step [rad].

        Returns:
            θ̇_next predicted by the fit [rad/s].
        """
        return self.centred(theta_dot - self.theta_dot_star, phi - self.phi0) + self.theta_dot_star


def sample_section(params: WheelParams, theta_dot_range: tuple[float, float], phi_range: tuple[float, float],
                   n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the reduced section map for the fit of eq. (6).

    Uniform random (θ̇, φ) in the given ranges and the closed-form next θ̇
    (``poincare.exact_poincare_map``, vmapped; exact at constant φ).

    Arguments:
        params: the wheel.
        theta_dot_range: (low, high) of θ̇ at θ = 0 [rad/s].
        phi_range: (low, high) of φ [rad].
        n_samples: number of samples.
        seed: PRNG seed.

    Returns:
        numpy arrays (theta_dot [rad/s], phi [rad], theta_dot_next [rad/s], status
        (:class:`~rimless_jax.status.Status` codes)), each of length ``n_samples``.
    """
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    thd = jax.random.uniform(k1, (n_samples,), minval=theta_dot_range[0], maxval=theta_dot_range[1])
    phi = jax.random.uniform(k2, (n_samples,), minval=phi_range[0], maxval=phi_range[1])
    step = _exact_batch(thd, phi, params)
    return tuple(np.asarray(v) for v in (thd, phi, step.theta_dot_next, step.status))


@eqx.filter_jit
def _exact_batch(thd, phi, params):
    return jax.vmap(exact_poincare_map, in_axes=(0, 0, None))(thd, phi, params)


def fit_poincare_map(theta_dot: SectionBatch, phi: AngleGrid, theta_dot_next: SectionBatch, status,
                     degree: int, theta_dot_star: Scalar, phi0: Scalar) -> PoincareFit:
    """Least squares for eq. (6) on the samples whose status is WALKING (stalls dropped).

    Arguments:
        theta_dot: sampled θ̇ at θ = 0 [rad/s].
        phi: sampled torso angles φ [rad].
        theta_dot_next: θ̇ at the next section [rad/s].
        status: :class:`~rimless_jax.status.Status` code of each sample's step.
        degree: m, the fit's total degree.
        theta_dot_star: the centre θ̇* of y [rad/s].
        phi0: the centre φ0 of u [rad].

    Returns:
        The :class:`PoincareFit` with its residuals (rms, max) over the samples used.

    Raises:
        RimlessError: fewer than twice as many walking samples as monomials.
    """
    ok = (np.asarray(status) == Status.WALKING) & np.isfinite(theta_dot_next)
    e = monomial_exponents(degree)
    if ok.sum() < 2 * len(e):
        raise RimlessError(
            f"only {int(ok.sum())} of {len(ok)} samples walk: too few for a degree-{degree} fit; "
            "widen the sampling ranges towards faster theta_dot / larger phi, or raise n_samples"
        )
    y = np.asarray(theta_dot)[ok] - float(theta_dot_star)
    u = np.asarray(phi)[ok] - float(phi0)
    t = np.asarray(theta_dot_next)[ok] - float(theta_dot_star)
    V = y[:, None] ** e[:, 0] * u[:, None] ** e[:, 1]
    coef, *_ = np.linalg.lstsq(V, t, rcond=None)
    r = V @ coef - t
    return PoincareFit(
        exponents_=tuple(map(tuple, e.tolist())), coefficients=jnp.asarray(coef), theta_dot_star=jnp.asarray(float(theta_dot_star)),
        phi0=jnp.asarray(float(phi0)), rms=float(np.sqrt(np.mean(r**2))), max_abs=float(np.max(np.abs(r))),
        n_used=int(ok.sum()), n_total=int(len(ok)),
    )
