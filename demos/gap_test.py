# # The tensile gap test through the Python API
#
# A centre-notched sheet of PDMS-cotton knit is pulled open in y while a constant
# crack-parallel tension sigma_xx hangs on its sides (the paper's tensile gap test).
# This demo does what `fenics-triad sweep` does, in a few lines:
#
# - read and validate a scene (`fenics_triad.gaptest.scene.load_scene`, SI units),
# - run it for several sigma_xx (`fenics_triad.gaptest.specimen.run_scene`): the side load is
#   ramped with the grips held, then the crack opens under path following through the
#   snap-back (the quick scene: crack-opening control with IMPL-EX damage; the reference
#   scene: dissipation control with implicit damage),
# - read P_d, P_max and G_f = W / (C0 H0) (eq. 1) from the summaries.
#
# Run with `python demos/gap_test.py [SCENE] [OUT]` or under `mpirun -n 2`; the curves
# are the same on any number of ranks. The default is the quick scene (seconds a case);
# pass `demos/gap_test.toml` for the reference scene.

import sys
from pathlib import Path

from mpi4py import MPI

from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene

here = Path(__file__).resolve().parent
scene_file = Path(sys.argv[1]) if len(sys.argv) > 1 else here / "gap_test_quick.toml"
out = Path(sys.argv[2] if len(sys.argv) > 2 else "results/demo_gap_test")
comm = MPI.COMM_WORLD

# The three crack-parallel stresses of the paper, in Pa.
sigma_xx = [0.0, 384e3, 872e3]

rows = []
for s in sigma_xx:
    # Overrides use the scene's dotted keys, as `--set` does on the command line.
    scene = load_scene(scene_file, [f"loading.sigma_xx={s}"])
    summary = run_scene(scene, out / f"sigma_xx_{s:.0f}", comm)
    rows.append(summary)

# Each case directory holds curve.csv (one row per converged step), summary.json and
# fields.xdmf (open it in ParaView: damage and Cauchy stresses per cell).
if comm.rank == 0:
    print(f"{'sigma_xx [kPa]':>14} {'P_d [N]':>8} {'P_max [N]':>9} {'G_f [J/m2]':>10} "
          f"{'steps':>5} {'done':>5}")
    for r in rows:
        P_d = r["P_d_N"] if r["P_d_N"] is not None else float("nan")
        print(f"{r['sigma_xx_Pa'] / 1e3:14.1f} {P_d:8.2f} {r['P_max_N']:9.2f} "
              f"{r['G_f_J_m2']:10.1f} {r['n_steps']:5d} {str(r['completed']):>5}")
