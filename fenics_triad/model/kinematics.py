"""Strain measures H(F) as UFL: small, Green-Lagrange and Hencky (logarithmic).

In 2D the thickness strain is a hypothesis (THICKNESS): in plane stress (the default)
the unknowns are the in-plane displacement and the out-of-plane component e33 of the
strain measure itself (chosen by the solve so that T_33 = 0), and F is block diagonal
with F_33 = lambda_3(e33); in plane strain F_33 = 1; incompressible, F_33 = 1 / det F_2D
(the sheet keeps its volume). The residual is the work-conjugate form integral
T : D_w H[dw] dx for every measure (ufl.derivative of H), so one code path serves
small, Green-Lagrange and Hencky strain.
"""

from __future__ import annotations

import ufl

__all__ = ["MEASURES", "THICKNESS", "deformation_gradient", "log_spd_2x2", "strain",
           "stretch_from_e33"]

MEASURES = ("small", "green", "hencky")
#: 2D hypotheses of the thickness strain
THICKNESS = ("plane_stress", "plane_strain", "incompressible")

#: Below this y = 1 - det C / m^2 the series of g(y) is used (error < 1e-17).
_Y_SERIES = 1e-3


def stretch_from_e33(e33, measure: str):
    """lambda_3 such that the measure's 33 component is e33 (F_33 for plane stress)."""
    if measure == "small":
        return 1 + e33
    if measure == "green":
        return ufl.sqrt(1 + 2 * e33)
    return ufl.exp(e33)


def deformation_gradient(u, e33=None, measure: str = "hencky",
                         thickness: str = "plane_stress"):
    """F = I + grad u as a 3 x 3 tensor; in 2D F_33 by the ``thickness`` hypothesis:
    lambda_3(e33) (plane stress), 1 (plane strain) or 1 / det F_2D (incompressible)."""
    gdim = u.ufl_shape[0]
    if gdim == 3:
        return ufl.Identity(3) + ufl.grad(u)
    if thickness not in THICKNESS:
        raise ValueError(f"thickness: expected one of {THICKNESS}, got {thickness!r}")
    G = ufl.grad(u)
    if thickness == "plane_stress":
        lam3 = stretch_from_e33(e33, measure)
    elif thickness == "plane_strain":
        lam3 = 1.0
    else:
        lam3 = 1 / ((1 + G[0, 0]) * (1 + G[1, 1]) - G[0, 1] * G[1, 0])
    return ufl.as_matrix(
        [[1 + G[0, 0], G[0, 1], 0], [G[1, 0], 1 + G[1, 1], 0], [0, 0, lam3]]
    )


def _g(y):
    """g(y) = atanh(sqrt y) / sqrt y, its series 1 + y/3 + y^2/5 + ... near y = 0."""
    series = 1 + y / 3 + y**2 / 5 + y**3 / 7 + y**4 / 9
    ys = ufl.max_value(y, _Y_SERIES)
    s = ufl.sqrt(ys)
    exact = 0.5 * ufl.ln((1 + s) / (1 - s)) / s
    return ufl.conditional(ufl.lt(y, _Y_SERIES), series, exact)


def log_spd_2x2(C):
    """ln C for a 2 x 2 SPD tensor without eigenvectors.

    With m = tr C / 2 and y = 1 - det C / m^2: ln C = (ln(det C)/2 - g) I + (g/m) C.
    Every term is a smooth function of the invariants, so UFL differentiates it and
    the derivative at C = I is finite.
    """
    m = ufl.tr(C) / 2
    detC = ufl.det(C)
    y = ufl.max_value(1 - detC / m**2, 0.0)
    g = _g(y)
    return (0.5 * ufl.ln(detC) - g) * ufl.Identity(2) + (g / m) * C


def strain(F, measure: str = "hencky", plane: bool = True):
    """The strain measure H(F) (3 x 3 UFL tensor).

    Args:
        F: deformation gradient, 3 x 3 (block diagonal when ``plane``).
        measure: "small" (sym(F) - I), "green" ((C - I)/2) or "hencky" (ln(C)/2).
        plane: F is block diagonal (2D plane stress); Hencky then needs no eigenvalues.
    """
    if measure == "small":
        return ufl.sym(F) - ufl.Identity(3)
    C = F.T * F
    if measure == "green":
        return 0.5 * (C - ufl.Identity(3))
    if measure != "hencky":
        raise ValueError(f"strain measure: expected one of {MEASURES}, got {measure!r}")
    if not plane:
        return _hencky_3d(C)
    C2 = ufl.as_matrix([[C[0, 0], C[0, 1]], [C[1, 0], C[1, 1]]])
    L2 = log_spd_2x2(C2)
    return 0.5 * ufl.as_matrix(
        [[L2[0, 0], L2[0, 1], 0], [L2[1, 0], L2[1, 1], 0], [0, 0, ufl.ln(C[2, 2])]]
    )


def _hencky_3d(C):
    """ln(C)/2 for a 3 x 3 SPD tensor by Newton interpolation on the eigenvalues.

    ln C = f[l1] I + f[l1,l2] (C - l1 I) + f[l1,l2,l3] (C - l1 I)(C - l2 I).

    Newton's divided differences of ln on the eigenvalues (Cayley-Hamilton), each a
    conditional that falls back to its confluent limit when eigenvalues coincide, so C = I
    and repeated eigenvalues are finite with finite derivatives.
    """
    l1, l2, l3 = eigenvalues_sym3(C)
    I = ufl.Identity(3)
    d1 = _dd1(l1, l2)
    d2 = _dd2(l1, l2, l3)
    return 0.5 * (ufl.ln(l1) * I + d1 * (C - l1 * I) + d2 * (C - l1 * I) * (C - l2 * I))


_DD_TOL = 1e-5


def _dd1(a, b):
    """ln[a, b] = (ln a - ln b)/(a - b), -> 2/(a + b) as b -> a (error O(tol^2))."""
    close = ufl.lt(abs(a - b), _DD_TOL * (a + b))
    den = ufl.conditional(close, 1.0, a - b)
    return ufl.conditional(close, 2 / (a + b), (ufl.ln(a) - ufl.ln(b)) / den)


def _dd2(a, b, c):
    """ln[a, b, c], -> -1/(2 x^2) at a = b = c, symmetric limits elsewhere."""
    close = ufl.lt(abs(a - c), _DD_TOL * (a + c))
    den = ufl.conditional(close, 1.0, a - c)
    exact = (_dd1(a, b) - _dd1(b, c)) / den
    # a ~ c: derivative of ln[., b] at x = (a + c)/2
    x = (a + c) / 2
    close_b = ufl.lt(abs(x - b), _DD_TOL * (x + b))
    den_b = ufl.conditional(close_b, 1.0, x - b)
    limit = ufl.conditional(close_b, -1 / (2 * x**2), (1 / x - _dd1(x, b)) / den_b)
    return ufl.conditional(close, limit, exact)


def eigenvalues_sym3(A):
    """Eigenvalues l1 >= l2 >= l3 of a symmetric 3 x 3 tensor (trigonometric closed form).

    A tiny shift under the square root keeps the derivative finite at A = q I
    (dolfiny's ``eigenstate3`` uses the same guard).
    """
    I = ufl.Identity(3)
    q = ufl.tr(A) / 3
    B = A - q * I
    p = ufl.sqrt(ufl.inner(B, B) / 6 + 1e-24)
    r = ufl.det(B / p) / 2
    r = ufl.max_value(ufl.min_value(r, 1 - 1e-14), -1 + 1e-14)
    phi = ufl.acos(r) / 3
    l1 = q + 2 * p * ufl.cos(phi)
    l3 = q + 2 * p * ufl.cos(phi + 2 * ufl.pi / 3)
    return l1, 3 * q - l1 - l3, l3
