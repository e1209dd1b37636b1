"""Newton's method with a bordered system for path following (PETSc, MUMPS LU).

The grip displacement lambda is an unknown beside the state w = w_0 + lambda g (g is 1
on the moving grip's dofs). Each iteration solves two systems on one factorisation,
d1 = -K^-1 (K g), d2 = -K^-1 R, and takes the load increment from a linear constraint:

- grip control: lambda = target;
- crack-opening control: c . w = target, with c picking the opening at the notch.

A failed factorisation, a NaN/Inf or too many iterations is a failed step; the caller
restores the last converged state and cuts the step.
"""

from __future__ import annotations

import dataclasses
import logging

from petsc4py import PETSc

import numpy as np
from dolfinx.fem import petsc as fem_petsc

from . import compat

__all__ = ["BorderedNewton", "NewtonResult"]

log = logging.getLogger(__name__)


@dataclasses.dataclass
class NewtonResult:
    converged: bool
    iterations: int
    residual: float
    reason: str = ""


class BorderedNewton:
    """Newton on (w, lambda) for a :class:`~fenics_triad.problem.TriadProblem`.

    Args:
        problem: owns the forms, ``w`` and the lifting ``g``.
        bcs: homogeneous Dirichlet conditions on every constrained dof (grips).
        grip_dofs: local indices (in W) of the moving grip's dofs; g = 1 there.
        constraint: PETSc vector c for crack-opening control (None: grip control only).
    """

    def __init__(self, problem, bcs, grip_dofs, constraint=None, rtol=1e-8, atol=1e-10,
                 max_iterations=25):
        self.p, self.bcs = problem, list(bcs)
        self.rtol, self.atol, self.max_iterations = rtol, atol, max_iterations
        self.lam = 0.0
        problem.g.x.array[:] = 0.0
        problem.g.x.array[grip_dofs] = 1.0
        self.grip_dofs = grip_dofs
        self.c = constraint
        self.A = fem_petsc.create_matrix(problem.jacobian)
        self.b = fem_petsc.create_vector(problem.residual)
        self.bg, self.d1, self.d2 = self.b.duplicate(), self.b.duplicate(), self.b.duplicate()
        self._bc_rows = self._constrained_rows()
        self.gvec = compat.petsc_vec(problem.g)
        comm = problem.mesh.comm
        self.ksp = PETSc.KSP().create(comm)
        self.ksp.setOperators(self.A)
        self.ksp.setType("preonly")
        pc = self.ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        self.ksp.setErrorIfNotConverged(True)
        self.n_factorisations = 0
        self._d1_current = False  # d1 belongs to the current factorisation

    # -- assembled quantities --------------------------------------------------------
    def _assemble_residual(self) -> None:
        with self.b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(self.b, self.p.residual)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    def reaction(self) -> float:
        """Force on the moving grip per unit thickness: the residual's action on g."""
        self._assemble_residual()
        return self.gvec.dot(self.b)

    def opening(self) -> float:
        """c . w (the crack opening at the notch), 0 without a constraint vector."""
        return 0.0 if self.c is None else self.c.dot(compat.petsc_vec(self.p.w))

    def _set_grip(self) -> None:
        self.p.w.x.array[self.grip_dofs] = self.lam

    # -- Newton ----------------------------------------------------------------------
    def solve(self, target: float, mode: str = "grip", reuse: bool = False) -> NewtonResult:
        """Iterate until R = 0 and the constraint holds (mode "grip" or "opening").

        ``reuse``: start from the last factorisation (modified Newton) and refactorise
        only when an iteration reduces the residual by less than 4x; for the small
        corrections of staggered passes the factorisation is most of the cost.
        """
        w = compat.petsc_vec(self.p.w)
        if mode == "grip":
            self.lam = target
            self._set_grip()
        fresh = False  # b already holds the residual of the current state
        factorised = reuse and self.n_factorisations > 0
        r_last = None
        for it in range(self.max_iterations + 1):
            if not fresh:
                self._assemble_residual()
            ref = self.b.norm()
            fem_petsc.set_bc(self.b, self.bcs)
            rnorm = self.b.norm()
            if not np.isfinite(rnorm) or not np.isfinite(ref):
                return NewtonResult(False, it, rnorm, "NaN/Inf in the residual")
            gap = 0.0 if mode == "grip" else target - self.opening()
            scale = max(abs(target), 1e-12)
            if rnorm <= max(self.rtol * ref, self.atol) and abs(gap) <= 1e-10 * scale:
                return NewtonResult(True, it, rnorm)
            if it == self.max_iterations:
                break
            if not (reuse and factorised) or (r_last is not None and rnorm > 0.25 * r_last):
                if not self._factorise():
                    return NewtonResult(False, it, rnorm, "factorisation failed")
                factorised = True
            r_last = rnorm
            self.b.scale(-1.0)
            if not self._backsolve(self.b, self.d2):
                return NewtonResult(False, it, rnorm, "linear solve failed")
            if mode == "grip":
                dlam = 0.0
            else:
                if not self._d1_current:  # d(w)/d(lambda) of the factorised tangent
                    fem_petsc.set_bc(self.bg, self.bcs)  # bg = K g (_factorise)
                    self.bg.scale(-1.0)
                    if not self._backsolve(self.bg, self.d1):
                        return NewtonResult(False, it, rnorm, "linear solve failed")
                    self.d1.axpy(1.0, self.gvec)
                    self._d1_current = True
                denom = self.c.dot(self.d1)
                if not np.isfinite(denom) or abs(denom) < 1e-300:
                    return NewtonResult(False, it, rnorm, "constraint not controllable")
                dlam = (gap - self.c.dot(self.d2)) / denom
            if not self._update(w, dlam):
                return NewtonResult(False, it, rnorm, "NaN/Inf or det F <= 0 in every trial state")
            fresh = True  # _update assembled the residual of the accepted state
        return NewtonResult(False, self.max_iterations, rnorm, "no convergence")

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

    def _update(self, w, dlam: float, backtracks: int = 6) -> bool:
        """w += a (d2 + dlam d1), halving a while the trial state is NaN/Inf or inverted.

        On success ``b`` holds the residual of the accepted state (no reassembly needed).

        Broken cells carry almost no stress, so a full Newton update can invert them
        (det F <= 0; ln det C of a Hencky strain is then NaN, or a spurious root is
        found); a shorter update keeps them valid.
        """
        w0 = w.copy()
        lam0, a = self.lam, 1.0
        for _ in range(backtracks + 1):
            w.axpy(a, self.d2)
            if dlam:
                w.axpy(a * dlam, self.d1)
            self.lam = lam0 + a * dlam
            w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            self._assemble_residual()
            if np.isfinite(self.b.norm()) and self.p.min_jacobian() > 0:
                w0.destroy()
                return True
            w0.copy(w)
            w.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
            a *= 0.5
        self.lam = lam0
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
        # a separate form for it was a sixth of the cold JIT
        fem_petsc.assemble_matrix(self.A, self.p.jacobian)
        self.A.assemble()
        self.A.mult(self.gvec, self.bg)
        self.A.zeroRowsColumnsLocal(self._bc_rows, diag=1.0)
        try:
            self.ksp.setOperators(self.A)
            self.ksp.setUp()
        except PETSc.Error:
            return False
        self.n_factorisations += 1
        self._d1_current = False
        return True

    def _backsolve(self, rhs, x) -> bool:
        try:
            self.ksp.solve(rhs, x)
        except PETSc.Error:
            return False
        return bool(np.isfinite(x.norm()))

    def destroy(self) -> None:
        for obj in (self.ksp, self.A, self.b, self.bg, self.d1, self.d2):
            obj.destroy()


