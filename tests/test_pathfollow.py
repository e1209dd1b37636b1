"""Dissipation control: the snap-back bar on its exact path, a weak row that localises,
and the derivatives the bordered Newton relies on (finite differences)."""

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import pytest
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh
from dolfinx.fem import petsc as fem_petsc
from scipy.optimize import brentq

from fenics_triad import compat
from fenics_triad.fem.problem import TriadProblem
from fenics_triad.fem.strip import Strip
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene
from fenics_triad.model.constitutive import Effects, TriadComposite
from fenics_triad.model.knit import from_directions
from fenics_triad.model.parameters import Parameters, VolumeFraction

L, NY, WIDTH = 0.05, 9, 2e-3
H = L / NY  # the band: the middle row of cells


def _bar_model():
    """One yarn along y, no matrix, no Poisson coupling: the strip is exactly 1D (the
    stiff shear keeps the band's two triangles alike, test_strip.py)."""
    p = Parameters()
    p = dataclasses.replace(
        p, volume_fraction=VolumeFraction(0.0, 1.0),
        yarn=dataclasses.replace(p.yarn, nu_12=0.0, nu_23=0.0, G_12=2.75e9))
    return TriadComposite(p, from_directions([[0.0, 1.0, 0.0]], [1.0]),
                          Effects(False, True, False, False), plane=True)


def _omega(k, law):
    """Eq. (19) written out (independent of the UFL)."""
    ks = np.maximum(k, law.eps_N0)
    return np.where(k <= law.eps_N0, 0.0, np.where(
        k < law.eps_N1, (1 + law.R_drop) * (1 - law.eps_N0 / ks),
        1 - law.R_1 / ks * np.exp(-law.R_2 * (ks - law.eps_N0) ** law.q)))


class _ExactBar:
    """The bar's path with its band at strain e (history max(kappa0, e)): nominal stress,
    grip travel and the band's secant energy, small strain or Hencky (uniaxial: the
    band's stretch exp(e), the rest's elastic under the same nominal stress)."""

    def __init__(self, model, measure, kappa0):
        self.E, self.law = model.params.yarn.E_N, model.params.yarn_axial_damage
        self.measure, self.kappa0 = measure, kappa0

    def stretch(self, e):
        return np.exp(e) if self.measure == "hencky" else 1 + e

    def nominal(self, e):  # first Piola stress of the band
        T = self.E * (1 - _omega(max(self.kappa0, e), self.law)) * e
        return T / self.stretch(e) if self.measure == "hencky" else T

    def grip(self, e):
        P = self.nominal(e)
        if self.measure == "hencky":  # the rest: E ln(l) / l = P, on the branch l < e
            rest = brentq(lambda x: self.E * x / np.exp(x) - P, 0.0, 1.0) if P > 0 else 0.0
        else:
            rest = P / self.E
        return H * (self.stretch(e) - 1) + (L - H) * (self.stretch(rest) - 1)

    def secant_energy(self, e, k):  # band, per unit thickness (J/m)
        return 0.5 * self.E * (1 - _omega(k, self.law)) * e**2 * H * WIDTH


@pytest.mark.parametrize("measure", ["small", "hencky"])
def test_dissipation_control_follows_the_bar_s_snap_back_exactly(measure):
    """R_drop = 9.25 over 1% strain in a band 1/9 of the bar: under dissipation control
    each step releases its Delta tau, every converged state is on the exact path (the
    grip travels back), the bookkept dissipation is the band's fracture energy, and no
    step needs more than 6 Newton iterations."""
    model = _bar_model()
    law = model.params.yarn_axial_damage
    kappa0 = law.eps_N0 + 1e-4
    exact = _ExactBar(model, measure, kappa0)
    st = Strip(model, width=WIDTH, length=L, nx=1, ny=NY, band=(4 * H, 5 * H), measure=measure,
               scheme="implicit", kappa0=[kappa0], release=True, release_rtol=1e-10)
    # elastic to just below the band's onset, then the band's opening just past it: from
    # a state where nothing loads, no release can be asked for
    lam_onset = L * (exact.stretch(kappa0) - 1)
    assert st.follow([0.5 * lam_onset, 0.999 * lam_onset]).converged
    start = st.follow([H * (exact.stretch(kappa0 + 1e-6) - 1)], mode="opening")
    assert start.converged, start.reason
    # the band's whole release from onset to rupture, then 40 equal steps of it
    e = np.linspace(kappa0, 0.8, 400001)
    k = np.maximum.accumulate(e)
    psi0 = 0.5 * exact.E * e**2 * H * WIDTH
    omega = _omega(k, law)
    total = float(np.sum(0.5 * (psi0[1:] + psi0[:-1]) * np.diff(omega)))
    dtau = total * (1 - 1e-6) / 40
    path = st.follow([dtau] * 40, mode="dissipation")
    assert path.converged, path.reason
    P = np.array(path.force) / WIDTH
    lam = np.array(path.displacement)
    e_band = np.array(path.opening) / H
    if measure == "hencky":
        e_band = np.log(1 + e_band)
    assert np.all(np.diff(e_band) > 0)  # the band opens at every step
    P_exact = np.array([exact.nominal(x) for x in e_band])
    lam_exact = np.array([exact.grip(x) for x in e_band])
    assert np.max(np.abs(P - P_exact)) < 1e-6 * P_exact.max()
    assert np.max(np.abs(lam - lam_exact)) < 1e-6 * lam_exact.max()
    assert lam.min() < 0.5 * lam.max()  # the grip came back: a snap-back, traced
    assert np.max(np.abs(np.diff(lam))) < 0.2 * lam.max()  # in steps, not a jump
    # each step released its Delta tau, the released secant energy as computed here
    released = np.array(path.released)
    np.testing.assert_allclose(released, dtau, rtol=1e-6)
    k_band = np.maximum.accumulate(np.concatenate([[kappa0 + 1e-6], e_band]))
    analytic = [exact.secant_energy(x, k_band[i]) - exact.secant_energy(x, k_band[i + 1])
                for i, x in enumerate(e_band)]
    np.testing.assert_allclose(released, analytic, rtol=1e-6)
    # the bookkeeping (trapezoid of both ends' releases) adds up to the fracture energy
    D = path.dissipated[-1]
    assert D == pytest.approx(total, rel=5e-3)
    assert max(path.iterations) <= 6
    # and the grip's work along the path is what the band stored less what it released
    W, S = np.array(path.external_work), np.array(path.stored_energy) - start.stored_energy[-1]
    assert np.max(np.abs(W - S - np.array(path.dissipated))) < 5e-3 * total
    st.destroy()


def _bar_past_onset(model):
    """The bar strip (band in the middle row) loaded elastically to just below its onset,
    then opened just past it (small strain): (strip, its exact path, the axial law)."""
    law = model.params.yarn_axial_damage
    kappa0 = law.eps_N0 + 1e-4
    st = Strip(model, width=WIDTH, length=L, nx=1, ny=NY, band=(4 * H, 5 * H),
               scheme="implicit", kappa0=[kappa0], release=True)
    exact = _ExactBar(model, "small", kappa0)
    assert st.follow([0.999 * L * (exact.stretch(kappa0) - 1)]).converged
    assert st.follow([H * (kappa0 + 1e-6)], mode="opening").converged
    return st, exact, law


def test_the_release_kept_per_state_is_the_one_assembled_there():
    """BorderedNewton.released() keeps D for the state it was assembled at: after a
    dissipation step, after a change of the state and after a change of the history
    bounds it equals a fresh assembly of the release form (a stale value would steer a
    step to the wrong release)."""
    st, exact, law = _bar_past_onset(_bar_model())
    s, p = st.solver, st.problem

    def fresh():
        return p.mesh.comm.allreduce(fem.assemble_scalar(p.release_form), op=MPI.SUM)

    path = st.follow([2e-4 * H * WIDTH * exact.E * law.eps_N0 ** 2] * 2, mode="dissipation")
    assert path.converged, path.reason
    # the step released something, so the history bounds moved off kappa_n
    for change in ("none", "state", "bounds", "history"):
        if change == "state":
            p.w.x.array[:] *= 1.001
        elif change == "bounds":
            p.kappa_lower.x.array[:] = p.kappa_old.x.array + 2e-3
        elif change == "history":
            p.kappa_old.x.array[:] -= 1e-3
        value = s.released()
        assert value == pytest.approx(fresh(), rel=1e-12, abs=1e-300), change
        assert s.released() == value  # asked again: the same
    st.destroy()


@pytest.mark.serial
def test_the_critical_mode_is_the_tangent_s_eigenpair_nearest_zero():
    """BorderedNewton.critical_mode (inverse iteration on the factorisation, what a stalled
    run reports) against a dense eigen-decomposition of the same assembled tangent's free
    block, on the bar (a fifth of it matrix, so e33 is stiff) softening past its peak: the
    eigenvalue, and each field's share."""
    bar = _bar_model()
    model = TriadComposite(dataclasses.replace(bar.params,
                                               volume_fraction=VolumeFraction(0.2, 0.8)),
                           bar.triads, bar.effects, plane=True)
    st, exact, law = _bar_past_onset(model)
    dtau = 0.05 * H * WIDTH * exact.E * law.eps_N0 ** 2
    assert st.follow([dtau] * 3, mode="dissipation").converged
    s, p = st.solver, st.problem
    p.free_history()
    mode = s.critical_mode(iterations=200)
    assert mode is not None
    dense = s.A.convert("dense", PETSc.Mat())
    K = dense.getDenseArray().copy()  # a view of PETSc's memory, freed with the Mat
    dense.destroy()
    free = np.setdiff1d(np.arange(K.shape[0]), s._bc_rows)
    root = np.sqrt(np.abs(np.diag(K)[free]))
    Ks = K[np.ix_(free, free)] / np.outer(root, root)
    lam, vecs = np.linalg.eig(Ks)
    k = int(np.argmin(np.abs(lam)))
    assert abs(lam[k].imag) < 1e-9 * abs(lam).max()
    assert np.sort(np.abs(lam))[1] > 1.5 * abs(lam[k])  # a mode of its own
    assert mode.ratio == pytest.approx(lam[k].real, rel=1e-6)
    v = np.zeros(K.shape[0])
    v[free] = np.real(vecs[:, k]) / np.linalg.norm(np.real(vecs[:, k]))
    for name, dofs, _ in p.unknowns():
        share = float(v[dofs] @ v[dofs])
        assert mode.shares[name] == pytest.approx(share, rel=1e-6, abs=1e-12), name
    assert sum(mode.shares.values()) == pytest.approx(1.0, rel=1e-9)
    st.destroy()


def _two_rows():
    """A strip with two weak rows whose peaks are 0.1% apart (the weaker in the band):
    (strip, the weaker row's history, the stronger's, the weaker's peak stress)."""
    model = _bar_model()
    law = model.params.yarn_axial_damage
    E = model.params.yarn.E_N
    k_weak = law.eps_N0 + 1e-4  # the peak of a row is at its head start

    def peak(k):
        return E * (1 - _omega(k, law)) * k
    k_strong = brentq(lambda k: peak(k) - 1.001 * peak(k_weak), law.eps_N0, k_weak)
    rows = [((2 * H, 3 * H), [k_strong]), ((6 * H, 7 * H), [k_weak])]
    st = Strip(model, width=WIDTH, length=L, nx=1, ny=NY, band=(6 * H, 7 * H), scheme="implicit",
               weak_rows=rows, release=True)
    return st, k_weak, k_strong, peak(k_weak)


def test_the_weaker_of_two_rows_localises_and_the_other_unloads():
    """Two weak rows whose peaks are 0.1% apart: under dissipation control all damage
    goes to the weaker one, the other keeps its history (it unloads elastically)."""
    st, k_weak, k_strong, peak_weak = _two_rows()
    assert st.follow([0.5 * L * k_weak, 0.999 * L * k_weak]).converged
    assert st.follow([H * (k_weak + 1e-6)], mode="opening").converged
    path = st.follow([1e-3 * peak_weak * H * WIDTH] * 30, mode="dissipation")
    assert path.converged, path.reason
    p = st.problem
    y = dmesh.compute_midpoints(st.mesh, 2, np.arange(compat.num_local_cells(st.mesh),
                                                       dtype=np.int32))[:, 1]
    kappa = p.kappa_old.x.array[p._q_index].max(axis=1)
    strong = (y > 2 * H) & (y < 3 * H)
    weak = (y > 6 * H) & (y < 7 * H)
    comm = st.mesh.comm
    grown_strong = comm.allreduce(float(np.max(kappa[strong] - k_strong, initial=0.0)),
                                  op=MPI.MAX)
    grown_weak = comm.allreduce(float(np.min(kappa[weak] - k_weak, initial=np.inf)), op=MPI.MIN)
    assert grown_strong == 0.0  # the stronger row never loaded past its history
    assert grown_weak > 5e-3  # the weaker row softened through its drop
    st.destroy()


def _two_rows_path(margin):
    """The two weak rows of the test above followed under dissipation control with each
    solve freezing the cells that ``margin`` times their drive does not damage (None:
    none): (grips, histories, most cells frozen in a step)."""
    st, k_weak, _, peak_weak = _two_rows()
    st.solver.active_margin = margin
    grips, kappas, frozen = [], [], 0
    for targets, mode in (([0.5 * L * k_weak, 0.999 * L * k_weak], "grip"),
                          ([H * (k_weak + 1e-6)], "opening"),
                          ([1e-3 * peak_weak * H * WIDTH] * 12, "dissipation")):
        for target in targets:
            assert st.follow([target], mode=mode).converged
            grips.append(st.solver.lam)
            kappas.append(st.problem.kappa_old.x.array.copy())
            frozen = max(frozen, st.mesh.comm.allreduce(
                int((~st.problem.active_cells()).sum()), op=MPI.SUM))
    st.destroy()
    return np.array(grips), np.array(kappas), frozen


@pytest.mark.parametrize("margin", [1.0, 1.25])
def test_frozen_cells_leave_the_converged_path_as_it_is(margin):
    """Each solve freezes the cells where the drive grows no damage (their history held,
    no damage derivative, no release). Along the two rows' path the grip and every
    history are those of solves with every cell active, to Newton's tolerance; with the
    margin 1.0 the loading cells start frozen too and are woken once the solve has
    converged."""
    grips, kappas, frozen = _two_rows_path(margin)
    grips_all, kappas_all, frozen_all = _two_rows_path(None)
    assert frozen_all == 0 and frozen > 0
    np.testing.assert_allclose(grips, grips_all, rtol=1e-7, atol=0.0)
    np.testing.assert_allclose(kappas, kappas_all, rtol=0.0, atol=1e-9)


def _one_triad_square(n, effects, triad):
    """An n x n unit square with its right side tagged 3 (its ds measure) and a one-triad
    model: a problem small enough to compile and check forms in seconds."""
    msh = dmesh.create_rectangle(MPI.COMM_WORLD, [[0, 0], [1, 1]], [n, n])
    right = dmesh.locate_entities_boundary(msh, 1, lambda x: np.isclose(x[0], 1.0))
    facets = dmesh.meshtags(msh, 1, right, np.full(right.size, 3, dtype=np.int32))
    ds = ufl.Measure("ds", domain=msh, subdomain_data=facets)
    model = TriadComposite(triads=from_directions([triad], [1.0], [effects.geometric_stage]),
                           effects=effects, plane=True)
    return msh, ds, model


def test_the_split_forms_of_frozen_cells_are_the_held_forms():
    """Residual, tangent, release and its gradient with half the cells frozen equal the
    forms with every cell active and those cells' history held at kappa_n; with it free
    they differ (the frozen part is not the active part). The residual is the one
    compiled whole, without the split and with the dead load on a tagged side, which
    the problem compiles as a form of its own."""
    effects, triad, stretch, below = SEGMENTS["geometric triad softening"]
    msh, ds, model = _one_triad_square(2, effects, triad)
    # a dead load on a tagged side: the split keeps the facet integrals
    p = TriadProblem(msh, model, "hencky", scheme="implicit", release=True,
                     external=lambda v: 1e5 * v[0] * ds(3))
    _set_stretch(p, stretch, 2)
    p.kappa_old.x.array[:] = np.maximum(p.drive_values() - below, 0.0)
    n = compat.num_local_cells(p.mesh)
    y = dmesh.compute_midpoints(p.mesh, 2, np.arange(n, dtype=np.int32))[:, 1]
    active = y > 0.5
    comps = np.zeros(p.kappa_old.x.array.size, dtype=bool)
    comps[p._q_index[~active].ravel()] = True

    def assembled():
        A = fem_petsc.assemble_matrix(p.jacobian)
        A.assemble()
        D = p.mesh.comm.allreduce(fem.assemble_scalar(p.release_form), op=MPI.SUM)
        return A, _residual(p), D, _vector(p.release_gradient)

    p.free_history()
    free = assembled()
    p.hold_history(comps)
    held = assembled()
    # the residual compiled whole, without the split, the load included
    v = ufl.split(p.R_internal.arguments()[0])[0]  # the residual's own test function
    whole = _vector(compat.form(p.R_internal - 1e5 * v[0] * ds(3)))
    whole.axpy(-1.0, held[1])
    assert whole.norm() <= 1e-12 * held[1].norm()
    p.set_active_cells(active)
    np.testing.assert_array_equal(p.frozen_components(), comps)
    split = assembled()
    for a, b, c in zip(held, split, free):
        if isinstance(a, float):
            assert abs(b - a) <= 1e-12 * abs(c) and abs(c - a) > 1e-3 * abs(c)
            continue
        b.axpy(-1.0, a)
        c.axpy(-1.0, a)
        assert b.norm() <= 1e-12 * a.norm() and c.norm() > 1e-6 * a.norm()
    assert held[2] > 0.0


def test_the_residual_with_a_dead_load_is_the_one_compiled_as_one_form():
    """The residual the problem assembles (its model's, minus the load's form) equals the
    residual and the load compiled together."""
    effects, triad, stretch, _ = SEGMENTS["geometric triad softening"]
    msh, ds, model = _one_triad_square(3, effects, triad)
    load = fem.Constant(msh, compat.ScalarType(2e5))
    p = TriadProblem(msh, model, "hencky", scheme="implex",
                     external=lambda v: load * v[0] * ds(3))
    _set_stretch(p, stretch, 2)
    v = ufl.split(p.R_internal.arguments()[0])[0]
    whole = _vector(compat.form(p.R_internal - load * v[0] * ds(3)))
    b = _residual(p)
    assert _vector(p.external_load).norm() > 1e-3 * whole.norm()  # the load counts
    b.axpy(-1.0, whole)
    assert b.norm() <= 1e-12 * whole.norm()


# -- finite-difference checks of the tangent and of the release's derivative ------------

def _homogeneous_problem(effects, measure, dim, triad):
    comm = MPI.COMM_WORLD
    if dim == 2:
        msh = dmesh.create_rectangle(comm, [[0, 0], [1, 1]], [2, 2])
    else:
        msh = dmesh.create_box(comm, [[0, 0, 0], [1, 1, 1]], [1, 1, 1])
    model = TriadComposite(triads=from_directions([triad], [1.0], [effects.geometric_stage]),
                           effects=effects, plane=dim == 2)
    return TriadProblem(msh, model, measure, scheme="implicit", release=True)


def _set_stretch(p, stretch, dim):
    """u = (F - I) x with F = diag(lx, ly[, lz]) plus a small shear (no symmetry left)."""
    lx, ly = stretch
    if dim == 2:
        p.w.sub(0).interpolate(lambda x: np.vstack([(lx - 1) * x[0] + 0.01 * x[1],
                                                    (ly - 1) * x[1] + 0.02 * x[0]]))
        p.w.sub(1).interpolate(lambda x: np.full(x.shape[1], -0.05))
    else:
        p.w.interpolate(lambda x: np.vstack([(lx - 1) * x[0] + 0.01 * x[1],
                                             (ly - 1) * x[1] + 0.02 * x[0],
                                             -0.05 * x[2]]))
    p.w.x.scatter_forward()


class _ScriptedSolver:
    """A BorderedNewton stand-in whose solves return scripted results (converged,
    iterations, released) and record the hold each was asked for."""

    def __init__(self, script):
        self.script, self.holds, self.lam, self.c = list(script), [], 0.0, object()
        self.limits = []  # the max_iterations each solve was given
        self._released = 0.0
        self.p = _ScriptedProblem()

    def solve(self, target, mode, max_iterations=None, hold=False):
        from fenics_triad.fem.solver import NewtonResult

        converged, iterations, released = self.script.pop(0)
        self.holds.append((mode, hold))
        self.limits.append(max_iterations)
        self._released = released if released is not None else target
        return NewtonResult(converged, iterations, 0.0, "" if converged else "no convergence")

    def released(self):
        return self._released

    def opening(self):
        return 0.0

    def state(self):
        return self.p.w.x.array.copy(), self.lam

    def set_state(self, w, lam):
        self.p.w.x.array[:] = w
        self.lam = lam


def _ScriptedProblem():
    return SimpleNamespace(scheme="implicit", has_history=True, release_form=object(),
                           w=SimpleNamespace(x=SimpleNamespace(array=np.zeros(3))),
                           update=lambda: None, min_jacobian=lambda: 1.0)


def test_dissipation_steps_hold_cycling_points_from_their_first_solve():
    """DissipationPath: a dissipation solve holds the points that cycle from its first
    attempt (an opening solve follows their drive first); a step cut on the way counts
    every attempt's iterations, so the next one is shrunk once more (19 against a
    target of 4: by the rule's floor, 0.5)."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings

    solver = _ScriptedSolver([(True, 3, 0.2),  # an opening step that releases 0.2
                              (False, 16, None), (True, 3, None)])  # failed, then cut
    path = DissipationPath(solver, PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0,
                                                switch_release=1e-3))
    first = path.step()
    path.accepted(first, 1e-5)
    assert first.mode == "opening" and path.mode == "dissipation"
    second = path.step()
    path.accepted(second, 1e-6)
    assert solver.holds == [("opening", False), ("dissipation", True), ("dissipation", True)]
    assert second.cuts == 1 and second.size == pytest.approx(0.1)
    assert second.result.iterations == 19
    assert path.sizes["dissipation"] == pytest.approx(0.05)



@pytest.mark.parametrize("hard", [False, True])
def test_quick_steps_after_a_cut_grow_back_to_the_cut_step_s_size(hard):
    """DissipationPath: after a step that converged at 0.1 after a cut (the next sized
    0.05), a step within the target grows by ``recovery`` up to 0.1, and the rule's own
    growth (0.5^((n - 4)/4) for n = 3) takes over there; a step over the target in
    between (``hard``) ends the recovery: the usual rule from there. The controller
    goes on so from its checkpointed state."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings

    quick = 0.5 ** (-1 / 4)
    solver = _ScriptedSolver([(True, 3, 0.2), (False, 16, None), (True, 3, None)]
                             + ([(True, 6, None)] if hard else []) + [(True, 3, None)] * 3)
    path = DissipationPath(solver, PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0,
                                                switch_release=1e-3))
    path.accepted(path.step(), 1e-5)
    path.accepted(path.step(), 1e-6)
    assert path.sizes["dissipation"] == pytest.approx(0.05)
    # on from the controller's checkpoint state, as a restart goes on
    state, arrays = json.loads(json.dumps(path.state())), path.trail_arrays()
    path = DissipationPath(solver, path.settings)
    path.restore(state, arrays)
    if hard:
        path.accepted(path.step(), 1e-6)
        expected = [0.05 * 0.5 ** 0.5 * quick ** k for k in (1, 2, 3)]
    else:
        expected = [0.1, 0.1 * quick, 0.1 * quick ** 2]
    sizes = []
    for _ in range(3):
        path.accepted(path.step(), 1e-6)
        sizes.append(path.sizes["dissipation"])
    assert sizes == pytest.approx(expected, rel=1e-12)
    assert not solver.script

@pytest.mark.parametrize("iterations", [5, 8])
def test_steps_drifted_to_the_floor_hand_over_to_opening_control(iterations):
    """DissipationPath: converged dissipation steps just over the target (5 iterations
    against 4: shrunk by 0.5^(1/4) each) drift below 1e-2 switch_release, and there
    opening control goes on from the last opening increment, as it does where a cut
    reaches that floor (else the steps shrink on to round-off, releasing nothing).
    Steps that struggle (8 iterations: halved each) are a snap under way and stay under
    dissipation control below the floor."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings

    factor = 0.5 ** ((iterations - 4) / 4)
    n = int(np.ceil(np.log(1e-5 / 0.2) / np.log(factor)))  # steps to below 1e-5
    solver = _ScriptedSolver([(True, 3, 0.2)] + [(True, iterations, None)] * n)
    path = DissipationPath(solver, PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0,
                                                switch_release=1e-3))
    path.accepted(path.step(), 1e-5)
    modes = []
    for _ in range(n):
        out = path.step()
        path.accepted(out, 2e-6)
        modes.append(path.mode)
    assert out.mode == "dissipation" and out.size == pytest.approx(0.2 * factor ** (n - 1))
    assert path.sizes["dissipation"] < 1e-5 <= out.size
    if iterations == 5:
        assert modes == ["dissipation"] * (n - 1) + ["opening"]
        assert path.sizes["opening"] == 2e-6
    else:
        assert modes == ["dissipation"] * n


@pytest.mark.parametrize("snaps", [True, False])
def test_a_step_cut_max_cuts_times_ends_in_the_jump_once(snaps, monkeypatch):
    """DissipationPath: a dissipation step that fails max_cuts times at the attempt limit,
    and again max_cuts times with attempts of max_iterations, ends in the unstable jump
    (fixed-point passes at the grip's place) with every attempt's iterations; where
    nothing snaps there (the jump gives nothing) the step goes on being cut, and the jump
    is not tried again."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings, StepOutcome
    from fenics_triad.fem.solver import NewtonResult

    failures = [(False, 16, None)] * 2 + [(False, 40, None)] * 2
    solver = _ScriptedSolver([(True, 3, 0.2)] + failures
                             + ([] if snaps else [(False, 40, None), (True, 5, None)]))
    settings = PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0, switch_release=1e-3,
                            max_cuts=2, patient_cuts=2)
    path = DissipationPath(solver, settings)
    jumps = []

    def jump(w_n, lam_n, spent, cuts):
        jumps.append((spent, cuts))
        return StepOutcome("jump", 0.0, NewtonResult(True, spent, 0.0), cuts, 0.05) \
            if snaps else None

    monkeypatch.setattr(path, "_jump", jump)
    path.accepted(path.step(), 1e-5)
    assert path.mode == "dissipation"
    out = path.step()
    assert jumps == [(112, 2)] and not solver.script
    assert solver.limits[1:5] == [10, 10, 40, 40]
    if snaps:
        assert out.mode == "jump" and out.released == 0.05
        assert path.mode == "dissipation" and path.sizes["dissipation"] == 1e-3
    else:
        assert out.mode == "dissipation" and out.cuts == 3 and out.result.iterations == 157
        assert out.size == pytest.approx(0.2 / 8)


def test_a_patient_retry_is_cut_patient_cuts_times_before_the_jump(monkeypatch):
    """DissipationPath: the patient retry of a step that failed max_cuts times goes to
    the jump after patient_cuts cuts; a later step that is patient from the start (the
    hard stretch goes on) has max_cuts cuts before the jump."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings, StepOutcome
    from fenics_triad.fem.solver import NewtonResult

    settings = PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0, switch_release=1e-3,
                            max_cuts=5, patient_cuts=2)
    solver = _ScriptedSolver([(True, 3, 0.2)] + [(False, 10, None)] * 5
                             + [(False, 40, None)] * 2 + [(False, 40, None)] * 5)
    path = DissipationPath(solver, settings)
    jumps = []

    def jump(w_n, lam_n, spent, cuts):
        jumps.append((spent, cuts))
        return StepOutcome("jump", 0.0, NewtonResult(True, spent, 0.0), cuts, 0.05)

    monkeypatch.setattr(path, "_jump", jump)
    path.accepted(path.step(), 1e-5)
    solver.limits.clear()
    out = path.step()
    assert out.mode == "jump" and jumps == [(5 * 10 + 2 * 40, 2)]
    assert solver.limits == [10] * 5 + [40] * 2
    path.accepted(out, 0.0)
    assert path.attempt_limit == 40  # the hard stretch goes on
    path.step()
    assert jumps[-1] == (5 * 40, 5) and not solver.script


def test_a_step_no_control_finds_within_the_attempt_limit_is_tried_patiently():
    """DissipationPath: where every control has been cut to its floor with attempts of
    attempt_limit iterations, the step is tried again from its start with attempts of
    max_iterations (a Newton cycle about the tolerance can take more to leave), and the
    following steps too, until one converges within the attempt limit at its first
    attempt; only then are attempts cut at attempt_limit again."""
    from fenics_triad.errors import SolverStopped
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings

    settings = PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0, switch_release=1e-3,
                            max_cuts=100)

    def in_dissipation():
        solver = _ScriptedSolver([(True, 3, 0.2)])
        path = DissipationPath(solver, settings)
        path.accepted(path.step(), 1e-5)
        assert path.mode == "dissipation" and path.sizes["dissipation"] == 0.2
        path._jump = lambda *args: None  # nothing snaps
        solver.limits.clear()
        return solver, path

    # nothing converges: dissipation cut to its floor, opening to its, and so on (4
    # changes of control), then all of it again with the longer attempts, then the stop
    solver, path = in_dissipation()
    solver.script = [(False, 10, None)] * 400
    with pytest.raises(SolverStopped):
        path.step()
    short = solver.limits.count(10)
    assert short > 8 and solver.limits == [10] * short + [40] * short
    solver, path = in_dissipation()
    solver.script = [(False, 10, None)] * short + [(True, 16, None), (True, 12, None),
                                                    (True, 3, None), (True, 3, None)]
    out = path.step()
    assert solver.limits == [10] * short + [40]
    assert out.mode == "dissipation" and out.size == 0.2 and out.cuts == 0
    path.accepted(out, 1e-6)
    for limit in (40, 40, 10):  # a step past the limit stays patient, one within it not
        path.accepted(path.step(), 1e-6)
        assert solver.limits[-1] == limit
    assert not solver.script


def test_an_opening_step_refused_for_its_release_is_taken_where_nothing_else_is():
    """DissipationPath: an opening step that releases more than release_cap hands over to
    dissipation control; where that finds no state down to its floor, the opening step
    handed back is taken after all (a converged state), not refused again and ended in
    the jump."""
    from fenics_triad.fem.pathfollow import DissipationPath, PathSettings

    settings = PathSettings(1e-5, 1e-3, 1e-9, release_cap=1.0, switch_release=1e-3,
                            max_cuts=100)
    floor = int(np.ceil(np.log2(settings.release_cap / (1e-2 * settings.switch_release))))
    solver = _ScriptedSolver([(True, 3, 5.0)] + [(False, 10, None)] * floor
                             + [(True, 4, 5.0)])
    path = DissipationPath(solver, settings)
    out = path.step()
    assert [m for m, _ in solver.holds] == ["opening"] + ["dissipation"] * floor + ["opening"]
    assert not solver.script
    assert out.mode == "opening" and out.released == 5.0 and out.size == 1e-5
    assert out.result.iterations == 3 + 10 * floor + 4 and out.cuts == floor + 1
    path.accepted(out, 1e-5)
    assert path.mode == "dissipation" and path.sizes["dissipation"] == settings.release_cap
    # without dissipation control's failure in between, the same step is refused
    solver = _ScriptedSolver([(True, 3, 5.0), (True, 2, 0.5)])
    out = DissipationPath(solver, settings).step()
    assert out.mode == "dissipation" and out.cuts == 1 and out.released == 0.5


@pytest.mark.parametrize("hold", [False, True])
def test_points_that_cycle_follow_their_drive_or_are_held(hold):
    """HistoryBounds: a component that turns between loading and unloading twice follows
    its drive from then on (below kappa_n too), or, asked to hold, stays at kappa_n; one
    that turned once is left free (max(kappa_n, drive))."""
    from fenics_triad.fem.solver import HistoryBounds
    p = _homogeneous_problem(Effects(True, True, True, False), "hencky", 2, [0.0, 1.0, 0.0])
    _set_stretch(p, (1.0, 1.10), 2)
    p.kappa_old.x.array[:] = p.drive_values()  # every component at its kink
    kappa_n = p.kappa_old.x.array.copy()
    # every cell active (below the onset a cell would be frozen, its history held)
    bounds = HistoryBounds(p, max_flips=2, hold=hold, margin=None)
    assert not bounds.observe()  # at kappa_n: not loading
    for stretch in (1.11, 1.09):  # loading, then unloading: two turns where it moves
        _set_stretch(p, (1.0, stretch), 2)
        changed = bounds.observe()
    moved = np.abs(p.drive_values() - kappa_n) > 1e-9
    assert changed and moved.any()
    held, following = p.history_mode()
    cycled = moved & (bounds.flips >= 2)
    assert cycled.any()
    if hold:
        assert np.all(held[cycled]) and not following.any()
        np.testing.assert_array_equal(p.history_in_forms(p.drive_values())[cycled],
                                      kappa_n[cycled])
    else:
        assert np.all(following[cycled]) and not held.any()
        below = cycled & (p.drive_values() < kappa_n)
        assert below.any()  # unloading at the end: they follow below kappa_n
        np.testing.assert_array_equal(p.history_in_forms(p.drive_values())[below],
                                      p.drive_values()[below])
    free = ~cycled
    np.testing.assert_array_equal(p.history_in_forms(p.drive_values())[free],
                                  np.maximum(kappa_n, p.drive_values())[free])


@pytest.mark.parametrize("dim", [2, 3])
def test_a_point_is_switched_alone_in_a_cell_of_several(dim):
    """HistoryBounds.switch and mismatch work point by point where a cell has several
    quadrature points (a degree-2 rule): switching one point changes its components
    and no other's, and the mismatch has one entry per point."""
    from fenics_triad.fem.solver import HistoryBounds
    effects = Effects(True, True, True, False)
    model = TriadComposite(triads=from_directions([[0.0, 1.0, 0.0]], [1.0]),
                           effects=effects, plane=dim == 2)
    comm = MPI.COMM_WORLD
    msh = dmesh.create_rectangle(comm, [[0, 0], [1, 1]], [2, 2]) if dim == 2 else \
        dmesh.create_box(comm, [[0, 0, 0], [1, 1, 1]], [1, 1, 1])
    p = TriadProblem(msh, model, "hencky", degree=2, quadrature_degree=2,
                     scheme="implicit", release=True)
    _set_stretch(p, (1.0, 1.10), dim)
    bounds = HistoryBounds(p, hold=True, margin=None)
    n_cells = compat.num_local_cells(msh)
    n_points = p.kappa_old.x.array.size // model.n_history
    assert n_points > n_cells  # several points per cell
    p.hold_history(np.ones(p.kappa_old.x.array.size, dtype=bool))
    _, _, per_point = bounds.mismatch()
    assert per_point.shape == (n_points,)
    chosen = np.zeros(n_points, dtype=bool)
    chosen[n_points // 2 + 1] = True
    bounds.switch(chosen)
    held, following = p.history_mode()
    comp = p.history_components(chosen)
    assert comp.sum() == model.n_history
    assert following[comp].all() and not following[~comp].any() and held[~comp].all()


def _vector(form):
    b = fem_petsc.assemble_vector(form)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    return b


def _residual(problem):
    """The residual the solver assembles: the internal virtual work minus the dead
    load's."""
    b = fem_petsc.create_vector(problem.residual)
    problem.assemble_residual(b)
    return b


# (effects, triad direction, stretch (x, y), history below the drive by): a state in
# each segment of each law; the history just below the drive makes the point load
SEGMENTS = {
    "matrix before onset": (Effects(True, False, False, False), [0, 1, 0], (1.0, 1.5), 0.0),
    "matrix softening": (Effects(True, False, False, False), [0, 1, 0], (1.0, 2.05), 1e-3),
    "matrix at the cap": (Effects(True, False, False, False), [0, 1, 0], (1.0, 2.3), 1e-3),
    "axial before onset": (Effects(False, True, False, False), [0, 1, 0], (1.0, 1.3), 0.0),
    "axial drop (stage 2)": (Effects(False, True, False, False), [0, 1, 0], (1.0, 1.4997), 1e-4),
    "axial tail (stage 3)": (Effects(False, True, False, False), [0, 1, 0], (1.0, 1.56), 1e-3),
    "transverse before onset": (Effects(False, False, True, False), [1, 0, 0], (1.0, 1.1), 0.0),
    "transverse softening": (Effects(False, False, True, False), [1, 0, 0], (1.0, 1.28), 1e-3),
    "transverse at the cap": (Effects(False, False, True, False), [1, 0, 0], (1.0, 1.5), 1e-3),
    "geometric triad softening": (Effects(False, True, True, True), [0, 1, 0], (1.0, 1.56), 1e-3),
}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("segment", list(SEGMENTS))
def test_tangent_and_release_derivative_match_finite_differences(segment, dim):
    """The consistent tangent K = dR/dw and h = dD/dw (D: the step's released secant
    energy) against central differences (1e-6) at states in each segment of each law."""
    effects, triad, stretch, below = SEGMENTS[segment]
    p = _homogeneous_problem(effects, "hencky", dim, triad)
    _set_stretch(p, stretch, dim)
    drive = p.drive_values()
    p.kappa_old.x.array[:] = np.maximum(drive - below, 0.0) if below else 0.0
    p.free_history()
    damage = p.damage_values(np.maximum(p.kappa_old.x.array, drive))
    A = fem_petsc.assemble_matrix(p.jacobian)
    A.assemble()
    h = _vector(p.release_gradient)
    d = p.w.copy()
    d.x.array[:] = np.random.default_rng(3).normal(size=d.x.array.size)
    d.x.scatter_forward()
    dv = compat.petsc_vec(d)
    Kd = A.createVecLeft()
    A.mult(dv, Kd)
    w0, eps = p.w.x.array.copy(), 1e-7
    R, D = [], []
    for sign in (1, -1):
        p.w.x.array[:] = w0 + sign * eps * d.x.array
        R.append(_vector(p.residual))
        D.append(p.mesh.comm.allreduce(fem.assemble_scalar(p.release_form), op=MPI.SUM))
    R[0].axpy(-1.0, R[1])
    R[0].scale(1 / (2 * eps))
    R[0].axpy(-1.0, Kd)
    assert Kd.norm() > 0
    assert R[0].norm() <= 1e-6 * Kd.norm(), segment
    hd = h.dot(dv)
    dD = (D[0] - D[1]) / (2 * eps)
    if below and "cap" not in segment:  # the point loads: damage grows and releases
        assert abs(hd) > 0
    if "cap" in segment:  # broken: nothing left to release, whatever the strain does
        assert hd == 0.0 and dD == 0.0
    assert abs(dD - hd) <= 1e-6 * max(abs(hd), 1e-300) + 1e-12, (segment, dD, hd)
    # the segment is what it says: onset not reached, softening, or broken
    if "before onset" in segment:
        assert damage.max() == 0.0
    elif "cap" in segment:
        assert damage[:, 1:].max() >= 0.999 or damage[:, 0].max() >= 0.999
    else:
        assert 0.0 < damage.max() < 0.999


# -- the gap test under dissipation control ----------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "demos" / "gap_test_quick.toml"
CLI = [sys.executable, "-m", "fenics_triad.cli"]
MPIRUN = [shutil.which("mpirun") or "mpirun", "-n", "2", "--oversubscribe"]
MPI_ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
DISSIPATION = ['solver.scheme="implicit"', 'solver.control="dissipation"',
               'model.band_start="peak"']


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_a_stopped_run_reports_its_tangent_s_critical_mode(tmp_path):
    """A dissipation-controlled run that cannot go on (here: solver.max_steps) reports the
    eigenpair nearest zero of its last converged tangent in summary.json and in
    stop_reason; the field shares add up to 1 and the mode lies in the specimen. Serial
    and 2 ranks report the same mode (a function of the state, not of the partition)."""
    comm = MPI.COMM_WORLD
    out = Path(comm.bcast(str(tmp_path), root=0)) / "stop"
    s = run_scene(load_scene(QUICK, DISSIPATION + ["solver.max_steps=12"]), out, comm)
    assert not s["completed"] and "max_steps" in s["stop_reason"]
    assert "eigenvalue nearest zero" in s["stop_reason"]
    mode = s["stop_mode"]
    assert sum(mode["shares"].values()) == pytest.approx(1.0, rel=1e-9)
    x, y = mode["point"][:2]
    assert abs(x) <= 0.025 + 1e-12 and abs(y) <= 0.025 + 1e-12
    assert 0 < abs(mode["ratio"]) < 2.0
    if comm.size == 1:
        return
    serial = run_scene(load_scene(QUICK, DISSIPATION + ["solver.max_steps=12"]),
                       out.with_name(f"serial{comm.rank}"), MPI.COMM_SELF)["stop_mode"]
    assert mode["ratio"] == pytest.approx(serial["ratio"], rel=1e-6)
    assert mode["point"] == pytest.approx(serial["point"], abs=1e-12)


@pytest.mark.serial
def test_the_critical_mode_is_the_tangent_of_continued_loading(tmp_path):
    """At a converged state a loading point's drive equals kappa_n to round-off, so the
    branch of max(kappa_n, drive) its tangent takes is round-off's choice unless the
    critical mode says which: the mode is the same whichever side of kappa_n the drive
    lies on (by 1e-13), and it is the stopped run's. (Taken from round-off, the
    eigenvalue differed by 1e-5 between the sides, and between serial and 2 ranks.)"""
    from fenics_triad.gaptest import checkpoint
    from fenics_triad.gaptest.specimen import GapTest, _critical_mode

    scene = load_scene(QUICK, DISSIPATION + ["solver.max_steps=12"])
    s = run_scene(scene, tmp_path / "stop", MPI.COMM_SELF)
    data = checkpoint.read(tmp_path / "stop", scene, MPI.COMM_SELF)
    gap_test = GapTest(scene, MPI.COMM_SELF)
    ratios = [_critical_mode(gap_test, dict(w=data["saved_w"],
                                            kappa=data["saved_kappa"] * (1 + shift))).ratio
              for shift in (-1e-13, 1e-13)]
    gap_test.solver.destroy()
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-9)
    assert ratios[0] == pytest.approx(s["stop_mode"]["ratio"], rel=1e-9)


@pytest.mark.serial
def test_quick_scene_to_separation_under_dissipation_control(tmp_path):
    """The quick scene at 0 kPa: to separation with no unstable jump, the grip travelling
    back where the path snaps back, the two crack tips no more than two band cells apart
    while the leading one is in the first two thirds of its ligament (the nudge picks the
    right tip where they are alike, then the left follows), both past half the ligament.
    The last third breaks one side first, and its last cells by the free side may break
    off the crack row."""
    s = run_scene(load_scene(QUICK, DISSIPATION), tmp_path / "q", MPI.COMM_SELF)
    assert s["completed"] and s["stop_reason"] == "separation"
    assert s["n_unstable_jumps"] == 0
    rows = _rows(tmp_path / "q" / "curve.csv")
    controls = {r["control"] for r in rows}
    assert "dissipation" in controls
    lam = np.array([float(r["displacement_m"]) for r in rows])
    i_peak = int(np.argmax([float(r["force_N"]) for r in rows]))
    assert np.diff(lam[i_peak:]).min() < 0  # a snap-back, traced
    left = np.array([float(r["crack_left_m"]) for r in rows])
    right = np.array([float(r["crack_right_m"]) for r in rows])
    band = load_scene(QUICK).mesh.band_size
    ligament = 0.025 - load_scene(QUICK).geometry.notch_length / 2
    assert min(left[-1], right[-1]) > 0.5 * ligament
    growing = np.maximum(left, right) <= 2 / 3 * ligament
    assert np.abs(left - right)[growing].max() <= 2 * band + 1e-12
    # what the machine records: the grip never travels back, and its area is W (to the
    # 10 digits of curve.csv)
    from fenics_triad.post.plots import machine_curve, read_case

    case = read_case(tmp_path / "q")
    mu, mP = machine_curve(case["u"], case["P"])
    assert np.diff(mu).min() >= 0 and len(mu) < len(case["u"])
    assert np.sum(0.5 * (mP[1:] + mP[:-1]) * np.diff(mu)) == pytest.approx(s["W_J"], rel=1e-6)


@pytest.mark.serial
def test_a_restart_under_dissipation_control_goes_on_as_the_uninterrupted_run(tmp_path):
    """The quick scene under dissipation control stopped at step 65, a step after one that
    was cut (so the checkpoint holds the controller's sizes and predictor trail), and
    restarted: the uninterrupted run's curve, every
    column but the wall clock, and its Newton iterations."""
    whole = run_scene(load_scene(QUICK, DISSIPATION), tmp_path / "a", MPI.COMM_SELF)
    stopped = run_scene(load_scene(QUICK, DISSIPATION + ["solver.max_steps=65"]),
                        tmp_path / "b", MPI.COMM_SELF)
    assert whole["completed"] and not stopped["completed"]
    rows = _rows(tmp_path / "b" / "curve.csv")
    assert sum(int(r["cuts"]) for r in rows) > 0 and rows[-1]["control"] == "dissipation"
    resumed = run_scene(load_scene(QUICK, DISSIPATION), tmp_path / "b", MPI.COMM_SELF,
                        restart=True)

    def columns(d):
        return [ln.rsplit(",", 1)[0] for ln in (d / "curve.csv").read_text().splitlines()]
    assert columns(tmp_path / "b") == columns(tmp_path / "a")
    assert resumed["n_newton"] == whole["n_newton"]
    assert resumed["G_f_J_m2"] == whole["G_f_J_m2"]


@pytest.mark.serial
def test_halving_the_release_step_moves_P_max_and_G_f_little(tmp_path):
    """The method's own error: the largest release step and the iteration target halved
    move P_max by less than 0.5% and W, G_f by less than 1.5% (quick scene, 0 kPa; W
    counts the travel beyond the largest so far, which after the peak the path reaches
    at few, scattered steps)."""
    runs = [run_scene(load_scene(QUICK, DISSIPATION + extra), tmp_path / str(k), MPI.COMM_SELF)
            for k, extra in enumerate([[], ["solver.release_step=0.15",
                                            "solver.target_iterations=2"]])]
    assert all(r["completed"] for r in runs)
    assert runs[1]["n_steps"] > runs[0]["n_steps"]
    assert runs[1]["P_max_N"] == pytest.approx(runs[0]["P_max_N"], rel=5e-3)
    for key in ("W_J", "G_f_J_m2"):
        assert runs[1][key] == pytest.approx(runs[0][key], rel=1.5e-2), key


def test_energy_balance_through_fracture_under_dissipation_control(shared_tmp):
    """Geometric stage off (a potential exists): external work = stored + dissipated
    within 0.5% over the whole run, every step included (no jump to close it), and
    nearly all the work went into fracture."""
    out = shared_tmp("dissipation_energy")
    s = run_scene(load_scene(QUICK, DISSIPATION + ["model.geometric_stage=false"]), out)
    assert s["completed"] and s["n_unstable_jumps"] == 0
    assert s["energy_balance_error"] < 5e-3
    assert s["dissipated_J"] > 0.9 * s["external_work_J"]


@pytest.mark.serial
@pytest.mark.parametrize("left_right", ["whole", "symmetric"])
def test_two_ranks_follow_the_serial_dissipation_path(tmp_path, left_right):
    """Serial and mpirun -n 2 take the same steps to the same curve and booked work (1e-6)
    through the peak and, on the whole specimen, the symmetry nudge's choice of tip (the
    symmetric half has none): the branch choices (held and following history, the
    nudge) do not depend on the partition. Past them, MUMPS' parallel factorisation
    (whose round-off changes from run to run) can send a solve near the edge of its
    basin, while thousands of history components turn, to another state or make it
    fail; the two runs then take different steps of the same method to separation, and
    their W and G_f agree to the method's own error (the halved-step test's 1.5%): which
    cells break last decides the tail's share of W."""
    base = CLI + ["run", str(QUICK), "--quiet", "--set", f'model.left_right="{left_right}"'] \
        + [a for d in DISSIPATION for a in ("--set", d)]
    r = subprocess.run(base + ["--out", str(tmp_path / "s")], capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(MPIRUN + base + ["--out", str(tmp_path / "p")], env=MPI_ENV,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [_rows(tmp_path / d / "curve.csv") for d in ("s", "p")]
    serial, parallel = (json.loads((tmp_path / d / "summary.json").read_text())
                        for d in ("s", "p"))
    tips = np.array([[float(x["crack_left_m"]), float(x["crack_right_m"])] for x in rows[0]])
    nudged = np.flatnonzero(tips[:, 0] != tips[:, 1])  # the tips apart: the nudge chose one
    if left_right == "whole":
        assert nudged.size and nudged[0] > serial["step_P_max"]
        shared = nudged[0] + 1  # through the peak and the nudge
    else:
        assert not nudged.size  # one tip stands for both
        shared = serial["step_P_max"] + 1  # through the peak
    keys = ("control", "newton_iterations", "cuts")
    assert all(rows[0][k][c] == rows[1][k][c] for k in range(shared) for c in keys)
    a, b = (np.array([[float(x[k]) for k in ("displacement_m", "force_N", "crack_left_m",
                                              "crack_right_m", "work_J")] for x in r[:shared]])
            for r in rows)
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    assert parallel["P_max_N"] == pytest.approx(serial["P_max_N"], rel=1e-6)
    assert parallel["stop_reason"] == serial["stop_reason"] == "separation"
    for key in ("W_J", "G_f_J_m2"):
        assert parallel[key] == pytest.approx(serial[key], rel=1.5e-2), key


@pytest.mark.parametrize("region", ["band", "crack_row"])
def test_the_controlled_release_is_measured_in_its_region(region):
    """solver.release_region: the cells whose release the control measures. The band's
    have the band's area less the slot's (its rows end at +-band_height/2); the crack
    row's the central row of both ligaments and no more than the row across the
    specimen. Summed over owned cells, so 2 ranks give the serial area."""
    from fenics_triad.gaptest.specimen import GapTest

    scene = load_scene(QUICK, DISSIPATION + [f"solver.release_region={region}"])
    gap_test = GapTest(scene)
    row = gap_test.problem.release_region
    area = gap_test.comm.allreduce(fem.assemble_scalar(compat.form(row * gap_test.problem.dx)),
                             op=MPI.SUM)
    g, m = scene.geometry, scene.mesh
    W, s = g.width, m.band_size
    if region == "band":
        assert area == pytest.approx(W * m.band_height - g.notch_length
                                     * g.notch_width, rel=1e-9)
    else:  # the structured ligaments start one cell beyond the notch tips
        ligaments = 2 * (W / 2 - g.notch_length / 2 - s) * s
        assert ligaments * (1 - 1e-9) <= area <= W * s
    assert set(np.unique(row.x.array)) <= {0.0, 1.0}
