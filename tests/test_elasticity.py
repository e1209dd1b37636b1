import numpy as np
import pytest

from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects
from fenics_triad.model.knit import from_directions
from fenics_triad.model.parameters import Parameters

ELASTIC = Effects(False, False, False, False)


def _stiffness(params, triads):
    """6 x 6 stiffness by evaluating the UFL stress on unit strains (tensorial shears)."""
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
    C = np.zeros((6, 6))
    for j, (a, b) in enumerate(pairs):
        E = np.zeros((3, 3))
        E[a, b] = E[b, a] = 1e-4 if a == b else 0.5e-4  # engineering shear 1e-4
        s = mp.evaluate(E[None], triads=triads, params=params, effects=ELASTIC, plane=False)
        C[:, j] = [s.stress[0][p] for p in pairs]
    return C / 1e-4


@pytest.mark.parametrize("n", [[1, 0, 0], [0.3, 0.5, 0.8]])
def test_uniaxial_stress_gives_engineering_constants(n):
    p = Parameters().to_dict()
    p["volume_fraction"] = {"matrix": 0.0, "yarn": 1.0}
    t = from_directions([n], [1.0])
    # express the stiffness in the triad frame: rotate the triad onto x, so the
    # compliance columns are uniaxial stress along n, m, l
    R = t.frames[0]
    C = _stiffness(p, t.rotated(R))
    S = np.linalg.inv(C)
    y = Parameters().yarn
    assert 1 / S[0, 0] == pytest.approx(y.E_N, rel=1e-10)
    assert 1 / S[1, 1] == pytest.approx(y.E_T, rel=1e-10)
    assert -S[0, 1] / S[0, 0] == pytest.approx(y.nu_12, rel=1e-10)
    assert -S[1, 2] / S[1, 1] == pytest.approx(y.nu_23, rel=1e-10)
    assert 1 / S[5, 5] == pytest.approx(y.G_12, rel=1e-10)
    assert 1 / S[3, 3] == pytest.approx(y.E_T / (2 * (1 + y.nu_23)), rel=1e-10)


def test_pdms_isotropic():
    p = Parameters().to_dict()
    p["volume_fraction"] = {"matrix": 1.0, "yarn": 0.0}
    S = np.linalg.inv(_stiffness(p, None))
    assert 1 / S[0, 0] == pytest.approx(1.51e6, rel=1e-10)
    assert -S[0, 1] / S[0, 0] == pytest.approx(0.49, rel=1e-10)
