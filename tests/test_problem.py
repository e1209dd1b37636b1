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


@pytest.mark.parametrize("thickness", ["plane_strain", "incompressible"])
def test_thickness_hypothesis_in_the_forms(thickness):
    """model.thickness: under an affine in-plane displacement (stretches a, b, shear c)
    the problem's F_33 is 1 (plane strain) or 1 / det F_2D (incompressible) whatever the
    e33 unknown, its stress is the material point's at the H with that H_33 (an
    independent evaluation of the same law), and each e33 dof's residual is its own
    equation's, E e33 |cell| (so e33 = 0 at the solution and the tangent stays regular)."""
    from fenics_triad.model import material_point as mp

    a, b, c = 0.12, -0.04, 0.03
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0, 0], [1, 1]], [3, 3])
    model = TriadComposite(plane=True, thickness=thickness)
    p = TriadProblem(msh, model, "hencky", scheme="implicit")
    p.w.sub(0).interpolate(lambda x: np.vstack([a * x[0] + c * x[1], b * x[1]]))
    e33 = -0.05  # what plane stress would turn into F_33 = exp(e33)
    p.w.sub(1).interpolate(lambda x: np.full(x.shape[1], e33))
    p.w.x.scatter_forward()
    F33 = 1.0 if thickness == "plane_strain" else 1 / ((1 + a) * (1 + b))
    n = msh.topology.index_map(msh.topology.dim).size_local
    cells = np.arange(n, dtype=np.int32)
    got = compat.eval_expression(compat.expression(ufl.as_vector(
        [p.F[2, 2], p.T[0, 0], p.T[1, 1], p.T[2, 2], p.T[0, 1]]), p.q_points), msh, cells)
    F2 = np.array([[1 + a, c], [0.0, 1 + b]])
    lam, vec = np.linalg.eigh(F2.T @ F2)
    H = np.zeros((3, 3))
    H[:2, :2] = vec @ np.diag(0.5 * np.log(lam)) @ vec.T
    H[2, 2] = np.log(F33)
    T = mp.evaluate(H[None], triads=model.triads, effects=model.effects).stress[0]
    np.testing.assert_allclose(got[:, 0], F33, rtol=1e-12)
    np.testing.assert_allclose(got[:, 1:], np.tile([T[0, 0], T[1, 1], T[2, 2], T[0, 1]],
                                                   (n, 1)), rtol=1e-8, atol=1e-6 * abs(T).max())
    if thickness == "plane_strain":
        assert abs(T[2, 2]) > 1e-3 * abs(T).max()  # a thickness stress, unlike plane stress
    r = fem_petsc.assemble_vector(p.residual)
    r.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    e33_dofs = p.W.sub(1).collapse()[1]
    owned = np.asarray(e33_dofs)
    owned = owned[owned < r.getLocalSize()]
    E = model.params.matrix.E
    np.testing.assert_allclose(r.array[owned], E * e33 / 18, rtol=1e-10)  # 18 cells


def test_indexed_value_numbering_gives_ffcx_s_own_kernels(tmp_path, monkeypatch):
    """compat finds FFCx's graph nodes by a dict instead of FFCx's linear search: a triad
    model's residual and Jacobian compile to the same C, byte for byte."""
    if not compat.INDEXED_VALUE_NUMBERING:
        pytest.skip("this FFCx's value numbering is not the one compat indexes")
    from dolfinx import jit
    from ffcx.ir.analysis import valuenumbering

    from fenics_triad.model.constitutive import Effects
    from fenics_triad.model.knit import plain_jersey

    msh = dmesh.create_unit_square(MPI.COMM_SELF, 2, 2)
    model = TriadComposite(triads=plain_jersey().merged(2), plane=True,
                           effects=Effects(matrix_damage=False, yarn_transverse_damage=False))
    p = TriadProblem(msh, model, "hencky", scheme="implex")
    forms = (p.R_internal, ufl.derivative(p.R_internal, p.w, ufl.TrialFunction(p.W)))
    calls, codes = [], {}

    def counted(search):
        def get_node_symbols(self, expr):
            calls.append(search)
            return search(self, expr)
        return get_node_symbols

    for name, search in (("linear", compat._LINEAR_NODE_SYMBOLS),
                         ("indexed", valuenumbering.ValueNumberer.get_node_symbols)):
        monkeypatch.setattr(valuenumbering.ValueNumberer, "get_node_symbols", counted(search))
        cache = tmp_path / name
        for f in forms:  # the same UFL objects, each release's own JIT entry point
            jit.ffcx_jit(MPI.COMM_SELF, f, {}, {**compat.JIT_OPTIONS, "cache_dir": str(cache)})
        codes[name] = {c.name: c.read_bytes() for c in cache.glob("*.c")}
    assert calls.count(compat._LINEAR_NODE_SYMBOLS) > 100  # the search was exercised
    assert len(codes["linear"]) == 2 and codes["indexed"] == codes["linear"]


def _assembled_residual(p):
    b = fem_petsc.assemble_vector(p.residual)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


@pytest.mark.parametrize("scheme", ["implex", "implicit"])
def test_forms_read_the_damage_of_the_histories_they_hold(scheme):
    """The histories fixed during a solve (kappa_trial for IMPL-EX, kappa_n for the
    implicit scheme's frozen cells) reach the forms as their damage in Quadrature
    functions. After the history changes, the residual is that of a fresh problem built at
    the new history (the old damage is not kept), it differs from the one before, and it
    is the residual whose integrand evaluates the damage laws at that history inline."""
    from fenics_triad.fem.problem import _capped

    name = "kappa_trial" if scheme == "implex" else "kappa_old"

    def problem_at(history):
        p = _problem(MPI.COMM_WORLD, scheme, n=4)
        _state(p, amp=0.45)
        if scheme == "implicit":  # frozen cells carry the stress at kappa_n
            p.set_active_cells(np.zeros(compat.num_local_cells(p.mesh), dtype=bool))
        if history is not None:
            getattr(p, name).x.array[:] = history
        return p

    p = problem_at(None)
    drive = p.drive_values() if scheme == "implicit" else None
    if drive is None:
        p.update()
        drive = p.kappa_new.copy()
    getattr(p, name).x.array[:] = 0.97 * drive
    r0 = _assembled_residual(p)
    getattr(p, name).x.array[:] = drive
    r1 = _assembled_residual(p)
    r2 = _assembled_residual(problem_at(drive))
    assert (r1 - r0).norm() > 1e-3 * r1.norm()  # the history change moves the residual
    assert (r1 - r2).norm() <= 1e-12 * r1.norm()
    omega = p.damage_values(drive)
    assert omega.max() > 0.05 and omega.min() < p._damage_cap  # damaged, none broken
    m = p.model
    T = m.stress(p.H, _capped(m.damage(getattr(p, name), 1.0, "hencky"), p._damage_cap))
    inline = compat.form(ufl.inner(T, ufl.derivative(p.H, p.w, ufl.TestFunction(p.W))) * p.dx)
    r3 = fem_petsc.assemble_vector(inline)
    r3.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    assert (r1 - r3).norm() <= 1e-10 * r1.norm()


@pytest.mark.parametrize("settled", [True, False])
def test_an_expression_keeps_its_cache_name_while_a_form_on_its_mesh_compiles(
        settled, shared_tmp, monkeypatch):
    """FFCx 0.5 changes a mesh's coordinate element as it compiles the first form on it,
    and with it the name of every Expression's module and kernels; a JitBatch settles the
    element first, so that an Expression named while a form compiles in another thread
    gets one name. Not settled, the names change on 0.5 (the negative control)."""
    import ffcx.naming

    # each rank compiles for itself (under MPI only the first rank's compile changes it)
    cache = shared_tmp("settle") / f"rank{MPI.COMM_WORLD.rank}"
    monkeypatch.setitem(compat.JIT_OPTIONS, "cache_dir", str(cache))
    msh = dmesh.create_rectangle(MPI.COMM_SELF, [[0, 0], [1, 1]], [2, 2])
    u = fem.Function(compat.vector_space(msh))
    e = (ufl.inner(u, u), compat.quadrature_points(msh, 1))
    if settled:
        compat.settle_coordinate_element(msh)
    before = ffcx.naming.compute_signature([e], "")
    compat.form(ufl.inner(u, u) * ufl.dx(domain=msh))
    changes = not settled and not hasattr(fem, "functionspace")  # FFCx 0.5 only
    assert (ffcx.naming.compute_signature([e], "") != before) == changes


def test_the_first_rank_compiles_on_the_cores_of_the_ranks_of_its_node():
    """Under MPI the ranks of a node wait while the first compiles: it and the threads it
    starts run on all their cores (mpirun binds each rank to one), then on its own again."""
    import os
    import threading

    from fenics_triad.fem import jit

    own = os.sched_getaffinity(0)
    cores = jit._node_cores(MPI.COMM_WORLD)
    # the tests run on one node
    assert cores == set().union(*MPI.COMM_WORLD.allgather(own)) and own <= cores
    seen = []
    with jit._on_cores(cores):
        inside = os.sched_getaffinity(0)
        t = threading.Thread(target=lambda: seen.append(os.sched_getaffinity(0)))
        t.start()
        t.join()
    assert inside == cores and seen == [cores]
    assert os.sched_getaffinity(0) == own


def test_a_jit_batch_compiles_side_by_side_what_one_after_another_compiles(
        shared_tmp, monkeypatch):
    """A JitBatch's threads (on the first rank) compile every job ahead, into the cache
    modules that compiles one after another write, with the same residual, and the
    process keeps its working directory and stdout (cffi and FFCx swap both while they
    build); a job's error reaches the caller."""
    import os
    import sys

    from fenics_triad.fem.jit import JitBatch

    p = _problem(MPI.COMM_WORLD, scheme="implex", n=3)
    _state(p)
    J = ufl.derivative(p.R_internal, p.w, ufl.TrialFunction(p.W))
    cwd, stdout = os.getcwd(), sys.stdout
    built = {}
    for workers in (1, 3):
        cache = shared_tmp(f"jit{workers}")
        monkeypatch.setitem(compat.JIT_OPTIONS, "cache_dir", str(cache))
        batch = JitBatch(p.mesh, workers=workers)
        jobs = [batch.add(compat.form, p.R_internal), batch.add(compat.form, J, first=True),
                batch.add(compat.expression, p.H[0, 0], p.q_points)]
        batch.compile()
        assert os.getcwd() == cwd and sys.stdout is stdout
        assert batch.n_ahead == (3 if workers > 1 and p.mesh.comm.rank == 0 else 0)
        b = fem_petsc.assemble_vector(jobs[0].value)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        built[workers] = (sorted(c.name for c in cache.glob("*.so")), b.norm())
    assert len(built[1][0]) >= 3 and built[3][0] == built[1][0]
    assert built[1][1] > 0 and abs(built[3][1] - built[1][1]) <= 1e-12 * built[1][1]
    batch = JitBatch(p.mesh, workers=2)
    batch.add(compat.form, p.R_internal)
    batch.add(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        batch.compile()
    assert os.getcwd() == cwd and sys.stdout is stdout
