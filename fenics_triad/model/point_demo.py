"""Material-point demo: uniaxial load-unload-reload of PDMS, a yarn, and the composite."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .constitutive import Effects
from .knit import from_directions
from .material_point import uniaxial_stress_path
from .parameters import load_parameters

__all__ = ["CASES", "run"]


def _cycle(*peaks, n=25):
    """0 -> p1 -> 0 -> p2 -> ... as a strain path."""
    path, last = [0.0], 0.0
    for p in peaks:
        path += list(np.linspace(last, p, n)[1:])
        last = p
    return np.array(path)


def CASES(params):
    """The demo's cases: PDMS alone, one axial yarn, the composite; each with its path."""
    d = params.to_dict()
    pdms = {**d, "volume_fraction": {"matrix": 1.0, "yarn": 0.0}}
    yarn = {**d, "volume_fraction": {"matrix": 0.0, "yarn": 1.0}}
    axial = from_directions([[1.0, 0.0, 0.0]], [1.0], [False])
    return {
        "pdms_x": dict(params=pdms, axis=0, path=_cycle(0.5, 0.0, 0.75)),
        "yarn_axial": dict(params=yarn, axis=0, triads=axial, path=_cycle(0.3, 0.0, 0.5)),
        "composite_x": dict(params=d, axis=0, path=_cycle(0.3, 0.0, 0.6, 0.0, 0.8)),
        "composite_y": dict(params=d, axis=1, path=_cycle(0.3, 0.0, 0.6, 0.0, 0.8)),
    }


def run(out: Path, params=None, quiet: bool = False) -> dict:
    """Run every case, write ``point.csv`` and ``point.png`` into ``out``."""
    params = load_parameters(params)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name, c in CASES(params).items():
        r, H = uniaxial_stress_path(c["path"], axis=c["axis"], params=c["params"],
                                    triads=c.get("triads"), effects=Effects())
        results[name] = (c["path"], r)
    with open(out / "point.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "index", "strain", "stress_Pa", "omega_matrix", "omega_yarn_max"])
        for name, (path, r) in results.items():
            ax = CASES(params)[name]["axis"]
            for i, e in enumerate(path):
                w.writerow([name, i, f"{e:.6g}", f"{r.stress[i, ax, ax]:.6g}",
                            f"{r.omega_matrix[i]:.6g}", f"{r.omega_yarn[i].max():.6g}"])
    _plot(out / "point.png", results, params)
    if not quiet:
        for name, (_, r) in results.items():
            ax = CASES(params)[name]["axis"]
            print(f"{name:12s} peak stress {r.stress[:, ax, ax].max() / 1e6:8.3f} MPa, "
                  f"final omega_m {r.omega_matrix[-1]:.2f}, max omega_yarn "
                  f"{r.omega_yarn[-1].max():.2f}")
        print(f"wrote {out / 'point.csv'} and {out / 'point.png'}")
    return results


def _plot(path, results, params):
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 3.4))
    for ax, (name, (strain, r)) in zip(axes, results.items()):
        a = CASES(params)[name]["axis"]
        ax.plot(strain, r.stress[:, a, a] / 1e6, "-", lw=1.5)
        ax.set_title(name.replace("_", " "))
        ax.set_xlabel("log strain H [-]")
        ax.set_ylabel("stress T [MPa]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
