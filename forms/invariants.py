"""Kinematics in UFL: deformation gradient, invariants and their isochoric forms.

All functions take a UFL 3x3 deformation gradient ``F`` (dimensionless), a literal
``ufl.as_matrix`` of numbers as well as ``I + grad(u)`` on a mesh.

    C = F^T F,  J = det F,  I1 = tr C,  I1b = J^(-2/3) I1,
    I4 = N.C.N (fibre invariant, N a unit reference fibre),  I4b = J^(-2/3) I4.
"""

from __future__ import annotations

import ufl


def right_cauchy_green(F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """Return C = F^T F."""
    return F.T * F


def jacobian(F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """Return J = det F (volume ratio)."""
    return ufl.det(F)


def isochoric_I1(F: ufl.core.expr.Expr) -> ufl.core.expr.Expr:
    """Return I1b = J^(-2/3) tr(F^T F), the first invariant of the isochoric C."""
    return jacobian(F) ** (-2.0 / 3.0) * ufl.tr(right_cauchy_green(F))


def fibre_invariant(
    F: ufl.core.expr.Expr, N: ufl.core.expr.Expr, isochoric: bool = True
) -> ufl.core.expr.Expr:
    """Return I4 = N.C.N (squared fibre stretch), or J^(-2/3) N.C.N when ``isochoric``."""
    I4 = ufl.dot(N, right_cauchy_green(F) * N)
    return jacobian(F) ** (-2.0 / 3.0) * I4 if isochoric else I4
