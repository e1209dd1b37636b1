"""Field pictures of a case, as the paper's Fig. 6 / 7 (PNG).

2D cases (triangles) are drawn with matplotlib, other cells with pyvista (off-screen).

For each stage in summary.json (first matrix damage, first yarn rupture, P_max, end) one
picture of the deformed specimen with four panels: Cauchy sigma_xx and sigma_yy, matrix
damage and the largest yarn damage (DG0 cell averages from fields.xdmf / fields.h5).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

__all__ = ["available", "render_case", "render_in_subprocess"]

STAGES = (("step_first_matrix_damage", "first matrix damage", "first_matrix_damage"),
          ("step_first_yarn_rupture", "first yarn rupture", "first_yarn_rupture"),
          ("step_P_max", "P_max", "P_max"), ("n_steps", "end", "end"))
PANELS = (("sigma_xx_Pa", "Cauchy sigma_xx [Pa]"), ("sigma_yy_Pa", "Cauchy sigma_yy [Pa]"),
          ("omega_matrix", "matrix damage"), ("omega_yarn_max", "max yarn damage"))


def available() -> bool:
    """Pictures need h5py (and pyvista for cells other than triangles)."""
    try:
        import h5py  # noqa: F401
    except ImportError:
        return False
    return True


def render_in_subprocess(case) -> list[Path]:
    """render_case in a fresh interpreter: VTK's wheel aborts (std::bad_alloc) when it
    renders in a process that has loaded Debian's dolfinx, so the two never share one."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "fenics_triad.post.pictures", str(case)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-1]
        print(f"pictures: rendering {case} failed ({tail})")
        return []
    return [Path(line) for line in r.stdout.split()]


def _datasets(case: Path) -> dict:
    """{field name: {time: h5 path}} from fields.xdmf."""
    out: dict = {}
    for grid in ET.parse(case / "fields.xdmf").getroot().iter("Grid"):
        t, attr = grid.find("Time"), grid.find("Attribute")
        if t is not None and attr is not None:
            path = attr.find("DataItem").text.strip().split(":", 1)[1]
            out.setdefault(attr.get("Name"), {})[float(t.get("Value"))] = path
    return out


def _stages(summary: dict, sets: dict):
    """(label, file name, time) of each stage in the summary that has fields."""
    for key, label, fname in STAGES:
        step = summary.get(key)
        if step is not None and float(step) in sets.get("displacement_m", {}):
            yield label, fname, float(step)


def render_triangles(case, scale: float = 1.0) -> list[Path]:
    """Pictures of a 2D case with matplotlib: the deformed specimen in mm (axes with
    units), a colour bar beside each panel, one title per figure naming the stage, the
    step and sigma_xx."""
    import h5py
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.tri import Triangulation

    case = Path(case)
    summary = json.loads((case / "summary.json").read_text())
    sets = _datasets(case)
    (case / "pictures").mkdir(exist_ok=True)
    written = []
    with h5py.File(case / "fields.h5", "r") as h5:
        cells = np.asarray(h5["/Mesh/mesh/topology"], dtype=np.int64)
        x = np.asarray(h5["/Mesh/mesh/geometry"])[:, :2]
        for label, fname, t in _stages(summary, sets):
            u = np.asarray(h5[sets["displacement_m"][t]])[:, :2]
            y = (x + scale * u) * 1e3  # mm
            tri = Triangulation(y[:, 0], y[:, 1], cells)
            fig, axes = plt.subplots(2, 2, figsize=(10, 8.5), constrained_layout=True)
            for ax, (name, title) in zip(axes.ravel(), PANELS):
                values = np.asarray(h5[sets[name][t]]).ravel()
                pc = ax.tripcolor(tri, facecolors=values, cmap="viridis")
                ax.set_aspect("equal")
                ax.set_title(title, fontsize=10)
                ax.set_xlabel("x [mm]")
                ax.set_ylabel("y [mm]")
                fig.colorbar(pc, ax=ax, shrink=0.9, format="%.3g")
            fig.suptitle(f"{label}: step {int(t)}, sigma_xx = "
                         f"{summary['sigma_xx_Pa'] / 1e3:g} kPa (deformed, scale {scale:g})")
            path = case / "pictures" / f"{fname}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    return written


def render_case(case, scale: float = 1.0) -> list[Path]:
    """Write pictures/<stage>.png for each stage that has fields; return the paths.

    Triangles (the 2D gap test) are drawn with matplotlib; other cells with pyvista."""
    import h5py

    case = Path(case)
    with h5py.File(case / "fields.h5", "r") as h5:
        if h5["/Mesh/mesh/topology"].shape[1] == 3:
            return render_triangles(case, scale)
    import pyvista as pv

    summary = json.loads((case / "summary.json").read_text())
    sets = _datasets(case)
    (case / "pictures").mkdir(exist_ok=True)
    written = []
    with h5py.File(case / "fields.h5", "r") as h5:
        cells = np.asarray(h5["/Mesh/mesh/topology"], dtype=np.int64)
        x = np.asarray(h5["/Mesh/mesh/geometry"])
        pts = np.c_[x[:, :2], np.zeros(len(x))] if x.shape[1] == 2 else x
        conn = np.c_[np.full(len(cells), cells.shape[1]), cells].ravel()
        kind = pv.CellType.TRIANGLE if cells.shape[1] == 3 else pv.CellType.TETRA
        for label, fname, t in _stages(summary, sets):
            u = np.asarray(h5[sets["displacement_m"][t]])
            u3 = np.c_[u[:, :2], np.zeros(len(u))] if u.shape[1] == 2 else u[:, :3]
            grid = pv.UnstructuredGrid(conn, np.full(len(cells), kind), pts + scale * u3)
            plotter = pv.Plotter(off_screen=True, shape=(2, 2), window_size=(1200, 1000))
            for i, (name, title) in enumerate(PANELS):
                grid.cell_data[name] = np.asarray(h5[sets[name][t]]).ravel()
                plotter.subplot(i // 2, i % 2)
                plotter.add_mesh(grid.copy(), scalars=name, cmap="viridis",
                                 scalar_bar_args=dict(title=title, fmt="%.3g"))
                plotter.view_xy()
            plotter.add_text(f"{label}: step {int(t)}, sigma_xx = "
                             f"{summary['sigma_xx_Pa'] / 1e3:g} kPa", font_size=10,
                             position="upper_left")
            name = case / "pictures" / f"{fname}.png"
            plotter.screenshot(str(name))
            plotter.close()
            written.append(name)
    return written


if __name__ == "__main__":
    import sys

    for f in render_case(sys.argv[1]):
        print(f)
