import numpy as np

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
