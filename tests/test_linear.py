"""The linear solves: the rigid-body modes, GMRES with multigrid against MUMPS' LU, the
LU taking over a Krylov solve that stops, and the gap-test curve with each solver."""

from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import pytest
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from dolfinx.fem import petsc as fem_petsc

from fenics_triad import compat
from fenics_triad.fem.linear import LinearSolver, rigid_body_modes
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest, run_scene

QUICK = Path(__file__).resolve().parents[1] / "demos" / "gap_test_quick.toml"


def _elastic_stiffness(dim):
    """Small-strain isotropic K of a 2D (u, e33) plane-stress or a 3D problem on the unit
    square / cube, without boundary conditions, and its space."""
    comm = MPI.COMM_WORLD
    if dim == 2:
        msh = dmesh.create_unit_square(comm, 6, 5)
        W = compat.mixed_space(msh, 1, 0)
        (u, e33), (v, f33) = ufl.split(ufl.TrialFunction(W)), ufl.split(ufl.TestFunction(W))
    else:
        msh = dmesh.create_unit_cube(comm, 3, 3, 2)
        W = compat.vector_space(msh, 1)
        u, v = ufl.TrialFunction(W), ufl.TestFunction(W)
        e33 = f33 = None

    def eps(w, e):
        g = ufl.sym(ufl.grad(w))
        if dim == 3:
            return g
        return ufl.as_matrix([[g[0, 0], g[0, 1], 0], [g[1, 0], g[1, 1], 0], [0, 0, e]])

    lam, mu = 1.0, 0.7
    E_u, E_v = eps(u, e33), eps(v, f33)
    a = (lam * ufl.tr(E_u) * ufl.tr(E_v) + 2 * mu * ufl.inner(E_u, E_v)) * ufl.dx
    A = fem_petsc.assemble_matrix(compat.form(a))
    A.assemble()
    return W, A


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_body_modes_carry_no_elastic_force(dim):
    """K m = 0 for each mode of an elastic K without supports (a wrong sign of a
    rotation strains the body), the modes are orthonormal and zero on e33 in 2D."""
    W, A = _elastic_stiffness(dim)
    modes = rigid_body_modes(W, A)
    assert len(modes) == (3 if dim == 2 else 6)
    y = A.createVecLeft()
    scale = A.norm(PETSc.NormType.FROBENIUS)
    for i, m in enumerate(modes):
        A.mult(m, y)
        assert y.norm() < 1e-12 * scale, i
        for j, n in enumerate(modes):
            assert m.dot(n) == pytest.approx(float(i == j), abs=1e-12)
    if dim == 2:
        n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
        e_dofs = np.asarray(W.sub(1).collapse()[1])
        e_dofs = e_dofs[e_dofs < n_owned]
        assert all(np.abs(m.array_r[e_dofs]).max(initial=0.0) == 0.0 for m in modes)


def _gap_test_stiffness():
    """The quick scene's K after a grip move, its Dirichlet rows set, and the problem's
    space."""
    gap_test = GapTest(load_scene(QUICK, ["loading.sigma_xx=384e3"]), MPI.COMM_WORLD)
    solver = gap_test.solver
    solver.set_grip_displacement(1e-3)
    assert solver._factorise()
    return gap_test, solver.A


def test_gamg_solves_as_mumps_and_the_lu_takes_over_when_it_stops():
    """GMRES with multigrid (the Schur split of u and e33) solves the quick scene's K to
    MUMPS' answer; with one iteration allowed it stops, and MUMPS' LU of the same K gives
    that answer, counted as a fallback."""
    gap_test, A = _gap_test_stiffness()
    b = A.createVecLeft()
    b.setRandom(PETSc.Random().create(MPI.COMM_WORLD))
    x_lu, x = b.duplicate(), b.duplicate()
    direct = LinearSolver("mumps", gap_test.problem.W, A)
    assert direct.set_operator() and direct.solve(b, x_lu)
    for max_it, fallbacks in ((300, 0), (1, 1)):
        gamg = LinearSolver("gamg", gap_test.problem.W, A, max_it=max_it)
        assert gamg.set_operator() and gamg.solve(b, x)
        assert gamg.n_fallbacks == fallbacks
        x.axpy(-1.0, x_lu)
        assert x.norm() < 1e-8 * x_lu.norm(), max_it
        assert (gamg.krylov_iterations > 1) == (max_it > 1)
        gamg.destroy()
    direct.destroy()
    gap_test.solver.destroy()


def _matrix(rows):
    """A serial AIJ matrix of the given dense rows, every entry stored (a zero pivot is a
    stored zero)."""
    rows = np.asarray(rows, dtype=float)
    A = PETSc.Mat().createAIJ(rows.shape, comm=MPI.COMM_SELF)
    A.setUp()
    for i, row in enumerate(rows):
        A.setValues([i], np.arange(row.size, dtype=PETSc.IntType), row)
    A.assemble()
    return A


@pytest.mark.serial
def test_petsc_lu_solves_as_mumps_and_mumps_takes_over_a_bad_pivot():
    """PETSc's own LU (no pivoting) gives MUMPS' answer on the quick scene's K without a
    fallback; on a K with a zero pivot (its factorisation fails) and on one with tiny
    pivots (the unpivoted LU loses the answer: the residual check) MUMPS' LU solves it,
    counted; the next K is PETSc's again."""
    gap_test, K = _gap_test_stiffness()
    W = gap_test.problem.W
    b = K.createVecLeft()
    b.setRandom(PETSc.Random().create(MPI.COMM_WORLD))
    x_lu, x = b.duplicate(), b.duplicate()
    direct, own = LinearSolver("mumps", W, K), LinearSolver("petsc", W, K)
    assert direct.set_operator() and direct.solve(b, x_lu)
    assert own.set_operator() and own.solve(b, x) and own.n_fallbacks == 0
    x.axpy(-1.0, x_lu)
    assert x.norm() < 1e-10 * x_lu.norm()
    for fallbacks, rows in ((1, [[0, 1, 0], [1, 0, 0], [0, 0, 2]]),
                            (2, [[1e-12, 1, 0], [1, 1e-12, 0], [0, 0, 2]])):
        A = _matrix(rows)
        solver = LinearSolver("petsc", W, A)
        solver.n_fallbacks = fallbacks - 1  # the count goes on from the last case
        c, y = A.createVecs()
        c.array[:] = [1.0, 2.0, 3.0]
        assert solver.set_operator() and solver.solve(c, y)
        assert solver.n_fallbacks == fallbacks
        exact = np.linalg.solve(np.asarray(rows, dtype=float), c.array)
        assert np.allclose(y.array, exact, rtol=1e-12, atol=0), (rows, y.array)
        # a well-pivoted K after it is PETSc's LU's again: no fallback
        A.setValues([0, 1], [0, 1], [[2.0, 1.0], [1.0, 2.0]])
        A.assemble()
        assert solver.set_operator() and solver.solve(c, y)
        assert solver.n_fallbacks == fallbacks
        assert np.allclose(y.array, [0.0, 1.0, 1.5], rtol=1e-12)
        solver.destroy()
        A.destroy()
    for o in (direct, own, b, x, x_lu):
        o.destroy()
    gap_test.solver.destroy()


def test_gamg_solves_as_mumps_in_3d():
    """The 3D multigrid (six rigid-body modes) on a clamped elastic cube: MUMPS' answer
    without a fallback."""
    W, A = _elastic_stiffness(3)
    msh = W.mesh
    facets = dmesh.locate_entities_boundary(msh, 2, lambda x: np.isclose(x[2], 0.0))
    bc = fem.dirichletbc(np.zeros(3, dtype=compat.ScalarType),
                         fem.locate_dofs_topological(W, 2, facets), W)
    rows = np.asarray(bc.dof_indices()[0] if hasattr(bc, "dof_indices") else bc.dof_indices,
                      dtype=PETSc.IntType)
    rows = rows[rows < W.dofmap.index_map.size_local * 3]
    A.zeroRowsColumnsLocal(rows, diag=1.0)
    b = A.createVecLeft()
    b.set(1.0)
    x_lu, x = b.duplicate(), b.duplicate()
    direct, gamg = LinearSolver("mumps", W, A), LinearSolver("gamg", W, A)
    assert direct.set_operator() and direct.solve(b, x_lu)
    assert gamg.set_operator() and gamg.solve(b, x)
    assert gamg.n_fallbacks == 0 and gamg.krylov_iterations > 1
    x.axpy(-1.0, x_lu)
    assert x.norm() < 1e-8 * x_lu.norm()
    direct.destroy()
    gamg.destroy()


def test_gamg_gives_the_mumps_curve(shared_tmp):
    """solver.linear_solver = "gamg" gives the quick scene's MUMPS curve at 872 kPa to
    Newton's tolerance, serial and on 2 ranks."""
    out = shared_tmp("gamg")
    side = "loading.sigma_xx=872e3"
    gamg = run_scene(load_scene(QUICK, [side, 'solver.linear_solver="gamg"']), out / "gamg")
    mumps = run_scene(load_scene(QUICK, [side]), out / "mumps")
    assert gamg["completed"] and mumps["completed"]
    assert gamg["linear_solver"] == "gamg" and mumps["n_lu_fallbacks"] == 0
    assert gamg["n_steps"] == mumps["n_steps"]
    for key in ("P_max_N", "G_f_J_m2", "W_J"):
        assert gamg[key] == pytest.approx(mumps[key], rel=1e-5), key
