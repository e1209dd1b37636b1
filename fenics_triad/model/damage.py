"""Damage laws of the matrix (13)-(15) and the yarn (16)-(20) as UFL.

Each law takes its driving strain (a history maximum, so damage never heals) and the
crack-band ratio r = h / h_ref (1: the law as calibrated). The post-onset branch of the
stress-strain curve sigma = (1 - omega) E eps is stretched along its strain axis by 1/r
(the first of two crack-band regularisations), so a band of width h dissipates per
crack area the post-onset energy of one of width h_ref: with
eps~ = eps0 + (eps - eps0) r,

    1 - omega_band(eps) = (1 - omega(eps~)) eps~ / eps,

so that (1 - omega_band(eps)) E eps = (1 - omega(eps~)) E eps~. Stretching only the
damage law's axis (omega_band(eps) = omega(eps~)) would keep the larger strain eps in
the stress and dissipate more the finer the band. r = 1 gives the paper's law exactly.

What this does not keep: the energy E eps0^2 / 2 stored up to the onset is dissipated
too when damage completes, and it scales with h. For Table I's steep laws it is most of
the total (matrix 96%, yarn axial 83%, yarn transverse 52%), so the band's dissipation
per crack area falls as the band is refined (docs/model.md, crack band). With ``total``
(the second way; the default of TriadComposite and of the scene key
model.band_energy) the branch is stretched by 1/rho instead (:func:`band_stretch`),
which keeps the whole dissipation.

A geometric triad's axial law damages its stage's stress (eq. 10), not E eps: the band
maps that stress and its energies are under it (:class:`GeometricStage`).

``start``: the strain from which a law's branch is mapped, its onset eps0 by default. A
composite's laws start at different strains, so mapping each from its own onset moves the
composite's peak (a fine band's crack row peaks higher). Mapping each from its
strain at the calibrated composite's peak (``model.band_start = "peak"``) leaves the
point's law up to its peak as calibrated, as Bazant and Oh's band does with one law; the
branch after it keeps the whole dissipation (:func:`start_energy_ratio`).

At finite strain a law can be stretched along the opening instead, h (lambda - 1) across
a band of height h (``measure`` names the strain measure; :func:`band_strain`): along
its own Hencky strain, a band of h_ref/16 opens by metres before its laws end, where the
calibrated band opens by millimetres (docs/model.md, crack band).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import ufl

from .parameters import NUMPY_OPS, Matrix, YarnAxialDamage, YarnTransverseDamage

__all__ = [
    "GeometricStage",
    "band_strain",
    "band_stretch",
    "matrix_damage",
    "max_principal_strain",
    "onset_energy_fraction",
    "start_energy_ratio",
    "transverse_strain",
    "yarn_axial_damage",
    "yarn_damage",
    "yarn_transverse_damage",
]


def _principal_2x2_max(a, b, d):
    # largest eigenvalue of [[a, b], [b, d]]; the shift keeps the derivative finite at a = d, b = 0
    return (a + d) / 2 + ufl.sqrt(((a - d) / 2) ** 2 + b**2 + 1e-24)


def max_principal_strain(H, plane: bool = True):
    """Eq. (13): eps_m^+ = <eps_1>_+, the largest principal strain if positive."""
    if plane:
        e1 = ufl.max_value(_principal_2x2_max(H[0, 0], H[0, 1], H[1, 1]), H[2, 2])
    else:
        from .kinematics import eigenvalues_sym3

        e1 = eigenvalues_sym3(H)[0]
    return ufl.max_value(e1, 0.0)


def band_stretch(r, beta: float = 0.0):
    """Ratio rho by which a band of ratio r scales its post-onset strains (eps~ above).

    beta = 0 keeps the post-onset energy per crack area (rho = r). beta = U0 / A, the
    law's energy stored to its onset over its post-onset energy, keeps the whole
    dissipation per crack area: h (U0 + A / rho) = h_ref (U0 + A) gives
    rho = r / (1 + beta (1 - r)).
    """
    if isinstance(beta, int | float) and not beta:
        return r
    return r / (1 + beta * (1 - r))


_MEASURES = ("small", "green", "hencky")
# a driving strain beyond which every band law is broken: e^30 does not overflow, and the
# strains of broken cells, which carry nothing, may grow without bound
_BROKEN_STRAIN = 30.0


def _post_onset(eps, eps0: float):
    # eps held in [eps0, _BROKEN_STRAIN]: the band's branch is mapped only past the onset
    return ufl.min_value(ufl.max_value(eps, eps0), _BROKEN_STRAIN)


def _stretch(eps, measure: str):
    # the stretch lambda whose strain along the opening is eps (uniaxial)
    if measure == "hencky":
        return math.exp(eps) if isinstance(eps, float) else ufl.exp(eps)
    if measure == "green":
        return math.sqrt(1 + 2 * eps) if isinstance(eps, float) else ufl.sqrt(1 + 2 * eps)
    return 1 + eps


def _strain_of_stretch(lam, measure: str):
    if measure == "hencky":
        return ufl.ln(lam)
    if measure == "green":
        return (lam**2 - 1) / 2
    return lam - 1


def _nominal_factor(eps, measure: str):
    # d eps / d lambda: the nominal (first Piola) stress is the conjugate stress times it
    if measure == "hencky":
        return ufl.exp(-eps)
    if measure == "green":
        return ufl.sqrt(1 + 2 * eps)
    return 1.0


def band_strain(eps, eps0: float, rho=1.0, measure: str = "small"):
    """Crack-band strain eps~ of a band whose post-onset branch is stretched by 1/rho.

    The branch is stretched along the opening, which across a band of height h is
    h (lambda - 1): lambda~ = lambda0 + (lambda - lambda0) rho, eps~ its strain in
    ``measure``. With "small" that is eps~ = eps0 + (eps - eps0) rho; with "hencky" it
    is ln(e^eps0 + (e^eps - e^eps0) rho), so a fine band opens as far as the calibrated
    one, where stretching ln(lambda) would open it by h (e^(eps/rho) - 1).
    """
    if measure not in _MEASURES:
        raise ValueError(f"measure: expected one of {_MEASURES}, got {measure!r}")
    if isinstance(rho, int | float) and rho == 1.0:
        return eps
    lam0 = _stretch(float(eps0), measure)
    lam = _stretch(_post_onset(eps, eps0), measure)
    e = _strain_of_stretch(lam0 + (lam - lam0) * rho, measure)
    return ufl.conditional(ufl.gt(eps, eps0), e, eps)


@dataclasses.dataclass(frozen=True)
class GeometricStage:
    """Eq. (10) along a geometric triad's axis: its undamaged stress under uniaxial eps_N,
    per unit C_NN of the yarn, is k eps below eps_sw and eps - (1 - k) eps_sw above it
    (the switch alpha = 1 - eps_sw / eps_N mixes k eps and eps), k = C_NN,geo / C_NN,yar.

    A damage law acts on this stress, not on eps: the crack band maps it, and its energies
    are under it (with Table I's eps_sw = 0.12 the stress at the axial onset 0.40 is 70% of
    the linear one, and the linear mapping gave a fine band up to 1.4x the stress the
    calibrated branch has)."""

    eps_sw: float
    k: float

    def __post_init__(self):
        if not (self.eps_sw > 0 and 0 < self.k <= 1):
            raise ValueError(f"GeometricStage: need eps_sw > 0 and 0 < k <= 1, got {self}")

    def stress(self, eps):
        """k eps below eps_sw, eps - (1 - k) eps_sw above (float, numpy or UFL)."""
        if isinstance(eps, float | np.ndarray):
            return np.where(eps < self.eps_sw, self.k * eps, eps - (1 - self.k) * self.eps_sw)
        return ufl.conditional(ufl.lt(eps, self.eps_sw), self.k * eps,
                               eps - (1 - self.k) * self.eps_sw)


def _linear(eps):
    return eps


def _in_band(law, eps, eps0: float, r, beta: float = 0.0, measure: str = "small",
             stress=_linear):
    """The law of a band of ratio r: its branch of nominal stress against the opening
    stretched by 1/rho, so that P_band(lambda) = P(lambda~) (eps~ of :func:`band_strain`).

    With P = (1 - omega) E s(eps) d eps / d lambda (s = ``stress``, the undamaged stress per
    unit modulus: eps, or a :class:`GeometricStage`'s) that is
    1 - omega_band(eps) = (1 - omega(eps~)) s(eps~) g(eps~) / (s(eps) g(eps)),
    g = d eps / d lambda (1 in small strain). The areas under P(lambda) are those under
    (1 - omega) E s against eps, so :func:`band_stretch` keeps the same rho in every measure.
    """
    if isinstance(r, int | float) and r == 1.0:
        return law(eps)
    e = band_strain(eps, eps0, band_stretch(r, beta), measure)  # eps0: the branch's start
    es = _post_onset(eps, eps0)
    ratio = ufl.conditional(ufl.gt(eps, eps0), stress(e) * _nominal_factor(e, measure)
                            / (stress(es) * _nominal_factor(es, measure)), 1.0)
    return 1 - (1 - law(e)) * ratio


def matrix_damage(eps_m, mat: Matrix, r=1.0, total: bool = False, measure: str = "small",
                  start: float | None = None):
    """Eq. (15): omega_m linear from eps_mc to eps_mf, driven by eps_m^+ of eq. (13).

    ``total``: the band keeps the whole dissipation, not only the post-onset part.
    ``measure``: the strain measure of eps_m, in which the band finds the opening.
    ``start``: where the band's branch begins (None: the onset eps_mc)."""
    start, beta = _start(mat, start, total)
    return _in_band(mat.omega, eps_m, start, r, beta, measure)


def yarn_axial_damage(eps_N, law: YarnAxialDamage, r=1.0, total: bool = False,
                      measure: str = "small", stage: GeometricStage | None = None,
                      start: float | None = None):
    """Eq. (19): two-stage axial damage omega_N of a triad, driven by eps_N (eq. 4).

    ``stage``: the triad's geometric stage (10), the stress the band maps (None: eq. 11's
    linear yarn). ``start``: where the band's branch begins (None: the onset eps_N0)."""
    start, beta = _start(law, start, total, stage)
    return _in_band(law.omega, eps_N, start, r, beta, measure,
                    _linear if stage is None else stage.stress)


@functools.cache  # the laws are frozen dataclasses; the axial tail is integrated once
def onset_energy_fraction(law, stage: GeometricStage | None = None, c: float = 1.0) -> float:
    """Share of a law's dissipation (full damage, r = 1, per unit E) that is the energy
    eps0^2 / 2 stored up to its onset, the share the crack band does not rescale.

    ``law``: Matrix, YarnAxialDamage or YarnTransverseDamage. The post-onset energy is
    the area under (1 - omega) eps: closed form for the ramps (15), (20); for (19) the
    drop to eps_N1 plus the stage-3 tail R_1 exp(-R_2 x^q), integrated numerically.
    ``stage``: the areas are under (1 - omega) s of a geometric triad instead: for
    YarnAxialDamage s(eps_N), integrated numerically; for YarnTransverseDamage s(c eps_T),
    with c = eps_N / eps_T (``c``), in closed form.
    """
    if stage is not None and law.transverse:
        beta = _staged_transverse_beta(law, stage, c)
        return beta / (1 + beta)
    if stage is not None:
        return _staged_onset_fraction(law, stage)
    eps0 = law.damage_onset
    return 0.5 * eps0**2 / (0.5 * eps0**2 + law.post_onset_area())


def _staged_onset_fraction(law: YarnAxialDamage, stage: GeometricStage) -> float:
    e0, e1 = law.eps_N0, law.eps_N1
    sw, k = min(stage.eps_sw, e0), stage.k
    # int_0^eps0 s: k eps^2 / 2 to the switch, then the shifted line
    a = (1 - k) * stage.eps_sw
    onset = 0.5 * k * sw**2 + 0.5 * ((e0 - a) ** 2 - (sw - a) ** 2)
    e2 = np.linspace(e0, e1, 20001)
    e2[-1] = np.nextafter(e1, e0)  # the drop's branch up to eps_N1, not the tail's
    drop = (1 - law.omega(e2, NUMPY_OPS)) * stage.stress(e2)
    x = np.linspace(e1 - e0, law.damage_end - e0, 200001)
    tail = (1 - law.omega(e0 + x, NUMPY_OPS)) * stage.stress(e0 + x)
    post = sum(float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(g)))
               for f, g in ((drop, e2), (tail, x)))
    return onset / (onset + post)


def _beta(law, stage: GeometricStage | None = None) -> float:
    f = onset_energy_fraction(law, stage)
    return f / (1 - f)


def _start(law, start, total: bool, stage=None):
    # (start, beta) of a matrix or axial law: its onset's closed forms unless it starts later
    if start is None or start <= law.damage_onset:
        return law.damage_onset, (_beta(law, stage) if total else 0.0)
    return float(start), (start_energy_ratio(law, start, stage) if total else 0.0)


@functools.cache
def start_energy_ratio(law, start: float, stage: GeometricStage | None = None,
                       c: float | None = None) -> float:
    """beta = A_before / A_after of a law whose band branch begins at ``start``: the areas
    under (1 - omega) s(eps) before and after it (s the undamaged stress per unit modulus:
    eps, a geometric stage's, or for a transverse law the stage's s(c eps)), so that
    :func:`band_stretch` keeps the whole dissipation. At the onset it is U0 / A.
    0 when the law is broken by ``start``: it has nothing left to stretch, and its energy
    scales with the band (h / h_ref of it).
    """
    end = law.damage_end
    if not start < end:
        return 0.0

    def s(e):
        if stage is None:
            return e
        if law.transverse:
            return stage.stress(e * (1.0 if c is None else max(float(c), 1e-6)))
        return stage.stress(e)

    def area(a, b):
        e = np.linspace(a, b, 200001)
        f = (1 - law.omega(e, NUMPY_OPS)) * s(e)
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(e)))
    return area(0.0, start) / area(start, end)


def transverse_strain(eps_M, eps_L):
    """Eq. (17): eps_T = sqrt(eps_M^2 + eps_L^2) (shifted by 1e-24 for a finite derivative)."""
    return ufl.sqrt(eps_M**2 + eps_L**2 + 1e-24)


def yarn_transverse_damage(eps_T, law: YarnTransverseDamage, r=1.0, total: bool = False,
                           measure: str = "small", stage: GeometricStage | None = None,
                           c: float | None = None, start: float | None = None):
    """Eq. (20): omega_T linear from eps_T0 to eps_Tc.

    ``stage``, ``c``: a geometric triad's stage, and its axial over its transverse strain
    on the crack's path. Its stress is then mostly its stage's axial stress s(eps_N), so
    the band maps the triad's strain by the law's ratio eps~_T / eps_T and takes
    s(c eps~_T) / s(c eps_T) for the ratio of stresses (eps~_T / eps_T for a linear
    triad). A constant c keeps omega_T a function of eps_T alone: with the axial history
    in it, the damage fell as the axial strain grew (the staggered passes then cycled).
    ``start``: where the band's branch begins (None: the onset eps_T0)."""
    stress, beta = _linear, _beta(law) if total else 0.0
    staged = stage is not None and c is not None
    if staged:
        c = max(float(c), 1e-6)

        def stress(x):
            return stage.stress(x * c)
        if total:
            beta = _staged_transverse_beta(law, stage, c)
    if start is not None and start > law.eps_T0:
        beta = (start_energy_ratio(law, float(start), stage if staged else None,
                                   c if staged else None) if total else 0.0)
    else:
        start = law.eps_T0
    return _in_band(law.omega, eps_T, start, r, beta, measure, stress)


def _staged_transverse_beta(law: YarnTransverseDamage, stage: GeometricStage, c):
    """U0 / A of the ramp (20) acting on s(c eps_T) (float or UFL in c): with y = c eps_T,
    U0 = int_0^y0 s and A = int_y0^y1 (y1 - y) / (y1 - y0) s dy, in closed form with s = k y
    below the switch and y - a above it. Continuous in c (a jump would make the damage
    jump with the axial history)."""
    if isinstance(c, int | float):
        c = float(c)
        lt, min_value, max_value = float.__lt__, min, max

        def where(cond, a, b):
            return a if cond else b
    else:
        where, lt, min_value, max_value = ufl.conditional, ufl.lt, ufl.min_value, ufl.max_value
    k, sw = stage.k, stage.eps_sw
    a = (1 - k) * sw
    c = max_value(c, 1e-6)
    y0, y1 = c * law.eps_T0, c * law.eps_Tc
    ys = min_value(max_value(sw, y0), y1)  # the switch, clamped into [y0, y1]

    def soft(y):  # int (y1 - y) k y dy
        return k * (y1 * y**2 / 2 - y**3 / 3)

    def stiff(y):  # int (y1 - y) (y - a) dy
        return -(y**3) / 3 + (y1 + a) * y**2 / 2 - y1 * a * y
    post = (soft(ys) - soft(y0) + stiff(y1) - stiff(ys)) / (y1 - y0)
    onset = where(lt(y0, sw), 0.5 * k * y0**2,
                  0.5 * k * sw**2 + 0.5 * (y0 - a) ** 2 - 0.5 * (sw - a) ** 2)
    return onset / post


def yarn_damage(omega_N, omega_T):
    """Eq. (16): omega = max(omega_N, omega_T), either may be absent (None)."""
    if omega_N is None:
        return omega_T
    if omega_T is None:
        return omega_N
    return ufl.max_value(omega_N, omega_T)
