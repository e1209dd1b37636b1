import numpy as np
import pytest

from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects
from fenics_triad.model.knit import from_centreline, plain_jersey


def test_plain_jersey_triads():
    t = plain_jersey()
    assert len(t) == 16
    R = t.frames
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)  # right-handed
    assert t.weights.sum() == pytest.approx(1.0, abs=1e-14)
    expected = np.ones(16, bool)
    expected[[0, 4, 8, 12]] = False  # triads 1, 5, 9, 13 have no geometric stage
    np.testing.assert_array_equal(t.geometric, expected)
    # the stitch is symmetric about y = 0: triads k and 16-k+2 mirror
    np.testing.assert_allclose(t.n[1:8, 1], -t.n[9:16, 1], atol=1e-12)
    np.testing.assert_allclose(t.weights[1:8], t.weights[9:16], rtol=1e-12)


def test_weights_are_segment_lengths():
    # a helix has constant speed: all weights equal; a stretched circle does not
    t = from_centreline(lambda s: np.array([np.cos(s), np.sin(s), 0.3 * s]), count=8)
    np.testing.assert_allclose(t.weights, 1 / 8, rtol=1e-10)
    e = from_centreline(lambda s: np.array([2 * np.cos(s), np.sin(s), 0 * s]), count=4)
    # at t = 0 the ellipse moves at speed 1, at t = pi/2 at speed 2
    assert e.weights[1] > e.weights[0]
    np.testing.assert_allclose(e.n[0], [0, 1, 0], atol=1e-8)


def test_scaling_changes_directions():
    a, b = plain_jersey(4e-3, 2.865e-3), plain_jersey(4e-3, 6e-3)
    assert np.abs(b.n[:, 1]).mean() > np.abs(a.n[:, 1]).mean()


def test_rotating_strain_and_triads_rotates_stress():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    Q, _ = np.linalg.qr(A)
    Q *= np.sign(np.linalg.det(Q))
    E = rng.normal(scale=0.05, size=(3, 3))
    E = 0.5 * (E + E.T)
    E[0, 0] += 0.3  # beyond eps_sw for some triads: the switch is active too
    t = plain_jersey()
    s = mp.evaluate(E[None], triads=t, plane=False, effects=Effects())
    sr = mp.evaluate((Q @ E @ Q.T)[None], triads=t.rotated(Q), plane=False, effects=Effects())
    np.testing.assert_allclose(sr.stress[0], Q @ s.stress[0] @ Q.T,
                               atol=1e-9 * np.abs(s.stress).max())
    assert np.abs(s.stress).max() > 1e4
