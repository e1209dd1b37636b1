"""Scene files: the gap test (or a strip) as TOML data, SI units, validated.

Every key has a default (``DEFAULTS``); those the paper's text does not give are
listed in ``ASSUMED``. A scene is data only: nothing in it is evaluated.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["ASSUMED", "DEFAULTS", "apply_override", "load_scene", "reference_markdown",
           "validate_scene"]

DEFAULTS: dict[str, dict[str, Any]] = {
    "geometry": {
        "width": 0.05,  # m, specimen width (x)
        "height": 0.05,  # m, gauge height between the grips (y)
        "thickness": 1.5e-3,  # m, H0
        "notch_length": 0.016,  # m, C0 = four stitch widths
        "notch_width": 0.5e-3,  # m, slot cut by the blade
        "stitch_width": 4.0e-3,  # m, wale spacing (RVE width)
        "stitch_height": 2.865e-3,  # m, course spacing
        "clip_extent": 1.0,  # clips end at |y| = clip_extent * height / 2
        "clip_gap": 0.0,  # m, side segment |y| < clip_gap / 2 left free (clips off the crack)
    },
    "mesh": {
        "file": "",  # a user mesh (.msh with the same physical groups); "" = generate
        "far_size": 4.0e-3,  # m
        "band_size": 1.0e-3,  # m, cell size in the band, = the height of its crack row
        "band_height": 8.0e-3,  # m, height of the refined band around y = 0
        "band_cell_length": 0.0,  # m, band cells' length along the crack; 0 = band_size
        "notch_size": 0.0,  # m, cell size around the slot; 0 = the band cells' smaller side
    },
    "loading": {
        "sigma_xx": 0.0,  # Pa, crack-parallel dead-load stress on the clip edges
        "ramp_steps": 4,  # load steps of the sigma_xx ramp (grips held)
        "grip_x": "clamped",  # "clamped" or "sliding": the grips' x constraint
        "max_grip_travel": 0.04,  # m, stop if separation is not reached before
    },
    "model": {
        "parameters": "",  # TOML parameter file; "" = Table I (or the [parameters] table)
        "strain": "hencky",  # small | green | hencky
        "dimension": 2,  # 2 = plane stress (3D solids: material point only, not yet here)
        "degree": 1,  # Lagrange degree of u (1 or 2; e33 is DG of degree - 1)
        "quadrature_degree": 1,  # dx rule; the history lives at its points
        "matrix_damage": True,  # eqs. (13)-(15)
        "yarn_axial_damage": True,  # eq. (19)
        "yarn_transverse_damage": True,  # eqs. (17), (20)
        "geometric_stage": True,  # eqs. (10)-(11)
        "triad_count": 16,  # 16 (the paper), or 8, 4, 2, 1: neighbours merged by weight
        "crack_band": True,  # scale the softening branches by h / h_ref
        "h_ref": 0.0,  # m, crack-band reference width; 0 = one stitch width
        "band_energy": "total",  # the band keeps per crack area: each law's total | post_onset
        "band_axis": "opening",  # the band stretches each law along the opening | its strain
        "band_start": "peak",  # each law's band branch from the crack-row point's peak | its onset
    },
    "solver": {
        "scheme": "staggered",  # staggered | implex | implicit: how damage is integrated
        "control": "crack_opening",  # crack_opening | grip | dissipation (scheme implicit)
        "initial_step": 2.0e-5,  # m of the control variable (opening, or grip)
        "min_step": 1.0e-9,  # m; a step cut below it stops the run (exit 3)
        "max_step": 2.0e-4,  # m
        "release_step": 0.3,  # dissipation: largest step's release, of one crack-row cell's energy
        "release_switch": 1.0e-4,  # dissipation control once a step releases this of the ligament's
        "target_iterations": 4,  # dissipation: Newton iterations per step the step size aims at
        "damage_tolerance": 0.1,  # step control: max |omega_step - omega_predicted| target
        "stagger_tolerance": 1.0e-3,  # staggered: passes until max |delta omega| below this
        "max_staggers": 30,  # staggered: fixed-point passes per step before a cut
        "rtol": 1.0e-6,  # Newton: residual norm relative to the unconstrained one
        "atol": 1.0e-10,  # Newton: absolute residual norm
        "max_iterations": 40,  # Newton iterations per solve
        "max_steps": 3000,  # steps of the opening phase
        "damage_cap": 0.999999,  # damage at most this: residual stiffness 1 - cap (Abaqus DMAX)
        "stop_force_fraction": 0.01,  # separation: force below this fraction of P_max
        "tail_grip_fraction": 0.2,  # P/P_max under which stalled opening control yields to grip
    },
    "output": {
        "directory": "results",  # (the command line's --out wins)
        "fields": True,  # write fields.xdmf
        "fields_every": 10,  # steps between field frames (stages are always written)
    },
}

ASSUMED = {
    "geometry.width", "geometry.height", "geometry.thickness", "geometry.notch_width",
    "geometry.stitch_width", "geometry.stitch_height", "geometry.clip_extent", "geometry.clip_gap",
    "loading.grip_x", "model.h_ref", "model.band_axis", "model.band_start", "mesh.far_size",
    "mesh.band_size", "mesh.band_height", "solver.damage_cap",
}

_CHOICES = {
    "loading.grip_x": ("clamped", "sliding"),
    "model.strain": ("small", "green", "hencky"),
    "model.band_energy": ("total", "post_onset"),
    "model.band_axis": ("opening", "strain"),
    "model.band_start": ("onset", "peak"),
    "solver.scheme": ("implicit", "implex", "staggered"),
    "solver.control": ("dissipation", "crack_opening", "grip"),
}
_POSITIVE = {
    "geometry.width", "geometry.height", "geometry.thickness", "geometry.notch_length",
    "geometry.notch_width", "geometry.stitch_width", "geometry.stitch_height",
    "mesh.far_size", "mesh.band_size", "mesh.band_height", "loading.max_grip_travel",
    "solver.initial_step", "solver.min_step", "solver.max_step", "solver.damage_tolerance",
    "solver.stagger_tolerance", "solver.rtol", "solver.atol", "solver.release_step",
    "solver.release_switch",
}


def _type_ok(default, value) -> bool:
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, float):
        return isinstance(value, int | float) and not isinstance(value, bool)
    return isinstance(value, type(default))


def validate_scene(data: dict, source: str = "scene") -> dict:
    """Return a full scene (defaults filled in) or raise :class:`InputError`."""
    scene = copy.deepcopy(DEFAULTS)
    for section, table in data.items():
        if section == "parameters":
            if not isinstance(table, dict):
                raise InputError("parameters", "expected a table", source)
            scene["parameters"] = table
            continue
        if section not in DEFAULTS:
            raise InputError(section, f"unknown section; expected one of "
                             f"{sorted([*DEFAULTS, 'parameters'])}", source)
        if not isinstance(table, dict):
            raise InputError(section, "expected a table", source)
        for key, value in table.items():
            name = f"{section}.{key}"
            if key not in DEFAULTS[section]:
                raise InputError(name, f"unknown key; expected one of "
                                 f"{sorted(DEFAULTS[section])}", source)
            default = DEFAULTS[section][key]
            if not _type_ok(default, value):
                raise InputError(name, f"expected {type(default).__name__}, got {value!r}",
                                 source)
            scene[section][key] = float(value) if isinstance(default, float) else value
    _check(scene, source)
    return scene


def _check(s: dict, source: str) -> None:
    for name in _POSITIVE:
        sec, key = name.split(".")
        if not s[sec][key] > 0:
            raise InputError(name, f"must be > 0, got {s[sec][key]}", source)
    for name, choices in _CHOICES.items():
        sec, key = name.split(".")
        if s[sec][key] not in choices:
            raise InputError(name, f"expected one of {choices}, got {s[sec][key]!r}", source)
    g, m = s["geometry"], s["mesh"]
    if not g["notch_length"] < g["width"] - 2 * m["band_size"]:
        raise InputError("geometry.notch_length",
                         f"must be shorter than the specimen width {g['width']} m "
                         "less two band elements", source)
    if not g["notch_width"] < m["band_height"] < g["height"]:
        raise InputError("mesh.band_height", "need notch_width < band_height < height", source)
    if not 0 < g["clip_extent"] <= 1:
        raise InputError("geometry.clip_extent", "must be in (0, 1]", source)
    if not 0 <= g["clip_gap"] < g["clip_extent"] * g["height"]:
        raise InputError("geometry.clip_gap", "must be in [0, clip_extent * height)", source)
    if not m["band_size"] < m["band_height"]:
        raise InputError("mesh.band_size", "must be less than mesh.band_height (the crack row "
                         "lies inside the band)", source)
    if 0 < g["clip_gap"] < m["band_size"]:
        raise InputError("geometry.clip_gap", "must be 0 or at least mesh.band_size (the clips "
                         "end on a row boundary of the band, outside its crack row)", source)
    if m["band_size"] > m["far_size"]:
        raise InputError("mesh.band_size", "must not exceed mesh.far_size", source)
    if not 0 <= m["band_cell_length"] <= m["far_size"]:
        raise InputError("mesh.band_cell_length", "must be in [0, mesh.far_size] (0 = "
                         "mesh.band_size)", source)
    if not 0 <= m["notch_size"] <= m["far_size"]:
        raise InputError("mesh.notch_size", "must be in [0, mesh.far_size] (0 = the band "
                         "cells' smaller side)", source)
    sol = s["solver"]
    if not sol["min_step"] <= sol["initial_step"] <= sol["max_step"]:
        raise InputError("solver.initial_step", "need min_step <= initial_step <= max_step",
                         source)
    if sol["control"] == "dissipation" and sol["scheme"] != "implicit":
        raise InputError("solver.control", "dissipation control needs solver.scheme = "
                         "\"implicit\" (the released energy is that of the implicit step)", source)
    if not 1 <= sol["target_iterations"] <= sol["max_iterations"]:
        raise InputError("solver.target_iterations", "must be in [1, solver.max_iterations]",
                         source)
    if s["model"]["dimension"] not in (2, 3):
        raise InputError("model.dimension", "expected 2 or 3", source)
    if s["model"]["triad_count"] not in (1, 2, 4, 8, 16):
        raise InputError("model.triad_count", "expected 16, 8, 4, 2 or 1 (merged triads)",
                         source)
    if s["model"]["degree"] not in (1, 2):
        raise InputError("model.degree", "expected 1 or 2", source)
    if s["model"]["degree"] == 2 and s["model"]["quadrature_degree"] < 2:
        raise InputError("model.quadrature_degree", "P2 needs a rule of degree >= 2 (with one "
                         "point the DG1 e33 is not determined)", source)
    if not 1 <= s["model"]["quadrature_degree"] <= 8:
        raise InputError("model.quadrature_degree", "expected 1..8", source)
    if s["loading"]["ramp_steps"] < 1 or s["solver"]["max_steps"] < 1:
        raise InputError("loading.ramp_steps", "ramp_steps and max_steps must be >= 1", source)
    if s["solver"]["max_staggers"] < 1:
        raise InputError("solver.max_staggers", "must be >= 1", source)
    if not 0 <= s["solver"]["tail_grip_fraction"] < 1:
        raise InputError("solver.tail_grip_fraction", "must be in [0, 1)", source)
    if not 0 < s["solver"]["damage_cap"] <= 1:
        raise InputError("solver.damage_cap", "must be in (0, 1]", source)
    if s["output"]["fields_every"] < 1:
        raise InputError("output.fields_every", "must be >= 1", source)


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
    sec, key = name.strip().split(".", 1)
    data.setdefault(sec, {})
    if not isinstance(data[sec], dict):
        raise InputError(sec, "expected a table", source)
    data[sec][key] = _parse_value(text.strip())


def load_scene(path: str | Path, overrides=()) -> dict:
    """Read, override and validate a scene file; parameter paths resolve beside it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise InputError("scene", f"cannot read file ({e.strerror})", str(path)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError("scene", f"malformed TOML ({e})", str(path)) from None
    for a in overrides:
        apply_override(data, a)
    scene = validate_scene(data, str(path))
    for sec, key in (("model", "parameters"), ("mesh", "file")):
        if scene[sec][key]:
            p = Path(scene[sec][key])
            scene[sec][key] = str(p if p.is_absolute() else path.parent / p)
    scene["source"] = str(path)
    return scene


def reference_markdown() -> str:
    """Every scene key as a markdown table: default, meaning (with unit), assumed or not.

    The meanings are the comments beside ``DEFAULTS`` in this file, so the table cannot
    drift from the code.
    """
    import inspect
    import re

    notes, section = {}, None
    for line in inspect.getsource(inspect.getmodule(reference_markdown)).splitlines():
        m = re.match(r'\s{4}"(\w+)": \{', line)
        if m:
            section = m.group(1)
        m = re.match(r'\s{8}"(\w+)": .*?(?:#\s*(.*))?$', line)
        if m and section:
            notes[f"{section}.{m.group(1)}"] = (m.group(2) or "").strip().replace("|", "\\|")
    rows = ["| key | default | meaning | assumed |", "|---|---|---|---|"]
    for section, table in DEFAULTS.items():
        for key, value in table.items():
            name = f"{section}.{key}"
            shown = f'"{value}"' if isinstance(value, str) else str(value).lower() \
                if isinstance(value, bool) else repr(value)
            rows.append(f"| `{name}` | {shown} | {notes.get(name, '')} | "
                        f"{'yes' if name in ASSUMED else ''} |")
    return "\n".join(rows)
