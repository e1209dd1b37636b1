"""Cold JIT time and form size per effect set (each on an empty cache).

    python benchmarks/jit_cost.py [SCENE] [--only NAME ...]

Prints one JSON object: for each effect set (and the full model under dissipation
control, whose forms path following adds) the seconds to build the problem's forms and
Expressions on a cold cache, the UFL node count of the residual integrand, and the
length of the history vector (0: no Quadrature history at all).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from mpi4py import MPI

from ufl.corealg.traversal import unique_pre_traversal

from fenics_triad import compat
from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest

ROOT = Path(__file__).resolve().parents[1]
_OFF = "=false"
SETS = {
    "elastic (geometric stage only)": ["model.matrix_damage" + _OFF,
                                       "model.yarn_axial_damage" + _OFF,
                                       "model.yarn_transverse_damage" + _OFF],
    "matrix damage": ["model.yarn_axial_damage" + _OFF, "model.yarn_transverse_damage" + _OFF],
    "yarn axial damage": ["model.matrix_damage" + _OFF, "model.yarn_transverse_damage" + _OFF],
    "full model": [],
    # the forms of path following: damage derived at every iterate, the release and its
    # gradient, each on the split into active and frozen cells (the reference scene's keys)
    "full model, dissipation control": ["solver.scheme=implicit", "solver.control=dissipation"],
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default=str(ROOT / "demos" / "gap_test_quick.toml"))
    ap.add_argument("--only", action="append", choices=list(SETS), metavar="NAME",
                    help="measure this effect set only (repeatable); one of: "
                    + ", ".join(repr(k) for k in SETS))
    a = ap.parse_args(sys.argv[1:] if argv is None else argv)
    scene_file = a.scene
    comm = MPI.COMM_WORLD
    out = {}
    for name, over in SETS.items():
        if a.only and name not in a.only:
            continue
        with tempfile.TemporaryDirectory() as cache:
            compat.JIT_OPTIONS["cache_dir"] = comm.bcast(cache, root=0)
            t0 = time.perf_counter()
            gap_test = GapTest(load_scene(scene_file, over), comm)
            cold = time.perf_counter() - t0
            integrand = gap_test.problem.R_internal.integrals()[0].integrand()
            nodes = sum(1 for _ in unique_pre_traversal(integrand))
            out[name] = dict(cold_jit_s=cold, jit_forms_s=gap_test.jit_s, residual_ufl_nodes=nodes,
                             n_history=gap_test.model.n_history)
            gap_test.solver.destroy()
            # the first rank removes the cache: not while another still reads from it
            comm.Barrier()
    if comm.rank == 0:
        print(json.dumps(dict(scene=scene_file, effect_sets=out, run=run_info(comm)), indent=1))


if __name__ == "__main__":
    main()
