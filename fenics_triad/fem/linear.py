"""The linear solves of a Newton iteration: a direct LU, or Krylov with algebraic multigrid.

``mumps`` (any ranks) and ``petsc`` (PETSc's own LU, one rank, no pivoting) factorise K.
PETSc's LU is about three times faster than MUMPS' on the gap test's 2D meshes; without
pivoting, it fails on a zero pivot and can lose accuracy on a small one, so a ``petsc``
factorisation that fails, or a solve whose residual exceeds ``LU_CHECK`` of the right-hand
side's norm, is done again by MUMPS' LU of the same K, and counted (``n_fallbacks``).
``gamg`` is GMRES preconditioned by PETSc's smoothed-aggregation multigrid with the
rigid-body modes of the displacement as its near-nullspace (3 in 2D, 6 in 3D). In 2D the
unknowns are u and the cell-wise thickness strain e33, which couples to nothing but its
own cell: a Schur split keeps the multigrid on u (its rigid modes) and solves the e33
block by its diagonal. Memory and time per solve grow about linearly with the dofs
where an LU's fill grows faster (3D meshes).

Near broken cells (residual stiffness 1 - damage_cap) K is ill-conditioned far beyond
what the multigrid's aggregates see; a Krylov solve that does not reach its tolerance
there is done again by MUMPS' LU of the same K, and counted (``n_fallbacks``).
"""

from __future__ import annotations

import logging

from petsc4py import PETSc

import numpy as np

__all__ = ["LINEAR_SOLVERS", "OPTIONS_PREFIX", "LinearSolver", "rigid_body_modes"]

log = logging.getLogger(__name__)

LINEAR_SOLVERS = ("mumps", "petsc", "gamg")
#: ``petsc``: the largest residual of a solve, relative to the right-hand side, that is
#: kept (a larger one, from a small pivot, is solved again by MUMPS)
LU_CHECK = 1e-9
#: PETSc options of the ``gamg`` solver start with this, e.g.
#: ``PETSC_OPTIONS="-triad_pc_gamg_threshold 0.02"`` (2D: ``-triad_fieldsplit_u_...``)
OPTIONS_PREFIX = "triad_"


def rigid_body_modes(W, A) -> list:
    """Orthonormal rigid-body modes of the displacement as vectors of ``A``'s layout:
    translations and rotations about the origin (3 in 2D, 6 in 3D), zero on every other
    field (e33 in 2D)."""
    gdim = W.mesh.geometry.dim
    Wu = W.sub(0) if W.num_sub_spaces and gdim == 2 else W
    n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
    modes = [A.createVecLeft() for _ in range(3 if gdim == 2 else 6)]
    arrays = [np.zeros(n_owned) for _ in modes]
    for c in range(gdim):
        Vc, dofs = Wu.sub(c).collapse()
        dofs = np.asarray(dofs)
        x = Vc.tabulate_dof_coordinates()
        keep = dofs < n_owned
        dofs, x = dofs[keep], x[keep]
        arrays[c][dofs] = 1.0
        if gdim == 2:  # rotation (-y, x)
            arrays[2][dofs] = -x[:, 1] if c == 0 else x[:, 0]
        else:  # rotations about z, x, y: (-y, x, 0), (0, -z, y), (z, 0, -x)
            rot = {0: ((3, -x[:, 1]), (5, x[:, 2])), 1: ((3, x[:, 0]), (4, -x[:, 2])),
                   2: ((4, x[:, 1]), (5, -x[:, 0]))}[c]
            for k, values in rot:
                arrays[k][dofs] = values
    for v, a in zip(modes, arrays):
        v.array[:] = a
    for i, v in enumerate(modes):  # Gram-Schmidt (the modes are independent)
        for u in modes[:i]:
            v.axpy(-v.dot(u), u)
        v.normalize()
    return modes


class LinearSolver:
    """K x = b for the Newton iterations of one problem: :meth:`set_operator` once per
    assembled K (an LU factorises there; the multigrid builds its hierarchy), then
    :meth:`solve` for each right-hand side.

    Args:
        kind: one of LINEAR_SOLVERS.
        W: the problem's space (the rigid-body modes and, in 2D, the Schur split).
        A: the matrix that will hold K (its layout).
        rtol: ``gamg``: GMRES' tolerance on the true residual, relative to b's norm.
        max_it: ``gamg``: GMRES iterations before the LU takes over.
    """

    def __init__(self, kind: str, W, A, rtol: float = 1e-10, max_it: int = 300):
        if kind not in LINEAR_SOLVERS:
            raise ValueError(f"linear solver: expected one of {LINEAR_SOLVERS}, got {kind!r}")
        comm = W.mesh.comm
        if kind == "petsc" and comm.size > 1:
            raise ValueError("linear solver: PETSc's own LU runs on one rank only")
        self.kind, self.A = kind, A
        self.n_fallbacks = self.krylov_iterations = 0
        self._lu = _lu_ksp(comm, A, "petsc" if kind == "petsc" else "mumps")
        # petsc: MUMPS' LU, made when first needed, for a K that PETSc's does not serve
        self._mumps, self._on_mumps, self._r = None, False, None
        self._lu_current = False  # the LU belongs to the current K
        self._ksp, self._split, self._Sp, self._u_modes = None, None, None, None
        if kind == "gamg":
            self._ksp, self._split, self._u_modes = _gamg_ksp(comm, W, A, rtol, max_it)

    def set_operator(self) -> bool:
        """Take the matrix's current entries (K assembled, its Dirichlet rows set). False
        if the LU factorisation fails (a singular K)."""
        self._lu_current = False
        if self._ksp is None:
            return self._factorise()
        self._ksp.setOperators(self.A)
        try:
            if self._split is not None:
                self._schur_preconditioner()
            self._ksp.setUp()
        except PETSc.Error:  # the multigrid's set-up failed: the LU serves this K
            self.n_fallbacks += 1
            return self._factorise()
        return True

    def _schur_preconditioner(self) -> None:
        """2D: S = K_uu - K_ue diag(K_ee)^-1 K_eu, with the rigid-body modes for the
        multigrid: the Schur complement on u, exact where e33 is DG0 (K_ee diagonal; of a
        higher degree, K_ee's cell blocks make it a preconditioner only)."""
        e, u = self._split
        K_uu = self.A.createSubMatrix(u, u)
        K_ue = self.A.createSubMatrix(u, e)
        K_eu = self.A.createSubMatrix(e, u)
        K_ee = self.A.createSubMatrix(e, e)
        d = K_ee.getDiagonal()
        d.reciprocal()
        K_eu.diagonalScale(L=d)
        coupling = K_ue.matMult(K_eu)
        S = K_uu.copy()
        S.axpy(-1.0, coupling)
        S.setNearNullSpace(self._u_modes)
        for m in (K_uu, K_ue, K_eu, K_ee, coupling, d, self._Sp):
            if m is not None:
                m.destroy()
        self._Sp = S
        self._ksp.getPC().setFieldSplitSchurPreType(PETSc.PC.SchurPreType.USER, S)

    def _factorise(self) -> bool:
        self._on_mumps = False
        if not _set_up(self._lu, self.A):
            if self.kind != "petsc":
                return False
            return self._to_mumps()  # a zero pivot
        self._lu_current = True
        return True

    def _to_mumps(self) -> bool:
        """petsc: MUMPS' LU of the current K instead of PETSc's."""
        self.n_fallbacks += 1
        if self._mumps is None:
            self._mumps = _lu_ksp(self.A.getComm(), self.A, "mumps")
        self._on_mumps = _set_up(self._mumps, self.A)
        self._lu_current = self._on_mumps
        log.debug("PETSc's LU does not serve this K: MUMPS' LU")
        return self._on_mumps

    def _lu_solve(self, b, x) -> bool:
        try:
            (self._mumps if self._on_mumps else self._lu).solve(b, x)
        except PETSc.Error:
            return False
        return bool(np.isfinite(x.norm()))

    def solve(self, b, x) -> bool:
        """x = K^-1 b; False if no solve gives a finite x."""
        if self._ksp is not None and not self._lu_current:
            x.set(0.0)
            try:
                self._ksp.solve(b, x)
                ok = self._ksp.getConvergedReason() > 0
            except PETSc.Error:
                ok = False
            self.krylov_iterations += self._ksp.getIterationNumber()
            if ok and np.isfinite(x.norm()):
                return True
            self.n_fallbacks += 1
            log.debug("GMRES stopped (%s after %d iterations): MUMPS' LU of this K",
                      self._ksp.getConvergedReason(), self._ksp.getIterationNumber())
            if not self._factorise():
                return False
        ok = self._lu_solve(b, x)
        if self.kind == "petsc" and not self._on_mumps and not (ok and self._accurate(b, x)):
            return self._to_mumps() and self._lu_solve(b, x)
        return ok

    def _accurate(self, b, x) -> bool:
        """|b - K x| <= LU_CHECK |b|: PETSc's LU without pivoting kept its accuracy."""
        if self._r is None:
            self._r = b.duplicate()
        self.A.mult(x, self._r)
        self._r.axpy(-1.0, b)
        return self._r.norm() <= LU_CHECK * b.norm()

    def destroy(self) -> None:
        for obj in (self._lu, self._mumps, self._r, self._ksp, self._Sp, self._u_modes,
                    *(self._split or ())):
            if obj is not None:
                obj.destroy()


def _set_up(ksp, A) -> bool:
    """Factorise A with an LU ``ksp``; False if the factorisation fails."""
    try:
        ksp.setOperators(A)
        ksp.setUp()
    except PETSc.Error:
        return False
    return True


def _lu_ksp(comm, A, package: str):
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType(package)
    if package == "petsc":  # minimum degree: the fastest of PETSc's orderings on these meshes
        pc.setFactorOrdering("qmd")
    ksp.setErrorIfNotConverged(True)
    return ksp


def _gamg_ksp(comm, W, A, rtol: float, max_it: int):
    ksp = PETSc.KSP().create(comm)
    ksp.setOperators(A)
    ksp.setType("gmres")
    ksp.setGMRESRestart(max_it)
    ksp.setPCSide(PETSc.PC.Side.RIGHT)  # the tolerance on the true residual
    ksp.setTolerances(rtol=rtol, atol=0.0, max_it=max_it)
    pc = ksp.getPC()
    ksp.setOptionsPrefix(OPTIONS_PREFIX)
    modes = PETSc.NullSpace().create(vectors=rigid_body_modes(W, A), comm=comm)
    if W.mesh.geometry.dim == 3:
        A.setNearNullSpace(modes)
        pc.setType("gamg")
        ksp.setFromOptions()
        return ksp, None, None
    # 2D: e33 couples only to its own cell, so its block is diagonal and the Schur
    # complement on u, K_uu - K_ue diag(K_ee)^-1 K_eu, is exact and sparse; the
    # multigrid solves that one with the rigid-body modes (LinearSolver builds it for
    # each K: _schur_preconditioner)
    n_owned = W.dofmap.index_map.size_local * W.dofmap.index_map_bs
    start = A.getOwnershipRange()[0]
    split = []
    for i in range(W.num_sub_spaces):
        dofs = np.asarray(W.sub(i).collapse()[1])
        split.append(PETSc.IS().createGeneral(
            np.sort(dofs[dofs < n_owned]).astype(PETSc.IntType) + start, comm=comm))
    u_vecs = []
    for v in modes.getVecs():
        sub = v.getSubVector(split[0])
        u_vecs.append(sub.copy())
        v.restoreSubVector(split[0], sub)
    u_modes = PETSc.NullSpace().create(vectors=u_vecs, comm=comm)
    modes.destroy()  # only its restriction to u serves (the Schur complement's)
    pc.setType("fieldsplit")
    pc.setFieldSplitIS(("e33", split[1]), ("u", split[0]))
    pc.setFieldSplitType(PETSc.PC.CompositeType.SCHUR)
    pc.setFieldSplitSchurFactType(PETSc.PC.SchurFactType.FULL)
    # the sub-solvers by options: they exist only once the split is set up
    opts = PETSc.Options()
    for key, value in (("fieldsplit_u_ksp_type", "preonly"), ("fieldsplit_u_pc_type", "gamg"),
                       ("fieldsplit_e33_ksp_type", "preonly"),
                       ("fieldsplit_e33_pc_type", "jacobi")):
        if not opts.hasName(OPTIONS_PREFIX + key):  # a user's own choice stays
            opts[OPTIONS_PREFIX + key] = value
    ksp.setFromOptions()
    return ksp, (split[1], split[0]), u_modes
