"""An un-notched strip pulled in y: the patch test, snap-back and cost benchmarks.

x in [0, width], y in [0, length]; bottom u_y = 0 (and u_x = 0 at the origin), top moved
by lambda in y, sides free, so an intact strip is in uniform uniaxial stress. A weak band
(rows of cells with a head start on the history) localises the damage; its opening is
the path-following control.
"""

from __future__ import annotations

import dataclasses

from mpi4py import MPI

import numpy as np
from dolfinx import fem
from dolfinx import mesh as dmesh

from .. import compat
from ..model.constitutive import TriadComposite
from .problem import TriadProblem, crack_band_ratio
from .solver import BorderedNewton

__all__ = ["Strip", "StripPath"]


@dataclasses.dataclass
class StripPath:
    """Converged steps: grip displacement (m), reaction per thickness (N/m), band opening."""

    displacement: list
    force: list
    opening: list
    iterations: list
    converged: bool
    reason: str = ""
    #: per thickness (J/m), on the equilibrium states: grip work, stored, dissipated
    external_work: list = dataclasses.field(default_factory=list)
    stored_energy: list = dataclasses.field(default_factory=list)
    dissipated: list = dataclasses.field(default_factory=list)
    #: dissipation control: each step's release at its end state (J/m)
    released: list = dataclasses.field(default_factory=list)


class Strip:
    """A strip of ``model`` on an nx x ny triangle mesh (plane stress).

    Args:
        band: (y0, y1) rows whose history starts at ``kappa0`` (None: no band); its
            opening is the gauge of opening control.
        kappa0: initial history vector in the band (the model's history layout).
        h_ref: crack-band reference width (None: no crack band); every cell's ratio is
            its height over h_ref.
        weak_rows: more ((y0, y1), kappa0) rows with a head start on the history.
        release: with the implicit scheme, compile the forms of dissipation control.
    """

    def __init__(self, model: TriadComposite, width=0.01, length=0.05, nx=2, ny=10,
                 measure="small", scheme="implex", band=None, kappa0=None, comm=MPI.COMM_WORLD,
                 rtol=1e-9, atol=1e-12, max_iterations=25, damage_cap=0.999999,
                 h_ref=None, weak_rows=(), release=False, release_rtol=1e-4):
        self.mesh = dmesh.create_rectangle(comm, [np.array([0.0, 0.0]),
                                                  np.array([width, length])], [nx, ny])
        self.width, self.length, self.band = width, length, band
        # crack band across y (h_ref None: the laws as calibrated)
        ratio = None if h_ref is None else crack_band_ratio(self.mesh, h_ref, normal_axis=1)[0]
        self.problem = p = TriadProblem(self.mesh, model, measure, scheme=scheme,
                                        band_ratio=ratio, damage_cap=damage_cap,
                                        release=release)
        rows = list(weak_rows) + ([(band, kappa0)] if band is not None and kappa0 is not None
                                  else [])
        for (y0, y1), k0 in rows if p.has_history else ():
            cells = dmesh.locate_entities(self.mesh, 2, lambda x, y0=y0, y1=y1:
                                          (x[1] >= y0 - 1e-12) & (x[1] <= y1 + 1e-12))
            q = p._q_index[cells].ravel()
            vals = np.tile(np.asarray(k0, dtype=float), len(q) // model.n_history)
            for f in (p.kappa_old, p.kappa_prev, p.kappa_trial):
                f.x.array[q] = vals
        if p.scheme == "implicit" and p.has_history:
            p.free_history()
        Wu = p.W.sub(0)
        zero = compat.ScalarType(0.0)
        fdim = 1

        def edge(y):
            return dmesh.locate_entities_boundary(self.mesh, fdim,
                                                  lambda x: np.isclose(x[1], y))
        bottom, top = edge(0.0), edge(length)
        V0, _ = Wu.sub(0).collapse()
        origin = fem.locate_dofs_geometrical(
            (Wu.sub(0), V0), lambda x: np.isclose(x[0], 0.0) & np.isclose(x[1], 0.0))[0]
        bcs = [fem.dirichletbc(zero, fem.locate_dofs_topological(Wu.sub(1), fdim, f), Wu.sub(1))
               for f in (bottom, top)] + [fem.dirichletbc(zero, origin, Wu.sub(0))]
        grip = fem.locate_dofs_topological(Wu.sub(1), fdim, top)
        c = self._gauge() if band is not None else None
        self.solver = BorderedNewton(p, bcs, grip, c, rtol, atol, max_iterations,
                                     release_rtol=release_rtol)

    def _gauge(self):
        """c . w = u_y(0, y1) - u_y(0, y0): the band opening at the left edge."""
        Wu = self.problem.W.sub(0)
        Vy, _ = Wu.sub(1).collapse()
        c = compat.petsc_vec(self.problem.g).duplicate()
        c.set(0.0)
        im = self.problem.W.dofmap.index_map
        n_owned = im.size_local * self.problem.W.dofmap.index_map_bs
        for y, sign in ((self.band[1], 1.0), (self.band[0], -1.0)):
            dofs = fem.locate_dofs_geometrical(
                (Wu.sub(1), Vy), lambda x, y=y: np.isclose(x[0], 0.0) & np.isclose(x[1], y))[0]
            c.array[dofs[dofs < n_owned]] = sign
        if self.mesh.comm.allreduce(int(np.count_nonzero(c.array)), op=MPI.SUM) != 2:
            raise ValueError(f"strip band {self.band}: its edges must be rows of mesh nodes")
        return c

    def follow(self, targets, mode="grip", stagger_tolerance=1e-3, max_staggers=200
               ) -> StripPath:
        """Step through ``targets`` (grip displacement or band opening; with ``mode``
        "dissipation" the secant energy each step releases) by the problem's scheme.

        Each step is one Newton solve ("staggered": passes until damage changes by at
        most ``stagger_tolerance``; under dissipation control the points that cycle are
        held, as in the gap test's DissipationPath); the first failure ends the path (no
        cuts here, so a test sees what the method does on its own). With the implicit
        scheme the path also records each step's release at its end and, in
        ``dissipated``, the trapezoid of the releases at both ends (the bookkeeping of
        the gap test).
        """
        problem, solver = self.problem, self.solver
        out = StripPath([], [], [], [], True)
        prev = None
        W = D = 0.0
        stored = problem.stored_energy()
        for k, t in enumerate(targets):
            if mode == "dissipation":
                w_n = problem.unknowns_array()
                lam0, P_start = solver.lam, solver.reaction()
                res = solver.solve(t, mode, hold=True)  # as DissipationPath does
                if not res.converged:
                    out.converged, out.reason = False, f"step {k + 1}: {res.reason}"
                    break
                out.released.append(solver.released())
                problem.update()
                W += 0.5 * (P_start + solver.reaction()) * (solver.lam - lam0)
                D += 0.5 * (self._release_at(w_n) + self._release_at(None))
                problem.advance()
                stored = problem.stored_energy()
                self._record(out, res, W, stored, D)
                continue
            dt = t - (targets[k - 1] if k else 0.0)
            problem.extrapolate(0.0 if prev in (None, 0.0) else dt / prev)
            lam0, P_start, stored_start = solver.lam, solver.reaction(), problem.stored_energy()
            res = solver.solve(t, mode)
            if not res.converged:
                out.converged, out.reason = False, f"step {k + 1}: {res.reason}"
                break
            problem.update()
            if problem.scheme == "staggered":

                def correct():
                    # a pass: the damage jumps at fixed displacement, then a leg at fixed
                    # damage (its work is booked at the next pass or after the step)
                    nonlocal W, D, lam0, P_start
                    W += 0.5 * (P_start + solver.reaction()) * (solver.lam - lam0)
                    before = problem.stored_energy()
                    problem.correct()
                    D += before - problem.stored_energy()
                    lam0, P_start = solver.lam, solver.reaction()

                res, err, _ = solver.stagger(t, mode, stagger_tolerance, max_staggers, res,
                                             problem.implex_error(), correct)
                if res.converged and err > stagger_tolerance:
                    res.converged, res.reason = False, "staggered passes do not settle"
            if not res.converged:
                out.converged, out.reason = False, f"step {k + 1}: {res.reason}"
                break
            P_eq, stored_eq = solver.reaction(), problem.stored_energy()
            problem.advance()
            W += 0.5 * (P_start + P_eq) * (solver.lam - lam0)
            # dissipation: the damage updates at fixed displacement, before and after
            stored_after = problem.stored_energy()
            D += (stored - stored_start) + (stored_eq - stored_after)
            stored = stored_after
            prev = dt
            self._record(out, res, W, stored, D)
        return out

    def _record(self, out: StripPath, res, W, stored, D) -> None:
        solver = self.solver
        out.displacement.append(solver.lam)
        out.force.append(solver.reaction())
        out.opening.append(solver.opening())
        out.iterations.append(res.iterations)
        out.external_work.append(W)
        out.stored_energy.append(stored)
        out.dissipated.append(D)

    def _release_at(self, w) -> float:
        """psi(w, kappa_n) - psi(w, kappa_new) (w None: the current state), implicit."""
        problem = self.problem
        with problem.temporarily(w=w, kappa_trial=problem.kappa_old.x.array):
            before = problem.stored_energy()
        with problem.temporarily(w=w, kappa_trial=problem.kappa_new):
            after = problem.stored_energy()
        return before - after

    def destroy(self):
        self.solver.destroy()
