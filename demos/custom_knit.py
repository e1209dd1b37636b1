# # Another knit: a 1x1 rib from its centreline, through the gap test
#
# The microplane-triad model needs only the stitch's yarn directions and weights. A
# new knit is a centreline gamma(t) over one repeat; `knit.from_centreline` puts K
# triads along it (n = gamma'/|gamma'|, weight = yarn length of its segment). This demo:
#
# - writes a 1x1 rib centreline (a knit and a purl loop side by side: the second loop's
#   out-of-plane bow flips sign) in a few lines,
# - draws its triads in 3D and projected on the sheet, as the paper's Fig. 2C,
# - runs it through the quick gap test and prints P_max and G_f beside plain jersey.
#
# Run with `python demos/custom_knit.py [OUT]` (or under `mpirun -n 2`).

import sys
from pathlib import Path

from mpi4py import MPI

import numpy as np

from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene
from fenics_triad.model.knit import from_centreline, plain_jersey

here = Path(__file__).resolve().parent
out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/custom_knit")
comm = MPI.COMM_WORLD

# The rib's repeat is two wales (t in [0, 4 pi)); a, h, d as in plain jersey.
a, h, d = 1.5, 4.0, 1.0


def gamma(t):
    return np.array([t + a * np.sin(2 * t), h * np.cos(t), d * np.cos(2 * t) * np.cos(t / 2)])


# Scale to the stitch: two wales over 8 mm, courses 2.865 mm apart. Every fourth triad,
# at the loops' heads and feet (yarn along x), has no geometric stage (as in plain
# jersey; ASSUMED for the rib).
sx = 8.0e-3 / (4 * np.pi)
sy = 2.865e-3 / (h + 0.5)
K = 16
geometric = np.ones(K, bool)
geometric[::4] = False
rib = from_centreline(gamma, K, 4 * np.pi, (sx, sy, sy), geometric)

# The picture: the centreline, the triads' n at their points (3D), and the same
# projected on the sheet (x, y), the plane the 2D forms see.
if comm.rank == 0:
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0, 4 * np.pi, 400)
    c = gamma(t) * np.array([[sx], [sy], [sy]])
    tk = 4 * np.pi * np.arange(K) / K
    pk = gamma(tk) * np.array([[sx], [sy], [sy]])
    L = 0.6e-3 * rib.weights / rib.weights.max()
    fig = plt.figure(figsize=(10, 4))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*c * 1e3, color="0.6")
    for k in range(K):
        ax.quiver(*pk[:, k] * 1e3, *rib.n[k] * L[k] * 1e3 * 3,
                  color="C3" if rib.geometric[k] else "C0")
    ax.set_title("1x1 rib: triads n (red: geometric stage)")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(c[0] * 1e3, c[1] * 1e3, color="0.6")
    ax2.quiver(pk[0] * 1e3, pk[1] * 1e3, rib.n[:, 0] * L, rib.n[:, 1] * L,
               color=["C3" if g else "C0" for g in rib.geometric], angles="xy")
    ax2.set_aspect("equal")
    ax2.set_title("projected on the sheet")
    ax2.set_xlabel("x [mm]")
    ax2.set_ylabel("y [mm]")
    fig.tight_layout()
    fig.savefig(out / "rib_triads.png", dpi=120)

# The gap test with the rib (the scene's stitch keys are for plain jersey; the triads
# given here replace them), and plain jersey for comparison.
scene = load_scene(here / "gap_test_quick.toml")
results = {"1x1 rib": run_scene(scene, out / "rib", comm, triads=rib),
           "plain jersey": run_scene(scene, out / "jersey", comm, triads=plain_jersey(
               scene.geometry.stitch_width, scene.geometry.stitch_height))}
if comm.rank == 0:
    for name, s in results.items():
        print(f"{name:>12}: P_max {s['P_max_N']:6.2f} N, G_f {s['G_f_J_m2']:7.0f} J/m^2, "
              f"{'separation' if s['completed'] else s['stop_reason']}")
    print(f"wrote {out / 'rib_triads.png'}")
