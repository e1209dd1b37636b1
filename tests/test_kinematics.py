import numpy as np
import pytest
import scipy.linalg
import ufl
from ufl_eval import constant, evaluate

from fenics_triad.model.kinematics import eigenvalues_sym3, strain


def _random_F(rng, plane):
    F = np.eye(3) + rng.normal(scale=0.4, size=(3, 3))
    if plane:
        F[:2, 2] = F[2, :2] = 0
        F[2, 2] = abs(F[2, 2]) + 0.3
    if np.linalg.det(F) < 0.2:
        F[0] *= -1 if np.linalg.det(F) < 0 else 1
        F += np.eye(3)
    return F


@pytest.mark.parametrize("plane", [True, False])
def test_hencky_matches_logm(plane):
    rng = np.random.default_rng(3)
    F = constant(np.eye(3))
    H = strain(F, "hencky", plane=plane)
    from fenics_triad import compat

    ex = compat.expression(H, np.array([[1 / 3, 1 / 3]]))
    from ufl_eval import _MESH

    for _ in range(20):
        Fv = _random_F(rng, plane)
        F.value[:] = Fv
        got = compat.eval_expression(ex, _MESH, [0])[0].reshape(3, 3)
        ref = 0.5 * scipy.linalg.logm(Fv.T @ Fv).real
        np.testing.assert_allclose(got, ref, atol=1e-9 * max(1, np.abs(ref).max()))


def test_hencky_near_identity_and_repeated_eigenvalues():
    # C = diag(a, a, b) and C = I + tiny: the limits of the divided differences
    for Fv in (np.diag([1.3, 1.3, 0.9]), np.eye(3) + 1e-7 * np.diag([1, 2, 3]),
               np.diag([1.1, 1.1, 1.1])):
        F = constant(Fv)
        got = evaluate(strain(F, "hencky", plane=False))
        np.testing.assert_allclose(got, np.diag(np.log(np.diag(Fv))), atol=1e-10)


@pytest.mark.parametrize("measure", ["small", "green", "hencky"])
@pytest.mark.parametrize("plane", [True, False])
def test_tangent_at_zero_strain_is_finite_and_symmetric_gradient(measure, plane):
    F = ufl.variable(constant(np.eye(3)))
    dH = evaluate(ufl.diff(strain(F, measure, plane=plane), F))
    ref = 0.5 * (np.einsum("ik,jl->ijkl", np.eye(3), np.eye(3))
                 + np.einsum("il,jk->ijkl", np.eye(3), np.eye(3)))
    assert np.all(np.isfinite(dH))
    if plane:  # F is block diagonal there: only the in-plane block and 33 are used
        np.testing.assert_allclose(dH[:2, :2, :2, :2], ref[:2, :2, :2, :2], atol=1e-8)
        assert dH[2, 2, 2, 2] == pytest.approx(1.0, abs=1e-8)
    else:
        np.testing.assert_allclose(dH, ref, atol=1e-8)


def test_eigenvalues_sym3():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(3, 3))
    A = A + A.T
    got = [evaluate(x) for x in eigenvalues_sym3(constant(A))]
    np.testing.assert_allclose(sorted(got, reverse=True), np.linalg.eigvalsh(A)[::-1],
                               atol=1e-12)
