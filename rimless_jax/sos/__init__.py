"""A small sum-of-squares layer over cvxpy (thesis §2.1).

Modules, one concept each::

    monomials   exponent-array bases: full, Newton-polytope half basis, z ⊗ m(x) bases
    poly        Poly: sparse polynomials with numeric or cvxpy-affine coefficients
    gram        sos_constraint / sos_poly / free_poly: the Gram-matrix method (Thm 2.1.1)
    symmetry    sign symmetries (block-diagonal Gram) and quotient reduction by equalities
    sprocedure  s_procedure: nonnegativity on {h = 0, g >= 0} (Lemma 2.1.2)
    matrix      SOS matrices via zᵀP(x)z (Lemma 2.1.4) and the matrix S-procedure
    solve       Clarabel solve returning a status, never raising for solver failure
    types       jaxtyping aliases of the numpy arrays in the signatures (Exponents, ...)
"""

from rimless_jax.sos.gram import GramCertificate, free_poly, sos_constraint, sos_poly
from rimless_jax.sos.matrix import matrix_s_procedure, quadratic_form, sos_matrix_constraint
from rimless_jax.sos.monomials import (
    monomials,
    newton_half_basis,
    pair_sums,
    quadratic_form_basis,
    quadratic_form_support,
)
from rimless_jax.sos.poly import Poly, variables
from rimless_jax.sos.solve import SolveResult, solve
from rimless_jax.sos.symmetry import drop_divisible, invariant_rows, parity_classes, sign_symmetries
from rimless_jax.sos.sprocedure import SProcedureCertificate, certificate_degree, s_procedure

__all__ = [
    "GramCertificate",
    "Poly",
    "SProcedureCertificate",
    "SolveResult",
    "certificate_degree",
    "drop_divisible",
    "invariant_rows",
    "parity_classes",
    "sign_symmetries",
    "free_poly",
    "matrix_s_procedure",
    "monomials",
    "newton_half_basis",
    "pair_sums",
    "quadratic_form",
    "quadratic_form_basis",
    "quadratic_form_support",
    "s_procedure",
    "solve",
    "sos_constraint",
    "sos_matrix_constraint",
    "sos_poly",
    "variables",
]
