from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import pytest
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from dolfinx.fem import petsc as fem_petsc

from fenics_triad import compat
from fenics_triad.fem.problem import TriadProblem
from fenics_triad.model.constitutive import TriadComposite


def _state(problem, amp=0.3):
    w = problem.w
    w.sub(0).interpolate(lambda x: np.vstack([amp * 0.2 * x[0] * x[1], amp * x[1] ** 2
                                              + 0.05 * np.sin(3 * x[0])]))
    w.sub(1).interpolate(lambda x: -0.2 * amp + 0.01 * x[0])
    w.x.scatter_forward()


def _problem(comm, scheme="implicit", measure="hencky", n=6):
    msh = dmesh.create_rectangle(comm, [[0, 0], [1, 1]], [n, n])
    return TriadProblem(msh, TriadComposite(plane=True), measure, scheme=scheme)


def _residual_numbers(problem):
    b = fem_petsc.assemble_vector(problem.residual)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    phi = fem.Function(problem.W)
    phi.sub(0).interpolate(lambda x: np.vstack([np.cos(x[0]), x[0] * x[1]]))
    phi.x.scatter_forward()
    action = problem.mesh.comm.allreduce(
        fem.assemble_scalar(compat.form(ufl.action(problem.R_internal, phi))), op=MPI.SUM)
    return b.norm(), action


def test_residual_same_on_any_partition():
    pw = _problem(MPI.COMM_WORLD)
    _state(pw)
    ps = _problem(MPI.COMM_SELF)
    _state(ps)
    nw, aw = _residual_numbers(pw)
    ns, as_ = _residual_numbers(ps)
    assert nw > 1e3
    assert nw == pytest.approx(ns, rel=1e-12)
    assert aw == pytest.approx(as_, rel=1e-12)


@pytest.mark.parametrize("scheme, measure", [("implicit", "hencky"), ("implicit", "small"),
                                             ("implex", "green")])
def test_consistent_tangent_matches_finite_differences(scheme, measure):
    p = _problem(MPI.COMM_WORLD, scheme, measure, n=4)
    _state(p, amp=0.45)  # beyond eps_sw and onto some damage branches
    p.update()
    p.advance() if scheme == "implex" else None  # IMPL-EX: damage fixed at kappa_old
    if scheme == "implex":
        p.extrapolate(0.0)
    A = fem_petsc.assemble_matrix(p.jacobian)
    A.assemble()
    d = p.w.copy()
    d.x.array[:] = np.random.default_rng(0).normal(size=d.x.array.size) * 1e-3
    d.x.scatter_forward()
    Jd = A.createVecLeft()
    A.mult(compat.petsc_vec(d), Jd)
    w0 = p.w.x.array.copy()
    h = 1e-6
    R = []
    for s in (1, -1):
        p.w.x.array[:] = w0 + s * h * d.x.array
        b = fem_petsc.assemble_vector(p.residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        R.append(b)
    R[0].axpy(-1.0, R[1])
    R[0].scale(1 / (2 * h))
    R[0].axpy(-1.0, Jd)
    assert R[0].norm() <= 1e-5 * Jd.norm()
