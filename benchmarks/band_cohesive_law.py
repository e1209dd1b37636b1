"""The crack band's traction-separation law at a crack-row point, band by band.

A crack band of height h regularises softening when it acts on the structure as one
cohesive law, the traction t against the crack's own opening w_c, whatever h is. This
script measures that law at the crack-row material point
(``material_point.crack_row_cohesive_law``: H_yy grows, H_xx = 0, T_zz = 0, Hencky,
band on the opening) for bands h_ref / 1, 2, 4, 8, 16:

- t = T_yy / lambda, the nominal traction (T is conjugate to the Hencky strain H);
- w = h (lambda - 1), the band's opening;
- w_c = w - h (lambda_el(t) - 1), the opening beyond what the undamaged law (the same
  model, damage off) would stretch under t over the same h: the part a cohesive crack
  holds (the undamaged branch is what the cells beside a finer band carry instead).

It prints, per band, h x the work to rupture, the peak traction and the cohesive
openings at which 50%, 90% and 99% of that work are done (one JSON line each; a last
line holds the settings and where the run was made), and
with ``--plot FILE`` draws t against w_c. The energy is the band's design target
(a test checks it within 5%); the openings show whether the law's shape is kept.

    python benchmarks/band_cohesive_law.py [--no-geometric-stage] [--band-start peak]
                                           [--plot band_law.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from mpi4py import MPI

import numpy as np

from fenics_triad.gaptest.output import run_info
from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import Effects, TriadComposite
from fenics_triad.model.parameters import Parameters

RATIOS = (1.0, 0.5, 0.25, 0.125, 0.0625)


def cohesive_law(effects: Effects, h_ref: float, ratios=RATIOS,
                 band_start: str = "onset") -> list[dict]:
    """The crack row's t, w and w_c (arrays) and their figures for each band ratio;
    ``band_start``: each law's band branch from its onset or from the calibrated point's
    peak (``model.band_start``)."""
    params = Parameters()
    model = TriadComposite(params, effects=effects, band_axis="opening")
    if band_start == "peak":
        model = TriadComposite(params, effects=effects, band_axis="opening",
                               band_starts=mp.crack_row_peak_history(model))
    pm = mp.PointModel(model, band=True, measure="hencky")
    elastic = dataclasses.replace(effects, matrix_damage=False, yarn_axial_damage=False,
                                  yarn_transverse_damage=False)
    pm_el = mp.PointModel(TriadComposite(params, effects=elastic), measure="hencky")
    rows = []
    for r in ratios:
        t, w, w_c = mp.crack_row_cohesive_law(pm, pm_el, r, h_ref, 1.2 / r + 0.5,
                                              int(2000 / r))
        work = np.concatenate([[0.0], np.cumsum(0.5 * (t[1:] + t[:-1]) * np.diff(w))])
        total = work[-1]

        def opening_at(fraction, work=work, total=total, w_c=w_c):
            return float(w_c[np.argmax(work >= fraction * total)])

        rows.append(dict(band=f"h_ref/{round(1 / r)}", h_m=r * h_ref,
                         work_J_m2=float(total), peak_traction_Pa=float(t.max()),
                         w_c_at_peak_m=float(w_c[np.argmax(t)]),
                         w_c_50_m=opening_at(0.5), w_c_90_m=opening_at(0.9),
                         w_c_99_m=opening_at(0.99), t=t, w=w, w_c=w_c))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-geometric-stage", action="store_true",
                    help="the model without eq. (10)'s geometric stage")
    ap.add_argument("--band-start", choices=("onset", "peak"), default="onset",
                    help="where each law's band branch begins (model.band_start)")
    ap.add_argument("--h-ref", type=float, default=4.0e-3, help="h_ref in m (one stitch)")
    ap.add_argument("--plot", help="PNG file: traction against the cohesive opening")
    a = ap.parse_args()
    effects = Effects(geometric_stage=not a.no_geometric_stage)
    rows = cohesive_law(effects, a.h_ref, band_start=a.band_start)
    if MPI.COMM_WORLD.rank:  # a point model on every rank; one writes
        return
    for row in rows:
        print(json.dumps({k: v for k, v in row.items() if not isinstance(v, np.ndarray)}))
    print(json.dumps(dict(run=run_info(MPI.COMM_WORLD), band_start=a.band_start,
                          geometric_stage=not a.no_geometric_stage, h_ref_m=a.h_ref)))
    if a.plot:
        import matplotlib as mpl

        mpl.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        for row in rows:
            ax.plot(row["w_c"] * 1e3, row["t"] / 1e6, lw=1.0,
                    label=f"{row['band']}: {row['work_J_m2']:.0f} J/m$^2$")
        ax.set_xlim(0.0, 1.3e3 * max(row["w_c_99_m"] for row in rows))
        ax.set_xlabel("cohesive opening $w_c$ [mm]")
        ax.set_ylabel("nominal traction $t$ [MPa]")
        ax.set_title("crack-row point" + (", geometric stage off"
                                          if a.no_geometric_stage else "")
                     + f", band from each law's {a.band_start}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)


if __name__ == "__main__":
    main()
