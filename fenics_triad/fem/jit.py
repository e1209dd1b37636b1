"""Forms and Expressions compiled side by side.

A problem's forms and Expressions are independent compiles: FFCx writes each one's C
code (Python, holding the GIL) and the C compiler builds it (a process of its own). One
after another, a cold start waits for each compiler run in turn. :class:`JitBatch`
first asks each job what it will compile (it runs the job with dolfinx's JIT entry point
replaced by one that records its arguments and stops it), then compiles those on the
first rank in a few threads, so that the compiler of one overlaps the code generation
and the compiler of the others, and then runs the jobs one after another. On one rank
each job's call of the entry point gets what the threads compiled for it (the recorded
call is the job's own, so it is the module the job would have compiled); under MPI the
other ranks wait meanwhile, and each job's own call, collective and in the same order on
every rank, finds its module in the cache (FFCx names a module by its form's signature
and options). A job whose compile cannot be recorded, or fails in a thread, is compiled
by its own run, which raises its error.

FFCx 0.5 changes the mesh's coordinate element as it compiles the mesh's first form, and
that element is part of every module's and kernel's name: the batch settles it first
(:func:`fenics_triad.compat.settle_coordinate_element`), else an Expression named in one
thread while a form compiles in another gets a module whose kernels have other names.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import io
import logging
import os
import sys
import time

from mpi4py import MPI

from .. import compat

__all__ = ["JitBatch", "Job"]

log = logging.getLogger(__name__)


class Job:
    """One compile of a batch: ``make(*args, **kwargs)``; its result is :attr:`value`."""

    def __init__(self, make, args, kwargs):
        self._call = (make, args, kwargs)
        self._value, self._done = None, False

    def run(self, compiled=None) -> None:
        """Make the job's object; ``compiled``: what dolfinx's JIT entry point returned
        for the job's first call of it, handed back to that call instead of a second
        look-up (one rank only: under MPI that call is collective)."""
        make, args, kwargs = self._call
        if compiled is None:
            self._value, self._done = make(*args, **kwargs), True
            return
        from dolfinx import jit

        entry, calls = jit.ffcx_jit, []

        def first_from_batch(comm, *a, **k):
            calls.append(1)
            return compiled if len(calls) == 1 else entry(comm, *a, **k)

        jit.ffcx_jit = first_from_batch
        try:
            self._value, self._done = make(*args, **kwargs), True
        finally:
            jit.ffcx_jit = entry

    def jit_call(self):
        """The (args, kwargs) of the job's first call of dolfinx's JIT entry point, its
        communicator left out; None if it makes none or fails before."""
        from dolfinx import jit

        class Recorded(Exception):
            pass

        calls = []

        def record(comm, *args, **kwargs):
            calls.append((args, kwargs))
            raise Recorded

        entry = jit.ffcx_jit
        jit.ffcx_jit = record
        try:
            self.run()
        except Recorded:
            pass
        except Exception:  # its own run raises it again
            return None
        finally:
            jit.ffcx_jit = entry
            self._value, self._done = None, False
        return calls[0] if calls else None

    @property
    def value(self):
        if not self._done:
            raise RuntimeError("JitBatch: the batch has not been compiled")
        return self._value


class JitBatch:
    """Compiles on one mesh collected with :meth:`add`, then done together by
    :meth:`compile`.

    ``workers``: threads on the first rank (default: the cores it may use, at most 4; 1
    compiles one after another). Under MPI the first rank compiles on the cores of every
    rank on its node while they wait (``mpirun`` binds each rank to a core of its own),
    and is put back on its own after. Jobs added with ``first=True`` start first: the
    largest kernels, so that the rest fill the other threads meanwhile.
    """

    def __init__(self, mesh, workers: int | None = None):
        self.mesh, self.comm = mesh, mesh.comm
        self.workers = None if workers is None else max(1, int(workers))
        self._jobs: list[tuple[bool, Job]] = []
        #: compiles done ahead by the last :meth:`compile` on this rank
        self.n_ahead = 0

    def add(self, make, *args, first: bool = False, **kwargs) -> Job:
        """A compile ``make(*args, **kwargs)`` (compat.form, compat.expression,
        compat.CellSplitForm); its result is the returned job's ``value`` after
        :meth:`compile`."""
        job = Job(make, args, kwargs)
        self._jobs.append((first, job))
        return job

    def compile(self) -> None:
        """Run every job added (and not yet run); the first error is raised."""
        jobs = [j for first, j in self._jobs if first] + \
            [j for first, j in self._jobs if not first]
        self._jobs.clear()
        self.n_ahead, compiled = 0, {}
        # on every rank: the names a module gets then do not depend on what was first
        compat.settle_coordinate_element(self.mesh)
        cores = _node_cores(self.comm)
        # the first rank's choice: every rank takes part in the barrier below or none
        workers = self.comm.bcast(self.workers or min(4, len(cores)), root=0)
        if workers > 1 and len(jobs) > 1:
            if self.comm.rank == 0:
                try:
                    calls = {j: j.jit_call() for j in jobs}
                    with _on_cores(cores):
                        compiled = self._compile_ahead(
                            {j: c for j, c in calls.items() if c}, workers)
                except Exception as e:  # the jobs' own runs compile (and raise) it
                    # an error leaving this rank here would leave the others waiting
                    log.warning("compiling ahead failed: %s", e)
            # the other ranks wait without spinning (MPI's barrier would hold a core the
            # compilers could use)
            done = self.comm.Ibarrier()
            while not done.Test():
                time.sleep(0.02)
        if self.comm.size > 1:
            compiled = {}  # every rank's own call: it is collective
        for job in jobs:
            job.run(compiled.get(job))

    def _compile_ahead(self, calls: dict, workers: int) -> dict:
        """The recorded calls compiled in threads: {job: the entry point's result}."""
        from dolfinx import jit

        def compile_one(call):
            args, kwargs = call
            try:
                return jit.ffcx_jit(MPI.COMM_SELF, *args, **kwargs)
            except Exception as e:  # the job's own compile raises it
                log.debug("a compile ahead failed: %s", e)
                return None

        _import_build_tools()
        with _in_cache_dir(), _stdout_kept():
            pool = concurrent.futures.ThreadPoolExecutor(workers, thread_name_prefix="jit")
            try:
                futures = {j: pool.submit(compile_one, c) for j, c in calls.items()}
                compiled = {j: f.result() for j, f in futures.items()}
            finally:
                # after Ctrl-C the queued compiles are dropped and the running ones
                # finish, so that none is left half-written in the cache
                pool.shutdown(wait=True, cancel_futures=True)
        compiled = {j: r for j, r in compiled.items() if r is not None}
        self.n_ahead = len(compiled)
        return compiled


def _node_cores(comm) -> set[int]:
    """The cores this rank may use, and under MPI those of every rank on its node."""
    cores = set(os.sched_getaffinity(0))
    if comm.size == 1:
        return cores
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        return set().union(*node.allgather(cores))
    finally:
        node.Free()


@contextlib.contextmanager
def _on_cores(cores: set[int]):
    """This thread, the threads it starts and their compilers on ``cores``; its own
    cores put back after."""
    own = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, cores)
    except OSError:  # not ours to use (a cpuset narrower than the ranks' masks)
        cores = own
    try:
        yield
    finally:
        if cores != own:
            os.sched_setaffinity(0, own)


def _import_build_tools() -> None:
    """Import what cffi builds with before the threads do: setuptools replaces distutils
    as it is imported, and two threads importing it at once can each see half of it (a
    build fails with "dist must be a Distribution instance")."""
    from distutils.core import Distribution

    import cffi.ffiplatform  # noqa: F401

    Distribution({}).get_command_obj("build_ext").ensure_finalized()


@contextlib.contextmanager
def _stdout_kept():
    """FFCx catches the compiler's output by swapping sys.stdout for a buffer and back.
    Two threads doing so at once can leave the process printing into a buffer (the second
    one found there): during the batch sys.stdout is a sink of its own, and the caller's
    is put back after."""
    stdout = sys.stdout
    sys.stdout = io.StringIO()
    try:
        yield
    finally:
        sys.stdout = stdout


@contextlib.contextmanager
def _in_cache_dir():
    """cffi builds a module with the working directory set to the cache and then sets it
    back to what it found. Two threads doing so at once would leave the process in the
    cache, the second having found it there; from the cache both set it back to the cache,
    and the caller's directory is restored once they are done."""
    cwd = os.getcwd()
    cache = compat.jit_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    os.chdir(cache)
    try:
        yield
    finally:
        os.chdir(cwd)
