"""The tensile gap test: a centre-notched sheet opened in y, dead-load sigma_xx on its sides.

Load sequence (the paper hangs the weights first): sigma_xx is ramped with the grips
held, then held constant while the top grip moves in y. :class:`GapTest` builds the
mesh, model, problem and solver of a scene; :func:`run_scene` ramps the side load and
hands the opening phase to :mod:`~fenics_triad.gaptest.controller`; :class:`GapTestRun`
records each converged step (curve, fields, checkpoint, energy account) and writes the
summary.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from .. import compat
from ..errors import InputError, SolverStopped
from ..fem.pathfollow import PathSettings
from ..fem.problem import TriadProblem, cell_widths, crack_band_ratio
from ..fem.solver import BorderedNewton
from ..model import material_point
from ..model.constitutive import Effects, TriadComposite
from ..model.knit import plain_jersey
from ..model.parameters import load_parameters
from . import checkpoint
from .controller import dissipation_phase, opening_phase
from .mesh import BOTTOM, LEFT, RIGHT, SYMMETRY, TOP, check_mesh_file, gap_test_mesh
from .output import (
    DirectoryLock,
    ResultWriter,
    completed_summary,
    non_finite,
    prepare_directory,
    run_info,
    signals_deferred,
)
from .record import EnergyBook, RunState
from .scene import MeshSettings, Scene, meshed_thickness

__all__ = ["GapTest", "GapTestRun", "compile_scene", "run_scene", "scene_model"]

log = logging.getLogger(__name__)


def effects_of(scene) -> Effects:
    """The model effects a scene switches on (its ``model`` flags)."""
    m = scene.model
    return Effects(m.matrix_damage, m.yarn_axial_damage, m.yarn_transverse_damage,
                   m.geometric_stage)


def scene_parameters(scene: Scene):
    """The scene's :class:`~fenics_triad.parameters.Parameters` (its [parameters] table,
    its model.parameters file, or Table I), or InputError naming the key."""
    params = scene.parameters or (scene.model.parameters or None)
    try:
        return load_parameters(params)
    except InputError as e:
        raise InputError(f"parameters.{e.key}" if params is not None and
                         not isinstance(params, str) else e.key, e.expected,
                         e.source or scene.source) from None


def scene_model(scene: Scene, triads=None, params=None) -> TriadComposite:
    """The scene's model as its gap test uses it: the knit's triads (``triads``, or the
    paper's plain jersey at the scene's stitch size), merged to ``model.triad_count``,
    the scene's effects, thickness hypothesis and band settings, the band started at
    the crack-row point's peak where ``model.band_start`` says so (``params``: the
    scene's parameters, already read)."""
    g, m = scene.geometry, scene.model
    if triads is None:
        triads = plain_jersey(g.stitch_width, g.stitch_height)
    if m.triad_count < len(triads):  # fewer triads, merged by weight (cheaper forms)
        triads = triads.merged(m.triad_count)
    params = scene_parameters(scene) if params is None else params

    def composite(plane):
        return TriadComposite(params, triads, effects_of(scene), plane=plane,
                              band_energy=m.band_energy, band_axis=m.band_axis,
                              thickness=m.thickness_strain,
                              triad_thickness_strain=m.triad_thickness_strain)

    model = composite(m.dimension == 2)
    if m.band_start == "peak" and m.crack_band and model.effects.any_damage:
        # the crack-row point is in plane stress in a sheet of either kind: a 3D
        # specimen's band starts where the 2D one's does
        point = model if model.plane else composite(True)
        model.start_band_at(material_point.crack_row_peak_history(point, m.strain))
    return model


def check_inputs(scene: Scene) -> None:
    """The checks of a scene's files that :class:`GapTest` makes, without a mesh or a
    form: its parameters and its mesh file (rank-local; for a sweep's parent)."""
    scene_parameters(scene)
    if scene.mesh.file:
        check_mesh_file(scene)


class GapTest:
    """Mesh, model, problem and solver of one gap-test scene."""

    def __init__(self, scene: Scene, comm=MPI.COMM_WORLD, msh=None, facets=None, triads=None):
        """``triads``: another knit's :class:`~fenics_triad.knit.Triads` (None: the
        paper's plain jersey at the scene's stitch size)."""
        self.scene, self.comm = scene, comm
        g, m = scene.geometry, scene.model
        # "auto": PETSc's LU where it can serve (one rank: a third of MUMPS' time per
        # factorisation on the reference scene), MUMPS' elsewhere
        self.linear_solver = scene.solver.linear_solver
        if self.linear_solver == "auto":
            self.linear_solver = "petsc" if comm.size == 1 else "mumps"
        if scene.solver.linear_solver == "petsc" and comm.size > 1:
            raise InputError("solver.linear_solver", f"'petsc' is PETSc's LU on one rank; "
                             f"on {comm.size} ranks use 'mumps'", scene.source)
        self.params = scene_parameters(scene)
        if msh is None:
            msh, facets = gap_test_mesh(scene, comm)
        self.mesh, self.facets = msh, facets
        self.dim = msh.topology.dim
        #: the specimen's parts the mesh stands for: 2 for the right half x >= 0
        #: (model.left_right "symmetric"), else 1
        self.mirror = 2 if scene.model.left_right == "symmetric" else 1
        #: what turns the forms' integrals into the specimen's (J, N): its thickness H0 in
        #: 2D (they are per unit thickness), in 3D H0 over the thickness meshed (1, or 2
        #: for the symmetric half z in [0, H0/2], the mid-plane at z = 0), times mirror
        self.depth = self.mirror * (g.thickness if self.dim == 2
                                    else g.thickness / meshed_thickness(scene)[0])
        self.h_ref = m.h_ref or g.stitch_width
        self.model = scene_model(scene, triads, self.params)
        ratio = None
        self.coarse = None  # local cells wider than h_ref: their softening is not regularised
        if m.crack_band and self.model.effects.any_damage:
            band = _band_cells(msh, scene.mesh.band_height)
            # the crack runs along the ligament (x): its band is as wide as a cell is in y
            ratio, h_band = crack_band_ratio(msh, self.h_ref, band, normal_axis=1)
            if h_band > self.h_ref * (1 + 1e-9):
                raise InputError("mesh.band_size",
                                 f"cells in the crack band reach h = {h_band:.3g} m > "
                                 f"h_ref = {self.h_ref:.3g} m (snap-back inside an element); "
                                 "refine the band", scene.source)
            self.coarse = cell_widths(msh, normal_axis=1) > self.h_ref * (1 + 1e-9)
        self.sigma_scale = fem.Constant(msh, compat.ScalarType(0.0))
        sxx = scene.loading.sigma_xx
        # a Constant, not a literal: the value never reaches the generated code
        self.sigma_xx = fem.Constant(msh, compat.ScalarType(sxx))
        ds = ufl.Measure("ds", domain=msh, subdomain_data=facets)

        def clip_travel(v):  # int v_x over the right clips minus the left ones
            return v[0] * ds(RIGHT) - v[0] * ds(LEFT)

        def external(v):  # dead load sigma_xx per unit reference area (2D: length)
            return self.sigma_scale * self.sigma_xx * clip_travel(v)

        sol = scene.solver
        t0 = time.perf_counter()
        self.problem = TriadProblem(msh, self.model, m.strain, m.degree,
                                    m.quadrature_degree, sol.scheme, ratio,
                                    sol.damage_cap, external if sxx else None,
                                    release=self._release_region(msh))
        self.jit_s = time.perf_counter() - t0
        u = self.problem.displacement()
        self._clip_travel = compat.form(clip_travel(u)) if sxx else None
        bcs, grip = self._boundary_conditions()
        self.notch_gauge, control = self._opening_vectors()
        self.solver = BorderedNewton(self.problem, bcs, grip, control,
                                     sol.rtol, sol.atol, sol.max_iterations,
                                     linear_solver=self.linear_solver)
        self.path_settings = self._path_settings() if sol.control == "dissipation" else None
        self._right_uy = None
        self.n_dofs = self.problem.W.dofmap.index_map.size_global * \
            self.problem.W.dofmap.index_map_bs

    def _release_region(self, msh):
        """The release dissipation control measures (TriadProblem's ``release``): False
        without that control, True for every cell, else a DG0 indicator of the band or the
        crack row (``solver.release_region``)."""
        sol = self.scene.solver
        if sol.control != "dissipation":
            return False
        region = sol.release_region
        if region == "all":
            return True
        height = self.scene.mesh.band_size if region == "crack_row" else self.scene.mesh.band_height
        return _cells_within(msh, height / 2, region)

    def _path_settings(self) -> PathSettings:
        """Dissipation control's sizes: the largest step releases ``solver.release_step``
        of one crack-row cell's fracture energy, and control switches to dissipation once
        a step releases ``solver.release_switch`` of the ligament's (per unit thickness).

        A crack-row cell's is h_ref x its length x the calibrated crack-row point's work to
        rupture (the crack band keeps h x the band law's energy at h_ref x that)."""
        sol, g, mesh_keys = self.scene.solver, self.scene.geometry, self.scene.mesh
        per_area = self.h_ref * material_point.crack_row_fracture_work(
            self.model, self.scene.model.strain) if self.model.effects.any_damage \
            else 1.0
        # per unit thickness in 2D, through it in 3D (the forms' units); a half specimen
        # meshes whole cells of half the ligament
        per_area *= g.thickness * self.mirror / self.depth
        cell = per_area * (mesh_keys.band_cell_length or mesh_keys.band_size)
        ligament = per_area * (g.width - g.notch_length) / self.mirror
        return PathSettings(sol.initial_step, sol.max_step, sol.min_step,
                            release_cap=sol.release_step * cell,
                            switch_release=min(sol.release_switch * ligament,
                                               0.5 * sol.release_step * cell),
                            target_iterations=sol.target_iterations,
                            max_iterations=sol.max_iterations)

    def _boundary_conditions(self):
        """The grips hold every component of u on their faces (u_x free where they slide);
        the dofs the top grip moves in y."""
        f, fdim = self.facets, self.dim - 1
        Wu = self.problem.displacement_space()
        bcs, zero = [], compat.ScalarType(0.0)
        bottom, top = f.find(BOTTOM), f.find(TOP)
        for comp in range(self.dim):
            if comp == 0 and self.scene.loading.grip_x == "sliding":
                continue
            for facets in (bottom, top):
                dofs = fem.locate_dofs_topological(Wu.sub(comp), fdim, facets)
                bcs.append(fem.dirichletbc(zero, dofs, Wu.sub(comp)))
        if self.scene.loading.grip_x == "sliding":  # fix rigid motion in x at x = 0
            L = self.scene.geometry.height / 2
            V0, _ = Wu.sub(0).collapse()
            dofs = fem.locate_dofs_geometrical(
                (Wu.sub(0), V0), lambda x: np.isclose(x[0], 0.0) & np.isclose(x[1], -L))
            bcs.append(fem.dirichletbc(zero, dofs[0], Wu.sub(0)))
        if self.mirror == 2:  # the cut x = 0 of the symmetric half: u_x = 0
            dofs = fem.locate_dofs_topological(Wu.sub(0), fdim, f.find(SYMMETRY))
            bcs.append(fem.dirichletbc(zero, dofs, Wu.sub(0)))
        if self.dim == 3 and self.scene.model.out_of_plane == "symmetric":
            # the mesh is the half z in [0, H0/2]: its mid-plane z = 0 stays flat, so the
            # sheet cannot bend out of its plane (the compressed crack flanks of a thin
            # sheet buckle otherwise) and its thickness contracts symmetrically
            mid = dmesh.locate_entities_boundary(self.mesh, fdim,
                                                 lambda x: np.isclose(x[2], 0.0))
            dofs = fem.locate_dofs_topological(Wu.sub(2), fdim, mid)
            bcs.append(fem.dirichletbc(zero, dofs, Wu.sub(2)))
        grip = fem.locate_dofs_topological(Wu.sub(1), fdim, top)
        return bcs, grip

    #: relative nudge of u_y on the right half (x > 0) that breaks the left-right symmetry
    SYMMETRY_NUDGE = 1e-3

    def break_symmetry(self) -> None:
        """Scale u_y by 1 + SYMMETRY_NUDGE at the free dofs with x > 0: the right crack tip
        opens a little more than the left, so where the two are alike (a bifurcation of the
        symmetric specimen) Newton takes the branch on which the right tip goes first."""
        if self._right_uy is None:
            V, dofs = self.problem.displacement_space().sub(1).collapse()
            x = V.tabulate_dof_coordinates()[:, 0]
            dofs = np.asarray(dofs)[x > 1e-12]
            self._right_uy = np.setdiff1d(dofs, self.solver.grip_dofs)
        w = self.problem.unknowns_array()
        w[self._right_uy] *= 1 + self.SYMMETRY_NUDGE
        self.problem.set_unknowns(w)

    def clip_travel(self) -> float:
        """int u_x ds over the right clips minus the left ones (m^2 in 2D, m^3 in 3D; 0
        without sigma_xx)."""
        if self._clip_travel is None:
            return 0.0
        return self.comm.allreduce(fem.assemble_scalar(self._clip_travel), op=MPI.SUM)

    def notch_opening(self) -> float:
        """Crack opening at the notch centre, u_y(0, w_n/2) - u_y(0, -w_n/2) (m; 3D: its
        mean over the nodes through the thickness)."""
        return self.notch_gauge.dot(compat.petsc_vec(self.problem.w))

    def _gauge_vector(self, points, required=True):
        """c with c . w = mean over points (x, y) of u_y(x, y) - u_y(x, -y), in 3D each
        u_y the mean over the nodes at (x, y) through the thickness; None if absent."""
        Wu = self.problem.displacement_space()
        Vy, _ = Wu.sub(1).collapse()
        c = compat.petsc_vec(self.problem.g).duplicate()
        c.set(0.0)
        n_owned = self.problem.W.dofmap.index_map.size_local * self.problem.W.dofmap.index_map_bs
        found = 0
        for x0, y0 in points:
            for sign in (1.0, -1.0):
                dofs = fem.locate_dofs_geometrical(
                    (Wu.sub(1), Vy),
                    lambda x, s=sign * y0, x0=x0: np.isclose(x[0], x0, atol=1e-9)
                    & np.isclose(x[1], s, atol=1e-9))[0]
                owned = dofs[dofs < n_owned]
                n = self.comm.allreduce(len(owned))
                if n:  # a point given twice counts twice
                    c.array[owned] += sign / (len(points) * n)
                    found += 1
        if found != 2 * len(points):
            c.destroy()
            if required:
                raise InputError("mesh", "no mesh nodes at the notch centre (0, +-notch_width/2) "
                                 "for the crack-opening gauge", self.scene.source)
            return None
        return c

    def _opening_vectors(self):
        """(notch-opening gauge, control gauge).

        The control is the mean opening at the notch centre and at both ligament ends
        (x = +-W/2, y = +-band_height/2): once the ligament next to the notch has broken,
        the notch opening stalls while the ends still open, so a notch-only control loses
        the path in the tail.
        """
        g = self.scene.geometry
        notch = [(0.0, g.notch_width / 2)]
        c_notch = self._gauge_vector(notch)
        y_end = self.scene.mesh.band_height / 2
        # the symmetric half: its right end stands for both
        left = -g.width / 2 if self.mirror == 1 else g.width / 2
        c = self._gauge_vector(notch + [(left, y_end), (g.width / 2, y_end)],
                               required=False)
        if c is None:
            log.warning("no nodes at the ligament ends (+-W/2, +-band_height/2): "
                        "crack-opening control by the notch opening only")
            c = c_notch
        return c_notch, c


def _cells_within(msh, half_height, name):
    """DG0 indicator of the cells within |y| <= half_height (:func:`_band_cells`)."""
    V0 = compat.scalar_space(msh, "DG", 0)
    row = fem.Function(V0, name=name)
    row.x.array[compat.cell_dofs(V0)[_band_cells(msh, 2 * half_height), 0]] = 1.0
    return row


def _band_cells(msh, band_height):
    tdim = msh.topology.dim
    return dmesh.locate_entities(msh, tdim, lambda x: np.abs(x[1]) <= band_height / 2 + 1e-12)


#: The figures of a result: a run with any of them NaN or infinite is not complete (the
#: energies are NaN by design where the model has no potential).
RESULT_FIGURES = ("P_max_N", "G_f_J_m2", "W_J", "G_f_path_J_m2", "W_path_J", "W_to_P_max_J",
                  "grip_travel_max_m", "external_work_J")


def compile_scene(scene: Scene, comm=MPI.COMM_WORLD, triads=None) -> float:
    """Compile every form and Expression a run of this scene compiles, so that FFCx's
    cache holds them for the runs that follow; the seconds it took (the cache's or the
    compiler's). sigma_xx = 0 and sigma_xx != 0 compile different forms (the side load's),
    its value none: one scene of each kind fills the cache for every case of a sweep."""
    t0 = time.perf_counter()
    gap_test = GapTest(scene, comm, triads=triads)
    g = scene.geometry
    _Regions(gap_test.mesh, scene.mesh, gap_test.depth, g.notch_length / 2,
             gap_test.mirror == 2)
    gap_test.solver.destroy()
    return time.perf_counter() - t0


def run_scene(scene: Scene, out_dir, comm=MPI.COMM_WORLD, progress=None,
              restart: bool = False, triads=None) -> dict:
    """Run the gap test of a scene into out_dir; return the summary.

    With ``restart``, continue from the checkpoint in out_dir (the last converged step of
    an earlier run of the same scene on as many ranks): curve.csv is continued, the
    fields go on in fields_restart<step>.xdmf.
    """
    wall0 = time.perf_counter()
    out = Path(out_dir)
    ckpt = checkpoint.read(out, scene, comm) if restart else None
    if restart:
        done = completed_summary(out, comm)
        if done is not None:
            if comm.rank == 0:
                print(f"{out}: the run is complete; nothing to restart", file=sys.stderr)
            return done
    # every check (scene, parameters, mesh) comes before anything in out_dir is touched
    gap_test = GapTest(scene, comm, triads=triads)
    lock = DirectoryLock(out, comm)
    out = prepare_directory(out_dir, comm, keep=restart)
    run = GapTestRun(gap_test, out, wall0, progress=progress, checkpoint_data=ckpt)
    problem, solver = gap_test.problem, gap_test.solver
    load = scene.loading
    completed, reason = False, ""
    stop_mode = None  # the tangent's critical mode where the solver stopped
    try:
        # phase 1: sigma_xx ramp, grips held
        if load.sigma_xx:
            n = load.ramp_steps
            for i in range(run.state.ramp_done + 1, n + 1):
                gap_test.sigma_scale.value = i / n
                problem.extrapolate(0.0)
                res = solver.solve(0.0, "grip")
                if not res.converged:
                    raise SolverStopped(f"side load: the specimen cannot carry sigma_xx = "
                                        f"{load.sigma_xx:.4g} Pa with the grips held "
                                        f"({res.reason} at {100 * i / n:.0f}% of the ramp)")
                problem.update()
                run.commit("ramp", res, 0.0, 0)
                run.state.ramp_done = i
                run.state.F0 = run.state.P_prev  # what a load cell zeroed here reads as 0
                run.save_checkpoint()
        if gap_test.path_settings is not None:
            reason = dissipation_phase(gap_test, run)
        else:
            reason = opening_phase(gap_test, run)
        completed = reason in ("separation", "grip travel reached")
    except SolverStopped as e:
        reason = str(e)
        if max(run.state.coarse_omega) >= scene.solver.damage_cap:
            reason += "; cells wider than h_ref had ruptured (unregularised)"
        stop_mode = _critical_mode(gap_test, run.saved)
        if stop_mode is not None:
            reason += f"; at the last converged step {stop_mode.describe()}"
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        with signals_deferred():  # a second Ctrl-C or SIGTERM waits until the files close
            result = run.close(completed, reason, stop_mode)
            solver.destroy()
            lock.release()
    return result


class GapTestRun:
    """One run of a gap test: its record (:class:`~fenics_triad.record.RunState`), the
    energy booked along the converged path (:class:`~fenics_triad.record.EnergyBook`),
    the per-cell secant energy and dissipation, the result files and the checkpoint.

    :meth:`commit` books a converged step; :meth:`summary` gives the figures so far.
    """

    def __init__(self, gap_test: GapTest, out: Path, wall0: float, progress=None,
                 checkpoint_data=None):
        self.gap_test, self.out, self.progress = gap_test, out, progress
        scene = gap_test.scene
        self.H0 = scene.geometry.thickness
        self.depth = gap_test.depth  # the forms' integrals -> J, N
        self.C0 = scene.geometry.notch_length
        problem = gap_test.problem
        self.state = RunState()
        #: the previous step's unknowns and history (the P_max frame, the predictor)
        self.saved: dict[str, np.ndarray] = {}
        psi_cells = problem.secant_energy_cells()
        self.energy = EnergyBook(stored=problem.stored_energy(psi_cells) * self.depth)
        # per owned cell (J), the matrix's and the yarns': the secant energy and what
        # damage released of it
        self.cells = {} if not problem.has_history else dict(stored=psi_cells * self.depth,
                                                        dissipated=np.zeros_like(psi_cells))
        self.wall0 = wall0
        if checkpoint_data is not None:
            checkpoint.restore(checkpoint_data, gap_test, self)
            self.wall0 -= self.state.wall_s  # wall time and factorisations over every run
            if hasattr(progress, "resume"):
                progress.resume(self.state.P_max)
        else:
            checkpoint.write_scene(out, scene, gap_test.comm)
        self.factorised_before = self.state.factorisations
        self.fallbacks_before = self.state.lu_fallbacks
        self.writer = ResultWriter(out, problem, scene.output.fields,
                                   scene.output.fields_every,
                                   continue_at=self.state.step if checkpoint_data is not None
                                   else None)
        self.regions = _Regions(gap_test.mesh, scene.mesh, self.depth, self.C0 / 2,
                                gap_test.mirror == 2)
        if self.cells:
            self.writer.add_cell_field(
                "dissipated_energy_J_m3",
                lambda: self.cells["dissipated"].sum(axis=1) / self.regions.volume)
        self.n_rows = 0

    # -- checkpoints --------------------------------------------------------------------
    def checkpoint_meta(self) -> dict:
        """The run's record and energy book as plain data, for a checkpoint."""
        return dict(state=self.state.as_dict(), energy=self.energy.as_dict())

    def checkpoint_arrays(self) -> dict[str, np.ndarray]:
        """The run's saved state and per-cell arrays, for a checkpoint."""
        return {**{f"saved_{k}": v for k, v in self.saved.items()},
                **{f"cells_{k}": v for k, v in self.cells.items()}}

    def restore(self, meta: dict, arrays: dict) -> None:
        """The record, energy and arrays of a checkpoint (:func:`checkpoint.restore`)."""
        self.state = RunState.from_dict(meta["state"])
        self.energy = EnergyBook.from_dict(meta["energy"])
        for k, v in arrays.items():
            if k.startswith("saved_"):
                self.saved[k[len("saved_"):]] = v
            elif k.startswith("cells_"):
                self.cells[k[len("cells_"):]] = v

    def save_checkpoint(self, arrays=None) -> None:
        """Keep these arrays as the last converged step's, and write this rank's checkpoint."""
        self.saved.update(arrays or {})
        checkpoint.write(self.out, self.gap_test, self)

    # -- energy -------------------------------------------------------------------------
    def _stored(self, w=None, kappa=None):
        """Secant energy (J) per owned cell at state w and history kappa (None: the
        current ones); None for an elastic model without a potential."""
        problem = self.gap_test.problem
        with problem.temporarily(w=w, kappa_trial=kappa if problem.has_history else None):
            psi = problem.secant_energy_cells()
        return None if psi is None else psi * self.depth

    def _total(self, c) -> float:
        return self.gap_test.comm.allreduce(float(c.sum()), op=MPI.SUM)

    def _book_energy(self, res_jump: bool, resolved: bool, unsettled: bool) -> bool:
        """Advance the history and book the step's energy; return whether it was an
        unstable jump.

        Along the converged path, each term by the trapezoid rule between steps n and
        n+1: external work from the equilibrium reactions; dissipation int Y d(omega)
        from the release Y(u) . (omega_n+1 - omega_n) at both ends, which is
        psi(u, kappa_n) - psi(u, kappa_n+1) since psi is linear in omega. An unstable
        jump has no path between its ends: it dissipates what it releases,
        W_ext - delta psi, which must not be negative (counted apart); per cell, in
        proportion to what its ends release there.
        """
        gap_test, e = self.gap_test, self.energy
        problem, solver = gap_test.problem, gap_test.solver
        sxx = gap_test.scene.loading.sigma_xx
        jump = res_jump
        external_n = e.external
        P_eq = solver.reaction() * self.depth
        side_force = float(gap_test.sigma_scale.value) * sxx * self.depth
        travel = gap_test.clip_travel()
        e.external += 0.5 * (e.P_eq + P_eq) * (solver.lam - self.state.lam_prev) \
            + 0.5 * (e.side_force + side_force) * (travel - e.travel)
        e.P_eq, e.side_force, e.travel = P_eq, side_force, travel
        kappa_n = problem.kappa_old.x.array.copy() if problem.has_history else None
        w_n = self.saved["w"] if self.saved else np.zeros_like(problem.w.x.array)
        # passes that did not settle: the state is in equilibrium with the last pass's
        # history, not with its own (committing that would start the next step far from
        # equilibrium, where Newton inverts cells); the next step's passes go on from it
        problem.advance(equilibrium=unsettled)
        psi_c = self._stored()
        psi = self._total(psi_c) if gap_test.model.has_potential else math.nan
        if problem.has_history:
            ends_c = (self.cells["stored"] - self._stored(w=w_n),
                      self._stored(kappa=kappa_n) - psi_c)
            ends = (self._total(ends_c[0]), self._total(ends_c[1]))
        if problem.has_history and not jump and not resolved:
            # the release at the step's two ends, psi(u, kappa_n) - psi(u, kappa_n+1) at
            # u_n and at u_n+1; ends that disagree by more than 3x mean the damage did not
            # grow along the step but snapped at one end (the last of the ligament
            # breaking at an end step, the predictor's error blind to it at the damage
            # cap): a jump, whatever its step size. A release below 0.1% of the stored
            # energy is left to the trapezoid (at the onset the external work's
            # quadrature error is larger than it)
            significant = abs(sum(ends)) > 2e-3 * max(e.stored, psi)
            jump = significant and abs(ends[1] - ends[0]) > 0.5 * abs(sum(ends))
        if jump:
            if gap_test.model.has_potential:  # what the balance leaves, dissipated
                released = e.external - external_n - (psi - e.stored)
                e.dissipated += released
            else:  # no balance to close: the secant energy its damage growth releases
                released = 0.5 * sum(ends)
                e.dissipated = math.nan
            e.released_in_jumps += released
            e.least_jump_release = min(e.least_jump_release, released)
            e.jumps += 1
        elif problem.has_history:
            e.dissipated += 0.5 * sum(ends) if gap_test.model.has_potential else math.nan
        if problem.has_history:
            # per cell: the trapezoid; a jump's release in proportion to its ends' there.
            # Without a potential the secant energy's release (no balance to close)
            release = 0.5 * (ends_c[0] + ends_c[1])
            if jump and gap_test.model.has_potential:
                share = np.maximum(release, 0.0)
                release = released * share / max(self._total(share), 1e-300)
            self.cells["dissipated"] += release
        e.stored = psi
        if self.cells:
            self.cells["stored"] = psi_c
        return jump

    # -- a converged step ---------------------------------------------------------------
    def commit(self, phase, res, err, cuts, passes=0, jump=False, unsettled=False,
               control=None, resolved=False) -> float:
        """Book a converged step: energy, the curve's row, stages, fields; return its
        force (N). A signal waits until the step is booked, so the summary, the curve and
        the history always hold the same steps."""
        with signals_deferred():
            return self._commit(phase, res, err, cuts, passes, jump, unsettled, control,
                                resolved)

    def _commit(self, phase, res, err, cuts, passes, jump, unsettled, control,
                resolved) -> float:
        gap_test, st = self.gap_test, self.state
        problem, solver = gap_test.problem, gap_test.solver
        comm = gap_test.comm
        jump = self._book_energy(jump, resolved, unsettled)
        st.step += 1
        P = solver.reaction() * self.depth
        dlam = solver.lam - st.lam_prev
        st.work_path += 0.5 * (P + st.P_prev) * dlam
        # eq. (1) as a displacement-controlled machine records it: a snap-back of the
        # computed path is a vertical drop at the largest grip travel so far, so only
        # travel beyond it does work (the force then on the branch below)
        if solver.lam > st.lam_max:
            if st.lam_prev >= st.lam_max:
                st.work += 0.5 * (P + st.P_prev) * dlam
            else:
                st.work += P * (solver.lam - st.lam_max)
            st.lam_max = solver.lam
        omega_m = omega_y = 0.0
        omega = None
        if problem.has_history:
            omega = problem.damage_values(problem.kappa_old.x.array).reshape(
                -1, 1 + len(gap_test.model.triads))
            omega_m = comm.allreduce(float(omega[:, 0].max()) if omega.size else 0.0, op=MPI.MAX)
            omega_y = comm.allreduce(float(omega[:, 1:].max()) if omega.size else 0.0, op=MPI.MAX)
            if gap_test.coarse is not None:
                _watch_coarse_cells(gap_test, omega, st)
        tips = self.regions.crack_tips(omega) if problem.has_history else (0.0, 0.0)
        e = self.energy
        row = dict(step=st.step, phase=phase, control=control or st.mode or "grip",
                   displacement_m=solver.lam, force_N=P, crack_left_m=tips[0],
                   crack_right_m=tips[1], crack_opening_m=gap_test.notch_opening(),
                   sigma_xx_Pa=float(gap_test.sigma_scale.value)
                   * gap_test.scene.loading.sigma_xx,
                   newton_iterations=res.iterations, cuts=cuts, max_omega_matrix=omega_m,
                   max_omega_yarn=omega_y, work_J=st.work, work_path_J=st.work_path,
                   external_work_J=e.external, stored_energy_J=e.stored,
                   dissipated_J=e.dissipated, implex_error=err, staggers=passes,
                   unstable_jump=int(jump), wall_s=time.perf_counter() - self.wall0)
        st.wall_s = row["wall_s"]
        st.factorisations = self.factorised_before + solver.n_factorisations
        st.lu_fallbacks = self.fallbacks_before + solver.linear.n_fallbacks
        self.n_rows += 1
        self.writer.row(row)
        n = st.step
        stage = False
        if omega_m > 0 and st.first_matrix is None:
            st.first_matrix, stage = n, True
        if omega_y >= 0.99 and st.first_rupture is None:
            st.first_rupture, stage = n, True
        if st.P_d is None and omega_m > 0 and P < st.P_prev and phase == "opening":
            st.P_d = st.P_prev
        if P > st.P_max:
            st.P_max, st.step_Pmax, st.W_Pmax = P, n, st.work
        elif st.step_Pmax == n - 1 and self.saved:
            # the previous step was the peak so far: write its fields (a stage of Fig. 6/7)
            with problem.temporarily(w=self.saved["w"], kappa_old=self.saved.get("kappa")):
                self.writer.fields(float(n - 1))
        self.saved["w"] = problem.unknowns_array()
        if problem.has_history:
            self.saved["kappa"] = problem.kappa_old.x.array.copy()
        if stage or n % self.writer.every == 0:
            self.writer.fields(float(n))
        st.P_prev, st.lam_prev = P, solver.lam
        st.n_newton += res.iterations
        if self.progress:
            self.progress(row)
        return P

    # -- the result ---------------------------------------------------------------------
    def summary(self, completed: bool, reason: str) -> dict:
        """summary.json's figures: P_d, P_max, W, G_f (and tared), cost, energies, stop reason."""
        gap_test, st, e, sol = self.gap_test, self.state, self.energy, self.gap_test.scene.solver
        C0H0 = self.C0 * self.H0
        # a load cell zeroed after the side load is hung reads P - F0
        W_tared = st.work - st.F0 * st.lam_max
        return dict(P_max_N=st.P_max, P_d_N=st.P_d,
                    G_f_J_m2=st.work / C0H0, W_J=st.work,
                    F0_N=st.F0, P_max_tared_N=st.P_max - st.F0, W_tared_J=W_tared,
                    G_f_tared_J_m2=W_tared / C0H0,
                    G_f_path_J_m2=st.work_path / C0H0, W_path_J=st.work_path,
                    W_to_P_max_J=st.W_Pmax, grip_travel_max_m=st.lam_max,
                    sigma_xx_Pa=gap_test.scene.loading.sigma_xx, completed=completed,
                    stop_reason=reason, n_steps=st.step, n_newton=st.n_newton,
                    n_dofs=gap_test.n_dofs, wall_s=time.perf_counter() - self.wall0,
                    jit_s=gap_test.jit_s,
                    n_factorisations=self.factorised_before + gap_test.solver.n_factorisations,
                    linear_solver=gap_test.linear_solver,
                    n_lu_fallbacks=self.fallbacks_before + gap_test.solver.linear.n_fallbacks,
                    step_P_max=st.step_Pmax, step_first_matrix_damage=st.first_matrix,
                    step_first_yarn_rupture=st.first_rupture, h_ref_m=gap_test.h_ref,
                    scheme=sol.scheme, control=sol.control,
                    strain=gap_test.scene.model.strain, external_work_J=e.external,
                    stored_energy_J=e.stored, dissipated_J=e.dissipated,
                    energy_balance_error=e.balance_error(),
                    energy_released_in_jumps_J=e.released_in_jumps,
                    least_jump_release_J=e.least_jump_release if e.jumps else None,
                    n_unstable_jumps=e.jumps,
                    tail_under_grip_control_from_step=st.grip_tail_step,
                    max_omega_matrix_unregularised=st.coarse_omega[0],
                    max_omega_yarn_unregularised=st.coarse_omega[1],
                    **(self.regions.split(self.cells["dissipated"]) if self.cells else {}))

    def close(self, completed: bool, reason: str, stop_mode=None) -> dict:
        """Write the last frame and summary.json, close the files; return the summary."""
        if self.n_rows:
            self.writer.fields(float(self.state.step))
        result = self.summary(completed, reason)
        result["stop_mode"] = None if stop_mode is None else dataclasses.asdict(stop_mode)
        result["run"] = run_info(self.gap_test.comm)
        bad = non_finite({k: result[k] for k in RESULT_FIGURES})
        if bad:  # an overflow is never a result
            result.update(completed=False, stop_reason=f"non-finite result ({bad})")
        self.writer.summary(result)
        self.writer.close()
        return result


def _critical_mode(gap_test: GapTest, saved: dict):
    """The tangent's critical mode at the last converged state of an implicit run, with
    every point on its loading surface loading (None for the other schemes, whose forms
    hold a history of their own, or before a step)."""
    problem = gap_test.problem
    if problem.scheme != "implicit" or not saved:
        return None
    problem.set_state_arrays(dict(w=saved["w"], kappa_old=saved.get("kappa")))
    if problem.has_history:
        problem.free_history()
        problem.follow_loading_surface()
    return gap_test.solver.critical_mode()


class _Regions:
    """Owned cells by place: the crack row |y| < band_size/2, the rest of the band
    |y| <= band_height/2, the rest of the specimen, and rows of band_size by distance
    from the crack line (cell midpoints)."""

    def __init__(self, msh, mesh_scene: MeshSettings, depth: float, tip: float,
                 mirrored: bool = False):
        """``depth``: what a cell's area (2D) or volume (3D) is multiplied by for the
        specimen's; ``mirrored``: the mesh is the right half, its tip stands for both."""
        from dolfinx import mesh as dmesh
        from dolfinx.fem import petsc as fem_petsc

        self.comm = msh.comm
        tdim = msh.topology.dim
        n = msh.topology.index_map(tdim).size_local
        mid = dmesh.compute_midpoints(msh, tdim, np.arange(compat.num_local_cells(msh),
                                                            dtype=np.int32))
        self.n_cells, self.x, self.tip, self.mirrored = len(mid), mid[:n, 0], tip, mirrored
        y = np.abs(mid[:n, 1])
        s, b = mesh_scene.band_size, mesh_scene.band_height / 2
        self.row = y < s / 2
        self.band = (y <= b) & ~self.row
        self.distance = np.minimum(np.floor(y / s + 0.5), np.ceil(b / s)).astype(int)
        self.n_rows = self.comm.allreduce(int(self.distance.max(initial=0)), op=MPI.MAX) + 1
        V0 = compat.scalar_space(msh, "DG", 0)
        vec = fem_petsc.assemble_vector(compat.form(ufl.TestFunction(V0) * ufl.dx(domain=msh)))
        self.volume = vec.array_r[compat.cell_dofs(V0)[:n, 0]] * depth  # m^3
        vec.destroy()

    def crack_tips(self, omega: np.ndarray) -> tuple[float, float]:
        """Crack length (m) from each notch tip, left and right: the farthest crack-row
        cell whose matrix is cracked (damage >= 0.9 at every point; yarns may still
        bridge it), its midpoint's distance from the tip; 0 where none is."""
        d = omega.reshape(self.n_cells, -1, omega.shape[1])[: self.row.size]
        broken = self.row & (d[..., 0].min(axis=1) >= 0.9)
        out = []
        for side in (-1.0, 1.0):
            x = side * self.x[broken & (side * self.x > 0)]
            reach = float(x.max()) - self.tip if x.size else 0.0
            out.append(self.comm.allreduce(max(reach, 0.0), op=MPI.MAX))
        return (out[1], out[1]) if self.mirrored else (out[0], out[1])

    def split(self, dissipated: np.ndarray) -> dict:
        """Summary keys: the dissipation (J) of the matrix and of the yarns, in each region
        and by distance row (``dissipated``: per owned cell, the two mechanisms)."""
        def total(mask, column=slice(None)):
            return self.comm.allreduce(float(dissipated[mask, column].sum()), op=MPI.SUM)

        every = np.ones(len(dissipated), bool)
        rows = np.bincount(self.distance, weights=dissipated.sum(axis=1), minlength=self.n_rows)
        rows = self.comm.allreduce(rows, op=MPI.SUM)
        return dict(dissipated_matrix_J=total(every, 0), dissipated_yarn_J=total(every, 1),
                    dissipated_crack_row_J=total(self.row),
                    dissipated_band_off_row_J=total(self.band),
                    dissipated_outside_band_J=total(~(self.row | self.band)),
                    dissipated_by_distance_row_J=[float(v) for v in rows])


def _watch_coarse_cells(gap_test: GapTest, omega, state) -> None:
    """Largest matrix and yarn damage in cells wider than h_ref (state.coarse_omega);
    warn once when one ruptures there: the band cannot regularise it (r would exceed 1),
    so that crack dissipates what its cell size makes it, and its snap-back may stop the
    solve. ``omega``: damage per local quadrature point, cell by cell."""
    comm = gap_test.comm
    local = omega.reshape(gap_test.coarse.size, -1, omega.shape[1])[gap_test.coarse]
    worst = [comm.allreduce(float(v.max()) if v.size else 0.0, op=MPI.MAX)
             for v in (local[..., 0], local[..., 1:])]
    before = state.coarse_omega
    state.coarse_omega = [max(a, b) for a, b in zip(before, worst, strict=True)]
    cap = gap_test.scene.solver.damage_cap
    if max(before) < cap <= max(worst):
        log.warning("damage reached the cap at step %d in cells wider than h_ref = %.3g m "
                    "(outside the crack band): not regularised; refine mesh.far_size or "
                    "widen mesh.band_height", state.step, gap_test.h_ref)
