"""The crack row's parasitic shear: measured in a run, and what it costs at a point.

A P1 triangle of the crack row has one horizontal edge on the row's top or bottom, so
where the opening delta varies along the ligament it takes a shear of about +-delta'/2
(alternating cell to cell) that the band as a whole does not have (docs/model.md, mesh).

1. For each result directory given, the crack row's |gamma| / H_yy per field frame
   (one-cell P1 gradients of fields.xdmf's displacement, cells opening more than a
   fifth of the most open one), needs h5py.
2. At the crack-row material point (``material_point.crack_row_work``, the default
   model, band on the opening, Hencky), h / h_ref x the work to rupture against
   h_ref's, without shear and with gamma = beta * H_yy, beta taken proportional to h
   (``--beta-half``: its value at h_ref/2).

    python benchmarks/crack_row_shear.py [RESULT_DIR ...] [--beta-half 0.4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from fenics_triad.model import material_point as mp
from fenics_triad.model.constitutive import TriadComposite
from fenics_triad.model.parameters import Parameters


def row_shear(result: Path, every: int = 1) -> list[dict]:
    """|gamma| / H_yy over the opening crack-row cells of each frame of a result."""
    import h5py

    scene = json.loads((result / "checkpoint" / "scene.json").read_text())
    s = scene["mesh"]["band_size"]
    x_tip = scene["geometry"]["notch_length"] / 2 + s  # the structured ligament
    rows = []
    with h5py.File(result / "fields.h5", "r") as f:
        X = f["/Mesh/mesh/geometry"][:, :2]
        T = f["/Mesh/mesh/topology"][:]
        centre = X[T].mean(axis=1)
        row = np.where((np.abs(centre[:, 1]) < s / 2) & (np.abs(centre[:, 0]) > x_tip))[0]
        dX = np.stack([X[T[row, 1]] - X[T[row, 0]], X[T[row, 2]] - X[T[row, 0]]], axis=1)
        group = f["/Function/displacement_m"]
        for k in sorted(group, key=int)[::every]:
            u = group[k][:, :2]
            du = np.stack([u[T[row, 1]] - u[T[row, 0]], u[T[row, 2]] - u[T[row, 0]]], axis=1)
            G = np.linalg.solve(dX, du).transpose(0, 2, 1)  # G[c, i, j] = du_i / dx_j
            H_yy, gamma = G[:, 1, 1], G[:, 0, 1] + G[:, 1, 0]
            opening = H_yy > 0.2 * H_yy.max()
            ratio = np.abs(gamma[opening]) / H_yy[opening]
            rows.append({"step": int(k), "H_yy_max": float(H_yy.max()),
                         "opening_cells": int(opening.sum()),
                         "shear_ratio_mean": float(ratio.mean()),
                         "shear_ratio_max": float(ratio.max())})
    return rows


def point_work(beta_half: float) -> list[dict]:
    """h / h_ref x the crack-row point's work to rupture, over h_ref's (no shear)."""
    pm = mp.PointModel(TriadComposite(Parameters(), band_axis="opening"), band=True,
                       measure="hencky")
    ref = mp.crack_row_work(pm, 1.0, 1.7, 2000)
    rows = []
    for r in (0.5, 0.25, 0.125):
        beta = beta_half * 2 * r
        w = [r * mp.crack_row_work(pm, r, 1.2 / r + 0.5, int(2000 / r), b) / ref
             for b in (0.0, beta)]
        rows.append({"band": f"h_ref/{round(1 / r)}", "beta": beta,
                     "work_over_ref_no_shear": w[0], "work_over_ref_shear": w[1]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="*", type=Path)
    ap.add_argument("--beta-half", type=float, default=0.4,
                    help="|gamma| / H_yy at h_ref/2 (what this script measures near the peak)")
    ap.add_argument("--every", type=int, default=4, help="every N-th field frame")
    a = ap.parse_args()
    for res in a.results:
        for row in row_shear(res, a.every):
            print(json.dumps({"result": str(res), **row}))
    for row in point_work(a.beta_half):
        print(json.dumps(row))


if __name__ == "__main__":
    main()
