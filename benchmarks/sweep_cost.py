"""What a sweep costs with its cases one after another and side by side.

    python benchmarks/sweep_cost.py [--scene FILE] [--sigma-xx 0,384e3,872e3]
                                    [--layouts jobs1,jobs2,mpi2,mpi2split]

Runs ``fenics-triad sweep`` on the scene (default: the quick scene) once per layout:
``jobsN`` (serial processes, N side by side), ``mpiN`` (under mpirun -n N, each case on
all N ranks, ``--ranks-per-case N``) and ``mpiNsplit`` (under mpirun -n N with the
default split, one case per rank). Prints one JSON object as its last stdout line: each sweep's
wall time and Newton iterations, and the largest difference of its curves from the
first layout's (displacement and force, relative to each one's largest value).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _curve(path: Path):
    with open(path) as fh:
        return [(float(r["displacement_m"]), float(r["force_N"])) for r in csv.DictReader(fh)]


def _difference(a, b) -> float:
    """Largest difference between two sweeps' curves, relative to each column's largest
    value (inf where their cases or rows differ)."""
    if a.keys() != b.keys() or any(len(a[k]) != len(b[k]) for k in a):
        return float("inf")
    worst = 0.0
    for k in a:
        for j in range(2):
            scale = max(max(abs(row[j]) for row in b[k]), 1e-30)
            worst = max(worst, max(abs(ra[j] - rb[j]) for ra, rb in zip(a[k], b[k])) / scale)
    return worst


def _command(layout: str) -> tuple[list[str], list[str]]:
    """(prefix, sweep options) of a layout."""
    if layout.startswith("jobs"):
        return [], ["--jobs", layout[4:]]
    n = layout[3:].removesuffix("split")
    mpirun = [shutil.which("mpirun") or "mpirun", "-n", n, "--oversubscribe"]
    return mpirun, [] if layout.endswith("split") else ["--ranks-per-case", n]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "demos" / "gap_test_quick.toml"))
    ap.add_argument("--sigma-xx", default="0,384e3,872e3")
    ap.add_argument("--layouts", default="jobs1,jobs2,mpi2,mpi2split",
                    help="comma-separated: jobsN, mpiN, mpiNsplit")
    a = ap.parse_args(argv)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    result = dict(scene=a.scene, sigma_xx=a.sigma_xx, sweeps={})
    with tempfile.TemporaryDirectory() as tmp:
        first = None
        for layout in a.layouts.split(","):
            out = Path(tmp) / layout
            prefix, options = _command(layout)
            t0 = time.perf_counter()
            r = subprocess.run(prefix + [sys.executable, "-m", "fenics_triad.cli", "sweep",
                                         a.scene, "--sigma-xx", a.sigma_xx, "--out", str(out),
                                         "--no-plots", "--progress", "none", *options],
                               capture_output=True, text=True, env=env)
            wall = time.perf_counter() - t0
            curves = {c.parent.name: _curve(c) for c in sorted(out.glob("*/curve.csv"))}
            first = first or curves
            cases = [json.loads(f.read_text()) for f in sorted(out.glob("*/summary.json"))]
            result["sweeps"][layout] = dict(
                exit=r.returncode, wall_s=wall, curve_difference=_difference(curves, first),
                n_newton=sum(c["n_newton"] for c in cases),
                case_wall_s=[c["wall_s"] for c in cases], runs=[c["run"] for c in cases])
            print(f"# {layout}: {wall:.1f} s", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
