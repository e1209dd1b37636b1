import gc

from mpi4py import MPI

import pytest


@pytest.fixture(autouse=True)
def collective_teardown():
    yield
    gc.collect()  # PETSc and dolfinx destructors are collective
    MPI.COMM_WORLD.Barrier()


def pytest_collection_modifyitems(config, items):
    if MPI.COMM_WORLD.size > 1:
        skip = pytest.mark.skip(reason="serial only")
        for item in items:
            if "serial" in item.keywords:
                item.add_marker(skip)
