"""The fenics-triad command: run, sweep, plot, point and compile.

Exit status: 0 complete, 2 bad input (one line on stderr, no traceback), 3 the solver
could not go on (everything converged so far is on disk).
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import os
import signal
import sys
import time
from pathlib import Path

from .errors import InputError, SolverStopped

__all__ = ["main"]

log = logging.getLogger("fenics_triad")


def _run_case(scene_path, out, overrides, a, restart=False, label="", comm=None):
    from mpi4py import MPI

    from . import compat
    from .gaptest.progress import Progress
    from .gaptest.scene import load_scene
    from .gaptest.specimen import run_scene

    comm = MPI.COMM_WORLD if comm is None else comm
    quiet = a.quiet
    scene = load_scene(scene_path, overrides)
    for c in compat.clear_stale_jit_entries():  # else the run would wait for it, and fail
        log.warning("%s: an unfinished compile older than the JIT timeout, marked failed", c)
    progress = Progress(comm, "none" if quiet else a.progress, a.progress_interval,
                        label=label or a.progress_label, ramp_steps=scene.loading.ramp_steps
                        if scene.loading.sigma_xx else 0)
    try:
        summary = run_scene(scene, out, comm, progress, restart=restart)
    finally:
        progress.close()
    if comm.rank == 0 and not quiet:
        print(f"{out}: P_max {summary['P_max_N']:.3f} N, G_f {summary['G_f_J_m2']:.3f} J/m^2, "
              f"{summary['n_steps']} steps, {summary['n_newton']} iterations, "
              f"{summary['wall_s']:.1f} s, "
              + ("complete" if summary["completed"] else "STOPPED: " + summary["stop_reason"]),
              flush=True)
    return summary


def cmd_run(a) -> int:
    """`fenics-triad run`: one scene into --out, or a restart of --restart DIR."""
    if a.restart and a.out and Path(a.out).resolve() != Path(a.restart).resolve():
        raise InputError("--out", "a restart continues in its own directory; give --restart "
                         "DIR alone", a.out)
    if not (a.out or a.restart):
        raise InputError("--out", "an output directory is required", a.scene)
    s = _run_case(a.scene, a.restart or a.out, a.set or [], a, restart=bool(a.restart))
    if not s["completed"]:
        raise SolverStopped(s["stop_reason"])
    return 0


def cmd_sweep(a) -> int:
    """`fenics-triad sweep`: a scene at several sigma_xx, one case directory each."""
    from mpi4py import MPI

    try:
        values = [float(v) for v in a.sigma_xx.split(",") if v.strip()]
    except ValueError:
        values = None
    if not values or not all(math.isfinite(v) for v in values):
        raise InputError("--sigma-xx", f"expected comma-separated finite numbers (Pa), got "
                         f"{a.sigma_xx[:40]!r}")
    # every case's scene, parameters and mesh file are checked before the first one runs
    from .gaptest.scene import load_scene
    from .gaptest.specimen import check_inputs

    for v in values:
        check_inputs(load_scene(a.scene, [*(a.set or []), f"loading.sigma_xx={v!r}"]))
    out = Path(a.out)
    rows, stopped = [], []
    t0 = time.perf_counter()
    if a.jobs < 0:
        raise InputError("--jobs", f"expected a positive number of cases at once, got {a.jobs}")
    jobs = a.jobs or (min(os.cpu_count() or 1, len(values)) if MPI.COMM_WORLD.size == 1
                      else 1)
    size = MPI.COMM_WORLD.size
    if a.ranks_per_case and (a.ranks_per_case < 0 or size % a.ranks_per_case):
        raise InputError("--ranks-per-case", f"expected a divisor of the {size} MPI ranks, "
                         f"got {a.ranks_per_case}")
    if jobs > 1 and MPI.COMM_WORLD.size > 1:
        raise InputError("--jobs", "side-by-side cases run serially each; under mpirun "
                         "use --ranks-per-case")
    if jobs > 1:
        rows, stopped = _sweep_in_processes(a, values, out, jobs)
        if rows is None:
            return 2
    else:
        rows, stopped = _sweep_under_mpi(a, values, out, t0)
    if MPI.COMM_WORLD.rank == 0 and not a.quiet:
        done = sum(bool(s["completed"]) for s in rows)
        print(f"sweep: {done} of {len(values)} cases complete, "
              f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    if MPI.COMM_WORLD.rank == 0:
        keys = ["sigma_xx_Pa", "P_d_N", "P_max_N", "G_f_J_m2", "completed", "n_steps",
                "n_newton", "wall_s"]
        with open(out / "sweep.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for s in rows:
                w.writerow([s[k] for k in keys])
        print(f"{'sigma_xx [kPa]':>14} {'P_d [N]':>9} {'P_max [N]':>9} {'G_f [J/m2]':>10} done")
        for s in rows:
            pd, pm, gf = (f"{s[k]:{w}.3f}" if s[k] is not None else f"{'-':>{w}}"
                          for k, w in (("P_d_N", 9), ("P_max_N", 9), ("G_f_J_m2", 10)))
            print(f"{s['sigma_xx_Pa'] / 1e3:14.1f} {pd} {pm} {gf} {s['completed']}")
        if not a.no_plots:
            from .post.plots import plot_directory

            for f in plot_directory(out, a.experiment):
                print(f"wrote {f}")
    if stopped:
        raise SolverStopped("; ".join(stopped))
    return 0


def _case_groups(world, n_cases: int, per_case: int):
    """This rank's group of ranks for a sweep: (its communicator, the number of groups).

    ``per_case`` R > 0 gives groups of R ranks; 0 gives one group per case, up to one per
    rank, as even as the ranks allow. A case never runs R times faster on R times the
    ranks (docs/clusters has the measurement), so cases side by side finish sooner than
    the same cases one after another on all ranks."""
    groups = world.size // per_case if per_case else min(world.size, n_cases)
    group = world.rank // per_case if per_case else world.rank * groups // world.size
    comm = world if groups == 1 else world.Split(group, world.rank)
    return comm, groups


class _CaseQueue:
    """The cases of a sweep handed out one at a time to groups of ranks: a counter on
    world rank 0 that each group's first rank advances (MPI one-sided, so rank 0 need
    not stop its own case to answer). A group that finishes a short case takes the next
    one, as a pool of processes would."""

    def __init__(self, world, comm, n_cases: int):
        from mpi4py import MPI

        import numpy as np

        self._np, self._mpi = np, MPI
        self._comm, self._n = comm, n_cases
        self._win = MPI.Win.Allocate(8 if world.rank == 0 else 0, 8, comm=world)
        if world.rank == 0:
            self._win.Lock(0, MPI.LOCK_EXCLUSIVE)
            self._win.Put(np.zeros(1, np.int64), 0)
            self._win.Unlock(0)
        world.Barrier()

    def next(self) -> int | None:
        """The next case's index for this group (the same on its ranks), None when all
        are taken."""
        k = None
        if self._comm.rank == 0:
            got = self._np.zeros(1, self._np.int64)
            self._win.Lock(0, self._mpi.LOCK_SHARED)
            self._win.Fetch_and_op(self._np.ones(1, self._np.int64), got, 0,
                                   op=self._mpi.SUM)
            self._win.Unlock(0)
            k = int(got[0])
        k = self._comm.bcast(k, root=0)
        return k if k < self._n else None

    def free(self):
        """Collective on the world communicator."""
        self._win.Free()


def _sweep_under_mpi(a, values, out: Path, t0: float):
    """The cases in this process: on all ranks one after another, or on groups of ranks
    side by side (``--ranks-per-case``; by default one group per case, up to one per
    rank), each group taking the next case when it is free. Returns (summaries in the
    cases' order, reasons the sweep is not complete) on every rank."""
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    comm, groups = _case_groups(world, len(values), a.ranks_per_case)
    queue = _CaseQueue(world, comm, len(values)) if groups > 1 else None
    if queue and world.rank == 0 and not a.quiet:
        print(f"sweep: {len(values)} cases on {groups} groups of ranks side by side",
              file=sys.stderr, flush=True)
    mine, k = {}, (queue.next() if queue else 0)
    while k is not None and k < len(values):
        v = values[k]
        if k and groups == 1 and not a.quiet and world.rank == 0:
            left = (time.perf_counter() - t0) / k * (len(values) - k)
            print(f"sweep: case {k + 1}/{len(values)} (sigma_xx = {v:g} Pa), "
                  f"ETA {left:.0f} s from the mean case so far", file=sys.stderr, flush=True)
        s = _run_case(a.scene, out / f"sigma_xx_{v:g}",
                      [*(a.set or []), f"loading.sigma_xx={v!r}"], a,
                      label=f"case {k + 1}/{len(values)}", comm=comm)
        mine[k] = s
        if s["stop_reason"] == "interrupted":  # a signal stops the sweep, not the case
            break
        k = queue.next() if queue else k + 1
    lead = comm.rank == 0
    if queue:
        queue.free()
    if comm is not world:
        comm.Free()
    # every group's summaries, in the cases' order (each group's ranks hold the same)
    found = {}
    for part in world.allgather(mine if lead else {}):
        found.update(part)
    rows, stopped = [found[k] for k in sorted(found)], []
    for k in sorted(found):
        if not found[k]["completed"]:
            stopped.append(f"{values[k]:g} Pa: {found[k]['stop_reason']}")
    left = [f"{values[k]:g}" for k in range(len(values)) if k not in found]
    if left:
        stopped.append(f"not run: {', '.join(left)} Pa")
    return rows, stopped


def _sweep_in_processes(a, values, out: Path, jobs: int):
    """Run the cases side by side, ``jobs`` serial processes at a time (each one
    ``fenics-triad run``, one BLAS thread each); a signal stops them all."""
    import json
    import subprocess

    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", **os.environ}
    progress = "none" if a.quiet or a.progress == "none" else "log"
    pending = list(enumerate(values))
    running: dict = {}
    codes: dict = {}
    interrupted = []

    def stop(signum, _frame):
        interrupted.append(signum)
        for proc in running.values():
            proc.send_signal(signal.SIGTERM)

    before = {n: signal.signal(n, stop) for n in (signal.SIGINT, signal.SIGTERM)}
    try:
        while pending or running:
            while pending and len(running) < jobs and not interrupted:
                k, v = pending.pop(0)
                cmd = [sys.executable, "-m", "fenics_triad.cli", "run", str(a.scene), "--out",
                       str(out / f"sigma_xx_{v:g}"), "--progress", progress,
                       "--progress-interval", str(a.progress_interval), "--progress-label",
                       f"case {k + 1}/{len(values)}",
                       *[x for kv in (a.set or []) for x in ("--set", kv)],
                       "--set", f"loading.sigma_xx={v!r}", *(["--quiet"] if a.quiet else [])]
                running[k] = subprocess.Popen(cmd, env=env, start_new_session=True)
            if interrupted:
                pending.clear()
            for k in [k for k, proc in running.items() if proc.poll() is not None]:
                codes[k] = running.pop(k).returncode
            time.sleep(0.2)
    finally:
        for n, handler in before.items():
            signal.signal(n, handler)
    if 2 in codes.values():  # a case refused its input: it said why, in one line
        return None, None
    rows, stopped = [], []
    for v in values:
        path = out / f"sigma_xx_{v:g}" / "summary.json"
        try:
            s = json.loads(path.read_text())
        except (OSError, ValueError):
            stopped.append(f"not run: {v:g} Pa")
            continue
        rows.append(s)
        if not s["completed"]:
            stopped.append(f"{v:g} Pa: {s['stop_reason']}")
    if interrupted:
        stopped.append("interrupted")
    return rows, stopped


def cmd_plot(a) -> int:
    """`fenics-triad plot`: the figures of a run's or a sweep's directory."""
    from .post.plots import plot_directory

    for f in plot_directory(Path(a.directory), a.experiment):
        print(f"wrote {f}")
    return 0


def cmd_point(a) -> int:
    """`fenics-triad point`: the material point's demo paths and plots."""
    from .model.point_demo import run

    run(Path(a.out), a.params, quiet=a.quiet)
    return 0


#: the shipped scenes (a source checkout), which ``compile`` fills the cache for by default
SHIPPED_SCENES = [Path(__file__).resolve().parents[1] / "demos" / name
                  for name in ("gap_test.toml", "gap_test_quick.toml")]


def cmd_compile(a) -> int:
    """`fenics-triad compile`: every form and Expression of the scenes into the JIT cache."""
    from mpi4py import MPI

    from . import compat
    from .gaptest.scene import load_scene
    from .gaptest.specimen import check_inputs, compile_scene

    comm = MPI.COMM_WORLD
    scenes = [Path(s) for s in a.scenes] or [s for s in SHIPPED_SCENES if s.is_file()]
    if not scenes:
        raise InputError("scene", "no shipped scene here (not a source checkout): name the "
                         "scene files to compile")
    # both kinds of case of each scene: without and with a side load (its forms)
    cases = []
    for path in scenes:
        base = load_scene(path, a.set or [])
        side = base.loading.sigma_xx or 1.0e3
        for sigma in (0.0, side):
            cases.append((path, sigma, base.updated({"loading.sigma_xx": sigma})))
            check_inputs(cases[-1][2])
    stale = compat.clear_stale_jit_entries(a.stale_after) if comm.rank == 0 else []
    say = (lambda *x: None) if a.quiet or comm.rank else \
        (lambda msg: print(msg, file=sys.stderr, flush=True))
    for c in stale:
        say(f"{c}: an unfinished compile, marked failed (compiled afresh)")
    comm.barrier()  # no rank compiles before the stale entries are cleared
    for path, sigma, scene in cases:
        seconds = compile_scene(scene, comm)
        say(f"{path} (sigma_xx {'= 0' if not sigma else '!= 0'}): {seconds:.1f} s")
    if comm.rank == 0 and not a.quiet:
        print(f"JIT cache: {compat.jit_cache_dir()}", flush=True)
    return 0


EXIT_STATUS = """exit status:
  0  the run (or every case of a sweep) is complete
  2  bad input: one line on stderr naming the key and the file; nothing in --out touched
  3  the solver could not go on, or a signal stopped the run: every converged step is on
     disk (a sweep stops at its running case)"""


def _progress_options(p) -> None:
    p.add_argument("--progress", choices=("auto", "bar", "log", "none"), default="auto",
                   help="progress on stderr: a live bar (a terminal), a line every few "
                   "seconds (log), or none; auto: bar on a terminal, else log")
    p.add_argument("--progress-interval", type=float, default=5.0, metavar="S",
                   help="seconds between progress lines in log mode (default 5)")
    p.add_argument("--progress-label", default="", metavar="TEXT",
                   help="a label in front of each progress line (a sweep labels its cases)")


def _parser():
    from . import __version__

    p = argparse.ArgumentParser(prog="fenics-triad", description=__doc__.splitlines()[0],
                                epilog=EXIT_STATUS,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"fenics-triad {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def command(name, help):
        return sub.add_parser(name, help=help, description=help, epilog=EXIT_STATUS,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    r = command("run", "run one gap-test scene")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--out", metavar="DIR", help="output directory (curve.csv, summary.json, "
                   "fields.xdmf, checkpoint/)")
    r.add_argument("--restart", metavar="DIR",
                   help="continue the run in DIR from its last converged step")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scene key, e.g. loading.sigma_xx=384e3 (repeatable)")
    r.add_argument("--quiet", action="store_true", help="no progress and no summary line")
    _progress_options(r)
    r.set_defaults(func=cmd_run)
    s = command("sweep", "run a scene for several sigma_xx")
    s.add_argument("scene", help="scene file (TOML)")
    s.add_argument("--sigma-xx", required=True, metavar="PA,PA,...",
                   help="comma-separated values in Pa")
    s.add_argument("--out", required=True, metavar="DIR",
                   help="output directory: one sub-directory per case, sweep.csv, plots")
    s.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scene key in every case (repeatable)")
    s.add_argument("--quiet", action="store_true", help="no progress and no summary lines")
    _progress_options(s)
    s.add_argument("--jobs", type=int, default=0, metavar="N",
                   help="cases run side by side, each a serial process (default: one per "
                   "core, at most one per case; under mpirun 1, each case on all ranks)")
    s.add_argument("--ranks-per-case", type=int, default=0, metavar="R",
                   help="under mpirun: run the cases side by side on groups of R ranks, "
                   "a divisor of the ranks (default: one group per case, up to one per "
                   "rank; R = the ranks runs each case on all of them)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG/PDF plots")
    s.add_argument("--experiment", default=None, metavar="CSV",
                   help="measured curve CSV (displacement_m, force_N[, force_min_N, "
                   "force_max_N]) drawn beside the simulated ones")
    s.set_defaults(func=cmd_sweep)
    pl = command("plot", "plot existing results (a sweep or one case)")
    pl.add_argument("directory", help="a sweep's or a case's output directory")
    pl.add_argument("--experiment", default=None, metavar="CSV",
                    help="measured curve CSV, as for sweep")
    pl.set_defaults(func=cmd_plot)
    c = command("compile", "compile scenes' forms into the JIT cache, so that their runs "
                "start at once")
    c.add_argument("scenes", nargs="*", metavar="SCENE",
                   help="scene files (TOML; default: the shipped demos/gap_test.toml and "
                   "demos/gap_test_quick.toml)")
    c.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scene key, as for run (repeatable)")
    c.add_argument("--stale-after", type=float, default=None, metavar="S",
                   help="first mark as failed the cache's unfinished compiles older than S "
                   "seconds, left by a killed process (default: the JIT timeout, 600)")
    c.add_argument("--quiet", action="store_true", help="print nothing")
    c.set_defaults(func=cmd_compile)
    m = command("point", "material-point demo: uniaxial load-unload paths")
    m.add_argument("--out", default="results/point", metavar="DIR",
                   help="output directory (default results/point)")
    m.add_argument("--params", default=None, metavar="TOML",
                   help="parameter file (default: Table I)")
    m.add_argument("--quiet", action="store_true", help="no summary line")
    m.set_defaults(func=cmd_point)
    return p


def main(argv=None) -> int:
    """The `fenics-triad` command; its exit status: 0 complete, 2 bad input, 3 the
    solver could not go on or a signal stopped the run."""
    from mpi4py import MPI

    args = _parser().parse_args(argv)
    # the handler filters, not the root level: FFCx's JIT (setuptools' distutils) lowers
    # the root logger to INFO and would print every compiler call
    handler = logging.StreamHandler()
    handler.setLevel(logging.WARNING)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s",
                        handlers=[handler])
    # SIGTERM like Ctrl-C: the run closes its files with every converged step in them
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    # every rank raises these together (scene checks and solver stops are collective, the
    # checkpoint's too): rank 0 says it once
    def say(msg):
        if MPI.COMM_WORLD.rank == 0:
            print(msg, file=sys.stderr)

    try:
        return args.func(args)
    except InputError as e:
        say(f"fenics-triad: error: {e}")
        return 2
    except SolverStopped as e:
        say(f"fenics-triad: solver stopped: {e}")
        return 3
    except KeyboardInterrupt:  # before the first step, or a second signal while closing
        say("fenics-triad: interrupted")
        return 3


def entry() -> None:
    """The console script: main's exit status, which a signal after the run (while the
    interpreter and MPI shut down, with every file written) no longer changes."""
    status = main()
    for n in (signal.SIGINT, signal.SIGTERM):
        signal.signal(n, signal.SIG_IGN)
    sys.exit(status)


if __name__ == "__main__":
    entry()

