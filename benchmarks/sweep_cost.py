"""What a sweep costs with its cases one after another and side by side.

    python benchmarks/sweep_cost.py [--scene FILE] [--sigma-xx 0,384e3,872e3] [--jobs 1,2]

Runs ``fenics-triad sweep`` on the scene (default: the quick scene) once per --jobs
value, in one process each, and prints one JSON object as its last stdout line: the
wall time of each sweep, and whether every case's curve equals that of the first
(--jobs 1) sweep, column by column but wall_s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _rows(path: Path) -> list[str]:
    return [ln.rsplit(",", 1)[0] for ln in path.read_text().splitlines()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "demos" / "gap_test_quick.toml"))
    ap.add_argument("--sigma-xx", default="0,384e3,872e3")
    ap.add_argument("--jobs", default="1,2", help="comma-separated --jobs values")
    a = ap.parse_args(argv)
    result = dict(scene=a.scene, sigma_xx=a.sigma_xx, sweeps={})
    with tempfile.TemporaryDirectory() as tmp:
        first = None
        for jobs in [int(j) for j in a.jobs.split(",")]:
            out = Path(tmp) / f"jobs{jobs}"
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "fenics_triad.cli", "sweep", a.scene,
                                "--sigma-xx", a.sigma_xx, "--out", str(out), "--no-plots",
                                "--progress", "none", "--jobs", str(jobs)],
                               capture_output=True, text=True)
            wall = time.perf_counter() - t0
            curves = {c.parent.name: _rows(c) for c in sorted(out.glob("*/curve.csv"))}
            first = first or curves
            result["sweeps"][str(jobs)] = dict(exit=r.returncode, wall_s=wall,
                                               same_curves=curves == first)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
