"""Mesh of the gap-test specimen: gmsh geometry, crack-band refinement, physical groups.

The full centre-notched specimen, x in [-W/2, W/2], y in [-L/2, L/2], with a slot of
length C0 and width w_n along x at its centre. Element size is ``band_size`` for
|y| < band_height/2 and ``far_size`` elsewhere. Facet tags are the constants below; the
clip edges (LEFT, RIGHT) carry the sigma_xx traction, SIDE_FREE is the rest of the sides.
"""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from . import compat
from .errors import InputError

__all__ = ["BOTTOM", "LEFT", "NOTCH", "RIGHT", "SIDE_FREE", "TOP", "build_gap_test_model",
           "gap_test_mesh"]

BOTTOM, TOP, LEFT, RIGHT, NOTCH, SIDE_FREE = 1, 2, 3, 4, 5, 6


def _side_segments(L, clip_extent, clip_gap, gauge):
    """y break points of one side, bottom to top, and whether each segment is under a clip.

    The clips cover clip_gap/2 <= |y| <= clip_extent * L/2 (L/2 = half the gauge height);
    points at y = +-gauge are the ligament-end opening gauges.
    """
    e, gp = clip_extent * L, clip_gap / 2
    ys = sorted({-L, -e, -gauge, gauge, e, L} | ({-gp, gp} if gp > 0 else set()))
    return ys, [gp - 1e-15 <= abs(0.5 * (a + b)) <= e + 1e-15 for a, b in zip(ys, ys[1:])]


def build_gap_test_model(width=0.05, height=0.05, notch_length=0.016, notch_width=0.5e-3,
                         far_size=4e-3, band_size=1e-3, band_height=8e-3, clip_extent=1.0,
                         clip_gap=0.0):
    """Build the specimen in the current gmsh model (2D, triangles) and mesh it."""
    import gmsh

    geo = gmsh.model.geo
    W, L, c, w = width / 2, height / 2, notch_length / 2, notch_width / 2
    ys, clipped = _side_segments(L, clip_extent, clip_gap, band_height / 2)
    right = [(W, y) for y in ys]
    left = [(-W, y) for y in reversed(ys)]
    po = [geo.addPoint(x, y, 0) for x, y in right + left]
    n = len(po)
    lo = [geo.addLine(po[i], po[(i + 1) % n]) for i in range(n)]
    k = len(ys) - 1  # segments per side
    right_lines, top, left_lines, bottom = lo[:k], lo[k], lo[k + 1:2 * k + 1], lo[2 * k + 1]
    # slot, with points at x = 0 on both faces: the crack-opening gauge
    pn = [geo.addPoint(x, y, 0) for x, y in [(-c, -w), (0, -w), (c, -w), (c, w), (0, w), (-c, w)]]
    ln = [geo.addLine(pn[i], pn[(i + 1) % 6]) for i in range(6)]
    outer, inner = geo.addCurveLoop(lo), geo.addCurveLoop(ln)
    surf = geo.addPlaneSurface([outer, inner])
    geo.synchronize()
    gmsh.model.addPhysicalGroup(2, [surf], 1)
    free = [ln_ for ln_, cl in zip(right_lines, clipped) if not cl]
    free += [ln_ for ln_, cl in zip(left_lines, reversed(clipped)) if not cl]
    groups = [(BOTTOM, [bottom]), (TOP, [top]), (NOTCH, ln),
              (RIGHT, [ln_ for ln_, cl in zip(right_lines, clipped) if cl]),
              (LEFT, [ln_ for ln_, cl in zip(left_lines, reversed(clipped)) if cl])]
    if free:
        groups.append((SIDE_FREE, free))
    for tag, lines in groups:
        gmsh.model.addPhysicalGroup(1, lines, tag)
    f = gmsh.model.mesh.field
    box = f.add("Box")
    f.setNumber(box, "VIn", band_size)
    f.setNumber(box, "VOut", far_size)
    for k, v in (("XMin", -W - 1), ("XMax", W + 1), ("YMin", -band_height / 2),
                 ("YMax", band_height / 2), ("Thickness", band_height)):
        f.setNumber(box, k, v)
    f.setAsBackgroundMesh(box)
    for opt in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
        gmsh.option.setNumber(f"Mesh.{opt}", 0)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.mesh.generate(2)


def gap_test_mesh(scene: dict, comm=MPI.COMM_WORLD):
    """Return (mesh, facet_tags) of the scene's specimen: generated, or read from mesh.file."""
    import gmsh

    g, m = scene["geometry"], scene["mesh"]
    rank = 0
    if comm.rank == rank:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        error = None
        if m["file"]:
            path = Path(m["file"])
            try:
                if not path.is_file():
                    raise OSError("no such file")
                gmsh.open(str(path))
                if not gmsh.model.getEntities(2):
                    raise OSError("no 2D cells")
            except Exception as ex:  # gmsh raises plain Exception on unreadable files
                error = str(ex).splitlines()[0] if str(ex) else type(ex).__name__
        else:
            build_gap_test_model(g["width"], g["height"], g["notch_length"], g["notch_width"],
                                 m["far_size"], m["band_size"], m["band_height"],
                                 g["clip_extent"], g["clip_gap"])
    else:
        error = None
    error = comm.bcast(error, root=rank)
    if error:
        if comm.rank == rank:
            gmsh.finalize()
        raise InputError("mesh.file", f"cannot read mesh {m['file']} ({error})",
                         scene.get("source"))
    msh, _, facets = compat.model_to_mesh(gmsh.model if comm.rank == rank else None, comm,
                                          rank, gdim=2)
    if comm.rank == rank:
        gmsh.finalize()
    return msh, facets
