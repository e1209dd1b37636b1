"""Checkpoints of a gap-test run: the last converged step, for ``--restart``.

Each rank writes its part (state, history, grip displacement, controller and bookkeeping)
to ``DIR/checkpoint/rank<r>.npz`` after every converged step, atomically; rank 0 keeps the
scene in ``DIR/checkpoint/scene.json``. A restart needs the same scene (solver and output
keys may change) and the same number of ranks, since the arrays follow the partition.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from ..errors import InputError
from .record import EnergyBook, RunState
from .scene import Scene

__all__ = ["read", "restore", "write", "write_scene"]

_FREE = ("solver", "output")  # sections a restart may change
_REQUIRED = ("meta", "w", "lam", "sigma_scale", "ranks")


def _dir(out: Path) -> Path:
    return Path(out) / "checkpoint"


def _comparable(scene: Scene) -> dict:
    """The scene as JSON data, without the sections a restart may change."""
    data = {k: v for k, v in scene.sections().items() if k not in _FREE}
    if scene.parameters is not None:
        data["parameters"] = scene.parameters
    return json.loads(json.dumps(data, default=str))


def write_scene(out: Path, scene: Scene, comm) -> None:
    """Keep the scene's keys a restart must match in DIR/checkpoint/scene.json (rank 0)."""
    if comm.rank == 0:
        _dir(out).mkdir(exist_ok=True)
        (_dir(out) / "scene.json").write_text(json.dumps(_comparable(scene), indent=1))
    comm.Barrier()


def write(out: Path, gap_test, run) -> None:
    """This rank's checkpoint of a run (a :class:`~fenics_triad.gaptest.GapTestRun`):
    the problem's state arrays, the grip, the side load's scale, and the run's record
    and arrays."""
    arrays = dict(gap_test.problem.state_arrays(), lam=np.array(gap_test.solver.lam),
                  sigma_scale=np.array(float(gap_test.sigma_scale.value)),
                  ranks=np.array(gap_test.comm.size), midpoints=_midpoints(gap_test))
    arrays.update(run.checkpoint_arrays())
    meta = json.dumps(run.checkpoint_meta())
    path = _dir(out) / f"rank{gap_test.comm.rank}.npz"
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, meta=np.array(meta), **arrays)
    tmp.replace(path)


def _midpoints(gap_test) -> np.ndarray:
    """Midpoints of this rank's cells, ghosts included, in local order."""
    from dolfinx import mesh as dmesh

    msh = gap_test.mesh
    imap = msh.topology.index_map(msh.topology.dim)
    cells = np.arange(imap.size_local + imap.num_ghosts, dtype=np.int32)
    return dmesh.compute_midpoints(msh, msh.topology.dim, cells)


def _collective(comm, error: InputError | None) -> None:
    """Raise on every rank the first rank's error, if any rank has one (so that all ranks
    stop together and rank 0 can report it)."""
    errors = comm.allgather(None if error is None else (error.key, error.expected,
                                                        error.source))
    first = next((e for e in errors if e is not None), None)
    if first is not None:
        raise InputError(*first)


def read(out: Path, scene: Scene, comm) -> dict:
    """Load this rank's checkpoint or raise InputError (on every rank) naming what does
    not fit."""
    d, data, error = _dir(out), None, None
    path = d / f"rank{comm.rank}.npz"
    try:
        saved_scene = json.loads((d / "scene.json").read_text())
        with np.load(path, allow_pickle=False) as npz:  # arrays only: nothing in it runs
            data = dict(npz)
        missing = [k for k in _REQUIRED if k not in data]
        if missing or not isinstance(saved_scene, dict):
            raise ValueError(f"missing {missing or 'scene'}")
        meta = json.loads(str(data["meta"]))
        RunState.from_dict(meta["state"])  # a record this version can go on with
        EnergyBook.from_dict(meta["energy"])
    except FileNotFoundError as e:
        error = InputError("--restart", f"no checkpoint ({e.filename} is missing)", str(out))
    except (OSError, ValueError, TypeError, EOFError, KeyError, zipfile.BadZipFile) as e:
        error = InputError("--restart", f"damaged checkpoint ({type(e).__name__}: "
                           f"{str(e)[:80]})", str(path))
    if error is None and int(data["ranks"]) != comm.size:
        error = InputError("--restart", f"checkpoint written by {int(data['ranks'])} ranks, "
                           f"this run has {comm.size}", str(out))
    if error is None:
        diff = _differences(saved_scene, _comparable(scene))
        if diff:
            error = InputError("--restart", f"the scene differs from the checkpoint's in "
                               f"{diff} (only {list(_FREE)} may change)", str(out))
    _collective(comm, error)
    return data


def _differences(saved: dict, scene: dict) -> list[str]:
    """The keys in which a saved scene and this one differ. A key that the saved scene
    lacks (written by a version before the key existed) counts as its default: that
    version behaved as the default does."""
    defaults = _comparable(Scene())
    diff = []
    for section in sorted(set(saved) | set(scene)):
        old, new = saved.get(section), scene.get(section)
        if not (isinstance(old, dict) and isinstance(new, dict)) or section == "parameters":
            if old != new:
                diff.append(section)
            continue
        for key in sorted(set(old) | set(new)):
            was = old.get(key, defaults.get(section, {}).get(key))
            if was != new.get(key):
                diff.append(f"{section}.{key}")
    return diff


def restore(data: dict, gap_test, run) -> None:
    """Set the problem, the grip, the side load and the run from a checkpoint read by
    :func:`read` (InputError on every rank if it does not fit this mesh partition)."""
    problem, solver = gap_test.problem, gap_test.solver
    # the same cells in the same local order on every rank (equal sizes alone would let
    # another partition through)
    here = _midpoints(gap_test)
    saved_here = data.get("midpoints")
    if saved_here is None and gap_test.comm.size == 1:  # written before midpoints were kept
        saved_here = here
    same = (saved_here is not None and saved_here.shape == here.shape
            and data["w"].shape == problem.w.x.array.shape
            and np.allclose(saved_here, here, rtol=0.0, atol=1e-12))  # m
    _collective(gap_test.comm, None if same else InputError(
        "--restart", f"the checkpoint's mesh partition differs on rank {gap_test.comm.rank}",
        None))
    run.restore(json.loads(str(data["meta"])),
                {k: v for k, v in data.items() if k.startswith(("saved_", "cells_"))})
    problem.set_state_arrays({k: data[k] for k in problem.state_arrays()})
    solver.set_grip_displacement(float(data["lam"]))
    gap_test.sigma_scale.value = float(data["sigma_scale"])
