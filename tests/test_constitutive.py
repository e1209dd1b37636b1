import numpy as np
import pytest

from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects
from fenics_triad.model.elasticity import transversely_isotropic
from fenics_triad.model.knit import plain_jersey
from fenics_triad.model.parameters import Parameters

PAIRS = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]


def _rotate_voigt(C_local, R):
    """Global 6 x 6 (tensorial-shear input) of a local stiffness, by 4th-order rotation."""
    C4 = np.zeros((3, 3, 3, 3))
    Cv = C_local.voigt()
    for I, (i, j) in enumerate(PAIRS):
        for J, (k, l) in enumerate(PAIRS):
            # Voigt with engineering shear: C4_ijkl = Cv[I, J] (the 2 of 2 eps_kl is in Cv)
            for a, b in {(i, j), (j, i)}:
                for c, d in {(k, l), (l, k)}:
                    C4[a, b, c, d] = Cv[I, J]
    G = np.einsum("ai,bj,ck,dl,ijkl->abcd", R.T, R.T, R.T, R.T, C4)
    out = np.zeros((6, 6))
    for I, (a, b) in enumerate(PAIRS):
        for J, (c, d) in enumerate(PAIRS):
            out[I, J] = G[a, b, c, d] * (1 if c == d else 2)
    return out


def test_small_strain_limit_equals_mixture():
    p = Parameters()
    t = plain_jersey()
    Cyar, Cgeo = transversely_isotropic(p.yarn), transversely_isotropic(p.yarn_geometric)
    # independent: phi_m C_mat + phi_y sum w R^T C R (alpha = 0 below eps_sw)
    E, nu = p.matrix.E, p.matrix.nu
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    Cm = np.zeros((6, 6))
    Cm[:3, :3] = lam
    Cm[range(3), range(3)] += 2 * mu
    Cm[range(3, 6), range(3, 6)] = 2 * mu  # acting on tensorial shear
    Cy = sum(w * _rotate_voigt(Cgeo if g else Cyar, R)
             for w, g, R in zip(t.weights, t.geometric, t.frames))
    expected = p.volume_fraction.matrix * Cm + p.volume_fraction.yarn * Cy
    got = np.zeros((6, 6))
    h = 1e-6
    for J, (k, l) in enumerate(PAIRS):
        H = np.zeros((3, 3))
        H[k, l] = H[l, k] = h
        s = mp.evaluate(H[None], triads=t, params=p, effects=Effects(), plane=False).stress[0]
        got[:, J] = [s[a, b] / h for a, b in PAIRS]
    np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-8 * np.abs(expected).max())


def test_geometric_switch_stiffens_above_eps_sw():
    # a single yarn triad along x with a geometric stage: eq. (10) at eps_N = 2 eps_sw gives
    # alpha = 1/2, so sigma_N is the mean of the two stages' stresses
    from fenics_triad.model.knit import from_directions

    p = Parameters().to_dict()
    p["volume_fraction"] = {"matrix": 0.0, "yarn": 1.0}
    t = from_directions([[1, 0, 0]], [1.0], [True])
    e = 2 * Parameters().yarn_geometric.eps_sw
    H = np.zeros((1, 3, 3))
    H[0, 0, 0] = e
    s = mp.evaluate(H, triads=t, params=p, effects=Effects(False, False, False, True),
                    plane=False).stress[0, 0, 0]
    Cy = transversely_isotropic(Parameters().yarn).normal[0, 0]
    Cg = transversely_isotropic(Parameters().yarn_geometric).normal[0, 0]
    np.testing.assert_allclose(s, 0.5 * (Cy + Cg) * e, rtol=1e-12)


def test_in_plane_triads_see_no_thickness_strain():
    """triad_thickness_strain "zero" (2D): the triads' stress and damage drive at an H with
    H_33 are the iso-strain model's at H_33 = 0, in-plane block, while the matrix keeps
    H_33; and T is still the derivative of the secant energy 1/2 T : H (no damage, no
    geometric stage), its 33 entry the matrix's alone (finite differences)."""
    import ufl
    from ufl_eval import constant, evaluate

    from fenics_triad.model.constitutive import TriadComposite

    eff = Effects(geometric_stage=False)
    iso = TriadComposite(effects=eff)
    flat = TriadComposite(effects=eff, triad_thickness_strain="zero")
    H = np.array([[0.03, 0.01, 0.0], [0.01, 0.05, 0.0], [0.0, 0.0, -0.04]])
    H0 = H.copy()
    H0[2, 2] = 0.0
    Hc, H0c = constant(H), constant(H0)
    s_flat = evaluate(flat.yarn_stress(Hc))
    s_iso = evaluate(iso.yarn_stress(H0c))
    block = np.zeros((3, 3))
    block[:2, :2] = s_iso[:2, :2]
    np.testing.assert_allclose(s_flat, block, rtol=1e-12, atol=1e-9)
    assert abs(s_iso[2, 2]) > 1e-3 * np.abs(s_iso).max()  # a 33 entry was taken out
    drive = [evaluate(ufl.as_vector(m.driving_strains(c))) for m, c in ((flat, Hc), (iso, H0c))]
    np.testing.assert_allclose(drive[0][1:], drive[1][1:], rtol=1e-12)  # the triads'
    np.testing.assert_allclose(evaluate(flat.matrix_stress(Hc)),
                               evaluate(iso.matrix_stress(Hc)), rtol=1e-12)
    psi = ufl.variable(Hc)
    energy = 0.5 * ufl.inner(flat.stress(psi), psi)
    T = evaluate(flat.stress(Hc))
    dpsi = evaluate(ufl.diff(energy, psi))
    dpsi = 0.5 * (dpsi + dpsi.T)  # along symmetric H: the stress is written on its 6 entries
    np.testing.assert_allclose(dpsi, T, rtol=1e-9, atol=1e-9 * np.abs(T).max())
    phi_m = flat.params.volume_fraction.matrix
    assert T[2, 2] == pytest.approx(phi_m * evaluate(flat.matrix_stress(Hc))[2, 2], rel=1e-12)


@pytest.mark.parametrize("scale", [0.05, 0.4])  # geometric triads below / past eps_sw
def test_triad_stress_is_the_frame_by_frame_law(scale):
    """Each triad's stress in global axes (one numeric stiffness per stage) equals eqs.
    (4)-(11) written out in its own frame: the projections eps' = (n.H.n, ..., n.H.l),
    the switch alpha of eq. (10) from eps_N, sigma' = C' eps', rotated back."""
    from ufl_eval import constant, evaluate

    from fenics_triad.model.constitutive import TriadComposite

    model = TriadComposite(plane=False)
    p = model.params
    Cy, Cg = transversely_isotropic(p.yarn), transversely_isotropic(p.yarn_geometric)
    rng = np.random.default_rng(7)
    A = rng.uniform(-1, 1, (3, 3))
    H = scale * (A + A.T) / 2 + scale * np.eye(3)
    t = model.triads
    switched = 0
    for k in range(len(t)):
        n, m, l = t.n[k], t.m[k], t.l[k]
        e = [n @ H @ n, m @ H @ m, l @ H @ l, n @ H @ m, m @ H @ l, n @ H @ l]

        def local(C, e=e):
            s = list(C.normal @ e[:3])
            return s + [2 * C.G_12 * e[3], 2 * C.G_23 * e[4], 2 * C.G_12 * e[5]]
        s = local(Cy)
        if t.geometric[k]:
            sw = p.yarn_geometric.eps_sw
            alpha = 0.0 if e[0] < sw else 1 - sw / e[0]
            switched += alpha > 0
            s = [(1 - alpha) * g + alpha * y for g, y in zip(local(Cg), s)]
        o = np.outer
        expected = (s[0] * o(n, n) + s[1] * o(m, m) + s[2] * o(l, l)
                    + s[3] * (o(n, m) + o(m, n)) + s[4] * (o(m, l) + o(l, m))
                    + s[5] * (o(n, l) + o(l, n)))
        got = evaluate(model.triad_stress(constant(H), k))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    assert (switched > 0) == (scale > p.yarn_geometric.eps_sw)
