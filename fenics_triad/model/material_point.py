"""Drive one material point along a strain path, as MFront's MTest does.

The stress, damage and history come from fem.Expressions of exactly the UFL the
finite-element forms assemble (:class:`~fenics_triad.constitutive.TriadComposite`),
evaluated on a one-cell mesh whose inputs are Constants.
"""

from __future__ import annotations

import dataclasses

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from .. import compat
from .constitutive import Effects, TriadComposite
from .knit import Triads

__all__ = ["CrackRowResponse", "PointModel", "PointResult", "crack_row_cohesive_law",
           "crack_row_fracture_work", "crack_row_path", "crack_row_peak_history",
           "crack_row_response", "crack_row_work", "evaluate"]


@dataclasses.dataclass
class PointResult:
    """States along a strain path: stress (N,3,3), damage, and the final history."""

    stress: np.ndarray
    omega_matrix: np.ndarray
    omega_yarn: np.ndarray
    history: np.ndarray
    kappa: np.ndarray


class PointModel:
    """Compiled Expressions of a model at one point (build once, evaluate often)."""

    def __init__(self, model: TriadComposite, band: bool = False, measure: str = "small"):
        """``band``: the damage of a crack band whose ratio h / h_ref is :attr:`band_ratio`
        (a Constant, 1 to begin with); ``measure``: the strain measure of H (for a band
        posed on the opening)."""
        self.model, self.measure = model, measure
        self.mesh = dmesh.create_unit_square(MPI.COMM_SELF, 1, 1)
        self.H = fem.Constant(self.mesh, np.zeros((3, 3), dtype=compat.ScalarType))
        self.band_ratio = fem.Constant(self.mesh, compat.ScalarType(1.0))
        nh = model.n_history
        self.kappa_old = fem.Constant(self.mesh, np.zeros(max(nh, 1), dtype=compat.ScalarType))
        H = self.H
        if nh:
            kappa = model.history_update(H, self.kappa_old)
            omega_m, omega_mu = model.damage(kappa, self.band_ratio if band else 1.0, measure)
        else:
            kappa, omega_m, omega_mu = None, None, [None] * len(model.triads)
        T = model.stress(H, (omega_m, omega_mu))
        K = len(model.triads)
        packed = [T[i, j] for i in range(3) for j in range(3)]
        packed += [omega_m if omega_m is not None else 0.0]
        packed += [o if o is not None else 0.0 for o in omega_mu]
        packed += [kappa[i] for i in range(nh)]
        self._sizes = (9, 1, K, nh)
        self.expr = compat.expression(ufl.as_vector(packed), np.array([[1 / 3, 1 / 3]]))

    def __call__(self, H: np.ndarray, kappa_old: np.ndarray) -> np.ndarray:
        self.H.value[:] = H
        if kappa_old.size:
            self.kappa_old.value[:] = kappa_old
        return compat.eval_expression(self.expr, self.mesh, [0])[0]


_CACHE: dict = {}


def _key(params, triads: Triads, effects: Effects, plane: bool):
    return (params, triads.n.tobytes(), triads.weights.tobytes(), triads.geometric.tobytes(),
            effects, plane)


def evaluate(strain, triads=None, params=None, history=None, effects: Effects = Effects(),
             plane: bool | None = None) -> PointResult:
    """Follow a strain path with irreversibility.

    Args:
        strain: (N, 3, 3) symmetric tensorial strains in the model's strain measure.
        triads: the knit's triads (None: the paper's plain jersey).
        params: Table I as an object, mapping or TOML path (None: the paper's).
        history: the ``history`` of a previous call, to continue its path.
        effects: mechanisms on.
        plane: use the plane-stress (block-diagonal) principal strain of the 2D forms;
            None: when every strain has H_13 = H_23 = 0.

    Returns:
        :class:`PointResult` with stress (N,3,3), omega_matrix (N,), omega_yarn (N,K),
        kappa (N, n_history) and the final history.
    """
    eps = np.asarray(strain, dtype=float).reshape(-1, 3, 3)
    if not np.allclose(eps, eps.transpose(0, 2, 1)):
        raise ValueError("material_point.evaluate: strain tensors must be symmetric")
    if plane is None:
        plane = bool(np.all(eps[:, [0, 1], [2, 2]] == 0.0))
    model = TriadComposite(params, triads, effects, plane)
    key = _key(model.params, model.triads, effects, plane)
    if key not in _CACHE:
        _CACHE[key] = PointModel(model)
    pm = _CACHE[key]
    nh = model.n_history
    kappa = np.zeros(nh) if history is None else np.asarray(history, dtype=float).copy()
    if kappa.shape != (nh,):
        raise ValueError(f"material_point.evaluate: history must have shape ({nh},)")
    N, K = len(eps), len(model.triads)
    out = np.empty((N, 9 + 1 + K + nh))
    for i in range(N):
        out[i] = pm(eps[i], kappa)
        kappa = out[i, 10 + K:].copy()
    return PointResult(
        stress=out[:, :9].reshape(N, 3, 3), omega_matrix=out[:, 9],
        omega_yarn=out[:, 10:10 + K], history=kappa, kappa=out[:, 10 + K:],
    )


def uniaxial_stress_path(strains, axis: int = 0,
                         **kwargs) -> tuple[PointResult, np.ndarray]:
    """Uniaxial stress along ``axis``: H_aa follows ``strains``, the other normal strains
    are solved (Newton, 2 x 2 finite-difference Jacobian) so that their stresses vanish.
    Returns the states and the strains H (N x 3 x 3) they were reached at.

    Shear strains stay zero, so a path along x or y is block diagonal (plane formulas).
    """
    lat = [i for i in range(3) if i != axis]
    history = kwargs.pop("history", None)
    x = np.zeros(2)
    rows = []

    def trial(e_axial, xl, hist):
        H = np.zeros((1, 3, 3))
        H[0, axis, axis] = e_axial
        H[0, lat, lat] = xl
        return H, evaluate(H, history=hist, **kwargs)

    for e in np.asarray(strains, dtype=float):
        for _ in range(30):
            H, r = trial(e, x, history)
            f = r.stress[0, lat, lat]
            scale = max(abs(r.stress[0, axis, axis]), 1.0)
            if np.max(np.abs(f)) < 1e-9 * scale:
                break
            J = np.empty((2, 2))
            for j in range(2):
                dx = np.zeros(2)
                dx[j] = 1e-7
                J[:, j] = (trial(e, x + dx, history)[1].stress[0, lat, lat] - f) / 1e-7
            x = x - np.linalg.lstsq(J, f, rcond=None)[0]
        rows.append((H[0], r))
        history = r.history
    return PointResult(
        stress=np.stack([r.stress[0] for _, r in rows]),
        omega_matrix=np.array([r.omega_matrix[0] for _, r in rows]),
        omega_yarn=np.stack([r.omega_yarn[0] for _, r in rows]),
        history=history, kappa=np.stack([r.kappa[0] for _, r in rows]),
    ), np.stack([H for H, _ in rows])


def _stretch_of_strain(e, measure):
    """The stretch whose uniaxial strain in ``measure`` is e."""
    return {"small": 1 + e, "green": np.sqrt(1 + 2 * e), "hencky": np.exp(e)}[measure]


def _strain_of_stretch(lam, measure):
    return {"small": lam - 1, "green": 0.5 * (lam**2 - 1), "hencky": np.log(lam)}[measure]


def _nominal(measure, e):
    """d eps / d lambda of a uniaxial strain e in ``measure``: T times it is the nominal
    (first Piola-Kirchhoff) stress of a principal direction."""
    return {"hencky": np.exp(-e), "green": np.sqrt(1 + 2 * e), "small": np.ones_like(e)}[measure]


def _thickness_strain(pm, e_xx, e_yy):
    """H_zz of the hypotheses that fix it: 0 (plane strain) or F_zz = 1 / (F_xx F_yy)
    (incompressible; shear's second-order term left out)."""
    if pm.model.thickness == "plane_strain":
        return 0.0
    lam = _stretch_of_strain(np.array([e_xx, e_yy]), pm.measure)
    return float(_strain_of_stretch(1 / (lam[0] * lam[1]), pm.measure))


def _plane_stress_point(pm, e, g, e_zz, kappa, e_xx=0.0):
    """(H, the point's output, H_zz) with T_zz = 0 by Newton on H_zz from ``e_zz``."""
    for _ in range(40):
        H = np.array([[e_xx, g, 0.0], [g, e, 0.0], [0.0, 0.0, e_zz]])
        out = pm(H, kappa)
        if abs(out[8]) < 1e-8 * max(abs(out[4]), 1.0):
            break
        H[2, 2] += 1e-8
        e_zz -= out[8] / ((pm(H, kappa)[8] - out[8]) / 1e-8)
    return H, out, e_zz


def _history_of(pm, out):
    return out[len(out) - pm.model.n_history:].copy()


def _side_load_ramp(pm, sigma_xx: float, steps: int):
    """The gap test's first stage at a crack-row point: the nominal T_xx grows to
    ``sigma_xx`` in ``steps`` with H_yy = 0 (the grips hold y), H_zz by the thickness
    hypothesis (plane stress: T_zz = 0, solved with H_xx by Newton, finite-difference
    Jacobian). Returns (H_xx, H_zz, history) at its end."""
    kappa = np.zeros(pm.model.n_history)
    plane_stress = pm.model.thickness == "plane_stress"
    x = np.zeros(2 if plane_stress else 1)  # H_xx (, H_zz)

    def residual(x, s):
        e_zz = x[1] if plane_stress else _thickness_strain(pm, x[0], 0.0)
        out = pm(np.diag([x[0], 0.0, e_zz]), kappa)
        f = [out[0] * _nominal(pm.measure, x[0]) - s] + ([out[8]] if plane_stress else [])
        return np.array(f), out, e_zz

    for s in np.linspace(0.0, sigma_xx, steps + 1)[1:]:
        for _ in range(40):
            f, out, e_zz = residual(x, s)
            if abs(f[0]) < 1e-9 * max(abs(s), 1.0) and (
                    not plane_stress or abs(f[1]) < 1e-8 * max(abs(out[0]), 1.0)):
                break
            J = np.empty((x.size, x.size))
            for j in range(x.size):
                dx = np.zeros(x.size)
                dx[j] = 1e-8
                J[:, j] = (residual(x + dx, s)[0] - f) / 1e-8
            x = x - np.linalg.solve(J, f)
        else:
            raise RuntimeError(f"crack_row_path: no state with nominal T_xx = {s:.4g} Pa")
        kappa = _history_of(pm, out)
    return float(x[0]), float(e_zz), kappa


def crack_row_path(pm: PointModel, band_ratio: float, e_end: float, n: int,
                   shear: float = 0.0, history: bool = False, sigma_xx: float = 0.0,
                   ramp_steps: int = 20):
    """The path of a point of the gap test's crack row: returns (H, T), n x 3 x 3 each
    (and with ``history`` the history vectors, n x n_history).

    With ``sigma_xx`` the side load comes first (:func:`_side_load_ramp`: nominal
    T_xx = sigma_xx, H_yy = 0, in ``ramp_steps``). Then H_yy grows from 0 to ``e_end``
    in ``n`` steps with H_xx held where the ramp left it (0 without a side load: the
    ligament holds it), H_xy = shear * H_yy / 2 (a P1 cell's parasitic shear,
    docs/model.md, mesh), and H_zz by the model's thickness hypothesis: T_zz = 0 (plane
    stress, solved by Newton on H_zz), H_zz = 0 (plane strain), or F_zz = 1 / (F_xx F_yy)
    (incompressible; the shear's second-order term left out); damage is that of a band
    h / h_ref = ``band_ratio`` (``pm`` built with ``band=True``; without, the model's
    own law).
    """
    pm.band_ratio.value = band_ratio
    if sigma_xx:
        e_xx, e_zz, kappa = _side_load_ramp(pm, sigma_xx, ramp_steps)
    else:
        e_xx, e_zz, kappa = 0.0, 0.0, np.zeros(pm.model.n_history)
    Hs, Ts = np.zeros((n, 3, 3)), np.zeros((n, 3, 3))
    Ks = np.zeros((n, kappa.size))
    for i, e in enumerate(np.linspace(0.0, e_end, n)):
        g = 0.5 * shear * e
        if pm.model.thickness == "plane_stress":
            H, out, e_zz = _plane_stress_point(pm, e, g, e_zz, kappa, e_xx)
        else:
            H = np.array([[e_xx, g, 0.0], [g, e, 0.0],
                          [0.0, 0.0, _thickness_strain(pm, e_xx, e)]])
            out = pm(H, kappa)
        Hs[i], Ts[i] = H, out[:9].reshape(3, 3)
        kappa = _history_of(pm, out)
        Ks[i] = kappa
    return (Hs, Ts, Ks) if history else (Hs, Ts)


def crack_row_peak_history(model: TriadComposite, measure: str = "hencky", e_end: float = 0.8,
                           n: int = 1601) -> dict[str, float]:
    """The history (name -> driving strain) of the calibrated crack-row point
    (:func:`crack_row_path`, r = 1) at the peak of its nominal traction, T_yy d eps /
    d lambda in the strain ``measure`` of H (T_yy / lambda in Hencky strain):
    ``model.band_start = "peak"`` maps each law from there (damage.py).

    Raises RuntimeError if the traction has no peak before ``e_end``.
    """
    # the point's own laws, not a band's: band_starts, band_axis and band_energy do not
    # enter, so a model calibrates itself (TriadComposite.start_band_at)
    H, T, K = crack_row_path(PointModel(model, measure=measure), 1.0, e_end, n,
                             history=True)
    t = T[:, 1, 1] * _nominal(measure, H[:, 1, 1])
    i = int(np.argmax(t))
    if i == n - 1:
        raise RuntimeError(f"crack_row_peak_history: the traction still rises at H_yy = {e_end}")
    return dict(zip(model.history_names, (float(k) for k in K[i])))


def crack_row_work(pm: PointModel, band_ratio: float, e_end: float, n: int,
                   shear: float = 0.0) -> float:
    """Work per volume to rupture at a point of the gap test's crack row
    (:func:`crack_row_path`'s path), int T : dH by the trapezoid.

    Raises RuntimeError if the point is not broken at the end.
    """
    return _work_to_rupture(*crack_row_path(pm, band_ratio, e_end, n, shear),
                            "crack_row_work")


def _work_to_rupture(H, T, caller: str) -> float:
    """int T : dH along a crack-row path by the trapezoid; RuntimeError (naming
    ``caller``) if T_yy has not fallen to zero at its end."""
    peak = max(float(T[:, 1, 1].max()), 0.0)
    if T[-1, 1, 1] > 1e-9 * peak:
        raise RuntimeError(f"{caller}: not broken at H_yy = {H[-1, 1, 1]:.3g} "
                           f"(T_yy = {T[-1, 1, 1]:.3g} Pa of {peak:.3g})")
    return 0.5 * float(np.sum((T[1:] + T[:-1]) * np.diff(H, axis=0)))


def crack_row_cohesive_law(pm: PointModel, pm_elastic: PointModel, band_ratio: float,
                           h_ref: float, e_end: float, n: int):
    """The crack row's traction against its cohesive opening, in Hencky strain along
    :func:`crack_row_path` (a band h = ``band_ratio`` x ``h_ref`` high).

    Returns (t, w, w_c): t = T_yy / lambda the nominal traction (T conjugate to H),
    w = h (lambda - 1) the band's opening, w_c = w - h (lambda_el(t) - 1) the opening
    beyond what the undamaged law (``pm_elastic``: the model with damage off) stretches
    under t over the same h, the part a cohesive crack holds. A band regularises the
    structure when t(w_c) is the same for every h (docs/results.md).
    """
    H, T = crack_row_path(pm_elastic, 1.0, 3.0, 3000)
    lam_el = np.exp(H[:, 1, 1])
    t_el = T[:, 1, 1] / lam_el
    falls = np.flatnonzero(np.diff(t_el) <= 0)  # invert t(lambda) up to its first maximum
    stop = falls[0] + 1 if falls.size else len(t_el)
    H, T = crack_row_path(pm, band_ratio, e_end, n)
    lam = np.exp(H[:, 1, 1])
    t = T[:, 1, 1] / lam
    h = band_ratio * h_ref
    w = h * (lam - 1)
    w_c = np.maximum(w - h * (np.interp(t, t_el[:stop], lam_el[:stop]) - 1), 0.0)
    return t, w, w_c


def crack_row_fracture_work(model: TriadComposite, measure: str = "hencky",
                            e_end: float = 1.5, n: int = 3001) -> float:
    """Work per volume (J/m^3) to rupture the calibrated (r = 1) crack-row point of
    ``model``: :func:`crack_row_work` of its laws as calibrated, for a strain path in
    ``measure``. Times h_ref it is the crack band's fracture energy per crack area."""
    return crack_row_work(PointModel(model, measure=measure), 1.0, e_end, n)


@dataclasses.dataclass(frozen=True)
class CrackRowResponse:
    """A crack-row point's opening after a side load (:func:`crack_row_response`)."""

    sigma_xx_Pa: float
    #: the strain the side load's ramp leaves (H_yy = 0 there)
    H_xx: float
    H_zz: float
    #: the largest nominal traction T_yy d eps / d lambda of the opening
    peak_traction_Pa: float
    #: int T : dH over the opening, to rupture (J/m^3)
    work_J_m3: float


def crack_row_response(pm: PointModel, sigma_xx: float, e_end: float = 1.5,
                       n: int = 3001) -> CrackRowResponse:
    """The calibrated (r = 1) crack-row point of ``pm`` (``PointModel(model,
    measure=...)``) opened after a side load ``sigma_xx`` (:func:`crack_row_path`): its
    peak traction and its work to rupture.

    Raises RuntimeError if the point is not broken at H_yy = ``e_end``.
    """
    H, T = crack_row_path(pm, 1.0, e_end, n, sigma_xx=sigma_xx)
    work = _work_to_rupture(H, T, "crack_row_response")
    peak = float((T[:, 1, 1] * _nominal(pm.measure, H[:, 1, 1])).max())
    return CrackRowResponse(float(sigma_xx), float(H[0, 0, 0]), float(H[0, 2, 2]), peak, work)
