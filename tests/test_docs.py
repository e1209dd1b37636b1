"""The docs' result tables come from result files, and no results table is typed by hand."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

# Tables typed in the docs' text: they list modules, tests or sources, not results.
TYPED_TABLE_HEADERS = {
    "| module | what | paper |",
    "| test | checks | tolerance |",
    "| package | modules | what it holds |",
    "| hypothesis | H_33 or F_33 | physics |",  # the thickness hypotheses' definitions
}


def _make_tables():
    spec = importlib.util.spec_from_file_location("make_tables", DOCS / "make_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(text: str) -> list[list[str]]:
    lines = [ln for ln in text.splitlines() if ln.startswith("|")][2:]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]


@pytest.mark.serial
def test_every_table_in_the_docs_is_generated_or_lists_no_results():
    for page in DOCS.glob("*.md"):
        text = page.read_text()
        # the scene reference is generated from scene.SCHEMA (test_parameters keeps it)
        text = re.sub(r"<!-- scene-reference.*?<!-- /scene-reference -->", "", text, flags=re.S)
        for i, line in enumerate(text.splitlines()):
            following = text.splitlines()[i + 1] if i + 1 < len(text.splitlines()) else ""
            if line.startswith("|") and following.startswith("|--"):
                assert line.strip() in TYPED_TABLE_HEADERS, f"{page.name}: typed table {line}"


@pytest.mark.serial
def test_generated_tables_hold_their_files_figures_and_name_the_machine(tmp_path):
    mt = _make_tables()
    written = {p.name: p.read_text() for p in mt.main(tmp_path)}
    assert set(written) == set(mt.TABLES)
    for name, text in written.items():
        assert re.search(r"Run on Debian [\d.]+, dolfinx [\d.]+, .+; \d{4}-\d\d-\d\d", text), name

    # the reference sweep: one row per case file, the figures and changes recomputed here
    cases = sorted((DOCS / "results" / "reference").glob("sigma_xx_*/summary.json"),
                   key=lambda p: float(p.parent.name.split("_")[-1]))
    summaries = [json.loads(p.read_text()) for p in cases]
    rows = _rows(written["reference_sweep.md"])
    assert len(rows) == len(summaries) >= 3
    base = summaries[0]
    for row, s in zip(rows, summaries):
        assert float(row[0]) == pytest.approx(s["sigma_xx_Pa"] / 1e3, abs=0.5)
        assert float(row[3]) == pytest.approx(s["P_max_N"], abs=0.005)
        assert float(row[5]) == pytest.approx(s["G_f_J_m2"], abs=0.5)
        assert int(row[8]) == s["n_steps"] and int(row[9]) == s["n_newton"]
        if s is not base:
            change = 100 * (s["G_f_J_m2"] / base["G_f_J_m2"] - 1)
            assert float(row[6].rstrip("%")) == pytest.approx(change, abs=0.05)

    # the curve-cost table: the halved run is its own reference (no error)
    cost = json.loads((DOCS / "results" / "curve_cost_quick.json").read_text())
    rows = _rows(written["curve_cost_quick.md"])
    assert int(rows[0][3]) == cost["n_newton"] and int(rows[1][3]) == cost["n_newton_halved"]
    assert rows[1][6] == "+0.00%" and rows[1][8] == "+0.00%"
    error = 100 * (cost["G_f_J_m2"] / cost["G_f_J_m2_halved"] - 1)
    assert float(rows[0][8].rstrip("%")) == pytest.approx(error, abs=0.005)
    assert len(rows) == 2 + len(cost.get("schemes", {}))

    # the path spread: one row per case, its iterations, the ratio recomputed
    spread = json.loads((DOCS / "results" / "path_spread_quick.json").read_text())
    rows = _rows(written["path_spread_quick.md"])
    its = [c["n_newton"] for c in spread["cases"]]
    assert [int(r[3]) for r in rows] == its and len(its) >= 3
    assert f"({max(its) / min(its):.2f}x)" in written["path_spread_quick.md"]

    # the rank scaling: one row per mesh size, the 2-rank speed-up recomputed here
    runs = {d["ranks"]: d for d in (json.loads(p.read_text()) for p in
                                    (DOCS / "results" / "scaling").glob("ranks_*.json"))}
    rows = _rows(written["scaling.md"])
    assert len(rows) == len(runs[1]["sizes"]) >= 4
    for row, one, two in zip(rows, runs[1]["sizes"], runs[2]["sizes"]):
        assert int(row[1]) == one["n_dofs"] == two["n_dofs"]
        speed_up = one["seconds_per_iteration"] / two["seconds_per_iteration"]
        assert float(row[4].rstrip("x")) == pytest.approx(speed_up, abs=0.005)

    # 3D: one row per plate, each solver's seconds and the multigrid's 2-rank speed-up
    runs = {(d["linear_solver"], d["ranks"]): d for d in (
        json.loads(p.read_text()) for p in (DOCS / "results" / "scaling_3d").glob("*.json"))}
    rows = _rows(written["scaling_3d.md"])
    one, two = ({r["cells"]: r for r in runs[("gamg", n)]["sizes"]} for n in (1, 2))
    assert len(rows) == len(one) >= 5 and max(r["n_dofs"] for r in one.values()) >= 1e6
    for row in rows:
        cells, g1 = int(row[0]), one[int(row[0])]
        assert int(row[1]) == g1["n_dofs"]
        assert float(row[2]) == pytest.approx(g1["seconds_per_iteration"], abs=5e-4)
        if cells in two:
            speed_up = g1["seconds_per_iteration"] / two[cells]["seconds_per_iteration"]
            assert float(row[-1].rstrip("x")) == pytest.approx(speed_up, abs=0.005)

    # the sweep layouts: each sweep's wall time, iterations and curve difference
    # (docs/clusters says every layout gives the first one's curves to round-off)
    sweeps = json.loads((DOCS / "results" / "sweep_cost_quick.json").read_text())["sweeps"]
    rows = _rows(written["sweep_cost_quick.md"])
    assert [float(r[1]) for r in rows] == pytest.approx(
        [s["wall_s"] for s in sweeps.values()], abs=0.05)
    assert [int(r[3]) for r in rows] == [s["n_newton"] for s in sweeps.values()]
    assert [float(r[4]) for r in rows] == pytest.approx(
        [s["curve_difference"] for s in sweeps.values()], rel=0.06)
    assert all(s["curve_difference"] < 1e-4 for s in sweeps.values()) and len(rows) >= 4
