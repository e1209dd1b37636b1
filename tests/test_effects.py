"""A scene simulates only the effects it calls for."""

import csv
from pathlib import Path

import numpy as np
import pytest

from fenics_triad.gaptest.scene import load_scene
from fenics_triad.gaptest.specimen import GapTest, run_scene

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "demos" / "gap_test_quick.toml"
OFF = ["model.matrix_damage=false", "model.yarn_axial_damage=false",
       "model.yarn_transverse_damage=false"]



def test_elastic_scene_has_no_history_and_no_damage_terms():
    gap_test = GapTest(load_scene(QUICK, OFF))
    p = gap_test.problem
    assert not p.has_history and gap_test.model.n_history == 0
    coeffs = p.R_internal.coefficients()
    assert all(c.function_space == p.W for c in coeffs)  # no Quadrature history in the form
    full = GapTest(load_scene(QUICK))
    assert full.model.n_history == 1 + 2 * len(full.model.triads)
    assert any(c.function_space != full.problem.W for c in full.problem.R_internal.coefficients())
    gap_test.solver.destroy()
    full.solver.destroy()


def _forces(out):
    with open(out / "curve.csv") as fh:
        return np.array([float(r["force_N"]) for r in csv.DictReader(fh)])


def test_elastic_scene_equals_full_model_below_the_onsets(shared_tmp):
    """Grip control, steps below any damage onset: the same forces with damage on or off."""
    base = ["solver.control=grip", "solver.max_steps=3", "solver.initial_step=1e-4"]
    out_e, out_f = (shared_tmp(n) for n in ("el", "full"))
    run_scene(load_scene(QUICK, base + OFF), out_e)
    s = run_scene(load_scene(QUICK, base), out_f)
    with open(out_f / "curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert max(float(r["max_omega_yarn"]) for r in rows) == 0.0  # still below the onsets
    fe, ff = _forces(out_e), _forces(out_f)
    assert len(fe) == len(ff) == s["n_steps"] and ff[-1] > 1.0
    assert fe == pytest.approx(ff, rel=1e-9)
