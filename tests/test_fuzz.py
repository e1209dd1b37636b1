"""Property-based checks of the input validation (hypothesis).

Each key of the shipped scenes and of Table I gets random values of every TOML type
(NaN, infinities, huge and negative numbers, zero, strings, tables, arrays, dates): the
scene is either refused with one line naming a key (the mutated one, where its type or
finiteness is wrong) or accepted as a scene whose numbers are all finite. The CI run is
bounded in examples; ``pytest -m slow tests/test_fuzz.py`` also starts the command on
accepted and refused values (60, or FENICS_TRIAD_FUZZ_EXAMPLES) and checks its exit
status, stderr and summary.json.
"""

import datetime as dt
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from fenics_triad.errors import InputError  # noqa: E402
from fenics_triad.gaptest.scene import SCHEMA, validate_scene  # noqa: E402
from fenics_triad.model.parameters import Parameters  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted((ROOT / "demos").glob("*.toml"))
SCENE_KEYS = sorted({(sec, key) for sec, table in SCHEMA.items() for key in table})
PARAMETER_KEYS = sorted((sec, key) for sec, table in Parameters().to_dict().items()
                        for key in table)

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, 5e-324, 0.5, 1.0, 1e-3, 0.4999999]),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**400),
    st.booleans(),
    st.text(max_size=12),
    st.dates(), st.datetimes(), st.times(),
)
values = st.one_of(scalars, st.lists(scalars, max_size=3),
                   st.dictionaries(st.text(max_size=4), scalars, max_size=2))


def _scene_data(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def _finite_numbers(scene) -> bool:
    return all(math.isfinite(v) for table in scene.sections().values()
               for v in table.values() if isinstance(v, float))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scene=st.sampled_from(SCENES), key=st.sampled_from(SCENE_KEYS), value=values)
def test_a_scene_key_is_refused_by_name_or_accepted_finite(scene, key, value):
    data = _scene_data(scene)
    sec, name = key
    data.setdefault(sec, {})[name] = value
    try:
        full = validate_scene(data, str(scene))
    except InputError as e:
        text = str(e)
        assert "\n" not in text and text.startswith(f"{scene}: ")
        named = text.split(": ")[1]
        assert named in {f"{s}.{k}" for s, k in SCENE_KEYS}, text
        wrong_type = isinstance(value, bool) != isinstance(SCHEMA[sec][name].default, bool) \
            or not isinstance(value, int | float | str)
        non_finite = isinstance(value, float) and not math.isfinite(value)
        if wrong_type or non_finite:
            assert named == f"{sec}.{name}", text
        return
    assert _finite_numbers(full)
    got = getattr(getattr(full, sec), name)
    assert got == value or (isinstance(value, int) and got == float(value))


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(PARAMETER_KEYS), value=values)
def test_a_parameter_is_refused_by_name_or_accepted_finite(key, value):
    sec, name = key
    try:
        p = Parameters.from_mapping({sec: {name: value}}, source="p.toml")
    except InputError as e:
        assert "\n" not in str(e) and str(e).startswith("p.toml: ")
        assert str(e).split(": ")[1].startswith(sec) or str(e).split(": ")[1] in {
            f"{s}.{k}" for s, k in PARAMETER_KEYS} | {"volume_fraction"}, str(e)
        return
    assert all(math.isfinite(v) for t in p.to_dict().values() for v in t.values())


def _toml(value) -> str:
    """A value as TOML text, for --set."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") \
            if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dt.date | dt.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


@pytest.mark.slow
@pytest.mark.serial
@settings(max_examples=int(os.environ.get("FENICS_TRIAD_FUZZ_EXAMPLES", "60")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(SCENE_KEYS), value=scalars)
def test_the_command_on_random_values(tmp_path_factory, key, value):
    """Exit 2 with one line, or a run that starts (stopped after a few seconds by a
    signal: exit 3, or complete: exit 0); never a traceback; summary.json strict JSON with
    no complete result of a non-finite figure."""
    out = tmp_path_factory.mktemp("fuzz") / "out"
    sec, name = key
    p = subprocess.Popen([sys.executable, "-m", "fenics_triad.cli", "run",
                          str(ROOT / "demos" / "gap_test_quick.toml"), "--quiet", "--out",
                          str(out), "--set", f"{sec}.{name}={_toml(value)}"],
                         stderr=subprocess.PIPE, text=True, env={**os.environ})
    try:
        _, err = p.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    assert "Traceback" not in err, err
    if p.returncode == -signal.SIGTERM:  # stopped before the run had started (imports)
        assert not out.exists(), err
        return
    assert p.returncode in (0, 2, 3), err
    if p.returncode == 2:
        assert len(err.strip().splitlines()) == 1 and not (out / "summary.json").exists()
    if (out / "summary.json").exists():
        s = json.loads((out / "summary.json").read_text(),
                       parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"))
        if s["completed"]:
            assert all(s[k] is not None for k in ("P_max_N", "G_f_J_m2", "W_J"))
