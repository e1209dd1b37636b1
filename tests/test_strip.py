"""The strip: patch test against the material point, and a snap-back plain Newton misses."""

import dataclasses

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from fenics_triad import compat
from fenics_triad.fem.strip import Strip
from fenics_triad.model import damage as dmg
from fenics_triad.model.constitutive import Effects, TriadComposite
from fenics_triad.model.knit import from_directions
from fenics_triad.model.material_point import uniaxial_stress_path
from fenics_triad.model.parameters import Parameters, VolumeFraction


def test_patch_uniform_stretch_is_the_material_point():
    """An intact strip in Hencky strain carries the material point's uniaxial stress."""
    st = Strip(TriadComposite(plane=True), measure="hencky", nx=2, ny=4)
    L = st.length
    path = st.follow(list(np.linspace(0, 0.17, 7)[1:] * L))  # through eps_sw = 0.12
    assert path.converged, path.reason
    lam = np.array(path.displacement)
    H = np.log(1 + lam / L)
    mp, _ = uniaxial_stress_path(H, axis=1, plane=True)
    P_yy = mp.stress[:, 1, 1] / (1 + lam / L)  # first Piola from T, uniaxial stretch
    assert np.array(path.force) / st.width == pytest.approx(P_yy, rel=1e-8)
    st.destroy()


def _bar_model(G_12=2.75e9):
    """One yarn along y, no matrix, no Poisson coupling: the strip is exactly 1D.

    The band's two triangles can soften unequally (the crack then localises in one of
    them, a bifurcation that round-off picks); a stiff shear modulus in a narrow strip
    makes that mode cost more than the softening releases, so the 1D path is the path.
    """
    p = Parameters()
    p = dataclasses.replace(
        p, volume_fraction=VolumeFraction(0.0, 1.0),
        yarn=dataclasses.replace(p.yarn, nu_12=0.0, nu_23=0.0, G_12=G_12))
    triads = from_directions([[0.0, 1.0, 0.0]], [1.0])
    return TriadComposite(p, triads, Effects(False, True, False, False), plane=True)


def _bar_stress(eps, law, E):
    """Eq. (19) on a monotonic path, sigma = E (1 - omega_N) eps (independent of the UFL)."""
    es = np.maximum(eps, law.eps_N0)
    w = np.where(eps <= law.eps_N0, 0.0, np.where(
        eps < law.eps_N1, (1 + law.R_drop) * (1 - law.eps_N0 / es),
        1 - law.R_1 / es * np.exp(-law.R_2 * (es - law.eps_N0) ** law.q)))
    return E * (1 - w) * eps


@pytest.fixture
def bar():
    model = _bar_model()
    law = model.params.yarn_axial_damage
    L, ny = 0.05, 9
    h = L / ny
    band = (4 * h, 5 * h)  # the middle row of cells
    yield model, law, L, h, band


def test_crack_opening_control_passes_the_snap_back(bar):
    """R_drop = 9.25 over 1% strain in a band 1/9 of the bar: the path turns back."""
    model, law, L, h, band = bar
    st = Strip(model, width=2e-3, length=L, nx=1, ny=9, band=band,
               kappa0=[law.eps_N0 + 1e-4])
    E = model.params.yarn.E_N
    # band strain through stage 2 (0.40 -> 0.41) and into stage 3, in small steps
    eps_b = np.concatenate([np.linspace(0.02, 0.40, 20), np.linspace(0.4005, 0.43, 60)])
    path = st.follow(list(eps_b * h), mode="opening")
    assert path.converged, path.reason
    P = np.array(path.force) / st.width
    lam = np.array(path.displacement)
    exact = _bar_stress(eps_b, law, E)
    # every state on the exact path: the band's law, the rest elastic at the same stress
    assert np.max(np.abs(P - exact)) < 0.02 * exact.max()
    lam_exact = eps_b * h + (L - h) * exact / E
    assert np.max(np.abs(lam - lam_exact)) < 0.02 * lam_exact.max()
    i_peak = int(np.argmax(P))
    assert lam[i_peak:].min() < 0.8 * lam[i_peak]  # the grip came back: a snap-back
    # energy balance through the snap-back: grip work = stored + dissipated (0.5%)
    W, S, D = (np.array(x) for x in (path.external_work, path.stored_energy, path.dissipated))
    assert D[-1] > 0.05 * W[-1]  # damage dissipated a real share
    assert np.max(np.abs(W - S - D)) < 5e-3 * W.max()
    st.destroy()

    # plain Newton (implicit damage, grip control) on the same bar cannot follow it: past
    # the peak it fails, jumps, or finds another branch (every row softening alike,
    # which grip control can follow), not the band's localised path
    plain = Strip(model, width=2e-3, length=L, nx=1, ny=9, band=band, kappa0=[law.eps_N0 + 1e-4],
                  scheme="implicit", max_iterations=25)
    targets = list(np.linspace(0.02, 1.2, 60) * lam[i_peak])
    pp = plain.follow(targets, mode="grip")
    Pp = np.array(pp.force) / st.width
    lam_p = np.array(pp.displacement)
    past = lam_p > lam[i_peak] * 1.0001
    jumped = past.any() and Pp[past].max() < 0.5 * P[i_peak]
    e_p = np.array(pp.opening) / h
    localised = lam_p - (e_p * h + (L - h) * Pp / E)  # zero on the band's path
    off_path = past.any() and np.abs(localised[past]).max() > 0.05 * lam[i_peak]
    assert not pp.converged or jumped or off_path
    plain.destroy()


def test_reaction_by_residual_action_is_the_traction_integral():
    """The grip force from R . g equals int P n . e_y ds over the grip (Hencky, stretched).

    No damage here: history lives at the cells' quadrature points, which a facet
    integral cannot read.
    """
    st = Strip(TriadComposite(effects=Effects(False, False, False, True), plane=True),
               measure="hencky", nx=3, ny=5)
    path = st.follow([0.05 * st.length, 0.15 * st.length])
    assert path.converged, path.reason
    msh, p = st.mesh, st.problem
    top = dmesh.locate_entities_boundary(msh, 1, lambda x: np.isclose(x[1], st.length))
    tags = dmesh.meshtags(msh, 1, top, np.full(len(top), 1, dtype=np.int32))
    ds = ufl.Measure("ds", domain=msh, subdomain_data=tags, metadata={"quadrature_degree": 2})
    n = ufl.FacetNormal(msh)
    P = p.first_piola()
    t_y = P[1, 0] * n[0] + P[1, 1] * n[1]
    traction = msh.comm.allreduce(fem.assemble_scalar(compat.form(t_y * ds(1))), op=MPI.SUM)
    assert path.force[-1] > 1e3
    assert traction == pytest.approx(path.force[-1], rel=1e-9)
    st.destroy()


@pytest.mark.parametrize("scheme", ["staggered", "implex"])
def test_staggered_steps_are_the_implicit_solution(bar, scheme):
    """The snap-back bar again: each staggered step is the implicit solution, the exact
    path to the passes' tolerance, where IMPL-EX's damage, extrapolated from the last two
    steps, lags the band strain by about one step's increment."""
    model, law, L, h, band = bar
    st = Strip(model, width=2e-3, length=L, nx=1, ny=9, band=band, scheme=scheme,
               kappa0=[law.eps_N0 + 1e-4])
    E = model.params.yarn.E_N
    # growing steps, so that the extrapolation is never exact
    eps_b = np.concatenate([np.linspace(0.02, 0.40, 10), 0.40 + np.geomspace(5e-4, 0.03, 30)])
    path = st.follow(list(eps_b * h), mode="opening", stagger_tolerance=1e-10)
    assert path.converged, path.reason
    k = np.maximum(eps_b, law.eps_N0 + 1e-4)  # the band's history, its initial value too
    exact = _bar_stress(k, law, E) * eps_b / k
    err = np.max(np.abs(np.array(path.force) / st.width - exact)) / exact.max()
    if scheme == "staggered":
        assert err < 1e-6
        assert max(path.iterations) >= 2  # a pass was needed
        W, S, D = (np.array(x) for x in (path.external_work, path.stored_energy,
                                         path.dissipated))
        assert np.max(np.abs(W - S - D)) < 5e-3 * W.max()
    else:
        assert err > 1e-3
    st.destroy()


@pytest.mark.parametrize("measure", ["small", "hencky"])
def test_crack_band_keeps_the_bar_s_fracture_energy(measure):
    """A bar of one geometric triad (eq. 10's stage on, the one the yarns of the knit's
    loops have) with a weak row, pulled apart: the grip's work per cross-section is
    h_ref x the calibrated law's whole energy int (1 - omega) E s(eps) d eps (numpy), for
    a row of h_ref/2 and of h_ref/4 (the total band; at finite strain posed on the
    opening, where the same integral is int P d lambda). The uniaxial case where the crack
    band must hold exactly: only the path's discretisation separates the two."""
    base = _bar_model()
    p = dataclasses.replace(base.params, yarn_geometric=dataclasses.replace(
        base.params.yarn_geometric, nu_12=0.0, nu_23=0.0))
    model = TriadComposite(p, from_directions([[0.0, 1.0, 0.0]], [1.0], [True]),
                           Effects(False, True, False, True), plane=True,
                           band_axis="opening")
    law, stage, E = p.yarn_axial_damage, model.geometric_stage(0), p.yarn.E_N
    # eq. (10) and (19) written out: alpha mixes the geometric and the yarn stiffness
    e = np.linspace(0.0, law.eps_N0 + 0.3, 300001)
    alpha = np.where(e < p.yarn_geometric.eps_sw, 0.0, 1 - p.yarn_geometric.eps_sw
                     / np.maximum(e, p.yarn_geometric.eps_sw))
    sigma = _bar_stress(e, law, E) * ((1 - alpha) * stage.k + alpha)
    h_ref, L = 10e-3, 0.045
    expected = h_ref * np.sum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(e))  # J/m^2
    for ny in (9, 18):  # rows of h_ref/2, h_ref/4
        h = L / ny
        row = (ny // 2 * h, (ny // 2 + 1) * h)
        st = Strip(model, width=2e-3, length=L, nx=1, ny=ny, band=row, measure=measure,
                   scheme="staggered", kappa0=[law.eps_N0 + 1e-4], h_ref=h_ref)
        # the row's stretch to the band law's end: lambda~ - 1 from the onset over rho
        rho = float(dmg.band_stretch(h / h_ref, dmg._beta(law, stage)))
        lam0 = 1 + law.eps_N0 if measure == "small" else np.exp(law.eps_N0)
        lam_end = 1 + (lam0 - 1) + 0.3 / rho * (lam0 if measure == "hencky" else 1)
        openings = np.concatenate([np.linspace(0.02, lam0 - 1, 20),
                                   lam0 - 1 + np.geomspace(1e-4, lam_end - lam0, 120)]) * h
        path = st.follow(list(openings), mode="opening", stagger_tolerance=1e-6)
        assert path.converged, path.reason
        force = np.array(path.force)
        assert abs(force[-1]) < 1e-3 * force.max()  # separated: nothing stored is left
        assert path.external_work[-1] / st.width == pytest.approx(expected, rel=0.01), ny
        st.destroy()
