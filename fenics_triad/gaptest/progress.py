"""Progress of a run on rank 0, wherever its output goes.

- ``bar``: a live tqdm bar on stderr (a terminal), with the step's phase, control,
  force and largest damage;
- ``log``: a plain line to stderr every ``interval`` seconds, and at every change of
  phase or control, for logs and pipes (``| tee``, batch jobs);
- ``auto``: ``bar`` where stderr is a terminal and tqdm is installed, else ``log``;
- ``none``: nothing.

An ETA is printed only where it is an honest estimate: in the sigma_xx ramp (a known
number of steps). The length of the rest of a curve is not known before separation.
"""

from __future__ import annotations

import sys
import time

__all__ = ["MODES", "Progress"]

MODES = ("auto", "bar", "log", "none")


def _tqdm():
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm


class Progress:
    """Called with each converged step's curve row (see :data:`~fenics_triad.output.
    CURVE_COLUMNS`); :meth:`close` ends the bar."""

    def __init__(self, comm, mode: str = "auto", interval: float = 5.0, stream=None,
                 label: str = "", ramp_steps: int = 0):
        if mode not in MODES:
            raise ValueError(f"progress: expected one of {MODES}, got {mode!r}")
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if self.stream.isatty() and _tqdm() is not None else "log"
        if mode == "bar" and _tqdm() is None:
            mode = "log"
        self.mode = mode if comm.rank == 0 else "none"
        self.interval, self.label, self.ramp_steps = interval, label, ramp_steps
        self._bar, self._last, self._key, self._t0 = None, -1e300, None, time.perf_counter()
        self.P_max = 0.0

    def resume(self, P_max: float) -> None:
        """A restarted run: the largest force (N) of the steps before it."""
        self.P_max = max(self.P_max, P_max)

    def __call__(self, row: dict) -> None:
        if self.mode == "none":
            return
        self.P_max = max(self.P_max, row["force_N"])
        omega = max(row["max_omega_matrix"], row["max_omega_yarn"])
        if self.mode == "bar":
            if self._bar is None:
                self._bar = _tqdm()(desc=self.label or "gap test", unit="step",
                                    file=self.stream, dynamic_ncols=True)
            self._bar.set_postfix_str(f"{row['phase']}/{row['control']} P {row['force_N']:.2f} N"
                                      f" (max {self.P_max:.2f}) omega {omega:.2f}",
                                      refresh=False)
            self._bar.update(1)
            return
        now, key = time.perf_counter(), (row["phase"], row["control"])
        if now - self._last < self.interval and key == self._key:
            return
        self._last, self._key = now, key
        eta = ""
        if row["phase"] == "ramp" and self.ramp_steps and row["step"] < self.ramp_steps:
            per = (now - self._t0) / row["step"]
            eta = f", ramp ETA {per * (self.ramp_steps - row['step']):.0f} s"
        print(f"{self.label + ': ' if self.label else ''}step {row['step']} {row['phase']} "
              f"({row['control']}) grip {row['displacement_m'] * 1e3:.4f} mm, "
              f"P {row['force_N']:.3f} N (max {self.P_max:.3f}), omega {omega:.3f}, "
              f"{row['wall_s']:.0f} s{eta}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
