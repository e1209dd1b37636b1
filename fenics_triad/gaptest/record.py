"""The record a gap-test run keeps from step to step: the curve's figures and stages, the
step controller's state, and the energy booked along the converged path.

Both are plain dataclasses of JSON-able values, so a checkpoint stores them as they are
(:meth:`RunState.as_dict`, :meth:`RunState.from_dict`) and a restart goes on with them.
"""

from __future__ import annotations

import dataclasses
import math

__all__ = ["EnergyBook", "RunState"]


@dataclasses.dataclass
class _Record:
    def as_dict(self) -> dict:
        """The record as plain data (for a checkpoint's JSON)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict):
        """The record of a checkpoint; a key this version does not know is an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {unknown}")
        return cls(**data)


@dataclasses.dataclass
class RunState(_Record):
    """The curve so far and the controller's state (grip displacements lam in m, forces
    P in N, works in J)."""

    step: int = 0
    #: eq. (1)'s W as a displacement-controlled machine records it, and along the path
    work: float = 0.0
    work_path: float = 0.0
    lam_max: float = 0.0  # the largest grip travel so far
    P_max: float = 0.0
    W_Pmax: float = 0.0  # W up to the peak's step
    P_prev: float = 0.0  # the last converged step's force and grip
    F0: float = 0.0  # the force at the end of the sigma_xx ramp (the grips held)
    lam_prev: float = 0.0
    n_newton: int = 0
    #: the stages (steps) and the first load drop after matrix damage
    P_d: float | None = None
    first_matrix: int | None = None
    first_rupture: int | None = None
    step_Pmax: int | None = None
    grip_tail_step: int | None = None
    #: the largest matrix and yarn damage in cells wider than h_ref (unregularised)
    coarse_omega: list = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    #: the sigma_xx ramp's steps done, and the opening phase's controller
    ramp_done: int = 0
    opening_steps: int = 0
    mode: str | None = None
    tau: float | None = None
    dtau: float | None = None
    dtau_prev: float | None = None
    hold_passes: bool = False
    path: dict | None = None  # dissipation control's controller state
    #: over the runs before a restart
    wall_s: float = 0.0
    factorisations: int = 0
    lu_fallbacks: int = 0  # solver.linear_solver = "gamg": solves MUMPS took over

    def in_tail(self, tail_grip_fraction: float) -> bool:
        """Past the peak, yarns ruptured, and the force below tail_grip_fraction P_max."""
        return (self.first_rupture is not None and self.step_Pmax is not None
                and self.step_Pmax < self.step
                and self.P_prev < tail_grip_fraction * self.P_max)


@dataclasses.dataclass
class EnergyBook(_Record):
    """Energy along the converged path (J): the external work of grip and clips, the
    stored (secant) energy and the dissipation, with the unstable jumps' share; and the
    last step's reactions, for the next trapezoid."""

    external: float = 0.0
    dissipated: float = 0.0
    stored: float = 0.0
    side_force: float = 0.0
    travel: float = 0.0
    P_eq: float = 0.0
    released_in_jumps: float = 0.0
    jumps: int = 0
    least_jump_release: float = math.inf

    def balance_error(self) -> float:
        """``|W_ext - (stored + dissipated)| / W_ext`` (NaN without a potential or work).

        Unstable jumps close the balance by construction (they dissipate what they
        release), so this is the error over the steps that follow the path.
        """
        if not self.external or math.isnan(self.stored):
            return math.nan
        return abs(self.external - self.stored - self.dissipated) / abs(self.external)
