# # Crack-parallel tension and the thickness strain
#
# The paper's headline is that a crack-parallel tension sigma_xx raises P_max and, more
# strongly, G_f. A 2D scene leaves open what strain the sheet's thickness takes
# (`model.thickness_strain`; the paper does not say which its user material got) and
# whether the yarns see it as the matrix does (`model.triad_thickness_strain`), and a
# constant side load hung while the grips hold y pre-loads the grips, so a load cell
# zeroed after the weights were hung reads less than one zeroed before. This study runs
# the gap test for each hypothesis at each sigma_xx and reports P_max, W and
# G_f as recorded and with the force after the side load's ramp taken off (`*_tared`),
# and beside them a crack-row point of the same model opened after the same side load
# (`material_point.crack_row_response`: its peak traction and its work to rupture).
# Out come `crack_parallel.json` (the docs' table is generated from it) and
# `crack_parallel.png`.
#
#     python demos/crack_parallel_study.py [OUT]                # the reference scene
#     python demos/crack_parallel_study.py OUT --quick          # the quick scene
#
# Options: `--scene FILE`, `--sigma-xx 0,384e3,872e3`, `--hypotheses a,b` (add `solid`
# for the 3D specimen of `--solid-scene`),
# `--set section.key=value` (repeatable) to change the scene for every case, and
# `--resume` to take up the cases already in `OUT/cases` (so that runs of some
# hypotheses side by side, each into the same OUT, are gathered by one more run). The cases
# of a hypothesis compile once; each case's curve and summary stay under `OUT/cases`.

import argparse
import json
import logging
from pathlib import Path

from mpi4py import MPI

from fenics_triad.gaptest.output import run_info, strict_json
from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene, scene_model
from fenics_triad.model.material_point import PointModel, crack_row_response

# The hypotheses: the scene keys each sets. The first three are the thickness strain's
# (the triads see the matrix's H_33, the iso-strain mix); the fourth keeps plane stress
# and lets the triads see no thickness strain (yarns lying in the sheet's plane). The
# last is no hypothesis: the solid of `--solid-scene` (default the 3D quick scene),
# whose thickness strain is solved through its thickness.
HYPOTHESES = {
    "plane_stress": {"model.thickness_strain": "plane_stress"},
    "plane_strain": {"model.thickness_strain": "plane_strain"},
    "incompressible": {"model.thickness_strain": "incompressible"},
    "in_plane_triads": {"model.thickness_strain": "plane_stress",
                        "model.triad_thickness_strain": "zero"},
    "solid": {},
}

here = Path(__file__).resolve().parent
parser = argparse.ArgumentParser(description="the thickness hypotheses x sigma_xx")
parser.add_argument("out", nargs="?", default="results/crack_parallel")
parser.add_argument("--quick", action="store_true", help="the quick scene")
parser.add_argument("--scene", help="a scene file (default: the reference scene)")
parser.add_argument("--sigma-xx", default="0,384e3,872e3", help="Pa, comma-separated")
parser.add_argument("--hypotheses", default=",".join(h for h in HYPOTHESES if h != "solid"),
                    help=f"comma-separated, of {', '.join(HYPOTHESES)} (default: all but "
                    "the solid, whose 3D cases cost far more)")
parser.add_argument("--solid-scene", default=str(here / "gap_test_3d_quick.toml"),
                    help="the 3D scene of the hypothesis 'solid'")
parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene key for every case")
parser.add_argument("--resume", action="store_true",
                    help="take up the cases already in OUT/cases (a complete one is read, "
                         "a stopped one goes on from its checkpoint; each must be of the "
                         "same scene)")
a = parser.parse_args()
out = Path(a.out)
scene_file = Path(a.scene or here / ("gap_test_quick.toml" if a.quick else "gap_test.toml"))
sigmas = [float(s) for s in a.sigma_xx.split(",")]
hypotheses, overrides = a.hypotheses.split(","), a.set
unknown = set(hypotheses) - set(HYPOTHESES)
if unknown:
    parser.error(f"--hypotheses: unknown {sorted(unknown)}")
comm = MPI.COMM_WORLD
base = load_scene(scene_file, overrides)
solid = load_scene(a.solid_scene, overrides) if "solid" in hypotheses else None
# FFCx's JIT (setuptools) lowers the root logger to INFO: the handler shows warnings only
# (force: importing FFCx has already installed a handler of its own)
_handler = logging.StreamHandler()
_handler.setLevel(logging.WARNING)
logging.basicConfig(handlers=[_handler], force=True)

# ## The specimen: one gap test per hypothesis and sigma_xx
#
# Fields are off: the study needs the curves and the summaries.
FIGURES = ("completed", "F0_N", "P_max_N", "P_max_tared_N", "W_J", "W_tared_J",
           "G_f_J_m2", "G_f_tared_J_m2", "n_steps", "n_newton", "n_unstable_jumps", "wall_s")
cases = []
for hypothesis in hypotheses:
    for sigma in sigmas:
        scene = (solid if hypothesis == "solid" else base).updated(
            {**HYPOTHESES[hypothesis], "loading.sigma_xx": sigma, "output.fields": False})
        case_dir = out / "cases" / hypothesis / f"sigma_xx_{sigma:g}"
        resume = a.resume and (case_dir / "checkpoint").is_dir()
        summary = run_scene(scene, case_dir, comm, restart=resume)
        cases.append(dict(hypothesis=hypothesis, sigma_xx_Pa=sigma,
                          **{k: summary.get(k) for k in FIGURES}))
        if comm.rank == 0:
            print(f"{hypothesis:>14} {sigma / 1e3:5.0f} kPa: P_max {summary['P_max_N']:.3f} N "
                  f"(tared {summary['P_max_tared_N']:.3f}), G_f {summary['G_f_J_m2']:.0f} "
                  f"J/m^2 (tared {summary['G_f_tared_J_m2']:.0f})", flush=True)

# ## The crack-row point under the same side load
#
# The model as the gap test builds it (its band started at the point's own peak), one
# point of the crack row at r = 1: the side load's ramp with H_yy = 0, then the opening
# with H_xx held. The solid's crack-row point has free faces and no shear out of the
# plane: it is the plane-stress point.
points = []
for hypothesis in hypotheses:
    scene = base.updated(HYPOTHESES["plane_stress" if hypothesis == "solid" else hypothesis])
    pm = PointModel(scene_model(scene), measure=scene.model.strain)
    for sigma in sigmas:
        r = crack_row_response(pm, sigma)
        points.append(dict(hypothesis=hypothesis, sigma_xx_Pa=sigma, H_xx=r.H_xx,
                           H_zz=r.H_zz, peak_traction_Pa=r.peak_traction_Pa,
                           work_J_m3=r.work_J_m3))

# ## The result file and the trend plot
if comm.rank == 0:
    result = dict(scene=str(scene_file), solid_scene=a.solid_scene if solid else None,
                  overrides=overrides, sigma_xx_Pa=sigmas,
                  hypotheses=hypotheses, hypothesis_keys={h: HYPOTHESES[h] for h in hypotheses},
                  cases=cases, points=points, run=run_info(comm))
    out.mkdir(parents=True, exist_ok=True)
    (out / "crack_parallel.json").write_text(strict_json(result))

    import matplotlib as mpl
    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
    for i, hypothesis in enumerate(hypotheses):
        c = [x for x in cases if x["hypothesis"] == hypothesis]
        p = [x for x in points if x["hypothesis"] == hypothesis]
        s = [x["sigma_xx_Pa"] / 1e3 for x in c]
        colour = f"C{i}"
        for ax, key in ((axes[0], "P_max"), (axes[1], "G_f")):
            unit = "_N" if key == "P_max" else "_J_m2"
            ax.plot(s, [x[key + unit] for x in c], "o-", color=colour, label=hypothesis)
            ax.plot(s, [x[key + "_tared" + unit] for x in c], "s--", color=colour,
                    label=f"{hypothesis}, tared")
            stopped = [x for x in c if not x["completed"]]  # open markers: up to the stop
            for k, m in ((key + unit, "o"), (key + "_tared" + unit, "s")):
                ax.plot([x["sigma_xx_Pa"] / 1e3 for x in stopped], [x[k] for x in stopped],
                        m, color=colour, markerfacecolor="white", linestyle="none")
        axes[2].plot(s, [x["peak_traction_Pa"] / p[0]["peak_traction_Pa"] for x in p],
                     "o-", color=colour, label=f"{hypothesis}: peak")
        axes[2].plot(s, [x["work_J_m3"] / p[0]["work_J_m3"] for x in p], "s:",
                     color=colour, label=f"{hypothesis}: work")
    for ax, label in zip(axes, ("P_max [N]", "G_f [J/m^2]",
                                "crack-row point / its 0 kPa value")):
        ax.set_xlabel("sigma_xx [kPa]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"{scene_file.name}: recorded (solid) and tared (dashed); open markers: "
                 "the case stopped before separation")
    fig.savefig(out / "crack_parallel.png", dpi=120)
    print(json.dumps({"json": str(out / "crack_parallel.json"),
                      "plot": str(out / "crack_parallel.png")}))
