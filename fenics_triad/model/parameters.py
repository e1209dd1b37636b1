"""Material parameters of the microplane-triad model (Table I), SI units.

Each group of Table I is a small dataclass that checks itself; :class:`Parameters`
holds them all, reads and writes TOML (one table per group, keys as in Table I) and
checks the conditions that couple groups (phi_m + phi_y = 1, continuity of the axial
law (19) at eps_N1).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np
import ufl

from ..errors import InputError

__all__ = [
    "ASSUMED",
    "Isotropic",
    "LawOps",
    "Matrix",
    "Parameters",
    "TransverselyIsotropic",
    "VolumeFraction",
    "YarnAxialDamage",
    "YarnGeometric",
    "YarnTransverseDamage",
    "axial_law_jump",
    "load_parameters",
    "NUMPY_OPS",
    "UFL_OPS",
]

#: Values the paper does not give; the default is an assumption.
ASSUMED = {"yarn_geometric.E_N": "missing in Table I; 'same order as the matrix stiffness'"}


class LawOps(NamedTuple):
    """The operations a damage law is written with: UFL's for the forms, numpy's for the
    crack band's calibration integrals, so that each law is written once."""

    where: Callable
    le: Callable
    lt: Callable
    ge: Callable
    maximum: Callable
    exp: Callable


UFL_OPS = LawOps(ufl.conditional, ufl.le, ufl.lt, ufl.ge, ufl.max_value, ufl.exp)
NUMPY_OPS = LawOps(np.where, np.less_equal, np.less, np.greater_equal, np.maximum, np.exp)


def _ramp(e, e0: float, e1: float, ops: LawOps):
    # the linear ramp of eqs. (15) and (20): 0 to e0, 1 from e1
    t = (e - e0) / (e1 - e0)
    return ops.where(ops.le(e, e0), 0.0, ops.where(ops.ge(e, e1), 1.0, t))


def _ramp_area(e0: float, e1: float) -> float:
    # int (1 - omega) e de over the ramp from e0 to e1
    d = e1 - e0
    return e0 * d / 2 + d**2 / 6


def _positive(section: str, **values: float) -> None:
    for key, v in values.items():
        if not v > 0:
            raise InputError(f"{section}.{key}", f"must be > 0, got {v}")


@dataclasses.dataclass(frozen=True)
class VolumeFraction:
    """Volume fractions phi_m, phi_y of the iso-strain mix, eq. (2)."""

    matrix: float = 0.72
    yarn: float = 0.28

    def __post_init__(self):
        for key in ("matrix", "yarn"):
            v = getattr(self, key)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"volume_fraction.{key}", f"must be in [0, 1], got {v}")
        if abs(self.matrix + self.yarn - 1.0) > 1e-9:
            raise InputError(
                "volume_fraction",
                f"matrix + yarn must be 1 (eq. 2), got {self.matrix + self.yarn:.6g}",
            )


@dataclasses.dataclass(frozen=True)
class Isotropic:
    """Isotropic elastic constants E (Pa), nu."""

    E: float
    nu: float

    def _check(self, section: str) -> None:
        _positive(section, E=self.E)
        if not -1.0 < self.nu < 0.5:
            raise InputError(f"{section}.nu", f"must be in (-1, 0.5), got {self.nu}")


@dataclasses.dataclass(frozen=True)
class Matrix(Isotropic):
    """PDMS: elasticity (3) and Mazars-type damage thresholds (15)."""

    E: float = 1.51e6
    nu: float = 0.49
    eps_mc: float = 0.698
    eps_mf: float = 0.728

    @property
    def damage_onset(self) -> float:
        """Where eq. (15)'s damage starts (eps_mc)."""
        return self.eps_mc

    @property
    def damage_end(self) -> float:
        """Where it is complete (eps_mf)."""
        return self.eps_mf

    #: driven by the yarn's transverse strain (a geometric stage acts on c eps_T)
    transverse: ClassVar[bool] = False

    def omega(self, e, ops: LawOps = UFL_OPS):
        """Eq. (15): omega_m linear from eps_mc to eps_mf in the drive e (eps_m^+)."""
        return _ramp(e, self.eps_mc, self.eps_mf, ops)

    def post_onset_area(self) -> float:
        """int (1 - omega_m) e de from eps_mc to eps_mf: the post-onset energy per unit E."""
        return _ramp_area(self.eps_mc, self.eps_mf)

    def __post_init__(self):
        self._check("matrix")
        if not 0.0 <= self.eps_mc < self.eps_mf:
            raise InputError(
                "matrix.eps_mc", f"need 0 <= eps_mc < eps_mf, got {self.eps_mc} >= {self.eps_mf}"
            )


@dataclasses.dataclass(frozen=True)
class TransverselyIsotropic:
    """Engineering constants of a transversely isotropic solid, axis 1 = yarn n."""

    E_N: float
    E_T: float
    G_12: float
    nu_12: float
    nu_23: float

    def _check(self, section: str) -> None:
        _positive(section, E_N=self.E_N, E_T=self.E_T, G_12=self.G_12)
        if not -1.0 < self.nu_23 < 1.0:
            raise InputError(f"{section}.nu_23", f"must be in (-1, 1), got {self.nu_23}")
        # positive definite normal compliance block: all principal minors > 0
        if 1.0 - self.nu_23 - 2.0 * self.nu_12**2 * self.E_T / self.E_N <= 0.0:
            raise InputError(
                f"{section}.nu_12",
                "stiffness not positive definite: need 1 - nu_23 - 2 nu_12^2 E_T/E_N > 0",
            )

    @property
    def G_23(self) -> float:
        """Transverse shear modulus E_T / (2 (1 + nu_23)): the yarn is transversely
        isotropic, so G_23 is not a constant of its own."""
        return self.E_T / (2.0 * (1.0 + self.nu_23))


@dataclasses.dataclass(frozen=True)
class Yarn(TransverselyIsotropic):
    """Calibrated yarn material stiffness C^yar of eqs. (10)-(11)."""

    E_N: float = 2.75e8
    E_T: float = 2.75e7
    G_12: float = 1.03125e7
    nu_12: float = 0.30
    nu_23: float = 0.32

    def __post_init__(self):
        self._check("yarn")


@dataclasses.dataclass(frozen=True)
class YarnGeometric(TransverselyIsotropic):
    """Geometric (low-stiffness) stage C^geo and switching strain eps_sw, eqs. (10)-(11)."""

    E_N: float = 1.0e6
    E_T: float = 1.0e5
    G_12: float = 3.75e4
    nu_12: float = 0.30
    nu_23: float = 0.32
    eps_sw: float = 0.12

    def __post_init__(self):
        self._check("yarn_geometric")
        _positive("yarn_geometric", eps_sw=self.eps_sw)


@dataclasses.dataclass(frozen=True)
class YarnAxialDamage:
    """Two-stage axial yarn damage, eq. (19)."""

    eps_N0: float = 0.40
    eps_N1: float = 0.41
    R_drop: float = 9.25
    R_1: float = 0.3076
    R_2: float = 2.0e5
    q: float = 4.25

    @property
    def damage_onset(self) -> float:
        """Where eq. (19)'s damage starts (eps_N0)."""
        return self.eps_N0

    @property
    def damage_end(self) -> float:
        """Where the stage-3 tail has fallen below e^-60 of R_1 (the law never ends)."""
        tail = (60 / self.R_2) ** (1 / self.q) if self.R_2 > 0 else math.inf
        return self.eps_N0 + max(2 * (self.eps_N1 - self.eps_N0), tail)

    transverse: ClassVar[bool] = False

    def omega(self, e, ops: LawOps = UFL_OPS):
        """Eq. (19): omega_N of the drive e (eps_N): the drop to eps_N1, then the
        exponential tail."""
        es = ops.maximum(e, self.eps_N0)  # keeps the inactive branches finite
        stage2 = (1 + self.R_drop) * (1 - self.eps_N0 / es)
        stage3 = 1 - self.R_1 / es * ops.exp(-self.R_2 * (es - self.eps_N0) ** self.q)
        return ops.where(ops.le(e, self.eps_N0), 0.0,
                         ops.where(ops.lt(e, self.eps_N1), stage2, stage3))

    def post_onset_area(self) -> float:
        """int (1 - omega_N) e de from eps_N0 to :attr:`damage_end`: the drop's area in
        closed form, the tail's by the trapezoid rule."""
        e0, d1 = self.eps_N0, self.eps_N1 - self.eps_N0
        x = np.linspace(d1, self.damage_end - e0, 200001)
        tail = (1 - self.omega(e0 + x, NUMPY_OPS)) * (e0 + x)
        return e0 * d1 - self.R_drop * d1**2 / 2 + float(
            np.sum(0.5 * (tail[1:] + tail[:-1]) * np.diff(x)))

    def __post_init__(self):
        _positive("yarn_axial_damage", eps_N0=self.eps_N0, R_1=self.R_1, q=self.q)
        if not self.eps_N0 < self.eps_N1:
            raise InputError(
                "yarn_axial_damage.eps_N0",
                f"need eps_N0 < eps_N1, got {self.eps_N0} >= {self.eps_N1}",
            )
        if self.R_drop < 0 or self.R_2 < 0:
            raise InputError("yarn_axial_damage.R_drop", "R_drop and R_2 must be >= 0")


@dataclasses.dataclass(frozen=True)
class YarnTransverseDamage:
    """Linear transverse yarn damage, eq. (20)."""

    eps_T0: float = 0.1890
    eps_Tc: float = 0.3305

    @property
    def damage_onset(self) -> float:
        """Where eq. (20)'s damage starts (eps_T0)."""
        return self.eps_T0

    @property
    def damage_end(self) -> float:
        """Where it is complete (eps_Tc)."""
        return self.eps_Tc

    transverse: ClassVar[bool] = True

    def omega(self, e, ops: LawOps = UFL_OPS):
        """Eq. (20): omega_T linear from eps_T0 to eps_Tc in the drive e (eps_T, eq. 17)."""
        return _ramp(e, self.eps_T0, self.eps_Tc, ops)

    def post_onset_area(self) -> float:
        """int (1 - omega_T) e de from eps_T0 to eps_Tc: the post-onset energy per unit E."""
        return _ramp_area(self.eps_T0, self.eps_Tc)

    def __post_init__(self):
        if not 0.0 <= self.eps_T0 < self.eps_Tc:
            raise InputError(
                "yarn_transverse_damage.eps_T0",
                f"need 0 <= eps_T0 < eps_Tc, got {self.eps_T0} >= {self.eps_Tc}",
            )


def axial_law_jump(d: YarnAxialDamage) -> tuple[float, float]:
    """Return eq. (19)'s second and third branch at eps_N1 (equal for a continuous law)."""
    e1 = d.eps_N1
    stage2 = (1.0 + d.R_drop) * (1.0 - d.eps_N0 / e1)
    stage3 = 1.0 - d.R_1 / e1 * math.exp(-d.R_2 * (e1 - d.eps_N0) ** d.q)
    return stage2, stage3


#: Largest magnitude of a parameter in SI units (a modulus of 1e12 Pa is diamond's).
MAX_MAGNITUDE = 1e12

#: Largest jump of eq. (19) at eps_N1 accepted as continuous.
AXIAL_JUMP_TOL = 5e-3

_SECTIONS = {
    "volume_fraction": VolumeFraction,
    "matrix": Matrix,
    "yarn": Yarn,
    "yarn_geometric": YarnGeometric,
    "yarn_axial_damage": YarnAxialDamage,
    "yarn_transverse_damage": YarnTransverseDamage,
}


@dataclasses.dataclass(frozen=True)
class Parameters:
    """All of Table I. ``Parameters()`` is the paper's set (with E_N^geo assumed)."""

    volume_fraction: VolumeFraction = dataclasses.field(default_factory=VolumeFraction)
    matrix: Matrix = dataclasses.field(default_factory=Matrix)
    yarn: Yarn = dataclasses.field(default_factory=Yarn)
    yarn_geometric: YarnGeometric = dataclasses.field(default_factory=YarnGeometric)
    yarn_axial_damage: YarnAxialDamage = dataclasses.field(default_factory=YarnAxialDamage)
    yarn_transverse_damage: YarnTransverseDamage = dataclasses.field(
        default_factory=YarnTransverseDamage
    )

    def __post_init__(self):
        s2, s3 = axial_law_jump(self.yarn_axial_damage)
        if abs(s2 - s3) > AXIAL_JUMP_TOL:
            raise InputError(
                "yarn_axial_damage.R_1",
                f"eq. (19) jumps at eps_N1 from {s2:.4f} to {s3:.4f}; "
                f"choose R_1 so both sides agree within {AXIAL_JUMP_TOL}",
            )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], source: str | None = None) -> Parameters:
        """Build from a mapping in the TOML schema; missing keys take Table I's values."""
        try:
            groups = {}
            for section, value in data.items():
                if section not in _SECTIONS:
                    raise InputError(section,
                                     f"unknown section; expected one of {sorted(_SECTIONS)}")
                if not isinstance(value, Mapping):
                    raise InputError(section, "expected a table")
                groups[section] = _build(_SECTIONS[section], section, value)
            return cls(**groups)
        except InputError as e:
            if source and not e.source:
                raise InputError(e.key, e.expected, source) from None
            raise

    def to_dict(self) -> dict[str, dict[str, float]]:
        """Return the parameters as nested dictionaries in the TOML schema."""
        return {name: dataclasses.asdict(getattr(self, name)) for name in _SECTIONS}

    def to_toml(self) -> str:
        """Return TOML text in the schema :func:`load_parameters` reads, assumed values flagged."""
        lines = []
        for section, values in self.to_dict().items():
            lines.append(f"[{section}]")
            for key, v in values.items():
                note = ASSUMED.get(f"{section}.{key}")
                lines.append(f"{key} = {v!r}" + (f"  # ASSUMED: {note}" if note else ""))
            lines.append("")
        return "\n".join(lines)


def _build(cls, section: str, values: Mapping[str, Any]):
    names = {f.name for f in dataclasses.fields(cls)}
    for key, v in values.items():
        if key not in names:
            raise InputError(f"{section}.{key}", f"unknown key; expected one of {sorted(names)}")
        if isinstance(v, bool) or not isinstance(v, int | float):
            from ..datafile import describe

            raise InputError(f"{section}.{key}", f"expected a number, got {describe(v)}")
        try:
            x = float(v)
        except OverflowError:
            raise InputError(f"{section}.{key}", "number too large") from None
        if not (math.isfinite(x) and abs(x) <= MAX_MAGNITUDE):
            raise InputError(f"{section}.{key}", f"must be a finite number of magnitude at "
                             f"most {MAX_MAGNITUDE:g} (SI units), got {x:g}")
    return cls(**{k: float(v) for k, v in values.items()})


def load_parameters(params: Parameters | Mapping | str | Path | None = None) -> Parameters:
    """Return :class:`Parameters` from an object, a mapping or a TOML file (None: Table I)."""
    if params is None:
        text = resources.files("fenics_triad.model").joinpath("data/table1.toml").read_text()
        return Parameters.from_mapping(tomllib.loads(text))
    if isinstance(params, Parameters):
        return params
    if isinstance(params, Mapping):
        return Parameters.from_mapping(params)
    from ..datafile import parse_toml

    path = Path(params)
    data = parse_toml(path, "parameters")
    return Parameters.from_mapping(data, source=str(path))
