"""gmsh geometry of the centre-notched gap-test specimen (a script, run by fenics_triad).

    python meshes/gap_test.py out.msh [width height notch_length notch_width far_size
                                       band_size band_height clip_extent clip_gap
                                       band_cell_length notch_size]

(in m; the defaults are ``fenics_triad.gaptest.mesh.build_gap_test_model``'s) writes the mesh
with physical groups: 1 the specimen surface; facets 1 bottom grip, 2 top grip, 3 left
clip, 4 right clip, 5 notch faces, 6 free side ends.
"""

import sys

sys.path.insert(0, __file__.rsplit("/", 2)[0])

from fenics_triad.gaptest.mesh import build_gap_test_model  # noqa: E402

if __name__ == "__main__":
    import gmsh

    out = sys.argv[1] if len(sys.argv) > 1 else "gap_test.msh"
    args = [float(a) for a in sys.argv[2:]]
    gmsh.initialize()
    build_gap_test_model(*args) if args else build_gap_test_model()
    gmsh.write(out)
    gmsh.finalize()
