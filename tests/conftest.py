import gc

from mpi4py import MPI

import pytest


@pytest.fixture(autouse=True)
def collective_teardown():
    yield
    gc.collect()  # PETSc and dolfinx destructors are collective
    MPI.COMM_WORLD.Barrier()


@pytest.fixture
def shared_tmp(tmp_path_factory):
    """shared_tmp(name): one temporary directory for all ranks (made on rank 0)."""
    from pathlib import Path

    def make(name):
        d = tmp_path_factory.mktemp(name) if MPI.COMM_WORLD.rank == 0 else None
        return Path(MPI.COMM_WORLD.bcast(str(d) if d else None, root=0))
    return make


def pytest_collection_modifyitems(config, items):
    if MPI.COMM_WORLD.size > 1:
        skip = pytest.mark.skip(reason="serial only")
        for item in items:
            if "serial" in item.keywords:
                item.add_marker(skip)
