import dataclasses

import pytest

from fenics_triad.errors import InputError
from fenics_triad.model.parameters import ASSUMED, Parameters, axial_law_jump, load_parameters


def test_table1_defaults_and_roundtrip(tmp_path):
    p = load_parameters()
    assert p == Parameters()
    assert p.matrix.E == 1.51e6 and p.yarn.E_N == 2.75e8
    assert "yarn_geometric.E_N" in ASSUMED
    f = tmp_path / "p.toml"
    f.write_text(p.to_toml())
    assert "ASSUMED" in f.read_text()
    assert load_parameters(f) == p


def test_axial_law_continuous_with_table1():
    s2, s3 = axial_law_jump(Parameters().yarn_axial_damage)
    assert s2 == pytest.approx(0.25, abs=1e-12)
    assert s3 == pytest.approx(0.25, abs=1e-3)


@pytest.mark.parametrize(
    "data, key",
    [
        ({"matrix": {"E_m": 1.0}}, "matrix.E_m"),
        ({"materix": {}}, "materix"),
        ({"matrix": {"E": "1.5 MPa"}}, "matrix.E"),
        ({"matrix": {"E": -1.0}}, "matrix.E"),
        ({"matrix": {"nu": 0.5}}, "matrix.nu"),
        ({"yarn": {"nu_23": 1.0}}, "yarn.nu_23"),
        ({"yarn": {"nu_12": 2.0}}, "yarn.nu_12"),
        ({"volume_fraction": {"matrix": 0.7, "yarn": 0.28}}, "volume_fraction"),
        ({"matrix": {"eps_mc": 0.8}}, "matrix.eps_mc"),
        ({"yarn_axial_damage": {"eps_N1": 0.39}}, "yarn_axial_damage.eps_N0"),
        ({"yarn_transverse_damage": {"eps_Tc": 0.1}}, "yarn_transverse_damage.eps_T0"),
        ({"yarn_axial_damage": {"R_1": 0.35}}, "yarn_axial_damage.R_1"),
    ],
)
def test_validation_names_the_key(data, key):
    with pytest.raises(InputError) as e:
        Parameters.from_mapping(data, source="p.toml")
    assert e.value.key == key
    msg = str(e.value)
    assert msg.startswith("p.toml: ") and "\n" not in msg


def test_R1_jump_is_reported():
    with pytest.raises(InputError, match=r"jumps at eps_N1 from 0.2500 to 0.1"):
        Parameters.from_mapping({"yarn_axial_damage": {"R_1": 0.35}})


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Parameters().matrix.E = 1.0


def test_docs_scene_reference_is_current():
    """The docs' scene table is the one generated from scene.py (keys, defaults, notes)."""
    from pathlib import Path

    from fenics_triad.gaptest.scene import DEFAULTS, reference_markdown

    text = (Path(__file__).resolve().parents[1] / "docs" / "scenes.md").read_text()
    table = reference_markdown()
    assert table in text
    assert table.count("\n") == 1 + sum(len(t) for t in DEFAULTS.values())
    assert all(row.split("|")[5].strip() for row in table.splitlines()[2:])  # every key noted
