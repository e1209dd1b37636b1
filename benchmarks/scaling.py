"""Cost per Newton iteration of the full model against the dofs, in 2D and in 3D.

    python benchmarks/scaling.py [--sizes 2e-3,1e-3,6e-4,4e-4,2.8e-4,2e-4] [--iterations N]
    mpirun -n 2 python benchmarks/scaling.py --sizes 4e-4     # 1 vs 2 ranks at >= 50k dofs
    python benchmarks/scaling.py --dim 3 [--cells 20,40,80,120,160,230] [--linear-solver gamg]

2D: the reference specimen meshed uniformly at each element size h (band and far field);
an iteration is the assembly, MUMPS' factorisation and solve (as in iteration_cost.py).

3D: a plate of the reference specimen's width, height and thickness (no notch) of
n x n x n_z cells, each split into six tetrahedra (n_z = max(2, round(n H0 / W)), so
cells stay about cubic), clamped at y = 0 and at y = L, at a uniform 2% stretch in y, with
the full model's forms at a fixed history (IMPL-EX's). An iteration is the Jacobian, the
residual and the solve with ``--linear-solver`` (gamg: GMRES with multigrid and the six
rigid-body modes, to 1e-10 of the residual; mumps: the LU).

Prints one JSON object: for each size the dofs, seconds per iteration and its phases, and
the growth exponent p of t ~ dofs^p fitted over the sizes (p = 1: linear).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

from fenics_triad import compat
from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest

ROOT = Path(__file__).resolve().parents[1]


def plate_3d(scene, n: int, comm):
    """The 3D plate of ``n`` x ``n`` x n_z cells and its (problem, Dirichlet conditions)."""
    from dolfinx import fem
    from dolfinx import mesh as dmesh

    from fenics_triad.fem.problem import TriadProblem
    from fenics_triad.gaptest.specimen import effects_of, scene_parameters
    from fenics_triad.model.constitutive import TriadComposite
    from fenics_triad.model.knit import plain_jersey

    g = scene.geometry
    nz = max(2, round(n * g.thickness / g.width))
    msh = dmesh.create_box(comm, [np.zeros(3), np.array([g.width, g.height, g.thickness])],
                           [n, n, nz], dmesh.CellType.tetrahedron)
    model = TriadComposite(scene_parameters(scene), plain_jersey(g.stitch_width,
                                                                 g.stitch_height),
                           effects_of(scene), plane=False)
    problem = TriadProblem(msh, model, scene.model.strain, scene.model.degree,
                           scene.model.quadrature_degree, "implex", None,
                           scene.solver.damage_cap)
    W = problem.W
    facets = dmesh.locate_entities_boundary(
        msh, 2, lambda x: np.isclose(x[1], 0.0) | np.isclose(x[1], g.height))
    zero = np.zeros(3, dtype=compat.ScalarType)
    bcs = [fem.dirichletbc(zero, fem.locate_dofs_topological(W, 2, facets), W)]
    return problem, bcs


def time_iterations_3d(problem, bcs, n: int, kind: str, stretch: float = 0.02) -> dict:
    """Mean seconds of the Jacobian, the residual and the solve over n iterations at a
    uniform stretch, the Dirichlet rows set (the first, with the symbolic set-up, left
    out), and the Krylov iterations and LU fallbacks of those n."""
    from dolfinx.fem import petsc as fem_petsc

    from fenics_triad.fem.linear import LinearSolver

    w = problem.w
    w.interpolate(lambda x: np.vstack([0 * x[0], stretch * x[1], 0 * x[2]]))
    w.x.scatter_forward()
    A = fem_petsc.create_matrix(problem.jacobian)
    b = fem_petsc.create_vector(problem.residual)
    x, rhs = b.duplicate(), b.duplicate()
    # at a uniform stretch the residual is round-off: solve for a load on the free rows
    rhs.set(1.0)
    fem_petsc.set_bc(rhs, bcs)
    linear = LinearSolver(kind, problem.W, A)
    times, counts = [], []
    for _ in range(n + 1):
        t0 = time.perf_counter()
        A.zeroEntries()
        fem_petsc.assemble_matrix(A, problem.jacobian, bcs=bcs)
        A.assemble()
        t1 = time.perf_counter()
        problem.assemble_residual(b)
        fem_petsc.set_bc(b, bcs)
        t2 = time.perf_counter()
        before = (linear.krylov_iterations, linear.n_fallbacks)
        if not (linear.set_operator() and linear.solve(rhs, x)):
            raise RuntimeError("the linear solve failed")
        t3 = time.perf_counter()
        times.append((t1 - t0, t2 - t1, t3 - t2))
        counts.append((linear.krylov_iterations - before[0], linear.n_fallbacks - before[1]))
    linear.destroy()
    for o in (A, b, x, rhs):
        o.destroy()
    jac, res, sol = np.mean(times[1:], axis=0)
    its, falls = np.sum(counts[1:], axis=0)
    return dict(jacobian_s=float(jac), residual_s=float(res), solve_s=float(sol),
                total_s=float(jac + res + sol), krylov_iterations=int(its) / n,
                lu_fallbacks=int(falls))


def main_3d(a, comm) -> None:
    scene = load_scene(a.scene)
    rows = []
    for n in (int(v) for v in a.cells.split(",")):
        t0 = time.perf_counter()
        problem, bcs = plate_3d(scene, n, comm)
        setup = time.perf_counter() - t0
        n_dofs = problem.W.dofmap.index_map.size_global * problem.W.dofmap.index_map_bs
        ph = time_iterations_3d(problem, bcs, a.iterations, a.linear_solver)
        rows.append(dict(cells=n, n_dofs=n_dofs, seconds_per_iteration=ph["total_s"],
                         phases=ph, setup_s=setup))
        if comm.rank == 0:
            its = f" ({ph['krylov_iterations']:.0f} GMRES iterations a solve)" \
                if a.linear_solver == "gamg" else ""
            print(f"# n = {n}: {n_dofs} dofs, {ph['total_s']:.3f} s per iteration{its}",
                  flush=True)
        del problem
    if comm.rank == 0:
        print(json.dumps(dict(dim=3, ranks=comm.size, linear_solver=a.linear_solver,
                              sizes=rows, growth_exponent=_exponent(rows),
                              run=run_info(comm))))


def _exponent(rows):
    if len(rows) < 2:
        return None
    d = np.log([r["n_dofs"] for r in rows])
    s = np.log([r["seconds_per_iteration"] for r in rows])
    return float(np.polyfit(d, s, 1)[0])


def main(argv=None):
    from iteration_cost import time_iterations

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2e-3,1e-3,6e-4,4e-4,2.8e-4,2e-4",
                    help="2D: element sizes h (m)")
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--cells", default="20,40,80,120,160,230",
                    help="3D: cells n along the width and height")
    ap.add_argument("--linear-solver", default="gamg", choices=("gamg", "mumps"),
                    help="3D: the solve of an iteration")
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--scene", default=str(ROOT / "demos" / "gap_test.toml"))
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    if a.dim == 3:
        return main_3d(a, comm)
    rows = []
    for h in (float(v) for v in a.sizes.split(",")):
        t0 = time.perf_counter()
        gap_test = GapTest(load_scene(a.scene, [f"mesh.far_size={h}", f"mesh.band_size={h}",
                                          f"mesh.band_cell_length={h}", "mesh.notch_size=0"]), comm)
        setup = time.perf_counter() - t0
        p = gap_test.problem
        ph = time_iterations(p.w, p.residual, p.jacobian, a.iterations, phases=True)
        t = ph["total_s"]
        rows.append(dict(h_m=h, n_dofs=gap_test.n_dofs, seconds_per_iteration=t, phases=ph,
                         setup_s=setup))
        gap_test.solver.destroy()
        if comm.rank == 0:
            print(f"# h = {h:g} m: {gap_test.n_dofs} dofs, {t:.3f} s per iteration", flush=True)
    exponent = _exponent(rows)
    if comm.rank == 0:
        print(json.dumps(dict(ranks=comm.size, sizes=rows, growth_exponent=exponent,
                         run=run_info(comm))))


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
