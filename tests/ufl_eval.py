"""Evaluate UFL expressions of Constants at one point (the tests' window on the UFL)."""

from mpi4py import MPI

import numpy as np
import ufl
from dolfinx import fem
from dolfinx import mesh as dmesh

from fenics_triad import compat

_MESH = dmesh.create_unit_square(MPI.COMM_SELF, 1, 1)


def constant(value):
    return fem.Constant(_MESH, np.asarray(value, dtype=compat.ScalarType))


def evaluate(expr):
    x = ufl.SpatialCoordinate(_MESH)
    # FFCx 0.9 rejects an Expression without coefficients: tie it to x at no cost
    e = ufl.as_ufl(expr) * (1 + x[0] - x[0])
    shape = e.ufl_shape
    ex = compat.expression(e, np.array([[1 / 3, 1 / 3]]))
    return compat.eval_expression(ex, _MESH, [0])[0].reshape(shape)


def scalar_law(law, values, *args):
    """law(c, *args) for a scalar Constant c set to each value in turn (one compile)."""
    c = constant(0.0)
    e = ufl.as_ufl(law(c, *args))
    ex = compat.expression(e, np.array([[1 / 3, 1 / 3]]))
    out = []
    for v in values:
        c.value = v
        out.append(compat.eval_expression(ex, _MESH, [0])[0, 0])
    return np.array(out)
