"""Result and cost tables of the docs, generated from the result files in docs/results.

    python docs/make_tables.py [OUT_DIR]      # default docs/_generated

Every figure in the tables is read from a file that a demo or a benchmark wrote; each
table's caption names the machine and the date of its runs (``run`` in the file, see
``fenics_triad.gaptest.output.run_info``). The Sphinx build runs this first (docs/conf.py), so
a table cannot drift from its files. Result files:

- ``results/reference/sigma_xx_<Pa>/summary.json``: ``fenics-triad sweep
  demos/gap_test.toml --sigma-xx 0,384e3,872e3`` under dissipation control;
- ``results/reference_band/sigma_xx_<Pa>/summary.json``: the same with
  ``--set solver.release_region='"band"'``, the release measured in the crack band;
- ``results/reference_whole/sigma_xx_<Pa>/summary.json``: the same as the band's with
  ``--set model.left_right='"whole"' --set solver.max_iterations=40 --set
  solver.linear_solver='"mumps"'``, the whole specimen;
- ``results/curve_cost_quick.json``: ``benchmarks/curve_cost.py --quick --compare``;
- ``results/path_spread_quick.json``: ``benchmarks/path_spread.py --quick``;
- ``results/band_cohesive_law.jsonl``: ``benchmarks/band_cohesive_law.py --band-start peak``;
- ``results/iteration_cost.json``, ``results/jit_cost.json``: those benchmarks;
- ``results/scaling/ranks_<N>.json``: ``mpirun -n N python benchmarks/scaling.py``;
- ``results/scaling_3d/<solver>_ranks_<N>.json``: ``mpirun -n N python
  benchmarks/scaling.py --dim 3 --linear-solver <solver>``;
- ``results/sweep_cost_quick.json``: ``benchmarks/sweep_cost.py``;
- ``results/solid_vs_sheet_quick.json``: ``benchmarks/solid_vs_sheet.py``;
- ``results/crack_parallel_quick/crack_parallel.json``: ``demos/crack_parallel_study.py
  docs/results/crack_parallel_quick --quick``;
- ``results/crack_parallel_reference/crack_parallel.json``: ``demos/crack_parallel_study.py
  OUT --hypotheses plane_stress,incompressible,in_plane_triads`` (the reference scene).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"


def caption(runs: list[dict]) -> str:
    """'Run on <machine>, <date>' from the run records of a table's files."""
    if not runs or any(r is None for r in runs):
        raise ValueError("a result file has no 'run' record (machine and date)")
    machines = sorted({f"{r['system']}, dolfinx {r['dolfinx']}, {r['cpu']} "
                       f"({r['cores']} cores), {r['ranks']} MPI rank"
                       f"{'s' if r['ranks'] > 1 else ''}" for r in runs})
    dates = sorted({r["date_utc"] for r in runs})
    return f"Run on {'; '.join(machines)}; {' to '.join(dict.fromkeys([dates[0], dates[-1]]))}."


def _num(v, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)


def _change(v, ref, digits: int = 1) -> str:
    if v is None or ref is None or not ref:
        return ""
    return f"{100 * (v / ref - 1):+.{digits}f}%"


def reference_table(directory: Path) -> str:
    """The gap test on the reference scene, one row per sigma_xx, with the change of
    P_max and G_f from the 0 kPa case."""
    cases = sorted(directory.glob("sigma_xx_*/summary.json"),
                   key=lambda p: float(p.parent.name.split("_")[-1]))
    if not cases:
        raise FileNotFoundError(f"no summary.json under {directory}")
    rows = [json.loads(p.read_text()) for p in cases]
    base = rows[0] if rows[0]["sigma_xx_Pa"] == 0 else None
    head = ("| sigma_xx [kPa] | complete | P_d [N] | P_max [N] | change | G_f [J/m^2] | change "
            "| G_f path [J/m^2] | steps | Newton its | unstable jumps | wall [s] |\n"
            "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head]
    for s in rows:
        lines.append(
            f"| {s['sigma_xx_Pa'] / 1e3:.0f} | {'yes' if s['completed'] else 'no'} "
            f"| {_num(s['P_d_N'], '.2f')} | {_num(s['P_max_N'], '.2f')} "
            f"| {_change(s['P_max_N'], base['P_max_N']) if base and s is not base else ''} "
            f"| {_num(s['G_f_J_m2'], '.0f')} "
            f"| {_change(s['G_f_J_m2'], base['G_f_J_m2']) if base and s is not base else ''} "
            f"| {_num(s['G_f_path_J_m2'], '.0f')} | {s['n_steps']} | {s['n_newton']} "
            f"| {s['n_unstable_jumps']} | {s['wall_s']:.0f} |")
    schemes = sorted({f"{s['scheme']} / {s['control']}" for s in rows})
    text = "\n".join(lines)
    for s in rows:
        if not s["completed"]:
            text += (f"\n\nThe {s['sigma_xx_Pa'] / 1e3:.0f} kPa case did not complete "
                     f"(stop reason: {s['stop_reason']}); its figures are those up to its "
                     f"last converged step.")
    text += (f"\n\nScheme and control: {', '.join(schemes)}. "
             f"{caption([s.get('run') for s in rows])}\n")
    return text


def _cases(directory: Path) -> dict:
    """sigma_xx (Pa) -> summary of each case of a sweep's directory."""
    out = {}
    for p in directory.glob("sigma_xx_*/summary.json"):
        s = json.loads(p.read_text())
        out[s["sigma_xx_Pa"]] = s
    if not out:
        raise FileNotFoundError(f"no summary.json under {directory}")
    return dict(sorted(out.items()))


def _pair_table(directories: tuple[Path, Path], names: tuple[str, str]) -> str:
    """Two sweeps of the reference scene side by side, case by case: P_max, G_f, the
    second's difference from the first, and the cost of each."""
    first, second = (_cases(d) for d in directories)
    a, b = names
    pair = f"{a} / {b}"
    head = (f"| sigma_xx [kPa] | P_max {a} [N] | P_max {b} [N] | difference "
            f"| G_f {a} [J/m^2] | G_f {b} [J/m^2] | difference | dofs {pair} "
            f"| steps {pair} | Newton its {pair} | unstable jumps {pair} "
            f"| wall {pair} [s] |\n"
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head]
    for sxx in sorted(set(first) & set(second)):
        x, y = first[sxx], second[sxx]
        lines.append(
            f"| {sxx / 1e3:.0f} | {_num(x['P_max_N'], '.2f')} | {_num(y['P_max_N'], '.2f')} "
            f"| {_change(y['P_max_N'], x['P_max_N'], 2)} | {_num(x['G_f_J_m2'], '.0f')} "
            f"| {_num(y['G_f_J_m2'], '.0f')} | {_change(y['G_f_J_m2'], x['G_f_J_m2'], 2)} "
            f"| {x['n_dofs']} / {y['n_dofs']} | {x['n_steps']} / {y['n_steps']} "
            f"| {x['n_newton']} / {y['n_newton']} "
            f"| {x['n_unstable_jumps']} / {y['n_unstable_jumps']} "
            f"| {x['wall_s']:.0f} / {y['wall_s']:.0f} |")
    incomplete = [f"{sxx / 1e3:.0f} kPa ({name})" for name, cases in ((a, first),
                                                                       (b, second))
                  for sxx, s in cases.items() if not s["completed"]]
    text = "\n".join(lines)
    if incomplete:
        text += f"\n\nNot complete: {', '.join(incomplete)}."
    runs = [s.get("run") for s in (*first.values(), *second.values())]
    return text + f"\n\n{caption(runs)}\n"


def left_right_table(directories: tuple[Path, Path]) -> str:
    """The whole specimen (``--set model.left_right='"whole"'``) against the symmetric
    half, both with the release measured in the band."""
    return _pair_table(directories, ("whole", "half"))


def release_region_table(directories: tuple[Path, Path]) -> str:
    """The reference scene with the release measured in the crack band against over the
    whole specimen (the scene's)."""
    return _pair_table(directories, ("band", "all"))


def curve_cost_table(path: Path) -> str:
    """What a whole curve costs, scheme by scheme, and each scheme's error against the
    dissipation-controlled run with its step halved."""
    d = json.loads(path.read_text())
    ref_p, ref_g = d["P_max_N_halved"], d["G_f_J_m2_halved"]
    entries = [("dissipation control (implicit)", d),
               ("the same, release step and iteration target halved",
                {k[:-len("_halved")]: v for k, v in d.items() if k.endswith("_halved")})]
    names = {"implex": "IMPL-EX alone, crack-opening control",
             "staggered": "staggered passes, crack-opening control"}
    for key, s in d.get("schemes", {}).items():
        entries.append((names.get(key, key), s))
    lines = ["| scheme | complete | steps | Newton its | wall [s] | P_max [N] | P_max error "
             "| G_f [J/m^2] | G_f error |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, s in entries:
        lines.append(
            f"| {name} | {'yes' if s['completed'] else 'no'} | {s['n_steps']} "
            f"| {s['n_newton']} | {s['wall_s']:.0f} | {s['P_max_N']:.2f} "
            f"| {_change(s['P_max_N'], ref_p, 2)} | {s['G_f_J_m2']:.0f} "
            f"| {_change(s['G_f_J_m2'], ref_g, 2)} |")
    scene = Path(d["scene"]).name
    return ("\n".join(lines) + f"\n\nScene `{scene}`, sigma_xx = 0. Errors against the halved "
            f"dissipation-controlled run. {caption([d.get('run')])}\n")


def band_table(path: Path) -> str:
    """The crack band's cohesive law at a crack-row point, band by band."""
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    meta = rows.pop()
    ref = rows[0]["work_J_m2"]
    lines = ["| band | h [mm] | h x work to rupture [J/m^2] | against h_ref | peak traction "
             "[MPa] | w_c at 50% / 90% / 99% of the work [mm] |",
             "|---|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(
            f"| {r['band']} | {1e3 * r['h_m']:.3g} | {r['work_J_m2']:.0f} "
            f"| {_change(r['work_J_m2'], ref)} | {r['peak_traction_Pa'] / 1e6:.3f} "
            f"| {1e3 * r['w_c_50_m']:.3f} / {1e3 * r['w_c_90_m']:.3f} / "
            f"{1e3 * r['w_c_99_m']:.3f} |")
    return ("\n".join(lines) + f"\n\nh_ref = {1e3 * meta['h_ref_m']:.3g} mm, band from each "
            f"law's {meta['band_start']}, geometric stage "
            f"{'on' if meta['geometric_stage'] else 'off'}. {caption([meta['run']])}\n")


def iteration_cost_table(path: Path) -> str:
    """Time per Newton iteration of the full model against neo-Hookean, by phase."""
    d = json.loads(path.read_text())
    full, nh = d["phases_full"], d["phases_neo_hookean"]
    phases = [k for k in full if k.endswith("_s") and k != "total_s" and k in nh]
    names = {"jacobian_s": "Jacobian assembly", "residual_s": "residual assembly",
             "lu_s": "LU factorisation and solve", "total_s": "one Newton iteration"}
    lines = ["| per iteration [ms] | full model | neo-Hookean | ratio |", "|---|---:|---:|---:|"]
    for k in [*phases, "total_s"]:
        lines.append(f"| {names.get(k, k)} | {1e3 * full[k]:.2f} | {1e3 * nh[k]:.2f} "
                     f"| {full[k] / nh[k]:.2f} |")
    imp = d.get("implicit")
    if imp:  # dissipation control's implicit forms, every cell active and every one frozen
        lines += ["", "| implicit scheme, per iteration [ms] | every cell active "
                  "| every cell frozen |", "|---|---:|---:|"]
        rows = {"jacobian_s": "Jacobian assembly", "residual_s": "residual assembly",
                "lu_s": "LU factorisation and solve", "release_s": "release D",
                "release_gradient_s": "its gradient h"}
        for k, name in rows.items():
            lines.append(f"| {name} | {1e3 * imp['active'][k]:.2f} "
                         f"| {1e3 * imp['frozen'][k]:.2f} |")
        total = {n: sum(imp[n][k] for k in rows) for n in ("active", "frozen")}
        lines.append(f"| one iteration under dissipation control | "
                     f"{1e3 * total['active']:.2f} ({total['active'] / nh['total_s']:.2f}x "
                     f"neo-Hookean) | {1e3 * total['frozen']:.2f} "
                     f"({total['frozen'] / nh['total_s']:.2f}x) |")
    lu = d.get("petsc_lu")
    if lu:  # solver.linear_solver = "petsc", one rank
        lines += ["", "| PETSc's own LU, per iteration [ms] | full model | neo-Hookean | ratio |",
                  "|---|---:|---:|---:|"]
        for k in ("lu_s", "total_s"):
            f, n = lu["full"][k], lu["neo_hookean"][k]
            lines.append(f"| {names[k]} | {1e3 * f:.2f} | {1e3 * n:.2f} | {f / n:.2f} |")
    return ("\n".join(lines) + f"\n\n`{Path(d['scene']).name}`, {d['n_dofs']} dofs, "
            f"{d['iterations']} iterations each; the full model's forms at a fixed history "
            f"(staggered and IMPL-EX). {caption([d.get('run')])}\n")


def path_spread_table(path: Path) -> str:
    """One scene and one set of settings under dissipation control at nearby sigma_xx."""
    d = json.loads(path.read_text())
    lines = ["| sigma_xx [kPa] | complete | steps | Newton its | P_max [N] | G_f [J/m^2] |",
             "|---:|---|---:|---:|---:|---:|"]
    for c in d["cases"]:
        lines.append(f"| {c['sigma_xx_Pa'] / 1e3:g} | {'yes' if c['completed'] else 'no'} "
                     f"| {c['n_steps']} | {c['n_newton']} | {c['P_max_N']:.2f} "
                     f"| {c['G_f_J_m2']:.0f} |")
    return ("\n".join(lines) + f"\n\n`{Path(d['scene']).name}`, dissipation control; "
            f"Newton iterations from {d['n_newton_min']} to {d['n_newton_max']} "
            f"({d['n_newton_ratio']:.2f}x). {caption([d.get('run')])}\n")


def jit_cost_table(path: Path) -> str:
    """Cold JIT per effect set."""
    d = json.loads(path.read_text())
    lines = ["| effect set | cold build [s] | of it forms [s] | residual UFL nodes "
             "| history components |", "|---|---:|---:|---:|---:|"]
    for name, e in d["effect_sets"].items():
        lines.append(f"| {name} | {e['cold_jit_s']:.1f} | {e['jit_forms_s']:.1f} "
                     f"| {e['residual_ufl_nodes']} | {e['n_history']} |")
    return ("\n".join(lines) + f"\n\n`{Path(d['scene']).name}`, each on an empty cache. "
            f"{caption([d.get('run')])}\n")


def scaling_table(directory: Path) -> str:
    """Seconds per Newton iteration against dofs on 1, 2, ... ranks, and the speed-up."""
    runs = sorted((json.loads(p.read_text()) for p in directory.glob("ranks_*.json")),
                  key=lambda d: d["ranks"])
    if not runs or runs[0]["ranks"] != 1:
        raise ValueError(f"{directory}: no 1-rank run (ranks_1.json)")
    ranks = [d["ranks"] for d in runs]
    head = "| h [mm] | dofs | " + " | ".join(
        f"{n} rank{'s' if n > 1 else ''} [s/it]" for n in ranks) + " | " + " | ".join(
        f"speed-up on {n}" for n in ranks[1:]) + " |"
    lines = [head, "|" + "---:|" * (2 + 2 * len(ranks) - 1)]
    for i, row in enumerate(runs[0]["sizes"]):
        t = [d["sizes"][i]["seconds_per_iteration"] for d in runs]
        if any(d["sizes"][i]["h_m"] != row["h_m"] for d in runs):
            raise ValueError(f"{directory}: the runs' mesh sizes differ")
        lines.append(f"| {1e3 * row['h_m']:g} | {row['n_dofs']} | "
                     + " | ".join(f"{v:.3f}" for v in t) + " | "
                     + " | ".join(f"{t[0] / v:.2f}x" for v in t[1:]) + " |")
    growth = ", ".join(f"{d['growth_exponent']:.2f} on {d['ranks']}" for d in runs)
    return ("\n".join(lines) + f"\n\nThe reference specimen meshed uniformly at h; an "
            f"iteration is one assembly, MUMPS factorisation and solve. Growth exponent p of "
            f"t ~ dofs^p: {growth}. {caption([d.get('run') for d in runs])}\n")


def scaling_3d_table(directory: Path) -> str:
    """3D: seconds per Newton iteration against dofs per solver and ranks, the GMRES
    iterations a solve, and what a second rank gives the multigrid."""
    runs = {(d["linear_solver"], d["ranks"]): d for d in
            (json.loads(p.read_text()) for p in sorted(directory.glob("*_ranks_*.json")))}
    if ("gamg", 1) not in runs:
        raise ValueError(f"{directory}: no 1-rank multigrid run (gamg_ranks_1.json)")
    keys = sorted(runs, key=lambda k: (k[0] != "gamg", k[1]))
    by = {k: {r["cells"]: r for r in runs[k]["sizes"]} for k in keys}
    cells = sorted(set().union(*by.values()))
    names = {"gamg": "GMRES + GAMG", "mumps": "MUMPS LU"}
    head = ("| cells n | dofs | " + " | ".join(
        f"{names[s]}, {n} rank{'s' if n > 1 else ''} [s/it]" for s, n in keys)
        + " | GMRES its a solve (1 rank) |" + (" speed-up on 2 |" if ("gamg", 2) in by else ""))
    lines = [head, "|" + "---:|" * (head.count("|") - 1)]
    for c in cells:
        dofs = next(by[k][c]["n_dofs"] for k in keys if c in by[k])
        t = [f"{by[k][c]['seconds_per_iteration']:.3f}" if c in by[k] else "-" for k in keys]
        g1 = by[("gamg", 1)].get(c)
        its = f"{g1['phases']['krylov_iterations']:.0f}" if g1 else "-"
        row = f"| {c} | {dofs} | " + " | ".join(t) + f" | {its} |"
        if ("gamg", 2) in by:
            g2 = by[("gamg", 2)].get(c)
            row += (f" {g1['seconds_per_iteration'] / g2['seconds_per_iteration']:.2f}x |"
                    if g1 and g2 else " - |")
        lines.append(row)
    falls = sum(r["phases"]["lu_fallbacks"] for r in runs[("gamg", 1)]["sizes"])
    growth = ", ".join(f"{names[s]} on {n}: {runs[(s, n)]['growth_exponent']:.2f}"
                       for s, n in keys if runs[(s, n)]["growth_exponent"] is not None)
    return ("\n".join(lines) + "\n\nA plate of the reference specimen's width, height and "
            "thickness, n x n x n_z cells of six tetrahedra, the full model's forms at a "
            "fixed history; an iteration is the Jacobian, the residual and one solve. "
            f"Growth exponent p of t ~ dofs^p: {growth}. Solves that MUMPS took over "
            f"(1 rank): {falls}. {caption([d.get('run') for d in runs.values()])}\n")


def sweep_cost_table(path: Path) -> str:
    """One sweep's wall time in each layout of processes and ranks."""
    d = json.loads(path.read_text())
    names = {"jobs": "{n} serial process{es} (`--jobs {n}`)",
             "mpi": "`mpirun -n {n}`, each case on all ranks (`--ranks-per-case {n}`)",
             "split": "`mpirun -n {n}`, one case per rank (the default)"}
    lines = ["| layout | sweep wall [s] | case walls [s] | Newton its "
             "| curves' largest difference from the first layout's |",
             "|---|---:|---|---:|---|"]
    runs = []
    for layout, r in d["sweeps"].items():
        kind = "jobs" if layout.startswith("jobs") else (
            "split" if layout.endswith("split") else "mpi")
        n = int(layout.removeprefix("jobs").removeprefix("mpi").removesuffix("split"))
        name = names[kind].format(n=n, es="" if n == 1 else "es")
        walls = " / ".join(f"{w:.1f}" for w in r["case_wall_s"])
        lines.append(f"| {name} | {r['wall_s']:.1f} | {walls} | {r['n_newton']} "
                     f"| {r['curve_difference']:.1e} |")
        runs += r["runs"]
    return ("\n".join(lines) + f"\n\n`{Path(d['scene']).name}`, sigma_xx = "
            f"{d['sigma_xx']} Pa. {caption(runs)}\n")


def _trend(v0, v1) -> str:
    return f"{'rises' if v1 > v0 else 'falls'} {abs(100 * (v1 / v0 - 1)):.1f}%"


def _merged_studies(path: Path) -> dict:
    """A study's result file, or a directory of them (``*/crack_parallel.json``, one
    per run, e.g. one per hypothesis) as one: hypotheses, cases and points in order."""
    files = [path] if path.is_file() else sorted(path.glob("*/crack_parallel.json"))
    if not files:
        raise FileNotFoundError(f"no crack_parallel.json under {path}")
    runs = [json.loads(f.read_text()) for f in files]
    if len({r["scene"] for r in runs}) != 1 or len({tuple(r["overrides"]) for r in runs}) != 1:
        raise ValueError(f"{path}: the studies' scenes differ")
    solid = next((r["solid_scene"] for r in runs if r.get("solid_scene")), None)
    return dict(scene=runs[0]["scene"], solid_scene=solid, runs=[r.get("run") for r in runs],
                **{k: [x for r in runs for x in r[k]] for k in ("hypotheses", "cases",
                                                                 "points")})


def crack_parallel_table(path: Path) -> str:
    """The hypotheses x sigma_xx: the specimen's P_max and G_f, recorded and
    tared, the crack-row point's peak and work, and what each hypothesis's trend is."""
    d = _merged_studies(path)
    lines = ["| hypothesis | sigma_xx [kPa] | complete | F0 [N] | P_max [N] | change "
             "| P_max tared [N] | change | G_f [J/m^2] | change | G_f tared [J/m^2] "
             "| change |", "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    trends = []
    for h in d["hypotheses"]:
        rows = [c for c in d["cases"] if c["hypothesis"] == h]
        b = rows[0] if rows[0]["sigma_xx_Pa"] == 0 and rows[0]["completed"] else None
        for c in rows:
            ref = b if c["completed"] else None  # a stopped case: its figures, no change
            lines.append(
                f"| {h} | {c['sigma_xx_Pa'] / 1e3:g} | {'yes' if c['completed'] else 'no'} "
                f"| {_num(c['F0_N'], '.2f')} | {_num(c['P_max_N'], '.2f')} "
                f"| {_change(c['P_max_N'], ref and ref['P_max_N'])} "
                f"| {_num(c['P_max_tared_N'], '.2f')} "
                f"| {_change(c['P_max_tared_N'], ref and ref['P_max_tared_N'])} "
                f"| {_num(c['G_f_J_m2'], '.0f')} "
                f"| {_change(c['G_f_J_m2'], ref and ref['G_f_J_m2'])} "
                f"| {_num(c['G_f_tared_J_m2'], '.0f')} "
                f"| {_change(c['G_f_tared_J_m2'], ref and ref['G_f_tared_J_m2'])} |")
        last = rows[-1]
        if b is not None and last is not b and b["completed"] and last["completed"]:
            trends.append((h, last["sigma_xx_Pa"], {
                k: (b[k], last[k]) for k in ("P_max_N", "G_f_J_m2", "P_max_tared_N",
                                             "G_f_tared_J_m2")}))
    lines += ["", "| hypothesis | sigma_xx [kPa] | H_xx after the ramp | H_zz after "
              "the ramp | peak traction [kPa] | change | work to rupture [kJ/m^3] "
              "| change |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for h in d["hypotheses"]:
        rows = [c for c in d["points"] if c["hypothesis"] == h]
        b = rows[0] if rows[0]["sigma_xx_Pa"] == 0 else None
        for c in rows:
            lines.append(
                f"| {h} | {c['sigma_xx_Pa'] / 1e3:g} | {c['H_xx']:.4f} | {c['H_zz']:.4f} "
                f"| {c['peak_traction_Pa'] / 1e3:.1f} "
                f"| {_change(c['peak_traction_Pa'], b and b['peak_traction_Pa'])} "
                f"| {c['work_J_m3'] / 1e3:.1f} | {_change(c['work_J_m3'], b and b['work_J_m3'])} |")
    said = []
    rising = {"recorded": [], "tared": []}
    for h, s1, t in trends:
        said.append(f"- {h}, 0 to {s1 / 1e3:g} kPa: P_max {_trend(*t['P_max_N'])} "
                    f"(tared: {_trend(*t['P_max_tared_N'])}), G_f {_trend(*t['G_f_J_m2'])} "
                    f"(tared: {_trend(*t['G_f_tared_J_m2'])}).")
        for keys, how in ((("P_max_N", "G_f_J_m2"), "recorded"),
                          (("P_max_tared_N", "G_f_tared_J_m2"), "tared")):
            if all(t[k][1] > t[k][0] for k in keys):
                rising[how].append(h)
    said.append("- The paper's trend, P_max and G_f both rising, comes out in the recorded "
                f"figures for {', '.join(rising['recorded']) or 'no hypothesis'}, and with "
                f"the pre-load taken off for {', '.join(rising['tared']) or 'no hypothesis'}.")
    return ("\n".join(lines) + "\n\nThe changes are against each hypothesis's 0 kPa "
            "case; a case that did not complete gives its figures up to where it stopped, "
            "and no change. Computed from the table:\n\n" + "\n".join(said)
            + f"\n\n`{Path(d['scene']).name}`"
            + (f"; solid: `{Path(d['solid_scene']).name}`" if d["solid_scene"] else "")
            + f". {caption(d['runs'])}\n")


def solid_table(path: Path) -> str:
    """The quick scene as a plane-stress sheet and as a solid, P1 and P2: the elastic
    slope, P_max and G_f against the P2 sheet's."""
    d = json.loads(path.read_text())
    ref = d.get("sheet_p2")
    lines = ["| case | complete | dofs | elastic slope [N/mm] | change | P_max [N] | change "
             "| G_f [J/m^2] | change | steps | Newton its | wall [s] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for c in d.values():
        slope = c["elastic_slope_N_m"]
        lines.append(
            f"| {c['case']} | {'yes' if c['completed'] else 'no'} | {c['n_dofs']} "
            f"| {_num(None if slope is None else slope / 1e3, '.2f')} "
            f"| {_change(slope, ref and ref['elastic_slope_N_m'])} "
            f"| {_num(c['P_max_N'], '.2f')} | {_change(c['P_max_N'], ref and ref['P_max_N'])} "
            f"| {_num(c['G_f_J_m2'], '.0f')} "
            f"| {_change(c['G_f_J_m2'], ref and c['completed'] and ref['G_f_J_m2'])} "
            f"| {c['n_steps']} | {c['n_newton']} | {c['wall_s']:.0f} |")
    text = "\n".join(lines) + ("\n\nsigma_xx = 0; changes against the P2 sheet. A case "
                               "that stopped gives its figures up to its last converged "
                               "step (its P_max: the largest force so far) and no change "
                               "of G_f.")
    for c in d.values():
        if not c["completed"]:
            text += f" {c['case']}: stopped ({c['stop_reason']})."
    return text + f" {caption([c.get('run') for c in d.values()])}\n"


TABLES = {
    "reference_sweep.md": (reference_table, RESULTS / "reference"),
    "left_right.md": (left_right_table, (RESULTS / "reference_whole",
                                         RESULTS / "reference_band")),
    "release_region.md": (release_region_table, (RESULTS / "reference_band",
                                                 RESULTS / "reference")),
    "curve_cost_quick.md": (curve_cost_table, RESULTS / "curve_cost_quick.json"),
    "path_spread_quick.md": (path_spread_table, RESULTS / "path_spread_quick.json"),
    "band_cohesive_law.md": (band_table, RESULTS / "band_cohesive_law.jsonl"),
    "iteration_cost.md": (iteration_cost_table, RESULTS / "iteration_cost.json"),
    "jit_cost.md": (jit_cost_table, RESULTS / "jit_cost.json"),
    "scaling.md": (scaling_table, RESULTS / "scaling"),
    "scaling_3d.md": (scaling_3d_table, RESULTS / "scaling_3d"),
    "solid_vs_sheet_quick.md": (solid_table, RESULTS / "solid_vs_sheet_quick.json"),
    "sweep_cost_quick.md": (sweep_cost_table, RESULTS / "sweep_cost_quick.json"),
    "crack_parallel_quick.md": (crack_parallel_table,
                                RESULTS / "crack_parallel_quick" / "crack_parallel.json"),
    "crack_parallel_reference.md": (crack_parallel_table, RESULTS / "crack_parallel_reference"
                                    / "crack_parallel.json"),
}


def main(out: Path = HERE / "_generated") -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (make, source) in TABLES.items():
        (out / name).write_text(make(source))
        written.append(out / name)
    return written


if __name__ == "__main__":
    for p in main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "_generated"):
        print(p)
