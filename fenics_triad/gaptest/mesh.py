"""Mesh of the gap-test specimen: gmsh geometry, crack-band refinement, physical groups.

The full centre-notched specimen, x in [-W/2, W/2], y in [-L/2, L/2], with a slot of
length C0 and width w_n along x at its centre. Cells have size ``band_size`` in the band
``|y| < band_height/2`` and grade to ``far_size`` outside it. In the band the two ligaments
(from one cell beyond the notch tips to the sides) are structured: rows of right
triangles, with one row of height ``band_size`` centred on the crack line y = 0, so a
straight crack localises in a band of exactly that width whatever the refinement. Their
length along x is ``band_size`` too, unless ``band_cell_length`` sets it apart (to refine
the ligament at a fixed crack-band width). The
rest (around the slot, and outside the band) is unstructured. Facet tags are the
constants below; the clip edges (LEFT, RIGHT) carry the sigma_xx traction, SIDE_FREE is
the rest of the sides.

A 3D specimen is this sheet extruded through its thickness H0 (z in [0, H0]) in
``thickness_layers`` layers of prisms, each cut into three tetrahedra, or, with its
mid-plane held (``model.out_of_plane`` "symmetric"), its half z in [0, H0/2] in half as
many layers: its side faces carry the tags of the edges they come from, and the two
faces z = const are FACES.
"""

from __future__ import annotations

from pathlib import Path

from mpi4py import MPI

from .. import compat
from ..errors import InputError
from .scene import Scene, meshed_thickness

__all__ = ["BOTTOM", "FACES", "LEFT", "NOTCH", "RIGHT", "SIDE_FREE", "SYMMETRY", "TOP",
           "band_levels",
           "build_gap_test_model", "check_mesh_file", "gap_test_mesh"]

BOTTOM, TOP, LEFT, RIGHT, NOTCH, SIDE_FREE, FACES, SYMMETRY = 1, 2, 3, 4, 5, 6, 7, 8


def _side_levels(L, clip_extent, clip_gap, gauge):
    """y break points of one side, bottom to top: grips, clip ends, ligament-end gauges.

    The clips cover ``clip_gap/2 <= |y| <= clip_extent * L/2`` (L/2 = half the gauge height);
    points at y = +-gauge are the ligament-end opening gauges.
    """
    e, gp = clip_extent * L, clip_gap / 2
    return sorted({-L, -e, -gauge, gauge, e, L} | ({-gp, gp} if gp > 0 else set()))


def band_levels(band_size, band_height, side_levels=()):
    """Row boundaries of the structured band, bottom to top.

    A central row ``|y| <= band_size/2`` on the crack line, then rows of about band_size to
    ``|y| = band_height/2``, through the side break points inside the band (clip ends).
    """
    s, b = band_size, band_height / 2
    inner = sorted({abs(y) for y in side_levels if s / 2 < abs(y) < b * (1 - 1e-12)})
    up = [s / 2, *inner, b]
    return [-y for y in reversed(up)] + up


def build_gap_test_model(width=0.05, height=0.05, notch_length=0.016, notch_width=0.5e-3,
                         far_size=4e-3, band_size=1e-3, band_height=8e-3, clip_extent=1.0,
                         clip_gap=0.0, band_cell_length=0.0, notch_size=0.0,
                         thickness=0.0, layers=0, half=False):
    """Build the specimen in the current gmsh model and mesh it: 2D (triangles), or with
    ``layers`` > 0 extruded to a ``thickness`` in that many layers (tetrahedra);
    ``half``: its right half x >= 0 only, the cut x = 0 tagged SYMMETRY.

    The band's cells are ``band_size`` high and ``band_cell_length`` long along x
    (0 = ``band_size``): the crack band's width and the ligament's resolution apart.
    The unstructured cells around the slot have size ``notch_size`` (0 = the smaller of
    the two), which sets how the slot's corners at the notch tips are resolved.
    """
    import gmsh

    geo = gmsh.model.geo
    W, L, c, w = width / 2, height / 2, notch_length / 2, notch_width / 2
    s, b = band_size, band_height / 2
    a = band_cell_length or s
    x0 = c + s  # the structured ligaments start one cell beyond the notch tips
    sides = _side_levels(L, clip_extent, clip_gap, b)
    rows = band_levels(s, band_height, sides)
    ys = sorted(set(sides) | set(rows))
    points, lines = {}, {}

    def point(x, y):
        key = (round(x, 12), round(y, 12))
        if key not in points:
            points[key] = geo.addPoint(x, y, 0)
        return points[key]

    def line(p, q):  # p, q: (x, y); one curve per pair, reversed as a negative tag
        a, z = point(*p), point(*q)
        if (z, a) in lines:
            return -lines[(z, a)]
        if (a, z) not in lines:
            lines[(a, z)] = geo.addLine(a, z)
        return lines[(a, z)]

    def chain(xy):  # the lines through a list of points
        return [line(p, q) for p, q in zip(xy, xy[1:])]

    def divisions(length, size):
        return max(1, round(length / size))

    surfaces, structured = [], []
    signs = (1,) if half else (1, -1)
    for sign in signs:  # the right and the left ligament
        for y_lo, y_hi in zip(rows, rows[1:]):
            corners = [(sign * x0, y_lo), (sign * W, y_lo), (sign * W, y_hi), (sign * x0, y_hi)]
            loop = chain(corners + corners[:1])
            for k, ln in enumerate(loop):  # horizontal, vertical, horizontal, vertical
                n = divisions(W - x0, a) if k % 2 == 0 else divisions(y_hi - y_lo, s)
                geo.mesh.setTransfiniteCurve(abs(ln), n + 1)
            surf = geo.addPlaneSurface([geo.addCurveLoop(loop)])
            structured.append((surf, [point(*p) for p in corners]))
    # the slot, with points at x = 0 on both faces: the crack-opening gauge
    right = [(x0, y) for y in rows[1:]]
    if half:  # the half slot opens onto the cut x = 0
        notch = chain([(0, w), (c, w), (c, -w), (0, -w)])
        core = [(0, -b), (x0, -b)] + right + [(0, b), (0, w), (c, w), (c, -w), (0, -w),
                                              (0, -b)]
        surfaces.append(geo.addPlaneSurface([geo.addCurveLoop(chain(core))]))
    else:
        slot = [(-c, -w), (0, -w), (c, -w), (c, w), (0, w), (-c, w)]
        notch = chain(slot + slot[:1])
        core = ([(-x0, -b), (x0, -b)] + right + [(-x0, b)]
                + [(-x0, y) for y in reversed(rows[:-1])])
        surfaces.append(geo.addPlaneSurface([geo.addCurveLoop(chain(core)),
                                             geo.addCurveLoop(notch)]))
    for sign in (1, -1):  # the parts outside the band, above and below it
        ly = [y for y in ys if sign * y >= b * (1 - 1e-12)][::sign]
        if half:
            loop = [(0, sign * b), (x0, sign * b)] + [(W, y) for y in ly] + \
                [(0, sign * L), (0, sign * b)]
        else:
            edge = [(-W, sign * b), (-x0, sign * b), (x0, sign * b)]
            loop = edge + [(W, y) for y in ly] + [(-W, y) for y in reversed(ly)]  # closed
        surfaces.append(geo.addPlaneSurface([geo.addCurveLoop(chain(loop[::sign]))]))
    for surf, corners in structured:
        geo.mesh.setTransfiniteSurface(surf, "Alternate", corners)
    sheet = surfaces + [sf for sf, _ in structured]
    volumes = []
    if layers:
        out = geo.extrude([(2, sf) for sf in sheet], 0, 0, thickness, numElements=[layers])
        volumes = [tag for dim, tag in out if dim == 3]
    geo.synchronize()
    if layers:
        gmsh.model.addPhysicalGroup(3, volumes, 1)
    else:
        gmsh.model.addPhysicalGroup(2, sheet, 1)
    e, gp = clip_extent * L, clip_gap / 2
    side = {RIGHT: [], LEFT: [], SIDE_FREE: []}
    for y_lo, y_hi in zip(ys, ys[1:]):
        clipped = gp - 1e-15 <= abs(0.5 * (y_lo + y_hi)) <= e + 1e-15
        side[RIGHT if clipped else SIDE_FREE].append(abs(line((W, y_lo), (W, y_hi))))
        if not half:
            side[LEFT if clipped else SIDE_FREE].append(abs(line((-W, y_lo), (-W, y_hi))))
    x_left = 0 if half else -W
    groups = {BOTTOM: [abs(line((x_left, -L), (W, -L)))], TOP: [abs(line((W, L), (x_left, L)))],
              NOTCH: [abs(t) for t in notch], **side}
    if half:
        cut = [(0, -L), (0, -b), (0, -w)], [(0, w), (0, b), (0, L)]
        groups[SYMMETRY] = [abs(t) for part in cut for t in chain(part)]
    if layers:
        groups = _extruded_groups(groups, thickness)
    for tag, tags in groups.items():
        if tags:
            gmsh.model.addPhysicalGroup(2 if layers else 1, tags, tag)
    f = gmsh.model.mesh.field
    box = f.add("Box")
    f.setNumber(box, "VIn", notch_size or min(s, a))
    f.setNumber(box, "VOut", far_size)
    for k, v in (("XMin", -W - 1), ("XMax", W + 1), ("YMin", -b), ("YMax", b),
                 ("Thickness", band_height)):
        f.setNumber(box, k, v)
    f.setAsBackgroundMesh(box)
    for opt in ("MeshSizeExtendFromBoundary", "MeshSizeFromPoints", "MeshSizeFromCurvature"):
        gmsh.option.setNumber(f"Mesh.{opt}", 0)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.mesh.generate(3 if layers else 2)


def _extruded_groups(groups: dict, thickness: float) -> dict:
    """The facet groups of the extruded sheet: each edge's group on the side faces swept
    from its curves (a straight curve and its face share their x-y bounding box), the
    faces at z = 0 and z = thickness as FACES."""
    import gmsh

    def box(dim, tag):
        return tuple(round(v, 9) for v in gmsh.model.getBoundingBox(dim, tag))

    of_curve = {}
    for tag, curves in groups.items():
        for c in curves:
            x0, y0, _, x1, y1, _ = box(1, c)
            of_curve[(x0, y0, x1, y1)] = tag
    out = {tag: [] for tag in [*groups, FACES]}
    boundary = gmsh.model.getBoundary(gmsh.model.getEntities(3), combined=True,
                                      oriented=False)
    for _, face in boundary:
        x0, y0, z0, x1, y1, z1 = box(2, face)
        if z1 - z0 < 1e-3 * thickness:
            out[FACES].append(face)
        elif (x0, y0, x1, y1) in of_curve:
            out[of_curve[(x0, y0, x1, y1)]].append(face)
    return out


def gap_test_mesh(scene: Scene, comm=MPI.COMM_WORLD):
    """Return (mesh, facet_tags) of the scene's specimen: generated, or read from mesh.file."""
    with compat.sigint_kept():  # gmsh's SIGINT handler, on every rank
        return _gap_test_mesh(scene, comm)


def _gap_test_mesh(scene: Scene, comm):
    import gmsh

    g, m = scene.geometry, scene.mesh
    dim = scene.model.dimension
    thickness, layers = meshed_thickness(scene)
    rank = 0
    if comm.rank == rank:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        error = None
        if m.file:
            error = _mesh_file_error(scene)
        else:
            build_gap_test_model(g.width, g.height, g.notch_length, g.notch_width,
                                 m.far_size, m.band_size, m.band_height,
                                 g.clip_extent, g.clip_gap, m.band_cell_length,
                                 m.notch_size, thickness, layers,
                                 half=scene.model.left_right == "symmetric")
    else:
        error = None
    error = comm.bcast(error, root=rank)
    if error:
        if comm.rank == rank:
            gmsh.finalize()
        raise InputError("mesh.file", f"cannot use mesh {m.file}: {error}",
                         scene.source)
    msh, _, facets = compat.model_to_mesh(gmsh.model if comm.rank == rank else None, comm,
                                          rank, gdim=dim)
    if comm.rank == rank:
        gmsh.finalize()
    return msh, facets


def _mesh_file_error(scene: Scene) -> str | None:
    """Load the scene's mesh.file into gmsh (initialised); what is wrong with it, or None."""
    try:
        _open_mesh_file(scene.mesh.file, scene)
    except InputError as ex:
        return ex.expected
    except Exception as ex:  # gmsh raises plain Exception on unreadable files
        return str(ex).splitlines()[0] if str(ex) else type(ex).__name__
    return None


#: The first line of a gmsh mesh file, ASCII or binary (format 2 and 4).
MSH_HEADER = b"$MeshFormat"


def _open_mesh_file(name: str, scene: Scene) -> None:
    """Load a user's mesh into gmsh: a ``.msh`` file (mesh data only, decided by extension
    and by content) with the physical groups of a generated mesh, or InputError.

    gmsh executes a .geo script (and the ``<file>.opt`` script beside any file it opens),
    so the file's bytes are copied to a private directory and opened from there: nothing
    beside the user's file is read."""
    import tempfile

    import gmsh

    from ..datafile import MAX_MESH_BYTES, read_bytes

    if not name.lower().endswith(".msh"):
        raise InputError("mesh.file", "expected a gmsh .msh mesh (data); scripts such as "
                         ".geo are not read")
    data = read_bytes(name, "mesh.file", MAX_MESH_BYTES)
    if not data.lstrip()[:len(MSH_HEADER)] == MSH_HEADER:
        raise InputError("mesh.file", "not a gmsh .msh file (no $MeshFormat header)")
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "mesh.msh"
        copy.write_bytes(data)
        gmsh.open(str(copy))
    if not gmsh.model.getEntities(2):
        raise InputError("mesh.file", "no 2D cells")
    groups = {dim: {tag for _, tag in gmsh.model.getPhysicalGroups(dim)} for dim in (1, 2)}
    needed = {BOTTOM: "BOTTOM (grip)", TOP: "TOP (grip)"}
    if scene.loading.sigma_xx:
        needed.update({LEFT: "LEFT (clips)", RIGHT: "RIGHT (clips)"})
    missing = [f"{tag} {what}" for tag, what in needed.items() if tag not in groups[1]]
    if not groups[2]:
        missing.insert(0, "a 2D physical group (the cells)")
    if missing:
        raise InputError("mesh.file", "missing physical groups: " + ", ".join(missing))


def check_mesh_file(scene: Scene) -> None:
    """Open the scene's mesh.file as :func:`gap_test_mesh` would, check it and close it
    (this process only), or raise InputError naming it."""
    import gmsh

    m = scene.mesh
    with compat.sigint_kept():
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        try:
            error = _mesh_file_error(scene)
        finally:
            gmsh.finalize()
    if error:
        raise InputError("mesh.file", f"cannot use mesh {m.file}: {error}",
                         scene.source)
