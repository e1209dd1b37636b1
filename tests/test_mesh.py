"""The generated specimen: areas and boundary lengths, the structured crack row, the band ratio.

Each check sums over the partition, so it runs serially and on 2 ranks.
"""

from mpi4py import MPI

import numpy as np
import pytest
import ufl
from dolfinx import fem

from fenics_triad import compat
from fenics_triad.fem.problem import crack_band_ratio
from fenics_triad.gaptest import mesh as gmesh
from fenics_triad.gaptest.mesh import BOTTOM, LEFT, NOTCH, RIGHT, SIDE_FREE, TOP, gap_test_mesh
from fenics_triad.gaptest.scene import validate_scene

SCENE = {"geometry": {"clip_gap": 8e-3, "clip_extent": 0.6},
         "mesh": {"band_size": 1e-3, "far_size": 5e-3}}


@pytest.fixture(scope="module", params=[0.0, 0.5e-3], ids=["square", "half-length"])
def specimen(request):
    """The specimen with square band cells, and with cells half as long along the crack."""
    data = {**SCENE, "mesh": {**SCENE["mesh"], "band_cell_length": request.param}}
    scene = validate_scene(data)
    msh, facets = gap_test_mesh(scene)
    return scene, msh, facets


def _integral(form):
    return MPI.COMM_WORLD.allreduce(fem.assemble_scalar(compat.form(form)), op=MPI.SUM)


def test_areas_and_boundary_lengths(specimen):
    scene, msh, facets = specimen
    g = scene.geometry
    W, L, c0, wn = g.width, g.height, g.notch_length, g.notch_width
    one = fem.Constant(msh, compat.ScalarType(1.0))
    ds = ufl.Measure("ds", domain=msh, subdomain_data=facets)
    assert _integral(one * ufl.dx(domain=msh)) == pytest.approx(W * L - c0 * wn, rel=1e-12)
    clipped = g.clip_extent * L - g.clip_gap  # per side
    for tag, length in ((BOTTOM, W), (TOP, W), (LEFT, clipped), (RIGHT, clipped),
                        (SIDE_FREE, 2 * (L - clipped)), (NOTCH, 2 * (c0 + wn))):
        assert _integral(one * ds(tag)) == pytest.approx(length, rel=1e-12), tag


def test_the_symmetric_half_is_the_right_half_with_its_cut_tagged():
    """model.left_right "symmetric": x >= 0 only, the area and boundary lengths half
    the whole's (one clip side, half the slot), the cut x = 0 tagged SYMMETRY but for
    the slot's mouth, and the crack row as in the whole."""
    data = {**SCENE, "model": {"left_right": "symmetric"}}
    scene = validate_scene(data)
    msh, facets = gap_test_mesh(scene)
    g, s = scene.geometry, scene.mesh.band_size
    W, L, c0, wn = g.width, g.height, g.notch_length, g.notch_width
    x = msh.geometry.x[:, 0]
    assert MPI.COMM_WORLD.allreduce(float(x.min()), op=MPI.MIN) == pytest.approx(0, abs=1e-14)
    one = fem.Constant(msh, compat.ScalarType(1.0))
    ds = ufl.Measure("ds", domain=msh, subdomain_data=facets)
    assert _integral(one * ufl.dx(domain=msh)) == pytest.approx((W * L - c0 * wn) / 2,
                                                                rel=1e-12)
    clipped = g.clip_extent * L - g.clip_gap
    for tag, length in ((BOTTOM, W / 2), (TOP, W / 2), (LEFT, 0.0), (RIGHT, clipped),
                        (SIDE_FREE, L - clipped), (NOTCH, c0 + wn),
                        (gmesh.SYMMETRY, L - wn)):
        assert _integral(one * ds(tag)) == pytest.approx(length, rel=1e-12, abs=1e-15), tag
    n = msh.topology.index_map(2).size_local
    centre = compat.cell_nodes(msh)[:n].mean(axis=1)
    x0 = c0 / 2 + s
    row = (np.abs(centre[:, 1]) < s / 2) & (centre[:, 0] > x0)
    area = MPI.COMM_WORLD.allreduce(float(row.sum()) * 0.5 * s * s, op=MPI.SUM)
    assert area == pytest.approx((W / 2 - x0) * s, rel=1e-9)


def test_crack_row_is_one_structured_row_of_band_size(specimen):
    """Beyond the notch tips, cells whose centroid lies in |y| < s/2 are exactly one
    row of height s (right triangles with legs s and a, the cell length along the
    crack), across the whole ligament."""
    scene, msh, _ = specimen
    s, W = scene.mesh.band_size, scene.geometry.width
    a = scene.mesh.band_cell_length or s
    x0 = scene.geometry.notch_length / 2 + s  # where the structured ligament starts
    n = msh.topology.index_map(2).size_local
    nodes = compat.cell_nodes(msh)[:n]
    centre = nodes.mean(axis=1)
    row = (np.abs(centre[:, 1]) < s / 2) & (np.abs(centre[:, 0]) > x0)
    dy = np.ptp(nodes[row, :, 1], axis=1)
    dx = np.ptp(nodes[row, :, 0], axis=1)
    assert np.allclose(dy, s, rtol=1e-9) and np.allclose(dx, a, rtol=1e-9)
    area = MPI.COMM_WORLD.allreduce(float(0.5 * (dx * dy).sum()), op=MPI.SUM)
    assert area == pytest.approx(2 * (W / 2 - x0) * s, rel=1e-9)  # the row fills both ligaments


def test_band_ratio_is_the_row_height_over_h_ref(specimen):
    scene, msh, _ = specimen
    s, h_ref = scene.mesh.band_size, scene.geometry.stitch_width
    r, h_band = crack_band_ratio(msh, h_ref, normal_axis=1)
    n = msh.topology.index_map(2).size_local
    centre = compat.cell_nodes(msh)[:n].mean(axis=1)
    row = np.abs(centre[:, 1]) < s / 2
    values = r.x.array[compat.cell_dofs(r.function_space)[:n, 0]]
    assert np.allclose(values[row & (np.abs(centre[:, 0]) > 0.5 * scene.geometry.notch_length
                                     + s)], s / h_ref, rtol=1e-9)
    assert np.all(values <= 1.0) and h_band > s  # far cells exceed h_ref and are capped


@pytest.mark.parametrize("notch_size", [5e-4, 1e-3])
def test_notch_size_sets_the_cells_along_the_slot(notch_size):
    """The slot's faces (2 (C0 + w_n) long) are cut into facets of about notch_size."""
    scene = validate_scene({**SCENE, "mesh": {**SCENE["mesh"], "notch_size": notch_size}})
    msh, facets = gap_test_mesh(scene)
    g = scene.geometry
    n = MPI.COMM_WORLD.allreduce(int(np.sum(facets.values[facets.indices < msh.topology.index_map(
        1).size_local] == NOTCH)), op=MPI.SUM)
    expected = 2 * (g.notch_length + g.notch_width) / notch_size
    assert n == pytest.approx(expected, rel=0.1)  # a corner may take a facet more or less


def test_meshing_keeps_the_sigint_handler_on_every_rank():
    """gmsh sets SIGINT to SIG_DFL (at import in 4.8, in initialize in 4.13) and only the
    meshing rank's finalize restores it: the others would die at Ctrl-C."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    gap_test_mesh(validate_scene(SCENE))
    assert signal.getsignal(signal.SIGINT) is before


@pytest.mark.serial
def test_sigint_kept_undoes_what_gmsh_does():
    """In a fresh process, as on a rank that never finalises gmsh: without the block
    gmsh leaves SIGINT at SIG_DFL (so the check can fail), with it Python's handler."""
    import subprocess
    import sys

    # Python's own handler first: a shell's background job starts with SIGINT ignored
    script = ("import contextlib, signal\nfrom fenics_triad import compat\n"
              "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
              "with ({}):\n    import gmsh\n    gmsh.initialize()\n"
              "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)")
    out = [subprocess.run([sys.executable, "-c", script.format(block)], capture_output=True,
                          text=True, timeout=120).stdout.split()[-1]
           for block in ("contextlib.nullcontext()", "compat.sigint_kept()")]
    assert out == ["False", "True"]
