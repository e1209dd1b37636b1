"""The microplane-triad composite: triad projections (4)-(9), geometric switch (10)-(11),
triad assembly (12), damaged stresses (14), (18) and the iso-strain mix (2), as UFL.

:class:`TriadComposite` turns a strain measure H (3 x 3 UFL) and damage into the
stress T work-conjugate to H. A triad's frame is numeric, so projection (4)-(9), local
law and rotation back fold into one numeric stiffness per stage in global axes: the
forms carry 6 x 6 scalar sums per triad and no frame algebra, which shortens the JIT
and the Jacobian's assembly. History (the maxima of the driving strains) is a UFL
vector laid out by :attr:`TriadComposite.history_names`; only the mechanisms the
:class:`Effects` ask for appear in it and in the forms.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import ufl

from . import damage as laws
from .elasticity import LocalStiffness, isotropic_stress, transversely_isotropic
from .kinematics import THICKNESS
from .knit import Triads, plain_jersey
from .parameters import Parameters, load_parameters

__all__ = ["TRIAD_THICKNESS_STRAIN", "Effects", "TriadComposite", "geometric_switch",
           "triad_projections"]


@dataclasses.dataclass(frozen=True)
class Effects:
    """Which mechanisms enter the forms (all on: the paper's model)."""

    matrix_damage: bool = True
    yarn_axial_damage: bool = True
    yarn_transverse_damage: bool = True
    geometric_stage: bool = True

    @property
    def any_damage(self) -> bool:
        """Whether any damage law is on (else the model has no history)."""
        return self.matrix_damage or self.yarn_axial_damage or self.yarn_transverse_damage


def _contract(H, A):
    """sum_ij A_ij H_ij for a numeric 3 x 3 A, as a scalar sum (zero terms left out).

    Scalar sums with float coefficients keep FFCx's expression graph small: with UFL
    tensors (outer, dot) the JIT of 16 triads spends most of its time numbering values.
    """
    # H is symmetric: each off-diagonal pair once, with the sum of A's two entries
    terms = [float(c) * H[i, j] for i, j in _SYM
             if abs(c := A[i, j] + (A[j, i] if i != j else 0.0)) > 1e-14]
    return sum(terms[1:], terms[0]) if terms else ufl.as_ufl(0.0)


def triad_projections(H, n, m, l):
    """Eqs. (4)-(9): strain components of H in the triad frame (n, m, l).

    Args:
        H: 3 x 3 UFL strain; n, m, l: the frame as numeric 3-vectors.

    Returns:
        (eps_N, eps_M, eps_L, eps_MN, eps_ML, eps_LN), tensorial shears.
    """
    n, m, l = (np.asarray(v, dtype=float) for v in (n, m, l))

    def sym(a, b):
        return 0.5 * (np.outer(a, b) + np.outer(b, a))
    return (_contract(H, np.outer(n, n)), _contract(H, np.outer(m, m)),
            _contract(H, np.outer(l, l)), _contract(H, sym(n, m)), _contract(H, sym(m, l)),
            _contract(H, sym(n, l)))


def geometric_switch(eps_N, eps_sw: float):
    """Eq. (10)'s switching variable alpha: 0 below eps_sw, 1 - eps_sw/eps_N above."""
    return ufl.conditional(
        ufl.lt(eps_N, eps_sw), 0.0, 1 - eps_sw / ufl.max_value(eps_N, eps_sw)
    )


def _global_stiffness(C: LocalStiffness, n, m, l) -> np.ndarray:
    """A local stiffness C' rotated to global axes: A_ijkl with sigma = A : H.

    sigma'_ab = C'_abcd eps'_cd in the frame (n, m, l) with eps' = R H R^T (eqs. 4-9) and
    sigma = R^T sigma' R: the frame is numeric, so projection, local law and rotation
    back fold into one numeric tensor and the forms carry no frame algebra.
    """
    Cl = np.zeros((3, 3, 3, 3))
    for a in range(3):
        for b in range(3):
            Cl[a, a, b, b] = C.normal[a, b]
    for (a, b), G in (((0, 1), C.G_12), ((1, 2), C.G_23), ((0, 2), C.G_12)):
        for i, j in ((a, b), (b, a)):
            Cl[i, j, a, b] = Cl[i, j, b, a] = G  # sigma'_ab = 2 G eps'_ab
    R = np.array([n, m, l], dtype=float)
    return np.einsum("ai,bj,ck,dl,abcd->ijkl", R, R, R, R, Cl)


#: the independent components of a symmetric 3 x 3 tensor
_SYM = [(i, j) for i in range(3) for j in range(i, 3)]


def _apply(A: np.ndarray, H):
    """A : H for a numeric A (3 x 3 x 3 x 3, minor symmetries) and a symmetric UFL H, as
    scalar sums over the independent components (negligible terms left out)."""
    tol = 1e-14 * max(float(np.abs(A).max()), 1e-300)
    rows = [[None] * 3 for _ in range(3)]
    for i, j in _SYM:
        terms = []
        for k, l in _SYM:
            c = float(A[i, j, k, l] + (A[i, j, l, k] if k != l else 0.0))
            if abs(c) > tol:
                terms.append(c * H[k, l])
        rows[i][j] = rows[j][i] = sum(terms[1:], terms[0]) if terms else ufl.as_ufl(0.0)
    return ufl.as_matrix(rows)


def _double_dot(S, H):
    """S : H of two symmetric tensors over their independent components."""
    terms = [(1.0 if i == j else 2.0) * S[i, j] * H[i, j] for i, j in _SYM]
    return sum(terms[1:], terms[0])


#: the H_33 a 2D model's triads see (TriadComposite's ``triad_thickness_strain``)
TRIAD_THICKNESS_STRAIN = ("matrix", "zero")


def _in_plane_block(A):
    """A 3 x 3 tensor's in-plane (12) block, the rest zero."""
    return ufl.as_matrix([[A[0, 0], A[0, 1], 0], [A[1, 0], A[1, 1], 0], [0, 0, 0]])


class TriadComposite:
    """Iso-strain mix of damaged PDMS and K weighted triads of a knit stitch.

    Args:
        params: Table I (a :class:`Parameters`, mapping or TOML path; None: the paper's).
        triads: the knit's triads (None: :func:`plain_jersey`).
        effects: which mechanisms enter the forms.
        plane: 2D (H block diagonal) or 3D.
        thickness: in 2D, the thickness strain's hypothesis (kinematics.THICKNESS):
            "plane_stress" (T_33 = 0, the default), "plane_strain" (H_33 = 0) or
            "incompressible" (F_33 = 1 / det F_2D). The problem and the material point's
            crack-row path both follow it.
        band_energy: what the crack band keeps per crack area: "total" (each law's whole
            dissipation, the energy stored to its onset included: h g_f constant)
            or "post_onset" (only the part after the onset; not mesh-objective: docs/model.md).
        band_axis: the axis along which the band stretches each law's branch: "strain"
            (the law's own; in Hencky strain a fine band must open by h (e^(eps/rho) - 1)
            before its laws end) or "opening" (the nominal stress against the opening
            h (lambda - 1), so a fine band opens as far as the calibrated one; the scene's
            default). The same in small strain (docs/model.md, crack band).
        triad_thickness_strain: in 2D, the H_33 the triads see: "matrix" (the iso-strain
            mix: the same H as the matrix, the default) or "zero" (the yarns lie in the
            sheet's plane and its thickness change does not strain them; their stress
            then does no work on H_33, so T_33 is the matrix's alone).
        band_starts: history name -> the strain from which the band maps that law (None or
            a name left out: the law's onset). :func:`~fenics_triad.material_point.
            crack_row_peak_history` gives the calibrated crack-row point's history at its
            peak, so that the band's law is calibrated up to the composite's peak.
    """

    def __init__(self, params=None, triads: Triads | None = None,
                 effects: Effects = Effects(), plane: bool = True, band_energy="total",
                 band_axis="strain", band_starts: dict | None = None,
                 thickness: str = "plane_stress", triad_thickness_strain: str = "matrix"):
        if thickness not in THICKNESS:
            raise ValueError(f"thickness: expected one of {THICKNESS}, got {thickness!r}")
        if band_energy not in ("total", "post_onset"):
            raise ValueError(f"band_energy: expected 'total' or 'post_onset', got {band_energy!r}")
        if band_axis not in ("opening", "strain"):
            raise ValueError(f"band_axis: expected 'opening' or 'strain', got {band_axis!r}")
        self.band_total = band_energy == "total"
        self.band_axis = band_axis
        self.band_starts = dict(band_starts or {})
        self.params: Parameters = load_parameters(params)
        self.triads = plain_jersey() if triads is None else triads
        self.effects = effects
        self.plane = plane
        self.thickness = thickness
        if triad_thickness_strain not in TRIAD_THICKNESS_STRAIN:
            raise ValueError(f"triad_thickness_strain: expected one of "
                             f"{TRIAD_THICKNESS_STRAIN}, got {triad_thickness_strain!r}")
        self.triad_thickness_strain = triad_thickness_strain
        self._C_yar = transversely_isotropic(self.params.yarn)
        self._C_geo = transversely_isotropic(self.params.yarn_geometric)
        t = self.triads
        self._frames = [(t.n[k], t.m[k], t.l[k]) for k in range(len(t))]
        # each triad's stiffness in global axes: eq. (11)'s, and eq. (10)'s stages as the
        # geometric one plus alpha times the step to the material one
        self._A_yar = [_global_stiffness(self._C_yar, *f) for f in self._frames]
        self._A_geo = [_global_stiffness(self._C_geo, *f) for f in self._frames]

    def start_band_at(self, history: dict) -> None:
        """Map each law's band branch from the strain ``history`` names (a law left out:
        from its onset), as ``band_starts`` does; before any form is built from the model.
        The crack-row point's own laws do not depend on it, so
        ``model.start_band_at(material_point.crack_row_peak_history(model))`` calibrates
        the band to the model's own peak."""
        unknown = set(history) - set(self.history_names)
        if unknown:
            raise ValueError(f"band starts: no history {sorted(unknown)} in this model")
        self.band_starts = dict(history)

    @property
    def has_potential(self) -> bool:
        """True when T = dpsi/dH with psi = 1/2 T : H at fixed damage.

        The geometric stage (10) scales the whole local stress by eps_sw / eps_N, which is
        not a gradient, so with it on no stored energy is defined.
        """
        return not (self.effects.geometric_stage and bool(self.triads.geometric.any()))

    # -- history layout --------------------------------------------------------------
    @property
    def history_names(self) -> list[str]:
        """Names of the history maxima, in the order of the history vector."""
        K, e = len(self.triads), self.effects
        names = ["eps_m"] if e.matrix_damage else []
        names += [f"eps_N{k + 1}" for k in range(K)] if e.yarn_axial_damage else []
        names += [f"eps_T{k + 1}" for k in range(K)] if e.yarn_transverse_damage else []
        return names

    @property
    def n_history(self) -> int:
        """Number of history components per quadrature point."""
        return len(self.history_names)

    def driving_strains(self, H) -> list:
        """The strains that drive damage: eps_m^+ (13), eps_N (4), eps_T (17) per triad."""
        e = self.effects
        out = [laws.max_principal_strain(H, self.plane)] if e.matrix_damage else []
        Ht = self.triad_strain(H)
        proj = [triad_projections(Ht, *f) for f in self._frames]
        if e.yarn_axial_damage:
            out += [p[0] for p in proj]
        if e.yarn_transverse_damage:
            out += [laws.transverse_strain(p[1], p[2]) for p in proj]
        return out

    def history_update(self, H, kappa_old):
        """Irreversibility: kappa = max_value(kappa_old, driving strain(H)), componentwise."""
        drive = self.driving_strains(H)
        return ufl.as_vector([ufl.max_value(kappa_old[i], d) for i, d in enumerate(drive)])

    # -- damage ----------------------------------------------------------------------
    def damage(self, kappa, r=1.0, measure="small"):
        """Damage from the history vector kappa: (omega_m, [omega_mu]) by (15), (16)-(20).

        Mechanisms switched off give None. ``r`` is the crack-band ratio h / h_ref;
        ``measure`` the strain measure of kappa, which a band posed on the opening needs.
        """
        p, e, K = self.params, self.effects, len(self.triads)
        band = (r, self.band_total, measure if self.band_axis == "opening" else "small")
        start = self.band_starts.get
        i = 0
        omega_m = None
        if e.matrix_damage:
            omega_m = laws.matrix_damage(kappa[0], p.matrix, *band, start=start("eps_m"))
            i = 1
        omega_N = [None] * K
        if e.yarn_axial_damage:
            omega_N = [laws.yarn_axial_damage(kappa[i + k], p.yarn_axial_damage, *band,
                                             stage=self.geometric_stage(k),
                                             start=start(f"eps_N{k + 1}"))
                       for k in range(K)]
            i += K
        omega_T = [None] * K
        if e.yarn_transverse_damage:
            omega_T = [laws.yarn_transverse_damage(kappa[i + k], p.yarn_transverse_damage,
                                                  *band, stage=self.geometric_stage(k),
                                                  c=self.crack_path_ratio(k),
                                                  start=start(f"eps_T{k + 1}"))
                       for k in range(K)]
        return omega_m, [laws.yarn_damage(a, b) for a, b in zip(omega_N, omega_T)]

    def crack_path_ratio(self, k: int) -> float:
        """eps_N / eps_T of triad k on the crack band's path: the band opens in y, the
        ligament holds x, and z contracts as the matrix would, nu / (1 - nu) of the
        opening strain."""
        nu = self.params.matrix.nu
        zz = 0.0 if self._in_plane_triads else -nu / (1 - nu)
        H = np.diag([0.0, 1.0, zz])
        n, m, l = self._frames[k]
        e_N, e_M, e_L = (float(v @ H @ v) for v in (n, m, l))
        return max(e_N, 0.0) / max(math.hypot(e_M, e_L), 1e-12)

    def geometric_stage(self, k: int) -> laws.GeometricStage | None:
        """Triad k's axial stress under eq. (10), which its axial damage and crack band act
        on (None: eq. 11, or the stage off)."""
        if not (self.effects.geometric_stage and self.triads.geometric[k]):
            return None
        return laws.GeometricStage(self.params.yarn_geometric.eps_sw,
                                  float(self._C_geo.normal[0, 0] / self._C_yar.normal[0, 0]))

    # -- stress ----------------------------------------------------------------------
    def triad_stress(self, H, k: int, omega=None):
        """Stress of triad k in global axes: eqs. (4)-(11), damaged by (18)."""
        sigma = self._triad_stress(H, k)
        return sigma if omega is None else (1 - omega) * sigma

    def _triad_stress(self, H, k: int):
        """Triad k's undamaged stress in global axes from H: eqs. (4)-(11)."""
        if self.effects.geometric_stage and self.triads.geometric[k]:
            n = self._frames[k][0]
            alpha = geometric_switch(_contract(H, np.outer(n, n)),
                                     self.params.yarn_geometric.eps_sw)
            # eq. (10): (1 - alpha) C_geo + alpha C_yar = C_geo + alpha (C_yar - C_geo)
            return _apply(self._A_geo[k], H) + alpha * _apply(self._A_yar[k] - self._A_geo[k], H)
        return _apply(self._A_yar[k], H)  # eq. (11)

    @property
    def _in_plane_triads(self) -> bool:
        return self.plane and self.triad_thickness_strain == "zero"

    def triad_strain(self, H):
        """The strain the triads see: H, or (2D, ``triad_thickness_strain`` "zero") its
        in-plane block."""
        return _in_plane_block(H) if self._in_plane_triads else H

    def yarn_stress(self, H, omega_mu=None):
        """Eq. (12): sigma^yar = sum_mu w_mu sigma^mu (of :meth:`triad_strain`; with the
        in-plane triads, the in-plane block, the part that does work on H)."""
        omega_mu = omega_mu or [None] * len(self.triads)
        w = self.triads.weights
        Ht = self.triad_strain(H)
        s = sum(float(w[k]) * self.triad_stress(Ht, k, omega_mu[k]) for k in range(len(w)))
        return _in_plane_block(s) if self._in_plane_triads else s

    def matrix_stress(self, H, omega_m=None):
        """Eqs. (3), (14): sigma^mat = (1 - omega_m) C^mat : H."""
        s = isotropic_stress(self.params.matrix, H)
        return s if omega_m is None else (1 - omega_m) * s

    def stress(self, H, damage=(None, None)):
        """Eq. (2): T = phi_m sigma^mat + phi_y sigma^yar (damage as from :meth:`damage`)."""
        omega_m, omega_mu = damage
        phi = self.params.volume_fraction
        return phi.matrix * self.matrix_stress(H, omega_m) + phi.yarn * self.yarn_stress(
            H, omega_mu
        )

    def secant_energies(self, H):
        """The undamaged secant energy 1/2 sigma : H of each damage mechanism, in its share
        of eq. (2) and (12): (phi_m psi_m, [phi_y w_mu psi_mu]).

        Eqs. (14) and (18) scale each mechanism's stress by (1 - omega), so at a fixed
        strain the secant energy 1/2 T : H is sum (1 - omega_k) of these and damage growing
        from omega_n to omega releases sum (omega_k - omega_n,k) of them.
        """
        phi = self.params.volume_fraction
        psi_m = 0.5 * phi.matrix * ufl.inner(isotropic_stress(self.params.matrix, H), H)
        w = self.triads.weights
        psi = []
        Ht = self.triad_strain(H)
        for k in range(len(self._frames)):
            psi.append(0.5 * phi.yarn * float(w[k]) * _double_dot(self._triad_stress(Ht, k), Ht))
        return psi_m, psi

    def release(self, H, damage_n, damage):
        """Secant energy that damage growing from ``damage_n`` to ``damage`` releases at the
        strain H: sum (omega_k - omega_n,k) psi_k (:meth:`secant_energies`). With a
        potential this is the dissipation of the growth at fixed strain; with the geometric
        stage it is still >= 0 and grows only with damage, so it can steer a path."""
        psi_m, psi = self.secant_energies(H)
        (omega_m_n, omega_mu_n), (omega_m, omega_mu) = damage_n, damage
        terms = [(omega_m - omega_m_n) * psi_m] if omega_m is not None else []
        terms += [(o - o_n) * p for o, o_n, p in zip(omega_mu, omega_mu_n, psi) if o is not None]
        return sum(terms[1:], terms[0]) if terms else ufl.as_ufl(0.0)
