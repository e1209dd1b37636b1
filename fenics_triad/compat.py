"""Everything that differs between dolfinx 0.5.2 (Debian 12) and 0.9.0 (Debian 13).

Shims probe features, as scifem's compat.py does; no version numbers are compared
and no other module branches on the dolfinx version.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem

__all__ = [
    "ScalarType",
    "cell_dofs",
    "cell_size",
    "CellSplitForm",
    "clear_stale_jit_entries",
    "eval_expression",
    "expression",
    "form",
    "jit_cache_dir",
    "mixed_space",
    "model_to_mesh",
    "petsc_vec",
    "quadrature_points",
    "quadrature_space",
    "scalar_space",
    "split_measure",
    "vector_space",
]

_NEW = hasattr(fem, "functionspace")  # 0.7+: basix.ufl elements, functionspace()

if _NEW:
    import basix.ufl
    from dolfinx import default_scalar_type as ScalarType
else:
    from petsc4py.PETSc import ScalarType  # noqa: N812

#: JIT options for every form and Expression (a long timeout: parallel cold compiles wait).
# A long timeout: processes that find another one compiling the same form wait for it
# (FFCx's default of 10 s fails a sweep run as parallel jobs on a cold cache). -O1 -g0:
# a shorter cold compile than -O2 with debug information, at the same time per iteration
# and the same curve (docs/cost.md).
JIT_OPTIONS = {"cffi_extra_compile_args": ["-O1", "-g0"], "timeout": 600}
if os.environ.get("FENICS_TRIAD_JIT_CACHE"):  # e.g. a node-local cache on a cluster
    JIT_OPTIONS["cache_dir"] = os.environ["FENICS_TRIAD_JIT_CACHE"]


def _indexed_value_numbering() -> bool:
    """Let FFCx's value numbering find a graph node by a dict, not a linear search.

    Both releases' ``ValueNumberer.get_node_symbols`` scan every node of the integrand's
    scalar graph, comparing expressions, for each operand of a ListTensor, Variable or
    ComponentTensor: quadratic in the graph's size, and for the 16-triad forms the
    largest part of FFCx's own time. A dict keyed by the same expressions (UFL hashes
    and compares them structurally) returns the same first node, so the generated code
    is the same byte for byte (a test compares it). False where FFCx differs."""
    try:
        from ffcx.ir.analysis import valuenumbering
    except ImportError:
        return False
    numberer = getattr(valuenumbering, "ValueNumberer", None)
    if numberer is None or not hasattr(numberer, "get_node_symbols"):
        return False

    def get_node_symbols(self, expr):
        index = self.__dict__.get("_node_index")
        if index is None or self._indexed_nodes != len(self.G.nodes):  # built, or grown
            index = {}
            for i, v in self.G.nodes.items():
                index.setdefault(v["expression"], i)
            self._node_index, self._indexed_nodes = index, len(self.G.nodes)
        return self.V_symbols[index[expr]]

    global _LINEAR_NODE_SYMBOLS
    _LINEAR_NODE_SYMBOLS = numberer.get_node_symbols
    numberer.get_node_symbols = get_node_symbols
    return True


_LINEAR_NODE_SYMBOLS = None  # FFCx's own search, kept for the test that compares them


#: whether FFCx's value numbering is indexed (:func:`_indexed_value_numbering`)
INDEXED_VALUE_NUMBERING = _indexed_value_numbering()


def _lagrange(msh, degree, shape=(), family="Lagrange"):
    if _NEW:
        return basix.ufl.element(family, msh.basix_cell(), degree, shape=shape or None)
    if shape:
        return ufl.VectorElement(family, msh.ufl_cell(), degree, dim=shape[0])
    return ufl.FiniteElement(family, msh.ufl_cell(), degree)


def _space(msh, element):
    return fem.functionspace(msh, element) if _NEW else fem.FunctionSpace(msh, element)


def vector_space(msh, degree: int = 1):
    """Continuous Lagrange vector space of the mesh's geometric dimension."""
    return _space(msh, _lagrange(msh, degree, (msh.geometry.dim,)))


def scalar_space(msh, family: str = "DG", degree: int = 0):
    """Scalar space (default DG0, one value per cell)."""
    return _space(msh, _lagrange(msh, degree, (), family))


def cell_vector_space(msh, size: int):
    """DG0 space with ``size`` values per cell."""
    return _space(msh, _lagrange(msh, 0, (size,), "DG"))


def mixed_space(msh, degree: int, e33_degree: int):
    """P_k displacement x DG_(k-1) out-of-plane strain, for 2D plane stress."""
    u_el = _lagrange(msh, degree, (2,))
    e_el = _lagrange(msh, e33_degree, (), "DG")
    if _NEW:
        return _space(msh, basix.ufl.mixed_element([u_el, e_el]))
    return _space(msh, ufl.MixedElement([u_el, e_el]))


def quadrature_space(msh, degree: int, size: int):
    """Quadrature space with ``size`` values per point (default scheme), always vector-valued."""
    if _NEW:
        el = basix.ufl.quadrature_element(
            msh.basix_cell(), value_shape=(size,), scheme="default", degree=degree
        )
    else:
        el = ufl.VectorElement("Quadrature", msh.ufl_cell(), degree, dim=size,
                               quad_scheme="default")
    return _space(msh, el)


def quadrature_points(msh, degree: int) -> np.ndarray:
    """Reference points of the default quadrature rule (the forms' dx rule)."""
    import basix

    return np.asarray(basix.make_quadrature(_basix_cell(msh), degree)[0])


def quadrature_weights(msh, degree: int) -> np.ndarray:
    """Reference weights of the default quadrature rule."""
    import basix

    return np.asarray(basix.make_quadrature(_basix_cell(msh), degree)[1])


def _basix_cell(msh):
    import basix

    name = msh.topology.cell_name()
    return getattr(basix.CellType, name if isinstance(name, str) else name.name)


def _options(form_options, jit_options):
    key = ("form_compiler_options", "jit_options") if _NEW else ("form_compiler_params",
                                                                  "jit_params")
    return {key[0]: form_options or {}, key[1]: {**JIT_OPTIONS, **(jit_options or {})}}


def jit_cache_dir(jit_options=None) -> Path:
    """The directory FFCx's JIT keeps compiled forms in (``FENICS_TRIAD_JIT_CACHE``, else
    dolfinx's default, ~/.cache/fenics)."""
    from dolfinx import jit

    given = {**JIT_OPTIONS, **(jit_options or {})}.get("cache_dir")
    return Path(given) if given else Path(
        (jit.get_options if hasattr(jit, "get_options") else jit.get_parameters)()["cache_dir"])


def clear_stale_jit_entries(max_age: float | None = None, jit_options=None) -> list[Path]:
    """Mark as failed the unfinished compiles in the JIT cache older than ``max_age``
    seconds (default: the JIT timeout); the ``.c`` files renamed ``.c.failed``.

    A process killed outright (kill -9, a node lost) while compiling leaves its ``.c``
    without the ``.c.cached`` that says it is done, and every later process that needs
    that form waits the JIT timeout for it and fails. A compile older than the timeout
    has nobody left waiting for it: whoever did has failed already. FFCx compiles a
    renamed entry afresh."""
    age = JIT_OPTIONS["timeout"] if max_age is None else max_age
    cache, now, cleared = jit_cache_dir(jit_options), time.time(), []
    for c in sorted(cache.glob("*.c")) if cache.is_dir() else ():
        with contextlib.suppress(OSError):  # another process finished or cleared it
            if not c.with_suffix(".c.cached").exists() and now - c.stat().st_mtime >= age:
                os.replace(c, c.with_suffix(".c.failed"))
                cleared.append(c)
    return cleared


@contextlib.contextmanager
def _interrupt_safe_compile(jit_options):
    """FFCx marks a compile in its cache by the module's ``.c`` file and its end by a
    ``.c.cached`` file; a compile that fails with an error has its ``.c`` renamed to
    ``.c.failed``. An interrupt (Ctrl-C, or SIGTERM, which the CLI turns into
    KeyboardInterrupt) is not an error to FFCx, so its ``.c`` stayed, and every later
    process that needed that form waited the JIT timeout for it and failed. On an
    interrupt, the unfinished ``.c`` files written since the compile began are renamed
    as FFCx renames a failed one. FFCx does not say which of them are this process's: a
    compile that another process began meanwhile on the same cache loses its file too
    and fails with an error (the next run compiles it), where before every later run
    waited and failed."""
    cache = jit_cache_dir(jit_options)
    begun = time.time()
    try:
        yield
    except Exception:
        raise
    except BaseException:
        for c in cache.glob("*.c"):
            with contextlib.suppress(OSError):
                if c.stat().st_mtime >= begun - 1 and not c.with_suffix(".c.cached").exists():
                    os.replace(c, c.with_suffix(".c.failed"))
        raise


def settle_coordinate_element(msh) -> None:
    """Give the mesh's coordinate element the Lagrange variant FFCx gives it.

    FFCx 0.5 sets an unset variant to "equispaced" in place, on the mesh's UFL domain, as
    it compiles the first form on that mesh. The element is part of the signature that
    names every later module in the cache, and of the names of the kernels in it. A form
    compiled in one thread while an Expression is named in another gives the Expression's
    module and its kernel names from the two elements: the build fails, or the cache
    keeps a module that no later run can load. Settled once before compiling, the
    element is what FFCx would make it and no compile changes it. Basix elements (0.7+)
    are not changed by FFCx: nothing to do."""
    if _NEW:
        return
    domain = msh.ufl_domain()
    element = domain._ufl_coordinate_element
    sub = getattr(element, "_sub_element", None)
    if sub is None or sub._variant is not None:
        return
    # the element FFCx's form analysis puts in its place
    domain._ufl_coordinate_element = ufl.VectorElement(ufl.FiniteElement(
        element.family(), element.cell(), element.degree(), element.quadrature_scheme(),
        variant="equispaced"))


def form(a, form_options=None, jit_options=None):
    """fem.form with compiler and JIT options under either release's keywords."""
    with _interrupt_safe_compile(jit_options):
        return fem.form(a, **_options(form_options, jit_options))


def expression(e, points, form_options=None, jit_options=None):
    """fem.Expression with the same options."""
    with _interrupt_safe_compile(jit_options):
        return fem.Expression(e, points, **_options(form_options, jit_options))


class CellSplitForm:
    """A form whose cell integrals ``dx(0)`` and ``dx(1)`` cover the cells a mask puts in
    each part (:meth:`split`), compiled once: a new split re-creates the dolfinx Form
    around the same kernels, with no JIT and no UFL analysis.

    ``a`` is written with the measure :func:`split_measure` gives.
    """

    def __init__(self, a, msh, form_options=None, jit_options=None):
        from dolfinx import jit

        self.mesh, self.ufl_form = msh, a
        opts = _options(form_options, jit_options)
        fc, jo = opts.values()
        self._ids = sorted({i.subdomain_id() for i in a.integrals()
                            if i.integral_type() == "cell"})
        self._other = self._other_domains(a)
        if _NEW:
            with _interrupt_safe_compile(jo):
                self._compiled = fem.compile_form(msh.comm, a, form_compiler_options=fc,
                                                  jit_options=jo)
            self._coefficients = {c: c for c in ufl.algorithms.extract_coefficients(a)}
            self._constants = {c: c for c in ufl.algorithms.analysis.extract_constants(a)}
        else:
            fc = dict(fc, scalar_type="double")
            with _interrupt_safe_compile(jo):
                ufcx_form, self._module, self._code = jit.ffcx_jit(
                    msh.comm, a, form_compiler_params=fc, jit_params=jo)
            self._ufcx = ufcx_form
            original = a.coefficients()
            self._coeffs = [original[ufcx_form.original_coefficient_position[i]]._cpp_object
                            for i in range(ufcx_form.num_coefficients)]
            self._consts = [c._cpp_object for c in a.constants()]
            from dolfinx.cpp.fem import Form_float64
            from dolfinx.fem.forms import FormMetaClass
            self._cls = type("Form", (FormMetaClass, Form_float64), {})
        self._spaces = [arg.ufl_function_space() for arg in a.arguments()]

    @staticmethod
    def _other_domains(a) -> dict:
        """The facet (and vertex) integrals' domains, as the form gives them."""
        data = next(iter(a.subdomain_data().values()), {})
        kinds = ("exterior_facet", "interior_facet", "vertex")
        if not _NEW:
            from dolfinx import cpp

            return {getattr(cpp.fem.IntegralType, k): data.get(k) for k in kinds}
        other = {}
        for kind in kinds:
            if data.get(kind):
                ids = sorted({i.subdomain_id() for i in a.integrals()
                              if i.integral_type() == kind and i.subdomain_id() != "everywhere"})
                itype = getattr(fem.IntegralType, kind)
                other[itype] = fem.forms.get_integration_domains(itype, data[kind][0], ids)
        return other

    def split(self, part1: np.ndarray):
        """The Form over the owned cells: ``dx(1)`` where ``part1`` (a boolean per local
        cell) is true, ``dx(0)`` elsewhere."""
        n_owned = self.mesh.topology.index_map(self.mesh.topology.dim).size_local
        mask = np.asarray(part1[:n_owned], dtype=bool)
        cells = {0: np.flatnonzero(~mask).astype(np.int32),
                 1: np.flatnonzero(mask).astype(np.int32)}
        if _NEW:
            return fem.create_form(
                self._compiled, self._spaces, self.mesh,
                {fem.IntegralType.cell: [(i, cells[i]) for i in self._ids], **self._other},
                self._coefficients, self._constants)
        from dolfinx import cpp
        from dolfinx.mesh import meshtags

        order = np.arange(n_owned, dtype=np.int32)
        tags = meshtags(self.mesh, self.mesh.topology.dim, order,
                        mask.astype(np.int32))
        subdomains = {cpp.fem.IntegralType.cell: tags, **self._other}
        return self._cls(self._ufcx, [V._cpp_object for V in self._spaces], self._coeffs,
                         self._consts, subdomains, self.ufl_form.ufl_domain().ufl_cargo(),
                         self._module.ffi, self._code)


def split_measure(msh, metadata):
    """The dx of a :class:`CellSplitForm`: ``dx(0)`` and ``dx(1)`` (its cells are set by
    each split)."""
    from dolfinx.mesh import meshtags

    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local
    tags = meshtags(msh, tdim, np.arange(n, dtype=np.int32), np.ones(n, dtype=np.int32))
    return ufl.Measure("dx", domain=msh, subdomain_data=tags, metadata=metadata)


def eval_expression(expr, msh, cells) -> np.ndarray:
    """Evaluate an Expression on local cells: (num_cells, points x value size)."""
    cells = np.asarray(cells, dtype=np.int32)
    return expr.eval(msh, cells) if _NEW else expr.eval(cells)


def cell_dofs(V) -> np.ndarray:
    """Dofmap as a (num_cells, dofs per cell) array of (blocked) dof indices."""
    dm = V.dofmap.list
    if hasattr(dm, "array"):
        return dm.array.reshape(-1, V.dofmap.dof_layout.num_dofs)
    return np.asarray(dm)


def petsc_vec(u):
    """The PETSc vector behind a Function."""
    return u.x.petsc_vec if hasattr(u.x, "petsc_vec") else u.vector


def cell_size(msh, cells) -> np.ndarray:
    """Element size h (longest edge) of the given local cells."""
    tdim = msh.topology.dim
    cells = np.asarray(cells, dtype=np.int32)
    msh.topology.create_entities(1)
    if hasattr(msh, "h"):
        return msh.h(tdim, cells)
    from dolfinx import cpp

    # Debian's 0.5.2 wraps the C++ mesh in a plain Python class (attribute _mesh)
    return cpp.mesh.h(getattr(msh, "_mesh", msh), tdim, cells)


def cell_nodes(msh) -> np.ndarray:
    """Geometry node coordinates of the local cells, shape (cells, nodes per cell, 3)."""
    dm = msh.geometry.dofmap
    if hasattr(dm, "array"):  # 0.5.2: an AdjacencyList
        dm = dm.array.reshape(-1, dm.offsets[1] - dm.offsets[0])
    return msh.geometry.x[np.asarray(dm)]


@contextlib.contextmanager
def sigint_kept():
    """Put the SIGINT handler back after using gmsh in the block.

    gmsh 4.8 (Debian 12) sets SIGINT to SIG_DFL when imported and 4.13 (Debian 13) in
    ``initialize``; only ``finalize`` restores it, on the rank that meshes. The other
    ranks would then die at Ctrl-C with their files open.
    """
    main = threading.current_thread() is threading.main_thread()
    before = signal.getsignal(signal.SIGINT) if main else None
    try:
        yield
    finally:
        if before is not None:
            signal.signal(signal.SIGINT, before)


def model_to_mesh(model, comm, rank: int, gdim: int):
    """gmsh model -> (mesh, cell_tags, facet_tags)."""
    from dolfinx.io import gmshio

    out = gmshio.model_to_mesh(model, comm, rank, gdim=gdim)
    if hasattr(out, "mesh"):  # 0.10's MeshData
        return out.mesh, out.cell_tags, out.facet_tags
    return out[0], out[1], out[2]


def num_local_cells(msh) -> int:
    """Owned plus ghost cells on this rank."""
    im = msh.topology.index_map(msh.topology.dim)
    return im.size_local + im.num_ghosts

