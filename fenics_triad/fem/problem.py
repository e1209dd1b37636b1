"""The finite-element problem: unknowns, forms, history, crack band.

:class:`TriadProblem` owns the residual and Jacobian forms, the history (maxima of the
driving strains) in Quadrature functions, and the Expressions that read them.
:meth:`update` evaluates the implicit history of the current state (inside a step);
:meth:`advance` commits it after the step has converged (dolfinx_materials' split).
A history that is fixed during a solve (kappa_n; IMPL-EX's kappa_trial) reaches the
forms as its damage in a Quadrature function, refilled when the history changes, so
those kernels carry no damage law.

Schemes: "implicit" writes kappa = max_value(kappa_old, drive(H(u))) into the residual
(consistent tangent, singular at the steep drops under grip control); "implex"
(Oliver, Huespe, Cante 2008) uses kappa extrapolated from the last two converged steps,
fixed within the step, so the tangent is the damaged secant, regular where damage < 1.
"staggered" has the forms of "implex" and corrects the extrapolated history by fixed-point
passes, kappa_trial <- kappa(H(u)), until damage no longer changes (:meth:`correct`): the
converged step is the implicit (backward Euler) solution, reached with regular tangents.
"""

from __future__ import annotations

import contextlib
import functools
import math

from mpi4py import MPI
from petsc4py import PETSc

import numpy as np
import ufl
from dolfinx import fem
from dolfinx.fem import petsc as fem_petsc

from .. import compat
from ..model.constitutive import TriadComposite
from ..model.elasticity import isotropic_stress
from ..model.kinematics import deformation_gradient, strain
from .jit import JitBatch, Job

__all__ = ["SCHEMES", "TriadProblem", "cell_widths", "crack_band_ratio"]

SCHEMES = ("implex", "staggered", "implicit")
#: the split measure's parts (implicit scheme): cells where damage may grow, frozen ones
ACTIVE, FROZEN = 1, 0


def cell_widths(msh, normal_axis=None) -> np.ndarray:
    """Width h of each local cell: its extent along coordinate ``normal_axis``, or its
    longest edge (``None``)."""
    n = compat.num_local_cells(msh)
    if normal_axis is None:
        return compat.cell_size(msh, np.arange(n, dtype=np.int32))
    x = compat.cell_nodes(msh)[:n, :, normal_axis]
    return x.max(axis=1) - x.min(axis=1)


def crack_band_ratio(msh, h_ref: float, band_cells=None, normal_axis=None):
    """DG0 field r = min(h / h_ref, 1) with h the width of each cell across the crack.

    h is the cell's extent along coordinate ``normal_axis`` (the expected crack's normal:
    a crack through a row of cells localises in a band that wide), or its longest edge
    when the crack's direction is not known (``None``).
    Returns (r, h_max_band): the field and the largest h among ``band_cells``.
    """
    V0 = compat.scalar_space(msh, "DG", 0)
    r = fem.Function(V0, name="crack_band_ratio")
    h = cell_widths(msh, normal_axis)
    r.x.array[compat.cell_dofs(V0)[:, 0]] = np.minimum(h / h_ref, 1.0)
    hb = h[band_cells] if band_cells is not None else h
    h_band = msh.comm.allreduce(float(hb.max()) if hb.size else 0.0, op=MPI.MAX)
    return r, h_band


def _broken(damage, cap):
    """UFL condition: every damage mechanism present is at the cap (None: never)."""
    omega_m, omega_mu = damage
    vals = ([omega_m] if omega_m is not None else []) + [o for o in omega_mu if o is not None]
    if omega_m is None or len(vals) < 1 + len(omega_mu):  # an undamageable part never breaks
        return None
    low = vals[0]
    for o in vals[1:]:
        low = ufl.min_value(low, o)
    return ufl.ge(low, cap)


def _capped(damage, cap):
    omega_m, omega_mu = damage
    return (None if omega_m is None else ufl.min_value(omega_m, cap),
            [None if o is None else ufl.min_value(o, cap) for o in omega_mu])


def _where(broken, value, broken_value):
    """value at intact points, broken_value() at broken ones (no condition: value)."""
    if broken is None:
        return value
    return ufl.conditional(broken, broken_value(), value)


def _linear_strain(u, e33=None):
    """sym(grad u), 3 x 3 (plane stress: e33 as its 33 component)."""
    if e33 is None:
        return ufl.sym(ufl.grad(u))
    G = ufl.sym(ufl.grad(u))
    return ufl.as_matrix([[G[0, 0], G[0, 1], 0], [G[1, 0], G[1, 1], 0], [0, 0, e33]])


class _DamageField:
    """The damage at a history Function's values as a Quadrature function, in the layout of
    :meth:`TriadComposite.damage`: forms that read a history fixed during a solve (kappa_n;
    IMPL-EX's kappa_trial) then carry no damage law, which is evaluated once per change of
    the history by the problem's damage Expression (:meth:`sync`) instead of in every
    kernel of every assembly."""

    def __init__(self, msh, model: TriadComposite, kappa, name: str, quadrature_degree: int):
        K = len(model.triads)
        Qd = compat.quadrature_space(msh, quadrature_degree, 1 + K)
        self.omega = fem.Function(Qd, name=name)
        dofs = compat.cell_dofs(Qd)
        self._index = (dofs[:, :, None] * (1 + K) + np.arange(1 + K)).ravel()
        self._kappa, self._of = kappa, None
        e = model.effects
        yarn = e.yarn_axial_damage or e.yarn_transverse_damage
        #: the damage as UFL, (omega_m, [omega_mu]) with None for a mechanism left out
        self.damage = (self.omega[0] if e.matrix_damage else None,
                       [self.omega[1 + k] if yarn else None for k in range(K)])

    def sync(self, damage_values) -> None:
        """omega = damage_values(kappa) if kappa changed (every local cell, ghosts too)."""
        kappa = self._kappa.x.array
        if self._of is None or not np.array_equal(self._of, kappa):
            self.omega.x.array[self._index] = damage_values(kappa).ravel()
            self._of = kappa.copy()


class TriadProblem:
    """Quasi-static equilibrium of the triad composite.

    Args:
        msh: 2D (plane stress, unknowns u and e33) or 3D mesh.
        model: the constitutive model.
        measure: strain measure, "small", "green" or "hencky".
        degree: Lagrange degree of u (e33 is DG of degree - 1).
        quadrature_degree: the dx rule; history lives at its points.
        scheme: "implex", "staggered" or "implicit".
        band_ratio: crack-band ratio r (DG0 Function) or None (r = 1).
        damage_cap: damage is capped at this value in residual and Jacobian (1 - cap is
            the residual stiffness of broken points).
        external: callable v -> linear form of the external load (dead load).
        release: ("implicit") also compile the released secant energy of the step and its
            derivative, the constraint of dissipation control; True counts every cell, a
            DG0 Function its cells weighted by its values (1 in the region the control
            measures, 0 outside).
    """

    def __init__(self, msh, model: TriadComposite, measure="hencky", degree=1,
                 quadrature_degree=1, scheme="implex", band_ratio=None,
                 damage_cap=0.999999, external=None, release=False):
        if scheme not in SCHEMES:
            raise ValueError(f"scheme: expected one of {SCHEMES}, got {scheme!r}")
        self.mesh, self.model, self.scheme, self.measure = msh, model, scheme, measure
        self.plane = msh.geometry.dim == 2
        if self.plane != model.plane:
            raise ValueError("model.plane must match the mesh dimension")
        self.W = (compat.mixed_space(msh, degree, degree - 1) if self.plane
                  else compat.vector_space(msh, degree))
        self.w = fem.Function(self.W, name="state")
        self.g = fem.Function(self.W, name="grip_lifting")
        if self.plane:
            u, e33 = ufl.split(self.w)
            v = ufl.split(ufl.TestFunction(self.W))[0]
        else:
            u, e33, v = self.w, None, ufl.TestFunction(self.W)
        md = {"quadrature_degree": quadrature_degree, "quadrature_scheme": "default"}
        self.dx = ufl.Measure("dx", domain=msh, metadata=md)
        self.q_points = compat.quadrature_points(msh, quadrature_degree)
        self._q_weights = compat.quadrature_weights(msh, quadrature_degree)
        self.F = ufl.variable(deformation_gradient(u, e33, measure, model.thickness))
        # a variable, so that a tangent at a fixed history can be dT/dH (below)
        self.H = ufl.variable(strain(self.F, measure, self.plane))
        r = 1.0 if band_ratio is None else band_ratio
        self.band_ratio = band_ratio

        # the cells whose release dissipation control measures (None: all of them)
        self.release_region = None if isinstance(release, bool) else release
        # every form and Expression is compiled at the end, side by side (JitBatch)
        jit = JitBatch(msh)
        damage, damage_t, damage_psi, broken_psi = self._history_forms(
            quadrature_degree, r, damage_cap, release is not False, jit)
        self.damage = damage
        # Residual and tangent share the capped damage (a residual stiffness of 1 - cap,
        # Abaqus' DMAX): with damage at exactly 1 a node inside a broken band floats and
        # the plane-stress e33 of a broken cell drifts (T_33 = 0 for any e33), so Newton's
        # updates there are unbounded.
        self.T = model.stress(self.H, damage_t)
        dw = ufl.TestFunction(self.W)
        self.R_internal = self._virtual_work(self.T, u, e33, dw, damage_cap) * self.dx
        if self._split is not None:
            # implicit: the cells where no damage can grow carry the stress at kappa_n
            # (no damage derivative) and no release (set_active_cells)
            T_n = model.stress(self.H, self._damage_n)
            dxs = self._split
            R = (self._virtual_work(self.T, u, e33, dw, damage_cap) * dxs(ACTIVE)
                 + self._virtual_work(T_n, u, e33, dw, damage_cap) * dxs(FROZEN))
        else:
            R = self.R_internal
        # The dead load is a form of its own: the model's residual is then one compiled
        # kernel for every sigma_xx, and the load's is a few lines (a facet integral).
        # Its derivative is zero, so the tangent is R's either way.
        self._external = None if external is None else jit.add(compat.form, external(v))
        du = ufl.TrialFunction(self.W)
        if self._split is None:  # the history is fixed during a solve: T depends on H alone
            J = self._tangent_at_fixed_history(self.T, dw, du) * self.dx
        else:
            J = ufl.derivative(R, self.w, du)
        self._energy_forms(damage_psi, broken_psi, jit)
        # the largest kernels first: the Jacobian and the release's gradient
        if self._split is not None:
            split = functools.partial(jit.add, compat.CellSplitForm)
            forms = {"residual": split(R, msh), "jacobian": split(J, msh, first=True)}
            if self._release is not None:
                rel = self._release * dxs(ACTIVE)
                forms.update(release_form=split(rel, msh), release_gradient=split(
                    ufl.derivative(rel, self.w, ufl.TestFunction(self.W)), msh, first=True))
        else:
            forms = {"residual": jit.add(compat.form, R),
                     "jacobian": jit.add(compat.form, J, first=True)}
        self._output_expr = self._build_output_expr(jit)
        F2 = self.F
        detF = F2[0, 0] * F2[1, 1] - F2[0, 1] * F2[1, 0] if self.plane else ufl.det(F2)
        # det F alone: which points are broken is known from the history (min_jacobian),
        # and the damage laws in this kernel made it most of a Newton iteration's cost
        self._jacobian_expr = jit.add(compat.expression, detF, self.q_points)
        self._damage_cap = damage_cap
        self._damage_memo = []
        jit.compile()
        # the attributes that hold a job until now get its form or Expression
        for name, value in list(vars(self).items()):
            if isinstance(value, Job):
                setattr(self, name, value.value)
        self._external_vec = None if external is None else \
            fem_petsc.create_vector(self._external)
        if self.stored_energy_form is not None:
            self._psi_cells = fem_petsc.create_vector(self.stored_energy_form)
        if self._split is not None:
            self._split_forms = {k: job.value for k, job in forms.items()}
            n_cells = compat.num_local_cells(msh)
            self._active = np.ones(n_cells, dtype=bool)
            self._frozen = np.zeros(self.kappa_old.x.array.size, dtype=bool)
            self._forms = {k: f.split(self._active) for k, f in self._split_forms.items()}
        else:
            self._forms = {k: job.value for k, job in forms.items()}
            self._forms.update(release_form=None, release_gradient=None)

    def _tangent_at_fixed_history(self, T, dw, du):
        """The derivative of :meth:`_virtual_work` in w along du where T is a function of H
        alone: dH[dw] : dT/dH : dH[du] + T : d2H[dw, du]. FFCx then builds dT/dH once a
        point instead of the chain through every triad for each pair of arguments."""
        dH = ufl.derivative(self.H, self.w, dw)
        C = ufl.diff(T, self.H)
        i, j, k, l = ufl.indices(4)
        J = (dH[i, j] * C[i, j, k, l] * ufl.derivative(self.H, self.w, du)[k, l]
             + ufl.inner(T, ufl.derivative(dH, self.w, du)))
        if self.broken is not None:
            J = ufl.conditional(self.broken, ufl.derivative(
                ufl.inner(self._T_res, ufl.derivative(self._eps, self.w, dw)), self.w, du), J)
        if self.plane and self.model.thickness != "plane_stress":
            J = J + self.model.params.matrix.E * ufl.split(du)[1] * ufl.split(dw)[1]
        return J

    def _virtual_work(self, T, u, e33, dw, damage_cap):
        """T : dH[dw] per unit volume, with the broken points' residual law and, where the
        thickness strain is not solved, the e33 row."""
        work = ufl.inner(T, ufl.derivative(self.H, self.w, dw))
        # a point where every mechanism is at the cap is broken. It carries a residual
        # stiffness on the linear strain instead of the damaged law on H: its
        # finite-strain kinematics would be evaluated on cells that neighbours crush or
        # invert (NaN for Hencky), though they carry nothing.
        if self.broken is not None:
            eps = _linear_strain(u, e33)
            # PDMS alone as the residual material: a small form, and enough to keep the
            # broken points' dofs regular
            T_res = (1 - damage_cap) * isotropic_stress(self.model.params.matrix, eps)
            work = ufl.conditional(self.broken, ufl.inner(T_res, ufl.derivative(eps, self.w, dw)),
                                   work)
            self._T_res, self._eps = T_res, eps
        if self.plane and self.model.thickness != "plane_stress":
            # F_33 does not depend on e33 here: its equation E e33 = 0 keeps the mixed
            # space (and everything built on it) as in plane stress
            work = work + self.model.params.matrix.E * e33 * ufl.split(dw)[1]
        return work

    # -- the forms the solver assembles ------------------------------------------------
    @property
    def residual(self):
        """The internal virtual work's form (``assemble_residual`` subtracts the dead
        load's)."""
        self._sync_damage()
        return self._forms["residual"]

    @property
    def external_load(self):
        """The dead load's virtual work, a form of its own (None without a load)."""
        return self._external

    def assemble_residual(self, b) -> None:
        """b = the residual at the current state: the internal virtual work minus the
        dead load's, ghosts summed (b's entries are overwritten)."""
        with b.localForm() as bl:
            bl.set(0.0)
        fem_petsc.assemble_vector(b, self.residual)
        if self._external is not None:
            f = self._external_vec
            with f.localForm() as fl:
                fl.set(0.0)
            fem_petsc.assemble_vector(f, self._external)
            with b.localForm() as bl, f.localForm() as fl:  # the ghosts' shares too
                bl.axpy(-1.0, fl)
        b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)

    @property
    def jacobian(self):
        """Its derivative, the consistent tangent."""
        self._sync_damage()
        return self._forms["jacobian"]

    @property
    def release_form(self):
        """Implicit scheme with ``release``: the secant energy released by the step's damage
        growth, D (None otherwise)."""
        self._sync_damage()
        return self._forms.get("release_form")

    @property
    def release_gradient(self):
        """h = dD/dw (None without the release form)."""
        self._sync_damage()
        return self._forms.get("release_gradient")

    def active_cells(self) -> np.ndarray:
        """Implicit scheme: which local cells the forms let damage grow in (a copy)."""
        return self._active.copy() if self._split is not None else \
            np.ones(compat.num_local_cells(self.mesh), dtype=bool)

    def set_active_cells(self, active: np.ndarray) -> None:
        """Implicit scheme: let damage grow only in these local cells (a boolean each).
        The others are frozen: their history is held at kappa_n, their forms carry the
        stress at kappa_n without its damage derivative, and they release nothing, so
        the forms cost what the undamaged parts of the model cost there. Newly active
        cells' history is freed (max(kappa_n, drive))."""
        if self._split is None:
            return
        active = np.asarray(active, dtype=bool)
        if np.array_equal(active, self._active):
            return
        woken = np.zeros_like(self._frozen)
        woken[self._q_index[active & ~self._active].ravel()] = True
        self._active = active.copy()
        self._frozen[:] = False
        self._frozen[self._q_index[~active].ravel()] = True
        self._forms = {k: f.split(active) for k, f in self._split_forms.items()}
        kn = self.kappa_old.x.array
        self.kappa_lower.x.array[woken] = kn[woken]
        self.kappa_upper.x.array[woken] = self.UNBOUNDED
        self.hold_history(self._frozen)

    def frozen_components(self) -> np.ndarray:
        """Boolean mask of the history components in frozen cells (a copy)."""
        return self._frozen.copy() if self._split is not None else \
            np.zeros(self.kappa_old.x.array.size if self.has_history else 0, dtype=bool)

    def _energy_forms(self, damage_psi, broken_psi, jit):
        """The secant energy per owned cell, the matrix's and the yarns' (a DG0 test
        function tells it by place): the stored energy where a potential exists; damage
        growing at a fixed state releases it (the dissipation)."""
        msh, model = self.mesh, self.model
        # per unit thickness (J/m) in 2D
        psi = 0.5 * ufl.inner(model.stress(self.H, damage_psi), self.H)
        psi_m = 0.5 * model.params.volume_fraction.matrix * ufl.inner(
            model.matrix_stress(self.H, damage_psi[0]), self.H)
        psi_m, psi_y = (_where(broken_psi, psi_m, lambda: 0.5 * ufl.inner(self._T_res, self._eps)),
                        _where(broken_psi, psi - psi_m, lambda: 0.0))
        self.stored_energy_form = None
        if model.has_potential or model.n_history:
            V0 = compat.cell_vector_space(msh, 2)
            v0 = ufl.TestFunction(V0)
            self.stored_energy_form = jit.add(compat.form,
                                              (psi_m * v0[0] + psi_y * v0[1]) * self.dx)
            n_owned = msh.topology.index_map(msh.topology.dim).size_local
            self._owned_cell_dofs = compat.cell_dofs(V0)[:n_owned, 0]

    def _history_forms(self, quadrature_degree, r, damage_cap, release, jit):
        """The history's Quadrature functions and Expressions, and the damage in the forms:
        (damage, capped damage, the secant energy's damage, its broken condition).
        ``release``: also the release form and its derivative (implicit scheme)."""
        msh, model, measure, scheme = self.mesh, self.model, self.measure, self.scheme
        nh = model.n_history
        self._split = self._release = None
        self._damage_fields = []
        if nh:
            Q = compat.quadrature_space(msh, quadrature_degree, nh)
            self.kappa_old = fem.Function(Q, name="kappa_old")
            self.kappa_prev = fem.Function(Q, name="kappa_prev")
            self.kappa_trial = fem.Function(Q, name="kappa_trial")
            self._kappa_eval = fem.Function(Q)
            self._q_index = (compat.cell_dofs(Q)[:, :, None] * nh + np.arange(nh)).reshape(
                compat.cell_dofs(Q).shape[0], -1)
            self.kappa_new = np.zeros_like(self.kappa_old.x.array)
            cap = damage_cap
            if scheme == "implicit":
                # kappa = max(lower, min(drive(H(u)), upper)): lower = kappa_n, upper = inf
                # is the implicit history max(kappa_n, drive); bounds set per point hold
                # a point at kappa_n or let it follow its drive (HistoryBounds, solver.py)
                self.kappa_lower = fem.Function(Q, name="kappa_lower")
                self.kappa_upper = fem.Function(Q, name="kappa_upper")
                self.free_history()
                drive = model.driving_strains(self.H)
                kappa = ufl.as_vector([ufl.max_value(self.kappa_lower[i],
                                                     ufl.min_value(d, self.kappa_upper[i]))
                                       for i, d in enumerate(drive)])
                self._drive_expr = jit.add(compat.expression, ufl.as_vector(drive),
                                           self.q_points)
            # the histories fixed during a solve reach the forms as their damage
            field = functools.partial(_DamageField, msh, model,
                                      quadrature_degree=quadrature_degree)
            trial = field(self.kappa_trial, "omega_trial")
            self._damage_fields = [trial]
            if scheme == "implicit":
                at_start = field(self.kappa_old, "omega_n")
                self._damage_fields.append(at_start)
                damage = model.damage(kappa, r, measure)
                damage_n = _capped(at_start.damage, cap)
            else:
                damage = trial.damage
                damage_n = None
            damage_t = _capped(damage, cap)
            # a point where every mechanism is at the cap is broken (below). IMPL-EX: by
            # the history in the forms; implicit: by the step's start, so the condition
            # does not depend on the state it switches
            self.broken = _broken(damage_n if scheme == "implicit" else damage_t, cap)
            if scheme != "implicit":
                kappa_impl = model.history_update(self.H, self.kappa_old)
                if self.broken is not None:  # a broken point keeps its history
                    kappa_impl = ufl.conditional(self.broken, self.kappa_trial, kappa_impl)
                self._kappa_expr = jit.add(compat.expression, kappa_impl, self.q_points)
            omega_m, omega_mu = model.damage(self._kappa_eval, r, measure)
            self._damage_expr = jit.add(
                compat.expression, ufl.as_vector([omega_m if omega_m is not None else 0.0]
                              + [o if o is not None else 0.0 for o in omega_mu]), self.q_points)
            self._damage_n = damage_n
            if scheme == "implicit":
                self._split = compat.split_measure(msh, self.dx.metadata())
            if release and scheme == "implicit":
                # the secant energy the step's damage growth releases at the current state
                # (dissipation control's constraint); its form and derivative are built
                # with the residual's split of the cells
                rel = model.release(self.H, damage_n, damage_t)
                if self.release_region is not None:
                    rel = self.release_region * rel
                self._release = rel
        else:
            damage = damage_t = (None, [None] * len(model.triads))
            self.broken = None
        # the secant energy's damage is kappa_trial's: the step's bookkeeping evaluates it
        # at the histories of both ends (implicit: the forms' history depends on u)
        damage_psi, broken_psi = damage_t, self.broken
        if nh and scheme == "implicit":
            damage_psi = _capped(trial.damage, damage_cap)
            broken_psi = _broken(damage_psi, damage_cap)
        return damage, damage_t, damage_psi, broken_psi

    def _sync_damage(self) -> None:
        """The damage fields follow their histories (before any form or Expression that
        reads them is used)."""
        for f in self._damage_fields:
            f.sync(self.damage_values)

    # -- the state: unknowns and history arrays ---------------------------------------
    #: the arrays that make a converged state (checkpoints, temporary evaluations)
    STATE_ARRAYS = ("w", "kappa_old", "kappa_prev", "kappa_trial")

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the unknowns and, with a history, of kappa_n, kappa_n-1 and the
        history in the forms."""
        names = self.STATE_ARRAYS if self.has_history else self.STATE_ARRAYS[:1]
        return {name: getattr(self, name).x.array.copy() for name in names}

    def set_state_arrays(self, arrays: dict) -> None:
        """Set the arrays given (names of :attr:`STATE_ARRAYS`; None values skipped)."""
        for name, values in arrays.items():
            if name not in self.STATE_ARRAYS:
                raise KeyError(f"{name!r} is not a state array {self.STATE_ARRAYS}")
            if values is not None:
                getattr(self, name).x.array[:] = values

    def displacement_space(self):
        """The space of u: W's first part in 2D (beside e33), W itself in 3D."""
        return self.W.sub(0) if self.plane else self.W

    def displacement(self):
        """u of the state, as UFL."""
        return ufl.split(self.w)[0] if self.plane else self.w

    def unknowns_array(self) -> np.ndarray:
        """A copy of the unknowns' local values (ghosts included)."""
        return self.w.x.array.copy()

    def set_unknowns(self, values: np.ndarray) -> None:
        """Set the unknowns' local values (ghosts included), as :meth:`unknowns_array`."""
        self.w.x.array[:] = values

    def set_grip(self, dofs: np.ndarray) -> None:
        """The grip's unit field g: 1 at these (local) dofs, 0 elsewhere."""
        self.g.x.array[:] = 0.0
        self.g.x.array[dofs] = 1.0

    def fix_history(self, history: np.ndarray) -> None:
        """The forms' history is exactly this array, whatever the drive (scheme
        "implicit": both bounds at it)."""
        self.kappa_lower.x.array[:] = history
        self.kappa_upper.x.array[:] = history

    @contextlib.contextmanager
    def temporarily(self, **arrays):
        """Within the block the state arrays given hold these values (None: unchanged);
        after it, the values they had before."""
        arrays = {k: v for k, v in arrays.items() if v is not None}
        before = {k: getattr(self, k).x.array.copy() for k in arrays}
        self.set_state_arrays(arrays)
        try:
            yield self
        finally:
            self.set_state_arrays(before)

    # -- history ---------------------------------------------------------------------
    @property
    def has_history(self) -> bool:
        """Whether the model has damage history (no history: an elastic scene)."""
        return self.model.n_history > 0

    def _cells(self):
        return np.arange(compat.num_local_cells(self.mesh), dtype=np.int32)

    def _eval(self, expr) -> np.ndarray:
        return compat.eval_expression(expr, self.mesh, self._cells())

    def extrapolate(self, ratio: float) -> None:
        """IMPL-EX predictor: kappa_trial = kappa_n + ratio (kappa_n - kappa_n-1)."""
        if self.has_history:
            old, prev = self.kappa_old.x.array, self.kappa_prev.x.array
            self.kappa_trial.x.array[:] = old + ratio * np.maximum(old - prev, 0.0)

    def update(self) -> None:
        """Evaluate the implicit history of the current state into ``kappa_new``
        ("implicit": the history in the forms, kept from falling below kappa_n)."""
        if not self.has_history:
            return
        if self.scheme == "implicit":
            drive = self.drive_values()
            forms = self.history_in_forms(drive)
            if self._split is not None:
                # a frozen point whose drive rose without growing its damage (below the
                # onset) takes the drive, as an active one would
                forms[self._frozen] = drive[self._frozen]
            self.kappa_new[:] = np.maximum(self.kappa_old.x.array, forms)
            return
        self._sync_damage()  # the broken points keep their history
        vals = self._eval(self._kappa_expr)
        self.kappa_new[self._q_index.ravel()] = vals.ravel()

    # -- the implicit history's bounds (scheme "implicit") ----------------------------
    #: bound that leaves a point's history free (above any strain a point reaches)
    UNBOUNDED = 1.0e6

    def drive_values(self) -> np.ndarray:
        """The driving strains of the current state, in the history's layout."""
        out = np.empty_like(self.kappa_old.x.array)
        out[self._q_index.ravel()] = self._eval(self._drive_expr).ravel()
        return out

    def history_in_forms(self, drive: np.ndarray) -> np.ndarray:
        """The history the forms see for these driving strains: max(lower, min(drive, upper))."""
        return np.maximum(self.kappa_lower.x.array,
                          np.minimum(drive, self.kappa_upper.x.array))

    def free_history(self) -> None:
        """Every point's history max(kappa_n, drive): backward Euler (a frozen cell's is
        held at kappa_n, :meth:`set_active_cells`)."""
        self.kappa_lower.x.array[:] = self.kappa_old.x.array
        self.kappa_upper.x.array[:] = self.UNBOUNDED
        if self._split is not None:
            self.hold_history(self._frozen)

    def hold_history(self, mask: np.ndarray) -> None:
        """Hold these components at kappa_n (unloading, whatever the drive)."""
        self.kappa_lower.x.array[mask] = self.kappa_old.x.array[mask]
        self.kappa_upper.x.array[mask] = self.kappa_old.x.array[mask]

    def follow_history(self, mask: np.ndarray) -> None:
        """Let these components follow their drive, below kappa_n too (loading)."""
        self.kappa_lower.x.array[mask] = -self.UNBOUNDED
        self.kappa_upper.x.array[mask] = self.UNBOUNDED

    def follow_loading_surface(self, rtol: float = 1e-9) -> None:
        """Let the components whose drive is within ``rtol`` of kappa_n (or above) follow
        it; held components stay held. At a converged state a loading point's drive
        equals kappa_n to round-off, so which branch of max(kappa_n, drive) its tangent
        takes would be round-off's choice, and the partition's. This takes the loading
        branch there: the tangent of continued loading."""
        held, _ = self.history_mode()
        kn = self.kappa_old.x.array
        self.follow_history(~held & (self.drive_values() >= kn - rtol * np.abs(kn)))

    def history_components(self, points: np.ndarray) -> np.ndarray:
        """The history components (a mask in the history's layout) of these local
        quadrature points (a mask per point, cell by cell, as :meth:`point_rows` orders
        them)."""
        index = self._q_index.reshape(points.size, -1)
        mask = np.zeros(self.kappa_old.x.array.size, dtype=bool)
        mask[index[np.asarray(points, dtype=bool)].ravel()] = True
        return mask

    def point_rows(self, values: np.ndarray) -> np.ndarray:
        """Values per cell (an Expression's layout: cells x (points x values)) as one row
        per quadrature point."""
        return values.reshape(self._q_index.size // self.model.n_history, -1)

    def history_mode(self) -> tuple[np.ndarray, np.ndarray]:
        """(held, following) masks of the components whose bounds are set."""
        lo, up = self.kappa_lower.x.array, self.kappa_upper.x.array
        return (lo == up), (lo <= -self.UNBOUNDED)

    def damage_values(self, kappa: np.ndarray) -> np.ndarray:
        """Damage (omega_m, omega_mu...) at every local quadrature point for a history array
        (read-only: the last two are kept)."""
        # a staggered pass asks for the same two histories several times (the trial's, then
        # the implicit one, which the next pass makes the trial's)
        for k, omega in self._damage_memo:
            if np.array_equal(k, kappa):
                return omega
        self._kappa_eval.x.array[:] = kappa
        omega = self._eval(self._damage_expr)
        omega.flags.writeable = False
        self._damage_memo = [(np.array(kappa), omega)] + self._damage_memo[:1]
        return omega

    def implex_error(self) -> float:
        """Largest ``|omega(kappa_implicit) - omega(kappa_trial)|`` over all points.

        For "implex" the error of the extrapolation; for "staggered" the change that the
        next fixed-point pass would make.
        """
        if not self.has_history or self.scheme == "implicit":
            return 0.0
        return self.damage_change(self.kappa_trial.x.array)

    def damage_change(self, kappa: np.ndarray, damage: np.ndarray | None = None) -> float:
        """Largest ``|omega(kappa_new) - omega(kappa)|`` over all points and mechanisms
        (``damage``: omega(kappa) already evaluated)."""
        omega = self.damage_values(kappa) if damage is None else damage
        d = np.abs(self.damage_values(self.kappa_new) - omega)
        return self.mesh.comm.allreduce(float(d.max()) if d.size else 0.0, op=MPI.MAX)

    def correct(self, relaxation: float = 1.0) -> None:
        """Staggered pass: the history in the forms becomes the implicit one of the state
        (``relaxation`` < 1: that far from the history in the forms towards it).

        Plain fixed-point passes (alternate minimisation). Accelerated passes (Aitken,
        Anderson) were tried: past the peak the implicit problem has several solutions
        and they land on others, at no saving in passes on the gap test.
        """
        if not self.has_history:
            return
        if relaxation == 1.0:
            self.kappa_trial.x.array[:] = self.kappa_new
        else:
            self.kappa_trial.x.array[:] = ((1.0 - relaxation) * self.kappa_trial.x.array
                                           + relaxation * self.kappa_new)

    def advance(self, equilibrium: bool = False) -> None:
        """Commit the converged step: kappa_n-1 <- kappa_n <- kappa_new.

        ``equilibrium``: commit the history in the forms instead (kappa_trial), the one the
        state is in equilibrium with, for a step whose staggered passes did not settle.
        """
        if self.has_history and equilibrium:
            self.kappa_new[:] = np.maximum(self.kappa_trial.x.array, self.kappa_old.x.array)
        if self.has_history:
            self.kappa_prev.x.array[:] = self.kappa_old.x.array
            self.kappa_old.x.array[:] = self.kappa_new
            self.kappa_trial.x.array[:] = self.kappa_new
            if self.scheme == "implicit":
                self.free_history()

    def secant_energy_cells(self) -> np.ndarray | None:
        """int 1/2 T : H dx over each owned cell at the current state and damage (per unit
        thickness in 2D), the stored energy where a potential exists; None for an
        elastic model without one. Shape (owned cells, 2): the matrix's share
        phi_m sigma^mat : H / 2 (a broken point's residual too) and the yarns'."""
        if self.stored_energy_form is None:
            return None
        self._sync_damage()
        vec = self._psi_cells
        with vec.localForm() as local:
            local.set(0.0)
        fem_petsc.assemble_vector(vec, self.stored_energy_form)
        d = self._owned_cell_dofs
        return np.stack([vec.array_r[2 * d], vec.array_r[2 * d + 1]], axis=1)

    def stored_energy(self, cells: np.ndarray | None = None) -> float:
        """psi = int 1/2 T : H dx at the current state and damage (NaN without a potential);
        ``cells``: sum these values of :meth:`secant_energy_cells` instead."""
        if not self.model.has_potential:
            return math.nan
        if cells is None:
            cells = self.secant_energy_cells()
        return self.mesh.comm.allreduce(float(cells.sum()), op=MPI.SUM)

    def unknowns(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, owned local indices in w, their coordinates) of each unknown field: u_x,
        u_y (, u_z) and, in 2D, the out-of-plane strain e33 (a DG dof sits in its cell)."""
        n_owned = self.W.dofmap.index_map.size_local * self.W.dofmap.index_map_bs
        names = ("u_x", "u_y", "u_z")[:self.mesh.geometry.dim]
        subs = [(names[i], self.W.sub(0).sub(i)) for i in range(len(names))] if self.plane \
            else [(names[i], self.W.sub(i)) for i in range(len(names))]
        if self.plane:
            subs.append(("e33", self.W.sub(1)))
        out = []
        for name, sub in subs:
            V, dofs = sub.collapse()
            dofs = np.asarray(dofs)
            x = V.tabulate_dof_coordinates()
            owned = dofs < n_owned
            out.append((name, dofs[owned], x[owned]))
        return out

    def min_jacobian(self) -> float:
        """Smallest in-plane (2D) or full (3D) det F over the quadrature points that are not
        broken."""
        v = self._eval(self._jacobian_expr)
        if self.broken is not None:  # broken points carry the linear residual law instead
            kappa = self.kappa_old if self.scheme == "implicit" else self.kappa_trial
            omega = self.damage_values(kappa.x.array).reshape(*v.shape, -1)
            v = np.where(omega.min(axis=2) >= self._damage_cap, 1.0, v)
        return self.mesh.comm.allreduce(float(v.min()) if v.size else math.inf, op=MPI.MIN)

    # -- output ----------------------------------------------------------------------
    def first_piola(self):
        """First Piola-Kirchhoff stress P = T : dH/dF (small strain: T)."""
        if self.measure == "small":
            return self.T
        dHdF = ufl.diff(self.H, self.F)
        i, j, k, l = ufl.indices(4)
        return ufl.as_tensor(self.T[i, j] * dHdF[i, j, k, l], (k, l))

    def cauchy_stress(self):
        """Cauchy stress sigma = P F^T / det F (broken points: their residual stress)."""
        if self.measure == "small":
            return self.T
        sigma = self.first_piola() * self.F.T / ufl.det(self.F)
        if self.broken is None:
            return sigma
        return ufl.as_tensor([[ufl.conditional(self.broken, self._T_res[i, j], sigma[i, j])
                               for j in range(3)] for i in range(3)])

    def _build_output_expr(self, jit):
        # the stresses only: the damage outputs come from the damage Expression. Fields
        # are written every few steps, so its kernel's speed does not count: -O0 compiles
        # it in a third of -O1's time
        s = self.cauchy_stress()
        return jit.add(compat.expression, ufl.as_vector([s[0, 0], s[1, 1]]), self.q_points,
                       jit_options={"cffi_extra_compile_args": ["-O0", "-g0"]})

    OUTPUT_NAMES = ("omega_matrix", "omega_yarn_max", "omega_yarn_mean", "sigma_xx_Pa",
                    "sigma_yy_Pa")

    def cell_averages(self) -> np.ndarray:
        """Cell averages (L2 projection on DG0) of OUTPUT_NAMES: (local cells, 5); the
        damage at kappa_n (the matrix's, the triads' largest and their weighted mean)."""
        self._sync_damage()  # the broken points' condition
        nq = len(self._q_weights)
        v = np.zeros((compat.num_local_cells(self.mesh), nq, 5))
        v[..., 3:] = self._eval(self._output_expr).reshape(-1, nq, 2)
        if self.has_history:
            w = self.model.triads.weights
            omega = self.damage_values(self.kappa_old.x.array).reshape(-1, nq, 1 + len(w))
            v[..., 0] = omega[..., 0]
            v[..., 1] = omega[..., 1:].max(axis=2)
            v[..., 2] = omega[..., 1:] @ w
        return np.einsum("cpk,p->ck", v, self._q_weights / self._q_weights.sum())

