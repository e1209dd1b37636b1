"""Bad input gets one line naming the key and the file, exit 2, and nothing in --out is
touched; a scene or mesh file is data; a signal stops a sweep; results stay safe.

Each class of the input checks has a test; the cases run the command in this process
(``cli.main``), which is what ``fenics-triad`` runs.
"""

import dataclasses
import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from mpi4py import MPI

import numpy as np
import pytest

from fenics_triad import cli
from fenics_triad.errors import InputError
from fenics_triad.gaptest.output import non_finite, strict_json
from fenics_triad.gaptest.scene import DEFAULTS, SCHEMA, Scene, load_scene, validate_scene

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "demos" / "gap_test_quick.toml"
ELASTIC = ROOT / "demos" / "elastic.toml"
CLI = [sys.executable, "-m", "fenics_triad.cli"]

GEO = """System "touch {marker}";
Point(1) = {{0, 0, 0}}; Point(2) = {{1, 0, 0}}; Point(3) = {{0, 1, 0}};
Line(1) = {{1, 2}}; Line(2) = {{2, 3}}; Line(3) = {{3, 1}};
Curve Loop(1) = {{1, 2, 3}}; Plane Surface(1) = {{1}};
"""


def _main(capsys, *argv):
    """Exit status and stderr lines of the command, run in this process."""
    status = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    return status, err


def _snapshot(d: Path) -> dict:
    return {p.relative_to(d): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _refused(capsys, tmp_path, argv, key, source):
    out = tmp_path / "out"
    status, err = _main(capsys, *argv, "--out", out, "--quiet")
    assert status == 2, err
    assert len(err) == 1 and key in err[0] and str(source) in err[0], err
    assert not out.exists()
    return err[0]


def _gmsh_mesh(path: Path, groups: bool) -> None:
    """A small square mesh written by gmsh, with or without physical groups."""
    import gmsh

    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.occ.addRectangle(-0.025, -0.025, 0, 0.05, 0.05)
    gmsh.model.occ.synchronize()
    if groups:
        gmsh.model.addPhysicalGroup(2, [1], 1)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(path))
    gmsh.finalize()


# -- files: a scene is data, a mesh is data ---------------------------------------------

@pytest.mark.serial
def test_a_geo_script_as_mesh_is_refused_and_not_run(tmp_path, capsys):
    marker = tmp_path / "ran"
    for name in ("m.geo", "M.GEO", "script.msh", "SCRIPT.MSH"):  # by extension and content
        (tmp_path / name).write_text(GEO.format(marker=marker))
        scene = tmp_path / "s.toml"
        scene.write_text(f'[mesh]\nfile = "{name}"\n')
        line = _refused(capsys, tmp_path, ["run", scene], "mesh.file", scene)
        assert ".msh" in line or "$MeshFormat" in line
    assert not marker.exists()


@pytest.mark.serial
def test_gmsh_runs_no_option_script_beside_a_mesh(tmp_path):
    """gmsh merges <file>.opt (a script) after opening a file; the mesh is read from a
    private copy, so the .opt beside it is never seen."""
    from fenics_triad.gaptest.mesh import gap_test_mesh

    marker = tmp_path / "ran"
    scene = load_scene(QUICK)
    mesh = tmp_path / "user.msh"
    import gmsh

    from fenics_triad.gaptest.mesh import build_gap_test_model

    gmsh.initialize()
    g, m = scene.geometry, scene.mesh
    build_gap_test_model(g.width, g.height, g.notch_length, g.notch_width,
                         m.far_size, m.band_size, m.band_height)
    gmsh.write(str(mesh))
    gmsh.finalize()
    Path(str(mesh) + ".opt").write_text(f'System "touch {marker}";\n')
    msh, facets = gap_test_mesh(scene.updated({"mesh.file": str(mesh)}), MPI.COMM_SELF)
    assert msh.topology.index_map(2).size_global > 100 and facets.find(2).size > 0
    assert not marker.exists()


@pytest.mark.serial
@pytest.mark.parametrize("groups", [False, True])
def test_a_mesh_without_the_physical_groups_is_refused(tmp_path, capsys, groups):
    _gmsh_mesh(tmp_path / "plain.msh", groups)
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\nfile = "plain.msh"\n')
    line = _refused(capsys, tmp_path, ["run", scene], "mesh.file", scene)
    assert "missing physical groups" in line and "TOP" in line
    assert ("2D physical group" in line) != groups


@pytest.mark.serial
def test_files_must_be_regular_utf8_and_small(tmp_path, capsys):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    assert "not a regular file" in _refused(capsys, tmp_path, ["run", fifo], "scene", fifo)
    assert "not a regular file" in _refused(capsys, tmp_path, ["run", "/dev/zero"], "scene",
                                            "/dev/zero")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 8)
    scene = tmp_path / "s.toml"
    for target, why in ((binary, "not UTF-8"), ("/dev/zero", "not a regular file")):
        scene.write_text(f'[model]\nparameters = "{target}"\n')
        assert why in _refused(capsys, tmp_path, ["run", scene], "parameters", target)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    assert "larger than" in _refused(capsys, tmp_path, ["run", big], "scene", big)


# -- numbers: one table of keys --------------------------------------------------------

NUMBERS = [
    ("loading.sigma_xx=nan", "loading.sigma_xx", "finite"),
    ("loading.sigma_xx=inf", "loading.sigma_xx", "finite"),
    ("geometry.width=1e308", "geometry.width", "(0, 10]"),
    ("geometry.thickness=1e308", "geometry.thickness", "(0, 1]"),
    ("geometry.width=" + "9" * 401, "geometry.width", "too large"),
    ("solver.max_iterations=-3", "solver.max_iterations", "[1, "),
    ("solver.max_iterations=0", "solver.max_iterations", "[1, "),
    ("solver.max_steps=" + "9" * 401, "solver.max_steps", "401 digits"),
    ("solver.stop_force_fraction=nan", "solver.stop_force_fraction", "finite"),
    ("solver.damage_cap=1.0", "solver.damage_cap", "(0, 1)"),
    ("model.h_ref=-1", "model.h_ref", "[0, 1]"),
    ("model.h_ref=nan", "model.h_ref", "finite"),
    ("model.dimension=4", "model.dimension", "2"),
    ("mesh.thickness_layers=0", "mesh.thickness_layers", "[1, "),
    ("model.quadrature_degree=true", "model.quadrature_degree", "integer"),
    ("geometry.width=1979-05-27", "geometry.width", "number"),
    ("geometry.width=[1, 2]", "geometry.width", "number"),
    ("model.strain={a = 1}", "model.strain", "string"),
    ("geometry.width=1e3", "geometry.width", "(0, 10]"),
    ("mesh.band_size=1e-5", "mesh.max_cells", "cells"),
    # hypothesis' find: band_size x band_cell_length underflowed to 0 in the estimate
    ("mesh.band_cell_length=5e-324", "mesh.max_cells", "cells"),
]


@pytest.mark.serial
@pytest.mark.parametrize("assignment, key, why", NUMBERS)
def test_every_key_is_checked_against_its_range(tmp_path, capsys, assignment, key, why):
    line = _refused(capsys, tmp_path, ["run", QUICK, "--set", assignment], key, QUICK)
    assert why in line


@pytest.mark.serial
@pytest.mark.parametrize("text, key", [
    ("E = " + "9" * 401, "parameters.matrix.E"),
    ("E = nan", "parameters.matrix.E"),
    ("E = 1e300", "parameters.matrix.E"),
    ("nu = 0.5", "parameters.matrix.nu"),
    ('E = "1.5 MPa"', "parameters.matrix.E"),
])
def test_parameters_are_finite_numbers_in_range(tmp_path, capsys, text, key):
    scene = tmp_path / "s.toml"
    scene.write_text(f"[parameters.matrix]\n{text}\n")
    _refused(capsys, tmp_path, ["run", scene], key, scene)


def test_the_schema_covers_every_key():
    """Every key has a type and either choices or a range that its default meets."""
    for section, table in SCHEMA.items():
        for key, k in table.items():
            assert k.check(f"{section}.{key}", k.default, "x") == k.default
            if isinstance(k.default, int | float) and not isinstance(k.default, bool):
                assert k.choices or k.low is not None, f"{section}.{key} has no range"
    assert validate_scene({}).sections() == DEFAULTS
    assert validate_scene({}) == Scene()


def test_an_updated_scene_is_checked_again_and_leaves_the_original():
    """Scene.updated gives a changed copy, refused by key as a file's value would be."""
    scene = load_scene(QUICK)
    wider = scene.updated({"geometry.width": 0.06, "loading.sigma_xx": 384e3})
    assert (wider.geometry.width, wider.loading.sigma_xx) == (0.06, 384e3)
    assert scene.geometry.width == 0.05 and wider.source == scene.source
    assert wider.mesh == scene.mesh
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.geometry.width = 0.06
    for bad, key in (({"geometry.width": "wide"}, "geometry.width"),
                     ({"geometry.notch_length": 0.06}, "geometry.notch_length"),
                     ({"geometry.span": 1.0}, "geometry.span")):
        with pytest.raises(InputError) as e:
            scene.updated(bad)
        assert e.value.key == key


# -- the output directory --------------------------------------------------------------

@pytest.mark.serial
@pytest.mark.parametrize("key, value, why", [
    ("model.thickness_strain", "plane_strain", "2D scenes"),
    ("model.triad_thickness_strain", "zero", "2D scenes"),
    ("mesh.file", "MESH", "generated"),
    ("mesh.thickness_layers", "3", "even")])
def test_a_solid_refuses_the_keys_of_a_sheet(tmp_path, capsys, key, value, why):
    """A 3D specimen solves its thickness strain and is generated: the 2D hypotheses
    and a (2D) mesh file are refused, not ignored; its held mid-plane halves the layers."""
    if value == "MESH":
        value = str(tmp_path / "plain.msh")
        _gmsh_mesh(Path(value), True)
    line = _refused(capsys, tmp_path, ["run", QUICK, "--set", "model.dimension=3",
                                       "--set", f"{key}={value}"], key, QUICK)
    assert why in line


@pytest.mark.serial
def test_the_symmetric_half_refuses_a_mesh_file(tmp_path, capsys):
    """A mesh file is a whole sheet: the symmetric half (generated) refuses it."""
    mesh = tmp_path / "plain.msh"
    _gmsh_mesh(mesh, True)
    line = _refused(capsys, tmp_path, ["run", QUICK, "--set", 'model.left_right="symmetric"',
                                       "--set", f"mesh.file={mesh}"], "model.left_right",
                    QUICK)
    assert "generated" in line


@pytest.mark.serial
def test_a_refused_run_leaves_an_earlier_result_as_it_was(tmp_path, capsys):
    keep = tmp_path / "keep"
    (keep / "checkpoint").mkdir(parents=True)
    for name in ("curve.csv", "summary.json", "fields.h5", "checkpoint/rank0.npz"):
        (keep / name).write_text(name)
    before = _snapshot(keep)
    _gmsh_mesh(tmp_path / "plain.msh", False)
    bad_mesh = tmp_path / "s.toml"
    bad_mesh.write_text('[mesh]\nfile = "plain.msh"\n')
    for argv in (["run", QUICK, "--set", "model.dimension=4", "--out", keep],
                 ["run", bad_mesh, "--out", keep],  # refused after the scene, at the mesh
                 ["run", QUICK, "--restart", keep]):  # no checkpoint's scene
        status, err = _main(capsys, *argv)
        assert status == 2 and len(err) == 1, err
        assert _snapshot(keep) == before


@pytest.mark.serial
def test_a_second_run_into_the_same_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time\n"
        f"fh = open({str(out / '.lock')!r}, 'a')\n"
        "fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
        "print('locked', flush=True)\n"
        "time.sleep(60)\n")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        status, err = _main(capsys, "run", ELASTIC, "--out", out, "--quiet")
        assert status == 2 and len(err) == 1 and "another fenics-triad run" in err[0]
        assert [p.name for p in out.iterdir()] == [".lock"]
    finally:
        holder.kill()
        holder.wait()
    # the lock goes with its process: the directory is free again
    with open(out / ".lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)


@pytest.mark.serial
def test_restart_of_a_complete_run_changes_nothing_and_a_damaged_checkpoint_is_refused(
        tmp_path, capsys):
    out = tmp_path / "el"
    status, _ = _main(capsys, "run", ELASTIC, "--out", out, "--quiet")
    assert status == 0 and json.loads((out / "summary.json").read_text())["completed"]
    before = _snapshot(out)
    status, err = _main(capsys, "run", ELASTIC, "--restart", out)
    assert status == 0 and any("nothing to restart" in e for e in err)
    assert _snapshot(out) == before
    # the same run, stopped, with its checkpoint cut in half
    summary = json.loads((out / "summary.json").read_text())
    (out / "summary.json").write_text(json.dumps({**summary, "completed": False}))
    npz = out / "checkpoint" / "rank0.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    before = _snapshot(out)
    status, err = _main(capsys, "run", ELASTIC, "--restart", out)
    assert status == 2 and len(err) == 1 and "damaged checkpoint" in err[0]
    assert str(npz) in err[0] and _snapshot(out) == before
    # a whole checkpoint whose record has a key this version does not know
    status, _ = _main(capsys, "run", ELASTIC, "--out", tmp_path / "el2", "--quiet")
    npz2 = tmp_path / "el2" / "checkpoint" / "rank0.npz"
    with np.load(npz2) as f:
        arrays = dict(f)
    meta = json.loads(str(arrays["meta"]))
    meta["state"]["from_a_later_version"] = 1
    np.savez(npz2, **{**arrays, "meta": np.array(json.dumps(meta))})
    summary = json.loads((tmp_path / "el2" / "summary.json").read_text())
    (tmp_path / "el2" / "summary.json").write_text(json.dumps({**summary, "completed": False}))
    before = _snapshot(tmp_path / "el2")
    status, err = _main(capsys, "run", ELASTIC, "--restart", tmp_path / "el2")
    assert status == 2 and len(err) == 1 and "from_a_later_version" in err[0]
    assert _snapshot(tmp_path / "el2") == before


def test_a_restart_reads_keys_a_checkpoint_lacks_as_their_defaults():
    from fenics_triad.gaptest import checkpoint
    scene = load_scene(QUICK)
    saved = checkpoint._comparable(scene)
    assert checkpoint._differences(saved, checkpoint._comparable(scene)) == []
    del saved["model"]["thickness_strain"]  # a checkpoint from before the key existed
    assert checkpoint._differences(saved, checkpoint._comparable(scene)) == []
    other = load_scene(QUICK, ['model.thickness_strain="incompressible"'])
    assert checkpoint._differences(saved, checkpoint._comparable(other)) == \
        ["model.thickness_strain"]
    changed = load_scene(QUICK, ["geometry.width=0.06"])
    assert checkpoint._differences(saved, checkpoint._comparable(changed)) == \
        ["geometry.width"]


# -- results ----------------------------------------------------------------------------

def test_summary_json_is_strict_and_non_finite_figures_are_found():
    data = {"P_max_N": math.inf, "W_J": np.float64("nan"), "n": 3, "split": {"a": -math.inf},
            "rows": [1.0, math.nan], "ok": 1.5}
    assert non_finite(data) == "P_max_N, W_J, split.a"
    text = strict_json(data)
    parsed = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"))
    assert parsed == {"P_max_N": None, "W_J": None, "n": 3, "split": {"a": None},
                      "rows": [1.0, None], "ok": 1.5}


@pytest.mark.serial
def test_sweep_arguments_are_checked_before_any_case(tmp_path, capsys):
    for value in (",", "", "0,nan", "0,abc"):
        status, err = _main(capsys, "sweep", QUICK, "--sigma-xx", value, "--out",
                            tmp_path / "sw", "--no-plots", "--quiet")
        assert status == 2 and len(err) == 1 and "--sigma-xx" in err[0]
    status, err = _main(capsys, "sweep", QUICK, "--sigma-xx", "0,1e9", "--out",
                        tmp_path / "sw", "--no-plots", "--quiet")
    assert status == 2 and "loading.sigma_xx" in err[0]
    status, err = _main(capsys, "sweep", QUICK, "--sigma-xx", "0,384e3", "--out",
                        tmp_path / "sw", "--no-plots", "--quiet", "--ranks-per-case", "3")
    assert status == 2 and len(err) == 1 and "--ranks-per-case" in err[0]
    assert not (tmp_path / "sw").exists()
    # a mesh file that cannot be used: refused once, before any case, even side by side
    _gmsh_mesh(tmp_path / "plain.msh", True)
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\nfile = "plain.msh"\n')
    status, err = _main(capsys, "sweep", scene, "--sigma-xx", "0,384e3", "--out",
                        tmp_path / "sw", "--no-plots", "--jobs", "2")
    assert status == 2 and len(err) == 1 and "mesh.file" in err[0]
    assert not (tmp_path / "sw").exists()


@pytest.mark.serial
@pytest.mark.parametrize("signum, jobs", [(signal.SIGINT, 1), (signal.SIGTERM, 1),
                                          (signal.SIGTERM, 2)])
def test_a_signal_stops_the_whole_sweep(tmp_path, signum, jobs):
    out = tmp_path / "sw"
    # small steps: the case lasts long after its tenth row, where the signal comes
    p = subprocess.Popen(CLI + ["sweep", str(QUICK), "--sigma-xx", "0,384e3", "--out", str(out),
                                "--no-plots", "--jobs", str(jobs), "--set",
                                "solver.damage_tolerance=0.02"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         # a shell's background job starts with SIGINT ignored, and a child
                         # inherits that: the sweep starts as it would from a terminal
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    curve = out / "sigma_xx_0" / "curve.csv"
    t0 = time.time()
    while not (curve.is_file() and len(curve.read_text().splitlines()) > 10):
        assert p.poll() is None and time.time() - t0 < 300, p.stderr.read() if p.stderr else ""
        time.sleep(0.2)
    p.send_signal(signum)
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 3, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    if jobs == 1:  # the next case never starts
        assert "not run" in stderr and not (out / "sigma_xx_384000").exists()
    cases = sorted(out.glob("sigma_xx_*/summary.json"))
    assert cases and all(not json.loads(c.read_text())["completed"] for c in cases)
    summary = json.loads((out / "sigma_xx_0" / "summary.json").read_text())
    assert summary["n_steps"] == len(curve.read_text().splitlines()) - 1
    assert all(ln.split(",")[4] == "False"
               for ln in (out / "sweep.csv").read_text().splitlines()[1:])


@pytest.mark.serial
def test_cases_side_by_side_give_the_serial_curves(tmp_path):
    for jobs in (1, 2):
        r = subprocess.run(CLI + ["sweep", str(QUICK), "--sigma-xx", "0,384e3", "--out",
                                  str(tmp_path / f"j{jobs}"), "--no-plots", "--jobs", str(jobs),
                                  "--progress", "none"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr

    def rows(path):  # every column but wall_s
        return [ln.rsplit(",", 1)[0] for ln in path.read_text().splitlines()]
    for case in ("sigma_xx_0", "sigma_xx_384000"):
        assert rows(tmp_path / "j1" / case / "curve.csv") == \
            rows(tmp_path / "j2" / case / "curve.csv")


def test_help_lists_the_exit_statuses_and_version(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    assert all(f"  {code}  " in text for code in (0, 2, 3))
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert capsys.readouterr().out.startswith("fenics-triad ")


def test_set_reaches_tables_in_tables():
    from fenics_triad.gaptest.scene import apply_override

    data = {"geometry": {"width": 0.05}}
    apply_override(data, "parameters.matrix.E=2e6")
    apply_override(data, "loading.sigma_xx=384e3")
    assert data == {"geometry": {"width": 0.05}, "parameters": {"matrix": {"E": 2e6}},
                    "loading": {"sigma_xx": 384e3}}
    with pytest.raises(InputError, match="geometry.width: is not a table"):
        apply_override(data, "geometry.width.x=1")


def test_every_option_has_help_and_no_markup(capsys):
    import argparse

    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest}: no help"
        assert "``" not in p.format_help() and "exit status" in p.format_help()
    assert "``" not in parser.format_help()


@pytest.mark.serial
def test_progress_goes_to_stderr_wherever_it_goes(tmp_path):
    """Output to files (no terminal): progress lines on stderr, the summary on stdout;
    --progress none prints no progress."""
    for mode, lines in (("log", True), ("none", False)):
        out, so, se = tmp_path / mode, tmp_path / f"{mode}.out", tmp_path / f"{mode}.err"
        with open(so, "w") as fo, open(se, "w") as fe:
            r = subprocess.run(CLI + ["run", str(ELASTIC), "--out", str(out), "--progress",
                                      mode, "--progress-interval", "0"], stdout=fo, stderr=fe)
        assert r.returncode == 0
        steps = json.loads((out / "summary.json").read_text())["n_steps"]
        progress = [ln for ln in se.read_text().splitlines() if ln.startswith("step ")]
        assert len(progress) == (steps if lines else 0)
        assert all(" N (max " in ln and "grip" in ln for ln in progress)
        assert "complete" in so.read_text().splitlines()[-1]


def test_a_restarted_run_s_progress_keeps_the_largest_force_before_it():
    """After a restart the progress line's P_max is the run's, not the restart's own."""
    import io

    from fenics_triad.gaptest.progress import Progress
    stream = io.StringIO()
    progress = Progress(MPI.COMM_WORLD, "log", 0.0, stream=stream)
    progress.resume(67.5)
    row = dict(step=954, phase="opening", control="dissipation", displacement_m=7.1e-3,
               force_N=20.2, max_omega_matrix=1.0, max_omega_yarn=0.5, wall_s=895.0)
    progress(row)
    progress(dict(row, step=955, force_N=70.0))
    if MPI.COMM_WORLD.rank == 0:  # progress prints on rank 0 only
        lines = stream.getvalue().splitlines()
        assert "(max 67.500)" in lines[0] and "(max 70.000)" in lines[1]


def test_docker_builds_from_the_set_up_of_a_bare_machine():
    """The image installs scripts/debian-packages.txt and runs scripts/setup.sh, the same
    as a bare machine, and the host's .venv and results stay out of its context."""
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    assert "scripts/debian-packages.txt" in dockerfile and "bash scripts/setup.sh" in dockerfile
    assert "scripts/debian-packages.txt" in setup
    ignored = {ln.strip() for ln in (ROOT / ".dockerignore").read_text().splitlines()
               if ln.strip() and not ln.startswith("#")}
    assert {".venv/", "results/"} <= ignored
    packages = (ROOT / "scripts" / "debian-packages.txt").read_text().split()
    assert "python3-dolfinx" in packages and "openmpi-bin" in packages
