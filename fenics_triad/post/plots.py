"""Plots of gap-test results, as the paper's Fig. 3 / 5 (matplotlib, PNG and PDF).

- ``force_displacement``: the cases' force-displacement curves on one axis, P_d and
  P_max marked (Fig. 3A / 5A); a measured curve (mean and band) beside them if given.
- ``trends``: P_max and G_f against sigma_xx (Fig. 3B / 5B).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["machine_curve", "plot_directory", "read_case"]


def machine_curve(u: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The force-displacement curve a displacement-controlled machine records of the
    computed path (u, P): the grip never travels back, so where the path snaps back the
    record drops at the largest travel so far to the force with which the path passes it
    again. Its area is eq. (1)'s W, as the run books it (W_J)."""
    mu, mP = [u[0]], [P[0]]
    top = u[0]
    for k in range(1, len(u)):
        if u[k] > top:
            if u[k - 1] < top:  # back from a snap-back: the drop at the largest travel
                mu.append(top)
                mP.append(P[k])
            mu.append(u[k])
            mP.append(P[k])
            top = u[k]
    return np.array(mu), np.array(mP)


def read_case(case: Path) -> dict:
    """summary.json and curve.csv of one case directory."""
    try:
        summary = json.loads((case / "summary.json").read_text())
        with open(case / "curve.csv") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, ValueError) as e:
        raise InputError("results", f"cannot read a case ({e})", str(case)) from None
    # the opening starts where the sigma_xx ramp ended (grips held), else unloaded
    ramp = [r for r in rows if r["phase"] == "ramp"]
    u0, P0 = (float(ramp[-1]["displacement_m"]), float(ramp[-1]["force_N"])) if ramp \
        else (0.0, 0.0)
    rows = [r for r in rows if r["phase"] != "ramp"]
    return dict(summary=summary,
                u=np.array([u0] + [float(r["displacement_m"]) for r in rows]),
                P=np.array([P0] + [float(r["force_N"]) for r in rows]))


def _experiment(path: Path):
    """CSV with displacement_m and force_N (mean), optional force_min_N / force_max_N."""
    try:
        with open(path) as fh:
            rows = list(csv.DictReader(fh))
        u = np.array([float(r["displacement_m"]) for r in rows])
        P = np.array([float(r["force_N"]) for r in rows])
    except (OSError, KeyError, ValueError) as e:
        raise InputError("--experiment", "expected a CSV with columns displacement_m, "
                         f"force_N[, force_min_N, force_max_N] ({e})", str(path)) from None
    lo = hi = None
    if rows and "force_min_N" in rows[0] and "force_max_N" in rows[0]:
        lo = np.array([float(r["force_min_N"]) for r in rows])
        hi = np.array([float(r["force_max_N"]) for r in rows])
    return u, P, lo, hi


def _save(fig, stem: Path) -> list[Path]:
    """Write a figure as PNG and PDF beside the results and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    paths = [stem.with_suffix(f".{ext}") for ext in ("png", "pdf")]
    for path in paths:
        fig.savefig(path)
    plt.close(fig)
    return paths


def plot_directory(directory, experiment=None, pictures: bool = True) -> list[Path]:
    """Plot every case (sub-directory with summary.json, or the directory itself); with
    ``pictures`` and pyvista installed, also each case's field pictures."""
    import matplotlib as mpl

    mpl.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(directory)
    cases = sorted((p for p in d.iterdir() if (p / "summary.json").is_file()),
                   key=lambda p: json.loads((p / "summary.json").read_text())["sigma_xx_Pa"]) \
        if d.is_dir() else []
    if (d / "summary.json").is_file():
        cases = [d]
    if not cases:
        raise InputError("results", "no case with summary.json found", str(d))
    data = [read_case(c) for c in cases]
    written = []

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for k in data:
        s = k["summary"]
        done = s["completed"] is True
        label = rf"$\sigma_{{xx}}$ = {s['sigma_xx_Pa'] / 1e3:g} kPa" + \
            ("" if done else " (stopped)")
        mu, mP = machine_curve(k["u"], k["P"])
        (line,) = ax.plot(mu * 1e3, mP, "-" if done else "--", lw=1.6, label=label)
        c = line.get_color()
        ax.plot(k["u"] * 1e3, k["P"], "-", lw=0.6, alpha=0.6, color=c)  # the computed path
        if s.get("F0_N"):  # what a load cell zeroed after the side load would record
            ax.plot(mu * 1e3, mP - s["F0_N"], ":", lw=1.2, color=c)
        i = int(np.argmax(k["P"]))
        ax.plot(k["u"][i] * 1e3, k["P"][i], "o", ms=5, color=c, zorder=3)
        if s.get("P_d_N") is not None:
            j = int(np.argmin(np.abs(k["P"] - s["P_d_N"])))
            ax.plot(k["u"][j] * 1e3, k["P"][j], "s", ms=10, mfc="none", mew=1.2, color=c,
                    zorder=3)
    # legend entries for the marks and the thin line, once
    ax.plot([], [], "o", ms=5, color="0.3", label=r"$P_{max}$")
    ax.plot([], [], "s", ms=10, mfc="none", color="0.3", label=r"$P_d$")
    ax.plot([], [], "-", lw=0.6, color="0.3", label="computed path (snap-backs)")
    if any(k["summary"].get("F0_N") for k in data):
        ax.plot([], [], ":", lw=1.2, color="0.3", label="load cell zeroed after the side load")
    if experiment is not None:
        u, P, lo, hi = _experiment(Path(experiment))
        ax.plot(u * 1e3, P, "k--", label="experiment (mean)")
        if lo is not None:
            ax.fill_between(u * 1e3, lo, hi, color="0.8", label="experiment (range)")
    ax.set_xlabel("grip displacement [mm]")
    ax.set_ylabel("force [N]")
    ax.set_title("Gap test: force against grip displacement (machine record)")
    ax.legend(fontsize=8)
    written += _save(fig, d / "force_displacement")

    if len(data) > 1:
        sx = np.array([k["summary"]["sigma_xx_Pa"] for k in data]) / 1e3
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.5))
        for ax, key, lab in ((a1, "P_max_N", r"$P_{max}$ [N]"),
                             (a2, "G_f_J_m2", r"$G_f$ [J/m$^2$]")):
            vals = np.array([k["summary"][key] if k["summary"][key] is not None
                             else np.nan for k in data], dtype=float)
            done = np.array([k["summary"]["completed"] is True for k in data])
            # the line joins complete cases only: a stopped case is a bound, not a point
            # of the trend
            ax.plot(sx[done], vals[done], "o-", color="C0", label="complete")
            tared = key.replace("_N", "_tared_N").replace("_J_m2", "_tared_J_m2")
            if all(tared in k["summary"] for k in data):
                tv = np.array([k["summary"][tared] for k in data], dtype=float)
                ax.plot(sx[done], tv[done], "s--", color="C1", mfc="none",
                        label="load cell zeroed after the side load")
            if (~done).any():
                ax.plot(sx[~done], vals[~done], "x", color="C3", ls="none",
                        label="stopped (not a result)")
            ax.set_xlabel(r"$\sigma_{xx}$ [kPa]")
            ax.set_ylabel(lab)
            ax.legend(fontsize=8)
        written += _save(fig, d / "trends")
    if pictures:
        from . import pictures as pics

        if pics.available():
            for c in cases:
                if (c / "fields.h5").is_file():
                    written += pics.render_in_subprocess(c)
        else:
            print("plot: h5py is not installed: field pictures skipped")
    return written
