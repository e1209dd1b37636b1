"""Scene files: the gap test as TOML data, SI units, validated into a typed value.

A scene is a frozen :class:`Scene` of six frozen sections (:class:`Geometry`,
:class:`MeshSettings`, :class:`Loading`, :class:`ModelSettings`, :class:`SolverSettings`,
:class:`OutputSettings`), one per table of the file. Each field's metadata holds its
:class:`Key` (default, unit, admissible values, meaning); :data:`SCHEMA`, the checks and
the reference table are built from those fields. Keys the paper's text does not give are
listed in ``ASSUMED``. A scene is data only: nothing in it is evaluated.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

from ..datafile import describe, parse_toml
from ..errors import InputError

__all__ = ["ASSUMED", "DEFAULTS", "SCHEMA", "SECTIONS", "Geometry", "Key", "Loading",
           "MeshSettings", "ModelSettings", "OutputSettings", "Scene", "SolverSettings",
           "apply_override", "estimated_cells", "load_scene", "meshed_thickness",
           "reference_markdown", "validate_scene"]

@dataclasses.dataclass(frozen=True)
class Key:
    """One scene key: its default, unit, admissible values and meaning.

    Numbers are admissible in [low, high] (an open end where ``low_open`` /
    ``high_open``), and always finite; strings with ``choices`` only as one of them.
    """

    default: Any
    unit: str
    meaning: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()

    def admissible(self) -> str:
        """The admissible values as text: the choices, or the interval with its open ends."""
        if self.choices:
            return " \\| ".join(f'"{c}"' if isinstance(c, str) else str(c)
                                for c in self.choices)
        if self.low is None:
            return ""
        return (("(" if self.low_open else "[") + f"{self.low:g}, {self.high:g}"
                + (")" if self.high_open else "]"))

    def check(self, name: str, value, source: str):
        """Return the value in its type (floats as float) or raise InputError."""
        d = self.default
        if isinstance(d, bool):
            ok = isinstance(value, bool)
        elif isinstance(d, int):
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(d, float):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
        else:
            ok = isinstance(value, str)
        if not ok:
            raise InputError(name, f"expected {_TYPE_NAMES[type(d)]}, got {describe(value)}",
                             source)
        if isinstance(d, float):
            try:
                value = float(value)
            except OverflowError:
                raise InputError(name, "number too large", source) from None
            if not math.isfinite(value):
                raise InputError(name, f"must be a finite number, got {value}", source)
        if self.choices and value not in self.choices:
            raise InputError(name, f"expected one of {self.admissible()}, got "
                             f"{str(value)[:40]!r}", source)
        if self.low is not None and not isinstance(d, bool):
            below = value <= self.low if self.low_open else value < self.low
            above = value >= self.high if self.high_open else value > self.high
            if below or above:
                shown = f"{value:g}" if isinstance(value, float) or abs(value) < 1e15 \
                    else f"an integer of {len(str(abs(value)))} digits"
                raise InputError(name, f"must be in {self.admissible()}"
                                 f"{' ' + self.unit if self.unit else ''}, got {shown}",
                                 source)
        return value




_TYPE_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}


def _field(key: Key):
    """A scene dataclass field: its default and, in its metadata, its :class:`Key`."""
    return dataclasses.field(default=key.default, metadata={"key": key})


def _key(default, unit, meaning, low=None, high=None, low_open=False, high_open=False,
         choices=()):
    return _field(Key(default, unit, meaning, low, high, low_open, high_open, choices))


def _len(default, meaning, low=0.0, high=10.0, low_open=True):  # a length in m
    return _key(default, "m", meaning, low, high, low_open=low_open)


def _frac(default, meaning, low=0.0, high=1.0, low_open=True, high_open=False):
    return _key(default, "", meaning, low, high, low_open, high_open)


def _count(default, meaning, low=1, high=10**6):
    return _key(default, "", meaning, low, high)


def _choice(default, meaning, *choices):
    return _key(default, "", meaning, choices=choices)


def _flag(default, meaning):
    return _key(default, "", meaning)


@dataclasses.dataclass(frozen=True)
class Geometry:
    """The specimen (m): its size, the notch C0 and the thickness H0 of G_f = W / (C0 H0)."""

    width: float = _len(0.05, "specimen width (x)")
    height: float = _len(0.05, "gauge height between the grips (y)")
    thickness: float = _len(1.5e-3, "H0", high=1.0)
    notch_length: float = _len(0.016, "C0 = four stitch widths")
    notch_width: float = _len(0.5e-3, "slot cut by the blade", high=1.0)
    stitch_width: float = _len(4.0e-3, "wale spacing (RVE width)", high=1.0)
    stitch_height: float = _len(2.865e-3, "course spacing", high=1.0)
    clip_extent: float = _frac(1.0, "clips end at \\|y\\| = clip_extent * height / 2")
    clip_gap: float = _len(0.0, "side segment \\|y\\| < clip_gap / 2 left free (clips off "
                           "the crack)", low_open=False)


@dataclasses.dataclass(frozen=True)
class MeshSettings:
    """The mesh: generated (sizes in m) or read from a file."""

    file: str = _key("", "", "a user mesh (gmsh .msh, data only, with the physical groups "
                     "of a generated one); \"\" = generate")
    far_size: float = _len(4.0e-3, "cell size away from the band")
    band_size: float = _len(1.0e-3, "cell size in the band, = the height of its crack row")
    band_height: float = _len(8.0e-3, "height of the refined band around y = 0")
    band_cell_length: float = _len(0.0, "band cells' length along the crack; 0 = band_size",
                                   low_open=False)
    notch_size: float = _len(0.0, "cell size around the slot; 0 = the band cells' smaller "
                             "side", low_open=False)
    max_cells: int = _count(2_000_000, "refuse a mesh estimated to have more cells",
                            high=10**8)
    thickness_layers: int = _count(2, "3D: layers of cells through the thickness H0",
                                   high=64)


@dataclasses.dataclass(frozen=True)
class Loading:
    """The loading: the sigma_xx ramp, then the grips opened."""

    sigma_xx: float = _key(0.0, "Pa", "crack-parallel dead-load stress on the clip edges",
                           -1e8, 1e8)
    ramp_steps: int = _count(4, "load steps of the sigma_xx ramp (grips held)")
    grip_x: str = _choice("clamped", "the grips' x constraint", "clamped", "sliding")
    max_grip_travel: float = _len(0.04, "stop if separation is not reached before")


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """Which model: strain measure, thickness hypothesis, effects, crack band."""

    parameters: str = _key("", "", "TOML parameter file; \"\" = Table I (or the "
                           "[parameters] table)")
    strain: str = _choice("hencky", "strain measure", "small", "green", "hencky")
    thickness_strain: str = _choice("plane_stress", "the thickness strain's hypothesis: "
                                    "T_33 = 0, H_33 = 0, or F_33 = 1 / det F_2D",
                                    "plane_stress", "plane_strain", "incompressible")
    triad_thickness_strain: str = _choice("matrix", "the H_33 the triads see: the "
                                          "matrix's (iso-strain), or zero (yarns in the "
                                          "sheet's plane)", "matrix", "zero")
    dimension: int = _key(2, "", "2: the sheet's plane, its thickness strain by "
                          "thickness_strain; 3: a solid through the thickness (free faces)",
                          choices=(2, 3))
    out_of_plane: str = _choice("symmetric", "3D: the mid-plane held flat (u_z = 0 "
                                "there; no bending or buckling of the sheet: the "
                                "symmetric half is meshed), or free",
                                "symmetric", "free")
    left_right: str = _choice("whole", "the whole specimen, or its right half x >= 0 with "
                              "u_x = 0 on x = 0 (the two crack tips run alike; forces "
                              "and energies doubled)", "whole", "symmetric")
    degree: int = _key(1, "", "Lagrange degree of u (e33 is DG of degree - 1)",
                       choices=(1, 2))
    quadrature_degree: int = _count(1, "dx rule; the history lives at its points", high=8)
    matrix_damage: bool = _flag(True, "eqs. (13)-(15)")
    yarn_axial_damage: bool = _flag(True, "eq. (19)")
    yarn_transverse_damage: bool = _flag(True, "eqs. (17), (20)")
    geometric_stage: bool = _flag(True, "eqs. (10)-(11)")
    triad_count: int = _key(16, "", "16 (the paper), or fewer: neighbours merged by weight",
                            choices=(16, 8, 4, 2, 1))
    crack_band: bool = _flag(True, "scale the softening branches by h / h_ref")
    h_ref: float = _len(0.0, "crack-band reference width; 0 = one stitch width", high=1.0,
                        low_open=False)
    band_energy: str = _choice("total", "the band keeps per crack area: each law's total "
                               "or its post-onset part", "total", "post_onset")
    band_axis: str = _choice("opening", "the band stretches each law along the opening or "
                             "its strain", "opening", "strain")
    band_start: str = _choice("peak", "each law's band branch from the crack-row point's "
                              "peak or its onset", "peak", "onset")


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Damage integration, path control and Newton's settings."""

    scheme: str = _choice("staggered", "how damage is integrated", "staggered", "implex",
                          "implicit")
    control: str = _choice("crack_opening", "path control (dissipation: scheme implicit)",
                           "crack_opening", "grip", "dissipation")
    initial_step: float = _len(2.0e-5, "first step of the control variable (opening, or "
                               "grip)", high=1.0)
    min_step: float = _len(1.0e-9, "a step cut below it stops the run (exit 3)", high=1.0)
    max_step: float = _len(2.0e-4, "largest step of the control variable", high=1.0)
    release_step: float = _frac(0.3, "dissipation: largest step's release, of one crack-row "
                                "cell's energy", high=10.0)
    release_region: str = _choice("all", "dissipation: where the controlled release "
                                  "is measured", "all", "band", "crack_row")
    release_switch: float = _frac(1.0e-4, "dissipation control once a step releases this "
                                  "of the ligament's", high_open=True)
    target_iterations: int = _count(4, "dissipation: Newton iterations per step the step "
                                    "size aims at", high=1000)
    damage_tolerance: float = _frac(0.1, "step control: max \\|omega_step - "
                                    "omega_predicted\\| target")
    stagger_tolerance: float = _frac(1.0e-3, "staggered: passes until max \\|delta omega\\| "
                                     "below this")
    max_staggers: int = _count(30, "staggered: fixed-point passes per step before a cut")
    linear_solver: str = _choice("mumps", "solves of the Newton steps: MUMPS' LU, PETSc's "
                                 "own LU (one rank only; MUMPS where a pivot fails it), "
                                 "\"auto\" (PETSc's on one rank, MUMPS' on more), "
                                 "or GMRES with algebraic multigrid (MUMPS where it does "
                                 "not converge)",
                                 "mumps", "petsc", "auto", "gamg")
    rtol: float = _frac(1.0e-6, "Newton: residual norm relative to the unconstrained one",
                        high_open=True)
    atol: float = _key(1.0e-10, "", "Newton: absolute residual norm", 0.0, 1e3, low_open=True)
    max_iterations: int = _count(40, "Newton iterations per solve", high=10_000)
    max_steps: int = _count(3000, "steps of the opening phase", high=10**7)
    damage_cap: float = _frac(0.999999, "damage at most this: residual stiffness 1 - cap "
                              "(Abaqus DMAX)", high_open=True)
    stop_force_fraction: float = _frac(0.01, "separation: force below this fraction of "
                                       "P_max", high_open=True)
    tail_grip_fraction: float = _frac(0.2, "P/P_max under which stalled opening control "
                                      "yields to grip", low_open=False, high_open=True)


@dataclasses.dataclass(frozen=True)
class OutputSettings:
    """What is written besides curve.csv and summary.json."""

    directory: str = _key("results", "", "(the command line's --out wins)")
    fields: bool = _flag(True, "write fields.xdmf")
    fields_every: int = _count(10, "steps between field frames (stages are always "
                               "written)")


@dataclasses.dataclass(frozen=True)
class Scene:
    """One gap-test scene: a checked, immutable value of every key.

    Build it with :func:`load_scene` (a file and ``--set`` overrides) or
    :func:`validate_scene` (data); :meth:`updated` gives a changed copy, checked again.
    ``parameters`` is the scene's own [parameters] table (raw; checked when the model is
    built), ``source`` the file it came from.
    """

    geometry: Geometry = dataclasses.field(default_factory=Geometry)
    mesh: MeshSettings = dataclasses.field(default_factory=MeshSettings)
    loading: Loading = dataclasses.field(default_factory=Loading)
    model: ModelSettings = dataclasses.field(default_factory=ModelSettings)
    solver: SolverSettings = dataclasses.field(default_factory=SolverSettings)
    output: OutputSettings = dataclasses.field(default_factory=OutputSettings)
    parameters: dict | None = None
    source: str | None = None

    def sections(self) -> dict[str, dict[str, Any]]:
        """The keys' values, section by section (``parameters`` and ``source`` left out)."""
        return {sec: dataclasses.asdict(getattr(self, sec)) for sec in SECTIONS}

    def updated(self, values: dict[str, Any]) -> Scene:
        """A copy with ``{"section.key": value}`` changed, checked as a scene file's."""
        data = self.sections()
        for name, value in values.items():
            section, _, key = name.partition(".")
            if section not in data or key not in data[section]:
                raise InputError(name, "unknown key", self.source)
            data[section][key] = value
        if self.parameters is not None:
            data["parameters"] = self.parameters
        return dataclasses.replace(validate_scene(data, self.source or "scene"),
                                   source=self.source)


#: The section classes, in the order of a scene file.
SECTIONS: dict[str, type] = {f.name: f.default_factory for f in dataclasses.fields(Scene)
                             if f.default_factory is not dataclasses.MISSING}

#: Every scene key. A scene file may give any subset; the rest take these defaults.
SCHEMA: dict[str, dict[str, Key]] = {
    sec: {f.name: f.metadata["key"] for f in dataclasses.fields(cls)}
    for sec, cls in SECTIONS.items()}

#: The defaults alone, section by section.
DEFAULTS: dict[str, dict[str, Any]] = Scene().sections()

ASSUMED = {
    "geometry.width", "geometry.height", "geometry.thickness", "geometry.notch_width",
    "geometry.stitch_width", "geometry.stitch_height", "geometry.clip_extent", "geometry.clip_gap",
    "loading.grip_x", "model.h_ref", "model.band_axis", "model.band_start", "mesh.far_size",
    "mesh.band_size", "mesh.band_height", "solver.damage_cap",
}



def validate_scene(data: dict, source: str = "scene") -> Scene:
    """Return the full :class:`Scene` (defaults filled in) or raise :class:`InputError`."""
    values, parameters = {sec: {} for sec in SCHEMA}, None
    for section, table in data.items():
        if section == "parameters":
            if not isinstance(table, dict):
                raise InputError("parameters", "expected a table", source)
            parameters = table
            continue
        if section not in SCHEMA:
            raise InputError(str(section)[:40], f"unknown section; expected one of "
                             f"{sorted([*SCHEMA, 'parameters'])}", source)
        if not isinstance(table, dict):
            raise InputError(section, "expected a table", source)
        for key, value in table.items():
            name = f"{section}.{str(key)[:40]}"
            if key not in SCHEMA[section]:
                raise InputError(name, f"unknown key; expected one of "
                                 f"{sorted(SCHEMA[section])}", source)
            values[section][key] = SCHEMA[section][key].check(name, value, source)
    scene = Scene(**{sec: SECTIONS[sec](**v) for sec, v in values.items()},
                  parameters=parameters)
    _check(scene, source)
    return scene


def _check(s: Scene, source: str) -> None:
    """The conditions that couple keys."""
    g, m = s.geometry, s.mesh
    if not g.notch_length < g.width - 2 * m.band_size:
        raise InputError("geometry.notch_length",
                         f"must be shorter than the specimen width {g.width} m "
                         "less two band elements", source)
    if not g.notch_width < m.band_height < g.height:
        raise InputError("mesh.band_height", "need notch_width < band_height < height", source)
    if not 0 <= g.clip_gap < g.clip_extent * g.height:
        raise InputError("geometry.clip_gap", "must be in [0, clip_extent * height)", source)
    if not m.band_size < m.band_height:
        raise InputError("mesh.band_size", "must be less than mesh.band_height (the crack row "
                         "lies inside the band)", source)
    if 0 < g.clip_gap < m.band_size:
        raise InputError("geometry.clip_gap", "must be 0 or at least mesh.band_size (the clips "
                         "end on a row boundary of the band, outside its crack row)", source)
    if m.band_size > m.far_size:
        raise InputError("mesh.band_size", "must not exceed mesh.far_size", source)
    if not 0 <= m.band_cell_length <= m.far_size:
        raise InputError("mesh.band_cell_length", "must be in [0, mesh.far_size] (0 = "
                         "mesh.band_size)", source)
    if not 0 <= m.notch_size <= m.far_size:
        raise InputError("mesh.notch_size", "must be in [0, mesh.far_size] (0 = the band "
                         "cells' smaller side)", source)
    sol = s.solver
    if not sol.min_step <= sol.initial_step <= sol.max_step:
        raise InputError("solver.initial_step", "need min_step <= initial_step <= max_step",
                         source)
    if sol.control == "dissipation" and sol.scheme != "implicit":
        raise InputError("solver.control", "dissipation control needs solver.scheme = "
                         "\"implicit\" (the released energy is that of the implicit step)",
                         source)
    if not 1 <= sol.target_iterations <= sol.max_iterations:
        raise InputError("solver.target_iterations", "must be in [1, solver.max_iterations]",
                         source)
    if s.model.dimension == 3:
        # a solid has no thickness hypothesis: its faces are free and its triads see H_33
        for key, value in (("thickness_strain", s.model.thickness_strain),
                           ("triad_thickness_strain", s.model.triad_thickness_strain)):
            if value != DEFAULTS["model"][key]:
                raise InputError(f"model.{key}", "a hypothesis of 2D scenes; a 3D specimen "
                                 "solves the thickness strain (model.dimension = 3)", source)
        if s.model.out_of_plane == "symmetric" and m.thickness_layers % 2:
            raise InputError("mesh.thickness_layers", "must be even: the held mid-plane "
                             "(model.out_of_plane = symmetric) halves them", source)
        if m.file:
            raise InputError("mesh.file", "3D specimens are generated (a mesh file is a 2D "
                             "sheet; model.dimension = 3)", source)
    if m.file and s.model.left_right == "symmetric":
        raise InputError("model.left_right", "the symmetric half is generated (a mesh "
                         "file is the whole sheet)", source)
    if not m.file:
        n = estimated_cells(s)
        if n > m.max_cells:
            raise InputError("mesh.max_cells", f"the generated mesh would have about {n:.3g} "
                             f"cells, more than mesh.max_cells = {m.max_cells}; coarsen "
                             "mesh.band_size or mesh.far_size, or raise the limit", source)
    if s.model.degree == 2 and s.model.quadrature_degree < 2:
        raise InputError("model.quadrature_degree", "P2 needs a rule of degree >= 2 (with one "
                         "point the DG1 e33 is not determined)", source)


def meshed_thickness(s: Scene) -> tuple[float, int]:
    """(the thickness a 3D mesh spans, its layers of cells): H0 in
    ``mesh.thickness_layers``, or with the mid-plane held its symmetric half H0/2 in half
    as many; (H0, 0) for a 2D sheet."""
    g, m = s.geometry, s.mesh
    if s.model.dimension == 2:
        return g.thickness, 0
    if s.model.out_of_plane == "symmetric":
        return g.thickness / 2, m.thickness_layers // 2
    return g.thickness, m.thickness_layers


def estimated_cells(s: Scene) -> float:
    """Cells of the generated mesh, estimated from the sizes: band and far field at
    their sizes, the grading between them left out (the shipped scenes have 1.1-2.1x
    this many)."""
    g, m = s.geometry, s.mesh
    # ratios first: a product of two sizes near the smallest float underflows to 0
    band = (g.width / m.band_size) * (m.band_height / (m.band_cell_length or m.band_size))
    far = (g.width / m.far_size) * ((g.height - m.band_height) / m.far_size)
    # 3D: each triangle a prism per layer, each prism three tetrahedra
    per_triangle = 3 * meshed_thickness(s)[1] if s.model.dimension == 3 else 1
    return 2.0 * (band + far) * per_triangle


def _parse_value(text: str):
    """A --set value as TOML data (a number, bool or quoted string); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_override(data: dict, assignment: str, source: str = "--set") -> None:
    """Apply one ``section.key=value`` override to raw scene data (validated later)."""
    if "=" not in assignment or "." not in assignment.split("=", 1)[0]:
        raise InputError(assignment, "expected section.key=value", source)
    name, text = assignment.split("=", 1)
    *tables, key = name.strip().split(".")  # parameters.matrix.E: a table in a table
    for i, t in enumerate(tables):
        data = data.setdefault(t, {})
        if not isinstance(data, dict):
            raise InputError(".".join(tables[:i + 1]), "is not a table", source)
    data[key] = _parse_value(text.strip())


def load_scene(path: str | Path, overrides=()) -> Scene:
    """Read, override and validate a scene file; parameter and mesh paths resolve beside it."""
    path = Path(path)
    data = parse_toml(path, "scene")
    for a in overrides:
        apply_override(data, a)
    scene = validate_scene(data, str(path))

    def beside(name: str) -> str:
        return name and str(Path(name) if Path(name).is_absolute() else path.parent / name)

    return dataclasses.replace(
        scene, source=str(path),
        model=dataclasses.replace(scene.model, parameters=beside(scene.model.parameters)),
        mesh=dataclasses.replace(scene.mesh, file=beside(scene.mesh.file)))


def reference_markdown() -> str:
    """Every scene key as a markdown table: default, unit, admissible values, meaning,
    assumed or not; generated from :data:`SCHEMA`, so it cannot drift from the code."""
    rows = ["| key | default | unit | admissible | meaning | assumed |",
            "|---|---|---|---|---|---|"]
    for section, table in SCHEMA.items():
        for key, k in table.items():
            name, value = f"{section}.{key}", k.default
            shown = f'"{value}"' if isinstance(value, str) else str(value).lower() \
                if isinstance(value, bool) else repr(value)
            rows.append(f"| `{name}` | {shown} | {k.unit} | {k.admissible()} | {k.meaning} | "
                        f"{'yes' if name in ASSUMED else ''} |")
    return "\n".join(rows)
