"""The 3D specimen against the plane-stress sheet: what the element and the mid-plane do.

    python benchmarks/solid_vs_sheet.py [OUT_DIR] [--cases sheet_p1,solid_p2,...]

Runs the quick scene at sigma_xx = 0 as a plane-stress sheet (``gap_test_quick.toml``,
P1 and P2) and as a solid (``gap_test_3d_quick.toml``: P2 with the mid-plane held, the
shipped scene; P1; P2 with the mid-plane free), each case into OUT_DIR/<case> (default:
a temporary directory). Prints one JSON object as its last stdout line: per case the
summary's P_max, G_f, completion and cost, and the elastic slope (grip force over grip
travel before any damage, N/m), the figure that shows the P1 tetrahedra's locking.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHEET = ROOT / "demos" / "gap_test_quick.toml"
SOLID = ROOT / "demos" / "gap_test_3d_quick.toml"
P1 = ["model.degree=1", "model.quadrature_degree=1"]
P2 = ["model.degree=2", "model.quadrature_degree=2"]
#: name: (scene, overrides, what it is)
CASES = {
    "sheet_p1": (SHEET, P1, "2D plane stress, P1 triangles (the quick scene)"),
    "sheet_p2": (SHEET, P2, "2D plane stress, P2 triangles"),
    "solid_p2": (SOLID, [], "3D, P2 tetrahedra, mid-plane held (the 3D quick scene)"),
    "solid_p1": (SOLID, P1, "3D, P1 tetrahedra, mid-plane held"),
    "solid_p2_free": (SOLID, ["model.out_of_plane=free"], "3D, P2 tetrahedra, mid-plane free"),
}
SUMMARY_KEYS = ("completed", "stop_reason", "P_max_N", "G_f_J_m2", "n_steps", "n_newton",
                "wall_s", "jit_s", "n_dofs", "run")


def elastic_slope(curve: Path) -> float | None:
    """Least-squares slope through the origin of force over grip travel, on the opening
    rows before any damage (None if there are none)."""
    with open(curve) as fh:
        rows = [r for r in csv.DictReader(fh) if r["phase"] != "ramp"
                and float(r["max_omega_matrix"]) == 0 and float(r["max_omega_yarn"]) == 0]
    d = [float(r["displacement_m"]) for r in rows]
    f = [float(r["force_N"]) for r in rows]
    den = sum(x * x for x in d)
    return sum(x * y for x, y in zip(d, f)) / den if den else None


def run_case(name: str, out: Path) -> dict:
    scene, overrides, what = CASES[name]
    cmd = [sys.executable, "-m", "fenics_triad.cli", "run", str(scene), "--out", str(out),
           "--quiet"]
    for o in ["loading.sigma_xx=0", *overrides]:
        cmd += ["--set", o]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode not in (0, 3):  # 3: the solver stopped, its figures are kept
        raise SystemExit(f"{name}: exit {r.returncode}: {r.stderr.strip()[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    entry = {k: s.get(k) for k in SUMMARY_KEYS}
    entry.update(case=what, scene=scene.name, overrides=overrides,
                 elastic_slope_N_m=elastic_slope(out / "curve.csv"))
    print(f"{name}: P_max {entry['P_max_N']:.2f} N, G_f {entry['G_f_J_m2']:.0f} J/m^2, "
          f"{entry['n_steps']} steps, {entry['wall_s']:.0f} s"
          f"{'' if entry['completed'] else ', stopped: ' + str(entry['stop_reason'])}",
          flush=True)
    return entry


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="directory for the runs (default: temporary)")
    ap.add_argument("--cases", default=",".join(CASES))
    args = ap.parse_args(argv)
    names = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        ap.error(f"--cases: unknown {unknown}; choose from {sorted(CASES)}")
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.out) if args.out else Path(tmp)
        result = {name: run_case(name, base / name) for name in names}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
