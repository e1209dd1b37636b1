"""Newton's method with a bordered system for path following (PETSc, MUMPS LU).

The grip displacement lambda is an unknown beside the state w = w_0 + lambda g (g is 1
on the moving grip's dofs). Each iteration solves two systems on one factorisation,
d1 = -K^-1 (K g) + g = dw/dlambda and d2 = -K^-1 R, and takes the load increment from
the linearised constraint g(w) + h . (d2 + dlambda d1) = 0 (the bordered system
[[K, K g], [h^T, h . g]] by two back-solves):

- ``grip``: lambda = target (reached along d1 from the last state: the first iterate
  is the tangent's response to the grip's move, not a move of the grip's row alone);
- ``opening``: c . w = target, with c picking the crack opening at the notch;
- ``dissipation``: the secant energy that the step's damage growth releases at the
  current state, D(w) = int sum (omega_k - omega_n,k) psi_k dx, equals the target
  (energy-release control, Gutierrez 2004; Verhoosel, Remmers and Gutierrez 2009),
  h = dD/dw from ufl.derivative. D only grows along a path, so it does not snap back
  where the grip and the opening do.

With the implicit scheme the history is max(kappa_n, drive(u)) at every iterate and
the tangent is consistent. A point at the kink of that max can take turns loading and
unloading from one iterate to the next (a cycle Newton does not leave); after
``max_flips`` turns it follows its drive (asked, it is held at kappa_n) for the rest of
the solve, and when the solve
has converged the points whose history in the forms then differs from the one that
will be committed (max(kappa_n, drive)) by more than ``history_tolerance`` in damage are
switched (a point that followed its drive below kappa_n is held at kappa_n, a held
point follows its drive) and the solve goes on, up to ``max_rounds`` times (HistoryBounds).

Most of a specimen cannot damage within a step: it is elastic, below its laws' onsets, or
unloading behind the crack. Each solve freezes the cells where even 1.25 times the drive
of its starting state grows no damage (the problem's ``set_active_cells``): their history
is held at kappa_n and their forms carry no damage derivative and no release, which cuts
the Jacobian and the release forms to the active cells' cost. A frozen cell whose drive
grows damage once the solve has converged is woken and the solve goes on, so the
converged state is the one every cell active would give.

A failed factorisation, a NaN/Inf or too many iterations is a failed step; the caller
restores the last converged state and cuts the step.
"""

from __future__ import annotations

import dataclasses
import logging

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc

from .. import compat
from .linear import LINEAR_SOLVERS, LinearSolver

__all__ = ["LINEAR_SOLVERS", "MODES", "BorderedNewton", "CriticalMode", "HistoryBounds",
           "NewtonResult"]

log = logging.getLogger(__name__)

MODES = ("grip", "opening", "dissipation")


@dataclasses.dataclass
class NewtonResult:
    """The outcome of one Newton solve: converged or not, its iterations, residual and reason."""
    converged: bool
    iterations: int
    residual: float
    reason: str = ""
    #: largest damage by which the converged history in the forms differs from the one
    #: committed (implicit scheme; 0 elsewhere)
    history_mismatch: float = 0.0


@dataclasses.dataclass
class CriticalMode:
    """The tangent's eigenpair nearest zero (:meth:`BorderedNewton.critical_mode`)."""

    #: its eigenvalue (of the tangent scaled by its diagonal: about 1 for a regular dof)
    ratio: float
    #: each unknown field's share of the (scaled) mode's squared norm (they add up to 1)
    shares: dict
    #: the field and the coordinates (m) of the mode's largest entry
    field: str
    point: list

    def describe(self) -> str:
        """One line for the log: the eigenvalue nearest zero, where its mode lives and in
        which fields."""
        field = max(self.shares, key=self.shares.get)
        where = ", ".join(f"{1e3 * c:.2f}" for c in self.point[:2])
        return (f"the tangent's eigenvalue nearest zero is {self.ratio:.2g} (scaled by its "
                f"diagonal: about 1 for a regular dof), in a mode "
                f"{100 * self.shares[field]:.4g}% {field}, largest at ({where}) mm")


class HistoryBounds:
    """The implicit history's bounds during one solve (problem's ``hold_history`` /
    ``follow_history``): which points cycle between loading and unloading, and whether
    the converged history is the one the step will commit."""

    #: a cell stays active while a drive this many times the present one would grow its
    #: damage (a frozen one that loads after all is woken when the solve has converged)
    MARGIN = 1.25

    def __init__(self, problem, max_flips: int = 2, hold: bool = False, margin=MARGIN):
        self.p, self.max_flips, self.hold = problem, max_flips, hold
        # margin None: every cell active
        problem.set_active_cells(self.cells_that_may_load(margin) if margin is not None
                                 else np.ones_like(problem.active_cells()))
        if log.isEnabledFor(logging.DEBUG):
            log.debug("  %d cells active", problem.mesh.comm.allreduce(
                int(problem.active_cells().sum()), op=MPI.SUM))
        problem.free_history()
        self.flips = np.zeros(problem.kappa_old.x.array.size, dtype=np.int32)
        self._loading = None

    def _growing(self, drive: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
        """Per local cell: the history max(kappa_n, drive) grows a damage by more than
        ``tolerance`` at one of its points."""
        p = self.p
        kn = p.kappa_old.x.array
        grow = p.damage_values(np.maximum(kn, drive)) - p.damage_values(kn)
        return (grow.max(axis=1) > tolerance).reshape(compat.num_local_cells(p.mesh), -1) \
            .any(axis=1)

    def cells_that_may_load(self, margin: float) -> np.ndarray:
        """Local cells where ``margin`` times the present drive would grow damage."""
        return self._growing(margin * self.p.drive_values())

    def wake(self, tolerance: float = 1e-8) -> int:
        """Activate the frozen cells where the present drive grows damage by more than
        ``tolerance``; how many (on all ranks)."""
        p = self.p
        active = p.active_cells()
        woken = self._growing(p.drive_values(), tolerance) & ~active
        n = p.mesh.comm.allreduce(int(woken.sum()), op=MPI.SUM)
        if n:
            log.debug("  %d frozen cells load: woken", n)
            p.set_active_cells(active | woken)
        return n

    def wake_all(self) -> bool:
        """Activate every frozen cell; False if there was none (on all ranks)."""
        p = self.p
        active = p.active_cells()
        if not p.mesh.comm.allreduce(bool((~active).any()), op=MPI.LOR):
            return False
        log.debug("  the release is not controllable: every frozen cell woken")
        p.set_active_cells(np.ones_like(active))
        return True

    def observe(self) -> bool:
        """Count the turns of each component at the current iterate; a component past
        ``max_flips`` follows its drive from now on (``hold``: is held at kappa_n). True
        when bounds changed."""
        p = self.p
        loading = p.drive_values() > p.kappa_old.x.array
        if self._loading is not None:
            self.flips += loading != self._loading
        self._loading = loading
        held, following = p.history_mode()
        cycling = (self.flips >= self.max_flips) & ~held & ~following
        changed = p.mesh.comm.allreduce(bool(cycling.any()), op=MPI.LOR)
        if changed:
            # where thousands of components turn on round-off, following lets them soften
            # backwards and Newton cycles at any step size; holding them (the secant
            # tangent) breaks the cycle, and the rounds after convergence let those whose
            # drive grows load. Under opening control holding first stalls the elastic
            # loading's first damage (DissipationPath)
            (p.hold_history if self.hold else p.follow_history)(cycling)
        return changed

    def mismatch(self) -> tuple[float, float, np.ndarray]:
        """How far the forms' history is from max(kappa_n, drive), in damage: (largest
        where the forms' is lower than kappa_n (a point that healed), largest anywhere,
        per point)."""
        p = self.p
        drive = p.drive_values()
        forms = p.history_in_forms(drive)
        kn = p.kappa_old.x.array
        omega = p.damage_values(forms)
        # per quadrature point: a cell of several points is switched point by point
        d = p.point_rows(np.abs(p.damage_values(np.maximum(kn, drive)) - omega)).max(axis=1) \
            if drive.size else np.zeros(0)
        heal = p.point_rows(np.maximum(p.damage_values(kn) - omega, 0.0)).max(axis=1) \
            if drive.size else np.zeros(0)
        comm = p.mesh.comm
        worst = comm.allreduce(float(d.max()) if d.size else 0.0, op=MPI.MAX)
        healed = comm.allreduce(float(heal.max()) if heal.size else 0.0, op=MPI.MAX)
        return healed, worst, d

    def switch(self, points: np.ndarray) -> None:
        """At these points, held components follow their drive and following ones are held."""
        p = self.p
        comp = p.history_components(points)
        held, following = p.history_mode()
        p.follow_history(comp & held)
        p.hold_history(comp & following)


class BorderedNewton:
    """Newton on (w, lambda) for a :class:`~fenics_triad.problem.TriadProblem`.

    Args:
        problem: owns the forms, ``w`` and the lifting ``g``.
        bcs: homogeneous Dirichlet conditions on every constrained dof (grips).
        grip_dofs: local indices (in W) of the moving grip's dofs; g = 1 there.
        constraint: PETSc vector c for crack-opening control (None: grip control only).
        rtol, atol: residual tolerances (relative to the unconstrained residual, absolute).
        max_iterations: Newton iterations per solve.
        release_rtol: dissipation control: ``|D - target| <= release_rtol * target``. The
            released energy is the path's parameter, not a result: a percent of a step's
            target changes nothing but that step's size.
        max_flips: turns between loading and unloading after which a history component
            follows its drive for the rest of the solve (solve's ``hold``: is held).
        history_tolerance: largest damage by which the converged history in the forms
            may differ from the one committed before the solve goes another round.
        accept_mismatch: after ``max_rounds`` rounds, the largest such difference that
            is still accepted (the state lags the committed history there by that much).
        linear_solver: the solves with K (LINEAR_SOLVERS, :class:`~.linear.LinearSolver`):
            MUMPS' LU ("mumps", any ranks), PETSc's own ("petsc", one rank, no pivoting:
            a zero pivot fails the factorisation as a singular K does) or GMRES with
            algebraic multigrid ("gamg", MUMPS where it does not converge).
        active_margin: implicit scheme: each solve freezes the cells where this many
            times the starting state's drive grows no damage (HistoryBounds); None: none.
    """

    def __init__(self, problem, bcs, grip_dofs, constraint=None, rtol=1e-8, atol=1e-10,
                 max_iterations=25, release_rtol=1e-2, max_flips=2, history_tolerance=1e-2,
                 accept_mismatch=0.05, max_rounds=4, active_margin=HistoryBounds.MARGIN,
                 linear_solver="mumps"):
        self.p, self.bcs = problem, list(bcs)
        self.active_margin = active_margin
        self.rtol, self.atol, self.max_iterations = rtol, atol, max_iterations
        self.release_rtol = release_rtol
        self.max_flips, self.history_tolerance = max_flips, history_tolerance
        self.accept_mismatch, self.max_rounds = accept_mismatch, max_rounds
        self._lam = 0.0
        problem.set_grip(grip_dofs)
        self.grip_dofs = grip_dofs
        self.c = constraint
        self.A = fem_petsc.create_matrix(problem.jacobian)
        self.b = fem_petsc.create_vector(problem.residual)
        self.bg, self.d1, self.d2 = self.b.duplicate(), self.b.duplicate(), self.b.duplicate()
        self.h = self.b.duplicate()
        self._bc_rows = self._constrained_rows()
        self.gvec = compat.petsc_vec(problem.g)
        self.linear = LinearSolver(linear_solver, problem.W, self.A)
        self.n_factorisations = 0
        self._d1_current = False  # d1 belongs to the current factorisation
        self._release_at = None  # (the state's arrays, D there): released()

    # -- assembled quantities --------------------------------------------------------
    def _assemble_residual(self) -> None:
        self.p.assemble_residual(self.b)

    def state(self) -> tuple[np.ndarray, float]:
        """(a copy of the unknowns, the grip's displacement lambda)."""
        return self.p.unknowns_array(), self._lam

    @property
    def lam(self) -> float:
        """The grip's displacement lambda (m)."""
        return self._lam

    def set_grip_displacement(self, lam: float) -> None:
        """Set lambda alone (the unknowns stay: a state restored in parts)."""
        self._lam = float(lam)

    def set_state(self, w: np.ndarray, lam: float) -> None:
        """Set the unknowns and lambda, as :meth:`state` gave them."""
        self.p.set_unknowns(w)
        self._lam = lam

    def reaction(self) -> float:
        """Force on the moving grip per unit thickness: the residual's action on g."""
        self._assemble_residual()
        return self.gvec.dot(self.b)

    def opening(self) -> float:
        """c . w (the crack opening at the notch), 0 without a constraint vector."""
        return 0.0 if self.c is None else self.c.dot(compat.petsc_vec(self.p.w))

    def released(self) -> float:
        """D(w): the secant energy released by the damage growth of the step (per unit
        thickness in 2D), at the current state.

        Kept for the state it was assembled at: the merit test of an accepted update, the
        next iteration and the step's bookkeeping ask for the same state's value, and
        the form evaluates the whole model."""
        p = self.p
        arrays = [f.x.array for f in (p.w, p.kappa_old, p.kappa_lower, p.kappa_upper)]
        key = self._release_at
        same = key is not None and all(np.array_equal(a, b) for a, b in zip(arrays, key[0]))
        if p.mesh.comm.allreduce(same, op=MPI.LAND):
            return key[1]
        value = p.mesh.comm.allreduce(fem.assemble_scalar(p.release_form), op=MPI.SUM)
        self._release_at = ([a.copy() for a in arrays], value)
        return value

    def _release_gradient(self):
        with self.h.localForm() as hl:
            hl.set(0.0)
        fem_petsc.assemble_vector(self.h, self.p.release_gradient)
        self.h.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        return self.h

    def _gap(self, target: float, mode: str) -> tuple[float, float]:
        """(constraint value - target, its scale)."""
        if mode == "grip":
            return self._lam - target, max(abs(target), 1e-12)
        if mode == "opening":
            return self.opening() - target, max(abs(target), 1e-12)
        return self.released() - target, abs(target)

    def _merit(self, target, mode, rnorm, ref, gap, scale):
        """(|R| / |R_unconstrained|)^2 + (constraint gap / target)^2 of the trial state
        (its residual assembled), as a callable with ``start`` the current value."""
        start = (rnorm / max(ref, 1e-300)) ** 2 + (gap / scale) ** 2

        def merit(bound=np.inf):
            """The trial's merit; once its residual's share alone exceeds ``bound`` that
            share (the constraint's, a form of the whole model, is not evaluated)."""
            trial_ref = self.b.norm()
            r = self.b.copy()
            fem_petsc.set_bc(r, self.bcs)
            value = (r.norm() / max(trial_ref, 1e-300)) ** 2
            r.destroy()
            if value > bound:
                return value
            return value + (self._gap(target, mode)[0] / scale) ** 2
        merit.start = start
        return merit

    # -- Newton ----------------------------------------------------------------------
    def solve(self, target: float, mode: str = "grip", reuse: bool = False,
              max_iterations: int | None = None, history=None,
              hold: bool = False) -> NewtonResult:
        """Iterate until R = 0 and the constraint of ``mode`` holds (MODES).

        ``reuse``: start from the last factorisation (modified Newton) and refactorise
        only when an iteration reduces the residual by less than 4x; for the small
        corrections of staggered passes the factorisation is most of the cost.

        Implicit scheme: the history's bounds are managed per solve (HistoryBounds); the
        result's ``history_mismatch`` says how far the converged forms' history is from
        the one :meth:`~fenics_triad.problem.TriadProblem.update` commits. ``history``:
        hold every point at these values instead (a fixed-point pass). ``hold``: points
        that cycle are held at kappa_n rather than following their drive (HistoryBounds).
        """
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
        limit = self.max_iterations if max_iterations is None else max_iterations
        implicit = self.p.scheme == "implicit" and self.p.has_history
        bounds = HistoryBounds(self.p, self.max_flips, hold, self.active_margin) \
            if implicit else None
        if implicit and history is not None:
            # every cell active: the forms' history is not kappa_n anywhere
            self.p.set_active_cells(np.ones_like(self.p.active_cells()))
            self.p.fix_history(history)
            bounds = None
        iterations, rounds, wakes = 0, 0, 0
        while True:
            res = self._iterate(target, mode, reuse, bounds, limit)
            res.iterations += iterations
            iterations = res.iterations
            if (bounds is not None and res.reason == "constraint not controllable"
                    and wakes < self.max_rounds and bounds.wake_all()):
                wakes += 1  # the frozen cells held all that could release
                continue
            if not res.converged or bounds is None:
                return res
            if wakes < self.max_rounds and bounds.wake():
                wakes += 1  # a frozen cell loads: solve again with it active
                continue
            healed, worst, per_point = bounds.mismatch()
            res.history_mismatch = worst
            if worst <= self.history_tolerance:
                return res
            if rounds == self.max_rounds:
                break
            log.debug("  round %d: history off by %.3g at %d points", rounds, worst,
                      int((per_point > self.history_tolerance).sum()))
            bounds.switch(per_point > self.history_tolerance)
            rounds += 1
        # a history that lags its drive somewhere is taken (that point loads in the next
        # step); one that healed is not: the release it balances is not the step's
        if res.history_mismatch <= self.accept_mismatch and healed <= self.history_tolerance:
            return res
        res.converged = False
        res.reason = f"history does not settle (damage off by {res.history_mismatch:.3g})"
        return res

    def _iterate(self, target, mode, reuse, bounds, limit) -> NewtonResult:
        w = compat.petsc_vec(self.p.w)
        fresh = False  # b already holds the residual of the current state
        factorised = reuse and self.n_factorisations > 0
        r_last = None
        rnorm = np.inf
        for it in range(limit + 1):
            if not fresh:
                self._assemble_residual()
            ref = self.b.norm()
            fem_petsc.set_bc(self.b, self.bcs)
            rnorm = self.b.norm()
            if not np.isfinite(rnorm) or not np.isfinite(ref):
                return NewtonResult(False, it, rnorm, "NaN/Inf in the residual")
            gap, scale = self._gap(target, mode)
            tol_gap = (self.release_rtol if mode == "dissipation" else 1e-10) * scale
            log.debug("  %s it %d: |R| %.3e (of %.3e), constraint %+.3e", mode, it, rnorm, ref,
                      gap / scale)
            if rnorm <= max(self.rtol * ref, self.atol) and abs(gap) <= tol_gap:
                return NewtonResult(True, it, rnorm)
            if it == limit:
                break
            if bounds is not None and bounds.observe():
                held, following = self.p.history_mode()
                log.debug("  %d components held, %d follow their drive", int(held.sum()),
                          int(following.sum()))
                self._assemble_residual()  # the forms' history changed at some points
                fem_petsc.set_bc(self.b, self.bcs)
                gap, scale = self._gap(target, mode)
            if not (reuse and factorised) or (r_last is not None and rnorm > 0.25 * r_last):
                if not self._factorise():
                    return NewtonResult(False, it, rnorm, "factorisation failed")
                factorised = True
            r_last = rnorm
            self.b.scale(-1.0)
            if not self._backsolve(self.b, self.d2):
                return NewtonResult(False, it, rnorm, "linear solve failed")
            dlam = -gap  # grip: the rest of the way to the target, along d1
            if mode != "grip" or gap:
                if not self._d1_current:  # d(w)/d(lambda) of the factorised tangent
                    fem_petsc.set_bc(self.bg, self.bcs)  # bg = K g (_factorise)
                    self.bg.scale(-1.0)
                    if not self._backsolve(self.bg, self.d1):
                        return NewtonResult(False, it, rnorm, "linear solve failed")
                    self.d1.axpy(1.0, self.gvec)
                    self._d1_current = True
            if mode != "grip":
                hvec = self.c if mode == "opening" else self._release_gradient()
                denom = hvec.dot(self.d1)
                if not np.isfinite(denom) or abs(denom) < 1e-300:
                    return NewtonResult(False, it, rnorm, "constraint not controllable")
                dlam = (-gap - hvec.dot(self.d2)) / denom
            merit = self._merit(target, mode, rnorm, ref, gap, scale) if mode == "dissipation" \
                else None
            if not self._update(w, dlam, merit):
                return NewtonResult(False, it, rnorm, "NaN/Inf or det F <= 0 in every trial state")
            fresh = True  # _update assembled the residual of the accepted state
        return NewtonResult(False, limit, rnorm, "no convergence")

    def critical_mode(self, iterations: int = 30) -> CriticalMode | None:
        """The eigenpair nearest zero of the tangent scaled by its diagonal,
        D^-1/2 K D^-1/2 (the free rows; a dof as stiff as its diagonal says has eigenvalues
        near 1, whatever its units), by inverse iteration on K's factorisation, and where
        it lives. A solve that stalls at any step size has a tangent singular in a mode
        that no control moves. None if the tangent cannot be factorised."""
        if not self._factorise():
            return None
        comm = self.p.mesh.comm
        v, y = self.b.duplicate(), self.b.duplicate()
        diag = self.A.getDiagonal()
        d = np.abs(diag.array_r)
        floor = 1e-300 + 1e-12 * comm.allreduce(float(d.max(initial=0.0)), op=MPI.MAX)
        root = np.sqrt(np.maximum(d, floor))
        root[self._bc_rows] = 1.0
        v.set(1.0)
        fem_petsc.set_bc(v, self.bcs)  # 0 on the constrained rows, which K^-1 keeps
        for _ in range(iterations):
            v.scale(1.0 / v.norm())
            v.array[:] *= root
            if not self._backsolve(v, y):
                return None
            y.array[:] *= root
            y.copy(v)
        v.scale(1.0 / v.norm())
        y.array[:] = v.array_r / root
        x = y.copy()
        self.A.mult(x, y)
        eigenvalue = x.dot(y)
        shares, where = {}, (-1.0, None, None)
        for name, dofs, coords in self.p.unknowns():
            part = v.array_r[dofs]
            shares[name] = comm.allreduce(float(part @ part), op=MPI.SUM)
            k = int(np.argmax(np.abs(part))) if part.size else -1
            here = (float(abs(part[k])), name, coords[k].tolist()) if k >= 0 \
                else (-1.0, None, None)
            where = max(where, *comm.allgather(here), key=lambda t: t[0])
        for obj in (v, y, x, diag):
            obj.destroy()
        return CriticalMode(eigenvalue, shares, where[1], where[2])

    def stagger(self, target: float, mode: str, tolerance: float, max_passes: int,
                res: NewtonResult, err: float, correct=None, stop=None):
        """Staggered passes after a converged solve at fixed history (``res``, ``err`` its
        damage change): ``correct()`` (default: the problem's) moves the history to the
        implicit one, then a modified-Newton solve, until a pass changes damage by at
        most ``tolerance``, ``max_passes`` are spent, a solve fails or ``stop(err)`` says so.

        Returns (result with the iterations of all passes, last change, passes).
        """
        p = self.p
        correct = correct or p.correct
        iterations, passes = res.iterations, 0
        while err > tolerance and passes < max_passes and not (stop and stop(err)):
            correct()
            res = self.solve(target, mode, reuse=True)
            passes += 1
            iterations += res.iterations
            if not res.converged:
                break
            p.update()
            err = p.implex_error()
        res.iterations = iterations
        return res, err, passes

    def _update(self, w, dlam: float, merit=None, backtracks: int = 6) -> bool:
        """w += a (d2 + dlam d1), halving a while the trial state is NaN/Inf or inverted,
        or while ``merit`` (a callable of the trial state, with ``merit.start`` its value
        at the current state) grows more than 4x.

        On success ``b`` holds the residual of the accepted state (no reassembly needed).

        Broken cells carry almost no stress, so a full Newton update can invert them
        (det F <= 0; ln det C of a Hencky strain is then NaN, or a spurious root is
        found); a shorter update keeps them valid. Near the kinks of the damage laws a
        full update can throw the iterate far off (a point turns from loading to
        unloading and back); the merit's test shortens those.
        """
        w0 = w.copy()
        lam0, a = self._lam, 1.0
        fallback = None  # the first valid trial, if no trial passes the merit's test
        for _ in range(backtracks + 1):
            w.axpy(a, self.d2)
            if dlam:
                w.axpy(a * dlam, self.d1)
            self._lam = lam0 + a * dlam
            w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            self._assemble_residual()
            if np.isfinite(self.b.norm()) and self.p.min_jacobian() > 0:
                if merit is None or merit(4 * merit.start) <= 4 * merit.start:
                    w0.destroy()
                    return True
                fallback = fallback or a
            w0.copy(w)
            w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            a *= 0.5
        if fallback is not None:  # no shorter step does better: take the full valid one
            w.axpy(fallback, self.d2)
            if dlam:
                w.axpy(fallback * dlam, self.d1)
            self._lam = lam0 + fallback * dlam
            w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            self._assemble_residual()
            w0.destroy()
            return True
        self._lam = lam0
        w0.destroy()
        return False

    def _constrained_rows(self) -> np.ndarray:
        """Local indices of the owned dofs that the Dirichlet conditions fix."""
        probe = self.b.duplicate()
        probe.set(1.0)
        fem_petsc.set_bc(probe, self.bcs)  # homogeneous: 0 on the constrained rows
        rows = np.flatnonzero(probe.array_r == 0.0).astype(PETSc.IntType)
        probe.destroy()
        return rows

    def _factorise(self) -> bool:
        self.A.zeroEntries()
        # assembled without the conditions, K g (the grip's columns) is one product away;
        # a separate form for it would be a compile of its own
        fem_petsc.assemble_matrix(self.A, self.p.jacobian)
        self.A.assemble()
        self.A.mult(self.gvec, self.bg)
        self.A.zeroRowsColumnsLocal(self._bc_rows, diag=1.0)
        if not self.linear.set_operator():
            return False
        self.n_factorisations += 1
        self._d1_current = False
        return True

    def _backsolve(self, rhs, x) -> bool:
        return self.linear.solve(rhs, x)

    def destroy(self) -> None:
        for obj in (self.linear, self.A, self.b, self.bg, self.d1, self.d2, self.h):
            obj.destroy()


