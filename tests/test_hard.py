"""Hard cases stay numerically stable: each asserts a number (issue 4's suite).

The snap-back passages (a bar with R_drop = 9.25 over 1% strain; the gap test) are in
test_strip.py and test_gaptest.py; a band coarser than h_ref is in the bad-input corpus.
"""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest
from dolfinx import fem

from fenics_triad import compat
from fenics_triad.fem.strip import Strip
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene
from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import TriadComposite
from fenics_triad.model.parameters import Parameters

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "demos" / "gap_test_quick.toml"
CLI = [sys.executable, "-m", "fenics_triad.cli"]



@pytest.mark.parametrize("nu", [0.49, 0.4999])
def test_near_incompressible_matrix_plane_stress(nu):
    """nu_m -> 1/2: plane stress does not lock (e33 takes the volume change); the strip
    still reproduces the material point, in few Newton iterations."""
    p = Parameters()
    p = dataclasses.replace(p, matrix=dataclasses.replace(p.matrix, nu=nu))
    model = TriadComposite(p, plane=True)
    st = Strip(model, measure="hencky", nx=2, ny=4)
    path = st.follow([0.05 * st.length, 0.1 * st.length])
    assert path.converged, path.reason
    assert max(path.iterations) <= 12  # nearly incompressible: a few more than usual
    lam = np.array(path.displacement)
    res, _ = mp.uniaxial_stress_path(np.log(1 + lam / st.length), axis=1, params=p,
                                     plane=True)
    P_yy = res.stress[:, 1, 1] / (1 + lam / st.length)
    assert np.array(path.force) / st.width == pytest.approx(P_yy, rel=1e-7)
    st.destroy()


def test_rigid_rotation_is_stress_free():
    """A 60 degree rigid rotation: Hencky strain and residual vanish (objectivity)."""
    st = Strip(TriadComposite(plane=True), measure="hencky", nx=2, ny=3)
    p = st.problem
    c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)

    def residual_norm(u):
        p.w.sub(0).interpolate(u)
        p.w.x.scatter_forward()
        st.solver._assemble_residual()
        return st.solver.b.norm()

    stretched = residual_norm(lambda x: np.vstack([0 * x[0], 0.01 * x[1]]))
    rotated = residual_norm(lambda x: np.vstack([(c - 1) * x[0] - s * x[1],
                                                 s * x[0] + (c - 1) * x[1]]))
    assert stretched > 1.0
    assert rotated < 1e-9 * stretched
    st.destroy()


def test_tiny_strain_hencky_tangent_is_finite():
    """At H = 1e-12 the Hencky forms give a finite, nonzero tangent (no 0/0)."""
    st = Strip(TriadComposite(plane=True), measure="hencky", nx=1, ny=2)
    p = st.problem
    p.w.sub(0).interpolate(lambda x: np.vstack([0 * x[0], 1e-12 * x[1]]))
    p.w.x.scatter_forward()
    assert st.solver._factorise()
    norm = st.solver.A.norm()
    assert np.isfinite(norm) and norm > 1e3
    st.destroy()


def test_yarn_compression_no_damage_no_switch():
    """eps_N < 0: no axial damage, no switch to the locked stage (alpha = 0), finite."""
    from ufl_eval import scalar_law

    from fenics_triad.model import damage as dmg
    from fenics_triad.model.constitutive import geometric_switch

    p = Parameters()
    eps = [-0.9, -0.4, -1e-9, 0.0]
    assert np.all(scalar_law(dmg.yarn_axial_damage, eps, p.yarn_axial_damage) == 0.0)
    assert np.all(scalar_law(geometric_switch, eps, p.yarn_geometric.eps_sw) == 0.0)
    # a yarn along x compressed along x: stress negative, finite and undamaged
    res, _ = mp.uniaxial_stress_path([-0.05, -0.1, -0.2], axis=0, plane=True)
    assert np.all(np.isfinite(res.stress)) and np.all(np.diff(res.stress[:, 0, 0]) < 0)
    assert res.omega_matrix.max() == 0.0


def test_inverted_trial_state_is_refused():
    """A Newton update that would invert cells is shortened until det F > 0."""
    st = Strip(TriadComposite(plane=True), measure="hencky", nx=2, ny=3)
    s, p = st.solver, st.problem
    w = compat.petsc_vec(p.w)
    s.d1.set(0.0)
    # d2: squash the strip to -3x its height in y (every cell inverted at full length)
    V = fem.Function(p.W)
    V.sub(0).interpolate(lambda x: np.vstack([0 * x[0], -4.0 * x[1]]))
    V.x.scatter_forward()
    compat.petsc_vec(V).copy(s.d2)
    assert s._update(w, 0.0)
    assert p.min_jacobian() > 0
    st.destroy()


def test_crack_parallel_compression_runs_to_separation(shared_tmp):
    out = shared_tmp("compression")
    s = run_scene(load_scene(QUICK, ["loading.sigma_xx=-200e3"]), out)
    assert s["completed"], s["stop_reason"]
    assert s["P_max_N"] > 10


def test_rupture_in_cells_wider_than_h_ref_is_measured_and_named(shared_tmp):
    """Quick scene, 872 kPa: IMPL-EX at damage tolerance 0.3 overshoots, and side cells
    wider than h_ref (8 mm > 4 mm, no band to regularise them) rupture; their snap-back
    stops the solve, and the stop says so. At the default 0.1 none ruptures there.
    (0.2 sufficed before the geometric triads' band laws mapped their stage; it now
    completes.)"""
    bad = run_scene(load_scene(QUICK, ["loading.sigma_xx=872e3", "solver.damage_tolerance=0.3"]),
                    shared_tmp("coarse_t03"))
    assert not bad["completed"]
    assert max(bad["max_omega_matrix_unregularised"],
               bad["max_omega_yarn_unregularised"]) >= 0.999999
    assert "wider than h_ref" in bad["stop_reason"]
    good = run_scene(load_scene(QUICK, ["loading.sigma_xx=872e3"]), shared_tmp("coarse_t01"))
    assert good["completed"], good["stop_reason"]
    assert good["max_omega_matrix_unregularised"] < 0.5
    assert 0 < good["max_omega_yarn_unregularised"] < 0.999999


@pytest.mark.serial
def test_side_load_too_large_exits_3_with_the_reason(tmp_path):
    """sigma_xx = 100 MPa breaks the specimen during the ramp: exit 3, reason, curve kept."""
    out = tmp_path / "big"
    r = subprocess.run(CLI + ["run", str(QUICK), "--out", str(out), "--quiet",
                              "--set", "loading.sigma_xx=100e6"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False
    assert "side load" in summary["stop_reason"]
    assert "Traceback" not in r.stderr
    rows = (out / "curve.csv").read_text().splitlines()
    assert len(rows) - 1 == summary["n_steps"]
    assert all("nan" not in row.lower() for row in rows)


@pytest.mark.serial
def test_parallel_cold_jit_does_not_fail(tmp_path):
    """Two processes compile the same forms at once into an empty cache: both finish."""
    env = dict(os.environ, FENICS_TRIAD_JIT_CACHE=str(tmp_path / "cache"))
    procs = [subprocess.Popen(CLI + ["run", str(QUICK), "--out", str(tmp_path / f"r{i}"),
                                     "--quiet", "--set", "solver.max_steps=2"],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=900)
        assert p.returncode == 3, err[-2000:]  # stopped by max_steps, not by the JIT
        assert "cache" not in err.lower()
    a, b = ([ln.rsplit(",", 1)[0] for ln in (tmp_path / f"r{i}" / "curve.csv").read_text()
             .splitlines()] for i in range(2))  # all but wall_s
    assert len(a) == 3 and a == b


@pytest.mark.skipif(MPI.COMM_WORLD.size != 2, reason="needs mpirun -n 2")
def test_partition_boundary_runs_through_the_crack_band():
    """On 2 ranks each rank owns part of the band, so the 2-rank curve test
    (test_gaptest) checks the crack band across a partition boundary."""
    from fenics_triad.gaptest.specimen import GapTest, _band_cells

    scene = load_scene(QUICK)
    gap_test = GapTest(scene)
    cells = _band_cells(gap_test.mesh, scene.mesh.band_height)
    n_owned = gap_test.mesh.topology.index_map(2).size_local
    owned = int(np.count_nonzero(cells < n_owned))
    counts = MPI.COMM_WORLD.allgather(owned)
    assert min(counts) > 0.2 * sum(counts)  # both ranks hold a real share of the band
    gap_test.solver.destroy()


@pytest.mark.serial
def test_sigterm_keeps_every_converged_step(tmp_path):
    """SIGTERM mid-run: exit 3, completed false ("interrupted"), the curve and a readable
    fields.xdmf with every converged step."""
    import signal
    import time
    import xml.etree.ElementTree as ET

    out = tmp_path / "t"
    proc = subprocess.Popen(CLI + ["run", str(ROOT / "demos" / "gap_test.toml"), "--out",
                                   str(out), "--quiet", "--set", "output.fields_every=1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    curve = out / "curve.csv"
    deadline = time.time() + 300
    while time.time() < deadline and (not curve.exists() or
                                      len(curve.read_text().splitlines()) < 6):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 3, err[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False and summary["stop_reason"] == "interrupted"
    rows = curve.read_text().splitlines()[1:]
    assert len(rows) == summary["n_steps"] >= 5
    times = {float(t.get("Value")) for t in ET.parse(out / "fields.xdmf").iter("Time")}
    assert {float(k) for k in range(1, summary["n_steps"] + 1)} <= times


@pytest.mark.serial
def test_a_signal_from_another_thread_waits_for_the_frame():
    """A SIGTERM that the OS hands to another thread (as MPI's threads take it) runs its
    handler after the frame's block, not inside it; SIGINT raises KeyboardInterrupt
    after it, and the handlers are those of before."""
    import signal
    import threading

    from fenics_triad.gaptest.output import signals_deferred

    def killer(n):
        """A thread started before the block (so it does not block n, like MPI's):
        calling the result sends n from it and waits until it is sent."""
        go, sent = threading.Event(), threading.Event()

        def run():
            go.wait()
            os.kill(os.getpid(), n)
            sent.set()
        threading.Thread(target=run, daemon=True).start()
        return lambda: (go.set(), sent.wait(10))

    seen = []
    handler = lambda *_: seen.append("handler")  # noqa: E731
    before = signal.signal(signal.SIGTERM, handler)
    # Python's own SIGINT handler: a shell's background job starts with SIGINT ignored,
    # and the block then (rightly) ignores it too
    before_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        kill = killer(signal.SIGTERM)
        with signals_deferred():
            kill()
            sum(range(10**6))  # bytecodes, at which Python runs a pending handler
            seen.append("end of frame")
        assert seen == ["end of frame", "handler"]
        assert signal.getsignal(signal.SIGTERM) is handler
        kill = killer(signal.SIGTERM)
        with signals_deferred():  # nested (a frame inside the closing block)
            with signals_deferred():
                kill()
                sum(range(10**6))
            seen.append("inner end")
            sum(range(10**6))
            seen.append("outer end")
        assert seen[2:] == ["inner end", "outer end", "handler"]
        kill = killer(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            with signals_deferred():
                kill()
                sum(range(10**6))
                seen.append("end of second frame")
        assert seen[-1] == "end of second frame"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGTERM, before)
        signal.signal(signal.SIGINT, before_int)


def _box_uniaxial(measure, nu):
    """A 3D P1 box in uniaxial stress (symmetry planes x = 0, y = 0, z = 0; top pulled)."""
    from dolfinx import mesh as dmesh

    from fenics_triad.fem.problem import TriadProblem
    from fenics_triad.fem.solver import BorderedNewton
    from fenics_triad.model.constitutive import Effects

    p = Parameters()
    p = dataclasses.replace(p, matrix=dataclasses.replace(p.matrix, nu=nu))
    effects = Effects(False, False, False, True)
    W, L, T = 0.01, 0.02, 0.01
    msh = dmesh.create_box(MPI.COMM_WORLD, [np.zeros(3), np.array([W, L, T])], [1, 2, 1])
    prob = TriadProblem(msh, TriadComposite(p, effects=effects, plane=False), measure)
    V, zero = prob.W, compat.ScalarType(0.0)

    def face(i, v):
        return dmesh.locate_entities_boundary(msh, 2, lambda x: np.isclose(x[i], v))
    bcs = [fem.dirichletbc(zero, fem.locate_dofs_topological(V.sub(i), 2, face(i, 0.0)),
                           V.sub(i)) for i in range(3)]
    top = fem.locate_dofs_topological(V.sub(1), 2, face(1, L))
    bcs.append(fem.dirichletbc(zero, top, V.sub(1)))
    s = BorderedNewton(prob, bcs, top, None, 1e-10, 1e-12, 25)
    lam = np.array([0.05, 0.1]) * L
    forces, its = [], []
    for target in lam:
        r = s.solve(target, "grip")
        assert r.converged, r.reason
        forces.append(s.reaction() / (W * T))
        its.append(r.iterations)
    H = np.log(1 + lam / L) if measure == "hencky" else lam / L
    res, _ = mp.uniaxial_stress_path(H, axis=1, params=p, plane=False, effects=effects)
    P_yy = res.stress[:, 1, 1] / ((1 + lam / L) if measure == "hencky" else 1.0)
    s.destroy()
    return np.array(forces), P_yy, its


@pytest.mark.parametrize("nu", [0.49, 0.4999])
def test_near_incompressible_3d_patch(nu):
    """3D P1 tets, nu_m -> 1/2, small strain: the homogeneous patch is exact (no locking in
    a uniform field; P1 tets lock in bending-dominated fields, where model.degree = 2 is
    the remedy)."""
    F, P_yy, its = _box_uniaxial("small", nu)
    assert F == pytest.approx(P_yy, rel=1e-9)
    assert max(its) <= 3


def test_near_incompressible_3d_patch_hencky():
    """The same in 3D Hencky strain (eigenvalue-based ln C; a cold JIT of about 5 min at -O2,
    1.5 min at -O1 -g0, which put it back into CI)."""
    F, P_yy, its = _box_uniaxial("hencky", 0.4999)
    assert F == pytest.approx(P_yy, rel=1e-9)
    assert max(its) <= 12


def test_broken_points_are_exempt_from_the_inversion_guard():
    """A broken point carries the linear residual law, so its cell may invert: the guard
    reads det F only where some mechanism is below the cap (in-plane det F of u = (0,
    -4 y) is -3)."""
    st = Strip(TriadComposite(plane=True), measure="hencky", nx=2, ny=3)
    p = st.problem
    V = fem.Function(p.W)
    V.sub(0).interpolate(lambda x: np.vstack([0 * x[0], -4.0 * x[1]]))
    p.w.x.array[:] = V.x.array
    p.w.x.scatter_forward()
    assert p.min_jacobian() == pytest.approx(-3.0, rel=1e-12)
    p.kappa_trial.x.array[:] = 1e3  # every law far past its end
    assert p.min_jacobian() == 1.0
    p.kappa_trial.x.array[::7] = 0.0  # points with an intact mechanism count again
    assert p.min_jacobian() == pytest.approx(-3.0, rel=1e-12)
    st.destroy()


@pytest.mark.serial  # FFCx compiles on rank 0 only; an interrupt there strands the rest
def test_an_interrupted_compile_leaves_no_entry_that_stalls_the_next(tmp_path, monkeypatch):
    """An interrupt while FFCx compiles a form (Ctrl-C; SIGTERM under the CLI) leaves no
    unfinished entry in the JIT cache, so the next compile of that form starts at once
    and gives the form (int x dx over the unit square = 1/2). The entry left behind made
    every later compile wait for the JIT timeout and fail."""
    import ffcx.codegeneration.jit as ffcx_jit
    import ufl
    from dolfinx import mesh as dmesh

    msh = dmesh.create_unit_square(MPI.COMM_SELF, 2, 2)
    a = ufl.SpatialCoordinate(msh)[0] * ufl.dx(domain=msh)
    options = {"cache_dir": str(tmp_path), "timeout": 2}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(ffcx_jit, "_compile_objects", interrupted)
        with pytest.raises(KeyboardInterrupt):
            compat.form(a, jit_options=options)
    assert list(tmp_path.glob("*.c.failed"))  # the interrupt came with the entry open
    assert not [c for c in tmp_path.glob("*.c") if not c.with_suffix(".c.cached").exists()]
    assert fem.assemble_scalar(compat.form(a, jit_options=options)) == pytest.approx(0.5)


@pytest.mark.serial
def test_a_killed_compile_older_than_the_timeout_is_cleared_and_compiled_afresh(tmp_path):
    """A process killed outright while compiling (kill -9) leaves an unfinished entry that
    no interrupt handler can clear. Once it is older than the JIT timeout nobody can be
    waiting for it: it is marked failed, and the form compiles afresh and assembles
    (int x dx = 1/2). A finished entry and an unfinished one younger than the timeout
    (a compile under way in another process) are left alone."""
    import time

    import ufl
    from dolfinx import mesh as dmesh

    msh = dmesh.create_unit_square(MPI.COMM_SELF, 2, 2)
    a = ufl.SpatialCoordinate(msh)[0] * ufl.dx(domain=msh)
    options = {"cache_dir": str(tmp_path), "timeout": 2}
    compat.form(a, jit_options=options)
    (done,) = [c for c in tmp_path.glob("*.c")]
    # the same form's entry as a killed process leaves it: its .c without .c.cached
    for f in tmp_path.glob(done.stem + "*"):
        if f != done:
            f.unlink()
    young = tmp_path / "libffcx_forms_under_way.c"
    young.write_text("")
    old = time.time() - 700
    os.utime(done, (old, old))
    finished = tmp_path / "libffcx_forms_finished.c"
    finished.write_text("")
    finished.with_suffix(".c.cached").write_text("")
    os.utime(finished, (old, old))
    cleared = compat.clear_stale_jit_entries(600, jit_options=options)
    assert cleared == [done]
    assert done.with_suffix(".c.failed").exists() and young.exists() and finished.exists()
    assert fem.assemble_scalar(compat.form(a, jit_options=options)) == pytest.approx(0.5)
    assert done.with_suffix(".c.cached").exists()
