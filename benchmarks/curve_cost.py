"""What a whole gap-test curve costs under dissipation control, and how accurate it is.

    python benchmarks/curve_cost.py [--quick] [--scene FILE] [--compare] [--out DIR]

Runs the 0 kPa case of the reference scene (``--quick``: the quick scene) under
dissipation control (implicit damage, the band from each law's peak), then again with
the largest release step (solver.release_step) and the iteration target halved, and
prints one JSON object as its last stdout line: the first run's completed, n_steps,
n_newton, n_factorisations, n_unstable_jumps, wall_s, P_max_N, G_f_J_m2, W_J and the
halved run's P_max_N_halved, G_f_J_m2_halved, W_J_halved (their difference is the
method's own error). ``--compare`` adds ``schemes``: the same figures for IMPL-EX alone
and for the staggered scheme under crack-opening control, on the same scene.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from mpi4py import MPI

from fenics_triad.gaptest.output import run_info
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("completed", "stop_reason", "n_steps", "n_newton", "n_factorisations",
        "n_unstable_jumps", "wall_s", "jit_s", "P_max_N", "G_f_J_m2", "W_J", "n_dofs")
DISSIPATION = ['solver.scheme="implicit"', 'solver.control="dissipation"',
               'model.band_start="peak"', "loading.sigma_xx=0.0"]
SCHEMES = {
    "implex": ['solver.scheme="implex"', 'solver.control="crack_opening"',
               'model.band_start="peak"', "loading.sigma_xx=0.0"],
    "staggered": ['solver.scheme="staggered"', 'solver.control="crack_opening"',
                  'model.band_start="peak"', "loading.sigma_xx=0.0"],
}


def _run(scene_file, overrides, out: Path, comm) -> dict:
    s = run_scene(load_scene(scene_file, overrides), out, comm)
    return {k: s[k] for k in KEYS}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the quick scene")
    ap.add_argument("--scene", default=None, help="another scene file")
    ap.add_argument("--compare", action="store_true", help="IMPL-EX and staggered as well")
    ap.add_argument("--out", default=None, help="keep the runs' results here")
    a = ap.parse_args(argv)
    scene_file = a.scene or str(ROOT / "demos" / ("gap_test_quick.toml" if a.quick
                                                  else "gap_test.toml"))
    comm = MPI.COMM_WORLD
    tmp = tempfile.TemporaryDirectory() if a.out is None else None
    root = Path(comm.bcast(a.out or tmp.name, root=0))
    base = load_scene(scene_file, DISSIPATION).solver
    halved = [f"solver.release_step={base.release_step / 2!r}",
              f"solver.target_iterations={max(1, base.target_iterations // 2)}"]
    result = dict(scene=scene_file, **_run(scene_file, DISSIPATION, root / "dissipation", comm))
    h = _run(scene_file, DISSIPATION + halved, root / "dissipation_halved", comm)
    result.update({f"{k}_halved": h[k] for k in ("completed", "n_steps", "n_newton", "wall_s",
                                                 "P_max_N", "G_f_J_m2", "W_J")})
    if a.compare:
        result["schemes"] = {name: _run(scene_file, over, root / name, comm)
                             for name, over in SCHEMES.items()}
    if comm.rank == 0:
        print(json.dumps(dict(result, run=run_info(comm))))
    if tmp is not None:
        comm.Barrier()
        if comm.rank == 0:
            tmp.cleanup()


if __name__ == "__main__":
    main()
