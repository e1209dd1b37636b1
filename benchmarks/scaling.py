"""Cost per Newton iteration of the full model from about 5k to 300k dofs.

    python benchmarks/scaling.py [--sizes 2e-3,1e-3,6e-4,4e-4,2.8e-4,2e-4] [--iterations N]
    mpirun -n 2 python benchmarks/scaling.py --sizes 4e-4     # 1 vs 2 ranks at >= 50k dofs

The reference specimen meshed uniformly at each element size h (band and far field).
Prints one JSON object: dofs, seconds per iteration (assembly + MUMPS factorise and
solve, as in iteration_cost.py) for each h, and the growth exponent p of t ~ dofs^p
fitted over the sizes (p = 1: linear).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np

from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    from iteration_cost import time_iterations

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2e-3,1e-3,6e-4,4e-4,2.8e-4,2e-4")
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--scene", default=str(ROOT / "demos" / "gap_test.toml"))
    a = ap.parse_args(argv)
    comm = MPI.COMM_WORLD
    rows = []
    for h in (float(v) for v in a.sizes.split(",")):
        t0 = time.perf_counter()
        gap_test = GapTest(load_scene(a.scene, [f"mesh.far_size={h}", f"mesh.band_size={h}",
                                          f"mesh.band_cell_length={h}", "mesh.notch_size=0"]), comm)
        setup = time.perf_counter() - t0
        p = gap_test.problem
        ph = time_iterations(p.w, p.residual, p.jacobian, a.iterations, phases=True)
        t = ph["total_s"]
        rows.append(dict(h_m=h, n_dofs=gap_test.n_dofs, seconds_per_iteration=t, phases=ph,
                         setup_s=setup))
        gap_test.solver.destroy()
        if comm.rank == 0:
            print(f"# h = {h:g} m: {gap_test.n_dofs} dofs, {t:.3f} s per iteration", flush=True)
    exponent = None
    if len(rows) > 1:
        d = np.log([r["n_dofs"] for r in rows])
        s = np.log([r["seconds_per_iteration"] for r in rows])
        exponent = float(np.polyfit(d, s, 1)[0])
    if comm.rank == 0:
        print(json.dumps(dict(ranks=comm.size, sizes=rows, growth_exponent=exponent,
                         run=run_info(comm))))


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
