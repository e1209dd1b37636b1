"""The literate demos run as scripts (the gap-test demo under mpirun -n 2)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fenics_triad.post.pictures import available as pictures_available

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


@pytest.mark.serial
def test_gap_test_demo_under_mpirun(tmp_path):
    cmd = [shutil.which("mpirun"), "-n", "2", "--oversubscribe", sys.executable,
           str(ROOT / "demos" / "gap_test.py"), str(ROOT / "demos" / "gap_test_quick.toml"),
           str(tmp_path)]
    r = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    table = [ln for ln in r.stdout.splitlines() if ln.strip()[:1].isdigit()]
    assert len(table) == 3  # printed once, by rank 0
    for s in ("0", "384000", "872000"):
        summary = json.loads((tmp_path / f"sigma_xx_{s}" / "summary.json").read_text())
        assert summary["completed"], summary["stop_reason"]
        assert f"{summary['P_max_N']:9.2f}" in r.stdout


@pytest.mark.serial
def test_material_point_demo(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "material_point.py"),
                        str(tmp_path)], env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "point.csv").stat().st_size > 0


@pytest.mark.serial
def test_sweep_leaves_plots_beside_the_results(tmp_path):
    exp = tmp_path / "exp.csv"
    exp.write_text("displacement_m,force_N,force_min_N,force_max_N\n0,0,0,0\n"
                   "0.004,60,55,65\n0.006,10,5,15\n")
    out = tmp_path / "sweep"
    r = subprocess.run([sys.executable, "-m", "fenics_triad.cli", "sweep",
                        str(ROOT / "demos" / "gap_test_quick.toml"), "--sigma-xx", "0,872e3",
                        "--out", str(out), "--quiet", "--experiment", str(exp)],
                       env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    for name in ("force_displacement", "trends"):
        for ext in ("png", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 5000
    if pictures_available():
        assert len(list(out.glob("sigma_xx_*/pictures/*.png"))) == 8
    rows = (out / "sweep.csv").read_text().splitlines()
    assert len(rows) == 3


@pytest.mark.serial
def test_a_sweep_under_mpirun_splits_the_ranks_among_its_cases(tmp_path):
    """mpirun -n 2 sweep of three cases: by default each rank runs a case of its own and
    the first one free takes the third (every summary's run.ranks is 1), with the figures
    of the same cases run as serial processes."""
    cases = ("sigma_xx_0", "sigma_xx_384000", "sigma_xx_872000")
    cli = [sys.executable, "-m", "fenics_triad.cli", "sweep", str(ROOT / "demos" /
           "gap_test_quick.toml"), "--sigma-xx", "0,384e3,872e3", "--progress", "none",
           "--no-plots"]
    mpirun = [shutil.which("mpirun") or "mpirun", "-n", "2", "--oversubscribe"]
    r = subprocess.run(mpirun + cli + ["--out", str(tmp_path / "split")], env=ENV,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "3 cases on 2 groups of ranks" in r.stderr
    r = subprocess.run(cli + ["--out", str(tmp_path / "serial"), "--jobs", "2"], env=ENV,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    for case in cases:
        split, serial = (json.loads((tmp_path / d / case / "summary.json").read_text())
                         for d in ("split", "serial"))
        assert split["run"]["ranks"] == 1 and split["completed"]
        for key in ("P_max_N", "G_f_J_m2", "n_steps"):
            assert split[key] == pytest.approx(serial[key], rel=1e-9), (case, key)
    assert len((tmp_path / "split" / "sweep.csv").read_text().splitlines()) == 4


@pytest.mark.serial
def test_field_pictures_render_headless(tmp_path):
    pytest.importorskip("h5py", reason="h5py not installed: pictures skipped")
    from fenics_triad.gaptest.scene import load_scene
    from fenics_triad.gaptest.specimen import run_scene
    from fenics_triad.post.pictures import render_in_subprocess

    s = run_scene(load_scene(ROOT / "demos" / "gap_test_quick.toml"), tmp_path)
    env_display = os.environ.pop("DISPLAY", None)  # headless, as in CI
    try:
        files = render_in_subprocess(tmp_path)
    finally:
        if env_display is not None:
            os.environ["DISPLAY"] = env_display
    names = sorted(f.name for f in files)
    assert names == sorted(["first_matrix_damage.png", "first_yarn_rupture.png", "P_max.png",
                            "end.png"])
    import matplotlib.image as mpimg

    for f in files:
        img = mpimg.imread(f)[..., :3].mean(axis=-1)
        assert img.shape[0] > 500 and img.std() > 0.04  # not blank
    assert s["completed"]


@pytest.mark.serial
def test_accuracy_cost_quick_mode(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "accuracy_cost.py"), str(tmp_path),
                        "--quick"], env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    import csv

    with open(tmp_path / "accuracy_cost.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    finest = [row for row in rows if row["reference"] == "True"]
    assert len(finest) == 2  # one reference per group, errors measured against it
    assert all(float(row["G_f_error"]) == 0.0 for row in finest)
    assert all(float(row["wall_s"]) > 0 and row["complete"] == "True" for row in rows)
    assert (tmp_path / "pareto.png").stat().st_size > 5000
    assert (tmp_path / "accuracy_cost.md").read_text().count("\n") == 6


@pytest.mark.serial
def test_custom_knit_demo(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "custom_knit.py"), str(tmp_path)],
                       env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "rib_triads.png").stat().st_size > 10000
    rib = json.loads((tmp_path / "rib" / "summary.json").read_text())
    jersey = json.loads((tmp_path / "jersey" / "summary.json").read_text())
    assert rib["completed"] and jersey["completed"]
    assert rib["P_max_N"] != pytest.approx(jersey["P_max_N"], rel=1e-3)  # the knit matters


@pytest.mark.serial
def test_crack_parallel_study_quick_mode(tmp_path):
    """Two thickness hypotheses at 0 and 872 kPa on the quick scene: every case is run
    and kept, the side load pre-loads the held grips (F0 > 0 with it, 0 without), the
    crack-row point's ramp leaves H_xx > 0, and the docs' generated table states each
    hypothesis's trend as the figures in the result file give it."""
    hyp = ["plane_stress", "incompressible"]
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "crack_parallel_study.py"),
                        str(tmp_path), "--quick", "--sigma-xx", "0,872e3", "--hypotheses",
                        ",".join(hyp)], env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    d = json.loads((tmp_path / "crack_parallel.json").read_text())
    assert [(c["hypothesis"], c["sigma_xx_Pa"]) for c in d["cases"]] == [
        (h, s) for h in hyp for s in (0.0, 872e3)]
    for c in d["cases"]:
        s = json.loads((tmp_path / "cases" / c["hypothesis"] / f"sigma_xx_{c['sigma_xx_Pa']:g}"
                        / "summary.json").read_text())
        assert s["completed"] and c["G_f_J_m2"] == s["G_f_J_m2"]
        assert (c["F0_N"] > 0.1) if c["sigma_xx_Pa"] else (abs(c["F0_N"]) < 1e-9)
    F0 = {c["hypothesis"]: c["F0_N"] for c in d["cases"] if c["sigma_xx_Pa"]}
    assert F0["incompressible"] != pytest.approx(F0["plane_stress"], rel=1e-3)
    for p in d["points"]:
        assert (p["H_xx"] > 0) if p["sigma_xx_Pa"] else (p["H_xx"] == 0.0)
        assert p["peak_traction_Pa"] > 0 and p["work_J_m3"] > 0
    assert (tmp_path / "crack_parallel.png").stat().st_size > 10000
    # --resume takes the complete cases up (their summaries, wall time included) and
    # runs only what is missing
    again = tmp_path / "again"
    shutil.copytree(tmp_path / "cases", again / "cases")
    r = subprocess.run([sys.executable, str(ROOT / "demos" / "crack_parallel_study.py"),
                        str(again), "--quick", "--sigma-xx", "0,872e3", "--hypotheses",
                        "plane_stress", "--resume"], env=ENV, capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    resumed = json.loads((again / "crack_parallel.json").read_text())["cases"]
    assert resumed == [c for c in d["cases"] if c["hypothesis"] == "plane_stress"]
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        from make_tables import crack_parallel_table
    finally:
        sys.path.pop(0)
    table = crack_parallel_table(tmp_path / "crack_parallel.json")
    for h in hyp:
        a, b = (c for c in d["cases"] if c["hypothesis"] == h)
        word = "rises" if b["G_f_tared_J_m2"] > a["G_f_tared_J_m2"] else "falls"
        line = next(x for x in table.splitlines() if x.startswith(f"- {h},"))
        assert line.split("G_f ")[1].split("(tared: ")[1].startswith(word)
