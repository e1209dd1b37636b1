"""Time per Newton iteration: the full triad model against plain neo-Hookean.

Both on the same gap-test mesh and the same mixed space (P1 u, DG0 e33, plane stress),
measured in one run; the full model's forms are those at a fixed history (the staggered
scheme's and IMPL-EX's), whatever scheme the scene sets. One iteration = assemble the
Jacobian and residual, factorise with MUMPS and solve. Prints one JSON object; the
figure is ``ratio`` (full / neo-Hookean). On one rank ``petsc_lu`` has both again with
PETSc's own LU (``solver.linear_solver``).

Under dissipation control (the implicit scheme) an iteration assembles the implicit
forms, which carry the damage laws' derivatives where damage can grow, and the release D
(a scalar) and its gradient h = dD/dw. Each solve freezes the cells where no damage can
grow: there the forms carry the stress at kappa_n alone and no release. ``implicit``
times the Jacobian, residual, D and h with every cell active and with every cell frozen,
the two ends of a curve's range; ``dissipation_iteration_s`` is the iteration with every
cell active (its Jacobian and residual, one D and one h, the same LU).

    python benchmarks/iteration_cost.py [SCENE] [--iterations N]
    mpirun -n 2 python benchmarks/iteration_cost.py
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc

from fenics_triad import compat
from fenics_triad.fem.linear import LinearSolver
from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest
from fenics_triad.model.kinematics import deformation_gradient

ROOT = Path(__file__).resolve().parents[1]
DISSIPATION = ['solver.scheme="implicit"', 'solver.control="dissipation"']
# the full model's forms at a fixed history, as the staggered scheme and IMPL-EX assemble
# them, whatever the scene's scheme (the ratio's reference since it was first measured)
FIXED_HISTORY = ['solver.scheme="staggered"', 'solver.control="crack_opening"']


def neo_hookean_forms(W, mu=0.5e6, lmbda=25e6, quadrature_degree=1):
    """Compressible neo-Hookean plane stress on W = (u, e33), F_33 = exp(e33)."""
    w = fem.Function(W)
    u, e33 = ufl.split(w)
    F = deformation_gradient(u, e33, "hencky")
    J = ufl.det(F)
    psi = mu / 2 * (ufl.tr(F.T * F) - 3) - mu * ufl.ln(J) + lmbda / 2 * ufl.ln(J) ** 2
    dx = ufl.Measure("dx", metadata={"quadrature_degree": quadrature_degree})
    R = ufl.derivative(psi * dx(domain=W.mesh), w, ufl.TestFunction(W))
    Jac = ufl.derivative(R, w, ufl.TrialFunction(W))
    return w, compat.form(R), compat.form(Jac)


def time_iterations(w, residual, jacobian, n, stretch=0.02, phases=False, lu="mumps"):
    """Mean wall time of n iterations at a uniformly stretched state (no BCs: a tiny
    shift keeps the LU non-singular). With ``phases``: a dict of the mean seconds of
    Jacobian assembly, residual assembly and LU factorise + solve, and their total."""
    w.sub(0).interpolate(lambda x: np.vstack([0 * x[0], stretch * x[1]]))
    w.x.scatter_forward()
    A = fem_petsc.create_matrix(jacobian)
    b = fem_petsc.create_vector(residual)
    x = b.duplicate()
    linear = LinearSolver(lu, w.function_space, A)  # as BorderedNewton solves
    times = []
    for _ in range(n + 1):
        t0 = time.perf_counter()
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, jacobian)
        A.assemble()
        A.shift(1e-6 * A.norm(PETSc.NormType.INFINITY))
        t1 = time.perf_counter()
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, residual)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        t2 = time.perf_counter()
        if not (linear.set_operator() and linear.solve(b, x)):
            raise RuntimeError("the LU failed")
        t3 = time.perf_counter()
        times.append((t1 - t0, t2 - t1, t3 - t2))
    for o in (A, b, x, linear):
        o.destroy()
    jac, res, lu = np.mean(times[1:], axis=0)  # the first includes symbolic set-up
    out = dict(jacobian_s=float(jac), residual_s=float(res), lu_s=float(lu),
               total_s=float(jac + res + lu))
    return out if phases else out["total_s"]


def time_release(problem, n) -> dict:
    """Mean wall times of assembling the release D and its gradient h at the problem's
    state."""
    h = fem_petsc.create_vector(problem.release_gradient)
    times = []
    for _ in range(n + 1):
        t0 = time.perf_counter()
        problem.mesh.comm.allreduce(fem.assemble_scalar(problem.release_form), op=MPI.SUM)
        t1 = time.perf_counter()
        with h.localForm() as hl:
            hl.set(0.0)
        fem_petsc.assemble_vector(h, problem.release_gradient)
        h.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        times.append((t1 - t0, time.perf_counter() - t1))
    h.destroy()
    value, gradient = np.mean(times[1:], axis=0)
    return dict(release_s=float(value), release_gradient_s=float(gradient))


def time_implicit(problem, n) -> dict:
    """The implicit forms' phases (time_iterations) and D and h, with every cell active and
    with every cell frozen (history at rest, the uniform stretch of time_iterations)."""
    out = {}
    for name, active in (("active", True), ("frozen", False)):
        problem.set_active_cells(np.full(problem.active_cells().size, active))
        problem.free_history()
        out[name] = dict(time_iterations(problem.w, problem.residual, problem.jacobian, n,
                                         phases=True), **time_release(problem, n))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=str(ROOT / "demos" / "gap_test.toml"))
    ap.add_argument("--iterations", type=int, default=30)
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    t0 = time.perf_counter()
    gap_test = GapTest(load_scene(a.scene, FIXED_HISTORY), comm)
    t_build_full = time.perf_counter() - t0
    p = gap_test.problem
    t0 = time.perf_counter()
    w_nh, R_nh, J_nh = neo_hookean_forms(p.W)
    t_build_nh = time.perf_counter() - t0
    full = time_iterations(p.w, p.residual, p.jacobian, a.iterations, phases=True)
    nh = time_iterations(w_nh, R_nh, J_nh, a.iterations, phases=True)
    t_full, t_nh = full["total_s"], nh["total_s"]
    petsc_lu = None
    if comm.size == 1:  # solver.linear_solver = "petsc", PETSc's own LU
        petsc_lu = dict(full=time_iterations(p.w, p.residual, p.jacobian, a.iterations,
                                             phases=True, lu="petsc"),
                        neo_hookean=time_iterations(w_nh, R_nh, J_nh, a.iterations,
                                                    phases=True, lu="petsc"))
    gap_test.solver.destroy()
    # the same model built for dissipation control: the implicit forms and the release
    dissipation = GapTest(load_scene(a.scene, DISSIPATION), comm)
    implicit = time_implicit(dissipation.problem, a.iterations)
    dissipation.solver.destroy()
    act = implicit["active"]
    peak = comm.allreduce(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, op=MPI.MAX)
    out = dict(ratio=t_full / t_nh, seconds_per_iteration_full=t_full,
               seconds_per_iteration_neo_hookean=t_nh, n_dofs=gap_test.n_dofs, ranks=comm.size,
               iterations=a.iterations, phases_full=full, phases_neo_hookean=nh,
               implicit=implicit, petsc_lu=petsc_lu,
               dissipation_iteration_s=act["total_s"] + act["release_s"]
               + act["release_gradient_s"],
               build_s_full=t_build_full,
               build_s_neo_hookean=t_build_nh, peak_rss_MiB=peak / 1024,
               scene=str(a.scene))
    if comm.rank == 0:
        print(json.dumps(dict(out, run=run_info(comm))))


if __name__ == "__main__":
    main()
