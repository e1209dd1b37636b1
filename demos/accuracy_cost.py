# # What accuracy costs: P_max and G_f against wall time, one setting at a time
#
# Each group varies one setting of the gap test from a base scene and keeps the rest:
# crack-band element size, the step size (the largest release step under dissipation
# control; the damage tolerance of the quick scene's IMPL-EX), the damage scheme
# (IMPL-EX alone, corrected by staggered passes, or implicit under dissipation control),
# quadrature degree, P1 / P2, triad count (16, 8, 4 merged by weight) and strain
# measure. For each run: P_max, G_f, their error against the group's finest setting,
# dofs and wall time. Out come
# `accuracy_cost.csv`, `accuracy_cost.md` and `pareto.png` (error against time).
#
#     python demos/accuracy_cost.py [OUT]            # reference scene, every group
#     python demos/accuracy_cost.py OUT --quick      # quick scene, two cheap groups (CI)
#
# Not in the study: plane stress against 3D (the gap test is 2D only) and a viscosity
# (none is offered: the step's damage-error control is the regularisation).

import csv
import sys
import time
from pathlib import Path

from mpi4py import MPI

from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene

here = Path(__file__).resolve().parent
args = [a for a in sys.argv[1:] if not a.startswith("--")]
quick = "--quick" in sys.argv
out = Path(args[0] if args else "results/accuracy_cost")
comm = MPI.COMM_WORLD

# Groups: (name, scene key, values, the value taken as the finest)
if quick:
    scene_file = here / "gap_test_quick.toml"
    groups = [("damage tolerance", "solver.damage_tolerance", [0.4, 0.2], 0.2),
              ("scheme", "solver.scheme", ["implex", "staggered"], "staggered")]
else:
    scene_file = here / "gap_test.toml"
    groups = [("band size [m]", "mesh.band_size", [2e-3, 1e-3, 5e-4], 5e-4),
              # the step size of the scene's own control
              (("release step", "solver.release_step", [0.6, 0.3, 0.15], 0.15)
               if load_scene(scene_file).solver.control == "dissipation" else
               ("damage tolerance", "solver.damage_tolerance", [0.2, 0.1, 0.05], 0.05)),
              ("scheme", "solver.scheme", ["implex", "staggered", "implicit"], "implicit"),
              ("quadrature degree", "model.quadrature_degree", [1, 2], 2),
              ("Lagrange degree (quadrature 2)", "model.degree", [1, 2], 2),
              ("triad count", "model.triad_count", [4, 8, 16], 16),
              ("strain measure", "model.strain", ["small", "green", "hencky"], "hencky")]

# The runs: one case directory each; a case that stops is kept and flagged.
rows = []
for name, key, values, finest in groups:
    results = {}
    for v in values:
        value = f'"{v}"' if isinstance(v, str) else repr(v)
        case = out / f"{key.replace('.', '_')}_{v}"
        t0 = time.perf_counter()
        over = [f"{key}={value}"]
        if key == "model.degree":  # P2 needs a degree-2 rule; compare at the same rule
            over.append("model.quadrature_degree=2")
        if key == "solver.scheme":  # dissipation control is the implicit scheme's
            control = "dissipation" if v == "implicit" else "crack_opening"
            over.append(f'solver.control="{control}"')
        s = run_scene(load_scene(scene_file, over), case, comm)
        results[v] = (s, time.perf_counter() - t0)
    # the finest setting that ran to separation is the reference (flagged if not finest)
    done = [v for v in values if results[v][0]["completed"]]
    ref_value = finest if finest in done else (done[-1] if done else None)
    ref = results[ref_value][0] if ref_value is not None else None
    for v in values:
        s, wall = results[v]
        rows.append(dict(
            group=name, value=v, P_max_N=s["P_max_N"], G_f_J_m2=s["G_f_J_m2"],
            P_max_error=abs(s["P_max_N"] / ref["P_max_N"] - 1) if ref else float("nan"),
            G_f_error=abs(s["G_f_J_m2"] / ref["G_f_J_m2"] - 1) if ref else float("nan"),
            n_dofs=s["n_dofs"], n_newton=s["n_newton"], wall_s=wall,
            complete=s["completed"], reference=v == ref_value))

# The table (CSV and markdown) and the Pareto plot, written by rank 0.
if comm.rank == 0:
    keys = list(rows[0])
    with open(out / "accuracy_cost.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    lines = ["| setting | value | P_max [N] | G_f [J/m^2] | P_max err | G_f err | dofs "
             "| Newton its | wall [s] | complete |", "|" + "---|" * 10]
    for r in rows:
        lines.append(f"| {r['group']} | {r['value']}{' (ref)' if r['reference'] else ''} | "
                     f"{r['P_max_N']:.2f} | {r['G_f_J_m2']:.0f} | "
                     f"{100 * r['P_max_error']:.1f}% | {100 * r['G_f_error']:.1f}% | "
                     f"{r['n_dofs']} | {r['n_newton']} | {r['wall_s']:.1f} | "
                     f"{'yes' if r['complete'] else 'no (partial)'} |")
    (out / "accuracy_cost.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))

    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (name, *_rest) in enumerate(groups):
        pts = [r for r in rows if r["group"] == name and r["G_f_error"] > 0 and r["complete"]]
        ax.loglog([r["wall_s"] for r in pts], [100 * r["G_f_error"] for r in pts], "o-",
                  color=f"C{k}", label=name)
        for r in pts:
            ax.annotate(str(r["value"]), (r["wall_s"], 100 * r["G_f_error"]), fontsize=7)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("G_f error against the finest [%]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "pareto.png", dpi=120)
    print(f"wrote {out / 'accuracy_cost.md'} and {out / 'pareto.png'}")
