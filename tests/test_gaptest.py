import csv
import datetime as dt
import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

from mpi4py import MPI

import dolfinx
import numpy as np
import pytest

from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import run_scene

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "demos" / "gap_test_quick.toml"
CLI = [sys.executable, "-m", "fenics_triad.cli"]


def _curve(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r["displacement_m"]), float(r["force_N"])] for r in rows])



def test_quick_scene_runs_to_separation(shared_tmp):
    out = shared_tmp("quick")
    s = run_scene(load_scene(QUICK), out)
    assert s["completed"] and s["stop_reason"] == "separation"
    # where and when: what the docs' tables name
    run = json.loads((out / "summary.json").read_text())["run"]
    assert run["ranks"] == MPI.COMM_WORLD.size and run["cores"] >= 1
    assert abs(dt.date.fromisoformat(run["date_utc"]) - dt.datetime.now(dt.UTC).date()) \
        <= dt.timedelta(days=1)
    assert run["dolfinx"] == dolfinx.__version__
    c = _curve(out / "curve.csv")
    assert len(c) == s["n_steps"]
    assert c[-1, 1] < 0.01 * s["P_max_N"]  # separation: force below 1% of P_max
    i_peak = int(np.argmax(c[:, 1]))
    assert np.diff(c[i_peak:, 0]).min() < 0  # the grip went back: a snap-back was passed
    # the computed path's area, snap-back loops included
    W_path = np.sum(0.5 * (c[1:, 1] + c[:-1, 1]) * np.diff(c[:, 0])) + 0.5 * c[0, 1] * c[0, 0]
    assert s["W_path_J"] == pytest.approx(W_path, rel=1e-6)
    # G_f = W / (C0 H0), W the area under the curve a displacement-controlled machine
    # records (eq. 1): the snap-back becomes a drop at the largest travel, so W is the
    # area under the force against the running maximum of the grip travel
    lam = np.concatenate([[0.0], c[:, 0]])
    P = np.concatenate([[0.0], c[:, 1]])
    top = np.maximum.accumulate(lam)
    new = np.diff(top) > 0
    on_top = lam[:-1] >= top[:-1]  # the step starts at the largest travel: trapezoid
    dW = np.where(new, np.where(on_top, 0.5 * (P[1:] + P[:-1]), P[1:]) * np.diff(top), 0.0)
    W = dW.sum()
    assert s["W_J"] == pytest.approx(W, rel=1e-6)
    # no potential (geometric stage on): each unstable jump books the secant energy its
    # damage growth releases, a part of the per-cell account
    regions = (s["dissipated_crack_row_J"] + s["dissipated_band_off_row_J"]
               + s["dissipated_outside_band_J"])
    assert s["n_unstable_jumps"] > 0 and np.isnan(s["dissipated_J"])
    assert 0.0 <= s["least_jump_release_J"] <= s["energy_released_in_jumps_J"] / \
        s["n_unstable_jumps"] and s["energy_released_in_jumps_J"] < regions
    assert s["W_J"] > s["W_path_J"]  # the loop the machine cannot follow is not recovered
    # W to the peak: the same sum over the steps up to P_max's (row step_P_max, 1-based)
    k = s["step_P_max"]
    W_peak = dW[:k].sum()
    assert c[k - 1, 1] == pytest.approx(s["P_max_N"], rel=1e-9)  # csv: 10 digits
    # (on this scene W gains nothing after the peak: the two are equal)
    assert s["W_to_P_max_J"] == pytest.approx(W_peak, rel=1e-6)
    assert s["W_to_P_max_J"] <= s["W_J"]
    assert s["grip_travel_max_m"] == pytest.approx(c[:, 0].max(), rel=1e-9)
    assert s["G_f_J_m2"] == pytest.approx(W / (0.016 * 1.5e-3), rel=1e-6)
    assert (out / "fields.xdmf").exists() and (out / "summary.json").exists()
    if MPI.COMM_WORLD.rank == 0:
        _check_fields(out, s, c)


def _check_fields(out, s, curve):
    """fields.xdmf read back: named fields with units, times = steps incl. the stages."""
    import xml.etree.ElementTree as ET

    import h5py

    root = ET.parse(out / "fields.xdmf").getroot()
    times, paths = {}, {}
    for grid in root.iter("Grid"):
        t, attr = grid.find("Time"), grid.find("Attribute")
        if t is None or attr is None:
            continue
        name = attr.get("Name")
        times.setdefault(name, []).append(float(t.get("Value")))
        paths.setdefault(name, []).append(attr.find("DataItem").text.strip())
    assert set(times) == {"displacement_m", "omega_matrix", "omega_yarn_max",
                          "omega_yarn_mean", "sigma_xx_Pa", "sigma_yy_Pa",
                          "dissipated_energy_J_m3"}
    steps = times["displacement_m"]
    assert all(times[k] == steps for k in times) and steps == sorted(steps)
    for stage in ("step_first_matrix_damage", "step_first_yarn_rupture", "step_P_max",
                  "n_steps"):
        assert float(s[stage]) in steps, stage
    with h5py.File(out / "fields.h5", "r") as h5:
        def data(name, k):
            return np.asarray(h5[paths[name][k].split(":", 1)[1]])
        u = data("displacement_m", -1)
        x = np.asarray(h5["/Mesh/mesh/geometry"])
        # bottom grip fixed, top grip at the last step's displacement
        top, bottom = np.isclose(x[:, 1], x[:, 1].max()), np.isclose(x[:, 1], x[:, 1].min())
        assert np.allclose(u[top, 1], curve[-1, 0], rtol=1e-9)
        assert np.allclose(u[bottom, 1], 0.0, atol=1e-15)
        for name in ("omega_matrix", "omega_yarn_max", "omega_yarn_mean"):
            w = data(name, -1)
            assert w.min() >= 0.0 and w.max() <= 1.0
        assert data("omega_yarn_max", -1).max() >= 0.99  # separated: ruptured yarns
        # beyond the tips the crack is the structured row |y| < s/2, all of it broken and
        # nothing else (a crack wandering off the row fails this)
        t = np.asarray(h5["/Mesh/mesh/topology"])
        centre, p = x[t].mean(axis=1), x[t][:, :, :2]
        a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
        band, x0 = 2e-3, 0.008 + 2e-3  # the quick scene's band_size; notch tip + one cell
        broken = (data("omega_matrix", -1)[:, 0] > 0.99) & (np.abs(centre[:, 0]) > x0)
        assert np.abs(centre[broken, 1]).max() < band / 2
        assert area[broken].sum() == pytest.approx(2 * (0.025 - x0) * band, rel=1e-9)
        # the dissipation density integrates to the summary's regions, is nowhere negative
        # (damage only grows, and lowers the secant energy), and the crack row holds most
        # of it (the band localises)
        d = data("dissipated_energy_J_m3", -1)[:, 0] * area * 1.5e-3
        row = np.abs(centre[:, 1]) < band / 2
        regions = (s["dissipated_crack_row_J"], s["dissipated_band_off_row_J"],
                   s["dissipated_outside_band_J"])
        assert d.sum() == pytest.approx(sum(regions), rel=1e-9)
        assert sum(s["dissipated_by_distance_row_J"]) == pytest.approx(sum(regions), rel=1e-9)
        assert d[row].sum() == pytest.approx(s["dissipated_crack_row_J"], rel=1e-9)
        assert d.min() >= -1e-12 * d.max()
        assert s["dissipated_crack_row_J"] > 0.8 * sum(regions)


MPIRUN = [shutil.which("mpirun"), "-n", "2", "--oversubscribe"]
MPI_ENV = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")


@pytest.mark.serial
def test_two_ranks_give_the_serial_curve(tmp_path):
    """The whole curve serially and on 2 ranks; the 2-rank run stopped after 30 opening
    steps and restarted, which needs the same partition in both (the restart refuses
    another)."""
    base = CLI + ["run", str(QUICK), "--quiet"]
    r = subprocess.run(base + ["--out", str(tmp_path / "s")], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(MPIRUN + base + ["--out", str(tmp_path / "p"), "--set",
                                        "solver.max_steps=30"],
                       env=MPI_ENV, capture_output=True, text=True, timeout=600)
    assert r.returncode == 3 and r.stderr.count("solver stopped") == 1, r.stderr[-2000:]
    r = subprocess.run(MPIRUN + base + ["--restart", str(tmp_path / "p")], env=MPI_ENV,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    a, b = _curve(tmp_path / "s" / "curve.csv"), _curve(tmp_path / "p" / "curve.csv")
    assert a.shape == b.shape
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6 * np.abs(a).max())
    sa = json.loads((tmp_path / "s" / "summary.json").read_text())
    sb = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert sb["G_f_J_m2"] == pytest.approx(sa["G_f_J_m2"], rel=1e-6)
    # the dissipation by place: per-cell sums over the partition
    np.testing.assert_allclose(sb["dissipated_by_distance_row_J"],
                               sa["dissipated_by_distance_row_J"], rtol=1e-6,
                               atol=1e-9 * sum(sa["dissipated_by_distance_row_J"]))


BAD = [
    ("[geometry]\nthickness = -1.5e-3\n", "geometry.thickness"),
    ("[geometry]\nnotch_length = 0.05\n", "geometry.notch_length"),
    ("[mesh]\nband_size = 0.0\n", "mesh.band_size"),
    ("[loading]\nsigma_xx = \"384 kPa\"\n", "loading.sigma_xx"),
    ("[loading]\nsigmaxx = 1.0\n", "loading.sigmaxx"),
    ("[geometry\nwidth = 1\n", "scene"),
    ("[mesh]\nfile = \"missing.msh\"\n", "mesh.file"),
    ("[parameters.matrix]\nnu = 0.7\n", "matrix.nu"),
    ("[model]\nstrain = \"log\"\n", "model.strain"),
    ("[mesh]\nband_size = 6.0e-3\nfar_size = 8.0e-3\n", "mesh.band_size"),
    ("[mesh]\nfile = \"corrupt.msh\"\n", "mesh.file"),
    ("[parameters.matrix]\neps_mc = 0.8\neps_mf = 0.7\n", "matrix.eps_mc"),
    ("[loading]\nsigma_xx = \"2 * 384e3\"\n", "loading.sigma_xx"),  # data, not code
    ("[geometry]\nnotch_length = 0.05\nwidth = 0.05\n", "geometry.notch_length"),
    ("[solver]\nrtol = 0\n", "solver.rtol"),
    ("[geometry]\nclip_gap = 5.0e-4\n", "geometry.clip_gap"),  # clip end inside the crack row
    ("[mesh]\nband_size = 4.0e-3\nband_height = 3.0e-3\n", "mesh.band_size"),
    ("[mesh]\nband_cell_length = -1.0e-3\n", "mesh.band_cell_length"),
    ("[mesh]\nnotch_size = 1.0\n", "mesh.notch_size"),
    ("[model]\nband_start = \"tip\"\n", "model.band_start"),
    ("[mesh]\nfile = \"script.geo\"\n", "mesh.file"),  # a script: refused, never run
    ("[geometry]\nthickness = 1e308\n", "geometry.thickness"),  # overflowed to inf
    ("[loading]\nsigma_xx = nan\n", "loading.sigma_xx"),
    ("[parameters.matrix]\nE = " + "9" * 401 + "\n", "matrix.E"),
]


@pytest.mark.serial
@pytest.mark.parametrize("text, key", BAD)
def test_bad_input_exits_2_with_one_line(tmp_path, text, key):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    (tmp_path / "corrupt.msh").write_bytes(b"$MeshFormat\n4.1 0 8\ngarbage\x00\x01\n")
    marker = tmp_path / "ran"
    (tmp_path / "script.geo").write_text(f'System "touch {marker}";\n')
    out = tmp_path / "out"
    r = subprocess.run(CLI + ["run", str(scene), "--out", str(out), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert key in lines[0] and str(scene) in lines[0]
    assert not (out / "summary.json").exists() and not marker.exists()


@pytest.mark.serial
def test_bad_input_under_mpirun_is_reported_once(tmp_path):
    scene = tmp_path / "bad.toml"
    scene.write_text(BAD[0][0])
    r = subprocess.run(MPIRUN + CLI + ["run", str(scene), "--out", str(tmp_path / "out")],
                       env=MPI_ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.count("fenics-triad: error:") == 1 and BAD[0][1] in r.stderr


def test_energy_balance_before_damage(shared_tmp):
    """External work (grip and clips) = stored energy while nothing has damaged, to 0.5%.
    Needs a potential, so the geometric stage is off. The same run's load-cell zero:
    :func:`_check_load_cell_zero`.
    """
    out = shared_tmp("energy")
    scene = load_scene(QUICK, ["model.geometric_stage=false", "loading.sigma_xx=384e3",
                               "solver.max_steps=8"])
    s = run_scene(scene, out)
    assert not s["completed"] and "max_steps" in s["stop_reason"]
    with open(out / "curve.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["max_omega_yarn"]) == 0.0
                and float(r["max_omega_matrix"]) == 0.0]
    assert len(rows) >= 4  # ramp and opening steps
    for r in rows:
        ext, stored = float(r["external_work_J"]), float(r["stored_energy_J"])
        assert ext > 0
        assert abs(ext - stored - float(r["dissipated_J"])) <= 5e-3 * ext
    _check_load_cell_zero(out, s)


def _check_load_cell_zero(out, s):
    """F0_N is the grip force at the ramp's last step: positive (the grips, held in y,
    stop the sheet's Poisson contraction under sigma_xx) and below nu sigma_xx W H0 (a
    sheet held along its whole width). The tared figures are the curve's force less F0:
    P_max and W recomputed from curve.csv."""
    with open(out / "curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    ramp = [r for r in rows if r["phase"] == "ramp"]
    F0 = float(ramp[-1]["force_N"])
    scene = load_scene(QUICK)
    g = scene.geometry
    assert s["F0_N"] == pytest.approx(F0, rel=1e-9)
    assert 0 < F0 < 0.49 * 384e3 * g.width * g.thickness
    u = np.array([0.0] + [float(r["displacement_m"]) for r in rows if r["phase"] != "ramp"])
    P = np.array([F0] + [float(r["force_N"]) for r in rows if r["phase"] != "ramp"])
    assert s["P_max_tared_N"] == pytest.approx(P.max() - F0, rel=1e-9)
    assert np.all(np.diff(u) > 0)  # before damage the grip only opens
    W_tared = float(np.sum(0.5 * (P[1:] + P[:-1] - 2 * F0) * np.diff(u)))
    assert s["W_tared_J"] == pytest.approx(W_tared, rel=1e-6)
    C0H0 = g.notch_length * g.thickness
    assert s["G_f_tared_J_m2"] == pytest.approx(W_tared / C0H0, rel=1e-6)


@pytest.mark.serial
def test_halving_the_step_tolerance_moves_P_max_and_G_f_below_2_percent(tmp_path):
    """The method's own error (issue: < 2% when its step is halved), quick scene, from the
    default tolerance 0.1."""
    s = [run_scene(load_scene(QUICK, ['solver.scheme="staggered"', "solver.stagger_tolerance=3e-3",
                                      f"solver.damage_tolerance={t}"]), tmp_path / str(t))
         for t in (0.1, 0.05)]
    assert all(x["completed"] for x in s)
    assert s[1]["n_steps"] > s[0]["n_steps"]  # the tolerance did shorten the steps
    assert s[1]["P_max_N"] == pytest.approx(s[0]["P_max_N"], rel=0.02)
    assert s[1]["G_f_J_m2"] == pytest.approx(s[0]["G_f_J_m2"], rel=0.02)


def test_the_symmetric_half_carries_the_whole_specimen_s_load(shared_tmp):
    """model.left_right "symmetric": the right half x >= 0 with u_x = 0 on the cut. Its
    doubled force follows the whole specimen's through the sigma_xx ramp (the Poisson
    pre-load F0) and the elastic opening, within the two meshes' difference (a half
    with its cut free, or its force not doubled, is far off); one crack tip stands for
    both."""
    # the far field finer than the quick scene's: the two meshes' grading apart
    keys = ["loading.sigma_xx=384e3", "solver.max_steps=3", "mesh.far_size=4e-3"]
    out = {}
    for lr in ("whole", "symmetric"):
        d = shared_tmp(f"left_right_{lr}")
        s = run_scene(load_scene(QUICK, keys + [f'model.left_right="{lr}"']), d)
        assert s["n_steps"] >= 3
        with open(d / "curve.csv") as fh:
            out[lr] = s, _curve(d / "curve.csv"), list(csv.DictReader(fh))
    (whole, cw, _), (half, ch, rows) = out["whole"], out["symmetric"]
    assert half["n_dofs"] < 0.7 * whole["n_dofs"]
    assert half["F0_N"] > 1.0
    assert half["F0_N"] == pytest.approx(whole["F0_N"], rel=5e-3)
    # the elastic opening: force against grip travel
    opening = ch[:, 1] > 2 * half["F0_N"]
    assert opening.sum() >= 2
    assert ch[opening, 1] == pytest.approx(np.interp(ch[opening, 0], cw[:, 0], cw[:, 1]),
                                           rel=5e-3)
    assert all(r["crack_left_m"] == r["crack_right_m"] for r in rows)


def test_passes_that_halving_does_not_settle_are_not_cut_again(tmp_path, monkeypatch, caplog):
    """Staggered passes whose change halving the step does not reduce are finished at the
    step (the jump rule), and the next step is not cut for them again: cutting every
    step and growing back locked the step size (reference scene, 0 kPa: 47 of 60 steps
    at 0.05 um). Made visible here by passes that never report settling."""
    from fenics_triad.fem.solver import BorderedNewton
    real = BorderedNewton.stagger

    def unsettled(self, *args, **kwargs):
        res, err, passes = real(self, *args, **kwargs)
        return res, (max(err, 0.1) if passes else err), passes

    monkeypatch.setattr(BorderedNewton, "stagger", unsettled)
    caplog.set_level(logging.DEBUG, logger="fenics_triad.gaptest.controller")
    scene = load_scene(QUICK, ['solver.scheme="staggered"', "solver.max_steps=80"])
    s = run_scene(scene, tmp_path / "s", MPI.COMM_SELF)
    assert s["n_steps"] >= 80  # the run went on
    cut = {int(m.split()[1]) for m in caplog.messages
           if m.startswith("step ") and "staggering error" in m}
    with open(tmp_path / "s" / "curve.csv") as fh:
        rows = {int(r["step"]): r for r in csv.DictReader(fh)}
    tol = scene.solver.stagger_tolerance

    def unsettled_at(n):  # accepted with its passes unsettled: by the jump rule
        return float(rows[n]["implex_error"]) > tol

    # a step is cut for its passes only after a step whose passes settled
    assert cut and all(not unsettled_at(n - 1) for n in cut), sorted(cut)
    # and steps after a jump went on at their size (before: each was cut, once)
    held = [n for n in rows if n - 1 in rows and unsettled_at(n - 1) and unsettled_at(n)]
    assert len(held) > 20


@pytest.mark.parametrize("axis", ["strain", "opening"])
def test_energy_balance_through_fracture(shared_tmp, axis):
    """To separation: external work = stored + dissipated within 0.5%, the dissipation
    int Y d(omega) by the trapezoid rule along the path; the unstable jumps (steps no
    smaller step resolves, or whose two ends release more than 3x apart) release a
    non-negative energy, which they dissipate. Along the opening the last of the ligament
    snaps within one step that the predictor's error does not see; the trapezoid would
    over-count its dissipation."""
    out = shared_tmp(f"energy_fracture_{axis}")
    # The default damage tolerance 0.1 and max_step halved:
    # the step control bounds the predictor's error, not the damage increment whose
    # Y d(omega) the trapezoid rule integrates, so the balance's error follows the step
    s = run_scene(load_scene(QUICK, ["model.geometric_stage=false", 'solver.scheme="staggered"',
                                     "solver.stagger_tolerance=3e-3", "solver.max_step=2.5e-4",
                                     f'model.band_axis="{axis}"']),
                  out)
    assert s["completed"]
    assert s["energy_balance_error"] < 5e-3
    assert s["dissipated_J"] > 0.9 * s["external_work_J"]  # the work went into fracture
    assert s["n_unstable_jumps"] > 0 and s["least_jump_release_J"] >= 0.0
    # the balance checks the part the path resolves (yarn ruptures in the coarse band of
    # this scene are snaps)
    assert s["dissipated_J"] - s["energy_released_in_jumps_J"] > 0.1 * s["dissipated_J"]
    # per cell the same account: the regions add up to it, jumps included
    regions = (s["dissipated_crack_row_J"] + s["dissipated_band_off_row_J"]
               + s["dissipated_outside_band_J"])
    assert regions == pytest.approx(s["dissipated_J"], rel=1e-9)
    assert s["dissipated_matrix_J"] + s["dissipated_yarn_J"] == pytest.approx(regions, rel=1e-9)
    assert min(s["dissipated_matrix_J"], s["dissipated_yarn_J"]) > 0  # both broke


@pytest.mark.slow  # three reference runs, about 15 minutes serially
def test_crack_band_makes_G_f_mesh_objective(tmp_path):
    """Reference scene (each law's band branch from the crack-row point's peak, cells
    0.5 mm long along the ligament and at the slot): G_f within 5% when its band, h_ref/4,
    is refined 2x and 4x."""
    ref = ROOT / "demos" / "gap_test.toml"
    s = [run_scene(load_scene(ref, [f"mesh.band_size={b}"]), tmp_path / f"b{b}",
                   MPI.COMM_SELF) for b in (1e-3, 5e-4, 2.5e-4)]
    assert all(x["completed"] for x in s)
    assert s[2]["n_dofs"] > s[1]["n_dofs"] > s[0]["n_dofs"]
    for x in s[1:]:
        assert x["G_f_J_m2"] == pytest.approx(s[0]["G_f_J_m2"], rel=0.05)


@pytest.mark.slow  # two reference runs at 872 kPa, 8 min
def test_the_clip_ends_snaps_are_traced_where_the_release_is_measured_everywhere(tmp_path):
    """Reference scene at 872 kPa: the coarse cells at the clips' ends snap while the
    tips run. Measured over the whole specimen (the scene's release_region), dissipation
    control traces those snaps and reaches separation with no unstable jump; measured
    in the band, which leaves those cells out, they end in jumps. Both give the same
    P_max and G_f (the jumps end where the traced snaps do)."""
    ref = ROOT / "demos" / "gap_test.toml"
    runs = {region: run_scene(load_scene(ref, ["loading.sigma_xx=872e3",
                                               f'solver.release_region="{region}"']),
                              tmp_path / region, MPI.COMM_SELF) for region in ("all", "band")}
    assert all(s["completed"] and s["stop_reason"] == "separation" for s in runs.values())
    assert runs["all"]["n_unstable_jumps"] == 0
    assert runs["band"]["n_unstable_jumps"] >= 1
    for key in ("P_max_N", "G_f_J_m2"):
        assert runs["all"][key] == pytest.approx(runs["band"][key], rel=5e-3), key


@pytest.mark.slow  # two reference runs, 4 min
@pytest.mark.xfail(strict=True, reason="measured (staggered, structured band): G_f 10386 -> "
                   "8573 J/m^2 (-17%) from h_ref/2 to h_ref/4")
def test_post_onset_band_energy_makes_G_f_mesh_objective(tmp_path):
    """band_energy "post_onset" keeps only the energy after each law's onset: G_f within 5%
    when the band is refined 2x, h_ref/2 -> h_ref/4, is expected to fail."""
    ref = ROOT / "demos" / "gap_test.toml"
    s = [run_scene(load_scene(ref, [f"mesh.band_size={b}", 'model.band_energy="post_onset"',
                                    'model.band_start="onset"', 'solver.scheme="staggered"',
                                    'solver.control="crack_opening"',
                                    "solver.damage_tolerance=0.2"]),
                   tmp_path / f"b{b}", MPI.COMM_SELF) for b in (2e-3, 1e-3)]
    assert all(x["completed"] for x in s)
    assert s[1]["G_f_J_m2"] == pytest.approx(s[0]["G_f_J_m2"], rel=0.05)


@pytest.mark.serial
def test_unwritable_output_directory_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = subprocess.run(CLI + ["run", str(QUICK), "--out", str(blocker / "out"), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "output.directory" in r.stderr and str(blocker / "out") in r.stderr


@pytest.mark.serial
def test_restart_reproduces_the_uninterrupted_curve(tmp_path):
    """Stop after 20 opening steps (exit 3), restart: the curve of one uninterrupted run."""
    base = CLI + ["run", str(QUICK), "--quiet", "--set", "loading.sigma_xx=384e3"]
    r = subprocess.run(base + ["--out", str(tmp_path / "a"), "--set", "solver.max_steps=20"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3, r.stderr
    first = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert not first["completed"] and first["n_steps"] == 23  # 3 ramp + 20 opening
    r = subprocess.run(base + ["--restart", str(tmp_path / "a")], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    r = subprocess.run(base + ["--out", str(tmp_path / "b")], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr

    def rows(d):  # every column but wall_s
        return [ln.rsplit(",", 1)[0] for ln in (d / "curve.csv").read_text().splitlines()]
    a, b = rows(tmp_path / "a"), rows(tmp_path / "b")
    assert len(a) > 24 and a == b
    sa = json.loads((tmp_path / "a" / "summary.json").read_text())
    sb = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert sa["G_f_J_m2"] == sb["G_f_J_m2"] and sa["n_newton"] == sb["n_newton"]
    # the cost counts over both runs: factorisations (the restart's first solve factorises
    # afresh) and a wall clock that goes on from the first run's
    assert sb["n_factorisations"] <= sa["n_factorisations"] <= sb["n_factorisations"] + 1
    wall = [float(ln.rsplit(",", 1)[1]) for ln in
            (tmp_path / "a" / "curve.csv").read_text().splitlines()[1:]]
    assert all(t1 >= t0 for t0, t1 in zip(wall, wall[1:])) and sa["wall_s"] >= wall[-1]
    # a different scene may not continue the checkpoint
    r = subprocess.run(base + ["--restart", str(tmp_path / "a"), "--set",
                               "geometry.thickness=2e-3"], capture_output=True, text=True)
    assert r.returncode == 2 and "geometry" in r.stderr and len(r.stderr.splitlines()) == 1
    # a complete run restarts to nothing, and stays as it was
    before = {f: f.read_bytes() for f in (tmp_path / "a").rglob("*") if f.is_file()}
    r = subprocess.run(base + ["--restart", str(tmp_path / "a")], capture_output=True, text=True)
    assert r.returncode == 0 and "nothing to restart" in r.stderr
    assert {f: f.read_bytes() for f in (tmp_path / "a").rglob("*") if f.is_file()} == before
    # nor another partition with arrays of the same sizes (here: the cells in reverse
    # order), in a run that is not complete
    summary = tmp_path / "a" / "summary.json"
    summary.write_text(json.dumps({**json.loads(summary.read_text()), "completed": False}))
    ck = tmp_path / "a" / "checkpoint" / "rank0.npz"
    data = dict(np.load(ck))
    data["midpoints"] = data["midpoints"][::-1]
    np.savez(ck, **data)
    r = subprocess.run(base + ["--restart", str(tmp_path / "a")], capture_output=True, text=True)
    assert r.returncode == 2 and "partition" in r.stderr and len(r.stderr.splitlines()) == 1


@pytest.mark.serial
def test_compile_fills_the_cache_so_that_runs_compile_nothing(tmp_path):
    """``fenics-triad compile SCENE``, twice at once on one empty cache (two processes
    filling it stay safe: both finish, each form compiled once), leaves every form a run
    of the scene needs in the cache: runs without and with a side load, and one on two
    ranks, add no entry to it."""
    cache = tmp_path / "cache"
    env = dict(MPI_ENV, FENICS_TRIAD_JIT_CACHE=str(cache))
    compiles = [subprocess.Popen(CLI + ["compile", str(QUICK)], env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
                for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in compiles]
    assert [p.returncode for p in compiles] == [0, 0], [o[1][-2000:] for o in outs]
    assert all("sigma_xx != 0" in err and str(cache) in out for out, err in outs)
    entries = sorted(cache.glob("*.c.cached"))
    assert entries and not list(cache.glob("*.c.failed"))
    assert len(list(cache.glob("*.c"))) == len(entries)  # every compile finished
    for k, extra in enumerate([[], ["--set", "loading.sigma_xx=872e3"]]):
        r = subprocess.run(CLI + ["run", str(QUICK), "--out", str(tmp_path / str(k)), "--quiet",
                                  "--set", "solver.max_steps=2", *extra], env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 3 and "max_steps" in r.stderr, r.stderr[-2000:]
    r = subprocess.run(MPIRUN + CLI + ["run", str(QUICK), "--out", str(tmp_path / "p"),
                                       "--quiet", "--set", "solver.max_steps=2"], env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 3 and "max_steps" in r.stderr, r.stderr[-2000:]
    assert sorted(cache.glob("*.c.cached")) == entries


def test_petsc_lu_gives_the_mumps_curve_on_one_rank_and_is_refused_on_more(tmp_path):
    """solver.linear_solver = "petsc" (PETSc's own LU, no pivoting) gives the quick
    scene's MUMPS curve at 872 kPa to Newton's tolerance; on more ranks the scene is
    refused, naming the key, before any form is built."""
    from fenics_triad.errors import InputError
    from fenics_triad.gaptest.specimen import GapTest

    comm = MPI.COMM_WORLD
    side = "loading.sigma_xx=872e3"
    scene = load_scene(QUICK, [side, 'solver.linear_solver="petsc"'])
    if comm.size > 1:
        with pytest.raises(InputError, match="solver.linear_solver"):
            GapTest(scene, comm)
        return
    petsc = run_scene(scene, tmp_path / "petsc")
    mumps = run_scene(load_scene(QUICK, [side]), tmp_path / "mumps")
    assert petsc["completed"] and mumps["completed"]
    assert petsc["n_steps"] == mumps["n_steps"]
    for key in ("P_max_N", "G_f_J_m2", "W_J"):
        assert petsc[key] == pytest.approx(mumps[key], rel=1e-5), key


def test_auto_lu_is_petsc_on_one_rank_and_mumps_on_more():
    """solver.linear_solver = "auto" factorises with PETSc's LU on one rank and with
    MUMPS' on more; GapTest names the one used (summary.json's linear_solver)."""
    from fenics_triad.gaptest.specimen import GapTest

    comm = MPI.COMM_WORLD
    gap_test = GapTest(load_scene(QUICK, ['solver.linear_solver="auto"']), comm)
    expected = "petsc" if comm.size == 1 else "mumps"
    assert gap_test.solver.linear.kind == expected
    assert gap_test.linear_solver == expected
