"""How much a curve's cost depends on its path: one scene and one set of settings under
dissipation control at nearby sigma_xx.

    python benchmarks/path_spread.py [--quick] [--scene FILE] [--sigma-xx PA,PA,...]

Runs the scene (default the reference one; ``--quick``: the quick scene) under
dissipation control as ``curve_cost.py`` does, once per sigma_xx (default 0, 100, 200,
300 and 384 kPa), and prints one JSON object as its last stdout line: per case the
figures of ``curve_cost.py`` (completed, n_steps, n_newton, ..., P_max_N, G_f_J_m2),
and the spread of n_newton (min, max, max/min). Where a step lands against the cells'
ruptures decides which steps fail and are cut, and that changes from case to case: a
difference in n_newton between two single runs says little until it exceeds this
spread.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from mpi4py import MPI

from curve_cost import DISSIPATION, KEYS, ROOT

from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick scene")
    ap.add_argument("--scene", default=None, help="another scene file")
    ap.add_argument("--sigma-xx", default="0,100e3,200e3,300e3,384e3", metavar="PA,PA,...",
                    help="the cases (Pa)")
    a = ap.parse_args(argv)
    scene_file = a.scene or str(ROOT / "demos" / ("gap_test_quick.toml" if a.quick
                                                  else "gap_test.toml"))
    comm = MPI.COMM_WORLD
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(comm.bcast(tmp, root=0))
        for k, v in enumerate(float(x) for x in a.sigma_xx.split(",")):
            over = [*DISSIPATION, f"loading.sigma_xx={v!r}"]
            s = run_scene(load_scene(scene_file, over), root / str(k), comm)
            cases.append(dict(sigma_xx_Pa=v, **{key: s[key] for key in KEYS}))
        comm.Barrier()
    its = [c["n_newton"] for c in cases]
    if comm.rank == 0:
        print(json.dumps(dict(scene=scene_file, cases=cases,
                              n_newton_min=min(its), n_newton_max=max(its),
                              n_newton_ratio=max(its) / min(its), run=run_info(comm))))


if __name__ == "__main__":
    main()
