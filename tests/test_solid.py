"""The 3D specimen: a uniform strain in the solid's forms is the material point's, a thin
solid sheet is the plane-stress sheet, and the 3D quick scene's curve."""

import csv
import json
import os
import subprocess
import sys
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
from fenics_triad.fem.problem import TriadProblem
from fenics_triad.fem.solver import BorderedNewton
from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects, TriadComposite

ROOT = Path(__file__).resolve().parents[1]
QUICK_3D = ROOT / "demos" / "gap_test_3d_quick.toml"
CLI = [sys.executable, "-m", "fenics_triad.cli"]


def _curve(path, column="force_N"):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r["displacement_m"]), float(r[column])] for r in rows])

#: a general deformation gradient: shear in every plane, out-of-plane stretch, far
#: enough in y for some triads to be partly damaged
G = np.array([[0.05, 0.03, 0.02], [0.01, 0.30, -0.02], [0.015, 0.01, -0.08]])


def _hencky(F):
    lam, Q = np.linalg.eigh(F.T @ F)
    return 0.5 * (Q * np.log(lam)) @ Q.T


def test_uniform_strain_in_the_solid_is_the_material_point():
    """u = G X on a box of tetrahedra: the internal virtual work the solver assembles, for
    each of the nine affine virtual displacements dF X, equals V T : dH[dF] with T the
    material point's (full 3D point: every triad's out-of-plane components) at the
    damage of this strain, and the box is in equilibrium at its inner nodes."""
    comm = MPI.COMM_WORLD
    msh = dmesh.create_box(comm, [[0, 0, 0], [1, 1, 1]], [3, 3, 3])
    p = TriadProblem(msh, TriadComposite(plane=False), "hencky", scheme="implex")
    p.w.interpolate(lambda x: G @ x)
    p.w.x.scatter_forward()
    p.update()  # the history of this strain, reached monotonically from a virgin one
    p.advance()
    p.extrapolate(0.0)
    b = fem_petsc.assemble_vector(p.residual)  # (the forms' damage follows the history)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    F = np.eye(3) + G
    H = _hencky(F)
    point = mp.evaluate(H[None], plane=False)
    assert 0.3 < point.omega_yarn[0].max() < 0.9
    T = point.stress[0]
    phi = fem.Function(p.W)
    for j in range(3):
        for k in range(3):
            dF = np.zeros((3, 3))
            dF[j, k] = 1.0
            phi.interpolate(lambda x, dF=dF: dF @ x)
            phi.x.scatter_forward()
            work = comm.allreduce(fem.assemble_scalar(
                compat.form(ufl.action(p.R_internal, phi))), op=MPI.SUM)
            h = 1e-6
            dH = (_hencky(F + h * dF) - _hencky(F - h * dF)) / (2 * h)
            expected = float(np.sum(T * dH))
            assert work == pytest.approx(expected, rel=1e-6, abs=1e-9 * np.abs(T).max())
    x = p.W.tabulate_dof_coordinates()[: p.W.dofmap.index_map.size_local]
    inner = np.all((x > 1e-9) & (x < 1 - 1e-9), axis=1)
    r = b.array_r.reshape(-1, 3)[inner]
    total = comm.allreduce(float(np.abs(b.array_r).max()), op=MPI.MAX)
    assert comm.allreduce(float(np.abs(r).max()) if r.size else 0.0, op=MPI.MAX) \
        < 1e-10 * total
    b.destroy()


def _plate_force(dim, layers, stretch, width=0.01, length=0.02, thickness=5e-4, n=(12, 24)):
    """Grip force (N) on a plate clamped at y = 0 and y = length, the top grip moved by
    stretch * length in y, all damage off; the triad composite's elastic law, P2."""
    comm = MPI.COMM_WORLD
    if dim == 2:
        msh = dmesh.create_rectangle(comm, [np.zeros(2), np.array([width, length])], list(n))
    else:
        msh = dmesh.create_box(comm, [np.zeros(3), np.array([width, length, thickness])],
                               [*n, layers])
    model = TriadComposite(effects=Effects(False, False, False, False), plane=dim == 2)
    p = TriadProblem(msh, model, "hencky", degree=2, quadrature_degree=2, scheme="implex")
    V = p.displacement_space()
    fdim = dim - 1
    bcs, grip = [], None
    for y in (0.0, length):
        facets = dmesh.locate_entities_boundary(msh, fdim, lambda x, y=y: np.isclose(x[1], y))
        for i in range(dim):
            dofs = fem.locate_dofs_topological(V.sub(i), fdim, facets)
            bcs.append(fem.dirichletbc(compat.ScalarType(0.0), dofs, V.sub(i)))
            if i == 1 and y == length:
                grip = dofs
    solver = BorderedNewton(p, bcs, grip, None, rtol=1e-10, atol=1e-12)
    for k in (1, 2):
        res = solver.solve(0.5 * k * stretch * length, "grip")
        assert res.converged, res.reason
    return solver.reaction() * (thickness if dim == 2 else 1.0)


def test_thin_solid_plate_is_the_plane_stress_sheet():
    """A clamped plate 20 t wide under a 4% in-plane stretch: the 3D solid's grip force
    equals the plane-stress sheet's (e33 solved from sigma_33 = 0) to 1%, and a second
    layer of cells through the thickness changes it by less than 0.1%. The gap is the
    tetrahedra's in-plane discretisation: 1.3%, 0.7%, 0.5% on 6x12, 12x24, 24x48 cells,
    where the sheet has converged to 0.02% and halving t changes it by 0.03%."""
    sheet = _plate_force(2, 0, 0.04)
    one, two = (_plate_force(3, m, 0.04) for m in (1, 2))
    assert sheet > 0
    assert abs(two / one - 1) < 1e-3
    assert abs(two / sheet - 1) < 1e-2


@pytest.mark.serial
def test_the_solid_specimen_on_two_ranks_and_with_multigrid(tmp_path):
    """The 3D quick scene (P1 here, to keep the test short: the properties are the
    partition's and the solver's, not the element's) to separation: 2 ranks give the
    serial curve to 1e-6, GMRES with algebraic multigrid the direct solver's to Newton's
    tolerance; and the symmetric half (the default) is the whole thickness with its
    mid-plane free before anything can buckle or the matrix damages: forces to 0.5%."""
    import shutil
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    base = CLI + ["run", str(QUICK_3D), "--quiet", "--set", "model.degree=1",
                  "--set", "model.quadrature_degree=1"]
    mpirun = [shutil.which("mpirun"), "-n", "2", "--oversubscribe"]
    runs = {"s": ([], []), "p": (mpirun, []), "g": ([], ["solver.linear_solver=gamg"]),
            "f": ([], ["model.out_of_plane=free", "solver.max_steps=10"])}
    for name, (prefix, sets) in runs.items():
        extra = [a for k in sets for a in ("--set", k)]
        r = subprocess.run(prefix + base + extra + ["--out", str(tmp_path / name)], env=env,
                           capture_output=True, text=True, timeout=900)
        assert r.returncode == (3 if name == "f" else 0), r.stderr[-2000:]
    a, b, g, f = (_curve(tmp_path / n / "curve.csv") for n in runs)
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["completed"] and summary["stop_reason"] == "separation"
    assert a.shape == b.shape == g.shape
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    np.testing.assert_allclose(g, a, rtol=1e-4, atol=1e-4 * np.abs(a).max())
    # before the matrix damages (the meshes and the step sequences differ, and IMPL-EX's
    # first-order error with them, once it does)
    intact = f[_curve(tmp_path / "f" / "curve.csv", "max_omega_matrix")[:, 1] == 0]
    assert len(intact) >= 5 and intact[-1, 1] > 0.3 * summary["P_max_N"]
    rising = a[: np.argmax(np.diff(a[:, 0]) <= 0) + 1]  # the rows before any snap-back
    force_at = np.interp(intact[:, 0], rising[:, 0], rising[:, 1])
    np.testing.assert_allclose(intact[:, 1], force_at, rtol=5e-3)
