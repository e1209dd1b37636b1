"""Results on disk: curve.csv (one row per converged step), summary.json, fields.xdmf.

Written on rank 0 (XDMF collectively), flushed after every step so that a stopped run
keeps every converged step.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import json
import math
import signal
import threading
from pathlib import Path

import numpy as np
from dolfinx import fem
from dolfinx.io import XDMFFile

from .. import compat
from ..errors import InputError

__all__ = ["CURVE_COLUMNS", "DirectoryLock", "ResultWriter", "completed_summary", "non_finite",
           "prepare_directory", "run_info", "signals_deferred", "strict_json"]

CURVE_COLUMNS = [
    "step", "phase", "control", "displacement_m", "force_N", "crack_opening_m",
    "crack_left_m", "crack_right_m", "sigma_xx_Pa",
    "newton_iterations", "cuts", "max_omega_matrix", "max_omega_yarn", "work_J",
    "work_path_J", "external_work_J", "stored_energy_J", "dissipated_J", "implex_error",
    "staggers", "unstable_jump", "wall_s",
]


@contextlib.contextmanager
def signals_deferred(signums=(signal.SIGINT, signal.SIGTERM)):
    """Hold ``signums`` until the block ends, then hand them to the handlers set before.

    A thread's signal mask is not enough: the OS gives a process's signal to any thread
    that does not block it (MPI's and BLAS's threads), and Python then runs its handler
    in the main thread at once, between two writes of a frame (seen on Debian 12 and 13).
    Off the main thread (where no handler can be set) the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    before = {n: signal.signal(n, lambda num, _frame: pending.append(num)) for n in signums}
    try:
        yield
    finally:
        for n, handler in before.items():
            signal.signal(n, handler)
        for n in dict.fromkeys(pending):  # each signal once, in the order they came
            handler = before[n]
            if callable(handler):
                handler(n, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(n)


#: Locks this process holds, by directory: a run that failed before releasing its lock
#: leaves it here, and the next run of this process in that directory takes it over.
_HELD: dict[str, object] = {}


class DirectoryLock:
    """An exclusive lock on an output directory (rank 0, ``DIR/.lock``, flock), so that a
    second run into the same directory is refused (InputError) instead of interleaving
    its files with the first's. The OS drops it when the process ends."""

    NAME = ".lock"

    def __init__(self, path, comm):
        self.comm, self.fh = comm, None
        key, err = str(Path(path).resolve()), None
        if comm.rank == 0:
            stale = _HELD.pop(key, None)
            if stale is not None:
                stale.close()
            try:
                Path(path).mkdir(parents=True, exist_ok=True)
                self.fh = open(Path(path) / self.NAME, "a")
                fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                _HELD[key] = self.fh
            except BlockingIOError:
                self.fh.close()
                self.fh = None
                err = "another fenics-triad run is writing to this directory"
            except OSError as e:
                err = f"cannot write there ({e.strerror or e})"
        self._key = key
        err = comm.bcast(err, root=0)
        if err:
            raise InputError("output.directory", err, str(path))

    def release(self) -> None:
        if self.fh is not None:
            _HELD.pop(self._key, None)
            self.fh.close()  # closing drops the flock
            self.fh = None


def run_info(comm) -> dict:
    """Where and when a result was computed: the UTC date, the operating system, the
    processor, its cores, the MPI ranks and the versions that made it. Result tables
    name the machine and the date of their runs from this."""
    import datetime as dt
    import os
    import platform

    import dolfinx

    from .. import __version__

    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    system = platform.system()
    with contextlib.suppress(OSError):
        system = "Debian " + Path("/etc/debian_version").read_text().strip()
    return dict(date_utc=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d"),
                system=system, cpu=cpu, cores=os.cpu_count(), ranks=comm.size,
                dolfinx=dolfinx.__version__, fenics_triad=__version__)


def non_finite(data: dict) -> str:
    """The keys of ``data`` (nested) whose number is NaN or infinite, comma-separated."""
    bad = []
    for k, v in data.items():
        if isinstance(v, dict):
            inner = non_finite(v)
            bad += [f"{k}.{i}" for i in inner.split(", ")] if inner else []
        elif isinstance(v, float | np.floating) and not math.isfinite(v):
            bad.append(str(k))
    return ", ".join(bad)


def strict_json(data) -> str:
    """JSON with every non-finite number as null (json's NaN and Infinity are not JSON)."""
    def clean(v):
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v
    return json.dumps(clean(data), indent=2, allow_nan=False) + "\n"


def completed_summary(path, comm) -> dict | None:
    """The summary of a complete run in ``path``, else None (read on rank 0)."""
    done = None
    if comm.rank == 0:
        with contextlib.suppress(OSError, ValueError):
            data = json.loads((Path(path) / "summary.json").read_text())
            if isinstance(data, dict) and data.get("completed") is True:
                done = data
    return comm.bcast(done, root=0)


def prepare_directory(path, comm, keep: bool = False) -> Path:
    """Create the output directory (rank 0) or raise InputError naming it.

    Results of an earlier run are removed unless ``keep`` (a restart continues them).
    """
    path = Path(path)
    err = None
    if comm.rank == 0:
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / ".write-test"
            probe.write_text("")
            probe.unlink()
            if not keep:
                for stale in ("curve.csv", "summary.json", "fields.xdmf", "fields.h5"):
                    (path / stale).unlink(missing_ok=True)
                for stale in path.glob("fields_restart*"):
                    stale.unlink()
                for stale in path.glob("checkpoint/*"):
                    stale.unlink()
        except OSError as e:
            err = e.strerror or str(e)
    err = comm.bcast(err, root=0)
    if err:
        raise InputError("output.directory", f"cannot write there ({err})", str(path))
    return path


class ResultWriter:
    """Writes the curve, the summary and the fields of one run."""

    def __init__(self, directory, problem, fields: bool = True, every: int = 10,
                 continue_at: int | None = None):
        """``continue_at``: keep the first that many rows of curve.csv and append (restart);
        the fields then go to fields_restart<step>.xdmf."""
        self.dir = Path(directory)
        self.p, self.comm = problem, problem.mesh.comm
        self.every = every
        self._csv = None
        if self.comm.rank == 0:
            if continue_at is None:
                self._fh = open(self.dir / "curve.csv", "w", newline="")
                self._csv = csv.writer(self._fh)
                self._csv.writerow(CURVE_COLUMNS)
            else:
                lines = (self.dir / "curve.csv").read_text().splitlines(keepends=True)
                self._fh = open(self.dir / "curve.csv", "w", newline="")
                self._fh.writelines(lines[:continue_at + 1])
                self._csv = csv.writer(self._fh)
            self._fh.flush()
        self.xdmf = None
        if fields:
            msh = problem.mesh
            name = "fields.xdmf" if continue_at is None else f"fields_restart{continue_at}.xdmf"
            self.xdmf = XDMFFile(msh.comm, str(self.dir / name), "w")
            self.xdmf.write_mesh(msh)
            V0 = compat.scalar_space(msh, "DG", 0)
            self._dg0 = [fem.Function(V0, name=n) for n in problem.OUTPUT_NAMES]
            self._dg0_dofs = compat.cell_dofs(V0)[:, 0]
            if problem.plane:
                self._u_map = problem.W.sub(0).collapse()
                self._u = fem.Function(self._u_map[0], name="displacement_m")
            else:
                self._u = fem.Function(problem.W, name="displacement_m")
        self.last_written = None
        self._extra = []

    def add_cell_field(self, name: str, values) -> None:
        """Write a DG0 field with the fields: ``values()`` gives it per owned cell."""
        if self.xdmf is not None:
            self._extra.append((fem.Function(self._dg0[0].function_space, name=name), values))

    def row(self, values: dict) -> None:
        """Append one step's row to curve.csv (rank 0; missing columns empty)."""
        if self._csv is not None:
            self._csv.writerow([_fmt(values.get(c, "")) for c in CURVE_COLUMNS])
            self._fh.flush()

    def fields(self, time: float) -> None:
        """Write displacement and DG0 cell averages at ``time`` (the step number).

        SIGINT and SIGTERM wait until the frame is written: a frame cut in the middle and
        written again at the end makes HDF5 refuse the second one."""
        if self.xdmf is None or self.last_written == time:
            return
        with signals_deferred():
            self._write_frame(time)

    def _write_frame(self, time: float) -> None:
        avg = self.p.cell_averages()
        for k, f in enumerate(self._dg0):
            f.x.array[self._dg0_dofs] = avg[:, k]
        if self.p.plane:
            self._u.x.array[:] = self.p.w.x.array[self._u_map[1]]
        else:
            self._u.x.array[:] = self.p.w.x.array
        self.xdmf.write_function(self._u, time)
        for f in self._dg0:
            self.xdmf.write_function(f, time)
        for f, values in self._extra:
            v = values()
            f.x.array[self._dg0_dofs[:len(v)]] = v
            f.x.scatter_forward()
            self.xdmf.write_function(f, time)
        self.last_written = time

    def summary(self, data: dict) -> None:
        """Write summary.json atomically (rank 0), as strict JSON."""
        if self.comm.rank == 0:
            tmp = self.dir / "summary.json.tmp"
            tmp.write_text(strict_json(data))
            tmp.replace(self.dir / "summary.json")

    def close(self) -> None:
        if self.comm.rank == 0 and self._csv is not None:
            self._fh.close()
            self._csv = None
        if self.xdmf is not None:
            self.xdmf.close()
            self.xdmf = None


def _fmt(v):
    if isinstance(v, float | np.floating):
        return f"{float(v):.10g}"
    return v
