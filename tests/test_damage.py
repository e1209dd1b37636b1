import functools

import numpy as np
import pytest
from ufl_eval import scalar_law

from fenics_triad.model import damage as dmg
from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects, TriadComposite
from fenics_triad.model.parameters import Parameters

P = Parameters()
LAWS = {"matrix": (dmg.matrix_damage, P.matrix.eps_mc, P.matrix),  # law, onset, parameters
        "axial": (dmg.yarn_axial_damage, P.yarn_axial_damage.eps_N0, P.yarn_axial_damage),
        "transverse": (dmg.yarn_transverse_damage, P.yarn_transverse_damage.eps_T0,
                       P.yarn_transverse_damage)}
# a geometric triad's axial law acts on its stage's stress (eq. 10) instead of on eps
STAGE = TriadComposite(P).geometric_stage(1)
LAWS["axial_geometric"] = (functools.partial(dmg.yarn_axial_damage, stage=STAGE),
                           P.yarn_axial_damage.eps_N0, P.yarn_axial_damage)
# and its transverse law, on a path with eps_N = C_T eps_T, on s(C_T eps_T)
C_T = 2.5
LAWS["transverse_geometric"] = (
    lambda e, a, *rest, **kw: dmg.yarn_transverse_damage(e, a, *rest, stage=STAGE, c=C_T,
                                                         **kw),
    P.yarn_transverse_damage.eps_T0, P.yarn_transverse_damage)
BAND_LAWS = ["matrix", "axial", "transverse", "axial_geometric", "transverse_geometric"]


def undamaged(law, e):
    """The stress the law damages, per unit modulus, by eq. (10) written out in numpy:
    alpha = 1 - eps_sw / e_N above eps_sw mixes k e_N (geometric stiffness) and e_N."""
    if not law.endswith("geometric"):
        return e
    e_N = C_T * e if law.startswith("transverse") else e
    sw, k = P.yarn_geometric.eps_sw, STAGE.k
    alpha = np.where(e_N < sw, 0.0, 1 - sw / np.maximum(e_N, sw))
    return ((1 - alpha) * k + alpha) * e_N


def onset_fraction(law):
    arg = LAWS[law][2]
    if law == "axial_geometric":
        return dmg.onset_energy_fraction(arg, STAGE)
    if law == "transverse_geometric":
        return dmg.onset_energy_fraction(arg, STAGE, C_T)
    return dmg.onset_energy_fraction(arg)


def test_geometric_stage_is_the_triad_s_axial_stress():
    """STAGE.k from the stiffnesses: a geometric triad under uniaxial eps_N, through the
    composite's UFL, has the axial stress C_NN,yar s(eps_N)."""
    import ufl
    from ufl_eval import evaluate
    m = TriadComposite(P)
    n = np.asarray(m.triads.n[1])
    for e in (0.05, 0.3, 0.6):
        H = ufl.as_matrix((e * np.outer(n, n)).tolist())
        sig = np.asarray(evaluate(m.triad_stress(H, 1)))
        C_NN = m._C_yar.normal[0, 0]
        assert n @ sig @ n == pytest.approx(C_NN * undamaged("axial_geometric", e), rel=1e-12)


def test_matrix_damage_breakpoints():
    m = P.matrix
    e = [0.0, m.eps_mc, m.eps_mc + 0.25 * (m.eps_mf - m.eps_mc), m.eps_mf, 1.5]
    np.testing.assert_allclose(scalar_law(dmg.matrix_damage, e, m), [0, 0, 0.25, 1, 1],
                               atol=1e-12)


def test_axial_damage_breakpoints_and_continuity():
    a = P.yarn_axial_damage
    e1 = a.eps_N1
    w = scalar_law(dmg.yarn_axial_damage, [-0.2, a.eps_N0, e1 - 1e-9, e1, e1 + 1e-9, 0.6], a)
    assert w[0] == 0 and w[1] == 0
    assert w[2] == pytest.approx(0.25, abs=1e-6) and w[3] == pytest.approx(0.25, abs=1e-3)
    assert abs(w[4] - w[2]) < 1e-3  # continuous at eps_N1 with Table I
    assert w[5] == pytest.approx(1.0, abs=1e-12)  # limit 1
    grid = np.linspace(0.3, 0.7, 400)
    assert np.all(np.diff(scalar_law(dmg.yarn_axial_damage, grid, a)) >= -1e-12)


def test_transverse_damage_breakpoints():
    t = P.yarn_transverse_damage
    mid = 0.5 * (t.eps_T0 + t.eps_Tc)
    np.testing.assert_allclose(
        scalar_law(dmg.yarn_transverse_damage, [0.1, t.eps_T0, mid, t.eps_Tc, 0.5], t),
        [0, 0, 0.5, 1, 1], atol=1e-12)


@pytest.mark.parametrize("law", BAND_LAWS)
def test_crack_band_stretches_the_stress_strain_branch(law):
    """r = 1/4: the band's sigma(eps) is the law's with the post-onset strain axis x 4, so
    the post-onset energy density is 4 x the calibrated one (h g_f = h_ref g_f,ref)."""
    r = 0.25
    f, eps0, arg = LAWS[law]
    args = (arg,)
    e_cal = np.linspace(eps0, eps0 + 0.6, 4001)
    e_band = eps0 + (e_cal - eps0) / r
    w_cal = scalar_law(f, e_cal, *args)
    w_band = scalar_law(lambda e, *a: f(e, *a, r), e_band, *args)
    s_cal, s_band = (1 - w_cal) * undamaged(law, e_cal), (1 - w_band) * undamaged(law, e_band)
    np.testing.assert_allclose(s_band, s_cal, rtol=1e-9, atol=1e-12)
    energy = [np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(e)) for s, e in ((s_cal, e_cal),
                                                                        (s_band, e_band))]
    assert energy[0] > 0
    assert energy[1] == pytest.approx(energy[0] / r, rel=1e-9)


@pytest.mark.parametrize("law", BAND_LAWS)
def test_total_band_energy_keeps_the_whole_dissipation_per_crack_area(law):
    """band_energy "total", r = 1/4: h x (area under the band's whole (1 - omega) eps,
    onset energy included) = h_ref x the calibrated law's."""
    r = 0.25
    f, eps0, arg = LAWS[law]

    def area(w, e):
        s = (1 - w) * undamaged(law, e)
        assert s[-1] < 1e-9 * s.max()  # broken by the end of the grid
        return np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(e))

    frac = onset_fraction(law)
    rho = dmg.band_stretch(r, frac / (1 - frac))
    assert rho < r  # more stretched than the post-onset rule
    e_cal = np.linspace(0.0, eps0 + 0.6, 60001)
    e_band = np.linspace(0.0, eps0 + 0.6 / rho, 600001)
    cal = area(scalar_law(f, e_cal, arg), e_cal)
    band = area(scalar_law(lambda e, a: f(e, a, r, total=True), e_band, arg), e_band)
    assert r * band == pytest.approx(cal, rel=2e-4)


# a start inside each law's softening branch (band_start "peak" maps from there)
STARTS = {"matrix": 0.5 * (P.matrix.eps_mc + P.matrix.eps_mf),
          "axial": P.yarn_axial_damage.eps_N1 + 0.01,
          "transverse": 0.5 * (P.yarn_transverse_damage.eps_T0 + P.yarn_transverse_damage.eps_Tc)}
STARTS.update(axial_geometric=STARTS["axial"], transverse_geometric=STARTS["transverse"])


def start_ratio(law, start):
    arg = LAWS[law][2]
    if law == "axial_geometric":
        return dmg.start_energy_ratio(arg, start, STAGE)
    if law == "transverse_geometric":
        return dmg.start_energy_ratio(arg, start, STAGE, C_T)
    return dmg.start_energy_ratio(arg, start)


@pytest.mark.parametrize("law", BAND_LAWS)
def test_start_energy_ratio_at_the_onset_is_the_closed_form_one(law):
    """The numerical areas of ``start_energy_ratio`` against the closed forms (and the
    axial tail's own quadrature) of ``onset_energy_fraction``, U0 / A at the onset."""
    frac = onset_fraction(law)
    assert start_ratio(law, LAWS[law][1]) == pytest.approx(frac / (1 - frac), rel=1e-6)


@pytest.mark.parametrize("law", BAND_LAWS)
def test_band_from_a_later_start_is_calibrated_before_it_and_keeps_the_whole_energy(law):
    """r = 1/4 with the branch mapped from a start inside the softening (band_start
    "peak"): up to the start the band's damage is the calibrated law's, and h x the whole
    area under (1 - omega) s is h_ref x the calibrated one's."""
    r, start = 0.25, STARTS[law]
    f, eps0, arg = LAWS[law]
    assert eps0 < start
    e = np.linspace(0.0, start, 2001)
    np.testing.assert_allclose(scalar_law(lambda x, a: f(x, a, r, total=True, start=start),
                                          e, arg), scalar_law(f, e, arg), atol=1e-12)
    beta = start_ratio(law, start)
    rho = dmg.band_stretch(r, beta)
    assert beta > onset_fraction(law) / (1 - onset_fraction(law))  # more is before it

    def area(w, e):
        s = (1 - w) * undamaged(law, e)
        assert s[-1] < 1e-9 * s.max()  # broken by the end of the grid
        return np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(e))

    e_cal = np.linspace(0.0, eps0 + 0.6, 60001)
    e_band = np.linspace(0.0, start + 0.6 / rho, 600001)
    cal = area(scalar_law(f, e_cal, arg), e_cal)
    band = area(scalar_law(lambda x, a: f(x, a, r, total=True, start=start), e_band, arg),
                e_band)
    assert r * band == pytest.approx(cal, rel=2e-4)


# uniaxial stretch lambda of a strain e, its inverse, and d e / d lambda (numpy, independent
# of damage.py): the nominal stress of the conjugate stress s is s * de/dlambda
KINEMATICS = {"hencky": (np.exp, np.log, lambda e: np.exp(-e)),
              "green": (lambda e: np.sqrt(1 + 2 * e), lambda lam: (lam**2 - 1) / 2,
                        lambda e: np.sqrt(1 + 2 * e))}


@pytest.mark.parametrize("measure", ["hencky", "green"])
@pytest.mark.parametrize("law", BAND_LAWS)
def test_crack_band_is_posed_on_the_opening_at_finite_strain(law, measure):
    """r = 1/4, post-onset band: its nominal stress against the stretch is the
    calibrated one with the post-onset stretch x 4, P_band(lambda0 + (lambda - lambda0)/r)
    = P(lambda): a band of h opens by h (lambda - 1) as far as one of h_ref."""
    r = 0.25
    f, eps0, arg = LAWS[law]
    stretch, strain, de_dlam = KINEMATICS[measure]
    lam0 = stretch(eps0)
    lam_cal = np.linspace(lam0, stretch(eps0 + 0.6), 4001)
    lam_band = lam0 + (lam_cal - lam0) / r
    e_cal, e_band = strain(lam_cal), strain(lam_band)
    w_cal = scalar_law(f, e_cal, arg)
    w_band = scalar_law(lambda e, a: f(e, a, r, measure=measure), e_band, arg)
    P_cal = (1 - w_cal) * undamaged(law, e_cal) * de_dlam(e_cal)
    P_band = (1 - w_band) * undamaged(law, e_band) * de_dlam(e_band)
    np.testing.assert_allclose(P_band, P_cal, rtol=1e-9, atol=1e-12)
    assert 0 < w_band[1] < 1 and w_band[-1] == pytest.approx(1.0)  # the grid spans the branch


@pytest.mark.parametrize("measure", ["hencky", "green"])
@pytest.mark.parametrize("law", BAND_LAWS)
def test_total_band_on_the_opening_keeps_the_nominal_work_per_crack_area(law, measure):
    """band_energy "total", r = 1/4, finite strain: h x the work of the band's nominal
    stress over its stretch, from 1 to rupture, = h_ref x the calibrated law's."""
    r = 0.25
    f, eps0, arg = LAWS[law]
    stretch, strain, de_dlam = KINEMATICS[measure]
    frac = onset_fraction(law)
    rho = dmg.band_stretch(r, frac / (1 - frac))

    def work(lam, w_of_e):
        e = strain(lam)
        P = (1 - w_of_e(e)) * undamaged(law, e) * de_dlam(e)
        assert P[-1] < 1e-9 * P.max()  # broken by the end of the grid
        return np.sum(0.5 * (P[1:] + P[:-1]) * np.diff(lam))

    lam_end = stretch(eps0 + 0.6)
    cal = work(np.linspace(1.0, lam_end, 60001), lambda e: scalar_law(f, e, arg))
    band = work(np.linspace(1.0, stretch(eps0) + (lam_end - stretch(eps0)) / rho, 600001),
                lambda e: scalar_law(lambda c, a: f(c, a, r, True, measure), e, arg))
    assert r * band == pytest.approx(cal, rel=2e-4)


@pytest.mark.parametrize("law", BAND_LAWS)
def test_onset_energy_fraction_is_the_law_s_pre_onset_share(law):
    """onset_energy_fraction against the area under the UFL law's (1 - omega) eps."""
    f, eps0, arg = LAWS[law]
    e = np.union1d(np.linspace(0.0, eps0 + 0.6, 60001), [eps0])  # broken by eps0 + 0.6
    s = (1 - scalar_law(f, e, arg)) * undamaged(law, e)
    total = np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(e))
    pre = e <= eps0
    onset = np.sum(0.5 * (s[pre][1:] + s[pre][:-1]) * np.diff(e[pre]))
    assert s[-1] < 1e-9 * s.max()
    assert onset_fraction(law) == pytest.approx(onset / total, rel=1e-4)


def test_irreversibility_load_unload_reload():
    path = np.concatenate([np.linspace(0, 0.71, 8), np.linspace(0.71, 0.2, 5),
                           np.linspace(0.2, 0.71, 5), [0.72]])
    H = np.zeros((len(path), 3, 3))
    H[:, 0, 0] = path
    params = Parameters().to_dict()
    params["volume_fraction"] = {"matrix": 1.0, "yarn": 0.0}
    r = mp.evaluate(H, params=params)
    om = r.omega_matrix
    peak = (0.71 - 0.698) / 0.03
    assert om.max() == pytest.approx((0.72 - 0.698) / 0.03, rel=1e-10)
    np.testing.assert_allclose(om[7:18], peak, rtol=1e-10)  # unloading keeps damage
    # unloading is secant: stress / strain = (1 - omega) * C11
    E, nu = 1.51e6, 0.49
    C11 = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    np.testing.assert_allclose(r.stress[8:17, 0, 0] / path[8:17], (1 - peak) * C11, rtol=1e-10)
    # the history passed on continues the path
    r2 = mp.evaluate(H[10:11], params=params, history=r.kappa[9])
    assert r2.omega_matrix[0] == pytest.approx(peak, rel=1e-12)


@pytest.mark.parametrize("measure", ["small", "hencky"])
def test_crack_band_keeps_the_crack_row_s_energy_at_the_material_point(measure):
    """The composite (every mechanism, the geometric stage on) at a point of the crack
    row: H_yy grows, H_xx = 0 (the ligament holds it), T_zz = 0 (plane stress). The work
    per crack area, h x the work per volume to rupture, of rows of h_ref/2 ... /16 is
    within 5% of h_ref's. The mechanisms share
    one strain and break in a different order in each band, so this is not exact. In
    Hencky strain the band is posed on the opening."""
    model = TriadComposite(P, band_axis="opening" if measure == "hencky" else "strain")
    pm = mp.PointModel(model, band=True, measure=measure)
    ref = mp.crack_row_work(pm, 1.0, 1.7, 2000)
    for r in (0.5, 0.25, 0.125, 0.0625):
        assert r * mp.crack_row_work(pm, r, 1.2 / r + 0.5, int(2000 / r)) == \
            pytest.approx(ref, rel=0.05)


def test_crack_row_shear_is_mirror_symmetric_and_adds_work():
    """The plain-jersey stitch is mirror symmetric in x, so the crack-row point's work to
    rupture is the same under a shear +gamma and -gamma (the two triangles of a P1 row,
    docs/model.md, mesh), and a shear breaks more: at h_ref/2 with gamma = 0.4 H_yy, the
    shear of a crack row near the peak, the work is more than 3% above the unsheared one's."""
    pm = mp.PointModel(TriadComposite(P, band_axis="opening"), band=True, measure="hencky")
    w0, wp, wm = (mp.crack_row_work(pm, 0.5, 2.9, 4000, shear) for shear in (0.0, 0.4, -0.4))
    assert wp == pytest.approx(wm, rel=1e-9)
    assert wp > 1.03 * w0


def test_crack_row_cohesive_law_is_the_point_s_work_and_opens_only_with_damage():
    """``material_point.crack_row_cohesive_law`` at h_ref/4 (the shipped band), Hencky:
    the area under its traction t = T_yy / lambda against the opening w = h (lambda - 1)
    is h x the work T : dH of ``crack_row_work`` on the same path (independent
    discretisations of one integral), and where the point still follows the undamaged
    law (t equal to the elastic path's at the same stretch) the cohesive opening w_c is
    zero: the band's own elastic stretch is taken out, as the cells beside it carry it."""
    h_ref, r = 4.0e-3, 0.25
    pm = mp.PointModel(TriadComposite(P, band_axis="opening"), band=True, measure="hencky")
    elastic = Effects(matrix_damage=False, yarn_axial_damage=False,
                      yarn_transverse_damage=False)
    pm_el = mp.PointModel(TriadComposite(P, effects=elastic), measure="hencky")
    e_end, n = 1.2 / r + 0.5, 8000
    t, w, w_c = mp.crack_row_cohesive_law(pm, pm_el, r, h_ref, e_end, n)
    area = float(np.sum(0.5 * (t[1:] + t[:-1]) * np.diff(w)))
    assert area == pytest.approx(r * h_ref * mp.crack_row_work(pm, r, e_end, n), rel=1e-5)
    H_el, T_el = mp.crack_row_path(pm_el, 1.0, e_end, n)
    lam = np.exp(H_el[:, 1, 1])
    undamaged = (np.abs(t - T_el[:, 1, 1] / lam) < 1e-6 * np.abs(t).max()) & (lam > 1.01)
    assert undamaged.sum() > 50
    assert np.abs(w_c[undamaged]).max() < 1e-3 * r * h_ref


def test_the_crack_row_point_is_the_laws_own_whatever_the_band_settings():
    """The calibrated crack-row point (r = 1) of a model whose band starts at its peak,
    along the opening, keeping the post-onset energy, is the plain model's: so a model
    calibrates its band from its own point (start_band_at), and unknown names are
    refused."""
    plain = TriadComposite(P)
    starts = mp.crack_row_peak_history(plain)
    banded = TriadComposite(P, band_axis="opening", band_energy="post_onset")
    banded.start_band_at(starts)
    assert banded.band_starts == starts and len(starts) == plain.n_history
    paths = [mp.crack_row_path(mp.PointModel(m, measure="hencky"), 1.0, 0.8, 801,
                               history=True) for m in (plain, banded)]
    for a, b in zip(*paths):
        np.testing.assert_array_equal(a, b)
    assert mp.crack_row_peak_history(banded) == starts
    # the band's own branch does start there: past the peak a band of r < 1 differs
    pm = mp.PointModel(banded, band=True, measure="hencky")
    T = mp.crack_row_path(pm, 0.5, 0.8, 801)[1]
    assert np.abs(T - paths[0][1]).max() > 1e-3 * np.abs(T).max()
    with pytest.raises(ValueError, match="eps_X"):
        banded.start_band_at({"eps_X": 0.1})


def test_band_from_the_peak_keeps_the_crack_row_point_calibrated_to_its_peak():
    """band_start "peak" (h_ref/8, Hencky, on the opening): along the crack-row path the
    traction is the calibrated point's up to its peak, where each law's band branch then
    begins; the band from each law's onset peaks 46% higher instead. h x the
    work to rupture stays h_ref's within 3%: the laws broken before
    the peak (two triads' transverse ones) cannot be stretched after it."""
    r, e_end, n = 0.125, 1.2 / 0.125 + 0.5, 12000
    onset = TriadComposite(P, band_axis="opening")
    peak = TriadComposite(P, band_axis="opening", band_starts=mp.crack_row_peak_history(onset))
    H, T = mp.crack_row_path(mp.PointModel(onset), 1.0, e_end, n)
    t_cal = T[:, 1, 1] / np.exp(H[:, 1, 1])
    i = int(np.argmax(t_cal))
    assert 0 < i < n // 10
    works = {}
    for name, model in (("onset", onset), ("peak", peak)):
        pm = mp.PointModel(model, band=True, measure="hencky")
        H, T = mp.crack_row_path(pm, r, e_end, n)
        works[name] = mp.crack_row_work(pm, r, e_end, n)
        t = T[:, 1, 1] / np.exp(H[:, 1, 1])
        if name == "peak":
            np.testing.assert_allclose(t[:i], t_cal[:i], rtol=1e-9)  # the grids differ at i
        else:
            assert t[i] > 1.2 * t_cal[i]
    pm = mp.PointModel(onset, band=True, measure="hencky")
    w_ref = mp.crack_row_work(pm, 1.0, e_end, n)
    assert r * works["peak"] == pytest.approx(w_ref, rel=0.03)


@pytest.mark.parametrize("thickness", ["plane_stress", "plane_strain", "incompressible"])
def test_crack_row_side_load_ramp_against_hookes_law(thickness):
    """The side load before the opening (crack_row_path with sigma_xx), PDMS alone in
    small strain: nominal T_xx = sigma_xx with H_yy = 0, and the strains are Hooke's:
    T_zz = 0 gives H_xx = (1 - nu^2) s / E, H_zz = -nu (1 + nu) s / E; H_zz = 0 gives
    H_xx = (1 + nu)(1 - 2 nu) s / (E (1 - nu)); F_zz = 1 / F_xx (incompressible) gives
    the H_xx at which Hooke's T_xx with that H_zz is s. The opening then starts from
    that state with H_xx held."""
    d = P.to_dict()
    pdms = TriadComposite({**d, "volume_fraction": {"matrix": 1.0, "yarn": 0.0}},
                          effects=Effects(matrix_damage=False, yarn_axial_damage=False,
                                          yarn_transverse_damage=False,
                                          geometric_stage=False), thickness=thickness)
    E, nu, s = P.matrix.E, P.matrix.nu, 2.0e3
    H, T = mp.crack_row_path(mp.PointModel(pdms, measure="small"), 1.0, 0.01, 11,
                             sigma_xx=s, ramp_steps=4)
    e_xx, e_zz = H[0, 0, 0], H[0, 2, 2]
    assert H[0, 1, 1] == 0.0 and np.all(H[:, 0, 0] == e_xx)
    assert T[0, 0, 0] == pytest.approx(s, rel=1e-9)
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    if thickness == "plane_stress":
        assert e_xx == pytest.approx((1 - nu**2) * s / E, rel=1e-7)
        assert e_zz == pytest.approx(-nu * (1 + nu) * s / E, rel=1e-6)
        assert np.abs(T[:, 2, 2]).max() < 1e-6 * s
    elif thickness == "plane_strain":
        assert e_zz == 0.0
        assert e_xx == pytest.approx((1 + nu) * (1 - 2 * nu) * s / (E * (1 - nu)), rel=1e-9)
    else:
        assert e_zz == pytest.approx(1 / (1 + e_xx) - 1, rel=1e-12)
        assert lam * (e_xx + e_zz) + 2 * mu * e_xx == pytest.approx(s, rel=1e-9)
